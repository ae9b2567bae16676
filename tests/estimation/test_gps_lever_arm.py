"""The cascade's fix moved from the antenna to the IMU
(mavekf/estimation/gps_lever_arm.py), against geometry worked by hand and
against the full-state filter's own lever arm (model.h_gps_antenna)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from mavekf.constants import EARTH_RADIUS_M
from mavekf.estimation.frontend import GpsInput
from mavekf.estimation.gps_lever_arm import fix_at_imu
from mavekf.estimation.ins import model as m
from mavekf.samples import GpsFix


def _input(antenna, vn=0.0, ve=20.0):
    fix = GpsFix(10.0, 3, 47.0, 8.0, 500.0, math.hypot(vn, ve), math.atan2(ve, vn) % (2 * math.pi), antenna_m=antenna)
    return GpsInput(fix, vn, ve, 1.0, 0.2, 2.0, 0.2, False)


def test_heading_east_yawing_right_with_the_antenna_ahead():
    """Level, heading east, yawing right at 0.5 rad/s, the antenna 1 m ahead
    and 0.5 m above: the IMU is 1 m west of the fix and 0.5 m lower, and the
    antenna's 0.5 m/s southwards is not the IMU's."""
    g = fix_at_imu(_input((1.0, 0.0, -0.5), vn=-0.5), 0.0, 0.0, math.pi / 2, 0.0, 0.0, 0.5)
    f = g.fix
    east_m = math.radians(f.lon_deg - 8.0) * EARTH_RADIUS_M * math.cos(math.radians(47.0))
    assert east_m == pytest.approx(-1.0, abs=1e-6) and f.lat_deg == pytest.approx(47.0, abs=1e-12)
    assert f.alt_m == pytest.approx(499.5)
    assert (g.vn_mps, g.ve_mps) == (pytest.approx(0.0, abs=1e-12), pytest.approx(20.0))
    assert f.groundspeed_mps == pytest.approx(20.0) and f.course_rad == pytest.approx(math.pi / 2)


def test_it_undoes_the_full_state_filters_lever_arm():
    rng = np.random.default_rng(3)
    for _ in range(20):
        roll, pitch, yaw = rng.uniform(-1.2, 1.2), rng.uniform(-0.5, 0.5), rng.uniform(-math.pi, math.pi)
        rate = rng.uniform(-2, 2, 3)
        r = tuple(rng.uniform(-1, 1, 3))
        x = m.Nominal(q=m.quat_from_euler(roll, pitch, yaw), v=[3.0, -4.0, 0.0], p=[0.0, 0.0, 0.0])
        n, e, vn, ve, h = m.h_gps_antenna(x, r, rate)[0]
        lat = 47.0 + math.degrees(n / EARTH_RADIUS_M)
        lon = 8.0 + math.degrees(e / (EARTH_RADIUS_M * math.cos(math.radians(47.0))))
        fix = GpsFix(1.0, 3, lat, lon, 500.0 + h, math.hypot(vn, ve), math.atan2(ve, vn) % (2 * math.pi), antenna_m=r)
        g = fix_at_imu(GpsInput(fix, vn, ve, 1.0, 0.2, 2.0, 0.2, False), roll, pitch, yaw, *rate)
        assert (g.fix.lat_deg, g.fix.lon_deg) == (pytest.approx(47.0, abs=1e-9), pytest.approx(8.0, abs=1e-9))
        assert g.fix.alt_m == pytest.approx(500.0) and (g.vn_mps, g.ve_mps) == (pytest.approx(3.0), pytest.approx(-4.0))


def test_no_antenna_no_change():
    g = _input(None)
    assert fix_at_imu(g, 0.3, 0.1, 1.0, 0.5, 0.2, 0.1) is g
