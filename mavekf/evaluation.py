"""Error statistics of our estimate against truth and against the autopilot, per flight phase.

The one place where estimates are recorded and compared with a reference:
``mavekf replay``, ``mavekf demo``, ``mavekf bench accuracy`` and
``mavekf bench faults`` all use it.

:class:`Recorder` is a pipeline sink that keeps every estimate the pipeline
hands out, every :class:`~mavekf.samples.Reference` the decoder found
(simulator truth, the autopilot's ATTITUDE / AHRS2 / GLOBAL_POSITION_INT /
WIND, DataFlash ATT / AHR2), the estimator's events and, once a second, its
rejection and reset counters. :func:`error_series` forms the errors (with
the log time of each, for time windows), :func:`evaluate` and
:func:`summarise` turn them into statistics per phase.

How errors are formed
=====================

At each reference sample time the estimate is *interpolated* (linearly, angles
unwrapped first) between the two estimates around it; reference samples
outside the estimate's span, or in a gap of more than ``max_gap_s`` between
estimates, or in another autopilot boot, are not compared. Quantities:

``roll_deg, pitch_deg, yaw_deg``   ours − reference, wrapped to ±180°
``hpos_m``                         horizontal distance between the two positions (≥ 0)
``alt_m``                          ours − reference altitude (MSL)
``groundspeed_mps``                ours − |reference (vn, ve)|
``airspeed_mps``                   ours − reference airspeed (simulator truth)
``wind_mps``                       ours − reference wind *speed*
``wind_dir_deg``                   ours − reference direction the wind comes from, wrapped;
                                   only where the reference wind exceeds 1 m/s

Roll and pitch are compared where the estimator says ``attitude_ok``, yaw
where it says ``heading_ok`` (accuracy of what it claims); with
``only_valid=False`` (the fault benchmark) every estimate is compared, so a
state that is lost counts against it.

Statistics per (phase, quantity): ``mean`` is the mean absolute deviation
(the paper's "deviation"), ``var`` the variance of the signed error (of the
distance for ``hpos_m``), ``rms`` the root mean square, ``bias`` the signed
mean, ``max`` the largest absolute error, ``n`` the number of compared
samples. :class:`Moments` keeps the sums so that several runs (seeds) pool
exactly.

Phases come from the simulator's ``PHASE`` labels in the log (climb, cruise,
loiter, descent); every sample also counts in ``all``.
"""

from __future__ import annotations

import math
from array import array
from dataclasses import dataclass
from typing import NamedTuple, Optional

import numpy as np

from mavekf.constants import wrap_deg
from mavekf.pipeline import Sink

QUANTITIES = ("roll_deg", "pitch_deg", "yaw_deg", "hpos_m", "alt_m", "airspeed_mps",
              "groundspeed_mps", "wind_mps", "wind_dir_deg")
PHASES = ("climb", "cruise", "loiter", "descent")
EARTH_RADIUS_M = 6378137.0
R2D = 180.0 / math.pi

# Columns of the recorded estimate array (one row per estimate).
EST_FIELDS = (
    "log_time_s", "boot_time_s", "boot",
    "roll", "pitch", "yaw", "roll_sd", "pitch_sd", "yaw_sd",
    "north_m", "east_m", "alt_m", "north_sd", "east_sd", "alt_sd",
    "lat_deg", "lon_deg", "groundspeed_mps", "course", "groundspeed_sd", "course_sd",
    "wind_n", "wind_e", "wind_n_sd", "wind_e_sd", "airspeed", "airspeed_sd",
    "climb_rate", "climb_rate_sd",
    "att_ratio", "hdg_ratio", "nav_ratio",
    "attitude_ok", "heading_ok", "navigation_ok", "gps_ok", "mag_used", "airspeed_measured",
)
EST_INDEX = {name: i for i, name in enumerate(EST_FIELDS)}
"""Column of each of :data:`EST_FIELDS` in :meth:`Recorder.estimates`."""
_COL = EST_INDEX

