"""The cascade's optional hard-iron learner (mavekf/estimation/hard_iron.py)."""

from __future__ import annotations

import math

import numpy as np

from mavekf.constants import wrap_pi
from mavekf.estimation.cascade import CascadedEKF
from mavekf.estimation.hard_iron import HardIronLearner
from mavekf.estimation.settings import EstimatorConfig, HeadingConfig

from .synthetic import dcm, make_flight, run

B0 = np.array([0.20, 0.01, 0.43])


def _learner(sd=0.02):
    cfg = HeadingConfig()
    cfg.hard_iron_initial_sd_gauss = sd
    return HardIronLearner(cfg)


def _readings(offset, tilt_deg, n=3000, noise=0.003, seed=3):
    """Body-axes readings of B0 at random headings and tilts up to ``tilt_deg``, 10 Hz."""
    rng = np.random.default_rng(seed)
    out = []
    for k in range(n):
        phi, theta = np.radians(rng.uniform(-tilt_deg, tilt_deg, 2))
        psi = rng.uniform(-math.pi, math.pi)
        m = dcm(phi, theta, psi) @ B0 + np.asarray(offset) + rng.normal(0.0, noise, 3)
        out.append((0.1 * k, tuple(float(v) for v in m)))
    return out


def test_sphere_fit_recovers_a_body_offset_from_rotation_alone():
    """No attitude, heading or field model enters: the readings' sphere does.
    Banks and pitch give all three axes; level turns the two that turn the
    heading (z then stays near its prior)."""
    b = (0.04, -0.03, 0.02)
    hi = _learner()
    for t, m in _readings(b, 60.0):
        corrected = hi.update(m, t)
    assert np.allclose(hi.offset, b, atol=0.002), hi.offset
    assert np.allclose(corrected, np.asarray(m) - np.asarray(hi.offset))
    level = _learner()
    for t, m in _readings(b, 3.0):
        level.update(m, t)
    assert np.allclose(level.offset[:2], b[:2], atol=0.003), level.offset


def test_readings_faster_than_the_rate_limit_are_not_learnt_twice():
    hi = _learner()
    for t, m in _readings((0.04, -0.03, 0.02), 60.0, n=50):
        hi.update(m, t)
        hi.update(m, t + 0.01)  # RAW_IMU repeating the compass reading
    assert hi.n + hi.rejected == 49  # (the first reading sets the prior)


def test_off_by_default_and_a_poor_calibration_fixed_when_on():
    """A 40 mgauss horizontal residual against a 0.2 gauss horizontal field
    turns the magnetometer's heading by up to 11°, once round per turn: the
    cascade's heading follows it off, with the learner much less."""
    assert CascadedEKF(EstimatorConfig()).hard_iron is None
    res = {}
    for name, sd in (("off", 0.0), ("on", 0.02)):
        fl = make_flight(duration_s=300.0, turn=(60.0, 240.0), bank_deg=30.0)
        fl.imu = [s._replace(mag_gauss=(s.mag_gauss[0] + 0.03, s.mag_gauss[1] - 0.027, s.mag_gauss[2] + 0.01))
                  if s.mag_gauss is not None else s for s in fl.imu]
        cfg = EstimatorConfig()
        cfg.magnetics.declination_deg = math.degrees(math.atan2(B0[1], B0[0]))
        cfg.magnetics.inclination_deg = math.degrees(math.atan2(B0[2], math.hypot(B0[0], B0[1])))
        cfg.heading.hard_iron_initial_sd_gauss = sd
        est = CascadedEKF(cfg)
        pairs = [(tr, e) for tr, e in run(est, fl) if tr[0] > 150.0]
        res[name] = math.degrees(math.sqrt(np.mean([wrap_pi(e.yaw_rad - tr[3]) ** 2 for tr, e in pairs])))
    # 4.4 → 1.7°: one bank angle leaves the sphere's centre free along the body's
    # vertical of the turn (every sphere through that circle of readings), so
    # part of the offset stays (docs/estimator.md §14.4)
    assert res["off"] > 3.0 and res["on"] < 0.45 * res["off"], res


def test_a_clock_going_back_keeps_what_was_learnt():
    b = (0.04, -0.03, 0.02)
    hi = _learner()
    for t, m in _readings(b, 60.0, n=1500):
        hi.update(m, t)
    learnt = hi.offset
    for t, m in _readings(b, 60.0, n=10, seed=4):
        hi.update(m, t - 1000.0)  # the autopilot rebooted
    assert np.allclose(hi.offset, learnt, atol=0.002) and np.allclose(hi.offset, b, atol=0.003), hi.offset
