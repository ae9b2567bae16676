"""What a replay found, as one dict (printed as text by :mod:`mavekf.replay.report`, or as ``--json``).

Duration, message counts and rates, what the reader skipped, rejected inputs,
what the log lacks and what that costs (``notes``), the events with the log
time they happened at, and the error statistics of :mod:`mavekf.evaluation`
against every reference in the log (simulator truth, the autopilot's own
estimate) per flight phase. Reference samples that say "no value" (an
autopilot's position and altitude 0 before its origin is set) are not
compared; how many were left out is in ``references_unknown``.
"""

from __future__ import annotations

import math

import numpy as np

LOW_IMU_RATE_HZ = 20.0
MAX_EVENTS = 40


def reader_section(log_in) -> dict:
    """What the log reader saw: damage, skipped bytes (tlog), DFReader's notes, ULog dropouts."""
    src = log_in.source
    if log_in.format == "tlog":
        st = src.stats
        return {"bytes_read": st.bytes_read, "bytes_skipped": st.bytes_skipped, "damaged_regions": st.resyncs,
                "bad_packets": st.bad_packets, "unknown_packets": st.unknown_packets,
                "truncated_tail_bytes": st.truncated_tail_bytes, "status": st.describe()}
    notes = getattr(src, "notes", "") or getattr(src, "stderr_notes", "")
    return {"notes": notes.strip()[:500]} if notes.strip() else {}


def log_span(log_in, E, col) -> tuple:
    """(first, last) log time of the replay, s (``None`` when unknown)."""
    src = log_in.source
    if log_in.format == "tlog":
        return src.stats.first_time_s, src.stats.last_time_s
    first = getattr(src, "first_time_s", None)
    last = getattr(src, "last_time_s", None)
    if first is None and E.shape[0]:
        lt = E[:, col["log_time_s"]]
        lt = lt[np.isfinite(lt)]
        if lt.size:
            first, last = float(lt.min()), float(lt.max())
    return first, last


def autopilot_span(E, col) -> float:
    """Autopilot time covered: per boot, the span of the estimates, summed."""
    span = 0.0
    if E.shape[0]:
        for b in np.unique(E[:, col["boot"]]):
            tb = E[E[:, col["boot"]] == b, col["boot_time_s"]]
            span += float(tb.max() - tb.min())
    return span


def timed_events(rec, t0) -> list:
    """The first :data:`MAX_EVENTS` events with their log time (``log_time_s``) and
    the seconds since the log's start (``t_s``)."""
    out = []
    for lt, sev, text in rec.events[:MAX_EVENTS]:
        ok = lt is not None and math.isfinite(lt)
        out.append({"t_s": round(lt - t0, 2) if ok and t0 is not None else None,
                    "log_time_s": round(lt, 3) if ok else None, "severity": int(sev), "text": text})
    return out


def build_summary(log_in, pipe, rec, estimator_kind) -> dict:
    """The summary dict of a finished replay (``errors`` and timings are added by the caller)."""
    from mavekf.evaluation import EST_INDEX

    decoder, est = log_in.decoder, pipe.estimator
    counts = log_in.source.type_counts()
    E = rec.estimates()
    span = autopilot_span(E, EST_INDEX)
    first, last = log_span(log_in, E, EST_INDEX)
    dur = (last - first) if first is not None and last is not None else None
    per_s = span if span > 1.0 else (dur or 0.0)
    by_type = {k: {"count": v, "rate_hz": round(v / per_s, 3) if per_s > 0 else None} for k, v in counts.items()}
    n_imu = pipe.n_samples.get("imu", 0)
    final = est.estimate
    health = final.health if final is not None else None
    s = {
        "file": str(log_in.path),
        "format": log_in.format,
        "estimator": estimator_kind,
        "duration_s": round(dur, 3) if dur is not None else None,
        "autopilot_time_s": round(span, 3),
        "messages": int(sum(counts.values())),
        "messages_by_type": by_type,
        "reader": reader_section(log_in),
        "samples": dict(pipe.n_samples),
        "imu_rate_hz": round(n_imu / span, 2) if span > 1.0 and n_imu else None,
        "estimates": pipe.n_estimates,
        "rejected": {"decoder": dict(sorted(decoder.rejected.items())),
                     "estimator": dict(sorted(health.rejected.items())) if health else {}},
        "ignored": dict(sorted(getattr(decoder, "ignored", {}).items())),
        "references_unknown": {k: v for k, v in sorted(getattr(decoder, "ignored", {}).items())
                               if k.endswith((".no_position", ".no_altitude", ".alt_not_msl"))},
        "resets": dict(health.resets) if health else {},
        "vehicle": {"sysid": getattr(decoder, "sysid", None),
                    "type": getattr(decoder, "vehicle_type", getattr(decoder, "vehicle", None)),
                    "fixed_wing": bool(getattr(decoder, "fixed_wing", False))},
        "sensors": {},
        "notes": [],
        "events": timed_events(rec, first),
        "pipeline_errors": dict(pipe.errors),
    }
    if E.shape[0]:
        s["sensors"] = {name: round(float(np.mean(E[:, EST_INDEX[k]])), 3) for name, k in (
            ("magnetometer_used", "mag_used"), ("gps_ok", "gps_ok"), ("navigation_ok", "navigation_ok"),
            ("airspeed_measured", "airspeed_measured"))}
    s["notes"] = notes(s, pipe, span)
    return s