REF_FIELDS = ("roll_rad", "pitch_rad", "yaw_rad", "lat_deg", "lon_deg", "alt_m", "vn_mps", "ve_mps",
              "vd_mps", "wind_north_mps", "wind_east_mps", "airspeed_mps")
# A reference row: boot, autopilot time, REF_FIELDS, then the log time it arrived at
# (nan where the source has none): messages without a time of their own (SIMSTATE,
# AHRS2, WIND) are paired best by when they were logged.
_REF_WIDTH = 3 + len(REF_FIELDS)


class Recorder(Sink):
    """Keeps estimates and references for evaluation and plots.

    Rows are packed into ``array('d')`` buffers (8 bytes a value): a 20-minute
    flight at 50 estimates/s and 100 truth samples/s stays at a few tens of MB,
    where tuples of Python floats would take several times that."""

    MAX_EVENTS = 1000

    def __init__(self, boot_of=None):
        self._est = array("d")
        self.n_estimates = 0
        self._refs: dict = {}
        self.phases: list = []  # (boot, time, phase, log_time)
        self.events: list = []  # (log_time, severity, text), the first MAX_EVENTS
        self.health_snapshots: list = []
        """(log_time, rejected counters, reset counters) of the estimator, once a second."""
        self._next_snapshot = -math.inf
        self._boot_of = boot_of  # callable → the decoder's current boot counter

    def on_estimate(self, est, due, log_time_s, boot_time_s):
        h = est.health
        self._est.extend((
            log_time_s if log_time_s is not None else math.nan, boot_time_s,
            self._boot_of() if self._boot_of is not None else 0,
            est.roll_rad, est.pitch_rad, est.yaw_rad, est.roll_sd, est.pitch_sd, est.yaw_sd,
            est.north_m, est.east_m, est.alt_m, est.north_sd, est.east_sd, est.alt_sd,
            est.lat_deg, est.lon_deg, est.groundspeed_mps, est.course_rad, est.groundspeed_sd, est.course_sd,
            est.wind_north_mps, est.wind_east_mps, est.wind_north_sd, est.wind_east_sd,
            est.airspeed_mps, est.airspeed_sd, est.climb_rate_mps, est.climb_rate_sd,
            h.attitude_test_ratio, h.heading_test_ratio, h.navigation_test_ratio,
            h.attitude_ok, h.heading_ok, h.navigation_ok, h.gps_ok, h.mag_used, h.airspeed_measured,
        ))
        self.n_estimates += 1
        if log_time_s is not None and log_time_s >= self._next_snapshot:
            self._next_snapshot = log_time_s + 1.0
            self.health_snapshots.append((log_time_s, dict(h.rejected), dict(h.resets)))

    def on_reference(self, ref, log_time_s):
        nan = math.nan
        lt = nan if log_time_s is None else log_time_s
        if ref.phase is not None:
            self.phases.append((ref.boot, ref.time_s, ref.phase, lt))
        buf = self._refs.get(ref.source)
        if buf is None:
            buf = self._refs[ref.source] = array("d")
        if ref.lat_deg == 0.0 and ref.lon_deg == 0.0:
            # lat = lon = 0 is how autopilots say "no position yet" (GLOBAL_POSITION_INT,
            # AHRS2 before the EKF origin is set): not a reference for position or altitude
            ref = ref._replace(lat_deg=None, lon_deg=None, alt_m=None)
        buf.extend((ref.boot, ref.time_s, *(nan if v is None else v for v in ref[2:14]), lt))

    def on_event(self, text, severity, log_time_s):
        if len(self.events) < self.MAX_EVENTS:
            self.events.append((log_time_s, severity, text))

    # ------------------------------------------------------------ arrays

    @property
    def sources(self) -> list:
        return sorted(self._refs)

    def estimates(self) -> np.ndarray:
        """One row per estimate, columns :data:`EST_FIELDS` (index: :data:`EST_INDEX`)."""
        if not self._est:
            return np.zeros((0, len(EST_FIELDS)))
        return np.frombuffer(self._est, dtype=float).reshape(-1, len(EST_FIELDS)).copy()

    def estimate_columns(self, *names: str) -> tuple:
        """The named columns of :meth:`estimates` (one array each, in order)."""
        E = self.estimates()
        return tuple(E[:, EST_INDEX[n]] for n in names)

    def references(self, source: str) -> Optional[np.ndarray]:
        """Rows (boot, time, *REF_FIELDS, log_time_s) of ``source``; nan where a message lacks the field."""
        buf = self._refs.get(source)
        if not buf:
            return None
        return np.frombuffer(buf, dtype=float).reshape(-1, _REF_WIDTH)

    def reference_series(self, source: str, fields: tuple, log_time: bool = False) -> Optional[np.ndarray]:
        """Rows (boot, time, *fields) of the references of ``source`` that carry all ``fields``
        (``"log_time_s"`` is one: the log time the reference arrived at); with ``log_time``
        that log time is appended as a last column without being required (nan where none)."""
        R = self.references(source)
        if R is None:
            return None
        cols = [0, 1] + [_REF_WIDTH - 1 if f == "log_time_s" else 2 + REF_FIELDS.index(f) for f in fields]
        if log_time:
            cols.append(_REF_WIDTH - 1)
        R = R[:, cols]
        keep = np.all(np.isfinite(R[:, 2:2 + len(fields)]), axis=1)
        return R[keep] if keep.any() else None


