"""CSV of the estimates: one row per estimate the pipeline hands out.

Columns (SI units except angles in degrees, named with their unit): the
source's time of the input message (``log_time_s``: tlog receive time or the
DataFlash log's time), the autopilot clock (``boot_time_s``), then each
estimated quantity followed by its one-sigma ``_sd`` column, then the
estimator's innovation test ratios and health flags. Unknown values (e.g. the
navigation stage before the first GPS fix) are empty cells, never ``nan``.
"""

from __future__ import annotations

import csv
import math
from pathlib import Path

from mavekf.pipeline import Sink

R2D = 180.0 / math.pi
_DEG_PER_M = 180.0 / (math.pi * 6378137.0)
"""Degrees of latitude per metre north (spherical Earth: the sd columns are 1σ, not survey grade)."""


def _lon_sd_deg(est):
    c = math.cos(math.radians(est.lat_deg)) if -90.0 < est.lat_deg < 90.0 else float("nan")
    return est.east_sd * _DEG_PER_M / c if c > 1e-6 else None

COLUMNS = (
    "log_time_s", "boot_time_s",
    "roll_deg", "roll_deg_sd", "pitch_deg", "pitch_deg_sd", "yaw_deg", "yaw_deg_sd",
    "north_m", "north_m_sd", "east_m", "east_m_sd", "alt_m", "alt_m_sd",
    "lat_deg", "lat_deg_sd", "lon_deg", "lon_deg_sd",
    "groundspeed_mps", "groundspeed_mps_sd", "course_deg", "course_deg_sd",
    "airspeed_mps", "airspeed_mps_sd",
    "wind_n_mps", "wind_n_mps_sd", "wind_e_mps", "wind_e_mps_sd",
    "climb_rate_mps", "climb_rate_mps_sd",
    "attitude_test_ratio", "heading_test_ratio", "navigation_test_ratio",
    "attitude_ok", "heading_ok", "navigation_ok", "gps_ok", "mag_used", "airspeed_measured",
)


def _f(x, fmt="%.6f"):
    if x is None or not (-1e300 < x < 1e300):
        return ""
    return fmt % x


def _deg(x):
    return _f(x * R2D if x is not None else None, "%.4f")


class CsvWriterSink(Sink):
    def __init__(self, path: str | Path):
        self.path = Path(path)
        self.f = open(self.path, "w", newline="", buffering=1 << 20)
        self.w = csv.writer(self.f)
        self.w.writerow(COLUMNS)
        self.rows = 0

    def on_estimate(self, est, due, log_time_s, boot_time_s) -> None:
        h = est.health
        course = est.course_rad
        if course is not None and -1e300 < course < 1e300:
            course = course % (2.0 * math.pi)
        self.w.writerow((
            _f(log_time_s), _f(boot_time_s),
            _deg(est.roll_rad), _deg(est.roll_sd), _deg(est.pitch_rad), _deg(est.pitch_sd),
            _deg(est.yaw_rad), _deg(est.yaw_sd),
            _f(est.north_m, "%.3f"), _f(est.north_sd, "%.3f"), _f(est.east_m, "%.3f"), _f(est.east_sd, "%.3f"),
            _f(est.alt_m, "%.3f"), _f(est.alt_sd, "%.3f"),
            _f(est.lat_deg, "%.8f"), _f(est.north_sd * _DEG_PER_M, "%.9f"),
            _f(est.lon_deg, "%.8f"), _f(_lon_sd_deg(est), "%.9f"),
            _f(est.groundspeed_mps, "%.3f"), _f(est.groundspeed_sd, "%.3f"), _deg(course), _deg(est.course_sd),
            _f(est.airspeed_mps, "%.3f"), _f(est.airspeed_sd, "%.3f"),
            _f(est.wind_north_mps, "%.3f"), _f(est.wind_north_sd, "%.3f"),
            _f(est.wind_east_mps, "%.3f"), _f(est.wind_east_sd, "%.3f"),
            _f(est.climb_rate_mps, "%.3f"), _f(est.climb_rate_sd, "%.3f"),
            _f(h.attitude_test_ratio, "%.3f"), _f(h.heading_test_ratio, "%.3f"), _f(h.navigation_test_ratio, "%.3f"),
            int(h.attitude_ok), int(h.heading_ok), int(h.navigation_ok), int(h.gps_ok), int(h.mag_used),
            int(h.airspeed_measured),
        ))
        self.rows += 1

    def close(self) -> None:
        if not self.f.closed:
            self.f.close()
