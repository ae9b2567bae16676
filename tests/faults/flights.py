"""Fly ``mavekf-sitl`` with faults (a separate process, as mavekf must reach
the simulator) and replay its tlog through the production path, keeping what
the scenario tests look at. Runs in a worker process so flights overlap."""

from __future__ import annotations

import tempfile
from pathlib import Path

import numpy as np

# D = 400 s: climb 0-50, cruise 50-190, loiter 190-330, descent 330-400
NAV = ("nav", 400, 4, (
    "corrupt_bytes@55+15:0.01", "duplicate_reorder@55+15:0.05", "gps_jump@80+5:50",
    "gps_outage@100+60", "gps_outage@200+60", "imu_dropout@280+2", "accel_saturation@295+2:8",
    "reboot@345+3"))
# D = 200 s: climb 0-50, cruise 50-110, loiter 110-170, descent 170-200
MAG = ("mag", 200, 3, ("mag_disturbance@70+20:30",))
TEMP = ("temp", 200, 3, ("temperature_swing@0+150:40",))
FLIGHTS = (NAV, MAG, TEMP)


def fly(spec) -> dict:
    from mavekf.bench.faults import errors_vs_truth, replay, run_sitl

    name, duration, seed, faults = spec
    with tempfile.TemporaryDirectory(prefix=f"mavekf-faults-{name}-") as d:
        tlog = Path(d) / f"{name}.tlog"
        sim = run_sitl(tlog, faults, duration, seed, extra=("-q",))
        if sim["returncode"] != 0:
            return {"name": name, "sim": sim}
        rec, pipe, src, crash = replay(tlog)
    t0 = min(rec.truth_t[0], rec.est_t[0])
    t, err = errors_vs_truth([x - t0 for x in rec.est_t], rec.est, [x - t0 for x in rec.truth_t], rec.truth)
    est = np.asarray(rec.est, float)
    return {
        "name": name, "sim": sim, "crash": crash, "pipe_errors": dict(pipe.errors),
        "t": t, "err": err, "roll": est[:, 0], "pitch": est[:, 1], "lat": est[:, 3],
        "flags": np.asarray(rec.flags, bool),  # gps_ok, navigation_ok, heading_ok, mag_used
        "events": [(x - t0, txt) for x, txt in rec.events if x is not None],
        "snaps": [(ts - t0, rej, res) for ts, rej, res in rec.rejected_snap],
        "decoder_rejected": dict(pipe.decoder.rejected),
        "tlog": {"bad_packets": src.stats.bad_packets, "bytes_skipped": src.stats.bytes_skipped},
        "nonfinite_claimed_valid": rec.nonfinite, "nonfinite_published": rec.nonfinite_published,
        "publish_errors": rec.publish_errors, "examples": rec.nonfinite_examples,
    }


def counts_at(flight, t_s: float) -> tuple:
    """Estimator (rejected, resets) counters at the last snapshot before ``t_s``."""
    rej, res = {}, {}
    for ts, r, s in flight["snaps"]:
        if ts > t_s:
            break
        rej, res = r, s
    return rej, res


def increase(flight, key: str, a: float, b: float) -> int:
    return counts_at(flight, b)[0].get(key, 0) - counts_at(flight, a)[0].get(key, 0)


def events_between(flight, a: float, b: float) -> list:
    return [txt for ts, txt in flight["events"] if a <= ts <= b]


def window(flight, a: float, b: float):
    sel = (flight["t"] >= a) & (flight["t"] < b)
    return sel


def max_err(flight, key: str, a: float, b: float) -> float:
    x = np.abs(flight["err"][key][window(flight, a, b)])
    x = x[np.isfinite(x)]
    return float(x.max()) if len(x) else float("nan")


def rms_err(flight, key: str, a: float, b: float) -> float:
    x = flight["err"][key][window(flight, a, b)]
    x = x[np.isfinite(x)]
    return float(np.sqrt(np.mean(x * x))) if len(x) else float("nan")