def notes(s: dict, pipe, span: float) -> list:
    """What the log lacks and what that costs, in words."""
    out = []
    reader = s["reader"]
    if reader.get("status") and reader["status"] != "file intact":
        out.append(f"damaged file read past: {reader['status']}")
    n_imu = s["samples"].get("imu", 0)
    rate = s["imu_rate_hz"]
    if rate is not None and rate < LOW_IMU_RATE_HZ:
        out.append(f"IMU at only {rate:.1f} Hz (a ground-station stream rate): the IMU rate limits the accuracy; "
                   "the autopilot's own log (DataFlash .bin, PX4 .ulg) carries 50-400 Hz")
    sensors = s["sensors"]
    if sensors:
        out.extend(_sensor_notes(s, pipe, span))
    elif n_imu:
        out.append("the estimator never initialised: no estimate to compare")
    if pipe.errors:
        out.append("internal error(s) caught and the estimator reset: " + ", ".join(f"{k} {v}" for k, v in pipe.errors.items())
                   + " (a bug: see the log)")
    texts = [e["text"] for e in s["events"]]
    out.extend(t for t in texts if t.startswith("IMU at "))  # the gap guard followed a slow IMU
    reboots = [t for t in texts if "reboot" in t or "jumped" in t]
    if reboots:
        out.append(f"{len(reboots)} autopilot reboot(s) / time jump(s): the estimator was reset each time")
    unknown = sum(s["references_unknown"].values())
    if unknown:
        out.append(f"{unknown} autopilot reference sample(s) had no usable value (position 0,0 or altitude 0 before the "
                   "origin is set, an altitude on another datum than the GPS's MSL): left out of the statistics")
    return out


def _sensor_notes(s: dict, pipe, span: float) -> list:
    out = []
    frac = s["sensors"]
    if frac["magnetometer_used"] == 0.0:
        out.append("no magnetometer used: two-stage mode, heading from GPS course and the wind triangle (needs motion)")
    if pipe.n_samples.get("gps", 0) == 0:
        out.append("no GPS data: position, ground speed and wind not estimated (attitude and heading only)")
    elif frac["navigation_ok"] == 0.0:
        out.append("GPS never gave a usable fix: position, ground speed and wind not estimated")
    elif frac["gps_ok"] < 0.9:
        lost = (1.0 - frac["gps_ok"]) * span
        out.append(f"GPS without a usable fix for about {lost:.0f} s of {span:.0f} s: dead reckoning meanwhile")
    if frac["airspeed_measured"] == 0.0:
        if not s["vehicle"]["fixed_wing"]:
            out.append("not a fixed wing: differential pressure is never airspeed; airspeed from the wind triangle")
        else:
            out.append("no usable airspeed sensor reading: airspeed from the wind triangle")
    return out


def reference_notes(summary: dict, rec) -> None:
    """Notes about the references: none at all, or an autopilot ATTITUDE that is the simulator's truth."""
    errs = summary["errors"]
    out = summary["notes"]
    if not errs:
        out.append("no reference in the log (no simulator truth, no autopilot attitude): no error statistics")
        return
    # ArduPilot SITL with AHRS_EKF_TYPE=10 sends the simulator's truth as ATTITUDE
    T = rec.reference_series("truth", ("roll_rad", "pitch_rad"))
    A = rec.reference_series("autopilot", ("roll_rad", "pitch_rad"))
    if T is not None and A is not None and T.shape[0] > 10 and A.shape[0] > 10:
        sel = A[:, 0] == A[0, 0]
        Tb = T[T[:, 0] == A[0, 0]]
        if Tb.shape[0] > 10:
            d = np.interp(A[sel, 1], Tb[:, 1], Tb[:, 2]) - A[sel, 2]
            if float(np.sqrt(np.mean(d * d))) < math.radians(0.1):
                out.append("the autopilot's ATTITUDE equals the simulator truth here (SITL with AHRS_EKF_TYPE=10): "
                           "compare with 'truth'; 'autopilot2' (AHRS2) is the autopilot's own estimator")
