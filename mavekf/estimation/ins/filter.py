"""The error-state Kalman filter machinery: covariance prediction and
sequential scalar updates with gates. The model (what is predicted and
measured) is in :mod:`.model`; this module holds no physics.

Prediction
==========

The nominal state is integrated at every filter step (:meth:`InsFilter.predict`);
the covariance ``P ← F P Fᵀ + diag(Q)`` over accumulated steps
(:meth:`InsFilter.predict_covariance`: ``F`` of the summed delta angle and
velocity, from :func:`.model.transition` at the attitude of the interval's
start), at most ``ins.covariance_period_s`` or ``ins.covariance_max_angle_rad``
of rotation, and always before a fusion (:meth:`InsFilter.begin`). ``F``
differs from the identity in ten 3×3 blocks only; the product is done as two
dense 25×25 products in place anyway (numpy: ~2 µs each; the same product in
plain floats over ``F``'s blocks only measured 390 µs against numpy's 22 µs
for the whole prediction). ``P`` is re-symmetrised every 8th prediction (the
product is symmetric to a rounding error per step).

Sequential scalar updates
=========================

A group of scalar measurements taken at the same instant (a GPS fix: north,
east, height, two velocities) is fused one scalar at a time against the
*same* linearisation point, the standard sequential form: the error-state
correction ``δx`` is accumulated and each later innovation is taken
against it (``y = z − h(x̂) − H δx``), then injected once
(:meth:`InsFilter.commit`). Each scalar:

    S = H P Hᵀ + R,   test ratio = y² / (gate · S)   (≤ 1 passes)
    K = P Hᵀ / S,     δx += K y,    P ← P − K (P Hᵀ)ᵀ

``P − K S Kᵀ`` is the optimal-gain form of the Joseph update
``(I − K H) P (I − K H)ᵀ + K R Kᵀ`` (equal for the optimal K); it is
symmetric by construction, and a variance that a rounding error drives
non-positive is caught (:meth:`InsFilter.healthy`) and the covariance reset
rather than carried (tests check symmetry and positive definiteness over long
runs).

A measurement that fails its gate is not fused; the caller counts it by name.
"""

from __future__ import annotations

import math

import numpy as np

from . import model as m

_N_TRANSITION = len(m.TRANSITION_INDEX)


