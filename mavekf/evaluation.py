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

Two ways of pairing an estimate with its reference, one set of formulas for
the errors of a pair (:func:`error_series`, ``pairing=``):

``"interpolate"`` (replay, demo, ``bench accuracy``, ``bench faults``)
    At each reference sample time the estimate is *interpolated* (linearly,
    angles unwrapped first) between the two estimates around it; reference
    samples outside the estimate's span, or in a gap of more than
    ``max_gap_s`` between estimates, or in another autopilot boot, are not
    compared. Times are the autopilot's (the reference's own).
``"nearest"`` (``bench reallog``, the way issue 10 measures recorded flights)
    Each estimate is paired with the reference sample *nearest in time* in
    the same boot, not interpolated, on the ``clock`` given: ``"log"`` time
    (SIMSTATE / AHRS2 / WIND carry no time of their own, and the decoder
    stamps them with the autopilot time of the message before them, so
    nearest in autopilot time is not nearest in fact) or ``"autopilot"``
    time. Pairs further apart than ``max_dt`` are not compared (the truth
    wind, slower and smooth, ``max_dt + 0.5`` s). The estimate may be ours
    or another reference source (``of="autopilot"``: the autopilot's own
    estimate against the truth). A log without a truth wind may be given a
    constant one (``truth_wind``).

Quantities:

``roll_deg, pitch_deg, yaw_deg``   ours − reference, wrapped to ±180°
``hpos_m``                         horizontal distance between the two positions (≥ 0)
``alt_m``                          ours − reference altitude (MSL)
``groundspeed_mps``                ours − |reference (vn, ve)|
``airspeed_mps``                   ours − reference airspeed (simulator truth)
``wind_mps``                       ours − reference wind *speed*
``wind_dir_deg``                   ours − reference direction the wind comes from, wrapped;
                                   only where the reference wind exceeds 1 m/s
``wind_vec_mps``                   |ours − reference| of the horizontal wind vector (≥ 0)

With ``pairing="nearest"`` the quantities are roll, pitch, yaw, ``hpos_m``, ``alt_m``
and ``wind_vec_mps``.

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
import struct
from array import array
from dataclasses import dataclass
from typing import NamedTuple, Optional

import numpy as np

from mavekf.constants import wrap_deg
from mavekf.pipeline import Sink
from mavekf.samples import Estimate, EstimatorHealth

# the quantities of the accuracy tables; error_series also gives wind_vec_mps (bench reallog's)
QUANTITIES = ("roll_deg", "pitch_deg", "yaw_deg", "hpos_m", "alt_m", "airspeed_mps",
              "groundspeed_mps", "wind_mps", "wind_dir_deg")
PHASES = ("climb", "cruise", "loiter", "descent")
EARTH_RADIUS_M = 6378137.0
R2D = 180.0 / math.pi
_NAN = math.nan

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

REF_FIELDS = ("roll_rad", "pitch_rad", "yaw_rad", "lat_deg", "lon_deg", "alt_m", "vn_mps", "ve_mps",
              "vd_mps", "wind_north_mps", "wind_east_mps", "airspeed_mps")
