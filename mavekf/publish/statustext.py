"""Which estimator events a ground station's message pane gets as STATUSTEXT.

Every event goes to the log (the pipeline logs them all); a ground station
gets what matters, once:

* **initialised**: one line when attitude, heading and navigation are first
  all usable, saying from what (``mavekf initialised: attitude, heading
  (magnetometer), navigation (GPS), airspeed sensor``), instead of the dozen
  notices of a start-up (aligned, magnetometer in use, origin, GPS fused,
  baro offset, ...). Without a GPS fix after ``wait_s``, one line saying so.
* **degraded**: every warning (severity WARNING or worse: GPS lost, stage
  reset, autopilot rebooted, cross-check disagreement, ...), as the
  estimator words it.
* **recovered**: one line when all three are usable again after a loss
  (``mavekf recovered: ...``), and the notices that come while the estimator
  is settled (a magnetometer back in use, the cross-check agreeing again).

Notices before that and informational events stay in the log. The same text
is not repeated within ``repeat_s``, and at most ``burst`` lines go out per
``burst_window_s`` (the rest are counted in :attr:`StatusTextPolicy.suppressed`):
a flapping sensor must not flood a 57.6 kbaud radio.
"""

from __future__ import annotations

import time
from typing import Callable, Optional

SEV_WARNING = 4
SEV_NOTICE = 5


def _summary(h) -> str:
    parts = ["attitude"]
    if h.heading_ok:
        parts.append("heading (" + ("magnetometer" if h.mag_used else "GPS course") + ")")
    if h.navigation_ok:
        parts.append("navigation (GPS)")
        parts.append("airspeed sensor" if h.airspeed_measured else "airspeed from the wind triangle")
    return ", ".join(parts)


class StatusTextPolicy:
    """Filters events into STATUSTEXT lines; see the module docstring.

    :meth:`on_event` and :meth:`on_health` return ``[(text, severity)]`` to send.
    ``clock`` is the wall clock (monotonic seconds) used for the limits.
    """

    def __init__(self, repeat_s: float = 30.0, burst: int = 5, burst_window_s: float = 10.0, wait_s: float = 30.0,
                 settle_s: float = 5.0, clock: Optional[Callable[[], float]] = None):
        self.repeat_s = repeat_s
        self.burst = burst
        self.burst_window_s = burst_window_s
        self.wait_s = wait_s
        self.settle_s = settle_s
        self.clock = clock or time.monotonic
        self.suppressed = 0
        """Lines not sent because of the repeat or burst limits."""
        self._sent_at: dict = {}
        self._recent: list = []
        self._announced = False  # "initialised" (or "running without navigation") said
        self._full_since: Optional[float] = None  # attitude, heading and navigation usable since
        self._was_full = False
        self._attitude_since: Optional[float] = None

    def _pass(self, text: str, severity: int) -> list:
        now = self.clock()
        last = self._sent_at.get(text)
        if last is not None and now - last < self.repeat_s:
            self.suppressed += 1
            return []
        self._recent = [t for t in self._recent if now - t < self.burst_window_s]
        if len(self._recent) >= self.burst:
            self.suppressed += 1
            return []
        self._recent.append(now)
        self._sent_at[text] = now
        if len(self._sent_at) > 256:  # bounded: forget the oldest
            for k in sorted(self._sent_at, key=self._sent_at.get)[:128]:
                del self._sent_at[k]
        return [(text, severity)]

    def on_event(self, text: str, severity: int) -> list:
        if severity <= SEV_WARNING:
            return self._pass(text, severity)
        if severity == SEV_NOTICE and self._full_since is not None and self.clock() - self._full_since >= self.settle_s:
            return self._pass(text, severity)
        return []

    def on_health(self, h) -> list:
        now = self.clock()
        if not h.attitude_ok:
            self._attitude_since = None
        elif self._attitude_since is None:
            self._attitude_since = now
        full = h.attitude_ok and h.heading_ok and h.navigation_ok
        if not full:
            self._full_since = None
            if not self._announced and self._attitude_since is not None and now - self._attitude_since >= self.wait_s:
                self._announced = True
                return self._pass(f"mavekf running without navigation (no GPS fix yet): {_summary(h)}", SEV_NOTICE)
            return []
        if self._full_since is not None:
            return []
        self._full_since = now
        first = not self._was_full
        self._was_full = True
        self._announced = True
        return self._pass(f"mavekf {'initialised' if first else 'recovered'}: {_summary(h)}", SEV_NOTICE)
