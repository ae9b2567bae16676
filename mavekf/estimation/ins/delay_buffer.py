"""Fusion at each measurement's time of validity: a delayed fusion horizon
with an output predictor (the structure of PX4 EKF2's ``output_predictor``
and ArduPilot EKF3's delayed states, described, not copied).

Why
===

A GPS fix describes the vehicle ``gps_delay`` (0.08-0.2 s) before the
message carries it. Fused against the *current* state, a 25 m/s aircraft's
position is compared with where it was 2-5 m ago, and in a turn the velocity
with a vector that has since rotated: the filter would take that as a tilt
or a bias error. So the filter runs at a *horizon* ``max_gps_delay_s``
behind the newest IMU sample: IMU deltas wait in :class:`ImuQueue` until
the horizon reaches them, measurements wait in :class:`MeasurementQueue`
until the horizon reaches *their* validity time (a GPS fix: ``time_s −
gps_delay``; baro, airspeed and magnetometer: their time stamp), and each is
fused against the state at that instant.

The estimate must still be current: :class:`OutputPredictor` integrates the
same IMU samples from the horizon state to the present (strapdown only, no
covariance) and keeps a snapshot at each filter step. When the horizon
reaches a snapshot's time after a fusion, the difference between the filter
state and the snapshot is the correction the fusion made; it is applied to
the current output and to the newer snapshots (attitude as a rotation in NED
axes, velocity, and position plus the velocity correction times the time
since the horizon). Between fusions the two integrations are the same
arithmetic on the same samples, and nothing needs correcting.
"""

from __future__ import annotations

import heapq
import itertools
from collections import deque
from typing import Optional

from . import model as m


class ImuQueue:
    """Filter-step IMU deltas ``(t_end, dang, dvel, dt)`` waiting for the
    horizon."""

    __slots__ = ("items",)

    def __init__(self):
        self.items: deque = deque()
        """The steps, oldest first (the filter pops them directly)."""

    def push(self, t: float, dang, dvel, dt: float) -> None:
        self.items.append((t, dang, dvel, dt))

    def __len__(self) -> int:
        return len(self.items)

    def clear(self) -> None:
        self.items.clear()


class MeasurementQueue:
    """Measurements ordered by their time of validity."""

    __slots__ = ("heap", "_n", "max_len")

    def __init__(self, max_len: int = 512):
        self.heap: list = []
        """``(t_valid, n, kind, data)`` as a heap (the filter pops the due ones directly)."""
        self._n = itertools.count()
        self.max_len = max_len

    def push(self, t_valid: float, kind: str, data) -> bool:
        """False (not queued) when the queue is full: the horizon is not
        advancing (no IMU), and old measurements would only go stale."""
        if len(self.heap) >= self.max_len:
            return False
        heapq.heappush(self.heap, (t_valid, next(self._n), kind, data))
        return True

    def __len__(self) -> int:
        return len(self.heap)

    def clear(self) -> None:
        self.heap.clear()


