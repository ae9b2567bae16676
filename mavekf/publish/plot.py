"""PNG report of a replay: our estimate beside the autopilot's own and a simulator's truth.

Eight panels on the autopilot's clock (boots laid end to end): roll, pitch,
heading (0-360°, the line broken where it wraps), altitude above mean sea
level, wind speed, the direction the wind blows from, the horizontal track
(east/north metres from our first position, equal scales, filling its
panel) and the estimator's innovation test ratios (≤ 1 passes the gate).
Autopilot reboots are marked with a vertical line and the time without a
usable GPS fix is shaded, on every time axis.

matplotlib with the Agg backend (no display needed, safe in worker
processes); it is an extra: ``pip install 'mavekf[plot]'``.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from mavekf.evaluation import EARTH_RADIUS_M, EST_INDEX, Recorder

R2D = 180.0 / math.pi
SOURCES = ("truth", "autopilot", "autopilot2")
STYLE = {
    "ours": dict(color="tab:blue", lw=1.1, label="mavekf (ours)", zorder=3),
    "autopilot": dict(color="tab:orange", lw=0.9, label="the autopilot's estimate", zorder=2),
    "autopilot2": dict(color="tab:green", lw=0.8, ls="--", label="the autopilot's 2nd estimate (AHRS2)", zorder=2),
    "truth": dict(color="black", lw=0.9, ls=":", label="simulator truth", zorder=4),
}


def _offsets(rec: Recorder, E: np.ndarray) -> dict:
    """Per boot, the offset that lays boots end to end on one time axis starting at 0."""
    spans: dict = {}

    def see(b, lo, hi):
        a, z = spans.get(b, (lo, hi))
        spans[b] = (min(a, lo), max(z, hi))

    for b in np.unique(E[:, EST_INDEX["boot"]]) if E.shape[0] else ():
        tb = E[E[:, EST_INDEX["boot"]] == b, EST_INDEX["boot_time_s"]]
        see(b, float(tb.min()), float(tb.max()))
    for src in rec.sources:
        R = rec.references(src)
        for b in np.unique(R[:, 0]):
            tb = R[R[:, 0] == b, 1]
            see(b, float(tb.min()), float(tb.max()))
    off, end = {}, None
    for b in sorted(spans):
        lo, hi = spans[b]
        off[b] = -lo if end is None else end + 5.0 - lo
        end = hi + off[b]
    return off


def _ref_xy(rec, source, fields, off):
    R = rec.reference_series(source, fields)
    if R is None:
        return None
    x = R[:, 1] + np.array([off.get(b, 0.0) for b in R[:, 0]])
    order = np.argsort(x, kind="stable")
    return x[order], R[order, 2:]


def _wrapped_360(x: np.ndarray, deg: np.ndarray, low: float = 0.0) -> tuple:
    """Angles in [low, low + 360) with a gap (nan) where the line wraps, so it never jumps across the panel."""
    y = np.mod(deg - low, 360.0) + low
    if y.size < 2:
        return x, y
    jump = np.abs(np.diff(y)) > 180.0
    if not jump.any():
        return x, y
    at = np.nonzero(jump)[0] + 1
    return np.insert(x.astype(float), at, np.nan), np.insert(y, at, np.nan)


def _heading_low(deg: np.ndarray) -> float:
    """-180 or 0: the lower edge of the 360° range in which ``deg`` wraps fewer times
    (a flight around north is drawn on ±180°, one around south on 0-360°)."""
    d = deg[np.isfinite(deg)]
    if d.size < 2:
        return 0.0
    wraps = {low: int(np.count_nonzero(np.abs(np.diff(np.mod(d - low, 360.0))) > 180.0)) for low in (0.0, -180.0)}
    return -180.0 if wraps[-180.0] < wraps[0.0] else 0.0


def _wind_from_deg(wn, we):
    return np.degrees(np.arctan2(-we, -wn)) % 360.0


class _Report:
    def __init__(self, rec: Recorder):
        self.rec = rec
        self.E = E = rec.estimates()
        self.off = _offsets(rec, E)
        self.x = (E[:, EST_INDEX["boot_time_s"]] + np.array([self.off.get(b, 0.0) for b in E[:, EST_INDEX["boot"]]])
                  if E.shape[0] else np.zeros(0))

    def col(self, name):
        return self.E[:, EST_INDEX[name]]

    def refs(self, fields, sources=SOURCES):
        for src in sources:
            r = _ref_xy(self.rec, src, fields, self.off)
            if r is not None:
                yield src, r

    # ------------------------------------------------------------ panels

    def angle(self, ax, field, name):
        # roll wraps at ±180° (a vehicle upside down): break the line there instead of crossing the panel
        for src, (x, v) in self.refs((field,)):
            ax.plot(*_wrapped_360(x, v[:, 0] * R2D, -180.0), **STYLE[src])
        if self.E.shape[0]:
            ax.plot(*_wrapped_360(self.x, self.col(field.replace("_rad", "")) * R2D, -180.0), **STYLE["ours"])
        ax.set_ylabel(f"{name} (deg)")
        ax.set_title(name)

    def heading(self, ax):
        low = _heading_low(self.col("yaw") * R2D) if self.E.shape[0] else 0.0
        for src, (x, v) in self.refs(("yaw_rad",)):
            ax.plot(*_wrapped_360(x, v[:, 0] * R2D, low), **STYLE[src])
        if self.E.shape[0]:
            ax.plot(*_wrapped_360(self.x, self.col("yaw") * R2D, low), **STYLE["ours"])
            # the course of a vehicle at rest is noise
            course = np.where(self.col("groundspeed_mps") > 1.0, self.col("course") * R2D, np.nan)
            ax.plot(*_wrapped_360(self.x, course, low), color="tab:purple", lw=0.6, alpha=0.5,
                    label="mavekf course over ground (moving)")
        ax.set_ylim(low, low + 360.0)
        ax.set_yticks(np.arange(low, low + 361.0, 90.0))
        ax.set_ylabel("heading (deg, 0 = north)")
        ax.set_title("heading")

    def altitude(self, ax):
        for src, (x, v) in self.refs(("alt_m",)):
            ax.plot(x, v[:, 0], **STYLE[src])
        if self.E.shape[0]:
            a, sd = self.col("alt_m"), self.col("alt_sd")
            ax.plot(self.x, a, **STYLE["ours"])
            ax.fill_between(self.x, a - 2 * sd, a + 2 * sd, color="tab:blue", alpha=0.15, label="mavekf ±2σ")
        ax.set_ylabel("altitude above mean sea level (m)")
        ax.set_title("altitude")

    def wind(self, ax_speed, ax_dir):
        for src in ("truth", "autopilot"):
            rn = _ref_xy(self.rec, src, ("wind_north_mps",), self.off)
            re = _ref_xy(self.rec, src, ("wind_east_mps",), self.off)
            if rn is None or re is None or re[0].size < 2:
                continue
            we = np.interp(rn[0], re[0], re[1][:, 0])
            wn = rn[1][:, 0]
            ax_speed.plot(rn[0], np.hypot(wn, we), **STYLE[src])
            strong = np.hypot(wn, we) > 1.0  # the direction of a calm means nothing
            ax_dir.plot(*_wrapped_360(rn[0][strong], _wind_from_deg(wn, we)[strong]), **STYLE[src])
        if self.E.shape[0]:
            wn, we = self.col("wind_n"), self.col("wind_e")
            ax_speed.plot(self.x, np.hypot(wn, we), **STYLE["ours"])
            ax_speed.plot(self.x, self.col("airspeed"), color="tab:gray", lw=0.6, alpha=0.7, label="mavekf airspeed")
            d = np.where(np.hypot(wn, we) > 1.0, _wind_from_deg(wn, we), np.nan)
            ax_dir.plot(*_wrapped_360(self.x, d), **STYLE["ours"])
        ax_speed.set_ylabel("m/s")
        ax_speed.set_title("wind speed (and our airspeed)")
        if not ax_dir.lines or all(np.isnan(np.asarray(ln.get_ydata(), float)).all() for ln in ax_dir.lines):
            ax_dir.text(0.5, 0.5, "no wind above 1 m/s", ha="center", transform=ax_dir.transAxes)
        ax_dir.set_ylim(0.0, 360.0)
        ax_dir.set_yticks(range(0, 361, 90))
        ax_dir.set_ylabel("direction the wind blows from (deg)")
        ax_dir.set_title("direction the wind blows from (where it blows > 1 m/s)")

    def track(self, ax):
        E = self.E
        lat0 = lon0 = None
        if E.shape[0]:
            fin = np.isfinite(self.col("lat_deg"))
            if fin.any():
                lat0, lon0 = self.col("lat_deg")[fin][0], self.col("lon_deg")[fin][0]
        for src, (_, v) in self.refs(("lat_deg", "lon_deg")):
            if lat0 is None:
                lat0, lon0 = v[0, 0], v[0, 1]
            n = np.radians(v[:, 0] - lat0) * EARTH_RADIUS_M
            e = np.radians(v[:, 1] - lon0) * EARTH_RADIUS_M * math.cos(math.radians(lat0))
            ax.plot(e, n, **STYLE[src])
        if E.shape[0] and lat0 is not None:
            n = np.radians(self.col("lat_deg") - lat0) * EARTH_RADIUS_M
            e = np.radians(self.col("lon_deg") - lon0) * EARTH_RADIUS_M * math.cos(math.radians(lat0))
            ax.plot(e, n, **STYLE["ours"])
        if lat0 is None:
            ax.text(0.5, 0.5, "no position (no GPS fix in this log)", ha="center", transform=ax.transAxes)
        ax.set_xlabel("east (m)")
        ax.set_ylabel("north (m)")
        # equal scales; the data limits grow to fill the panel instead of the panel shrinking
        ax.set_aspect("equal", adjustable="datalim")
        ax.set_title("track (from our first position)")

    def ratios(self, ax):
        if self.E.shape[0]:
            for col, name, c in (("att_ratio", "attitude", "tab:blue"), ("hdg_ratio", "heading", "tab:green"),
                                 ("nav_ratio", "navigation", "tab:red")):
                y = self.col(col)
                ax.plot(self.x, np.where(np.isfinite(y) & (y > 0), y, np.nan), lw=0.6, color=c, label=name)
            ax.set_yscale("log")
        ax.axhline(1.0, color="k", lw=0.8, ls="--", label="gate")
        ax.set_ylabel("innovation test ratio")
        ax.set_title("innovation test ratios (≤ 1 passes)")

    # ------------------------------------------------------------ marks

    def marks(self, axes):
        """Reboots (a new boot starts) as vertical lines, time without a usable GPS fix shaded."""
        E, x = self.E, self.x
        if not E.shape[0]:
            return
        boot = self.col("boot")
        starts = x[1:][np.diff(boot) != 0]
        lost = (self.col("gps_ok") < 0.5) & np.isfinite(x)
        edges = np.diff(np.concatenate([[0], lost.astype(int), [0]]))
        spans = list(zip(np.nonzero(edges == 1)[0], np.nonzero(edges == -1)[0] - 1))
        for ax in axes:
            for i, s in enumerate(starts):
                ax.axvline(s, color="tab:red", lw=1.0, ls="-.", label="autopilot reboot" if i == 0 else None)
            for j, (a, b) in enumerate(spans):
                ax.axvspan(x[a], x[b], color="tab:red", alpha=0.08, lw=0,
                           label="no usable GPS fix" if j == 0 else None)


def make_report(rec: Recorder, path: str | Path, title: str = "", fmt: str | None = None) -> Path:
    """Draw the report of ``rec`` into ``path`` (PNG unless ``fmt`` says otherwise)."""
    import matplotlib.pyplot as plt

    fig = report_figure(rec, title)
    path = Path(path)
    fig.savefig(path, dpi=80, format=fmt)
    plt.close(fig)
    return path


def report_figure(rec: Recorder, title: str = ""):
    """The report as a matplotlib figure (Agg backend)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    r = _Report(rec)
    fig, axes = plt.subplots(4, 2, figsize=(16, 17))
    timed = (axes[0, 0], axes[0, 1], axes[1, 0], axes[1, 1], axes[2, 0], axes[2, 1], axes[3, 1])
    for ax in timed[1:]:
        ax.sharex(timed[0])
    fig.suptitle(title or "mavekf replay", fontsize=12)
    (ax_roll, ax_pitch), (ax_hdg, ax_alt), (ax_ws, ax_wd), (ax_trk, ax_ratio) = axes
    r.angle(ax_roll, "roll_rad", "roll")
    r.angle(ax_pitch, "pitch_rad", "pitch")
    r.heading(ax_hdg)
    r.altitude(ax_alt)
    r.wind(ax_ws, ax_wd)
    r.track(ax_trk)
    r.ratios(ax_ratio)
    r.marks(timed)
    for ax in timed:
        ax.set_xlabel("time from the start of the log (s, autopilot clock; boots end to end)")
    # one legend for the lines every panel shares (sources, reboots, GPS loss); a panel's own lines in its own
    common = {s["label"] for s in STYLE.values()} | {"autopilot reboot", "no usable GPS fix"}
    shared: dict = {}
    for ax in axes.flat:
        ax.grid(True, alpha=0.3)
        own = [(h, lab) for h, lab in zip(*ax.get_legend_handles_labels()) if lab not in common]
        for h, lab in zip(*ax.get_legend_handles_labels()):
            if lab in common:
                shared.setdefault(lab, h)
        if own:
            ax.legend(*zip(*own), fontsize=7, loc="best")
    order = [s["label"] for s in STYLE.values()] + ["autopilot reboot", "no usable GPS fix"]
    labels = [lab for lab in order if lab in shared]
    fig.legend([shared[lab] for lab in labels], labels, loc="upper center", ncol=len(labels), fontsize=9,
               bbox_to_anchor=(0.5, 0.975), frameon=False)
    fig.tight_layout(rect=(0, 0, 1, 0.96))
    return fig
