"""The replay summary as text for a person, or as JSON (finite numbers only: ``NaN`` is not JSON)."""

from __future__ import annotations

import math

QUANTITIES_SHOWN = ("roll_deg", "pitch_deg", "yaw_deg", "hpos_m", "alt_m", "groundspeed_mps", "airspeed_mps",
                    "wind_mps", "wind_dir_deg")
PHASES_SHOWN = ("all", "climb", "cruise", "loiter", "descent")
EVENTS_SHOWN = 15
SOURCE_NAMES = {"truth": "simulator truth", "autopilot": "the autopilot's estimate",
                "autopilot2": "the autopilot's second estimate (AHRS2 / AHR2)"}


def at(e: dict) -> str:
    """``+12.3 s`` (log time since the start), or ``?`` when the event has none."""
    return f"+{e['t_s']:.1f} s" if e.get("t_s") is not None else "?"


def _samples_line(s: dict) -> str:
    n = s["samples"]
    names = (("imu", "IMU"), ("pressure", "pressure"), ("gps", "GPS"), ("reference", "reference"))
    parts = [f"{n.get(k, 0)} {label}" for k, label in names]
    if s.get("imu_rate_hz"):
        parts[0] += f" ({s['imu_rate_hz']:.1f} Hz)"
    return "  samples: " + ", ".join(parts)


def _error_lines(s: dict) -> list:
    lines = []
    for src, phases in s["errors"].items():
        if not any(phases.values()):
            continue
        since = s.get("autopilot_compared_from_s") if src == "autopilot" else None
        if since:  # run.py: where its estimator said its attitude was good, after it was not
            when = ", ".join(f"{t:.1f} s" + (f" of boot {b}" if len(since) > 1 or b else "") for b, t in since.items())
            lines.append(f"  error vs {SOURCE_NAMES[src]} [{src}] (RMS; from autopilot time {when} on, when its "
                         "estimator said its attitude was good: before, it was converging):")
        else:
            lines.append(f"  error vs {SOURCE_NAMES.get(src, src)} [{src}] (RMS):")
        for ph in PHASES_SHOWN:
            qs = phases.get(ph)
            if not qs:
                continue
            cells = [f"{q} {qs[q]['rms']:.2f}" for q in QUANTITIES_SHOWN if qs.get(q)]
            lines.append(f"    {ph:8s} " + ", ".join(cells))
    return lines


def format_summary(s: dict) -> str:
    L = [f"{s['file']}  [{s['format']}, {s['estimator']}]"]
    dur = f"{s['duration_s']:.1f} s log time, " if s.get("duration_s") is not None else ""
    L.append(f"  {dur}{s['autopilot_time_s']:.1f} s autopilot time, {s['messages']} messages, "
             f"{s['estimates']} estimates, replayed at {s.get('replay_msgs_per_s') or 0:.0f} msg/s")
    top = sorted(s["messages_by_type"].items(), key=lambda kv: -kv[1]["count"])[:12]
    L.append("  messages: " + ", ".join(f"{k} {v['count']}" + (f" ({v['rate_hz']:.1f} Hz)" if v["rate_hz"] else "")
                                         for k, v in top))
    L.append(_samples_line(s))
    rej = {**s["rejected"]["decoder"], **s["rejected"]["estimator"]}
    if rej:
        L.append("  rejected: " + ", ".join(f"{k} {v}" for k, v in sorted(rej.items(), key=lambda kv: -kv[1])[:12]))
    if s.get("references_unknown"):
        L.append("  references without a value (left out): "
                 + ", ".join(f"{k} {v}" for k, v in s["references_unknown"].items()))
    if s["resets"]:
        L.append("  stage resets: " + ", ".join(f"{k} {v}" for k, v in s["resets"].items()))
    for n in s["notes"]:
        L.append(f"  NOTE: {n}")
    events = s.get("events") or []
    if events:
        L.append("  events (log time since the start):")
        L.extend(f"    {at(e):>10s}  {'WARNING ' if e['severity'] <= 4 else ''}{e['text']}" for e in events[:EVENTS_SHOWN])
        if len(events) > EVENTS_SHOWN:
            L.append(f"    ... {len(events) - EVENTS_SHOWN} more (--json lists them)")
    L.extend(_error_lines(s))
    for k in ("out", "csv", "plot"):
        if k in s:
            L.append(f"  wrote {s[k]['file'] if isinstance(s[k], dict) else s[k]}")
    return "\n".join(L)


def jsonable(x):
    """``x`` with non-finite floats as ``None`` and every key a string."""
    if isinstance(x, float):
        return x if math.isfinite(x) else None
    if isinstance(x, dict):
        return {str(k): jsonable(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [jsonable(v) for v in x]
    return x