@dataclass
class Moments:
    """Sums for pooled statistics: n, Σ|e|, Σe, Σe², max |e|."""

    n: int = 0
    s_abs: float = 0.0
    s: float = 0.0
    s2: float = 0.0
    max_abs: float = 0.0

    def add(self, errors: np.ndarray) -> None:
        e = errors[np.isfinite(errors)]
        if not e.size:
            return
        self.n += int(e.size)
        a = np.abs(e)
        self.s_abs += float(a.sum())
        self.s += float(e.sum())
        self.s2 += float((e * e).sum())
        self.max_abs = max(self.max_abs, float(a.max()))

    def merge(self, other: "Moments") -> None:
        self.n += other.n
        self.s_abs += other.s_abs
        self.s += other.s
        self.s2 += other.s2
        self.max_abs = max(self.max_abs, other.max_abs)

    def stats(self) -> Optional[dict]:
        if self.n == 0:
            return None
        n = self.n
        mean_sq = self.s2 / n
        bias = self.s / n
        return {"mean": self.s_abs / n, "var": max(0.0, mean_sq - bias * bias), "rms": math.sqrt(mean_sq),
                "bias": bias, "max": self.max_abs, "n": n}

    def to_list(self) -> list:
        return [self.n, self.s_abs, self.s, self.s2, self.max_abs]

    @classmethod
    def from_list(cls, v) -> "Moments":
        return cls(int(v[0]), float(v[1]), float(v[2]), float(v[3]), float(v[4]) if len(v) > 4 else 0.0)


def _interp(t_est, y_est, t_ref, angle=False, max_gap_s=0.5):
    """``y_est`` at ``t_ref``, linearly between the finite estimates around each time;
    nan outside their span or inside a gap longer than ``max_gap_s``."""
    fin = np.isfinite(y_est)
    t, y = t_est[fin], y_est[fin]
    out = np.full(np.shape(t_ref), np.nan)
    if t.size < 2:
        return out
    if angle:
        y = np.unwrap(y)
    ok = _valid_mask(t, t_ref, max_gap_s)
    out[ok] = np.interp(t_ref[ok], t, y)
    return out


def _valid_mask(t_est: np.ndarray, t_ref: np.ndarray, max_gap_s: float) -> np.ndarray:
    """Reference times inside the estimate span and not inside a gap."""
    if t_est.size < 2:
        return np.zeros(t_ref.shape, dtype=bool)
    i = np.searchsorted(t_est, t_ref)
    ok = (i > 0) & (i < t_est.size)
    i = np.clip(i, 1, t_est.size - 1)
    gap = t_est[i] - t_est[i - 1]
    return ok & (gap <= max_gap_s)


