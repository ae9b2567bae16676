"""The GPS receiver's lag from the log or the autopilot (mavekf/decode/gps_delay.py),
through real MAVLink bytes and real logs: the ranking config > simulator >
autopilot parameter > ArduPilot's per-driver lag > SITL default > default,
every change said once, and every GpsFix carrying the lag in force."""

from __future__ import annotations

import os

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from mavekf.config import ConfigError, InputConfig
from mavekf.decode.mavlink_to_si import MavlinkDecoder
from mavekf.samples import GpsFix

from decode_helpers import Wire, gps_raw, heartbeat, raw_imu


def param(name, value, ptype=mavlink.MAV_PARAM_TYPE_INT16):
    return mavlink.MAVLink_param_value_message(name.encode(), value, ptype, 900, 17)


def simstate():
    return mavlink.MAVLink_simstate_message(0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 473977420, 85455940)


def fixes(dec, msgs, wire=None):
    w = wire or Wire()
    out = []
    for m in msgs:
        out.extend(s for s in dec.feed(w.msg(m)) if isinstance(s, GpsFix))
    return out


def delay_events(dec):
    return [text for kind, text in dec.pop_events() if kind == "gps_delay"]


def test_default_then_driver_lag_then_the_users_parameter_each_said():
    dec = MavlinkDecoder()
    a, = fixes(dec, [heartbeat(1), raw_imu(1_000_000), gps_raw(1_000_000)])
    assert a.delay_s == pytest.approx(InputConfig().default_gps_delay_s)
    assert dec.autopilot_params.gps.source == "default"
    b, = fixes(dec, [param("GPS_TYPE", 2), param("GPS_DELAY_MS", 0), raw_imu(1_200_000), gps_raw(1_200_000, lat=2)])
    assert b.delay_s == pytest.approx(0.12) and dec.autopilot_params.gps.source == "driver"
    c, = fixes(dec, [param("GPS_DELAY_MS", 180), param("GPS_TYPE", 19), raw_imu(1_400_000), gps_raw(1_400_000, lat=3)])
    assert c.delay_s == pytest.approx(0.18) and dec.autopilot_params.gps.source == "autopilot"  # the driver's 0.11 ranks lower
    ev = delay_events(dec)
    assert len(ev) == 2 and "GPS_TYPE=2" in ev[0] and "GPS_DELAY_MS=180" in ev[1]


def test_simulator_lag_beats_the_autopilots_assumption_and_the_config_beats_all():
    dec = MavlinkDecoder()
    f, = fixes(dec, [heartbeat(1), param("GPS1_DELAY_MS", 200), param("SIM_GPS1_LAG_MS", 70), raw_imu(1_000_000), gps_raw(1_000_000)])
    assert f.delay_s == pytest.approx(0.07) and dec.autopilot_params.gps.source == "simulator"
    dec = MavlinkDecoder(InputConfig(gps_delay_s=0.0))
    f, = fixes(dec, [heartbeat(1), param("SIM_GPS1_LAG_MS", 70), raw_imu(1_000_000), gps_raw(1_000_000)])
    assert f.delay_s == 0.0 and dec.autopilot_params.gps.source == "config"
    ev = delay_events(dec)
    assert len(ev) == 1 and "70 ms" in ev[0] and "config's is used" in ev[0]


def test_ardupilot_sitl_truth_without_its_parameters_means_sitls_default_lag():
    dec = MavlinkDecoder()
    f, = fixes(dec, [heartbeat(1), raw_imu(1_000_000), simstate(), gps_raw(1_000_000)])
    assert f.delay_s == pytest.approx(0.085) and dec.autopilot_params.gps.source == "simulator default"
    # a driver's lag is the autopilot's guess; SITL's own is better, and its parameter better still
    fixes(dec, [param("GPS_TYPE", 2), param("SIM_GPS1_LAG_MS", 60)])
    assert dec.autopilot_params.gps.delay_s == pytest.approx(0.06)


@pytest.mark.parametrize("speedup_first", [True, False])
def test_ardupilot_sitls_own_lag_parameter_less_its_early_stamp(speedup_first):
    """ArduPilot SITL (its SIM_SPEEDUP) stamps a fix ~15 ms before the
    simulator wrote it (gps_delay.py, source 5): its SIM_GPS1_LAG_MS of 100 ms
    is 85 ms at the stamp, whichever parameter comes first. Our simulator
    sends no SIM_SPEEDUP and stamps exactly (the test above)."""
    dec = MavlinkDecoder()
    lag, speedup = param("SIM_GPS1_LAG_MS", 100), param("SIM_SPEEDUP", 1)
    f, = fixes(dec, [heartbeat(1), *((speedup, lag) if speedup_first else (lag, speedup)), raw_imu(1_000_000), gps_raw(1_000_000)])
    assert f.delay_s == pytest.approx(0.085) and dec.autopilot_params.gps.source == "simulator"
    assert "SIM_SPEEDUP" not in dec.autopilot_params.wanted_params(3)


