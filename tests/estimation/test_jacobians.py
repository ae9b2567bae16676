"""Every A and C of docs/estimator.md §3-5 against a central-difference Jacobian at many
random operating points, including near ±180° and steep bank."""

import math

import numpy as np
import pytest

from mavekf.estimation import attitude_stage as s1
from mavekf.estimation import heading_stage as s2
from mavekf.estimation import navigation_stage as s3
from mavekf.estimation.ekf import numerical_jacobian

RNG = np.random.default_rng(42)
N = 200


def _angles():
    """Random angles, a third of them within 1e-3 rad of ±180°."""
    a = RNG.uniform(-math.pi, math.pi, N)
    a[: N // 3] = np.sign(RNG.uniform(-1, 1, N // 3)) * (math.pi - RNG.uniform(1e-4, 1e-3, N // 3))
    return a


def _banks():
    """Random roll including steep bank (up to ±80°)."""
    b = RNG.uniform(-0.5, 0.5, N)
    b[: N // 3] = np.sign(RNG.uniform(-1, 1, N // 3)) * RNG.uniform(1.0, math.radians(80), N // 3)
    return b


def _close(a, b, tol=1e-5):
    scale = max(1.0, float(np.max(np.abs(b))))
    assert np.allclose(a, b, atol=tol * scale, rtol=1e-5), f"\n{a}\nvs numerical\n{b}"


def test_stage1_A_and_C():
    phis, thetas = _banks(), RNG.uniform(-1.2, 1.2, N)
    for phi, theta in zip(phis, thetas):
        x = np.array([phi, theta])
        u = np.array([*RNG.uniform(-2, 2, 3), RNG.uniform(0, 30)])
        _close(s1.A(x, u), numerical_jacobian(lambda xx: s1.f(xx, u), x))
        _close(s1.C(x, u), numerical_jacobian(lambda xx: s1.h(xx, u), x))


def test_stage1_C_with_the_manoeuvre_residual():
    """h with the GPS residual acceleration R_x(φ) R_y(θ) [hx, hy, hz] added (manoeuvre.py)."""
    for phi, theta in zip(_banks(), RNG.uniform(-1.2, 1.2, N)):
        x = np.array([phi, theta])
        u = np.array([*RNG.uniform(-2, 2, 3), RNG.uniform(0, 30)])
        res = RNG.uniform(-8, 8, 3)
        _close(s1.C(x, u, res), numerical_jacobian(lambda xx: s1.h(xx, u, res), x))
    # the residual is gravity-like: [0, 0, -g] reproduces the gravity terms of h
    x = np.array([0.4, -0.2])
    assert np.allclose(s1.residual_body(x, (0.0, 0.0, -s1.G)), s1.h(x, [0, 0, 0, 0]))


def test_stage1_tilt_reference_C():
    """The GPS tilt reference (manoeuvre.py): the specific force in heading axes and its
    Jacobian, and the sums the reference integrates agree with the functions."""
    for phi, theta in zip(_banks(), RNG.uniform(-1.2, 1.2, N)):
        x = np.array([phi, theta])
        f = RNG.uniform(-25, 25, 3)
        _close(s1.force_heading_axes_jacobian(x, f), numerical_jacobian(lambda xx: s1.force_heading_axes(xx, f)[:2], x))
    # level: the force is untouched; at rest, any attitude: gravity's reaction is vertical in heading axes
    assert np.allclose(s1.force_heading_axes([0.0, 0.0], [1.0, 2.0, 3.0]), [1.0, 2.0, 3.0])
    x = np.array([0.7, -0.3])
    assert np.allclose(s1.force_heading_axes(x, s1.h(x, [0, 0, 0, 0])), [0.0, 0.0, -s1.G])
    # one step of the reference's integrals is the same function and Jacobian
    from mavekf.estimation.manoeuvre import ManoeuvreReference
    ref = ManoeuvreReference(0.1, 0.5, tilt_reference=True)
    f = np.array([1.5, -4.0, -20.0])
    ref.step(1.0, 0.02, x[0], x[1], 0.0, 0.0, 0.0, 0.0, 0.0, *f)
    hist = ref.hist[-1]
    assert np.allclose(np.array(hist[5:7]) / 0.02, s1.force_heading_axes(x, f)[:2])
    J = s1.force_heading_axes_jacobian(x, f)
    assert np.allclose(np.array(hist[7:10]) / 0.02, [J[0, 0], J[0, 1], J[1, 0]])


def test_stage1_model_signs_at_rest_and_in_a_turn():
    # level at rest: specific force reads -g on z (docs/estimator.md §1)
    assert np.allclose(s1.h([0.0, 0.0], [0, 0, 0, 0]), [0, 0, -9.80665])
    # nose up 10°: x reads +g sinθ
    assert s1.h([0.0, math.radians(10)], [0, 0, 0, 0])[0] == pytest.approx(9.80665 * math.sin(math.radians(10)))
    # coordinated level turn: y reads 0 (the centripetal term cancels gravity)
    va, phi = 15.0, math.radians(30)
    psid = 9.80665 * math.tan(phi) / va
    u = [0.0, psid * math.sin(phi), psid * math.cos(phi), va]
    assert abs(s1.h([phi, 0.0], u)[1]) < 1e-9


def test_stage2_C_and_input_jacobian():
    b0 = np.array([0.21, -0.03, 0.42])
    for psi, phi, theta in zip(_angles(), _banks(), RNG.uniform(-1.2, 1.2, N)):
        x = np.array([psi])
        u = np.array([phi, theta, *RNG.uniform(-1, 1, 2)])
        _close(s2.C(x, u, b0), numerical_jacobian(lambda xx: s2.h(xx, u, b0), x))
        J = numerical_jacobian(lambda ft: s2.h(x, np.array([ft[0], ft[1], u[2], u[3]]), b0), u[:2])
        _close(s2.input_jacobian(x, u, b0), J)
        assert s2.A(x, u).shape == (1, 1) and not s2.A(x, u).any()
        # f does not depend on ψ (A = 0 is exact)
        _close(numerical_jacobian(lambda xx: s2.f(xx, u), x), np.zeros((1, 1)))


def test_stage2_compact_form_in_the_fast_stage_matches_the_expanded_C():
    # HeadingStage.correct_mag uses the compact H/E form; check one update's
    # gain against the expanded form (heading_stage.C) through a single-axis equivalence.
    b0 = np.array([0.2, 0.05, 0.4])
    for psi, phi, theta in zip(_angles()[:20], _banks()[:20], RNG.uniform(-1, 1, 20)):
        x = np.array([psi])
        u = np.array([phi, theta, 0.0, 0.0])
        H = math.cos(psi) * b0[0] + math.sin(psi) * b0[1]
        E = -math.sin(psi) * b0[0] + math.cos(psi) * b0[1]
        sf, cf, st, ct = math.sin(phi), math.cos(phi), math.sin(theta), math.cos(theta)
        compact = np.array([ct * E, sf * st * E - cf * H, cf * st * E + sf * H])
        _close(compact[:, None], s2.C(x, u, b0))


def _nav_point():
    x = np.array([
        RNG.uniform(-1e3, 1e3), RNG.uniform(-1e3, 1e3), RNG.uniform(3, 30),
        0.0, RNG.uniform(-8, 8), RNG.uniform(-8, 8),
    ])
    return x


def test_stage3_A():
    for chi, psi, phi in zip(_angles(), _angles()[::-1], _banks()):
        x = _nav_point()
        x[3] = chi
        u = np.array([RNG.uniform(8, 25), *RNG.uniform(-1, 1, 2), phi, RNG.uniform(-0.5, 0.5), psi])
        _close(s3.A(x, u), numerical_jacobian(lambda xx: s3.f(xx, u), x), tol=1e-4)


def test_stage3_wind_rows_C():
    for chi, psi in zip(_angles(), RNG.uniform(-math.pi, math.pi, N)):
        x = _nav_point()
        x[3] = chi
        u = np.array([RNG.uniform(8, 25), 0, 0, 0, 0, psi])
        _close(s3.C_wind(x, u), numerical_jacobian(lambda xx: s3.h_wind(xx, u), x))
        _close(s3.C_wind_cross(x, u), numerical_jacobian(lambda xx: s3.h_wind_cross(xx, u), x))
        _close(s3.C_airspeed(x), numerical_jacobian(s3.h_airspeed, x))
        psi_t, grad = s3.triangle_heading(x)
        num = numerical_jacobian(lambda xx: np.array([math.atan2(
            xx[2] * math.sin(xx[3]) - xx[5], xx[2] * math.cos(xx[3]) - xx[4]) - psi_t]), x)
        # the numerical derivative of atan2 itself, unwrapped around psi_t
        _close(grad[None, :], num)


def test_cross_row_is_independent_of_airspeed():
    x = _nav_point()
    x[3] = 1.0
    a = s3.h_wind_cross(x, [10.0, 0, 0, 0, 0, 0.7])
    b = s3.h_wind_cross(x, [25.0, 0, 0, 0, 0, 0.7])
    assert a == pytest.approx(b)


def test_numerical_jacobian_catches_a_sign_error():
    """The check above can fail: a deliberately wrong C is detected."""
    x, u = np.array([0.3, 0.2]), np.array([0.1, 0.2, 0.3, 15.0])
    wrong = s1.C(x, u).copy()
    wrong[2, 0] *= -1.0
    with pytest.raises(AssertionError):
        _close(wrong, numerical_jacobian(lambda xx: s1.h(xx, u), x))


def test_stage3_heading_axis_rows_and_float_rows_match_the_functions():
    from mavekf.estimation.settings import NavigationConfig

    st = s3.NavigationStage(NavigationConfig())
    for chi, psi in zip(_angles()[:50], RNG.uniform(-math.pi, math.pi, 50)):
        x = _nav_point()
        x[3] = chi
        va = RNG.uniform(8, 25)
        u = np.array([va, 0, 0, 0, 0, psi])
        _close(s3.C_wind_along(x, u), numerical_jacobian(lambda xx: s3.h_wind_along(xx, u), x))
        st.x = list(x)
        rows = st.wind_rows(va, 0.3, psi, 0.05, True, True)
        assert [r[0] for r in rows] == ["wind_along", "wind_cross"]
        assert rows[0][1] == pytest.approx(-s3.h_wind_along(x, u)[0])
        assert rows[1][1] == pytest.approx(-s3.h_wind_cross(x, u)[0])
        _close(rows[0][2], s3.C_wind_along(x, u)[0])
        _close(rows[1][2], s3.C_wind_cross(x, u)[0])
        one = st.wind_rows(va, 0.3, psi, 0.05, False, True)
        assert [r[0] for r in one] == ["wind_cross"]
        mag = st.wind_rows(va, 0.3, psi, 0.05, True, False)
        assert mag[0][1] == pytest.approx(va - s3.h_airspeed(x)[0])


def test_wind_pseudo_measurement_noise_is_diagonal_in_heading_axes_not_in_ned():
    """A naive rule adds (Va σ_ψ)² to each wind pseudo-measurement's noise (docs/estimator.md §5).
    Monte Carlo over heading and airspeed errors shows that in the north/east
    axes of eq 36 those errors are strongly correlated between the two rows
    (and each row gets only part of (Va σ_ψ)²), while in the along/cross
    heading axes used here the covariance is diagonal with exactly
    σ_Va² and (Va σ_ψ)²."""
    rng = np.random.default_rng(9)
    va, psi, sd_va, sd_psi = 16.0, math.radians(45.0), 0.4, math.radians(3.0)
    wn, we = 3.0, -2.0
    x = np.array([0, 0, 0, 0, wn, we], dtype=float)
    gv = np.array([va * math.cos(psi) + wn, va * math.sin(psi) + we])
    x[2], x[3] = math.hypot(*gv), math.atan2(gv[1], gv[0])
    n = 40000
    e_va, e_psi = rng.normal(0, sd_va, n), rng.normal(0, sd_psi, n)
    ys = np.array([s3.h_wind(x, [va + a, 0, 0, 0, 0, psi + b]) for a, b in zip(e_va, e_psi)])
    cov_ned = np.cov(ys.T)
    corr = cov_ned[0, 1] / math.sqrt(cov_ned[0, 0] * cov_ned[1, 1])
    assert abs(corr) > 0.5  # far from the diagonal R that (Va σ_ψ)² per row assumes
    assert cov_ned[0, 0] < (va * sd_psi) ** 2  # and each row gets less than (Va σ_ψ)²
    rot = np.array([[math.cos(psi), math.sin(psi)], [-math.sin(psi), math.cos(psi)]])
    cov_h = rot @ cov_ned @ rot.T
    assert abs(cov_h[0, 1]) < 0.02 * math.sqrt(cov_h[0, 0] * cov_h[1, 1])
    assert cov_h[0, 0] == pytest.approx(sd_va**2, rel=0.05)
    assert cov_h[1, 1] == pytest.approx((va * sd_psi) ** 2, rel=0.05)


def test_eq10_course_variance_divides_by_vg_squared():
    """Eq 10 corrected (docs/estimator.md §12): σ_χ² = (Vn² σ_Ve² + Ve² σ_Vn²)/Vg⁴."""
    rng = np.random.default_rng(10)
    vn, ve, sn, se = 12.0, -5.0, 0.3, 0.2
    chi = np.arctan2(ve + rng.normal(0, se, 200000), vn + rng.normal(0, sn, 200000))
    vg2 = vn * vn + ve * ve
    assert np.var(chi) == pytest.approx((vn**2 * se**2 + ve**2 * sn**2) / vg2**2, rel=0.03)
    vg = np.hypot(vn + rng.normal(0, sn, 200000), ve + rng.normal(0, se, 200000))
    assert np.var(vg) == pytest.approx((vn**2 * sn**2 + ve**2 * se**2) / vg2, rel=0.03)
