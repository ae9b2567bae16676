"""What every estimator behind the CascadedEKF interface keeps besides its
states: rejection and reset counters, the event lines for STATUSTEXT and
logs. (The autopilot boot it follows is the input front-end's,
:mod:`.frontend`.)"""

from __future__ import annotations

from .events import EstimatorEvent
from .interface import Estimator


class EstimatorBookkeeping(Estimator):
    """Mixed into :class:`~mavekf.estimation.cascade.CascadedEKF` and
    :class:`~mavekf.estimation.vgo.VGO`; call :meth:`_init_bookkeeping` first
    in ``__init__``."""

    MAX_EVENTS = 1000
    """Unread events kept at most: a library user who never calls
    :meth:`pop_events` must not grow the process without bound."""

    def _init_bookkeeping(self) -> None:
        self.rejected: dict = {}
        self.resets: dict = {}
        self._events: list = []

    def pop_events(self) -> list[EstimatorEvent]:
        ev, self._events = self._events, []
        return ev

    def _event(self, ev: EstimatorEvent) -> None:
        """Queue an event (see :mod:`.events`)."""
        self._events.append(ev)
        if len(self._events) > self.MAX_EVENTS:
            del self._events[: self.MAX_EVENTS // 2]

    def _reject(self, name: str) -> None:
        self.rejected[name] = self.rejected.get(name, 0) + 1
