"""Our estimate, the autopilot's (ATTITUDE = EKF3 on ArduPilot) and its
second one (AHRS2 = DCM) against a log's simulator truth, the same way for
all three: each sample paired with the truth sample nearest in time, the
first ``--skip`` fraction of the flight excluded (take-off and alignment).

    python tools/compare_with_truth.py ArduPlane-SITL__master-90700977__banks-wind9.tlog.xz --estimator ins --wind 9@250

``--wind SPEED@FROM_DEG``: a constant truth wind where the log carries none
(the shared ArduPlane SITL flight: 9 m/s from 250°); the autopilot's WIND
messages are compared with it too.
"""

from __future__ import annotations

import argparse
import math
import sys

import numpy as np


def _nearest(t_ref, t):
    i = np.searchsorted(t_ref, t).clip(1, len(t_ref) - 1)
    return np.where(np.abs(t_ref[i - 1] - t) < np.abs(t_ref[i] - t), i - 1, i)


def _wrap_deg(x):
    return (x + 180.0) % 360.0 - 180.0


def _rms(x):
    x = x[np.isfinite(x)]
    return float(np.sqrt(np.mean(x * x))) if x.size else math.nan


def compare(rec, skip: float = 0.2, wind=None) -> dict:
    from mavekf.evaluation import _COL

    truth = rec.reference_series("truth", ("roll_rad", "pitch_rad", "yaw_rad", "lat_deg", "lon_deg"))
    if truth is None:
        raise SystemExit("no simulator truth in this log")
    truth = truth[np.all(np.isfinite(truth[:, 2:7]), axis=1)]
    tt = truth[:, 1]
    t0 = tt[0] + skip * (tt[-1] - tt[0])
    E = rec.estimates()
    series = {"ours": (E[:, _COL["boot_time_s"]], E[:, _COL["roll"]], E[:, _COL["pitch"]], E[:, _COL["yaw"]],
                       E[:, _COL["lat_deg"]], E[:, _COL["lon_deg"]], E[:, _COL["wind_n"]], E[:, _COL["wind_e"]])}
    for src in ("autopilot", "autopilot2"):
        R = rec.reference_series(src, ("roll_rad", "pitch_rad", "yaw_rad"))
        if R is None:
            continue
        P = rec.reference_series(src, ("lat_deg", "lon_deg"))
        W = rec.reference_series(src, ("wind_north_mps", "wind_east_mps"))
        nan = np.full(R.shape[0], math.nan)
        lat = lon = wn = we = nan
        if P is not None:
            j = _nearest(P[:, 1], R[:, 1])
            close = np.abs(P[j, 1] - R[:, 1]) < 0.1
            lat, lon = np.where(close, P[j, 2], math.nan), np.where(close, P[j, 3], math.nan)
        if W is not None and W.shape[0]:
            j = _nearest(W[:, 1], R[:, 1])
            close = np.abs(W[j, 1] - R[:, 1]) < 1.0
            wn, we = np.where(close, W[j, 2], math.nan), np.where(close, W[j, 3], math.nan)
        series[src] = (R[:, 1], R[:, 2], R[:, 3], R[:, 4], lat, lon, wn, we)
    out = {}
    for name, (t, roll, pitch, yaw, lat, lon, wn, we) in series.items():
        keep = t >= t0
        t, roll, pitch, yaw, lat, lon, wn, we = (a[keep] for a in (t, roll, pitch, yaw, lat, lon, wn, we))
        j = _nearest(tt, t)
        T = truth[j]
        d = {q: _rms(_wrap_deg(np.degrees(a - T[:, c]))) for q, a, c in
             (("roll_deg", roll, 2), ("pitch_deg", pitch, 3), ("yaw_deg", yaw, 4))}
        dn = np.radians(lat - T[:, 5]) * 6378137.0
        de = np.radians(lon - T[:, 6]) * 6378137.0 * np.cos(np.radians(T[:, 5]))
        d["hpos_m"] = _rms(np.hypot(dn, de))
        if wind is not None:
            d["wind_mps"] = _rms(np.hypot(wn - wind[0], we - wind[1]))
        d["n"] = int(t.size)
        out[name] = d
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("log")
    ap.add_argument("--estimator", default=None)
    ap.add_argument("--config", default=None)
    ap.add_argument("--skip", type=float, default=0.2, help="fraction of the flight left out at the start (default 0.2)")
    ap.add_argument("--wind", default=None, metavar="SPEED@FROM_DEG", help="constant truth wind, e.g. 9@250")
    a = ap.parse_args(argv)
    import logging

    logging.getLogger("mavekf").setLevel(logging.ERROR)
    from mavekf.config import load_config
    from mavekf.replay import replay_file

    wind = None
    if a.wind:
        sp, frm = (float(x) for x in a.wind.split("@"))
        to = math.radians(frm + 180.0)
        wind = (sp * math.cos(to), sp * math.sin(to))
    s = replay_file(a.log, load_config(a.config) if a.config else None, estimator=a.estimator, keep_recorder=True)
    res = compare(s["recorder"], a.skip, wind)
    label = {"ours": f"mavekf {s['estimator']}", "autopilot": "autopilot ATTITUDE (EKF3)", "autopilot2": "autopilot AHRS2 (DCM)"}
    cols = ("roll_deg", "pitch_deg", "yaw_deg", "hpos_m") + (("wind_mps",) if wind else ())
    print(f"{a.log}: RMS against the truth, first {a.skip:.0%} excluded; internal errors: {s['pipeline_errors'] or 'none'}")
    print(f"{'':28s} " + " ".join(f"{c:>10s}" for c in cols))
    for k, d in res.items():
        print(f"{label[k]:28s} " + " ".join(f"{d[c]:10.2f}" for c in cols))
    return 0


if __name__ == "__main__":
    sys.exit(main())
