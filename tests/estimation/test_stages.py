"""Each stage alone on data generated from its own exact model: noise-free →
the error converges to ~0; noisy → the normalised innovation squared is
consistent with its chi-square distribution over a long run."""

import math

import numpy as np
import pytest

from mavekf.constants import wrap_pi
from mavekf.estimation import attitude_stage as s1
from mavekf.estimation import heading_stage as s2
from mavekf.estimation import navigation_stage as s3
from mavekf.estimation.settings import AttitudeConfig, HeadingConfig, NavigationConfig

DT = 0.01


def _nis_bounds(n, dof):
    """~99.9 % two-sided bounds of the mean NIS (normal approximation of χ²)."""
    half = 3.3 * math.sqrt(2.0 * dof / n)
    return dof - half * 1.0, dof + half * 1.0


def _inputs1(t):
    return np.array([0.3 * math.sin(0.7 * t), 0.2 * math.sin(0.3 * t + 1), 0.25 * math.cos(0.5 * t), 16.0])


@pytest.mark.parametrize("noisy", [False, True])
def test_stage1_own_model(noisy):
    rng = np.random.default_rng(3)
    # noise-free: white-noise R only, so the gain is high and the error
    # vanishes quickly; noisy: the defaults (model-error PSD included)
    cfg = AttitudeConfig(gate_chi2=1e9) if noisy else AttitudeConfig(gate_chi2=1e9, model_error_psd_m2ps3=0.0)
    st = s1.AttitudeStage(cfg)
    x = np.array([0.4, 0.1])
    st.initialise(x[0] + 0.09, x[1] - 0.09, 0.1)  # 5° off
    qn = math.sqrt(cfg.process_psd_rad2ps * DT) if noisy else 0.0
    nis = []
    for k in range(int(60 / DT)):
        u = _inputs1(k * DT)
        x = x + s1.f(x, u) * DT + rng.normal(0, qn, 2)
        st.predict(u[0], u[1], u[2], DT)
        R = s1.R(u, cfg, DT)
        z = s1.h(x, u) + (rng.normal(0, 1, 3) * np.sqrt(np.diag(R)) if noisy else 0.0)
        xe = np.array([st.phi, st.theta])
        P = np.array([[st.p11, st.p12], [st.p12, st.p22]])
        C = s1.C(xe, u)
        y = z - s1.h(xe, u)
        if k * DT > 10:
            nis.append(float(y @ np.linalg.solve(C @ P @ C.T + R, y)))
        st.correct(z[0], z[1], z[2], *u, DT)
    err = np.degrees(np.abs(np.array([st.phi, st.theta]) - x))
    if noisy:
        lo, hi = _nis_bounds(len(nis), 3)
        assert lo < np.mean(nis) < hi, np.mean(nis)
        assert np.all(err < 4 * np.degrees(np.sqrt([st.p11, st.p22])))
    else:
        assert np.all(err < 1e-3), err


@pytest.mark.parametrize("noisy", [False, True])
def test_stage2_own_model(noisy):
    rng = np.random.default_rng(4)
    cfg = HeadingConfig(gate_chi2=1e9, normalise_field=False)
    st = s2.HeadingStage(cfg)
    b0 = np.array([0.2, 0.02, 0.43])
    psi = 2.5
    st.initialise(psi - 0.3, 0.4)
    qn = math.sqrt(cfg.process_psd_rad2ps * DT) if noisy else 0.0
    nis, jumps = [], []
    last = st.psi
    for k in range(int(60 / DT)):
        t = k * DT
        phi, theta = 0.5 * math.sin(0.2 * t), 0.1 * math.cos(0.3 * t)
        q, r = 0.05 * math.sin(t), 0.3  # keeps turning: ψ wraps through ±180° ~3 times
        u = np.array([phi, theta, q, r])
        pd = s2.f([psi], u)[0]
        psi = wrap_pi(psi + pd * DT + rng.normal(0, qn))
        st.predict(pd, DT)
        if k % 2 == 0:
            z = s2.h([psi], u, b0) + (rng.normal(0, cfg.mag_noise_gauss, 3) if noisy else 0.0)
            C = s2.C([st.psi], u, b0)
            y = z - s2.h([st.psi], u, b0)
            S = st.pp * C @ C.T + np.eye(3) * cfg.mag_noise_gauss**2
            if t > 10:
                nis.append(float(y @ np.linalg.solve(S, y)))
            st.correct_mag(z, b0, phi, theta, 0.0, 0.0, 0.0)
        jumps.append(abs(wrap_pi(st.psi - last)))
        last = st.psi
        assert -math.pi < st.psi <= math.pi
    err = abs(wrap_pi(st.psi - psi))
    assert max(jumps[100:]) < 0.05  # no jump at the ±180° crossings
    if noisy:
        lo, hi = _nis_bounds(len(nis), 3)
        assert lo < np.mean(nis) < hi, np.mean(nis)
        assert err < 4 * math.sqrt(st.pp)
    else:
        assert err < 1e-5


def _u3(t):
    # Va, q, r, φ, θ, ψ: a slow S-turn so that χ wraps through ±180°
    phi = 0.35 * math.sin(0.05 * t)
    return 16.0, 0.0, 0.0, phi, 0.0, 0.0


