"""The full-state filter's model (mavekf/estimation/ins/model.py): every
Jacobian against a central difference of the nonlinear function through the
error-state injection, at random states including steep banks, inverted
flight and headings near ±180°."""

import math

import numpy as np
import pytest

from mavekf.estimation.ekf import numerical_jacobian
from mavekf.estimation.ins import model as m
from mavekf.estimation.settings import G0

RNG = np.random.default_rng(7)
N = 60


def _random_state() -> m.Nominal:
    q = m.quat_normalise(tuple(RNG.normal(size=4)))  # any attitude, inverted included
    return m.Nominal(q=q, v=RNG.uniform(-30, 30, 3), p=RNG.uniform(-500, 500, 3),
                     bg=RNG.uniform(-0.02, 0.02, 3), ba=RNG.uniform(-0.3, 0.3, 3),
                     w=RNG.uniform(-10, 10, 2), bb=RNG.uniform(-20, 20), s=RNG.uniform(0.8, 1.2),
                     dm=RNG.uniform(-0.2, 0.2), kg=RNG.uniform(-0.05, 0.05, 3), md=RNG.uniform(-0.05, 0.05, 2))


def _wing_state() -> m.Nominal:
    """Flying forward (the sideslip model needs v_bx well away from 0)."""
    roll = RNG.uniform(-1.4, 1.4)
    pitch = RNG.uniform(-0.6, 0.6)
    yaw = RNG.choice([RNG.uniform(-math.pi, math.pi), math.pi - 1e-4, -math.pi + 1e-4])
    q = m.quat_from_euler(roll, pitch, yaw)
    w = RNG.uniform(-8, 8, 2)
    va = RNG.uniform(12, 30)
    body = np.array([va, RNG.uniform(-2, 2), RNG.uniform(-2, 2)])
    air = m.rotation_matrix(q) @ body
    v = air + np.array([w[0], w[1], 0.0])
    return m.Nominal(q=q, v=v, p=RNG.uniform(-500, 500, 3), w=w, s=RNG.uniform(0.8, 1.2), dm=RNG.uniform(-0.2, 0.2))


def _through_error(fun, x):
    """fun(x ⊕ δx) as a function of δx (numerical-derivative helper)."""
    def g(dx):
        y = x.copy()
        m.inject(y, dx)
        return np.atleast_1d(fun(y))
    return g


def _check(H, fun, x, tol=1e-5, wrap=False):
    g = _through_error(fun, x)
    if wrap:  # angles: difference around the nominal value, wrapped
        y0 = g(np.zeros(m.N_STATES))
        g2 = g

        def g(dx):  # noqa: F811
            d = g2(dx) - y0
            return (d + math.pi) % (2 * math.pi) - math.pi
    J = numerical_jacobian(g, np.zeros(m.N_STATES), eps=1e-6)
    H = np.atleast_2d(H)
    scale = max(1.0, float(np.max(np.abs(J))))
    assert np.allclose(H, J, atol=tol * scale, rtol=1e-4), f"\n{H}\nvs numerical\n{J}"


def test_quaternion_helpers():
    for _ in range(N):
        r = RNG.uniform(-3, 3, 3)
        assert np.allclose(m.quat_log(m.quat_exp(*r)), r, atol=1e-9) or np.linalg.norm(r) > math.pi
        roll, pitch, yaw = RNG.uniform(-3, 3), RNG.uniform(-1.5, 1.5), RNG.uniform(-3, 3)
        e = m.euler(m.quat_from_euler(roll, pitch, yaw))
        assert np.allclose(e, (roll, pitch, yaw), atol=1e-9)
    # body x axis of a 90° yaw points east
    R = m.rotation_matrix(m.quat_from_euler(0, 0, math.pi / 2))
    assert np.allclose(R @ [1, 0, 0], [0, 1, 0], atol=1e-12)


def test_transition_matches_the_strapdown_step():
    """F against the numerical derivative of δx ↦ f(x ⊕ δx) ⊖ f(x): one
    step of 10 ms at rates up to 3 rad/s and 3 g."""
    dt = 0.01
    for _ in range(N):
        x = _random_state()
        dang = RNG.uniform(-3, 3, 3) * dt
        dvel = (RNG.uniform(-30, 30, 3)) * dt

        def step(dx):
            y = x.copy()
            m.inject(y, dx)
            m.predict_nominal(y, dang, dvel, dt)
            ref = x.copy()
            m.predict_nominal(ref, dang, dvel, dt)
            return m.difference(y, ref)

        J = numerical_jacobian(step, np.zeros(m.N_STATES), eps=1e-6)
        F = m.transition(x, dang, dvel, dt)
        # first order in the step's rotation: the residual is O((ω dt)²) ≈ 1e-3 of the entries
        assert np.allclose(F, J, atol=2e-5, rtol=2e-3), np.max(np.abs(F - J))


