"""The ``mavekf`` command: one subcommand per user job.

Each subcommand lives in its own module exposing ``add_arguments(parser)`` and
``main(args) -> int``. Those modules keep heavy imports (matplotlib, the
simulator, benchmarks) inside ``main`` so that building this parser stays
cheap and ``mavekf run`` on a Pi does not pay for what it does not use.
"""

from __future__ import annotations

import argparse
import importlib
import sys

# name -> (module, one-line help)
COMMANDS = {
    "demo": ("mavekf.demo", "fake autopilot -> estimator -> published estimates, with a summary"),
    "run": ("mavekf.daemon", "the live companion daemon on a serial or UDP/TCP autopilot link"),
    "replay": ("mavekf.replay", "replay .tlog / DataFlash .bin logs through the estimator"),
    "bench": ("mavekf.bench.cli", "benchmarks: accuracy, speed, latency, faults"),
    "calibrate": ("mavekf.calibrate", "fit temperature-compensation coefficients from a log at rest"),
}


def build_parser() -> argparse.ArgumentParser:
    from mavekf import __version__

    parser = argparse.ArgumentParser(prog="mavekf", description="mavekf: a MAVLink companion-computer state estimator (a full-state navigation EKF by default, or the paper's three-stage cascaded EKF)")
    parser.add_argument("--version", action="version", version=f"mavekf {__version__}")
    add_subcommands(parser, COMMANDS, dest="command", metavar="COMMAND", prefix="")
    return parser


def add_subcommands(parser, table: dict, dest: str, metavar: str, prefix: str) -> None:
    """One sub-parser per ``name -> (module, help)`` of ``table``; each module
    fills its own arguments. Sets ``<prefix>_main`` to the module's ``main``,
    or ``<prefix>_missing`` to its name when the module is not installed."""
    sub = parser.add_subparsers(dest=dest, metavar=metavar)
    for name, (module_name, help_text) in table.items():
        p = sub.add_parser(name, help=help_text, description=help_text)
        try:
            module = importlib.import_module(module_name)
        except ModuleNotFoundError as exc:
            if exc.name != module_name:
                raise
            p.set_defaults(**{f"{prefix}_missing": module_name})
            continue
        module.add_arguments(p)
        p.set_defaults(**{f"{prefix}_main": module.main})


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if args.command is None:
        parser.print_help()
        return 2
    if getattr(args, "_missing", None):
        print(f"mavekf {args.command}: not available in this build ({args._missing} missing)", file=sys.stderr)
        return 2
    try:
        return int(args._main(args) or 0)
    except KeyboardInterrupt:
        return 130


if __name__ == "__main__":
    sys.exit(main())
