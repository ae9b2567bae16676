"""Source → decoder → estimator → sinks: the same code for ``mavekf run`` and ``mavekf replay``.

A *source* (a live link, a tlog, a DataFlash log) hands pymavlink messages to
:meth:`Pipeline.process`, with the log's own time stamp when it has one. The
:class:`~mavekf.decode.mavlink_to_si.MavlinkDecoder` turns each into SI samples;
the estimator (``CascadedEKF`` or ``VGO``, same interface) fuses them; *sinks*
receive what comes out. ``run`` and ``replay`` differ only in their source and
their sinks, so a replayed flight reproduces what the daemon did.

The sink interface
==================

Subclass :class:`Sink` and override what you need (every method has a no-op
default, and the pipeline only calls the ones a sink overrides, so unused hooks
cost nothing on the hot path):

``on_input(msg, log_time_s)``
    Every message given to the pipeline, *before* it is decoded (an output tlog
    writes it, then whatever estimate it produced right after it).
``on_estimate(est, due, log_time_s, boot_time_s)``
    An :class:`~mavekf.samples.Estimate` after an IMU sample, whenever at least
    one output is due. ``due`` is a bit set of :data:`ATTITUDE`,
    :data:`WIND`, :data:`POSITION`, :data:`STATUS`, scheduled on the
    *autopilot's* clock at the rates of the ``[output]`` config section (so
    replay reproduces the live schedule). ``boot_time_s`` is the autopilot time
    to stamp outputs with (``time_boot_ms`` = its ×1000); ``log_time_s`` is the
    source's time of the input message (``None`` live).
``on_reference(ref, log_time_s)``
    Each :class:`~mavekf.samples.Reference` the decoder finds (simulator truth,
    the autopilot's own ATTITUDE / AHRS2 / WIND / GLOBAL_POSITION_INT), for
    comparison only.
``on_event(text, severity, log_time_s)``
    A state change as one line of text: from the decoder (autopilot reboot,
    time jump, sensor source chosen), from the estimator (``pop_events()``:
    initialised, GPS lost, stage reset, ...) and from the cross-check. Severity
    is a MAV_SEVERITY value (4 warning, 5 notice, 6 info).
``close()``
    End of the source.

A sink must not raise; if one does, the pipeline logs it (rate-limited) and
carries on: a broken plot must not stop a flight's estimation.
"""

from __future__ import annotations

import logging
import math
import time as _time
from typing import Iterable, Optional

from mavekf.constants import wrap_pi
from mavekf.estimation.estimate_lead import lead_estimate
from mavekf.samples import GpsFix, ImuSample, PressureSample, Reference

log = logging.getLogger("mavekf.pipeline")

ATTITUDE = 1
WIND = 2
POSITION = 4
STATUS = 8

SEV_WARNING = 4
SEV_NOTICE = 5
SEV_INFO = 6


class Sink:
    """Base class of everything that consumes the pipeline's output (see module doc)."""

    def on_input(self, msg, log_time_s: Optional[float]) -> None:
        pass

    def on_estimate(self, est, due: int, log_time_s: Optional[float], boot_time_s: float) -> None:
        pass

    def on_reference(self, ref: Reference, log_time_s: Optional[float]) -> None:
        pass

    def on_event(self, text: str, severity: int, log_time_s: Optional[float]) -> None:
        pass

    def close(self) -> None:
        pass


def _overrides(sink, name: str) -> bool:
    return getattr(type(sink), name, None) is not getattr(Sink, name)


class CrossCheck:
    """Compares our attitude with the autopilot's own (ATTITUDE → ``autopilot``,
    AHRS2 → ``autopilot2``) and reports when they disagree beyond a threshold for
    longer than ``duration_s`` of autopilot time — a second opinion on the
    autopilot's estimator, which no autopilot offers itself."""

    def __init__(self, config):
        self.cfg = config
        self.tilt = math.radians(config.tilt_threshold_deg)
        self.yaw = math.radians(config.yaw_threshold_deg)
        self._since: dict = {}
        self._warned: dict = {}
        self.max_diff_deg: dict = {}
        """Largest roll/pitch/yaw difference seen per source, degrees."""
        self.disagreeing: dict = {}

    def check(self, ref: Reference, est) -> Optional[tuple]:
        if est is None or ref.roll_rad is None:
            return None
        src = ref.source
        dr = abs(wrap_pi(ref.roll_rad - est.roll_rad))
        dp = abs(wrap_pi(ref.pitch_rad - est.pitch_rad))
        dy = abs(wrap_pi(ref.yaw_rad - est.yaw_rad)) if est.health.heading_ok else 0.0
        m = self.max_diff_deg.setdefault(src, [0.0, 0.0, 0.0])
        for i, d in enumerate((dr, dp, dy)):
            if math.degrees(d) > m[i]:
                m[i] = math.degrees(d)
        bad = dr > self.tilt or dp > self.tilt or dy > self.yaw
        t = ref.time_s
        if not bad:
            self._since.pop(src, None)
            if self.disagreeing.pop(src, False):
                return (f"agree again with {src} attitude", SEV_INFO)
            return None
        since = self._since.setdefault(src, t)
        if t - since < self.cfg.duration_s:
            return None
        last = self._warned.get(src)
        if self.disagreeing.get(src) and last is not None and t - last < self.cfg.repeat_s:
            return None
        self._warned[src] = t
        self.disagreeing[src] = True
        return (f"{src} disagrees: dR {math.degrees(dr):.0f} dP {math.degrees(dp):.0f} dY {math.degrees(dy):.0f} deg", SEV_WARNING)


