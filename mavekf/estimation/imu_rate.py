"""The IMU-gap guard, adapted to the rate the IMU actually arrives at.

A gap longer than ``guards.max_imu_dt_s`` (0.2 s) is not integrated: at
100 Hz it is a dropout, and integrating a sampled rate across it would be
fiction. But a ground-station link often carries RAW_IMU at only 1-4 Hz (an
ArduPilot ``SRn_RAW_SENS`` stream rate), and then *every* interval is such a
"gap": the estimator would never run. When the gaps are regular — the last
:attr:`ImuRateGuard.SAMPLES` intervals consecutive and within a factor of
two of each other — they are the IMU's rate, not dropouts, and the guard
widens to 2.5 intervals (below ``guards.reset_gap_s``). The same rule serves
``mavekf run`` on a slow link and ``mavekf replay`` of a ground-station tlog;
the low-rate integration itself (trapezoid, discretisation noise) is the
stages' business.
"""

from __future__ import annotations

from typing import Optional


class ImuRateGuard:
    SAMPLES = 8
    """Consecutive regular long intervals that make a rate (2 s at 4 Hz)."""

    __slots__ = ("max_dt", "_reset_gap", "_run", "_t_last")

    def __init__(self, max_dt_s: float, reset_gap_s: float):
        self.max_dt = max_dt_s
        self._reset_gap = reset_gap_s
        self._run: list = []
        self._t_last: Optional[float] = None

    def gap(self, t_prev: float, t: float) -> Optional[str]:
        """Note an interval longer than :attr:`max_dt` (from ``t_prev`` to
        ``t``); returns a line for the event log when it widens the guard."""
        dt = t - t_prev
        if dt >= self._reset_gap:
            self._run.clear()
            self._t_last = None
            return None
        if self._t_last != t_prev:  # a normal interval came between: start again
            self._run.clear()
        self._run.append(dt)
        self._t_last = t
        if len(self._run) > self.SAMPLES:
            del self._run[0]
        if len(self._run) < self.SAMPLES:
            return None
        run = sorted(self._run)
        if run[-1] > 2.0 * run[0]:
            return None  # irregular: dropouts, not a rate
        interval = run[len(run) // 2]
        old, self.max_dt = self.max_dt, min(2.5 * interval, 0.9 * self._reset_gap)
        self._run.clear()
        return (f"IMU at {1.0 / interval:.1f} Hz (samples {interval:.2f} s apart): steps up to "
                f"{self.max_dt:.2f} s are integrated instead of {old:g} s; the IMU rate limits the accuracy")
