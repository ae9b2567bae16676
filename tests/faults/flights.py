"""Fly ``mavekf-sitl`` with faults (a separate process, as mavekf must reach
the simulator) and replay its tlog through the production path, with the
fault benchmark's own runner and errors (:mod:`mavekf.bench.faults`), keeping
what the scenario tests look at. Runs in a worker process so flights overlap."""

from __future__ import annotations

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
    from mavekf.bench.faults import flight_errors
    from mavekf.bench.faults import fly as fly_faults
    from mavekf.evaluation import EST_INDEX, first_log_time

    name, duration, seed, faults = spec
    sim, flight = fly_faults(faults, seed, duration)
    if flight is None:
        return {"name": name, "sim": sim}
    rec, check, pipe = flight.recorder, flight.check, flight.pipeline
    t0 = first_log_time(rec)
    E = rec.estimates()
    col = EST_INDEX
    return {
        "name": name, "sim": sim, "crash": flight.crash, "pipe_errors": dict(pipe.errors),
        "err": flight_errors(rec),  # {quantity: (t, error)}, t from the log's start
        "t": E[:, col["log_time_s"]] - t0,  # one per estimate
        "roll": E[:, col["roll"]], "pitch": E[:, col["pitch"]], "lat": E[:, col["lat_deg"]],
        "flags": E[:, [col["gps_ok"], col["navigation_ok"], col["heading_ok"], col["mag_used"]]] > 0.5,
        "events": [(x - t0, txt) for x, _, txt in rec.events if x is not None],
        "snaps": [(ts - t0, rej, res) for ts, rej, res in rec.health_snapshots],
        "decoder_rejected": dict(pipe.decoder.rejected),
        "tlog": {"bad_packets": flight.source.stats.bad_packets, "bytes_skipped": flight.source.stats.bytes_skipped},
        "nonfinite_claimed_valid": check.nonfinite_claimed_valid, "nonfinite_published": check.nonfinite_published,
        "publish_errors": check.publish_errors, "examples": check.examples,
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
    """The estimates in ``a ≤ t < b``."""
    return (flight["t"] >= a) & (flight["t"] < b)


def _errors(flight, key: str, a: float, b: float):
    t, e = flight["err"][key]
    x = e[(t >= a) & (t < b)]
    return x[np.isfinite(x)]


def max_err(flight, key: str, a: float, b: float) -> float:
    x = np.abs(_errors(flight, key, a, b))
    return float(x.max()) if len(x) else float("nan")


def rms_err(flight, key: str, a: float, b: float) -> float:
    x = _errors(flight, key, a, b)
    return float(np.sqrt(np.mean(x * x))) if len(x) else float("nan")
