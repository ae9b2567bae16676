#!/usr/bin/env python3
"""Start the estimators in flight at many points of one SITL flight: how well does each come in?

    python tools/starts_in_flight.py FLIGHT.tlog[.xz] [--every 60] [--first 60] [--until T]
                                     [--estimators ins,cascade] [--truth-wind 9@250] [--jobs 2]

A companion computer can reboot in flight, into a bank, a pull-up or a doublet. For each start time
T (autopilot boot time, s: ``--first``, then every ``--every`` s until ``--until`` or 100 s before
the flight ends) the flight is cut with ``tools/alter_tlog.py start=T`` (what was sent before T is
lost, the parameters with it) and replayed with ``mavekf bench reallog --skip 0``: every estimate
from the first one, the convergence included. Prints the RMS roll / pitch / yaw, horizontal
position, altitude and wind against the log's truth for each start, and their mean and worst over the starts
(docs/RESULTS.md, "The ArduPlane flight altered").
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

TOOLS = Path(__file__).resolve().parent
QUANTITIES = ("roll_deg", "pitch_deg", "yaw_deg", "hpos_m", "alt_m", "wind_vec_mps")


def flight_end_s(path: Path) -> float:
    """The last RAW_IMU time of the log (compressed too), autopilot boot time (s)."""
    from mavekf.link.tlog_source import TlogSource

    last = 0.0
    for _, msg in TlogSource(path, decode_types={"RAW_IMU"}, yield_raw=False):
        if msg.get_type() == "RAW_IMU":
            last = msg.time_usec * 1e-6
    return last


def one_start(flight: Path, t: float, estimators: list, truth_wind: str, tmp: Path) -> dict:
    cut = tmp / f"start{t:g}.tlog"
    subprocess.run([sys.executable, str(TOOLS / "alter_tlog.py"), str(flight), str(cut), f"start={t:g}"],
                   check=True, capture_output=True)
    out = {}
    for kind in estimators:
        cmd = [sys.executable, "-m", "mavekf.cli", "bench", "reallog", str(cut), "--estimator", kind, "--skip", "0", "--json"]
        if truth_wind:
            cmd += ["--truth-wind", truth_wind]
        r = subprocess.run(cmd, check=True, capture_output=True, text=True)
        rows = json.loads(r.stdout)["rows"]["ours"]
        out[kind] = {q: rows[q]["rms"] if rows.get(q) and rows[q].get("rms") is not None else float("nan") for q in QUANTITIES}
    cut.unlink()
    return out


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("flight", type=Path)
    ap.add_argument("--first", type=float, default=60.0)
    ap.add_argument("--every", type=float, default=60.0)
    ap.add_argument("--until", type=float, default=None, help="last start, s (default: 100 s before the flight's end)")
    ap.add_argument("--estimators", default="ins,cascade")
    ap.add_argument("--truth-wind", default="", help="as mavekf bench reallog --truth-wind (e.g. 9@250)")
    ap.add_argument("--jobs", type=int, default=2)
    a = ap.parse_args()
    kinds = [k for k in a.estimators.split(",") if k]
    until = a.until if a.until is not None else flight_end_s(a.flight) - 100.0
    starts = []
    t = a.first
    while t <= until + 1e-9:
        starts.append(t)
        t += a.every
    if not starts:
        print("no start time before --until", file=sys.stderr)
        return 2
    with tempfile.TemporaryDirectory() as d, ThreadPoolExecutor(max(1, a.jobs)) as pool:
        results = list(pool.map(lambda s: one_start(a.flight, s, kinds, a.truth_wind, Path(d)), starts))
    print(f"{a.flight.name}: started in flight at {len(starts)} times, RMS against truth from the first estimate")
    print()
    head = "| start (boot time) | " + " | ".join(f"{k}: roll / pitch / yaw ° | {k}: horizontal / altitude m, wind m/s" for k in kinds) + " |"
    print(head)
    print("|" + "---|" * (1 + 2 * len(kinds)))

    def cells(r):
        return (f"{r['roll_deg']:.2f} / {r['pitch_deg']:.2f} / {r['yaw_deg']:.2f}", f"{r['hpos_m']:.2f} / {r['alt_m']:.2f}, {r['wind_vec_mps']:.2f}")

    for s, r in zip(starts, results):
        print(f"| {s:g} s | " + " | ".join(" | ".join(cells(r[k])) for k in kinds) + " |")
    for label, agg in (("mean", lambda v: sum(v) / len(v)), ("worst", max)):
        row = []
        for k in kinds:
            row.append({q: agg([r[k][q] for r in results]) for q in QUANTITIES})
        print(f"| **{label}** | " + " | ".join(" | ".join(cells(x)) for x in row) + " |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