def test_strapdown_at_rest_and_in_a_coordinated_turn():
    x = m.Nominal()
    dt = 0.01
    for _ in range(100):  # level at rest: the accelerometer reads -g on z
        m.predict_nominal(x, (0, 0, 0), (0, 0, -G0 * dt), dt)
    assert np.allclose(x.v, 0, atol=1e-12) and np.allclose(x.p, 0, atol=1e-12)
    # coordinated level turn at 20 m/s, 30° bank: the velocity turns at g tanφ / V
    phi, V = math.radians(30), 20.0
    psid = G0 * math.tan(phi) / V
    x = m.Nominal(q=m.quat_from_euler(phi, 0, 0), v=(V, 0, 0))
    w_body = np.array([0, math.sin(phi), math.cos(phi)]) * psid
    f_body = np.array([0, 0, -G0 / math.cos(phi)])
    T = 2 * math.pi / psid
    n = int(T / dt)
    for _ in range(n):
        m.predict_nominal(x, w_body * dt, f_body * dt, dt)
    # a full circle: back where it started, in position and velocity (to the integration error)
    assert np.hypot(*x.p[:2]) < 0.02 * V * T / (2 * math.pi) * 2
    assert np.allclose(x.v, (V, 0, 0), atol=0.05 * V)
    assert abs(x.p[2]) < 0.5


@pytest.mark.parametrize("axis", [0, 1])
def test_gps_rows(axis):
    for _ in range(10):
        x = _random_state()
        _check(m.h_gps_position(x, axis)[1], lambda y: m.h_gps_position(y, axis)[0], x)
        _check(m.h_gps_velocity(x, axis)[1], lambda y: m.h_gps_velocity(y, axis)[0], x)
        _check(m.h_wind(x, axis)[1], lambda y: m.h_wind(y, axis)[0], x)


def test_gps_antenna_rows():
    """The lever arm's five rows (position, velocity, height of an antenna
    off the IMU) against a numerical derivative, the rate measured; with the
    antenna at the IMU they are h_gps's."""
    for _ in range(N):
        x = _random_state()
        r = RNG.uniform(-1.0, 1.0, 3)
        rate = RNG.uniform(-3.0, 3.0, 3)
        values, rows = m.h_gps_antenna(x, r, rate)
        for j in range(5):
            _check(rows[j], lambda y: m.h_gps_antenna(y, r, rate)[0][j], x)
    values, rows = m.h_gps_antenna(x, (0.0, 0.0, 0.0), rate)
    assert np.allclose(values, m.h_gps(x)) and all(np.array_equal(a, b) for a, b in zip(rows, m.GPS_ROWS))
    # a level wing rolling at 2 rad/s with its antenna 0.5 m right of the IMU: the antenna moves down at 1 m/s
    # (seen as no horizontal velocity), 0.5 m forward yawing at 1 rad/s: 0.5 m/s to the right (east, heading north)
    x = m.Nominal(q=m.quat_from_euler(0.0, 0.0, 0.0))
    assert np.allclose(m.h_gps_antenna(x, (0.0, 0.5, 0.0), (2.0, 0.0, 0.0))[0], (0.0, 0.5, 0.0, 0.0, 0.0))
    assert np.allclose(m.h_gps_antenna(x, (0.5, 0.0, -0.2), (0.0, 0.0, 1.0))[0], (0.5, 0.0, 0.0, 0.5, 0.2))


def test_height_and_baro_rows():
    for _ in range(10):
        x = _random_state()
        _check(m.h_height(x)[1], lambda y: m.h_height(y)[0], x)
        _check(m.h_baro(x)[1], lambda y: m.h_baro(y)[0], x)


def test_airspeed_row():
    for _ in range(N):
        x = _random_state()
        _check(m.h_airspeed(x)[1], lambda y: m.h_airspeed(y)[0], x)


def test_sideslip_row():
    for _ in range(N):
        x = _wing_state()
        _check(m.h_sideslip(x)[1], lambda y: m.h_sideslip(y)[0], x)
    # flying straight along the body axis in a crosswind: β = 0
    q = m.quat_from_euler(0.3, 0.1, 1.0)
    air = m.rotation_matrix(q) @ [20.0, 0, 0]
    x = m.Nominal(q=q, v=air + np.array([5.0, -3.0, 0.0]), w=(5.0, -3.0))
    assert abs(m.h_sideslip(x)[0]) < 1e-12


