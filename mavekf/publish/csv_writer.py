"""CSV of a replay: one row per estimate, optionally with the autopilot's own values beside ours.

Columns (SI units except angles in degrees, each named with its unit): the
source's time of the input message (``log_time_s``: tlog receive time, the
DataFlash or ULog time), the autopilot clock (``boot_time_s``) and boot
counter, then each estimated quantity followed by its one-sigma ``_sd``
column, the wind also as the speed and the direction it blows *from*
(``wind_from_deg``, 0-360°, the convention of ArduPilot's WIND message and of
weather reports; ``wind_n_mps``/``wind_e_mps`` are where the air moves
*towards*), then the estimator's innovation test ratios and health flags.
Altitudes are above mean sea level (``alt_msl_m``); ``north_m``/``east_m``
are from the navigation origin (the first good GPS fix).

With ``reference=True`` every reference source in the log is interpolated
(linearly, angles unwrapped; within the same autopilot boot and only between
samples at most ``MAX_REF_GAP_S`` apart) to each row's autopilot time, in
columns prefixed by the source: ``autopilot_`` (ArduPilot ATTITUDE /
GLOBAL_POSITION_INT / WIND, DataFlash ATT / POS / XKF2, PX4 vehicle_attitude /
vehicle_global_position / wind), ``autopilot2_`` (AHRS2 / AHR2) and
``truth_`` (a simulator's). One file then holds the comparison.

Unknown values (the navigation stage before the first GPS fix, a reference
that does not cover the row) are empty cells, never ``nan``.
"""

from __future__ import annotations

import csv
import math
from pathlib import Path

import numpy as np

from mavekf.constants import wrap_rad
from mavekf.evaluation import EST_FIELDS

R2D = 180.0 / math.pi
_DEG_PER_M = 180.0 / (math.pi * 6378137.0)
"""Degrees of latitude per metre north (spherical Earth: the sd columns are 1σ, not survey grade)."""
MAX_REF_GAP_S = 2.0
REFERENCE_ORDER = ("autopilot", "autopilot2", "truth")

# (column, recorder field, scale, format); the sd column follows its quantity
_ESTIMATE_COLUMNS = (
    ("log_time_s", "log_time_s", 1.0, "%.6f"), ("boot_time_s", "boot_time_s", 1.0, "%.6f"), ("boot", "boot", 1.0, "%.0f"),
    ("roll_deg", "roll", R2D, "%.4f"), ("roll_deg_sd", "roll_sd", R2D, "%.4f"),
    ("pitch_deg", "pitch", R2D, "%.4f"), ("pitch_deg_sd", "pitch_sd", R2D, "%.4f"),
    ("yaw_deg", "yaw", R2D, "%.4f"), ("yaw_deg_sd", "yaw_sd", R2D, "%.4f"),
    ("north_m", "north_m", 1.0, "%.3f"), ("north_m_sd", "north_sd", 1.0, "%.3f"),
    ("east_m", "east_m", 1.0, "%.3f"), ("east_m_sd", "east_sd", 1.0, "%.3f"),
    ("alt_msl_m", "alt_m", 1.0, "%.3f"), ("alt_msl_m_sd", "alt_sd", 1.0, "%.3f"),
    ("lat_deg", "lat_deg", 1.0, "%.8f"), ("lat_deg_sd", None, None, "%.9f"),
    ("lon_deg", "lon_deg", 1.0, "%.8f"), ("lon_deg_sd", None, None, "%.9f"),
    ("groundspeed_mps", "groundspeed_mps", 1.0, "%.3f"), ("groundspeed_mps_sd", "groundspeed_sd", 1.0, "%.3f"),
    ("course_deg", None, None, "%.4f"), ("course_deg_sd", "course_sd", R2D, "%.4f"),
    ("airspeed_mps", "airspeed", 1.0, "%.3f"), ("airspeed_mps_sd", "airspeed_sd", 1.0, "%.3f"),
    ("wind_n_mps", "wind_n", 1.0, "%.3f"), ("wind_n_mps_sd", "wind_n_sd", 1.0, "%.3f"),
    ("wind_e_mps", "wind_e", 1.0, "%.3f"), ("wind_e_mps_sd", "wind_e_sd", 1.0, "%.3f"),
    ("wind_speed_mps", None, None, "%.3f"), ("wind_from_deg", None, None, "%.2f"),
    ("climb_rate_mps", "climb_rate", 1.0, "%.3f"), ("climb_rate_mps_sd", "climb_rate_sd", 1.0, "%.3f"),
    ("attitude_test_ratio", "att_ratio", 1.0, "%.3f"), ("heading_test_ratio", "hdg_ratio", 1.0, "%.3f"),
    ("navigation_test_ratio", "nav_ratio", 1.0, "%.3f"),
    ("attitude_ok", "attitude_ok", 1.0, "%.0f"), ("heading_ok", "heading_ok", 1.0, "%.0f"),
    ("navigation_ok", "navigation_ok", 1.0, "%.0f"), ("gps_ok", "gps_ok", 1.0, "%.0f"),
    ("mag_used", "mag_used", 1.0, "%.0f"), ("airspeed_measured", "airspeed_measured", 1.0, "%.0f"),
)
COLUMNS = tuple(c[0] for c in _ESTIMATE_COLUMNS)

