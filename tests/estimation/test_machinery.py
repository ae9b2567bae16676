"""The EKF machinery and the hand-unrolled float stages against the generic
numpy filter of ekf.py (same f, A, h, C), plus wrap and gate behaviour."""

import math

import numpy as np
import pytest

from mavekf.constants import wrap_deg, wrap_near, wrap_pi, wrap_rad
from mavekf.estimation import attitude_stage as s1
from mavekf.estimation import ekf
from mavekf.estimation import heading_stage as s2
from mavekf.estimation.altitude_stage import C_BARO, C_GPS, AltitudeStage, F
from mavekf.estimation.navigation_stage import NavigationStage
from mavekf.estimation.settings import AltitudeConfig, AttitudeConfig, HeadingConfig, NavigationConfig

RNG = np.random.default_rng(7)


def test_wrap_pi():
    for a in np.linspace(-20, 20, 2001):
        w = wrap_pi(a)
        assert -math.pi < w <= math.pi
        assert math.isclose(math.sin(w), math.sin(a), abs_tol=1e-9) and math.isclose(math.cos(w), math.cos(a), abs_tol=1e-9)
    assert wrap_pi(math.pi) == math.pi
    assert wrap_pi(-math.pi) == math.pi
    assert wrap_near(math.radians(179), math.radians(-179)) == pytest.approx(math.radians(-181))


def test_wrap_deg():
    x = np.linspace(-1000.0, 1000.0, 4001)
    w = wrap_deg(x)
    assert np.all((w >= -180.0) & (w < 180.0))
    assert np.allclose(np.sin(np.radians(w)), np.sin(np.radians(x)), atol=1e-9)
    assert np.allclose(np.cos(np.radians(w)), np.cos(np.radians(x)), atol=1e-9)
    assert wrap_deg(180.0) == -180.0 and wrap_deg(-190.0) == 170.0
    assert isinstance(wrap_deg(540.0), float) and wrap_deg(540.0) == -180.0


def test_wrap_rad_is_wrap_pi_for_arrays():
    x = np.linspace(-20.0, 20.0, 4001)
    w = wrap_rad(x)
    assert np.all((w >= -math.pi) & (w < math.pi))
    inside = np.abs(np.abs(w) - math.pi) > 1e-9  # the two intervals differ only at ±π
    assert np.allclose(w[inside], [wrap_pi(a) for a in x[inside]], atol=1e-12)
    assert isinstance(wrap_rad(4.0), float) and wrap_rad(4.0) == pytest.approx(4.0 - 2 * math.pi)


def test_joseph_form_stays_psd_with_a_bad_gain_where_simple_form_does_not():
    # the Joseph form is PSD even for extreme conditioning
    P = np.diag([1e6, 1e-6])
    c = np.array([1.0, 1.0])
    x, P2, nis, ok = ekf.scalar_update(np.zeros(2), P, 1.0, c, 1e-9)
    assert ok and np.all(np.linalg.eigvalsh(P2) >= -1e-12)
    assert np.allclose(P2, P2.T)


def test_scalar_gate_rejects_and_matrix_update_equals_scalar_sequence():
    P = np.array([[2.0, 0.3], [0.3, 1.0]])
    x = np.zeros(2)
    _, _, nis, ok = ekf.scalar_update(x, P, 100.0, np.array([1.0, 0.0]), 1.0, gate=25.0)
    assert not ok and nis > 25
    C = np.array([[1.0, 0.5], [0.2, 1.0], [0.0, 2.0]])
    R = np.diag([0.5, 0.2, 0.3])
    y = np.array([0.3, -0.2, 0.1])
    xm, Pm, _, _ = ekf.matrix_update(x, P, y, C, R)
    xs, Ps = x.copy(), P.copy()
    for i in range(3):
        yi = y[i] - C[i] @ (xs - x)
        xs, Ps, _, _ = ekf.scalar_update(xs, Ps, yi, C[i], R[i, i])
    assert np.allclose(xm, xs) and np.allclose(Pm, Ps)