# A reference row: boot, autopilot time, REF_FIELDS, then the log time it arrived at
# (nan where the source has none): messages without a time of their own (SIMSTATE,
# AHRS2, WIND) are paired best by when they were logged.
_REF_WIDTH = 3 + len(REF_FIELDS)
# The Estimate / EstimatorHealth fields of a recorded row, in EST_FIELDS order after boot
_EST_ROW = Estimate._fields[1:27]
_HEALTH_ROW = EstimatorHealth._fields[6:9] + EstimatorHealth._fields[:6]
# A row is packed into native doubles and appended as bytes: array('d').extend
# converts a tuple item by item through the generic float parser (~4× slower at
# a reference's 15 values and an estimate's 38; the values are the same doubles).
_pack_est = struct.Struct(f"{len(EST_FIELDS)}d").pack
_pack_ref = struct.Struct(f"{_REF_WIDTH}d").pack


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
        # one row of EST_FIELDS by slices (called at every 50 Hz output of a
        # replay): roll .. climb_rate_sd are the Estimate's fields 1-26 in
        # order, then the health's three test ratios and its six flags
        h = est.health
        head = (log_time_s if log_time_s is not None else math.nan, boot_time_s,
                self._boot_of() if self._boot_of is not None else 0)
        if type(est) is Estimate and type(h) is EstimatorHealth:
            self._est.frombytes(_pack_est(*head, *est[1:27], *h[6:9], *h[:6]))
        else:  # anything with the same attributes (a foreign estimator, a test)
            self._est.frombytes(_pack_est(*head, *[getattr(est, n) for n in _EST_ROW], *[getattr(h, n) for n in _HEALTH_ROW]))
        self.n_estimates += 1
        if log_time_s is not None and log_time_s >= self._next_snapshot:
            self._next_snapshot = log_time_s + 1.0
            self.health_snapshots.append((log_time_s, dict(h.rejected), dict(h.resets)))

    def on_reference(self, ref, log_time_s):
        # called for half of a simulator log's messages
        lt = _NAN if log_time_s is None else log_time_s
        if ref.phase is not None:
            self.phases.append((ref.boot, ref.time_s, ref.phase, lt))
        buf = self._refs.get(ref.source)
        if buf is None:
            buf = self._refs[ref.source] = array("d")
        vals = ref[2:14]
        if ref.lat_deg == 0.0 and ref.lon_deg == 0.0:
            # lat = lon = 0 is how autopilots say "no position yet" (GLOBAL_POSITION_INT,
            # AHRS2 before the EKF origin is set): not a reference for position or altitude
            vals = vals[:3] + (None, None, None) + vals[6:]
        # a reference fills only the fields its message carries: nan for the others
        buf.frombytes(_pack_ref(ref.boot, ref.time_s, *[_NAN if v is None else v for v in vals], lt))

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
    """The errors of one quantity, one per compared pair."""

    error: np.ndarray
    """ours − reference (see the module docstring for each quantity)."""
    phase: np.ndarray
    """Flight-phase label of each sample ('' where the log has none)."""
    log_time_s: np.ndarray
    """Log time of each pair (one time line across reboots): the reference sample's
    arrival when interpolating, the estimate's when pairing nearest."""
    boot: np.ndarray
    """Autopilot boot of each pair."""
    time_s: np.ndarray
    """Time of each pair on the pairing clock (the autopilot's when interpolating)."""


# ------------------------------------------------------------ the errors of a pair

def attitude_error_deg(est_rad, ref_rad) -> np.ndarray:
    """ours − reference angle, degrees wrapped to [−180, 180)."""
    return wrap_deg((est_rad - ref_rad) * R2D)


def hpos_error_m(lat, lon, lat_ref, lon_ref) -> np.ndarray:
    """Horizontal distance (m) between two positions in degrees (flat earth at the reference)."""
    dn = np.radians(lat - lat_ref) * EARTH_RADIUS_M
    de = np.radians(lon - lon_ref) * EARTH_RADIUS_M * np.cos(np.radians(lat_ref))
    return np.hypot(dn, de)


def wind_errors(en, ee, wn, we) -> dict:
    """{wind_mps, wind_dir_deg, wind_vec_mps} of ours (``en``, ``ee``) against the
    reference wind (``wn``, ``we``), m/s towards north and east; the direction
    error is nan where the reference wind is 1 m/s or less."""
    d_ref = np.degrees(np.arctan2(-we, -wn))
    d_est = np.degrees(np.arctan2(-ee, -en))
    return {"wind_mps": np.hypot(en, ee) - np.hypot(wn, we),
            "wind_dir_deg": np.where(np.hypot(wn, we) > 1.0, wrap_deg(d_est - d_ref), np.nan),
            "wind_vec_mps": np.hypot(en - wn, ee - we)}


