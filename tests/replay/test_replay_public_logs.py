"""Every public log in ../shared/data replays without an exception and says what it lacks."""

from __future__ import annotations

import math

import pytest

from mavekf.replay import format_summary, replay_file

# file -> notes the summary must carry (substrings), and references it must compare against
EXPECT = {
    "ArduPilot__UAVLogViewer__vtol.tlog": (["IMU rate limits", "ATTITUDE equals the simulator truth"], ["truth", "autopilot2"]),
    "brunoolivieri__mavlink-logs__20211202-132614.tlog": (["IMU rate limits", "not a fixed wing"], ["autopilot", "autopilot2"]),
    "brunoolivieri__mavlink-logs__20211208-151717.tlog": (["IMU rate limits", "reboot", "damaged file read past"], ["autopilot"]),
    "code-lever__mavlink-log__2013-10-13_16-58-51.tlog": (["IMU rate limits", "not a fixed wing"], ["autopilot"]),
    "jschall__magfit_scaling__test.tlog": (["IMU rate limits", "GPS never gave a usable fix"], ["autopilot"]),
    "MarcusUWA__EAICS__flight.tlog": (["IMU rate limits", "GPS never gave a usable fix"], ["autopilot"]),
    "dronekit__dronekit-la-testdata__log171.bin": (["not a fixed wing"], ["autopilot", "autopilot2"]),
}


@pytest.mark.parametrize("name", sorted(EXPECT))
def test_public_log_replays(public_replay, name):
    s, _ = public_replay(name)
    notes, refs = EXPECT[name]
    text = " | ".join(s["notes"])
    for n in notes:
        assert n in text, (n, s["notes"])
    assert s["estimates"] > 50, s["notes"]
    # the pipeline survives an internal estimator error (counted, reported, reset), but on
    # these logs one would be a bug: none may occur
    assert not s["pipeline_errors"], s["notes"]
    for src in refs:
        st = s["errors"][src]["all"]["roll_deg"]
        assert st["n"] > 20 and math.isfinite(st["rms"])
    # copters: press_diff never becomes airspeed
    if "not a fixed wing" in text:
        assert s["sensors"]["airspeed_measured"] == 0.0
    assert format_summary(s)


def test_vtol_sitl_against_truth(public_replay):
    """ArduPlane SITL: our attitude tracks SIMSTATE even at 3.8 Hz IMU (loose bound: the IMU rate limits it)."""
    s, _ = public_replay("ArduPilot__UAVLogViewer__vtol.tlog")
    t = s["errors"]["truth"]["all"]
    assert t["roll_deg"]["n"] > 500
    assert t["hpos_m"]["rms"] < 100.0
    assert s["vehicle"]["fixed_wing"]


def test_dataflash_log(shared_data, tmp_path):
    path = shared_data / "dronekit__dronekit-la-testdata__log171.bin"
    if not path.exists():
        pytest.skip("log171.bin missing")
    s = replay_file(path, out=tmp_path / "df.tlog", csv=tmp_path / "df.csv", keep_recorder=True)
    assert s["format"] == "dataflash"
    assert 45.0 < s["imu_rate_hz"] < 55.0  # DataFlash IMU ~49 Hz, not a tlog's 1-4 Hz
    assert not any("IMU rate limits" in n for n in s["notes"])
    assert s["samples"]["gps"] > 1000 and s["samples"]["pressure"] > 2000
    assert s["messages_by_type"]["IMU"]["count"] == s["samples"]["imu"]
    assert s["sensors"]["magnetometer_used"] > 0.5
    # the estimate starts level like the autopilot's ATT on the ground
    a = s["errors"]["autopilot"]["all"]
    assert a["pitch_deg"]["n"] > 2000
    assert s["errors"]["autopilot2"]["all"]["hpos_m"]["n"] > 1000
    # DataFlash has no MAVLink packets to copy: the output tlog holds only ours, readable by pymavlink
    from pymavlink import mavutil

    c = mavutil.mavlink_connection(str(tmp_path / "df.tlog"), dialect="ardupilotmega")
    types = set()
    while (m := c.recv_match()) is not None:
        assert m.get_srcComponent() == 191
        types.add(m.get_type())
    # (no WIND: the default estimator, the INS, estimates no wind for a copter, and publishes none)
    assert types == {"ATTITUDE", "ATTITUDE_QUATERNION", "GLOBAL_POSITION_INT"}