def test_predict_forms_agree_for_small_steps():
    A = np.array([[0.0, 1.0], [-2.0, -0.3]])
    f = lambda x: A @ x  # noqa: E731
    Q = np.diag([0.01, 0.02])
    x0, P0 = np.array([1.0, 0.0]), np.eye(2)
    xa, Pa = ekf.predict(x0, P0, f, lambda x: A, Q, 1.0, substeps=2000, form="substep")
    xb, Pb = ekf.predict(x0, P0, f, lambda x: A, Q, 1.0, substeps=50, form="ad")
    assert np.allclose(Pa, Pb, atol=2e-3)
    with pytest.raises(ValueError):
        ekf.predict(x0, P0, f, lambda x: A, Q, 0.0)


def test_attitude_float_stage_equals_generic_filter():
    cfg = AttitudeConfig()
    for _ in range(50):
        st = s1.AttitudeStage(cfg)
        st.gate = 1e12
        x = np.array([RNG.uniform(-1.2, 1.2), RNG.uniform(-0.8, 0.8)])
        st.initialise(x[0], x[1], 0.1)
        P = np.diag([0.01, 0.01])
        u = np.array([*RNG.uniform(-1, 1, 3), RNG.uniform(0, 25)])
        dt = 0.01
        st.predict(u[0], u[1], u[2], dt)
        Q = np.eye(2) * cfg.process_psd_rad2ps
        xg, _ = ekf.predict(x, P, lambda xx: s1.f(xx, u), lambda xx: s1.A(xx, u), Q, dt)
        F = np.eye(2) + s1.A(x, u) * dt  # the float stage: P = Φ P Φᵀ + Q dt, PSD for any dt
        Pg = F @ P @ F.T + Q * dt
        assert np.allclose([st.phi, st.theta], xg) and np.allclose([[st.p11, st.p12], [st.p12, st.p22]], Pg)
        # with the manoeuvre reference (a residual acceleration in heading axes and its PSD)
        res = (RNG.uniform(-3, 3), RNG.uniform(-3, 3), 0.0) if RNG.uniform() < 0.7 else (0.0, 0.0, 0.0)
        extra = RNG.uniform(0.0, 0.5)
        z = s1.h(xg, u, res) + RNG.normal(0, 0.5, 3)
        st.correct(z[0], z[1], z[2], *u, dt, True, True, True, res[0], res[1], extra)
        xm, Pm, _, _ = ekf.matrix_update(xg, Pg, z - s1.h(xg, u, res), s1.C(xg, u, res), s1.R(u, cfg, dt, extra, xg[1]))
        assert np.allclose([st.phi, st.theta], xm, atol=1e-12)
        assert np.allclose([[st.p11, st.p12], [st.p12, st.p22]], Pm, atol=1e-15)


def test_measurement_noise_grows_with_the_modelled_centripetal_acceleration():
    """R's manoeuvre part: (k |ω × v_b|)² as a PSD over the model-error time, not the roll rate
    about the velocity (which accelerates nothing), plus the GPS residual's PSD."""
    cfg = AttitudeConfig(accel_noise_mps2=0.0, model_error_psd_m2ps3=0.0, pitch_rate_penalty=0.0,
                         turn_model_error=0.1, model_error_time_s=0.5, velocity_direction_sd_rad=0.0)
    va, q, dt = 20.0, 0.5, 0.02
    r = s1.R([0.0, q, 0.0, va], cfg, dt)
    assert r[1, 1] == pytest.approx(2 * 0.5 * (0.1 * q * va) ** 2 / dt)
    assert s1.R([1.0, 0.0, 0.0, va], cfg, dt)[1, 1] == pytest.approx(0.0)  # roll about v_b = Va[1, 0, 0]
    assert s1.R([0.0, 0.0, 0.0, va], cfg, dt, extra_psd=0.3)[2, 2] == pytest.approx(0.3 / dt)