# ------------------------------------------------------------ pairing

def error_series(rec: Recorder, source: str, max_gap_s: float = 0.5, only_valid: bool = True, *,
                 pairing: str = "interpolate", of: str = "ours", clock: str = "autopilot",
                 max_dt: float = 0.1, truth_wind: Optional[tuple] = None) -> dict:
    """{quantity: :class:`ErrorSeries`} of an estimate against reference ``source``.

    ``pairing``: ``"interpolate"`` (ours at each reference time) or
    ``"nearest"`` (each estimate with the nearest reference sample on
    ``clock``, ``"log"`` or ``"autopilot"``, within ``max_dt`` s); see the
    module docstring. ``of``: whose estimate, ``"ours"`` or (nearest only) a
    reference source of the recorder. ``truth_wind``: (north, east) m/s, a
    constant reference wind where ``source`` has none (nearest only).
    ``only_valid``: compare roll/pitch only where ``attitude_ok`` and yaw only
    where ``heading_ok``; False compares every estimate (an unknown one,
    nan, gives a nan error)."""
    if pairing == "nearest":
        return _nearest_series(rec, source, of, clock, max_dt, truth_wind, only_valid)
    if pairing != "interpolate" or of != "ours":
        raise ValueError(f"error_series: pairing {pairing!r} of {of!r} (interpolation compares ours only)")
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
            _add_part(parts, rec, q, err, boot, R[:, 1], R[:, 1], R[:, -1], sel)
    return _join(parts)


def _add_part(parts: dict, rec: Recorder, q: str, err, boot, t_boot, t_clock, log_t, sel=None) -> None:
    lab = _phase_labels(rec.phases, boot, t_boot)
    b = np.full(err.shape, float(boot))
    cols = (err, lab, log_t, b, t_clock)
    if sel is not None:
        cols = tuple(c[sel] for c in cols)
    parts.setdefault(q, []).append(cols)


def _join(parts: dict) -> dict:
    return {q: ErrorSeries(*(np.concatenate([p[i] for p in ps]) for i in range(5))) for q, ps in parts.items()}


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
            yield q, attitude_error_deg(at(col, tr, angle=True), R[:, rcol]), R, okm
    R = series(("lat_deg", "lon_deg"))
    if R is not None:
        tr = R[:, 1]
        yield "hpos_m", hpos_error_m(at("lat_deg", tr), at("lon_deg", tr), R[:, 2], R[:, 3]), R, None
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
        errs = wind_errors(at("wind_n", tr), at("wind_e", tr), wn, we)
        yield "wind_mps", errs["wind_mps"], Rn, None
        yield "wind_dir_deg", errs["wind_dir_deg"], Rn, np.hypot(wn, we) > 1.0
        yield "wind_vec_mps", errs["wind_vec_mps"], Rn, None


def nearest(t_ref: np.ndarray, t: np.ndarray, max_dt: float) -> tuple:
    """Index into ``t_ref`` (sorted) of the sample nearest each ``t``, and the mask of pairs within ``max_dt``."""
    if t_ref.size == 0:
        return np.zeros(t.shape, dtype=int), np.zeros(t.shape, dtype=bool)
    i = np.clip(np.searchsorted(t_ref, t), 1, max(1, t_ref.size - 1))
    if t_ref.size == 1:
        j = np.zeros(t.shape, dtype=int)
    else:
        j = np.where(np.abs(t_ref[i - 1] - t) <= np.abs(t_ref[i] - t), i - 1, i)
    return j, np.abs(t_ref[j] - t) <= max_dt


def default_clock(rec: Recorder) -> str:
    """"log" when every estimate and reference has a finite log time (tlogs, DataFlash), else "autopilot"."""
    E = rec.estimates()
    if E.shape[0] == 0 or not np.all(np.isfinite(E[:, EST_INDEX["log_time_s"]])):
        return "autopilot"
    for src in rec.sources:
        if not np.all(np.isfinite(rec.references(src)[:, -1])):
            return "autopilot"
    return "log"


