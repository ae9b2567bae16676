"""Supervision: gate timers, re-alignment from any attitude, and the parts
of the split cascade owning their state."""

import math

import pytest

from mavekf.constants import G0 as G
from mavekf.estimation.cascade import CascadedEKF
from mavekf.estimation.events import Severity
from mavekf.estimation.settings import EstimatorConfig
from mavekf.estimation.supervision import REFUSED, Aligner, GateTimer, tilt_from_accelerometer
from mavekf.samples import ImuSample


def _still(ekf, t0, t1, ay=0.0, az=-G, hz=100.0):
    n = int(round((t1 - t0) * hz))
    for k in range(n):
        ekf.update_imu(ImuSample(t0 + k / hz, 0.0, 0.0, 0.0, 0.0, ay, az))


def test_gate_timer_holds_off_then_fires_once():
    g = GateTimer(5.0)
    assert not g.expired(0.0, True) and not g.expired(4.9, True)
    assert g.expired(5.1, True)  # fired, and restarted
    assert not g.expired(5.2, True) and not g.expired(10.2, True)
    assert not g.expired(10.3, False) and g.since is None  # one accepted update clears it


@pytest.mark.parametrize("roll_deg", [0.0, 90.0, 180.0, -150.0])
def test_tilt_from_accelerometer_any_attitude(roll_deg):
    phi, theta = math.radians(roll_deg), math.radians(20.0)
    # specific force at rest: -R g
    f = (G * math.sin(theta), -G * math.cos(theta) * math.sin(phi), -G * math.cos(theta) * math.cos(phi))
    tilt = tilt_from_accelerometer(*f, 0.0, 0.0, 0.0, 0.3)
    assert tilt is not None
    assert math.remainder(tilt[0] - phi, 2 * math.pi) == pytest.approx(0.0, abs=1e-9)
    assert tilt[1] == pytest.approx(theta)
    assert tilt_from_accelerometer(0.0, 0.0, -2.0 * G, 0.0, 0.0, 0.0, 0.3) is None  # 2 g: no tilt sensor


def test_aligner_averages_and_refuses_non_tilt_samples():
    a = Aligner(EstimatorConfig())
    assert a.step(0.0, 0.0, -3.0 * G, 0.0, 0.0, 0.0, 0.01, 0.0) == REFUSED
    out = [a.step(0.0, -G * math.sin(0.1), -G * math.cos(0.1), 0.0, 0.0, 0.0, 0.01, 0.0) for _ in range(10)]
    assert out[:-1] == [None] * 9 and out[-1][0] == pytest.approx(0.1)


def test_upside_down_is_followed_at_the_first_gate_expiry():
    """A board at rest turned on its back (a crash) between two samples of a
    50 Hz IMU (log171.bin's is 49 Hz): re-opening cannot pull in 170°, so it
    re-aligns when the gate timer (``attitude.divergence_time_s``) first
    expires, not after a second one. (At 100 Hz the per-sample gate,
    σ² = σ_a² + S_m/dt, does not refuse it at all: the state then turns over
    slowly through the weak gradient near 180°.)"""
    cfg = EstimatorConfig()
    ekf = CascadedEKF(cfg)
    _still(ekf, 0.0, 20.0, hz=50.0)
    assert abs(ekf.estimate.roll_rad) < math.radians(1.0)
    ekf.pop_events()
    phi = math.radians(170.0)  # on its back, as log171.bin's copter after the crash
    _still(ekf, 20.0, 20.0 + cfg.attitude.divergence_time_s + 0.5, ay=-G * math.sin(phi), az=-G * math.cos(phi),
           hz=50.0)
    est = ekf.estimate
    assert abs(math.degrees(est.roll_rad) - 170.0) < 1.0 and abs(math.degrees(est.pitch_rad)) < 1.0
    ev = [e for e in ekf.pop_events() if e.kind == "stage_reset"]
    assert [(e.stage, e.severity) for e in ev] == [("attitude", Severity.WARNING)]
    assert est.health.resets == {"attitude": 1}


def test_small_persistent_tilt_error_is_reopened_first():
    """A disagreement the linearised update can bridge (here 12°, gated by a
    tight gate) re-opens the covariance instead of re-aligning."""
    cfg = EstimatorConfig()
    cfg.attitude.gate_chi2 = 1e-4  # refuse everything: only the supervisor acts
    ekf = CascadedEKF(cfg)
    _still(ekf, 0.0, 1.0)
    ekf.pop_events()
    s = math.radians(12.0)
    _still(ekf, 1.0, 1.0 + cfg.attitude.divergence_time_s + 0.5, ay=-G * math.sin(s), az=-G * math.cos(s))
    texts = [e.text for e in ekf.pop_events() if e.kind == "stage_reset"]
    assert texts == ["attitude stage reset: accelerometer persistently gated: covariance re-opened"]
