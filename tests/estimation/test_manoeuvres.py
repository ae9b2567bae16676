"""Stage 1 in accelerated flight (docs/estimator.md §14): the GPS manoeuvre
reference alone, then a take-off and a 70° bank on synthetic truth
(tests/estimation/synthetic.py: sensors from exact physics, the body frame
the wind frame rotated by α, GPS lagging 0.1 s), the paper's steady-flight
stage 1 against ours."""

from __future__ import annotations

import math

import numpy as np
import pytest

from mavekf.estimation.cascade import CascadedEKF
from mavekf.estimation.manoeuvre import ManoeuvreReference
from mavekf.estimation.settings import EstimatorConfig

from . import synthetic as S


def _turn(ref, accel_x, omega, va=25.0, delay=0.1, sd_v=0.0, seconds=20.0, seed=0):
    """Feed a level turn at ``omega`` decelerating by ``accel_x`` (heading axes) with the
    steady model saying nothing (va = 0 in the model: all of it is residual)."""
    rng = np.random.default_rng(seed)
    dt, gps_every = 0.02, 10
    hist = []
    psi, v = 0.3, va
    for k in range(int(seconds / dt)):
        t = k * dt
        ref.step(t, dt, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, psi)
        hist.append((t, v * math.cos(psi), v * math.sin(psi), psi))
        if k % gps_every == 0 and t > 1.0:
            j = max(0, len(hist) - 1 - int(round(delay / dt)))
            _, vn, ve, _ = hist[j]
            ref.fix(t, vn + rng.normal(0, sd_v) if sd_v else vn, ve + rng.normal(0, sd_v) if sd_v else ve,
                    max(sd_v, 0.05), lambda: (psi, 0.0))
        psi += omega * dt
        v += accel_x * dt


def test_reference_recovers_the_inertial_acceleration_in_heading_axes():
    """A steady 0.5 rad/s turn from 25 m/s decelerating at 1 m/s², GPS lagging 0.1 s:
    in heading axes the residual is [−1, Va ω] (it does not rotate with the turn)."""
    ref = ManoeuvreReference(gps_delay_s=0.1, residual_time_constant_s=0.5)
    _turn(ref, -1.0, 0.5, seconds=10.0)
    # Va ω of ~0.9 s before the end: the last interval's middle (0.1 s), low-passed (~0.5 s),
    # the fix's 0.1 s sampling and the 0.1 s delay: the lag stage 1's noise accounts for
    va_then = 25.0 - 1.0 * 9.1
    assert ref.active(10.0)
    assert ref.hx == pytest.approx(-1.0, abs=0.1)
    assert ref.hy == pytest.approx(va_then * 0.5, rel=0.03)


def test_gps_noise_in_steady_flight_is_shrunk_away():
    """Straight and level with σ_v = 0.15 m/s: the velocity differences carry ~1 m/s² of noise;
    stage 1 is handed a fraction of it and its uncertainty, not the noise as acceleration."""
    ref = ManoeuvreReference(gps_delay_s=0.1, residual_time_constant_s=0.5)
    hs = []
    for seed in range(5):
        _turn(ref, 0.0, 0.0, sd_v=0.15, seconds=30.0, seed=seed)
        hs.append(math.hypot(ref.hx, ref.hy))
        assert ref.psd > 0.0
    assert max(hs) < 0.35
    assert math.hypot(ref.fx, ref.fy) >= max(ref.hx, ref.hy)


def _errors(flight, compensate, t0, t1):
    cfg = EstimatorConfig()
    cfg.attitude.manoeuvre_compensation = compensate
    est = CascadedEKF(cfg)
    rows = []

    def step(e, tr):
        if e.att.initialised and t0 <= tr[0] - 10.0 < t1:
            rows.append((e.att.phi - tr[1], e.att.theta - tr[2]))

    S.run(est, flight, on_step=step)
    a = np.degrees(np.array(rows))
    return np.sqrt(np.mean(a**2, axis=0)), np.max(np.abs(a), axis=0)