def clock_series(rec: Recorder, source: str, fields: tuple, boot, clock: str) -> np.ndarray:
    """Rows (time on ``clock``, *fields, autopilot time, log time) of ``source`` in ``boot``
    that carry all ``fields``, sorted in time; no rows where there are none."""
    R = rec.reference_series(source, fields, log_time=True)
    if R is None:
        return np.zeros((0, 3 + len(fields)))
    R = R[R[:, 0] == boot]
    t = R[:, -1] if clock == "log" else R[:, 1]
    R = np.column_stack([t, R[:, 2:2 + len(fields)], R[:, 1], R[:, -1]])[np.isfinite(t)]
    return R[np.argsort(R[:, 0], kind="stable")]


def reference_span(rec: Recorder, source: str, boot, clock: str) -> Optional[tuple]:
    """(first, last) time on ``clock`` of the attitude or position of ``source`` in ``boot``; None if neither."""
    spans = [S[:, 0] for S in (clock_series(rec, source, _ATT, boot, clock), clock_series(rec, source, _POS, boot, clock))
             if S.shape[0]]
    return (min(float(x[0]) for x in spans), max(float(x[-1]) for x in spans)) if spans else None


_ATT = ("roll_rad", "pitch_rad", "yaw_rad")
_POS = ("lat_deg", "lon_deg")
_ALT = ("alt_m",)  # apart from the position: SIMSTATE has none, SIM_STATE has it
_WIND = ("wind_north_mps", "wind_east_mps")


def _boots(rec: Recorder, source: str, of: str) -> list:
    boots = set(np.unique(rec.references(source)[:, 0]).tolist())
    if of == "ours":
        E = rec.estimates()
        boots |= set(np.unique(E[:, EST_INDEX["boot"]]).tolist()) if E.shape[0] else set()
    return sorted(boots)


def _estimate_groups(rec: Recorder, of: str, boot, clock: str, only_valid: bool) -> dict:
    """{"att" | "pos" | "wind": (clock time, autopilot time, log time, values...)} of estimator ``of`` in ``boot``."""
    if of != "ours":
        out = {}
        for key, fields in (("att", _ATT), ("pos", _POS), ("alt", _ALT), ("wind", _WIND)):
            S = clock_series(rec, of, fields, boot, clock)
            if S.shape[0]:
                out[key] = (S[:, 0], S[:, -2], S[:, -1], *S[:, 1:-2].T)
        return out
    E = rec.estimates()
    C = EST_INDEX
    Eb = E[E[:, C["boot"]] == boot] if E.shape[0] else E
    if not Eb.shape[0]:
        return {}
    tb, tl = Eb[:, C["boot_time_s"]], Eb[:, C["log_time_s"]]
    times = (tl if clock == "log" else tb, tb, tl)
    roll, pitch, yaw = Eb[:, C["roll"]], Eb[:, C["pitch"]], Eb[:, C["yaw"]]
    if only_valid:
        ok_att, ok_hdg = Eb[:, C["attitude_ok"]] > 0.5, Eb[:, C["heading_ok"]] > 0.5
        roll, pitch, yaw = np.where(ok_att, roll, np.nan), np.where(ok_att, pitch, np.nan), np.where(ok_hdg, yaw, np.nan)
    return {"att": (*times, roll, pitch, yaw), "pos": (*times, Eb[:, C["lat_deg"]], Eb[:, C["lon_deg"]]),
            "alt": (*times, Eb[:, C["alt_m"]]), "wind": (*times, Eb[:, C["wind_n"]], Eb[:, C["wind_e"]])}