def _phase_labels(phases: list, boot: float, t: np.ndarray) -> np.ndarray:
    """Phase name per time (step function of the last label at or before it); '' where unknown."""
    labels = np.full(t.shape, "", dtype=object)
    pts = [(pt, name) for (pb, pt, name, _) in phases if pb == boot]
    if not pts:
        return labels
    pts.sort()
    pt = np.array([p[0] for p in pts])
    names = np.array([p[1] for p in pts], dtype=object)
    j = np.searchsorted(pt, t, side="right") - 1
    has = j >= 0
    labels[has] = names[j[has]]
    return labels


class ErrorSeries(NamedTuple):
    """The errors of one quantity, one per compared reference sample."""

    error: np.ndarray
    """ours − reference (see the module docstring for each quantity)."""
    phase: np.ndarray
    """Flight-phase label of each sample ('' where the log has none)."""
    log_time_s: np.ndarray
    """Log time at which the reference sample arrived (one time line across reboots)."""


def error_series(rec: Recorder, source: str, max_gap_s: float = 0.5, only_valid: bool = True) -> dict:
    """{quantity: :class:`ErrorSeries`} of our estimate against reference ``source``.

    ``only_valid``: compare roll/pitch only where ``attitude_ok`` and yaw only
    where ``heading_ok``; False compares every estimate (an unknown one,
    nan, gives a nan error)."""
    E = rec.estimates()
    parts: dict = {}
    if E.shape[0] < 2:
        return {}
    C = EST_INDEX
    for boot in np.unique(E[:, C["boot"]]):
        Eb = E[E[:, C["boot"]] == boot]
        t_est = Eb[:, C["boot_time_s"]]
        order = np.argsort(t_est, kind="stable")
        Eb, t_est = Eb[order], t_est[order]
        # keep strictly increasing times for interpolation
        keep = np.concatenate([[True], np.diff(t_est) > 0])
        Eb, t_est = Eb[keep], t_est[keep]
        if t_est.size < 2:
            continue
        # a low-rate log (1-4 Hz IMU) has estimates 0.25-1 s apart: widen the gap allowance
        gap = max(max_gap_s, 3.0 * float(np.median(np.diff(t_est))))
        for q, err, R, sel in _boot_errors(rec, source, boot, Eb, t_est, gap, only_valid):
            lab = _phase_labels(rec.phases, boot, R[:, 1])
            lt = R[:, -1]
            if sel is not None:
                err, lab, lt = err[sel], lab[sel], lt[sel]
            parts.setdefault(q, []).append((err, lab, lt))
    return {q: ErrorSeries(*(np.concatenate([p[i] for p in ps]) for i in range(3))) for q, ps in parts.items()}