@pytest.fixture(scope="module")
def takeoff():
    return S.make_manoeuvre_flight(S.takeoff_profile, duration_s=60.0, on_ground_until=10.0)


@pytest.fixture(scope="module")
def bank70():
    return S.make_manoeuvre_flight(S.bank70_profile, duration_s=100.0)


@pytest.mark.slow
def test_takeoff_pitch(takeoff):
    """Ground roll at ~3 m/s² then rotation and climb: the steady-flight model reads the
    acceleration as nose-up pitch (paper's stage 1: 5.7° RMS, 9.7° max over 3-40 s); the
    GPS residual takes it out (1.0° RMS, 1.8° max), with the GPS tilt reference
    measured 0.55° RMS, 1.1° max."""
    rms_paper, max_paper = _errors(takeoff, False, 3.0, 40.0)
    rms, mx = _errors(takeoff, True, 3.0, 40.0)
    assert rms[1] < 0.8 and mx[1] < 1.6
    assert rms[1] < 0.3 * rms_paper[1]
    assert rms[0] < 0.1


@pytest.mark.slow
def test_bank70(bank70):
    """A level 70° bank held 40 s (α 8.8° ≠ θ, 2.9 g), entry and exit at ~50°/s, 30-90 s.
    Measured: roll 0.13° RMS (the paper's stage 1 0.15°; before the air-velocity
    direction noise and the residual's mean-heading axes 0.48°), pitch 0.13° (paper's
    0.12°; without the GPS tilt reference 0.16°), max 0.35°."""
    rms_paper, _ = _errors(bank70, False, 30.0, 90.0)
    rms, mx = _errors(bank70, True, 30.0, 90.0)
    assert rms[0] < 0.2 and rms[1] < 0.2
    assert max(mx) < 0.55
    assert rms[0] < rms_paper[0]


@pytest.mark.slow
@pytest.mark.xfail(strict=True, reason="pitch in the held 70° bank 0.131° RMS vs the paper's stage 1 0.123° "
                                       "(was 0.35° vs 0.13°): the heading-axes error of the GPS terms reaches x")
def test_bank70_pitch_no_worse_than_the_paper(bank70):
    rms_paper, _ = _errors(bank70, False, 30.0, 90.0)
    rms, _ = _errors(bank70, True, 30.0, 90.0)
    assert rms[1] <= rms_paper[1]


def _tilt_flight(phi0, seconds=6.0, bookkeeping=True):
    """Straight and level in truth; stage 1 starts ``phi0`` off and is corrected only by
    the GPS tilt reference (GPS lagging 0.1 s). Returns the roll after each fix and, per
    fix, the innovation over what the present state's error predicts (``C (x_true − x)``)."""
    from mavekf.estimation.attitude_stage import AttitudeStage
    from mavekf.estimation.settings import AttitudeConfig

    st = AttitudeStage(AttitudeConfig())
    st.initialise(phi0, 0.0, 0.1)
    ref = ManoeuvreReference(gps_delay_s=0.1, residual_time_constant_s=0.5, tilt_reference=True)
    dt, rolls, ratios = 0.02, [], []
    for k in range(int(seconds / dt)):
        t = k * dt
        st.predict(0.0, 0.0, 0.0, dt)
        ref.step(t, dt, st.phi, st.theta, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, -9.80665)
        if k % 10 == 0 and t > 0.5:
            ref.fix(t, 20.0, 0.0, 0.1, lambda: (0.0, 0.01))
            if ref.tilt is not None:
                yy, jyp = ref.tilt[1], ref.tilt[4]
                ratios.append(yy / (jyp * (0.0 - st.phi)))
                st.correct_tilt(*ref.tilt)
                ref.tilt = None
                if bookkeeping:
                    ref.cphi += st.dphi
                    ref.ctheta += st.dtheta
                rolls.append(st.phi)
    return np.degrees(rolls), np.array(ratios)