class OutputPredictor:
    """The current-time state: the horizon state carried to the present with
    the buffered IMU, corrected whenever the horizon state is (module doc).

    The snapshots are not rewritten at each correction: a correction moves
    every newer snapshot rigidly (``q ← δq ⊗ q``, ``v ← v + δv``,
    ``p ← p + δp + δv (t − t_h)``), so the corrections made so far are kept
    as running totals (``Q = δq_n ⊗ … ⊗ δq_1``, ``V = Σ δv_k``,
    ``D = Σ (δp_k − δv_k t_h,k)``, times from the last reset), each snapshot stores the totals of its
    time, and a snapshot read later takes what was added since:
    ``Q Q_jᵀ ⊗ q_j``, ``v_j + V − V_j``, ``p_j + D − D_j + (V − V_j) t_j``.
    One correction costs the same however deep the buffer."""

    def __init__(self, x: m.Nominal, capacity: int = 256):
        self.x = m.Nominal(x.q, x.v, x.p, x.bg, x.ba, kg=x.kg)
        self.t: Optional[float] = None
        self._cap = capacity
        self._snaps: deque = deque()  # (t, q, v, p, Q, V, D)
        self._Q: tuple = (1.0, 0.0, 0.0, 0.0)
        self._V: tuple = (0.0, 0.0, 0.0)
        self._D: tuple = (0.0, 0.0, 0.0)
        self._t0 = 0.0  # times in D are from here (small numbers, whatever the clock)

    def reset(self, x: m.Nominal, t: float) -> None:
        self.x = m.Nominal(x.q, x.v, x.p, x.bg, x.ba, kg=x.kg)
        self.t = t
        self._snaps.clear()
        self._Q = (1.0, 0.0, 0.0, 0.0)
        self._V = self._D = (0.0, 0.0, 0.0)
        self._t0 = t

    def step(self, dang, dvel, dt: float, bg, ba, kg=(0.0, 0.0, 0.0)) -> None:
        x = self.x
        x.bg, x.ba, x.kg = bg, ba, kg
        m.predict_nominal(x, dang, dvel, dt)

    def snapshot(self, t: float) -> None:
        """Remember the output state at a filter step's end time ``t``."""
        snaps = self._snaps
        if len(snaps) >= self._cap:  # horizon stalled: drop the oldest
            snaps.popleft()
        x = self.x
        snaps.append((t, x.q, tuple(x.v), tuple(x.p), self._Q, self._V, self._D))
        self.t = t

    @property
    def depth(self) -> int:
        return len(self._snaps)

    def correct(self, t_h: float, xh: m.Nominal, changed: bool = True) -> None:
        """The horizon (filter) state ``xh`` at ``t_h``: drop older
        snapshots, and (``changed``: a fusion or reset moved the horizon
        state) move the output and newer snapshots by the difference to the
        snapshot at ``t_h``."""
        snaps = self._snaps
        while snaps and snaps[0][0] < t_h - 1e-9:
            snaps.popleft()
        if not snaps or abs(snaps[0][0] - t_h) > 1e-6:
            return
        tj, qj, vj, pj, Qj, Vj, Dj = snaps.popleft()
        if not changed:
            return
        tj -= self._t0
        Q, V, D = self._Q, self._V, self._D
        # the snapshot with the corrections made since it was taken
        qj = m.quat_mult(m.quat_mult(Q, m.quat_conj(Qj)), qj)
        e0, e1, e2 = V[0] - Vj[0], V[1] - Vj[1], V[2] - Vj[2]
        vs = (vj[0] + e0, vj[1] + e1, vj[2] + e2)
        ps = (pj[0] + D[0] - Dj[0] + e0 * tj, pj[1] + D[1] - Dj[1] + e1 * tj, pj[2] + D[2] - Dj[2] + e2 * tj)
        dq = m.quat_normalise(m.quat_mult(xh.q, m.quat_conj(qj)))
        xv, xp = xh.v, xh.p
        dv0, dv1, dv2 = xv[0] - vs[0], xv[1] - vs[1], xv[2] - vs[2]
        dp0, dp1, dp2 = xp[0] - ps[0], xp[1] - ps[1], xp[2] - ps[2]
        x = self.x
        x.q = m.quat_normalise(m.quat_mult(dq, x.q))
        lag = (self.t - t_h) if self.t is not None else 0.0
        v, p = x.v, x.p
        x.v = [v[0] + dv0, v[1] + dv1, v[2] + dv2]
        x.p = [p[0] + dp0 + dv0 * lag, p[1] + dp1 + dv1 * lag, p[2] + dp2 + dv2 * lag]
        if snaps:
            self._Q = m.quat_normalise(m.quat_mult(dq, Q))
            self._V = (V[0] + dv0, V[1] + dv1, V[2] + dv2)
            th = t_h - self._t0
            self._D = (D[0] + dp0 - dv0 * th, D[1] + dp1 - dv1 * th, D[2] + dp2 - dv2 * th)
        else:  # nothing newer to correct: start the totals again (no growth over a flight)
            self._Q = (1.0, 0.0, 0.0, 0.0)
            self._V = self._D = (0.0, 0.0, 0.0)
