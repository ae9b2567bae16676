"""PX4 ULog topics to SI samples: units, frames, the fixed-wing airspeed path and "no value" references."""

from __future__ import annotations

import math

import pytest

from mavekf.decode.ulog_to_si import UlogDecoder, quaternion_to_euler
from mavekf.link.ulog_source import UlogRecord
from mavekf.samples import ImuSample, PressureSample, Reference


def rec(topic, t_s, **fields):
    return UlogRecord(topic, 0, int(round(t_s * 1e6)), fields)


def imu(t):
    return rec("sensor_combined", t, **{"gyro_rad[0]": 0.01, "gyro_rad[1]": -0.02, "gyro_rad[2]": 0.03,
                                        "accelerometer_m_s2[0]": 0.1, "accelerometer_m_s2[1]": 0.0,
                                        "accelerometer_m_s2[2]": -9.8})


def param(name, value):
    return UlogRecord("parameter", 0, 0, {"name": name, "value": value})


def test_imu_and_magnetometer_in_si_body_frd():
    d = UlogDecoder()
    assert d.feed(rec("vehicle_magnetometer", 0.99, **{"magnetometer_ga[0]": 0.2, "magnetometer_ga[1]": 0.0,
                                                       "magnetometer_ga[2]": 0.4})) == ()
    (s,) = d.feed(imu(1.0))
    assert isinstance(s, ImuSample) and s.time_s == pytest.approx(1.0)
    assert (s.p_rps, s.az_mps2) == (0.01, -9.8) and s.mag_gauss == (0.2, 0.0, 0.4)
    (s2,) = d.feed(imu(1.004))
    assert s2.mag_gauss is None  # a reading rides on one IMU sample only
    assert d.feed(imu(1.004)) == () and d.rejected["sensor_combined.duplicate"] == 1


def test_airspeed_only_on_a_fixed_wing_as_q_from_px4_scale_and_offset():
    def pressure(d, dp):
        d.feed(imu(2.0))
        d.feed(rec("differential_pressure", 2.01, differential_pressure_pa=dp, temperature=20.0))
        (p,) = d.feed(rec("vehicle_air_data", 2.02, baro_pressure_pa=95000.0, baro_temp_celcius=25.0))
        assert isinstance(p, PressureSample) and p.static_pa == 95000.0
        return p

    copter = UlogDecoder()
    copter.feed(param("MAV_TYPE", 2))
    assert pressure(copter, 150.0).diff_pa is None and not copter.fixed_wing
    plane = UlogDecoder()
    for name, value in (("MAV_TYPE", 1), ("ASPD_SCALE_1", 1.1), ("SENS_DPRES_OFF", 2.0)):
        plane.feed(param(name, value))
    assert plane.fixed_wing
    assert pressure(plane, 150.0).diff_pa == pytest.approx(1.1 ** 2 * (150.0 - 2.0))
    assert any(kind == "vehicle" and "MAV_TYPE=1" in text for kind, text in plane.pop_events())


def test_gps_in_both_field_generations_and_references():
    d = UlogDecoder()
    d.feed(imu(5.0))
    (new,) = d.feed(rec("vehicle_gps_position", 5.0, latitude_deg=47.1, longitude_deg=8.5, altitude_msl_m=500.0,
                        vel_m_s=12.0, cog_rad=-0.5, fix_type=3, eph=1.5, epv=2.5, s_variance_m_s=0.3, satellites_used=12))
    assert (new.lat_deg, new.alt_m, new.h_acc_m, new.satellites) == (47.1, 500.0, 1.5, 12)
    assert new.course_rad == pytest.approx(2 * math.pi - 0.5)
    (old,) = d.feed(rec("vehicle_gps_position", 5.2, lat=471000001, lon=85000000, alt=501000, vel_m_s=12.0,
                        cog_rad=1.0, fix_type=3))
    assert old.lat_deg == pytest.approx(47.1000001) and old.alt_m == pytest.approx(501.0)
    # PX4's attitude: q = (w, x, y, z) body FRD -> NED
    c, s = math.cos(0.15), math.sin(0.15)  # 0.3 rad of roll
    (att,) = d.feed(rec("vehicle_attitude", 5.2, **{"q[0]": c, "q[1]": s, "q[2]": 0.0, "q[3]": 0.0}))
    assert isinstance(att, Reference) and att.roll_rad == pytest.approx(0.3) and att.source == "autopilot"
    assert quaternion_to_euler(math.cos(0.5), 0.0, 0.0, math.sin(0.5))[2] == pytest.approx(1.0)
    # no value: a position at 0,0 (no origin yet) and an altitude far from the GPS's MSL one
    assert d.feed(rec("vehicle_global_position", 5.2, lat=0.0, lon=0.0, alt=0.0)) == ()
    (gp,) = d.feed(rec("vehicle_global_position", 5.2, lat=47.1, lon=8.5, alt=3.0))
    assert gp.alt_m is None and gp.lat_deg == 47.1
    assert d.ignored["vehicle_global_position.no_position"] == 1
    assert d.ignored["vehicle_global_position.alt_not_msl"] == 1
    (w,) = d.feed(rec("wind", 5.2, windspeed_north=-3.0, windspeed_east=1.0))
    assert (w.wind_north_mps, w.wind_east_mps) == (-3.0, 1.0)