class Pipeline:
    """Feeds decoded samples to the estimator and its output to the sinks.

    Parameters
    ----------
    decoder:
        a :class:`~mavekf.decode.mavlink_to_si.MavlinkDecoder` (or anything with
        ``feed(msg) -> samples``, an ``events`` list and ``now``).
    estimator:
        ``CascadedEKF`` / ``VGO``: ``update_imu/update_pressure/update_gps``,
        ``reset_all(reason)``, ``estimate``, ``pop_events()``.
    sinks:
        :class:`Sink` instances.
    output:
        an :class:`~mavekf.config.OutputConfig` (rates); defaults if ``None``.
    crosscheck:
        a :class:`~mavekf.config.CrosscheckConfig`, or ``None`` for no cross-check.
    """

    def __init__(self, decoder, estimator, sinks: Iterable[Sink] = (), output=None, crosscheck=None):
        from mavekf.config import OutputConfig

        self.decoder = decoder
        self.estimator = estimator
        self.sinks = list(sinks)
        self.sinks_changed: list = []
        """Called (no arguments) after :meth:`add_sink`: a link that decodes only
        what the sinks read re-derives its set (the daemon's)."""
        self.output = output or OutputConfig()
        self.crosscheck = CrossCheck(crosscheck) if crosscheck is not None and crosscheck.enabled else None
        self._rebind()
        o = self.output

        def period(hz):
            return 1.0 / hz if hz > 0 else math.inf

        # 0.9: tolerate jitter so 50 Hz out of a 50 Hz IMU is every sample
        self._periods = (
            (ATTITUDE, 0.0 if o.attitude_every_sample else 0.9 * period(o.attitude_rate_hz)),
            (WIND, 0.9 * period(o.wind_rate_hz)),
            (POSITION, 0.9 * period(o.position_rate_hz)),
            (STATUS, 0.9 * period(o.status_rate_hz)),
        )
        self._last_out = {bit: -math.inf for bit, _ in self._periods}
        self._next_due = -math.inf
        self._boot = None
        self.last_estimate = None
        self.n_messages = 0
        self._n_imu = self._n_pressure = self._n_gps = self._n_ref = 0
        self.n_estimates = 0
        self.errors: dict = {}
        self._err_log_t: dict = {}
        self._log_time = None

    def _rebind(self) -> None:
        s = self.sinks
        self._on_input = [x.on_input for x in s if _overrides(x, "on_input")]
        self._on_estimate = [x.on_estimate for x in s if _overrides(x, "on_estimate")]
        self._on_reference = [x.on_reference for x in s if _overrides(x, "on_reference")]
        self._on_event = [x.on_event for x in s if _overrides(x, "on_event")]

    def add_sink(self, sink: Sink) -> None:
        self.sinks.append(sink)
        self._rebind()
        for f in self.sinks_changed:
            f()

    @property
    def reads_every_input(self) -> bool:
        """A sink sees every message as it came (``on_input``: a tlog copy)."""
        return bool(self._on_input)

    @property
    def reads_references(self) -> bool:
        """A sink takes the simulator's truth (``on_reference``)."""
        return bool(self._on_reference)

    # ------------------------------------------------------------------

    @property
    def n_samples(self) -> dict:
        """Samples fused (and references seen) so far, by kind."""
        return {"imu": self._n_imu, "pressure": self._n_pressure, "gps": self._n_gps, "reference": self._n_ref}

    def process(self, msg, log_time_s: Optional[float] = None) -> None:
        """Decode one message, fuse its samples, and hand what is due to the sinks."""
        # The hot path of replay (~10⁵ calls/s): counters are plain ints, a
        # sink is called directly inside the try (no wrapper call per sink),
        # and the output schedule is looked at only when an output can be due.
        self.n_messages += 1
        if self._on_input:
            for f in self._on_input:
                try:
                    f(msg, log_time_s)
                except Exception as exc:
                    self._sink_error(f, exc)
        dec = self.decoder
        samples = dec.feed(msg)
        if dec.events:
            self._log_time = log_time_s
            self._decoder_events()
        if not samples:
            return
        ekf = self.estimator
        for s in samples:
            kind = type(s)
            try:
                if kind is ImuSample:
                    ekf.update_imu(s)
                    self._n_imu += 1
                    if s.time_s >= self._next_due:
                        self._outputs(s.time_s, log_time_s)
                elif kind is Reference:
                    self._n_ref += 1
                    self._reference(s, log_time_s)
                elif kind is PressureSample:
                    ekf.update_pressure(s)
                    self._n_pressure += 1
                elif kind is GpsFix:
                    ekf.update_gps(s)
                    self._n_gps += 1
            except Exception as exc:  # a bug must cost one sample, not the flight
                self._error("estimator", exc)
                try:
                    ekf.reset_all(f"internal error: {type(exc).__name__}")
                except Exception as exc2:
                    self._error("estimator_reset", exc2)

    def _outputs(self, t: float, log_time_s) -> None:
        """The outputs due at IMU time ``t`` (``t >= self._next_due``): build the estimate, call the sinks."""
        due = 0
        nxt = math.inf
        last = self._last_out
        for bit, per in self._periods:
            if t - last[bit] >= per:
                due |= bit
                last[bit] = t
            n = last[bit] + per
            if n < nxt:
                nxt = n
        self._next_due = nxt
        if not due:
            return
        est = self.estimator.estimate
        events = self.estimator.pop_events()
        if events:
            self._estimator_events(events, log_time_s)
        if est is None:
            return
        lead = getattr(self.decoder, "imu_delay_s", 0.0)
        if lead:  # the IMU samples were stamped before their messages: back to the message's time
            est = lead_estimate(est, lead)
            t += lead
        self.last_estimate = est
        self.n_estimates += 1
        for f in self._on_estimate:
            try:
                f(est, due, log_time_s, t)
            except Exception as exc:
                self._sink_error(f, exc)

    def _reference(self, ref: Reference, log_time_s) -> None:
        for f in self._on_reference:
            try:
                f(ref, log_time_s)
            except Exception as exc:
                self._sink_error(f, exc)
        cc = self.crosscheck
        if cc is not None and ref.roll_rad is not None and ref.source != "truth":
            r = cc.check(ref, self.last_estimate)
            if r is not None:
                self._emit(r[0], r[1], log_time_s)

    def _decoder_events(self) -> None:
        for kind, text in self.decoder.pop_events():
            if kind in ("reboot", "jump"):
                self._emit(text, SEV_WARNING, self._log_time)
                try:
                    self.estimator.reset_all(text)
                except Exception as exc:
                    self._error("estimator_reset", exc)
                for bit in self._last_out:
                    self._last_out[bit] = -math.inf
                self._next_due = -math.inf
                self.last_estimate = None
                self._estimator_events(self.estimator.pop_events(), self._log_time)
            else:
                dec = self.decoder
                if (kind == "vehicle" and hasattr(self.estimator, "set_vehicle")
                        and (getattr(dec, "vehicle_type", None) is not None or getattr(dec, "vehicle", None) is not None
                             or getattr(dec, "fixed_wing", False))):
                    # the vehicle type is known (HEARTBEAT, firmware banner or a
                    # plane parameter): the accelerometer's centripetal term is a
                    # fixed-wing model
                    self.estimator.set_vehicle(bool(getattr(dec, "fixed_wing", True)))
                self._emit(text, SEV_INFO, self._log_time)

    def _estimator_events(self, events, log_time_s) -> None:
        # typed events (mavekf.estimation.events): the estimator says how much
        # each matters; a plain line from a foreign estimator is a notice
        for ev in events:
            if isinstance(ev, str):
                self._emit(ev, SEV_NOTICE, log_time_s)
            else:
                self._emit(ev.text, int(ev.severity), log_time_s)

    def _emit(self, text: str, severity: int, log_time_s) -> None:
        log.log(logging.WARNING if severity <= SEV_WARNING else logging.INFO, "%s%s", log_time_prefix(log_time_s), text)
        for f in self._on_event:
            self._call(f, text, severity, log_time_s)

    def _call(self, f, *args) -> None:
        try:
            f(*args)
        except Exception as exc:
            self._sink_error(f, exc)

    def _sink_error(self, f, exc: Exception) -> None:
        self._error(getattr(f, "__qualname__", "sink"), exc)

    def _error(self, where: str, exc: Exception) -> None:
        self.errors[where] = n = self.errors.get(where, 0) + 1
        now = _time.monotonic()
        if now - self._err_log_t.get(where, -1e9) > 10.0:
            self._err_log_t[where] = now
            log.error("%s failed (%d so far): %s: %s", where, n, type(exc).__name__, exc, exc_info=n == 1)

    def close(self) -> None:
        for s in self.sinks:
            try:
                s.close()
            except Exception as exc:
                self._error("close", exc)


def log_time_prefix(log_time_s: Optional[float]) -> str:
    """``[log 14:49:10.3 UTC] `` for a wall-clock log time (tlog, GPS-timed logs),
    ``[log 123.4 s] `` for a boot-time one, nothing live (``None``)."""
    if log_time_s is None or not math.isfinite(log_time_s):
        return ""
    if log_time_s > 946684800.0:  # after 2000-01-01: UNIX time
        t = _time.gmtime(log_time_s)
        return f"[log {t.tm_hour:02d}:{t.tm_min:02d}:{t.tm_sec + (log_time_s % 1.0):04.1f} UTC] "
    return f"[log {log_time_s:.1f} s] "