def test_tilt_reference_removes_a_roll_error_once():
    """A 3° roll error in straight flight: the reference pulls it out without overshoot,
    and each fix's innovation is what the present state's error predicts. The fix's
    interval overlaps the time before the last correction: without carrying the
    innovation to the present state (y − J Δc) a correction already made is counted
    again (the innovation is up to several times the present error)."""
    rolls, ratios = _tilt_flight(math.radians(3.0))
    assert abs(rolls[-1]) < 0.2
    assert np.all(rolls > 0.0) and np.all(np.diff(rolls) < 0.0)
    assert np.allclose(ratios, 1.0, atol=0.02)
    _, ratios = _tilt_flight(math.radians(3.0), bookkeeping=False)
    assert ratios.max() > 2.0


def test_tilt_reference_is_not_fooled_by_acceleration():
    """Level in truth, accelerating at 3 m/s² (a take-off run): the accelerometer's x axis
    reads 3 m/s², which the steady-flight model would take for 17° of pitch; the GPS sees the
    same acceleration, so the tilt reference leaves the level attitude alone."""
    from mavekf.estimation.attitude_stage import AttitudeStage
    from mavekf.estimation.settings import AttitudeConfig

    st = AttitudeStage(AttitudeConfig())
    st.initialise(0.0, 0.0, 0.1)
    ref = ManoeuvreReference(gps_delay_s=0.1, residual_time_constant_s=0.5, tilt_reference=True)
    dt, v = 0.02, []
    for k in range(300):
        t = k * dt
        st.predict(0.0, 0.0, 0.0, dt)
        ref.step(t, dt, st.phi, st.theta, 0.0, 0.0, 0.0, 0.0, 0.0, 3.0, 0.0, -9.80665)
        v.append(10.0 + 3.0 * t)
        if k % 10 == 0 and t > 0.5:
            ref.fix(t, v[-6], 0.0, 0.1, lambda: (0.0, 0.01))
            if ref.tilt is not None:
                assert abs(ref.tilt[0]) < 0.05 and abs(ref.tilt[1]) < 1e-9
                st.correct_tilt(*ref.tilt)
                ref.tilt = None
    assert abs(math.degrees(st.theta)) < 0.1


def _doublet_profile(t):
    """(Va, γ, μ, α) of an FBWA-style pitch doublet at 25 m/s: level, a −14° dive
    (−6 m/s) from 20 s, pulled up to +26° (+11 m/s) in 0.6 s at 30 s (γ' = 1.2 rad/s:
    Va γ' ≈ 29 m/s², ~3 g, as ArduPlane's SITL flight does at 719 s), held 3 s, levelled."""
    gamma = math.radians(-14.0 * S._smooth(t, 20.0, 22.0) + 40.0 * S._smooth(t, 30.0, 30.6)
                         - 26.0 * S._smooth(t, 33.0, 35.0))
    return 25.0, gamma, 0.0, math.radians(3.0)


@pytest.fixture(scope="module")
def doublet():
    return S.make_manoeuvre_flight(_doublet_profile, duration_s=50.0, imu_hz=50.0)


def _altitude_through(flight, accel_input):
    cfg = EstimatorConfig()
    cfg.altitude.accel_input = accel_input
    est = CascadedEKF(cfg)
    errs = []

    def step(e, tr):
        if e.alt.initialised and 25.0 <= tr[0] - 10.0 < 40.0:
            errs.append(e.estimate.alt_m - tr[6])

    S.run(est, flight, on_step=step)
    return np.abs(np.array(errs)).max(), est.alt.rejected, est.resets.get("altitude", 0)


def test_altitude_follows_a_3g_pull_up(doublet):
    """The climb driven by the accelerometer's vertical acceleration follows the pull-up
    within a metre, with neither sensor gated. A constant-velocity climb (random walk
    0.5 (m/s)²/s: ±0.7 m/s per second) falls metres behind baro and GPS alike, gates
    both, and the stage is reset from GPS."""
    err, rejected, resets = _altitude_through(doublet, True)
    assert err < 1.0 and rejected == 0 and resets == 0, (err, rejected, resets)
    err_cv, rejected_cv, _ = _altitude_through(doublet, False)
    assert rejected_cv > 5 and err_cv > 3.0, (err_cv, rejected_cv)