# reference columns: (suffix, reference fields, kind)
_REFERENCE_COLUMNS = (
    ("roll_deg", ("roll_rad",), "angle"), ("pitch_deg", ("pitch_rad",), "angle"), ("yaw_deg", ("yaw_rad",), "angle"),
    ("lat_deg", ("lat_deg",), "plain"), ("lon_deg", ("lon_deg",), "plain"), ("alt_msl_m", ("alt_m",), "plain"),
    ("groundspeed_mps", ("vn_mps", "ve_mps"), "speed"),
    ("airspeed_mps", ("airspeed_mps",), "plain"),
    ("wind_n_mps", ("wind_north_mps",), "plain"), ("wind_e_mps", ("wind_east_mps",), "plain"),
)
_REF_FORMAT = {"roll_deg": "%.4f", "pitch_deg": "%.4f", "yaw_deg": "%.4f", "lat_deg": "%.8f", "lon_deg": "%.8f"}


def wind_speed_and_from_deg(wind_n, wind_e):
    """Speed (m/s) and the direction the wind blows from (deg, 0-360) of the
    NED wind vector (where the air moves towards)."""
    wn, we = np.asarray(wind_n, float), np.asarray(wind_e, float)
    return np.hypot(wn, we), np.degrees(np.arctan2(-we, -wn)) % 360.0


def _estimate_columns(E: np.ndarray) -> dict:
    f = {name: E[:, i] for i, name in enumerate(EST_FIELDS)}
    out = {}
    for col, field, scale, _fmt in _ESTIMATE_COLUMNS:
        if field is not None:
            out[col] = f[field] * scale
    lat = f["lat_deg"]
    c = np.cos(np.radians(np.where(np.abs(lat) < 90.0, lat, np.nan)))
    out["lat_deg_sd"] = f["north_sd"] * _DEG_PER_M
    out["lon_deg_sd"] = np.where(c > 1e-6, f["east_sd"] * _DEG_PER_M / np.where(c > 1e-6, c, 1.0), np.nan)
    out["course_deg"] = np.degrees(f["course"]) % 360.0
    out["wind_speed_mps"], out["wind_from_deg"] = wind_speed_and_from_deg(f["wind_n"], f["wind_e"])
    return out


def _interp_reference(rec, source: str, fields: tuple, kind: str, boot: np.ndarray, t: np.ndarray) -> np.ndarray:
    """Reference ``fields`` of ``source`` at (boot, t); nan where not covered."""
    out = np.full(t.shape, np.nan)
    R = rec.reference_series(source, fields)
    if R is None:
        return out
    for b in np.unique(boot):
        Rb = R[R[:, 0] == b]
        sel = boot == b
        if Rb.shape[0] < 2:
            continue
        order = np.argsort(Rb[:, 1], kind="stable")
        Rb = Rb[order]
        tr = Rb[:, 1]
        y = np.hypot(Rb[:, 2], Rb[:, 3]) if kind == "speed" else Rb[:, 2]
        if kind == "angle":
            y = np.unwrap(y)
        tq = t[sel]
        i = np.clip(np.searchsorted(tr, tq), 1, tr.size - 1)
        ok = (tq >= tr[0]) & (tq <= tr[-1]) & (tr[i] - tr[i - 1] <= MAX_REF_GAP_S)
        v = np.interp(tq, tr, y)
        if kind == "angle":
            v = wrap_rad(v)
        out[sel] = np.where(ok, v, np.nan)
    return out


def _reference_columns(rec, E: np.ndarray) -> tuple:
    f = {name: E[:, i] for i, name in enumerate(EST_FIELDS)}
    boot, t = f["boot"], f["boot_time_s"]
    names, data, fmts = [], {}, {}
    sources = [s for s in REFERENCE_ORDER if s in rec.sources] + [s for s in rec.sources if s not in REFERENCE_ORDER]
    for src in sources:
        cols = {}
        for suffix, fields, kind in _REFERENCE_COLUMNS:
            v = _interp_reference(rec, src, fields, kind, boot, t)
            if np.isfinite(v).any():
                cols[suffix] = v * R2D if kind == "angle" else v
        if "wind_n_mps" in cols and "wind_e_mps" in cols:
            cols["wind_speed_mps"], cols["wind_from_deg"] = wind_speed_and_from_deg(cols["wind_n_mps"], cols["wind_e_mps"])
        for suffix, v in cols.items():
            name = f"{src}_{suffix}"
            names.append(name)
            data[name] = v
            fmts[name] = _REF_FORMAT.get(suffix, "%.3f")
    return names, data, fmts


def _cells(v: np.ndarray, fmt: str) -> list:
    return [fmt % x if -1e300 < x < 1e300 else "" for x in v.tolist()]


def write_csv(path: str | Path, rec, reference: bool = False) -> int:
    """Write the estimates the recorder ``rec`` holds (and with ``reference``,
    the references interpolated to them) to ``path``; returns the number of rows."""
    E = rec.estimates()
    data = _estimate_columns(E)
    names = list(COLUMNS)
    fmts = {c[0]: c[3] for c in _ESTIMATE_COLUMNS}
    if reference and E.shape[0]:
        rn, rd, rf = _reference_columns(rec, E)
        names += rn
        data.update(rd)
        fmts.update(rf)
    columns = [_cells(data[n], fmts[n]) for n in names]
    with open(path, "w", newline="", buffering=1 << 20) as f:
        w = csv.writer(f)
        w.writerow(names)
        w.writerows(zip(*columns))
    return int(E.shape[0])