class InsFilter:
    """Nominal state ``x`` (:class:`.model.Nominal`) and error covariance ``P``."""

    def __init__(self, x: m.Nominal, sd0) -> None:
        self.x = x
        self.P = np.diag(np.square(np.asarray(sd0, dtype=float)))
        self._dx = np.zeros(m.N_STATES)
        self._dx_zero = True  # nothing accumulated in _dx (its products are then 0: skipped)
        self._F = np.eye(m.N_STATES)
        self._FT = self._F.T  # a view: follows F
        self._F_flat = self._F.reshape(-1)  # a view too
        self._FP = np.empty((m.N_STATES, m.N_STATES))
        self.frozen: tuple = ()
        """Consider states: no update moves them unless it says otherwise."""
        self._open = False
        self.n_updates = 0
        self.n_cov = 0
        """Covariance predictions made (one per accumulated interval)."""
        # the IMU deltas since the last covariance prediction, and the
        # attitude at the interval's start (module doc, Prediction)
        self._cq = x.q
        self._cacc = [0.0] * 6
        self._cdt = 0.0
        self.q1 = np.zeros(m.N_STATES)
        self.q3 = np.zeros(m.N_STATES)
        """Process noise: ``diag(Q) = q1·dt + q3·dt³`` over a prediction of ``dt``
        (:meth:`set_noise`)."""
        self._qd: dict = {}  # diag(Q) by dt (the intervals are multiples of the step: a few values)
        self._P_of_diag: object = None  # the P whose diagonal _diag views
        self._diag = np.empty(0)

    def set_noise(self, q1: np.ndarray, q3: np.ndarray) -> None:
        self.q1, self.q3 = q1, q3
        self._qd = {}

    # ------------------------------------------------------------ predict
    def predict(self, dang, dvel, dt: float, max_dt: float = 0.0, max_angle2: float = 0.0) -> bool:
        """Strapdown step of the nominal state; the step's IMU deltas are
        added to the covariance's interval (:meth:`predict_covariance`).
        True when that interval has reached ``max_dt`` or its rotation
        ``|Δθ|²`` exceeds ``max_angle2``: time to predict the covariance."""
        x = self.x
        if not self._cdt:
            self._cq = x.q
        c = self._cacc
        c[0] += dang[0]
        c[1] += dang[1]
        c[2] += dang[2]
        c[3] += dvel[0]
        c[4] += dvel[1]
        c[5] += dvel[2]
        cdt = self._cdt = self._cdt + dt
        m.predict_nominal(x, dang, dvel, dt)
        return cdt >= max_dt or c[0] * c[0] + c[1] * c[1] + c[2] * c[2] > max_angle2

    def predict_covariance(self) -> None:
        """``P ← F P Fᵀ + diag(Q)`` over the accumulated interval (nothing to
        do when it is empty): ``F`` of one step of the summed delta angle and
        velocity from the attitude at the interval's start (the biases and
        scales do not move within it: only a fusion moves them, and a fusion
        predicts the covariance first)."""
        dt = self._cdt
        if not dt:
            return
        c = self._cacc
        F = self._F  # the identity but at TRANSITION_INDEX (none on the diagonal), overwritten each time
        # (fromiter, then a flat assignment: half the cost of put() from a list)
        self._F_flat[m.TRANSITION_INDEX] = np.fromiter(
            m.transition_entries(self.x, (c[0], c[1], c[2]), (c[3], c[4], c[5]), dt, self._cq), float, _N_TRANSITION)
        self._cacc = [0.0] * 6
        self._cdt = 0.0
        P = self.P
        if P is not self._P_of_diag:  # a new P (set from outside, or a view of one)
            if not P.flags.c_contiguous:
                P = self.P = np.ascontiguousarray(P)
            self._P_of_diag = P
            self._diag = P.reshape(-1)[:: m.N_STATES + 1]  # a view of P's diagonal
        # in place (no new 25×25 arrays); np.dot: less call overhead than @
        np.dot(F, P, out=self._FP)
        np.dot(self._FP, self._FT, out=P)
        qd = self._qd.get(dt)
        if qd is None:
            if len(self._qd) > 64:
                self._qd = {}
            qd = self._qd[dt] = self.q1 * dt + self.q3 * (dt * dt * dt)
        self._diag += qd
        self.n_cov += 1
        if not self.n_cov & 7:
            # (F P) Fᵀ is symmetric to a rounding error per step: restore it
            # every 8th step rather than pay two 25×25 operations each time
            P += P.T
            P *= 0.5

    # ------------------------------------------------------------ update
    def begin(self) -> None:
        """Start a group of scalar updates at one linearisation point (the
        covariance predicted to it first)."""
        if self._cdt:
            self.predict_covariance()
        self._dx_zero = True  # (an open group's correction is dropped)
        self._open = True

    @property
    def is_open(self) -> bool:
        """A group of updates is open (:meth:`begin`, not yet :meth:`commit`)."""
        return self._open

    def scalar(self, y0: float, h: np.ndarray, r: float, gate: float, frozen=None, weight: float = 0.0) -> tuple:
        """Fuse one scalar with innovation ``y0 = z − h(x̂)`` (before this
        group's corrections), Jacobian row ``h`` and variance ``r``.
        ``frozen``: state indices this measurement must not move ("consider"
        states, Schmidt-Kalman: their uncertainty still widens S, their gain
        is zero, and the covariance takes the Joseph form that holds for a
        non-optimal gain). ``weight`` > 0: the frozen states take that
        fraction of their gain instead of none (a partial-update
        Schmidt-Kalman filter, Brink 2017). Returns ``(accepted, test_ratio)``."""
        if not self._open:
            self.begin()
        P = self.P
        pht = P.dot(h)
        s = float(h.dot(pht)) + r
        if not s > 0.0:
            return False, math.inf
        y = y0 if self._dx_zero else y0 - float(h.dot(self._dx))
        ratio = y * y / (gate * s)
        if not ratio <= 1.0:  # NaN fails too
            return False, ratio
        k = pht * (1.0 / s)
        P -= k[:, None] * pht
        if frozen is None:
            frozen = self.frozen
        if frozen:
            # the Joseph form P − K HP − PHᵀKᵀ + K S Kᵀ for this K (K = PHᵀ/S
            # with the frozen rows times γ = weight) is the optimal update
            # with (1 − γ)² of the frozen block's own reduction added back
            # (γ = 0: their (co)variances stay); their cross-covariances with
            # the rest update as usual
            c = (1.0 - weight) ** 2 / s
            if len(frozen) == 1:  # the usual case (the pitot scale): no index lists
                i = frozen[0]
                pi = float(pht[i])
                P[i, i] += pi * pi * c
                k[i] *= weight
            else:
                for i in frozen:
                    for j in frozen:
                        P[i, j] += pht[i] * pht[j] * c
                k[list(frozen)] *= weight
        k *= y
        if self._dx_zero:
            self._dx = k
            self._dx_zero = False
        else:
            self._dx += k
        self.n_updates += 1
        return True, ratio

    def commit(self) -> np.ndarray:
        """Inject the accumulated correction into the nominal state."""
        dx = self._dx
        if self._open:
            self._open = False
            if not self._dx_zero:
                m.inject(self.x, dx)
                self._dx_zero = True  # (the next scalar replaces _dx: no new zeros needed)
                return dx
        return np.zeros(m.N_STATES)

    # ------------------------------------------------------------ health
    def healthy(self, max_var) -> bool:
        """Every variance positive and below ``max_var`` (a sequence), and
        no NaN or infinity anywhere in ``P``."""
        for v, mx in zip(self.P.diagonal().tolist(), max_var):
            if not 0.0 < v < mx:  # NaN fails too
                return False
        # a NaN or an infinity anywhere makes the sum non-finite
        return math.isfinite(self.P.sum())

    def sd(self, i: int) -> float:
        v = self.P[i, i]
        return math.sqrt(v) if v > 0.0 else 0.0

    def set_state_variance(self, idx, sd: float) -> None:
        """Forget what is known about states ``idx`` (a reset): their rows and
        columns zeroed, variance ``sd²``."""
        P = self.P
        for i in idx:
            P[i, :] = 0.0
            P[:, i] = 0.0
            P[i, i] = sd * sd