def _boot_errors(rec: Recorder, source: str, boot, Eb, t_est, gap: float, only_valid: bool):
    """(quantity, errors, reference rows with the log time last, selection or None)
    of one boot's estimates ``Eb`` (times ``t_est``, increasing)."""
    C = EST_INDEX

    def at(col, tr, angle=False):
        return _interp(t_est, Eb[:, C[col]], tr, angle=angle, max_gap_s=gap)

    def series(fields):
        R = rec.reference_series(source, fields, log_time=True)
        if R is None:
            return None
        R = R[R[:, 0] == boot]
        return R if R.shape[0] else None

    R = series(("roll_rad", "pitch_rad", "yaw_rad"))
    if R is not None:
        tr = R[:, 1]
        ok_att = at("attitude_ok", tr) > 0.5 if only_valid else None
        ok_hdg = at("heading_ok", tr) > 0.5 if only_valid else None
        for q, col, rcol, okm in (("roll_deg", "roll", 2, ok_att), ("pitch_deg", "pitch", 3, ok_att),
                                  ("yaw_deg", "yaw", 4, ok_hdg)):
            yield q, wrap_deg((at(col, tr, angle=True) - R[:, rcol]) * R2D), R, okm
    R = series(("lat_deg", "lon_deg"))
    if R is not None:
        tr = R[:, 1]
        dn = np.radians(at("lat_deg", tr) - R[:, 2]) * EARTH_RADIUS_M
        de = np.radians(at("lon_deg", tr) - R[:, 3]) * EARTH_RADIUS_M * np.cos(np.radians(R[:, 2]))
        yield "hpos_m", np.hypot(dn, de), R, None
    for q, col, fields in (("alt_m", "alt_m", ("alt_m",)), ("airspeed_mps", "airspeed", ("airspeed_mps",))):
        R = series(fields)
        if R is not None:
            yield q, at(col, R[:, 1]) - R[:, 2], R, None
    R = series(("vn_mps", "ve_mps"))
    if R is not None:
        yield "groundspeed_mps", at("groundspeed_mps", R[:, 1]) - np.hypot(R[:, 2], R[:, 3]), R, None
    # wind: north and east may come in separate references (simulator NAMED_VALUE_FLOATs)
    Rn, Re = series(("wind_north_mps",)), series(("wind_east_mps",))
    if Rn is not None and Re is not None:
        tr = Rn[:, 1]
        wn = Rn[:, 2]
        we = np.interp(tr, Re[:, 1], Re[:, 2]) if Re.shape[0] > 1 else np.full(tr.shape, Re[0, 2])
        en, ee = at("wind_n", tr), at("wind_e", tr)
        yield "wind_mps", np.hypot(en, ee) - np.hypot(wn, we), Rn, None
        d_ref = np.degrees(np.arctan2(-we, -wn))
        d_est = np.degrees(np.arctan2(-ee, -en))
        yield "wind_dir_deg", wrap_deg(d_est - d_ref), Rn, np.hypot(wn, we) > 1.0


def moments_by_phase(errors: dict, since_log_s: Optional[float] = None) -> dict:
    """{phase (incl. 'all'): {quantity: Moments}} from :func:`error_series` output;
    ``since_log_s``: only samples that arrived at or after this log time."""
    out: dict = {}
    for q, (e, lab, lt) in errors.items():
        fin = np.isfinite(e)
        if since_log_s is not None:
            fin &= lt >= since_log_s
        e, lab = e[fin], lab[fin]
        out.setdefault("all", {})[q] = m = Moments()
        m.add(e)
        for ph in PHASES:
            sel = lab == ph
            if sel.any():
                mm = Moments()
                mm.add(e[sel])
                out.setdefault(ph, {})[q] = mm
    return out


def stats_by_phase(moments: dict) -> dict:
    return {ph: {q: m.stats() for q, m in qs.items() if m.n} for ph, qs in moments.items()}


def evaluate(rec: Recorder) -> dict:
    """{source: {phase: {quantity: stats}}} for every reference source in the log."""
    return {src: stats_by_phase(moments_by_phase(error_series(rec, src))) for src in rec.sources}


def first_log_time(rec: Recorder) -> Optional[float]:
    """The earliest log time of an estimate or a reference (the flight's t = 0 on the log's time line)."""
    ts = []
    for src in rec.sources:
        lt = rec.references(src)[:, -1]
        if np.isfinite(lt).any():
            ts.append(float(np.nanmin(lt)))
    if rec.n_estimates:
        lt = rec.estimate_columns("log_time_s")[0]
        if np.isfinite(lt).any():
            ts.append(float(np.nanmin(lt)))
    ts = [t for t in ts if math.isfinite(t)]
    return min(ts) if ts else None


def summarise(rec: Recorder, source: str = "truth", skip_s: float = 0.0) -> dict:
    """{phase: {quantity: stats}} against ``source``, leaving out the first
    ``skip_s`` seconds of the log (the initial alignment)."""
    t0 = first_log_time(rec)
    since = None if t0 is None else t0 + skip_s
    return stats_by_phase(moments_by_phase(error_series(rec, source), since))