def test_measurement_noise_of_the_unknown_air_velocity_direction():
    """The air velocity's direction in body axes (α, β) known to ±δ: ω × Va[0, δβ, δα] =
    Va[q δα − r δβ, −p δα, p δβ], each axis's variance as a PSD over the model-error time.
    A roll rate (turn entry, reversal) reaches y and z at once, before any GPS residual can."""
    d, tau, va, dt = 0.12, 0.4, 25.0, 0.02
    cfg = AttitudeConfig(accel_noise_mps2=0.0, model_error_psd_m2ps3=0.0, pitch_rate_penalty=0.0,
                         turn_model_error=0.0, model_error_time_s=tau, velocity_direction_sd_rad=d)
    k = 2.0 * tau * d * d / dt
    r = s1.R([1.0, 0.0, 0.0, va], cfg, dt)
    assert r[0, 0] == pytest.approx(0.0)
    assert r[1, 1] == pytest.approx(k * va * va) and r[2, 2] == pytest.approx(k * va * va)
    r = s1.R([0.0, 0.6, 0.8, va], cfg, dt)
    assert r[0, 0] == pytest.approx(k * va * va) and r[1, 1] == pytest.approx(0.0)
    # the float stage uses the same R (its manoeuvre share: the larger of the x and the y/z part)
    st = s1.AttitudeStage(cfg)
    st.initialise(0.3, 0.05, 0.05)
    st.correct(0.0, -3.0, -9.0, 1.0, 0.2, 0.1, va, dt)
    assert st.manoeuvre_var == pytest.approx(k * va * va)


def test_eq26_penalty_is_nonnegative_and_grows_with_abs_q():
    cfg = AttitudeConfig(accel_noise_mps2=0.5, pitch_rate_penalty=5.0, model_error_psd_m2ps3=0.0, turn_model_error=0.0,
                         velocity_direction_sd_rad=0.0)
    r0 = s1.R([0, 0.0, 0, 15], cfg, 0.01)[0, 0]
    assert r0 == pytest.approx(0.25)
    for q in (-2.0, -0.3, 0.3, 2.0):
        rq = s1.R([0, q, 0, 15], cfg, 0.01)
        assert rq[0, 0] == pytest.approx(0.25 + 5.0 * abs(q)) and rq[1, 1] == pytest.approx(0.25)
    # the model-error PSD makes R per sample scale with the rate
    cfg = AttitudeConfig(accel_noise_mps2=0.0, model_error_psd_m2ps3=0.2, turn_model_error=0.0)
    assert s1.R([0, 0, 0, 15], cfg, 0.01)[1, 1] == pytest.approx(20.0)
    assert s1.R([0, 0, 0, 15], cfg, 0.002)[1, 1] == pytest.approx(100.0)
    # the printed R_x0 − τ q would be negative here
    assert 0.25 - 5.0 * 2.0 < 0


def test_heading_float_stage_equals_generic_filter_with_handed_down_variance():
    cfg = HeadingConfig(normalise_field=False)
    b0 = np.array([0.2, 0.03, 0.42])
    for _ in range(50):
        st = s2.HeadingStage(cfg)
        st.gate = 1e12
        psi = RNG.uniform(-math.pi, math.pi)
        st.initialise(psi, 0.2)
        phi, theta = RNG.uniform(-1, 1), RNG.uniform(-0.6, 0.6)
        Patt = np.array([[0.004, 0.001], [0.001, 0.003]])
        x = np.array([psi])
        u = np.array([phi, theta, 0.0, 0.0])
        z = s2.h(x + 0.1, u, b0) + RNG.normal(0, 0.01, 3)
        st.correct_mag(z, b0, phi, theta, Patt[0, 0], Patt[0, 1], Patt[1, 1])
        J = s2.input_jacobian(x, u, b0)
        R = np.diag(cfg.mag_noise_gauss**2 + np.einsum("ij,jk,ik->i", J, Patt, J))
        xm, Pm, _, _ = ekf.matrix_update(x, np.array([[0.04]]), z - s2.h(x, u, b0), s2.C(x, u, b0), R)
        assert st.psi == pytest.approx(wrap_pi(xm[0]), abs=1e-12)
        assert st.pp == pytest.approx(Pm[0, 0], rel=1e-9)


