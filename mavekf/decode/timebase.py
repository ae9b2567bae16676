"""The autopilot's clock, as the decoder sees it through the messages' own time fields.

The estimator must run on the time the *autopilot* stamped its sensor data with,
never on arrival time: a UDP link bunches packets, a tlog's timestamps jump, a
replay runs 100x faster than the flight. :class:`TimeBase` turns the time fields
of the messages into one monotonic clock per autopilot boot and classifies every
stamped message as

* **new** — accepted, the clock advances;
* **duplicate** — the same stream with the same stamp again (a packet arriving by
  two routes, ArduPilot's GPS_RAW_INT sent at 10 Hz from a 5 Hz receiver);
* **reordered** — older than what that stream already delivered (dropped and
  counted: a backwards sample would make the filter predict with ``dt < 0``);
* **suspect** — far from the clock (backwards by more than ``reboot_back_s`` or
  forwards by more than ``max_jump_s``). One such stamp may be a corrupt (or
  absurd but CRC-valid) field, so it is not believed at once: when
  ``confirm`` consecutive suspect stamps agree with each other the clock is
  re-based. Backwards means the autopilot **rebooted** (``boot`` increments, the
  estimator resets); forwards means a **time jump** (a gap in the data; the
  estimator resets as well, since its covariances are meaningless after it).

Streams are keyed by the caller (message type and instance). "Clock" streams carry
the autopilot's send time (RAW_IMU, SCALED_*, ATTITUDE, ...) and drive reboot and
jump detection; "aux" stamps (a GPS fix time that stops advancing when the fix is
lost, a UNIX-epoch GPS time, messages without any time) are placed on the clock
but never move it.

Cost matters (replay decodes ~10⁵ messages/s): the common path of
:meth:`TimeBase.stamp` is two comparisons and a dict lookup.
"""

from __future__ import annotations

# Outcome codes of TimeBase.stamp (ints: cheap to compare on the hot path).
NEW = 0
DUPLICATE = 1
REORDERED = 2
SUSPECT = 3


class TimeBase:
    """One autopilot's clock: boot counter, latest time, per-stream last stamps.

    Parameters
    ----------
    reboot_back_s:
        A clock stamp this far (s) behind the clock is a reboot candidate; smaller
        backward steps are reordering between streams (ATTITUDE stamped in ms a
        little before the RAW_IMU stamped in µs) or within one (UDP).
    max_jump_s:
        A clock stamp this far ahead of the clock is a time-jump candidate.
    confirm:
        How many consecutive, mutually consistent suspect stamps re-base the clock.
    """

    __slots__ = ("reboot_back_s", "max_jump_s", "confirm", "boot", "now", "_last", "_cand_t", "_cand_n", "events")

    def __init__(self, reboot_back_s: float = 5.0, max_jump_s: float = 10.0, confirm: int = 3):
        self.reboot_back_s = float(reboot_back_s)
        self.max_jump_s = float(max_jump_s)
        self.confirm = int(confirm)
        self.boot = 0
        self.now: float | None = None
        """Latest autopilot time seen on a clock stream, s (``None`` before the first)."""
        self._last: dict = {}
        self._cand_t: float | None = None
        self._cand_n = 0
        self.events: list = []
        """``("reboot" | "jump", text)`` tuples, appended when the clock is re-based;
        the owner pops them (they are rare)."""

    def stamp(self, key, t: float) -> int:
        """Classify clock-stream stamp ``t`` (s) of stream ``key``; NEW advances the clock."""
        now = self.now
        if now is None:
            self.now = t
            self._last[key] = t
            return NEW
        dt = t - now
        if -self.reboot_back_s <= dt <= self.max_jump_s:
            last = self._last.get(key)
            if last is not None and t <= last:
                return DUPLICATE if t == last else REORDERED
            self._last[key] = t
            if dt > 0.0:
                self.now = t
            self._cand_n = 0
            return NEW
        return self._suspect(key, t, dt)

    def _suspect(self, key, t: float, dt: float) -> int:
        ct = self._cand_t
        if self._cand_n and ct is not None and -self.reboot_back_s <= t - ct <= self.max_jump_s:
            self._cand_n += 1
            if t > ct:
                self._cand_t = t
        else:
            self._cand_t = t
            self._cand_n = 1
        if self._cand_n < self.confirm:
            return SUSPECT
        # Confirmed: re-base the clock on the new time line.
        old = self.now
        self._cand_n = 0
        self._cand_t = None
        self._last = {key: t}
        self.now = t
        if dt < 0.0:
            self.boot += 1
            self.events.append(("reboot", f"autopilot rebooted: its clock went from {old:.3f} s to {t:.3f} s (boot {self.boot})"))
        else:
            self.events.append(("jump", f"autopilot time jumped forward {dt:.1f} s (from {old:.3f} s to {t:.3f} s)"))
        return NEW

    def aux(self, t: float | None, window_s: float = 5.0) -> float | None:
        """Place an aux stamp on the clock: ``t`` itself when it lies within
        ``window_s`` before (or 0.5 s after) the clock, else the clock's time
        (``None`` before any clock stamp)."""
        now = self.now
        if now is None:
            return None
        if t is not None and now - window_s <= t <= now + 0.5:
            return t
        return now

    def forget(self, key) -> None:
        """Drop the last stamp of one stream (so its next stamp is accepted)."""
        self._last.pop(key, None)


