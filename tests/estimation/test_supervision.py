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
    # two steady windows of align_samples: the second level with the first
    out = [a.step(0.0, -G * math.sin(0.1), -G * math.cos(0.1), 0.0, 0.0, 0.0, 0.01, 0.0) for _ in range(20)]
    assert out[:-1] == [None] * 19 and out[-1][0] == pytest.approx(0.1)
    # a window of 0.3 s or more (10 samples at 4 Hz: 2.5 s) is steady on its own
    out = [a.step(0.0, -G * math.sin(0.1), -G * math.cos(0.1), 0.0, 0.0, 0.0, 0.25, 0.0) for _ in range(10)]
    assert out[:-1] == [None] * 9 and out[-1][0] == pytest.approx(0.1)


def _rocking(k: int, hz: float = 50.0) -> tuple:
    """Specific force of a level vehicle rocking fore and aft on its wheels for
    its first second (±0.37 g at 1 Hz, no rotation: ArduPilot SITL's plane at
    start-up), still after it."""
    t = k / hz
    ax = 0.37 * G * math.sin(2.0 * math.pi * t) * math.exp(-t) if t < 1.5 else 0.0
    return ax, 0.0, -G


def test_aligner_waits_for_a_steady_window():
    """A level vehicle rocking without rotating: each window's mean is a false
    tilt of up to ~13°; the aligner averages only once the accelerometer
    stays within ``align_steady_g`` over a window."""
    hz = 50.0
    out = []
    a = Aligner(EstimatorConfig())
    for k in range(200):
        r = a.step(*_rocking(k), 0.0, 0.0, 0.0, 1.0 / hz, 0.0)
        if r:
            out.append((k, r))
            break
    k, (roll, pitch) = out[0]
    assert k / hz >= 1.0 and abs(math.degrees(pitch)) < 0.5 and roll == 0.0
    # off: the first window is taken, false pitch and all
    cfg = EstimatorConfig()
    cfg.attitude.align_steady_g = 0.0
    a = Aligner(cfg)
    first = [a.step(*_rocking(k), 0.0, 0.0, 0.0, 1.0 / hz, 0.0) for k in range(10)][-1]
    assert math.degrees(first[1]) > 5.0


def test_aligner_takes_a_vibrating_window_after_the_longest_wait():
    """A motor's vibration (±0.3 g every other sample) never gives a steady
    window: after ``align_max_wait_s`` the average is taken, and it is level."""
    cfg = EstimatorConfig()
    a = Aligner(cfg)
    hz = 100.0
    for k in range(1000):
        r = a.step(0.3 * G * (-1) ** k, 0.0, -G, 0.0, 0.0, 0.0, 1.0 / hz, 0.0)
        if r:
            break
    assert cfg.attitude.align_max_wait_s <= k / hz < cfg.attitude.align_max_wait_s + 0.2
    assert abs(r[1]) < 1e-9


def test_a_stream_whose_time_stands_still_still_aligns():
    """Vibrating samples 0 s apart (a frozen clock, repeated stamps) never
    give a steady window, and no time passes: each sample counts as 1 ms of
    the wait, so the aligner does not wait forever."""
    cfg = EstimatorConfig()
    a = Aligner(cfg)
    n = int(cfg.attitude.align_max_wait_s / 1e-3)
    out = [a.step(0.3 * G * (-1) ** k, 0.0, -G, 0.0, 0.0, 0.0, 0.0, 0.0) for k in range(n + 20)]
    assert any(out) and abs(next(o for o in out if o)[1]) < 1e-9
    assert not any(out[:n - 20])


def test_an_unsteady_window_is_refused_for_both_estimators():
    """The cascade and the INS share the aligner: neither starts from the
    rocking's false pitch."""
    from mavekf.estimation.ins.estimator import InsEstimator

    for est in (CascadedEKF(EstimatorConfig()), InsEstimator(EstimatorConfig())):
        for k in range(150):
            est.update_imu(ImuSample(k / 50.0, 0.0, 0.0, 0.0, *_rocking(k)))
        assert abs(math.degrees(est.estimate.pitch_rad)) < 0.5, type(est).__name__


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
