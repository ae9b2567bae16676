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

A GPS fix's five scalars, each one state times ±1, are fused by
:meth:`InsFilter.linear_group` in one update with the same result (the
sequential gates from the Cholesky factor of their 5×5 innovation
covariance) when all pass, and one by one as above when one does not.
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

    def linear_group(self, y0, idx, sign, r, gate: float):
        """Fuse scalars ``z_j = sign_j · x[idx_j]`` (each one state, ±1: a GPS
        fix's position, velocity and height) together, with innovations
        ``y0`` (before this group's corrections), variances ``r`` and one
        gate. The result is that of :meth:`scalar` on each in turn when every
        one passes its gate, at the cost of one update: with
        ``S = H P Hᵀ + R = C Cᵀ`` (Cholesky), the sequential innovations
        over their σ are ``e = C⁻¹ y`` (test ratio ``e_j² / gate``), and the
        gains and covariance reductions add up to the batch
        ``P − V Vᵀ``, ``δx = V e`` with ``V = P Hᵀ C⁻ᵀ``. (The signs fold
        into ``y``: ``diag(sign)`` is its own inverse.) Returns the test
        ratios, or None with nothing changed when one fails its gate (the
        caller then fuses them one by one, which conditions the later ones
        on fewer). Consider states keep their value and (co)variances among
        themselves, as :meth:`scalar` with no weight (the rows must not
        touch them)."""
        if not self._open:
            self.begin()
        n = len(idx)
        P = self.P
        if not self._dx_zero:
            d = self._dx
            y0 = [y0[j] - sign[j] * float(d[idx[j]]) for j in range(n)]
        y = [sign[j] * y0[j] for j in range(n)]
        ia, block = _group_index(idx)
        ce = _cholesky_gated(P.take(block).tolist(), r, y, gate)
        if ce is None:
            return None
        X, e = ce
        U = P.take(ia, 1)  # P Hᵀ of the unsigned rows (a copy)
        V = U.dot(np.array(X).T)
        frozen = self.frozen
        if len(frozen) == 1:  # the usual case (the pitot scale)
            i = frozen[0]
            keep = P[i, i]
        elif frozen:
            block = np.ix_(frozen, frozen)
            keep = P[block]
        P -= V.dot(V.T)
        dx = V.dot(e)
        if len(frozen) == 1:
            P[i, i] = keep
            dx[i] = 0.0
        elif frozen:
            P[block] = keep
            dx[list(frozen)] = 0.0
        if self._dx_zero:
            self._dx = dx
            self._dx_zero = False
        else:
            self._dx += dx
        self.n_updates += n
        return [v * v / gate for v in e]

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


_GROUP_INDEX: dict = {}


def _group_index(idx: tuple) -> tuple:
    """``idx`` (a tuple: the cache's key) as an index array, and the flat
    indices of ``P``'s block ``idx × idx`` (n×n), made once per ``idx``."""
    g = _GROUP_INDEX.get(idx)
    if g is None:
        ia = np.asarray(idx)
        g = _GROUP_INDEX[idx] = (ia, ia[:, None] * m.N_STATES + ia)
    return g


def _cholesky_gated(S, r, y, gate: float):
    """``C Cᵀ = S + diag(r)`` (``S`` n×n nested lists), ``e = C⁻¹ y`` and
    ``C⁻¹`` (rows padded to n), in plain floats, by rows (n ≤ 5: numpy's
    linalg costs more per call than this arithmetic). None at the first
    ``e_j²`` above ``gate`` (the sequential update would reject that
    scalar) or a variance that is not positive."""
    n = len(y)
    C: list = []
    e: list = []
    for j in range(n):
        Sj = S[j]
        Cj: list = []
        acc = Sj[j] + r[j]
        yj = y[j]
        for k in range(j):
            Ck = C[k]
            v = Sj[k]
            for i in range(k):
                v -= Cj[i] * Ck[i]
            c = v / Ck[k]
            Cj.append(c)
            acc -= c * c
            yj -= c * e[k]
        if not acc > 0.0:
            return None
        d = math.sqrt(acc)
        ej = yj / d
        if not ej * ej <= gate:  # NaN fails too
            return None
        Cj.append(d)
        C.append(Cj)
        e.append(ej)
    # X = C⁻¹ (lower triangular), row by row: X_ij = −Σ_{j≤k<i} C_ik X_kj / C_ii
    X: list = []
    for i in range(n):
        Ci = C[i]
        inv = 1.0 / Ci[i]
        Xi = []
        for j in range(i):
            v = 0.0
            for k in range(j, i):
                v += Ci[k] * X[k][j]
            Xi.append(-v * inv)
        Xi.append(inv)
        X.append(Xi)
    for i in range(n - 1):
        X[i] += [0.0] * (n - 1 - i)
    return X, e
