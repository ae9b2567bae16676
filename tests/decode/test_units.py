"""MAVLink → SI unit conversions, each expected value computed here from the
MAVLink definition of the field (not from the decoder's constants)."""

from __future__ import annotations

import math

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from mavekf.config import InputConfig
from mavekf.constants import G0 as G  # the milli-g's definition
from mavekf.decode.mavlink_to_si import MavlinkDecoder
from mavekf.samples import GpsFix, ImuSample, PressureSample, Reference

from decode_helpers import Wire, gps_raw, heartbeat, raw_imu, scaled_pressure

AP_IMU_DELAY = math.sqrt(2.0) / (2.0 * math.pi * 20.0)
"""An ArduPilot's IMU messages lag the motion by its 20 Hz 2-pole INS low-pass: each
sample is stamped that much before its message (mavekf/decode/imu_delay.py)."""

Q_PER_PA = 0.5 * 1.225 * 1.9936
"""ArduPilot's press_diff Δp means EAS = √(ARSPD_RATIO·Δp), default ratio 1.9936;
the decoder delivers q = ½·ρ0·EAS²."""


def feed_all(dec, wire, msgs, sysid=1, compid=1):
    out = []
    for m in msgs:
        out.extend(dec.feed(wire.msg(m, sysid, compid)))
    return out


@pytest.fixture
def wire():
    return Wire()


def plane(config=None):
    dec = MavlinkDecoder(config)
    return dec


def test_raw_imu_ardupilot_units(wire):
    dec = plane()
    out = feed_all(dec, wire, [heartbeat(1), raw_imu(1_234_567, acc=(102, -51, -1003), gyro=(12, -25, 300), mag=(210, -95, 412), temp=3150)])
    (s,) = out
    assert isinstance(s, ImuSample)
    assert s.time_s == pytest.approx(1.234567 - AP_IMU_DELAY, abs=1e-9)
    assert (s.ax_mps2, s.ay_mps2, s.az_mps2) == pytest.approx((0.102 * G, -0.051 * G, -1.003 * G), rel=1e-12)
    assert (s.p_rps, s.q_rps, s.r_rps) == pytest.approx((0.012, -0.025, 0.3), rel=1e-12)
    assert s.mag_gauss == pytest.approx((0.210, -0.095, 0.412), rel=1e-12)
    assert s.temperature_c == pytest.approx(31.5)
    assert s.az_mps2 < -9.0  # level at rest: specific force points up, az = -g
    assert s.boot == 0


def test_repeated_magnetometer_is_not_a_new_reading(wire):
    dec = plane()
    out = feed_all(dec, wire, [heartbeat(1), raw_imu(1_000_000, mag=(200, 10, 400)), raw_imu(1_020_000, mag=(200, 10, 400)), raw_imu(1_040_000, mag=(201, 10, 400)), raw_imu(1_060_000, mag=(0, 0, 0))])
    assert [s.mag_gauss is not None for s in out] == [True, False, True, False]


def test_a_steady_field_on_a_vehicle_at_rest_is_a_reading_every_half_second(wire):
    """ArduPilot SITL's compass has no noise: on the ground its field never changes,
    and a decoder that waited for a change gave no heading until the take-off
    (23 s on the shared ArduPlane flight). Turning, the same field is a compass
    that did not update; after a reboot (time back) it is a reading again."""
    dec = plane()
    still = [raw_imu(1_000_000 + 20_000 * k, mag=(200, 10, 400)) for k in range(60)]  # 1.2 s at 50 Hz
    out = feed_all(dec, wire, [heartbeat(1)] + still)
    assert [round(s.time_s + AP_IMU_DELAY - 1.0, 3) for s in out if s.mag_gauss is not None] == [0.0, 0.5, 1.0]
    dec = plane()
    turning = [raw_imu(100_000_000 + 20_000 * k, gyro=(0, 0, 60), mag=(200, 10, 400)) for k in range(60)]  # 3.4°/s
    assert sum(s.mag_gauss is not None for s in feed_all(dec, wire, [heartbeat(1)] + turning)) == 1
    rebooted = feed_all(dec, wire, [raw_imu(1_000_000 + 20_000 * k, gyro=(0, 0, 60), mag=(200, 10, 400)) for k in range(20)])
    assert rebooted and rebooted[0].boot == 1 and [s.mag_gauss is not None for s in rebooted] == [True] + [False] * (len(rebooted) - 1)


