"""PNG report of a replay: our estimate beside the autopilot's own and the truth.

Six panels on the autopilot's clock (boots laid end to end): roll and pitch,
heading, the horizontal track, altitude, wind, and the estimator's innovation
test ratios (≤ 1 passes the gate). matplotlib with the Agg backend: no
display needed, safe in worker processes.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from mavekf.evaluation import EARTH_RADIUS_M, EST_INDEX, Recorder

R2D = 180.0 / math.pi
STYLE = {
    "ours": dict(color="tab:blue", lw=1.0, label="mavekf"),
    "autopilot": dict(color="tab:orange", lw=0.8, label="autopilot ATTITUDE/GPI/WIND"),
    "autopilot2": dict(color="tab:green", lw=0.8, label="autopilot AHRS2", ls="--"),
    "truth": dict(color="black", lw=0.8, label="truth", ls=":"),
}


def _offsets(rec: Recorder, E: np.ndarray) -> dict:
    """Per boot, the offset that lays boots end to end on one time axis."""
    spans: dict = {}

    def see(b, t):
        lo, hi = spans.get(b, (t, t))
        spans[b] = (min(lo, t), max(hi, t))

    if E.shape[0]:
        for b in np.unique(E[:, EST_INDEX["boot"]]):
            sel = E[:, EST_INDEX["boot"]] == b
            see(b, float(E[sel, EST_INDEX["boot_time_s"]].min()))
            see(b, float(E[sel, EST_INDEX["boot_time_s"]].max()))
    for src in rec.sources:
        R = rec.references(src)
        for b in np.unique(R[:, 0]):
            tb = R[R[:, 0] == b, 1]
            see(b, float(tb.min()))
            see(b, float(tb.max()))
    off, end = {}, None
    for b in sorted(spans):
        lo, hi = spans[b]
        off[b] = 0.0 if end is None else end + 5.0 - lo
        end = hi + off[b]
    return off


def _ref_xy(rec, source, fields, off):
    R = rec.reference_series(source, fields)
    if R is None:
        return None
    x = R[:, 1] + np.array([off.get(b, 0.0) for b in R[:, 0]])
    order = np.argsort(x, kind="stable")
    return x[order], R[order, 2:]


def make_report(rec: Recorder, path: str | Path, title: str = "", fmt: str | None = None) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    E = rec.estimates()
    off = _offsets(rec, E)
    x = E[:, EST_INDEX["boot_time_s"]] + np.array([off.get(b, 0.0) for b in E[:, EST_INDEX["boot"]]]) if E.shape[0] else np.zeros(0)
    fig, axes = plt.subplots(3, 2, figsize=(15, 11))
    fig.suptitle(title or "mavekf replay", fontsize=11)
    ax_att, ax_hdg, ax_trk, ax_alt, ax_wind, ax_ratio = axes.flat
    # --- attitude
    for src in ("truth", "autopilot", "autopilot2"):
        r = _ref_xy(rec, src, ("roll_rad", "pitch_rad"), off)
        if r is not None:
            st = dict(STYLE[src])
            ax_att.plot(r[0], r[1][:, 0] * R2D, **st)
            st.pop("label")
            ax_att.plot(r[0], r[1][:, 1] * R2D, **{**st, "alpha": 0.6})
    if E.shape[0]:
        ax_att.plot(x, E[:, EST_INDEX["roll"]] * R2D, **STYLE["ours"])
        ax_att.plot(x, E[:, EST_INDEX["pitch"]] * R2D, color="tab:cyan", lw=1.0, label="mavekf pitch")
    ax_att.set_ylabel("roll, pitch (deg)")
    ax_att.set_title("attitude (roll; pitch lighter)")
    # --- heading, on a 360° window centred on the mean heading (so a flight
    # around north does not jump between 0 and 360 all the time)
    centre = 180.0
    if E.shape[0]:
        yv = E[:, EST_INDEX["yaw"]]
        yv = yv[np.isfinite(yv)]
        if yv.size:
            centre = math.degrees(math.atan2(np.sin(yv).mean(), np.cos(yv).mean()))

    def hdg(a_rad):
        return (np.degrees(a_rad) - centre + 180.0) % 360.0 + centre - 180.0

    for src in ("truth", "autopilot", "autopilot2"):
        r = _ref_xy(rec, src, ("yaw_rad",), off)
        if r is not None:
            ax_hdg.plot(r[0], hdg(r[1][:, 0]), ".", ms=1.5, color=STYLE[src]["color"], label=STYLE[src]["label"])
    if E.shape[0]:
        ax_hdg.plot(x, hdg(E[:, EST_INDEX["yaw"]]), ".", ms=1.5, color=STYLE["ours"]["color"], label="mavekf")
        ax_hdg.plot(x, hdg(E[:, EST_INDEX["course"]]), ".", ms=1.0, color="tab:purple", alpha=0.4, label="mavekf course")
    ax_hdg.set_ylim(centre - 180.0, centre + 180.0)
    ax_hdg.set_ylabel("heading (deg)")
    ax_hdg.set_title("heading")
    # --- track
    lat0 = lon0 = None
    if E.shape[0]:
        fin = np.isfinite(E[:, EST_INDEX["lat_deg"]])
        if fin.any():
            lat0, lon0 = E[fin, EST_INDEX["lat_deg"]][0], E[fin, EST_INDEX["lon_deg"]][0]
    for src in ("truth", "autopilot", "autopilot2"):
        r = _ref_xy(rec, src, ("lat_deg", "lon_deg"), off)
        if r is not None:
            if lat0 is None:
                lat0, lon0 = r[1][0, 0], r[1][0, 1]
            n = np.radians(r[1][:, 0] - lat0) * EARTH_RADIUS_M
            e = np.radians(r[1][:, 1] - lon0) * EARTH_RADIUS_M * math.cos(math.radians(lat0))
            ax_trk.plot(e, n, **STYLE[src])
    if E.shape[0] and lat0 is not None:
        n = np.radians(E[:, EST_INDEX["lat_deg"]] - lat0) * EARTH_RADIUS_M
        e = np.radians(E[:, EST_INDEX["lon_deg"]] - lon0) * EARTH_RADIUS_M * math.cos(math.radians(lat0))
        ax_trk.plot(e, n, **STYLE["ours"])
    if lat0 is None:
        ax_trk.text(0.5, 0.5, "no position (no GPS fix in this log)", ha="center", transform=ax_trk.transAxes)
    ax_trk.set_xlabel("east (m)")
    ax_trk.set_ylabel("north (m)")
    ax_trk.set_aspect("equal", adjustable="datalim")
    ax_trk.set_title("track")
    # --- altitude
    for src in ("truth", "autopilot", "autopilot2"):
        r = _ref_xy(rec, src, ("alt_m",), off)
        if r is not None:
            ax_alt.plot(r[0], r[1][:, 0], **STYLE[src])
    if E.shape[0]:
        ax_alt.plot(x, E[:, EST_INDEX["alt_m"]], **STYLE["ours"])
        sd = E[:, EST_INDEX["alt_sd"]]
        ax_alt.fill_between(x, E[:, EST_INDEX["alt_m"]] - 2 * sd, E[:, EST_INDEX["alt_m"]] + 2 * sd, color="tab:blue", alpha=0.15, label="mavekf ±2σ")
    ax_alt.set_ylabel("altitude MSL (m)")
    ax_alt.set_title("altitude")
    # --- wind
    for src in ("truth", "autopilot"):
        rn = _ref_xy(rec, src, ("wind_north_mps",), off)
        re = _ref_xy(rec, src, ("wind_east_mps",), off)
        if rn is not None and re is not None:
            st = dict(STYLE[src])
            ax_wind.plot(rn[0], rn[1][:, 0], **{**st, "label": st["label"] + " N"})
            ax_wind.plot(re[0], re[1][:, 0], **{**st, "label": st["label"] + " E", "alpha": 0.6})
    if E.shape[0]:
        ax_wind.plot(x, E[:, EST_INDEX["wind_n"]], color="tab:blue", lw=1.0, label="mavekf N")
        ax_wind.plot(x, E[:, EST_INDEX["wind_e"]], color="tab:red", lw=1.0, label="mavekf E")
        ax_wind.plot(x, E[:, EST_INDEX["airspeed"]], color="tab:gray", lw=0.6, alpha=0.7, label="mavekf airspeed")
    ax_wind.set_ylabel("m/s (air moving towards)")
    ax_wind.set_title("wind N/E and airspeed")
    # --- innovation ratios
    if E.shape[0]:
        for col, name, c in (("att_ratio", "attitude", "tab:blue"), ("hdg_ratio", "heading", "tab:green"), ("nav_ratio", "navigation", "tab:red")):
            y = E[:, EST_INDEX[col]]
            y = np.where(np.isfinite(y) & (y > 0), y, np.nan)
            ax_ratio.plot(x, y, lw=0.6, color=c, label=name)
        ax_ratio.set_yscale("log")
    ax_ratio.axhline(1.0, color="k", lw=0.8, ls="--", label="gate")
    ax_ratio.set_ylabel("innovation test ratio")
    ax_ratio.set_title("innovation test ratios (≤ 1 passes)")
    for ax in (ax_att, ax_hdg, ax_alt, ax_wind, ax_ratio):
        ax.set_xlabel("autopilot time (s)")
    for ax in axes.flat:
        ax.grid(True, alpha=0.3)
        handles, labels = ax.get_legend_handles_labels()
        if handles:
            ax.legend(fontsize=7, loc="best", markerscale=4)
    fig.tight_layout()
    path = Path(path)
    fig.savefig(path, dpi=90, format=fmt)
    plt.close(fig)
    return path