def test_dataflash_decoder_units(shared_data):
    """First samples of the real log: level at rest (az ≈ -g), Earth field ~0.5 gauss, 95 kPa at 518 m."""
    path = shared_data / "dronekit__dronekit-la-testdata__log171.bin"
    if not path.exists():
        pytest.skip("log171.bin missing")
    from mavekf.decode.dataflash_to_si import WANTED_TYPES, DataflashDecoder
    from mavekf.link.dataflash_source import DataflashSource, is_dataflash
    from mavekf.samples import GpsFix, ImuSample, PressureSample

    assert is_dataflash(path) and not is_dataflash(shared_data / "jschall__magfit_scaling__test.tlog")
    dec = DataflashDecoder()
    imu = press = fix = mag = None
    for _, m in DataflashSource(path, WANTED_TYPES):
        for s in dec.feed(m):
            if type(s) is ImuSample:
                imu = imu or s
                if s.mag_gauss and mag is None:
                    mag = s.mag_gauss
            elif type(s) is PressureSample:
                press = press or s
            elif type(s) is GpsFix and s.fix_type >= 3:
                fix = fix or s
        if imu and press and fix and mag:
            break
    assert -10.5 < imu.az_mps2 < -9.0 and abs(imu.p_rps) < 0.05
    assert 15.0 < imu.temperature_c < 45.0
    assert 0.2 < math.sqrt(sum(v * v for v in mag)) < 0.8
    assert 90000.0 < press.static_pa < 100000.0 and press.diff_pa is None
    assert -36.0 < fix.lat_deg < -35.0 and 149.0 < fix.lon_deg < 150.0 and 0.0 <= fix.course_rad < 2 * math.pi


@pytest.mark.parametrize("name, src, key, alt_m", [
    ("brunoolivieri__mavlink-logs__20211208-151717.tlog", "autopilot2", "AHRS2.alt_not_msl", 3.0),
    # (the INS: 8.1 m, the crash's last 20 s; the cascade 4.6 m)
    ("dronekit__dronekit-la-testdata__log171.bin", "autopilot2", "AHR2.alt_not_msl", 10.0),
])
def test_references_without_a_value_are_left_out_and_counted(public_replay, name, src, key, alt_m):
    """AHRS2 / AHR2 altitudes near 0 (relative, or before the origin is set) against a
    ~1050 m / ~580 m MSL GPS altitude made "alt RMS 325 m": they are not compared
    as MSL altitudes now, and the summary says how many were left out."""
    _left_out_and_counted(public_replay(name)[0], src, key, alt_m)


@pytest.mark.slow
def test_arduplane_positions_before_the_origin_are_left_out_and_counted(arduplane_replay):
    """Before its origin is set, ArduPlane's EKF reports offsets from 0,0 in
    GLOBAL_POSITION_INT (alt RMS was 51 m)."""
    _left_out_and_counted(arduplane_replay[0], "autopilot", "GLOBAL_POSITION_INT.no_position", 3.0)


def _left_out_and_counted(s, src, key, alt_m):
    unknown = s["references_unknown"]
    assert unknown[key] > 50 and sum(unknown.values()) > unknown[key]  # position 0,0 too
    assert s["errors"][src]["all"]["alt_m"]["rms"] < alt_m
    assert s["errors"][src]["all"]["alt_m"]["n"] > 500
    assert any("no usable value" in n for n in s["notes"])
    assert "references without a value (left out)" in format_summary(s)


@pytest.mark.slow
def test_arduplane_compared_with_its_estimate_once_that_said_it_was_good(arduplane_replay):
    """ArduPlane SITL's DCM reads 15-20° of pitch on the level aircraft in its first
    10 s, before its EKF reports a good attitude (EKF_STATUS_REPORT 0x400 → 0xa7 at
    12.3 s): "pitch 2.43° RMS against the autopilot" was the autopilot's, not ours.
    Measured from there: 0.42° (0.35° against the truth)."""
    s, _ = arduplane_replay
    ap = s["errors"]["autopilot"]["all"]
    assert ap["pitch_deg"]["rms"] < 0.55 and ap["roll_deg"]["rms"] < 0.5
    assert s["autopilot_compared_from_s"] == {0: pytest.approx(12.3, abs=0.05)}
    assert "from autopilot time 12.3 s on, when its estimator said its attitude was good" in format_summary(s)