class DecoderBookkeeping:
    """What every decoder exposes besides ``feed``: the autopilot clock and
    boot counter of its :class:`TimeBase` (``self.tb``), its event queue
    (``self.events``) and its rejection counters (``self.rejected``, keyed
    ``"MESSAGE.reason"``)."""

    tb: TimeBase
    events: list
    rejected: dict

    @property
    def boot(self) -> int:
        return self.tb.boot

    @property
    def now(self):
        """Latest autopilot time, s (for stamping what we publish)."""
        return self.tb.now

    ignored: dict
    gps_alt_m: float | None = None
    """MSL altitude of the last accepted 3D GPS fix (set by the decoder), m."""

    MSL_TOLERANCE_M = 100.0
    """An autopilot altitude this far from the GPS's MSL altitude is on another datum
    (relative to home, or 0 before the EKF origin is set): GPS and barometric MSL
    altitudes disagree by tens of metres at most."""

    @staticmethod
    def no_position(lat_deg: float, lon_deg: float) -> bool:
        """An autopilot position that means "not known yet": 0,0, or within ~1 km of it
        (ArduPilot's EKF reports its offsets from a 0,0 origin before the origin is set)."""
        return abs(lat_deg) < 0.01 and abs(lon_deg) < 0.01

    def msl_or_none(self, key: str, alt_m):
        """``alt_m`` if it can be an MSL altitude (no GPS to tell, or within
        :data:`MSL_TOLERANCE_M` of it); else ``None``, counted in
        ``ignored[key + ".alt_not_msl"]``."""
        g = self.gps_alt_m
        if alt_m is None or g is None or abs(alt_m - g) <= self.MSL_TOLERANCE_M:
            return alt_m
        k = key + ".alt_not_msl"
        self.ignored[k] = self.ignored.get(k, 0) + 1
        return None

    def pop_events(self) -> list:
        ev = self.events[:]
        self.events.clear()
        return ev

    def rejected_by_reason(self) -> dict:
        out: dict = {}
        for key, n in self.rejected.items():
            reason = key.rsplit(".", 1)[-1]
            out[reason] = out.get(reason, 0) + n
        return out


class LogDecoder(DecoderBookkeeping):
    """The state and counters a decoder of a log file (DataFlash, ULog) starts with;
    ``_ignore`` / ``_reject`` count a message under ``"MESSAGE.reason"`` and
    return the empty result, so a handler can ``return self._reject(...)``."""

    def _start(self, config) -> None:
        from mavekf.config import InputConfig
        from mavekf.decode.autopilot_params import AutopilotParams
        from mavekf.decode.mag_age import MagAge

        self.config = cfg = config or InputConfig()
        self.events: list = []
        self.tb = TimeBase(cfg.reboot_back_s, cfg.max_time_jump_s, cfg.time_confirm)
        self.tb.events = self.events
        self.received: dict = {}
        self.accepted = {"imu": 0, "pressure": 0, "gps": 0, "reference": 0}
        self.rejected: dict = {}
        self.ignored = {}
        self.fixed_wing = False
        self.vehicle: str | None = None
        self.sysid: int | None = None
        self.autopilot_params = AutopilotParams(cfg, self.events)
        self.airspeed_cal = self.autopilot_params.airspeed
        self._imu_delay = self.autopilot_params.imu
        self._trim = self.autopilot_params.trim
        self.imu_delay_s = 0.0  # what the last IMU sample's time was moved back by (MavlinkDecoder.imu_delay_s)
        self._mag: tuple | None = None  # the latest magnetometer reading, carried by the next IMU sample
        self._t_mag = float("nan")  # its own time stamp, s
        self._mag_age = MagAge(cfg.mag_delay_s)
        self._diff_seen = cfg.airspeed == "on"

    def _ignore(self, key):
        self.ignored[key] = self.ignored.get(key, 0) + 1
        return ()

    def _reject(self, key):
        self.rejected[key] = self.rejected.get(key, 0) + 1
        return ()