def test_mag_heading_row():
    for _ in range(N):
        x = _random_state()
        roll, pitch, _ = m.euler(x.q)
        if abs(pitch) > 1.3:
            continue  # heading undefined near vertical: not fused there
        _check(m.h_mag_heading(x)[1], lambda y: m.h_mag_heading(y)[0], x, wrap=True)


def test_mag_field_rows_and_heading_consistency():
    b0 = np.array([0.22, 0.05, -0.52])
    for _ in range(N):
        x = _random_state()
        _check(m.h_mag_field(x, b0)[1], lambda y: m.h_mag_field(y, b0)[0], x)
    # the tilt-compensated heading of the predicted field is the state's heading + dm
    for _ in range(N):
        x = _wing_state()
        mb, _ = m.h_mag_field(x, b0)
        decl = math.atan2(b0[1], b0[0])
        psi_m = m.tilt_compensated_heading(x.q, mb, decl)
        assert abs(math.remainder(psi_m - m.h_mag_heading(x)[0], 2 * math.pi)) < 1e-9
        # the yaw-only form the estimator fuses: same value, tilt columns zeroed
        x.md = list(RNG.uniform(-0.05, 0.05, 2))
        val, h = m.h_mag_yaw(x)
        val0, h0 = m.h_mag_heading(x)
        h0[0] = h0[1] = 0.0
        assert abs(math.remainder(val - val0, 2 * math.pi)) < 1e-12 and np.array_equal(h, h0)


def test_euler_jacobian():
    for _ in range(N):
        x = _wing_state()
        J = m.euler_jacobian(x.q)

        def e(dx):
            y = x.copy()
            m.inject(y, np.concatenate([dx, np.zeros(m.N_STATES - 3)]))
            d = np.array(m.euler(y.q)) - np.array(m.euler(x.q))
            return (d + math.pi) % (2 * math.pi) - math.pi

        _close = numerical_jacobian(e, np.zeros(3))
        assert np.allclose(J, _close, atol=1e-5)


def test_euler_sd_is_the_jacobian_form():
    for _ in range(N):
        x = _wing_state()
        A = RNG.normal(size=(3, 3)) * 0.05
        P3 = A @ A.T
        J = m.euler_jacobian(x.q)
        assert np.allclose(m.euler_sd(x.q, P3.tolist()), np.sqrt(np.diag(J @ P3 @ J.T)), rtol=1e-9)


def test_gps_group_is_its_rows():
    """h_gps, GPS_INDEX, GPS_SIGN and GPS_ROWS say the same as the scalar
    rows (each checked against a numerical derivative above)."""
    for _ in range(10):
        x = _random_state()
        vals = m.h_gps(x)
        single = [m.h_gps_position(x, 0), m.h_gps_position(x, 1), m.h_gps_velocity(x, 0), m.h_gps_velocity(x, 1),
                  m.h_height(x)]
        for j, (val, h) in enumerate(single):
            e = np.zeros(m.N_STATES)
            e[m.GPS_INDEX[j]] = m.GPS_SIGN[j]
            assert vals[j] == val and np.array_equal(h, e) and np.array_equal(m.GPS_ROWS[j], e)


@pytest.mark.parametrize("frozen, open_first", [((), False), ((m.SCALE,), False), ((m.SCALE,), True),
                                                ((m.SCALE, m.MAGOFF), True)])