def _highres(t_us, mag):
    return mavlink.MAVLink_highres_imu_message(t_us, 0.0, 0.0, -9.8, 0.0, 0.0, 0.0, *(1e-3 * m for m in mag),
                                               1001.5, 0.0, 100.0, 35.0, 0x1FF, 0)


def _mag_ages(dec, wire, autopilot, n=60, highres=False):
    """RAW_IMU (or HIGHRES_IMU) at 50 Hz whose field changes every 5th message
    (a 10 Hz compass): the ages of the samples that carry a new reading."""
    msgs = [heartbeat(1, autopilot=autopilot)]
    imu = _highres if highres else (lambda t, mag: raw_imu(t, mag=mag))
    msgs += [imu(1_000_000 + 20_000 * k, (200 + k // 5, 10, 400)) for k in range(n)]
    return [s.mag_age_s for s in feed_all(dec, wire, msgs) if s.mag_gauss is not None]


def test_magnetometer_age_by_the_autopilots_way_of_reading_its_compass(wire):
    """ArduPilot reports its compass's mean since the previous 10 Hz read: half
    the interval between new readings old (mavekf/decode/mag_age.py); PX4 (or any
    other autopilot) a reading as it was taken; the config's value wins."""
    no_filter = InputConfig(imu_filter_delay_s=0.0)  # ages from the message's time
    ages = _mag_ages(plane(no_filter), wire, autopilot=3)
    assert ages[0] == 0.0  # no interval seen yet
    assert ages[-1] == pytest.approx(0.05, abs=1e-6)
    # counted from the IMU sample's time, itself 11.25 ms before the message (imu_delay.py)
    assert _mag_ages(plane(), wire, autopilot=3)[-1] == pytest.approx(0.05 - 0.01125, abs=1e-5)
    assert all(a == 0.0 for a in _mag_ages(plane(), wire, autopilot=12))
    # an ArduPilot's HIGHRES_IMU carries the same compass mean, PX4's a reading as taken
    assert _mag_ages(plane(), wire, autopilot=3, highres=True)[-1] == pytest.approx(0.05 - 0.01125, abs=1e-5)
    assert all(a == 0.0 for a in _mag_ages(plane(), wire, autopilot=12, highres=True))
    assert all(a == 0.03 for a in _mag_ages(plane(InputConfig(mag_delay_s=0.03, imu_filter_delay_s=0.0)), wire, autopilot=3))
    assert all(a == 0.0 for a in _mag_ages(plane(InputConfig(mag_delay_s=0.0)), wire, autopilot=3))
    # a long gap between readings is not the compass's interval
    dec = plane(no_filter)
    feed_all(dec, wire, [heartbeat(1), raw_imu(1_000_000, mag=(200, 10, 400)), raw_imu(1_100_000, mag=(201, 10, 400))])
    (s,) = feed_all(dec, wire, [raw_imu(3_000_000, mag=(202, 10, 400))])
    assert s.mag_age_s == pytest.approx(0.05)


def test_imu_samples_are_stamped_before_the_autopilots_low_pass(wire):
    """ArduPilot sends its IMU after a 2-pole low-pass at INS_GYRO_FILTER Hz (20
    by default): the sample describes √2/(2π f) before the message; PX4's
    HIGHRES_IMU is unfiltered; the config's value wins over the parameter."""
    def first_t(cfg, msgs):
        dec = plane(cfg)
        out = [s for s in feed_all(dec, wire, msgs) if isinstance(s, ImuSample)]
        return out[-1].time_s, dec.imu_delay_s

    t, d = first_t(None, [heartbeat(1), raw_imu(2_000_000)])
    assert d == pytest.approx(math.sqrt(2.0) / (2.0 * math.pi * 20.0)) and t == pytest.approx(2.0 - d)
    param = mavlink.MAVLink_param_value_message(b"INS_GYRO_FILTER", 10.0, mavlink.MAV_PARAM_TYPE_INT16, 1, 0)
    t, d = first_t(None, [heartbeat(1), param, raw_imu(2_000_000)])
    assert d == pytest.approx(math.sqrt(2.0) / (2.0 * math.pi * 10.0)) and t == pytest.approx(2.0 - d)
    t, d = first_t(InputConfig(imu_filter_delay_s=0.004), [heartbeat(1), param, raw_imu(2_000_000)])
    assert d == 0.004 and t == pytest.approx(1.996)
    hr = mavlink.MAVLink_highres_imu_message(2_000_000, 0.1, -0.2, -9.7, 0.01, 0.02, -0.03, 0.2, 0.0, 0.4, 1001.5, 0.9, 100.0, 35.0, 0x3F, 0)
    t, d = first_t(None, [heartbeat(1, autopilot=12), hr])
    assert d == 0.0 and t == 2.0
    t, d = first_t(InputConfig(imu_filter_delay_s=0.004), [heartbeat(1, autopilot=12), hr])
    assert d == 0.004 and t == pytest.approx(1.996)  # the config's value for any autopilot
    t, d = first_t(None, [heartbeat(1, autopilot=3), hr])  # an ArduPilot's HIGHRES_IMU: its filtered IMU
    assert d == pytest.approx(AP_IMU_DELAY) and t == pytest.approx(2.0 - d)
    negative = mavlink.MAVLink_param_value_message(b"INS_GYRO_FILTER", -5.0, mavlink.MAV_PARAM_TYPE_INT16, 1, 0)
    t, d = first_t(None, [heartbeat(1), negative, raw_imu(2_000_000)])
    assert d == pytest.approx(AP_IMU_DELAY)  # no filter has a negative cut-off: ignored


def test_out_of_range_timing_settings_are_refused_when_the_config_is_read(tmp_path):
    """Refused where the file is read (one line naming it, what `mavekf
    replay` and `run` print) and by a decoder given a config built past
    those checks."""
    from mavekf.config import ConfigError, load_config

    bad = (("mag_delay_s", 0.5), ("mag_delay_s", math.inf), ("imu_filter_delay_s", 0.3), ("gps_delay_s", 2.0),
           ("default_gps_delay_s", -0.1), ("default_airspeed_ratio", 0.0), ("airspeed_ratio", -1.0))
    for key, value in bad:
        with pytest.raises(ConfigError, match=key):
            InputConfig(**{key: value})
        f = tmp_path / "bad.toml"
        f.write_text(f"[input]\n{key} = {'inf' if value == math.inf else value}\n")
        with pytest.raises(ConfigError, match=f"bad.toml: input.{key}"):
            load_config(f)
        cfg = InputConfig()
        setattr(cfg, key, value)  # past __post_init__
        with pytest.raises(ConfigError):
            MavlinkDecoder(cfg)


def test_scaled_imu2_units_and_forced_source(wire):
    dec = MavlinkDecoder(InputConfig(imu_source="SCALED_IMU2"))
    m2 = mavlink.MAVLink_scaled_imu2_message(5000, 10, 20, -990, -1, 2, -3, 100, 200, 300, 2500)
    out = feed_all(dec, wire, [heartbeat(1), raw_imu(5_000_000), m2])
    (s,) = out  # RAW_IMU is not the configured IMU
    assert s.time_s == pytest.approx(5.0 - AP_IMU_DELAY)
    assert s.az_mps2 == pytest.approx(-0.990 * G)
    assert s.r_rps == pytest.approx(-0.003)
    assert s.temperature_c == pytest.approx(25.0)
    assert dec.ignored["imu_not_selected"] == 1


def test_highres_imu_px4_si_and_fields_updated(wire):
    dec = plane()
    hb = heartbeat(1, autopilot=12)
    accel_gyro = 0x3F
    m1 = mavlink.MAVLink_highres_imu_message(2_000_000, 0.1, -0.2, -9.7, 0.01, 0.02, -0.03, 0.2, 0.0, 0.4, 1001.5, 0.9, 100.0, 35.0, accel_gyro, 0)
    m2 = mavlink.MAVLink_highres_imu_message(2_004_000, 0.1, -0.2, -9.7, 0.01, 0.02, -0.03, 0.21, 0.01, 0.41, 1001.4, 0.8, 100.0, 35.0, accel_gyro | 0x1C0 | 0x200 | 0x400 | 0x1000, 0)
    out = feed_all(dec, wire, [hb, m1, m2])
    imus = [s for s in out if isinstance(s, ImuSample)]
    press = [s for s in out if isinstance(s, PressureSample)]
    assert len(imus) == 2 and len(press) == 1
    assert imus[0].mag_gauss is None  # mag bits not set: no new reading
    assert imus[1].mag_gauss == pytest.approx((0.21, 0.01, 0.41))
    assert imus[0].az_mps2 == pytest.approx(-9.7)
    assert press[0].static_pa == pytest.approx(100140.0, rel=1e-6)  # float32 hPa on the wire
    assert press[0].diff_pa == pytest.approx(80.0, rel=1e-5)
    assert press[0].time_s == pytest.approx(2.004)


def test_scaled_pressure_plane_has_airspeed_copter_never(wire):
    plane_dec = plane()
    out = feed_all(plane_dec, wire, [heartbeat(1), scaled_pressure(1000, 1002.25, 1.25, 2150)])
    (p,) = out
    assert p.static_pa == pytest.approx(100225.0)
    assert p.diff_pa == pytest.approx(125.0 * Q_PER_PA)
    assert p.temperature_c == pytest.approx(21.5)
    copter = MavlinkDecoder()
    # a copter's press_diff is a baro delta (here -5 hPa after a 40 m climb): never airspeed
    out = feed_all(copter, wire, [heartbeat(2), scaled_pressure(1000, 1002.25, -5.0, 2150), scaled_pressure(1100, 1002.20, 1.25, 2150)])
    assert [q.diff_pa for q in out] == [None, None]


def test_plane_without_pitot_reports_zero_and_gets_none(wire):
    dec = plane()
    out = feed_all(dec, wire, [heartbeat(1), scaled_pressure(1000, 1002.0, 0.0), scaled_pressure(1100, 1002.1, 0.0)])
    assert [q.diff_pa for q in out] == [None, None]
    out = feed_all(dec, wire, [scaled_pressure(1200, 1002.2, 0.35), scaled_pressure(1300, 1002.3, 0.0)])
    assert [q.diff_pa for q in out] == [pytest.approx(35.0 * Q_PER_PA, rel=1e-5), 0.0]  # a sensor exists now: 0 is a reading


def test_implausible_diff_pressure_is_dropped_and_counted(wire):
    dec = plane()
    out = feed_all(dec, wire, [heartbeat(1), scaled_pressure(1000, 1002.0, 150.0)])  # 15 kPa: no pitot at these speeds
    assert out[0].diff_pa is None and out[0].static_pa == pytest.approx(100200.0)
    assert dec.rejected["SCALED_PRESSURE.diff_implausible"] == 1


def test_gps_raw_int_units(wire):
    dec = plane()
    out = feed_all(dec, wire, [heartbeat(1), raw_imu(10_000_000), gps_raw(9_900_000, lat=-337654321, lon=1512345678, alt_mm=123456, vel=1534, cog=27050, h_acc=1800, v_acc=3100, vel_acc=250, sats=14)])
    fix = out[-1]
    assert isinstance(fix, GpsFix)
    assert fix.time_s == pytest.approx(9.9)  # the fix time, on the autopilot clock
    assert fix.lat_deg == pytest.approx(-33.7654321, abs=1e-9)
    assert fix.lon_deg == pytest.approx(151.2345678, abs=1e-9)
    assert fix.alt_m == pytest.approx(123.456)
    assert fix.groundspeed_mps == pytest.approx(15.34)
    assert fix.course_rad == pytest.approx(math.radians(270.50))
    assert (fix.h_acc_m, fix.v_acc_m, fix.vel_acc_mps) == pytest.approx((1.8, 3.1, 0.25))
    assert fix.satellites == 14 and fix.fix_type == 3


def test_gps_hdop_fallback_only_when_configured(wire):
    dec = MavlinkDecoder(InputConfig(hdop_sigma_m=2.0))
    out = feed_all(dec, wire, [heartbeat(1), raw_imu(1_000_000), gps_raw(900_000, h_acc=0, v_acc=0, vel_acc=0, eph=150, epv=250)])
    assert out[-1].h_acc_m == pytest.approx(3.0) and out[-1].v_acc_m == pytest.approx(5.0) and out[-1].vel_acc_mps is None
    dec = MavlinkDecoder()
    out = feed_all(dec, wire, [heartbeat(1), raw_imu(1_000_000), gps_raw(900_000, h_acc=0, v_acc=0)])
    assert out[-1].h_acc_m is None


def test_gps2_raw(wire):
    dec = MavlinkDecoder(InputConfig(gps_source="GPS2_RAW"))
    g2 = mavlink.MAVLink_gps2_raw_message(900_000, 3, 100000000, 200000000, 10000, 100, 100, 1000, 18000, 9, 0, 0, 0, 0, 1000, 2000, 100, 0)
    out = feed_all(dec, wire, [heartbeat(1), raw_imu(1_000_000), gps_raw(900_000), g2])
    fixes = [s for s in out if isinstance(s, GpsFix)]
    assert len(fixes) == 1 and fixes[0].lat_deg == pytest.approx(10.0) and fixes[0].course_rad == pytest.approx(math.pi)


def test_references_autopilot_and_truth(wire):
    dec = plane()
    msgs = [
        heartbeat(1),
        raw_imu(3_000_000),
        mavlink.MAVLink_attitude_message(3000, 0.1, -0.05, 2.0, 0, 0, 0),
        mavlink.MAVLink_ahrs2_message(0.11, -0.04, 2.01, 512.5, 473977420, 85455940),
        mavlink.MAVLink_wind_message(90.0, 5.0, 0.0),  # from the east: the air moves west
        mavlink.MAVLink_global_position_int_message(3010, 473977420, 85455940, 512500, 12000, 1000, -500, 120, 9000),
        mavlink.MAVLink_simstate_message(0.12, -0.06, 1.99, 0, 0, -9.8, 0, 0, 0, 473977421, 85455941),
        mavlink.MAVLink_named_value_float_message(3020, b"TRUE_WN", -1.5),
        mavlink.MAVLink_named_value_float_message(3020, b"TRUE_WE", 2.5),
        mavlink.MAVLink_named_value_float_message(3020, b"TRUE_VA", 16.0),
        mavlink.MAVLink_named_value_int_message(3020, b"PHASE", 2),
    ]
    refs = [s for s in feed_all(dec, wire, msgs) if isinstance(s, Reference)]
    att, ahrs2, wind, gpi, sim, wn, we, va, phase = refs
    assert (att.source, att.time_s, att.yaw_rad) == ("autopilot", 3.0, pytest.approx(2.0))
    assert ahrs2.source == "autopilot2" and ahrs2.alt_m == pytest.approx(512.5) and ahrs2.lat_deg == pytest.approx(47.397742)
    assert wind.wind_east_mps == pytest.approx(-5.0) and wind.wind_north_mps == pytest.approx(0.0, abs=1e-9)
    assert (gpi.alt_m, gpi.vn_mps, gpi.ve_mps, gpi.vd_mps) == pytest.approx((512.5, 10.0, -5.0, 1.2))
    assert sim.source == "truth" and sim.time_s == pytest.approx(3.01) and sim.lon_deg == pytest.approx(8.5455941)  # latest autopilot time
    assert (wn.wind_north_mps, we.wind_east_mps, va.airspeed_mps) == pytest.approx((-1.5, 2.5, 16.0))
    assert phase.phase == "loiter" and phase.source == "truth"


def test_fast_built_references_equal_keyword_built_ones(wire):
    """ATTITUDE, SIMSTATE, SIM_STATE and the truth NAMED_VALUE_FLOATs are built
    positionally (speed): each must be the Reference its keywords describe,
    every one of the 16 fields, so a reordered or added field fails here."""
    dec = plane()
    msgs = [
        heartbeat(1),
        raw_imu(3_000_000),
        mavlink.MAVLink_attitude_message(3000, 0.1, -0.05, 2.0, 0, 0, 0),
        mavlink.MAVLink_simstate_message(0.12, -0.06, 1.99, 0, 0, -9.8, 0, 0, 0, 473977421, 85455941),
        mavlink.MAVLink_sim_state_message(1, 0, 0, 0, 0.13, -0.07, 1.98, 0, 0, -9.8, 0, 0, 0, 47.3977, 8.5456, 512.0, 0, 0,
                                          12.0, -3.0, 0.5, 473977422, 85455942),
        mavlink.MAVLink_named_value_float_message(3020, b"TRUE_WN", -1.5),
        mavlink.MAVLink_named_value_float_message(3020, b"TRUE_WE", 2.5),
        mavlink.MAVLink_named_value_float_message(3020, b"TRUE_VA", 16.0),
    ]
    att, sim, sim2, wn, we, va = [s for s in feed_all(dec, wire, msgs) if isinstance(s, Reference)]
    w = wire.msg(msgs[4])  # SIM_STATE's fields are float32: compare with what went over the wire
    assert att == Reference(3.0, "autopilot", roll_rad=att.roll_rad, pitch_rad=att.pitch_rad, yaw_rad=att.yaw_rad, boot=0)
    assert att.roll_rad == pytest.approx(0.1) and att.yaw_rad == pytest.approx(2.0)
    assert sim == Reference(3.0, "truth", roll_rad=sim.roll_rad, pitch_rad=sim.pitch_rad, yaw_rad=sim.yaw_rad,
                            lat_deg=473977421 * 1e-7, lon_deg=85455941 * 1e-7, boot=0)
    assert sim2 == Reference(3.0, "truth", roll_rad=w.roll, pitch_rad=w.pitch, yaw_rad=w.yaw, lat_deg=473977422 * 1e-7,
                             lon_deg=85455942 * 1e-7, alt_m=w.alt, vn_mps=w.vn, ve_mps=w.ve, vd_mps=w.vd, boot=0)
    assert wn == Reference(3.02, "truth", wind_north_mps=-1.5, boot=0)  # their own time_boot_ms
    assert we == Reference(3.02, "truth", wind_east_mps=2.5, boot=0)
    assert va == Reference(3.02, "truth", airspeed_mps=16.0, boot=0)
    assert all(type(r) is Reference and len(r) == len(Reference._fields) for r in (att, sim, sim2, wn, we, va))


def test_hil_state_quaternion_truth(wire):
    dec = plane()
    roll, pitch, yaw = 0.3, -0.2, -2.5
    cr, sr, cp, sp, cy, sy = (f(a / 2) for a in (roll, pitch, yaw) for f in (math.cos, math.sin))
    q = [cr * cp * cy + sr * sp * sy, sr * cp * cy - cr * sp * sy, cr * sp * cy + sr * cp * sy, cr * cp * sy - sr * sp * cy]
    m = mavlink.MAVLink_hil_state_quaternion_message(1_000_000, q, 0, 0, 0, 100000000, 200000000, 300000, 1000, 200, -100, 1500, 1600, 0, 0, -1000)
    out = feed_all(dec, wire, [heartbeat(1), raw_imu(1_000_000), m])
    ref = out[-1]
    assert (ref.roll_rad, ref.pitch_rad, ref.yaw_rad) == pytest.approx((roll, pitch, yaw), abs=1e-6)
    assert (ref.alt_m, ref.vn_mps, ref.airspeed_mps) == pytest.approx((300.0, 10.0, 16.0))


def test_sender_selection_ignores_our_output_gcs_and_others(wire):
    dec = MavlinkDecoder()
    msgs = [
        (heartbeat(6, autopilot=8), 255, 190),  # a ground station
        (heartbeat(18, autopilot=8), 1, 191),  # our own output
        (raw_imu(1_000_000), 1, 191),
        (heartbeat(1), 1, 1),  # the autopilot
        (raw_imu(2_000_000), 1, 1),
        (raw_imu(2_020_000), 2, 1),  # another vehicle
        (mavlink.MAVLink_attitude_message(2030, 0.5, 0, 0, 0, 0, 0), 1, 191),  # our own ATTITUDE
        (raw_imu(2_040_000), 1, 1),
    ]
    out = []
    for m, s, c in msgs:
        out.extend(dec.feed(wire.msg(m, s, c)))
    assert [x.time_s + AP_IMU_DELAY for x in out] == pytest.approx([2.0, 2.04])
    assert (dec.sysid, dec.compid) == (1, 1)
    assert dec.ignored["own_output"] == 3 and dec.ignored["other_sender"] == 1


def test_log_without_heartbeat_locks_on_autopilot_component(wire):
    dec = MavlinkDecoder()
    out = feed_all(dec, wire, [raw_imu(1_000_000), raw_imu(1_020_000)], sysid=7, compid=1)
    assert len(out) == 2 and dec.sysid == 7


def test_auto_imu_prefers_raw_imu_and_falls_back_when_silent(wire):
    dec = plane()
    msgs = [heartbeat(1)]
    for i in range(5):
        msgs.append(raw_imu(1_000_000 + 20_000 * i))
        msgs.append(mavlink.MAVLink_scaled_imu2_message(1000 + 20 * i, 0, 0, -1000, 0, 0, 0, 0, 0, 0, 0))
    # RAW_IMU stops; SCALED_IMU2 goes on for 3 s
    for i in range(150):
        msgs.append(mavlink.MAVLink_scaled_imu2_message(1100 + 20 * i, 0, 0, -1000, 0, 0, 0, 0, 0, 0, 0))
    out = feed_all(dec, wire, msgs)
    assert dec.imu.selected == "SCALED_IMU2"
    # RAW_IMU last at 1.08 s; SCALED_IMU2 taken over once RAW_IMU was silent > 2 s: from 3.10 s
    t = [s.time_s for s in out]
    assert len(out) == 5 + 50
    assert t[5] + AP_IMU_DELAY == pytest.approx(3.10)
    assert t == sorted(t)


def test_auto_imu_keeps_its_source_through_a_gap_common_to_all_streams(wire):
    """A 4 Hz tlog: the link loses 3.5 s of every message; SCALED_IMU2 happens
    to resume 0.1 s before RAW_IMU. Switching there (and back 0.1 s later)
    mixed two IMUs with their own residuals into the estimator."""
    dec = plane()
    msgs = [heartbeat(1)]
    for i in range(20):
        tms = 1000 + 250 * i + (3500 if i >= 10 else 0)
        pair = [raw_imu(tms * 1000),
                mavlink.MAVLink_scaled_imu2_message(tms - (100 if i == 10 else 0), 0, 0, -1000, 0, 0, 0, 0, 0, 0, 0)]
        msgs += pair[::-1] if i == 10 else pair
    out = feed_all(dec, wire, msgs)
    assert dec.imu.selected == "RAW_IMU"
    assert len(out) == 20
    assert [k for k, text in dec.pop_events() if "imu source" in text] == ["source"]


@pytest.mark.parametrize("bad", [float("nan"), float("inf"), -float("inf"), 1e6])
def test_nonfinite_and_absurd_floats_rejected(wire, bad):
    dec = plane()
    good = mavlink.MAVLink_highres_imu_message(1_000_000, 0.1, 0, -9.8, 0, 0, 0, 0.2, 0, 0.4, 1000.0, 0, 0, 30.0, 0x3F, 0)
    badm = mavlink.MAVLink_highres_imu_message(1_004_000, bad, 0, -9.8, 0, 0, 0, 0.2, 0, 0.4, 1000.0, 0, 0, 30.0, 0x3F, 0)
    good2 = mavlink.MAVLink_highres_imu_message(1_008_000, 0.1, 0, -9.8, 0, 0, 0, 0.2, 0, 0.4, 1000.0, 0, 0, 30.0, 0x3F, 0)
    out = feed_all(dec, wire, [heartbeat(1, 12), good, badm, good2])
    assert [s.time_s for s in out] == pytest.approx([1.0, 1.008])
    reason = "absurd" if math.isfinite(bad) else "nonfinite"
    assert dec.rejected == {f"HIGHRES_IMU.{reason}": 1}


def test_absurd_integer_fields_rejected(wire):
    dec = plane()
    out = feed_all(dec, wire, [heartbeat(1), raw_imu(1_000_000, acc=(32767, 0, -1000)), raw_imu(1_020_000, acc=(0, -32768, -1000)), raw_imu(1_040_000),
                               gps_raw(1_000_000, lat=2_000_000_000), scaled_pressure(1050, press_hpa=5.0), scaled_pressure(1060, press_hpa=float("nan"))])
    assert len(out) == 1
    assert dec.rejected["RAW_IMU.absurd"] == 2
    assert dec.rejected["GPS_RAW_INT.absurd"] == 1
    assert dec.rejected["SCALED_PRESSURE.pressure.absurd"] == 1
    assert dec.rejected["SCALED_PRESSURE.pressure.nonfinite"] == 1
