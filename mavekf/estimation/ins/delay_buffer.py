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

import numpy as np

from . import model as m


class ImuQueue:
    """Filter-step IMU deltas ``(t_end, dang, dvel, dt)`` waiting for the
    horizon."""

    __slots__ = ("_q",)

    def __init__(self):
        self._q: deque = deque()

    def push(self, t: float, dang, dvel, dt: float) -> None:
        self._q.append((t, dang, dvel, dt))

    def due(self, horizon_t: float):
        """Pop the oldest step if it ends at or before ``horizon_t``."""
        q = self._q
        if q and q[0][0] <= horizon_t:
            return q.popleft()
        return None

    def __len__(self) -> int:
        return len(self._q)

    def clear(self) -> None:
        self._q.clear()


class MeasurementQueue:
    """Measurements ordered by their time of validity."""

    __slots__ = ("_h", "_n", "max_len")

    def __init__(self, max_len: int = 512):
        self._h: list = []
        self._n = itertools.count()
        self.max_len = max_len

    def push(self, t_valid: float, kind: str, data) -> bool:
        """False (not queued) when the queue is full: the horizon is not
        advancing (no IMU), and old measurements would only go stale."""
        if len(self._h) >= self.max_len:
            return False
        heapq.heappush(self._h, (t_valid, next(self._n), kind, data))
        return True

    def due(self, horizon_t: float):
        h = self._h
        if h and h[0][0] <= horizon_t:
            t, _, kind, data = heapq.heappop(h)
            return t, kind, data
        return None

    def __len__(self) -> int:
        return len(self._h)

    def clear(self) -> None:
        self._h.clear()


class OutputPredictor:
    """The current-time state: the horizon state carried to the present with
    the buffered IMU, corrected whenever the horizon state is (module doc)."""

    def __init__(self, x: m.Nominal, capacity: int = 256):
        self.x = m.Nominal(x.q, x.v, x.p, x.bg, x.ba, kg=x.kg)
        self.t: Optional[float] = None
        self._cap = capacity
        self._t = np.full(capacity, np.inf)
        self._q = np.zeros((capacity, 4))
        self._v = np.zeros((capacity, 3))
        self._p = np.zeros((capacity, 3))
        self._head = 0  # oldest snapshot
        self._n = 0
        self._times: deque = deque()  # the snapshots' times as floats (cheaper to test than numpy scalars)

    def reset(self, x: m.Nominal, t: float) -> None:
        self.x = m.Nominal(x.q, x.v, x.p, x.bg, x.ba, kg=x.kg)
        self.t = t
        self._head = self._n = 0
        self._times.clear()

    def step(self, dang, dvel, dt: float, bg, ba, kg=(0.0, 0.0, 0.0)) -> None:
        x = self.x
        x.bg, x.ba, x.kg = bg, ba, kg
        m.predict_nominal(x, dang, dvel, dt)

    def snapshot(self, t: float) -> None:
        """Remember the output state at a filter step's end time ``t``."""
        if self._n >= self._cap:  # horizon stalled: drop the oldest
            self._head = (self._head + 1) % self._cap
            self._n -= 1
            self._times.popleft()
        i = (self._head + self._n) % self._cap
        x = self.x
        self._t[i] = t
        self._times.append(t)
        self._q[i] = x.q
        self._v[i] = x.v
        self._p[i] = x.p
        self._n += 1
        self.t = t

    def correct(self, t_h: float, xh: m.Nominal, changed: bool = True) -> None:
        """The horizon (filter) state ``xh`` at ``t_h``: drop older
        snapshots, and (``changed``: a fusion or reset moved the horizon
        state) move the output and newer snapshots by the difference to the
        snapshot at ``t_h``."""
        cap = self._cap
        times = self._times
        while times and times[0] < t_h - 1e-9:
            times.popleft()
            self._head = (self._head + 1) % cap
            self._n -= 1
        if not times or abs(times[0] - t_h) > 1e-6:
            return
        i = self._head
        times.popleft()
        if not changed:
            self._head = (i + 1) % cap
            self._n -= 1
            return
        qs = self._q[i]
        dq = m.quat_normalise(m.quat_mult(xh.q, m.quat_conj((qs[0], qs[1], qs[2], qs[3]))))
        dv = np.subtract(xh.v, self._v[i])
        dp = np.subtract(xh.p, self._p[i])
        self._head = (i + 1) % cap
        self._n -= 1
        x = self.x
        x.q = m.quat_normalise(m.quat_mult(dq, x.q))
        lag = (self.t - t_h) if self.t is not None else 0.0
        x.v = [x.v[0] + dv[0], x.v[1] + dv[1], x.v[2] + dv[2]]
        x.p = [x.p[0] + dp[0] + dv[0] * lag, x.p[1] + dp[1] + dv[1] * lag, x.p[2] + dp[2] + dv[2] * lag]
        n = self._n
        if n:
            w, a, b, c = dq
            # left multiplication by dq as a 4×4 matrix on [w, x, y, z], transposed
            LT = np.array([[w, a, b, c], [-a, w, c, -b], [-b, -c, w, a], [-c, b, -a, w]])
            h0 = self._head
            h1 = h0 + n
            # the ring as one or two slices (views: no fancy-index copies)
            for s0, s1 in (((h0, h1),) if h1 <= cap else ((h0, cap), (0, h1 - cap))):
                q = self._q[s0:s1]
                q[:] = q.dot(LT)
                self._v[s0:s1] += dv
                self._p[s0:s1] += dp + (self._t[s0:s1] - t_h)[:, None] * dv

    @property
    def depth(self) -> int:
        return self._n
