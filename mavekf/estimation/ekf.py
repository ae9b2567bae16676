"""Continuous-discrete extended Kalman filter machinery.

Reference: Guo et al., Control and Decision 35(10) 2020, eqs 15-20; Beard &
McLain, *Small Unmanned Aircraft*, §8.5 (continuous-discrete EKF); Bucy &
Joseph (1968) for the Joseph form; Bar-Shalom, Li & Kirubarajan, *Estimation
with Applications to Tracking and Navigation*, §5.4 (NIS gating).

Between measurements the state and covariance follow

    x' = f(x, u),        P' = A P + P Aᵀ + Q        (A = ∂f/∂x)

integrated either in N Euler sub-steps of dt/N, or with the discrete form
``Ad = I + A dt + A² dt²/2``, ``P ← Ad P Adᵀ + Q dt``. ``Q`` is the power
spectral density of a continuous white process noise, unit (state unit)²/s
(docs/estimator.md §2: the paper's ``Ts² Q`` form uses a per-step Q instead; we use the
rate-independent continuous one everywhere).

Each measurement (eq 17, with the printed P⁻¹ typo corrected):

    S = C P Cᵀ + R,   L = P Cᵀ S⁻¹,   x ← x + L (z − h(x))
    P ← (I − L C) P (I − L C)ᵀ + L R Lᵀ            (Joseph form)

The Joseph form stays symmetric positive semidefinite under rounding and for
a sub-optimal gain, where ``(I − L C) P`` does not. With diagonal R the paper
(eq 20) processes the axes one at a time as scalar updates, which needs no
inverse; :func:`scalar_update` does that, :func:`matrix_update` the full form.

Gating: the normalised innovation squared ``ε = yᵀ S⁻¹ y`` of a consistent
filter is χ²-distributed with dim(y) degrees of freedom; a measurement with
ε above the gate is rejected (and counted by the caller).

Angles: innovations of angle measurements go through :func:`wrap_pi` so a
course of +179° against a prediction of −179° is a 2° innovation, not 358°.

The hot-path stages (1, 2 and the altitude stage) use hand-unrolled float
versions of the same formulas; ``tests/estimation`` checks them against the
functions here.
"""

from __future__ import annotations

import math
from typing import Callable, Optional, Sequence

import numpy as np

from ..constants import wrap_pi


def symmetrise(P: np.ndarray) -> np.ndarray:
    return 0.5 * (P + P.T)


def discrete_transition(A: np.ndarray, dt: float) -> np.ndarray:
    """``Ad = I + A dt + A² dt² / 2`` (second-order matrix exponential)."""
    Adt = A * dt
    return np.eye(A.shape[0]) + Adt + 0.5 * (Adt @ Adt)


def predict(
    x: np.ndarray,
    P: np.ndarray,
    f: Callable[[np.ndarray], np.ndarray],
    jac: Callable[[np.ndarray], np.ndarray],
    Q: np.ndarray,
    dt: float,
    substeps: int = 1,
    form: str = "substep",
    angle_states: Sequence[int] = (),
) -> tuple[np.ndarray, np.ndarray]:
    """Propagate (x, P) over ``dt``; ``f(x)`` and ``jac(x)`` close over u.

    ``form="substep"``: N Euler steps of x' = f and P' = AP + PAᵀ + Q.
    ``form="ad"``: per sub-step ``P ← Ad P Adᵀ + Q h`` with the second-order
    Ad (more accurate for the same N)."""
    if not (dt > 0.0) or not math.isfinite(dt):
        raise ValueError(f"predict: dt must be positive and finite, got {dt}")
    n = max(1, int(substeps))
    h = dt / n
    x = np.array(x, dtype=float)
    P = np.array(P, dtype=float)
    for _ in range(n):
        A = jac(x)
        if form == "ad":
            Ad = discrete_transition(A, h)
            P = Ad @ P @ Ad.T + Q * h
        elif form == "substep":
            P = P + (A @ P + P @ A.T + Q) * h
        else:
            raise ValueError(f"predict: unknown form {form!r}")
        x = x + f(x) * h
        for i in angle_states:
            x[i] = wrap_pi(x[i])
    return x, symmetrise(P)


def scalar_update(
    x: np.ndarray,
    P: np.ndarray,
    innovation: float,
    c: np.ndarray,
    r: float,
    gate: Optional[float] = None,
    angle_states: Sequence[int] = (),
) -> tuple[np.ndarray, np.ndarray, float, bool]:
    """One scalar measurement (eq 20): returns (x, P, nis, accepted).

    ``innovation`` = z − h(x) (already wrapped for angles), ``c`` the row
    ∂h/∂x, ``r`` the variance. Joseph-form covariance."""
    c = np.asarray(c, dtype=float)
    Pc = P @ c
    s = float(c @ Pc) + r
    if not (s > 0.0):
        return x, P, math.inf, False
    nis = innovation * innovation / s
    if gate is not None and nis > gate:
        return x, P, nis, False
    k = Pc / s
    x = x + k * innovation
    for i in angle_states:
        x[i] = wrap_pi(x[i])
    ikc = np.eye(len(x)) - np.outer(k, c)
    P = ikc @ P @ ikc.T + r * np.outer(k, k)
    return x, symmetrise(P), nis, True


def matrix_update(
    x: np.ndarray,
    P: np.ndarray,
    innovation: np.ndarray,
    C: np.ndarray,
    R: np.ndarray,
    gate: Optional[float] = None,
    angle_states: Sequence[int] = (),
) -> tuple[np.ndarray, np.ndarray, float, bool]:
    """Full-matrix update (eq 17), Joseph form; gate on the joint NIS."""
    y = np.asarray(innovation, dtype=float)
    PCt = P @ C.T
    S = C @ PCt + R
    try:
        Sinv_y = np.linalg.solve(S, y)
    except np.linalg.LinAlgError:
        return x, P, math.inf, False
    nis = float(y @ Sinv_y)
    if gate is not None and nis > gate:
        return x, P, nis, False
    L = np.linalg.solve(S, PCt.T).T  # P Cᵀ S⁻¹ (S symmetric)
    x = x + L @ y
    for i in angle_states:
        x[i] = wrap_pi(x[i])
    ilc = np.eye(len(x)) - L @ C
    P = ilc @ P @ ilc.T + L @ R @ L.T
    return x, symmetrise(P), nis, True


def numerical_jacobian(fun: Callable[[np.ndarray], np.ndarray], x: np.ndarray, eps: float = 1e-6) -> np.ndarray:
    """Central-difference Jacobian ∂fun/∂x (for the tests)."""
    x = np.asarray(x, dtype=float)
    f0 = np.atleast_1d(fun(x))
    J = np.zeros((f0.size, x.size))
    for j in range(x.size):
        d = np.zeros_like(x)
        d[j] = eps
        J[:, j] = (np.atleast_1d(fun(x + d)) - np.atleast_1d(fun(x - d))) / (2.0 * eps)
    return J