def test_altitude_stage_equals_generic_filter():
    st = AltitudeStage(AltitudeConfig())
    st.initialise(500.0, 0.0, 0.5, 30.0)
    x = np.array([500.0, 0.0, 0.0])
    P = np.diag([0.25, 1.0, 900.0])
    Q = np.diag([0.0, st.qv, st.qb])
    A = np.array([[0.0, 1, 0], [0, 0, 0], [0, 0, 0]])
    assert np.allclose(ekf.discrete_transition(A, 0.05), F(0.05))  # the model the stage unrolls
    t = 0.0
    for k in range(200):
        t += 0.05
        st.predict_to(t)
        x, P = ekf.predict(x, P, lambda xx: A @ xx, lambda xx: A, Q, 0.05, form="ad")
        baro = k % 5 != 0
        z = 510.0 + RNG.normal(0, 0.5) if baro else 500.0 + RNG.normal(0, 3)
        c = np.array(C_BARO if baro else C_GPS)
        r = 0.25 if baro else 9.0
        st.update(z, r, baro)
        x, P, _, _ = ekf.scalar_update(x, P, z - c @ x, c, r)
        assert np.allclose([st.h, st.v, st.b], x, atol=1e-9)
        assert np.allclose(st.matrix(), P, atol=1e-9)
    assert abs(st.b - 10.0) < 3.0  # GPS taught the baro bias


def test_navigation_sequential_equals_matrix_update():
    cfg = NavigationConfig()
    for _ in range(20):
        a, b = NavigationStage(cfg), NavigationStage(cfg)
        x0 = [10.0, -5.0, 15.0, RNG.uniform(-3, 3), 2.0, -1.0]
        for st in (a, b):
            st.initialise(*x0, (3, 3, 1, 0.3, 4, 4))
        rows = lambda st: st.gps_rows(12.0, -4.0, 14.5, x0[3] + 0.05, 2.0, 0.2) + st.wind_rows(  # noqa: E731
            16.0, 0.3, x0[3] - 0.2, 0.05, True, True)
        a.correct(rows(a), sequential=True)
        b.correct(rows(b), sequential=False)
        assert np.allclose(a.x, b.x, atol=1e-9) and np.allclose(a.P, b.P, atol=1e-9)


def test_attitude_predict_keeps_covariance_psd_at_long_dt():
    """1 Hz tlog IMU at high rates: the first-order P + (AP + PAᵀ) dt went
    indefinite (a σ² < 0 crashed the heading stage downstream)."""
    st = s1.AttitudeStage(AttitudeConfig())
    for _ in range(200):
        st.initialise(RNG.uniform(-1.2, 1.2), RNG.uniform(-1.3, 1.3), RNG.uniform(0.01, 0.5))
        st.p12 = RNG.uniform(-0.9, 0.9) * st.p11
        st.predict(*RNG.uniform(-4, 4, 3), RNG.uniform(0.5, 1.5))
        assert st.p11 > 0 and st.p22 > 0 and st.p11 * st.p22 >= st.p12**2 * (1 - 1e-12)


def test_stage1_roll_wraps_with_wrap_pi():
    """Stage 1 wraps roll with :func:`wrap_pi` (its hot paths test the range inline and
    call it only on a wrap): initialise, a predict across ±π and a large step agree with it."""
    st = s1.AttitudeStage(AttitudeConfig())
    st.initialise(7.0, 0.0, 0.1)
    assert st.phi == wrap_pi(7.0)
    for phi0, rate, dt in ((3.1, 2.0, 0.05), (-3.1, -2.0, 0.05), (0.0, 50.0, 0.2), (math.pi, 0.0, 0.01)):
        st.initialise(phi0, 0.0, 0.1)
        st.predict(rate, 0.0, 0.0, dt)
        assert -math.pi < st.phi <= math.pi
        assert st.phi == pytest.approx(wrap_pi(phi0 + rate * dt), abs=1e-12)
