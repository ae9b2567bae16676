"""``mavekf bench KIND``: the benchmarks whose figures the project reports.

Each kind lives in its own module exposing ``add_arguments(parser)`` and
``main(args) -> int``, like the top-level commands.
"""

from __future__ import annotations

import sys

KINDS = {
    "accuracy": ("mavekf.bench.accuracy", "simulated mission, N seeds: cascaded EKF vs VGO vs the paper's Table 3"),
    "speed": ("mavekf.bench.speed", "µs per IMU sample, replay throughput vs parse floor and mavutil loop, memory"),
    "latency": ("mavekf.bench.latency", "RAW_IMU out of the fake autopilot -> ATTITUDE at a listener, and daemon CPU"),
    "faults": ("mavekf.bench.faults", "fault scenarios: errors during and after, recovery time, rejections"),
    "reallog": ("mavekf.bench.reallog", "one recorded flight: our estimate and the autopilot's against the log's truth (RMS)"),
}


def add_arguments(parser) -> None:
    from mavekf.cli import add_subcommands

    add_subcommands(parser, KINDS, dest="bench_kind", metavar="KIND", prefix="_bench")


def main(args) -> int:
    if getattr(args, "bench_kind", None) is None:
        print("mavekf bench: choose one of " + ", ".join(KINDS), file=sys.stderr)
        return 2
    if getattr(args, "_bench_missing", None):
        print(f"mavekf bench {args.bench_kind}: not available ({args._bench_missing} missing)", file=sys.stderr)
        return 2
    return int(args._bench_main(args) or 0)