def _nearest_series(rec: Recorder, source: str, of: str, clock: str, max_dt: float,
                    truth_wind: Optional[tuple], only_valid: bool) -> dict:
    if clock not in ("log", "autopilot"):
        raise ValueError(f"error_series: clock {clock!r} (log or autopilot)")
    parts: dict = {}
    if rec.references(source) is None or (of != "ours" and rec.references(of) is None):
        return {}
    for boot in _boots(rec, source, of):
        groups = _estimate_groups(rec, of, boot, clock, only_valid)
        att = clock_series(rec, source, _ATT, boot, clock)
        if "att" in groups and att.shape[0]:
            t, tb, tl, *rpy = groups["att"]
            j, ok = nearest(att[:, 0], t, max_dt)
            for q, k in (("roll_deg", 0), ("pitch_deg", 1), ("yaw_deg", 2)):
                _add_part(parts, rec, q, attitude_error_deg(rpy[k], att[j, 1 + k]), boot, tb, t, tl, ok)
        pos = clock_series(rec, source, _POS, boot, clock)
        if "pos" in groups and pos.shape[0]:
            t, tb, tl, lat, lon = groups["pos"]
            j, ok = nearest(pos[:, 0], t, max_dt)
            _add_part(parts, rec, "hpos_m", hpos_error_m(lat, lon, pos[j, 1], pos[j, 2]), boot, tb, t, tl, ok)
        alt = clock_series(rec, source, _ALT, boot, clock)
        if "alt" in groups and alt.shape[0]:
            t, tb, tl, h = groups["alt"]
            j, ok = nearest(alt[:, 0], t, max_dt)
            _add_part(parts, rec, "alt_m", h - alt[j, 1], boot, tb, t, tl, ok)
        if "wind" in groups:
            t, tb, tl, en, ee = groups["wind"]
            wn = clock_series(rec, source, _WIND[:1], boot, clock)
            we = clock_series(rec, source, _WIND[1:], boot, clock)
            if wn.shape[0] and we.shape[0]:
                jn, okn = nearest(wn[:, 0], t, max_dt + 0.5)  # truth wind is slower (10 Hz) and smooth
                je, oke = nearest(we[:, 0], t, max_dt + 0.5)
                ok = okn & oke
                rn, re = np.where(ok, wn[jn, 1], np.nan), np.where(ok, we[je, 1], np.nan)
            elif truth_wind is not None:
                rn, re = np.full(t.shape, truth_wind[0]), np.full(t.shape, truth_wind[1])
            else:
                continue
            if reference_span(rec, source, boot, clock) is not None:
                _add_part(parts, rec, "wind_vec_mps", wind_errors(en, ee, rn, re)["wind_vec_mps"], boot, tb, t, tl)
    return _join(parts)


def moments_by_phase(errors: dict, since_log_s: Optional[float] = None) -> dict:
    """{phase (incl. 'all'): {quantity: Moments}} from :func:`error_series` output;
    ``since_log_s``: only samples that arrived at or after this log time."""
    out: dict = {}
    for q, es in errors.items():
        e, lab, lt = es.error, es.phase, es.log_time_s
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


def evaluate(rec: Recorder, valid_from: Optional[dict] = None) -> dict:
    """{source: {phase: {quantity: stats}}} for every reference source in the log.
    ``valid_from``: {source: {boot: autopilot time, s}}, the reference compared only
    from that time in that boot (the autopilot's estimate once it said it was good:
    ``MavlinkDecoder.autopilot_ready``)."""
    valid_from = valid_from or {}
    return {src: stats_by_phase(moments_by_phase(from_times(error_series(rec, src), valid_from.get(src))))
            for src in rec.sources}


def from_times(errors: dict, starts: Optional[dict]) -> dict:
    """``errors`` (:func:`error_series`, interpolated on the autopilot's clock) without
    the pairs of boot ``b`` before ``starts[b]`` (autopilot time, s)."""
    if not starts:
        return errors
    out = {}
    for q, es in errors.items():
        drop = np.zeros(es.error.shape, dtype=bool)
        for boot, t in starts.items():
            drop |= (es.boot == float(boot)) & (es.time_s < t)
        out[q] = es if not drop.any() else ErrorSeries(*(c[~drop] for c in es))
    return out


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