@pytest.mark.parametrize("noisy", [False, True])
def test_stage3_own_model(noisy):
    rng = np.random.default_rng(5)
    cfg = NavigationConfig(gate_chi2=1e9, wind_psd_m2ps3=0.01)
    st = s3.NavigationStage(cfg)
    Qd = np.diag(np.diag(st.Qd))
    x = np.array([0.0, 0.0, 18.0, 3.0, 3.0, -2.0])
    st.initialise(5.0, -5.0, 17.0, 2.9, 0.0, 0.0, (5, 5, 1, 0.3, 4, 4))
    nis, jumps, chis = [], [], []
    last = st.x[3]
    sd_pos, sd_v, sd_w = 1.5, 0.2, 0.5
    for k in range(int(200 / DT)):
        t = k * DT
        va, _, _, phi, _, _ = _u3(t)
        psi = x[3] - 0.15  # heading follows the course with a crab angle
        pd = 9.80665 * math.tan(phi) / va
        u = np.array([va, pd, 0.0, 0.0, 0.0, psi])  # psidot(u) == pd with φ=θ=0 in the ψ' formula
        fx = s3.f(x, u)
        fx[3] = 9.80665 / max(x[2], 1.0) * math.tan(phi) * math.cos(x[3] - psi)
        x = x + fx * DT
        if noisy:
            x = x + rng.normal(0, 1, 6) * np.sqrt(np.diag(Qd) * DT)
        x[3] = wrap_pi(x[3])
        chis.append(x[3])
        if k % 2 == 0:
            st.predict_state(2 * DT, va, phi, psi, pd)
        if k % 10 == 0:
            st.predict_covariance(va, phi, psi, pd)
        if k % 20 == 10:
            st.predict_covariance(va, phi, psi, pd)
            xe = np.array(st.x)
            nz = (lambda s: rng.normal(0, s)) if noisy else (lambda s: 0.0)
            zw = s3.h_wind(x, u) + np.array([nz(sd_w), nz(sd_w)])
            hw = s3.h_wind(xe, u)
            cw = s3.C_wind(xe, u)
            rows = [
                ("n", x[0] + nz(sd_pos) - xe[0], np.eye(6)[0], sd_pos**2, False),
                ("e", x[1] + nz(sd_pos) - xe[1], np.eye(6)[1], sd_pos**2, False),
                ("v", x[2] + nz(sd_v) - xe[2], np.eye(6)[2], sd_v**2, False),
                ("c", wrap_pi(x[3] + nz(sd_v / x[2]) - xe[3]), np.eye(6)[3], (sd_v / x[2]) ** 2, True),
                ("wn", zw[0] - hw[0], cw[0], sd_w**2, False),
                ("we", zw[1] - hw[1], cw[1], sd_w**2, False),
            ]
            C = np.array([r[2] for r in rows])
            y = np.array([r[1] for r in rows])
            S = C @ st.P @ C.T + np.diag([r[3] for r in rows])
            if t > 40:
                nis.append(float(y @ np.linalg.solve(S, y)))
            st.correct(rows, sequential=False)
        jumps.append(abs(wrap_pi(st.x[3] - last)))
        last = st.x[3]
    assert max(chis) > 3.0 and min(chis) < -3.0  # the course did cross ±180°
    assert max(jumps[200:]) < (0.5 if noisy else 0.1)  # corrections, never a 2π jump
    err = np.array(st.x) - x
    err[3] = wrap_pi(err[3])
    if noisy:
        lo, hi = _nis_bounds(len(nis), 6)
        assert lo < np.mean(nis) < hi, np.mean(nis)
        assert abs(err[4]) < 1.0 and abs(err[5]) < 1.0
    else:
        assert np.all(np.abs(err) < [0.5, 0.5, 0.05, 0.005, 0.05, 0.05]), err


@pytest.mark.parametrize("seed", range(4))
def test_stage1_tilt_reference_in_floats_is_the_machinery_update(seed):
    """AttitudeStage.correct_tilt (two scalar updates unrolled in floats) against
    ekf.scalar_update on the same rows, gated rows included."""
    from mavekf.estimation.ekf import scalar_update

    rng = np.random.default_rng(seed)
    cfg = AttitudeConfig(gate_chi2=9.0)
    for _ in range(50):
        st = s1.AttitudeStage(cfg)
        st.initialise(rng.uniform(-1, 1), rng.uniform(-0.5, 0.5), rng.uniform(0.005, 0.2))
        st.p12 = 0.5 * math.sqrt(st.p11 * st.p22) * rng.uniform(-1, 1)
        phi0, theta0 = st.phi, st.theta
        yx, yy = rng.normal(0, 2, 2)
        jxp, jxt, jyp = rng.normal(0, 10, 3)
        rx, ry = rng.uniform(0.05, 4.0, 2)
        d, P = np.zeros(2), np.array([[st.p11, st.p12], [st.p12, st.p22]])
        n_ok = 0
        for c, y0, rr in ((np.array([jxp, jxt]), yx, rx), (np.array([jyp, 0.0]), yy, ry)):
            d, P, _, ok = scalar_update(d, P, y0 - float(c @ d), c, rr, cfg.gate_chi2)
            n_ok += ok
        rejected0 = st.rejected
        assert st.correct_tilt(yx, yy, jxp, jxt, jyp, rx, ry) == n_ok
        assert st.rejected - rejected0 == 2 - n_ok
        assert (st.dphi, st.dtheta) == pytest.approx(tuple(d), rel=1e-9, abs=1e-15)
        assert st.phi == pytest.approx(wrap_pi(phi0 + d[0]), abs=1e-12)
        assert st.theta == pytest.approx(theta0 + d[1], abs=1e-12)
        assert (st.p11, st.p12, st.p22) == pytest.approx((P[0, 0], P[0, 1], P[1, 1]), rel=1e-9, abs=1e-18)