def test_older_sitls_lag_in_fixes():
    """ArduPilot SITL before SIM_GPS_LAG_MS counted its lag in fixes: the shared
    VTOL tlog's SIM_GPS_DELAY 1 at SIM_GPS_HZ 5 is 200 ms, 185 ms at the stamp;
    a lag in ms, where a simulator also has one, wins whatever the order."""
    dec = MavlinkDecoder()
    f, = fixes(dec, [heartbeat(1), param("SIM_GPS_DELAY", 1), param("SIM_SPEEDUP", -1), param("SIM_GPS_HZ", 5),
                     raw_imu(1_000_000), gps_raw(1_000_000)])
    assert f.delay_s == pytest.approx(0.185) and dec.autopilot_params.gps.source == "simulator"
    fixes(dec, [param("SIM_GPS_HZ", 10)])
    assert dec.autopilot_params.gps.delay_s == pytest.approx(0.085)
    fixes(dec, [param("SIM_GPS_LAG_MS", 60), param("SIM_GPS_DELAY", 3)])
    assert dec.autopilot_params.gps.delay_s == pytest.approx(0.045)


def test_px4_delay_and_nonsense_values():
    dec = MavlinkDecoder()
    fixes(dec, [heartbeat(1, autopilot=12), param("EKF2_GPS_DELAY", 110, mavlink.MAV_PARAM_TYPE_REAL32)])
    assert dec.autopilot_params.gps.delay_s == pytest.approx(0.11)
    # EKF2_GPS_DELAY known, no airspeed asked of a copter (the antenna's place still is: gps_antenna.py)
    assert dec.autopilot_params.wanted_params(12, fixed_wing=False) == dec.autopilot_params.antenna.wanted_params(12)
    fixes(dec, [param("EKF2_GPS_DELAY", 5000, mavlink.MAV_PARAM_TYPE_REAL32)])  # 5 s: a wrong unit
    assert dec.autopilot_params.gps.delay_s == pytest.approx(0.11)
    assert any("no receiver lag" in e for e in delay_events(dec))
    with pytest.raises(ConfigError):
        MavlinkDecoder(InputConfig(gps_delay_s=2.0))
    with pytest.raises(ConfigError):
        MavlinkDecoder(InputConfig(default_gps_delay_s=-0.1))


def test_daemon_asks_for_the_gps_lag_of_any_vehicle_and_the_airspeed_of_a_plane():
    dec = MavlinkDecoder()
    ap = dec.autopilot_params
    assert ap.wanted_params(3, fixed_wing=False) == ("GPS_DELAY_MS", "GPS1_DELAY_MS", "GPS_TYPE", "GPS1_TYPE",
                                                      "SIM_GPS1_LAG_MS", "SIM_SPEEDUP", "INS_GYRO_FILTER",  # (imu_delay.py)
                                                      "AHRS_TRIM_X", "AHRS_TRIM_Y", "AHRS_TRIM_Z",  # (ahrs_trim.py)
                                                      *ap.antenna.wanted_params(3))  # (gps_antenna.py)
    assert "ARSPD_RATIO" in ap.wanted_params(3, fixed_wing=True)
    assert "INS_GYRO_FILTER" not in ap.wanted_params(12)  # PX4's IMU messages are not low-passed


def _decode_file(path):
    os.environ["MAVLINK20"] = "1"
    from pymavlink import mavutil

    from mavekf.decode.dataflash_to_si import DataflashDecoder

    conn = mavutil.mavlink_connection(str(path), dialect="ardupilotmega")
    dec = DataflashDecoder() if path.suffix == ".bin" else MavlinkDecoder()
    out = []
    while True:
        m = conn.recv_msg()
        if m is None:
            break
        out.extend(s for s in dec.feed(m) if isinstance(s, GpsFix))
    return dec, out


@pytest.mark.slow
@pytest.mark.parametrize("name, delay, source", [
    # ArduPlane 3.x: GPS_DELAY_MS 0 (the driver's), GPS_TYPE 1 (auto), its EKF2's own EK2_GPS_DELAY 220
    ("MarcusUWA__EAICS__flight.tlog", 0.22, "autopilot"),
    # a DataFlash log with GPS_TYPE 2 (u-blox) in its PARM records
    ("dronekit__dronekit-la-testdata__log171.bin", 0.12, "driver"),
])
def test_the_lag_read_from_real_logs(shared_data, name, delay, source):
    path = shared_data / name
    if not path.exists():
        pytest.skip(f"{name} not present")
    dec, out = _decode_file(path)
    assert dec.autopilot_params.gps.source == source
    assert dec.autopilot_params.gps_delay_s == pytest.approx(delay)
    assert out  # (the fixes decoded before the parameters carry the default)


def test_a_simulator_tlog_says_its_own_lag(tmp_path):
    """mavekf-sitl's tlog opens with its parameter table, as a ground station's tlog of
    ArduPilot SITL does: the replay takes the simulator's lag (here 80 ms), not SITL's
    100 ms default for a log with truth and no parameters."""
    import subprocess

    from mavekf.sitl_process import sitl_command

    path = tmp_path / "lag80.tlog"
    subprocess.run(sitl_command("--tlog", str(path), "--duration", "5", "--seed", "1", "--gps-lag", "0.08", "-q"),
                   check=True, capture_output=True, timeout=120)
    dec, out = _decode_file(path)
    assert dec.autopilot_params.gps.source == "simulator"
    assert dec.autopilot_params.gps_delay_s == pytest.approx(0.08)
    assert out and all(f.delay_s == pytest.approx(0.08) for f in out)