def test_linear_group_equals_the_sequential_scalars(frozen, open_first):
    """InsFilter.linear_group (a GPS fix in one update) against the same
    rows fused one by one with InsFilter.scalar: the same covariance,
    correction and test ratios; and when one row fails its gate, None
    and nothing changed (the caller then goes one by one)."""
    from mavekf.estimation.ins.filter import InsFilter

    rng = np.random.default_rng(11)
    for _ in range(6):
        A = rng.normal(size=(m.N_STATES, m.N_STATES))
        P0 = A @ A.T + np.eye(m.N_STATES)
        r = tuple(rng.uniform(0.5, 3.0, 5))
        y = [0.4 * rng.normal() * math.sqrt(P0[i, i] + r[j]) for j, i in enumerate(m.GPS_INDEX)]
        h = rng.normal(size=m.N_STATES)
        fa, fb = (InsFilter(m.Nominal(), [1.0] * m.N_STATES) for _ in range(2))
        for f in (fa, fb):
            f.P = P0.copy()
            f.frozen = frozen
            if open_first:  # a group already holding a correction (y is then before it)
                assert f.scalar(0.1, h, 1.0, 1e9)[0]
        ratios = fa.linear_group(y, m.GPS_INDEX, m.GPS_SIGN, r, 25.0)
        seq = [fb.scalar(y[j], m.GPS_ROWS[j], r[j], 25.0) for j in range(5)]
        assert ratios is not None and all(ok for ok, _ in seq)
        assert np.allclose(ratios, [rt for _, rt in seq], rtol=1e-9)
        assert np.allclose(fa.P, fb.P, rtol=1e-9, atol=1e-10)
        assert np.allclose(fa._dx, fb._dx, rtol=1e-9, atol=1e-12)
        for i in frozen:
            assert fa._dx[i] == 0.0
        # the same, with the height 10σ off: None, nothing changed
        fc = InsFilter(m.Nominal(), [1.0] * m.N_STATES)
        fc.P = P0.copy()
        fc.frozen = frozen
        bad = list(y)
        bad[4] = 10.0 * math.sqrt(P0[m.POS + 2, m.POS + 2] + r[4])
        assert fc.linear_group(bad, m.GPS_INDEX, m.GPS_SIGN, r, 25.0) is None
        assert np.array_equal(fc.P, P0) and fc.commit().tolist() == [0.0] * m.N_STATES


@pytest.mark.parametrize("frozen, weight", [((), 0.0), ((m.SCALE,), 0.0), ((m.SCALE, m.MAGOFF), 0.0),
                                            ((m.SCALE,), 0.1), ((m.SCALE, m.MAGOFF), 0.5)])
def test_scalar_update_is_the_joseph_form_with_frozen_gains(frozen, weight):
    """InsFilter.scalar against the textbook: K = PHᵀ/S with the frozen
    ("consider") rows times the weight (0: zeroed), P ← (I − KH) P (I − KH)ᵀ
    + K R Kᵀ, and the correction K y; frozen states with no weight keep
    their value and variance."""
    from mavekf.estimation.ins.filter import InsFilter

    rng = np.random.default_rng(3)
    for _ in range(5):
        A = rng.normal(size=(m.N_STATES, m.N_STATES))
        P0 = A @ A.T + np.eye(m.N_STATES)
        h = rng.normal(size=m.N_STATES)
        r = 0.7
        f = InsFilter(m.Nominal(), [1.0] * m.N_STATES)
        f.P = P0.copy()
        y = 0.3 * math.sqrt(h @ P0 @ h + r)
        ok, _ = f.scalar(y, h, r, 25.0, frozen, weight)
        assert ok
        k = P0 @ h / (h @ P0 @ h + r)
        k[list(frozen)] *= weight
        IKH = np.eye(m.N_STATES) - np.outer(k, h)
        P1 = IKH @ P0 @ IKH.T + r * np.outer(k, k)
        assert np.allclose(f.P, P1, rtol=1e-10, atol=1e-10)
        assert np.allclose(f._dx, k * y, rtol=1e-12, atol=1e-14)
        for i in frozen:
            if weight == 0.0:
                assert math.isclose(f.P[i, i], P0[i, i], rel_tol=1e-14) and f._dx[i] == 0.0
            else:
                assert P0[i, i] > f.P[i, i] and f._dx[i] != 0.0


def test_attitude_and_sd_agree_with_euler_everywhere():
    """The estimate's one-pass Euler angles and σ against ``euler`` and the
    Jacobian form, over any attitude (inverted, near ±90° pitch)."""
    for k in range(N):
        q = m.quat_normalise(tuple(RNG.normal(size=4))) if k % 3 else m.quat_from_euler(
            RNG.uniform(-3, 3), math.copysign(math.pi / 2 - 10.0 ** -RNG.uniform(1, 4), RNG.normal()), RNG.uniform(-3, 3))
        A = RNG.normal(size=(3, 3)) * 0.05
        P3 = A @ A.T
        out = m.attitude_and_sd(q, P3.tolist())
        e = m.euler(q)
        assert np.allclose(out[:2], e[:2], atol=1e-9)
        assert abs(math.remainder(out[2] - e[2], 2 * math.pi)) < 1e-9
        J = m.euler_jacobian(q)
        assert np.allclose(out[3:], np.sqrt(np.diag(J @ P3 @ J.T)), rtol=1e-6)
