"""The ``mavekf replay`` command line: arguments, checks before any work, one line per error, the printed summary."""

from __future__ import annotations

import argparse
import json
import logging
import os
import sys
from pathlib import Path
from typing import Optional

log = logging.getLogger("mavekf.replay")

LOG_LEVELS = ("DEBUG", "INFO", "WARNING", "ERROR")


def _log_level(text: str) -> str:
    if text.upper() not in LOG_LEVELS:
        raise argparse.ArgumentTypeError(f"{text!r} is not a logging level (one of {', '.join(LOG_LEVELS)})")
    return text.upper()


def _positive_int(text: str) -> int:
    try:
        n = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a whole number") from None
    if n < 1:
        raise argparse.ArgumentTypeError(f"{n}: must be at least 1")
    return n


def add_arguments(parser) -> None:
    from mavekf.wiring import ESTIMATOR_KINDS

    parser.add_argument("files", nargs="+", metavar="FILE",
                        help="flight log(s): tlog, DataFlash .bin, PX4 .ulg; also compressed (.xz, .gz, .bz2, .zst)")
    parser.add_argument("--out", metavar="TLOG", help="write a tlog: every input packet plus our ATTITUDE, ATTITUDE_QUATERNION, WIND, GLOBAL_POSITION_INT (compid 191)")
    parser.add_argument("--csv", metavar="CSV", help="write one row per estimate")
    parser.add_argument("--reference", action="store_true",
                        help="with --csv: the autopilot's own attitude, position and wind (and a simulator's truth) interpolated into the same rows")
    parser.add_argument("--plot", metavar="PNG", help="write a PNG report (ours vs the autopilot vs truth; needs mavekf[plot])")
    parser.add_argument("--force", action="store_true", help="replace output files that exist already (or name an input)")
    parser.add_argument("--json", action="store_true", help="print the summary as JSON")
    parser.add_argument("--jobs", type=_positive_int, default=1, metavar="N", help="worker processes for several files (default 1)")
    parser.add_argument("--config", metavar="FILE", help="TOML configuration (the same file as mavekf run)")
    parser.add_argument("--estimator", choices=ESTIMATOR_KINDS, default=None,
                        help="cascade (the three-stage EKF), ins (the full-state navigation filter) or vgo (the baseline);"
                             " default: [estimator] kind of the config, ins")
    parser.add_argument("--dialect", default="ardupilotmega", help="pymavlink dialect for tlogs (default ardupilotmega)")
    parser.add_argument("--log-level", type=_log_level, default="WARNING", metavar="LEVEL",
                        help=f"logging level: {', '.join(LOG_LEVELS)} (default WARNING)")


def derived(path: Optional[str], src: Path, many: bool) -> Optional[Path]:
    """With several inputs, ``est.tlog`` becomes ``est_<input name>.tlog``."""
    if not path:
        return None
    p = Path(path)
    return p.with_name(f"{p.stem}_{src.name.split('.')[0]}{p.suffix}") if many else p


def _fail(msg: str) -> None:
    print(f"mavekf replay: {msg}", file=sys.stderr)


def _preflight(args) -> Optional[list]:
    """Everything that can be checked before replaying: the config, the dialect,
    matplotlib for --plot, the inputs, the outputs. Returns the jobs, or
    ``None`` after printing one line per problem."""
    from mavekf.config import ConfigError, load_config
    from mavekf.link.log_files import check_readable
    from mavekf.link.tlog_source import load_dialect
    from mavekf.replay.outputs import check_outputs
    from mavekf.replay.run import require_plotting
    from mavekf.wiring import LogError

    problems = []
    try:
        load_config(args.config)
    except ConfigError as exc:
        problems.append(str(exc))
    try:
        load_dialect(args.dialect)
    except ModuleNotFoundError:
        problems.append(f"--dialect {args.dialect}: pymavlink has no such dialect (e.g. ardupilotmega, common, development)")
    if args.plot:
        try:
            require_plotting()
        except LogError as exc:
            problems.append(str(exc))
    if args.reference and not args.csv:
        problems.append("--reference adds columns to the --csv file: give --csv FILE too")
    files = [Path(f) for f in args.files]
    for f in files:
        try:
            check_readable(f)
        except LogError as exc:
            problems.append(str(exc))
    many = len(files) > 1
    jobs = [(str(f), args.config, derived(args.out, f, many), derived(args.csv, f, many), derived(args.plot, f, many),
             args.estimator, args.dialect, args.reference) for f in files]
    problems += check_outputs(files, [p for j in jobs for p in j[2:5]], force=args.force)
    for p in problems:
        _fail(p)
    return None if problems else jobs


def _replay(job, progress: bool) -> dict:
    from mavekf.config import load_config
    from mavekf.replay.run import replay_file
    from mavekf.wiring import LogError

    path, cfg_path, out, csv, plot, estimator, dialect, reference = job
    try:
        return replay_file(path, load_config(cfg_path), out, csv, plot, estimator, progress=progress,
                           dialect=dialect, reference=reference)
    except LogError as exc:
        return {"file": path, "error": str(exc)}
    except Exception as exc:  # one bad file must not lose the others' results
        log.exception("replay of %s failed", path)
        return {"file": path, "error": f"{path}: {type(exc).__name__}: {exc}"}


def _worker(job) -> dict:
    return _replay(job, progress=False)


def _print_results(results: list, as_json: bool) -> None:
    from mavekf.replay.report import format_summary, jsonable

    for r in results:
        if "error" in r:
            _fail(r["error"])
    if as_json:
        print(json.dumps(jsonable(results[0] if len(results) == 1 else results), indent=1))
    else:
        print("\n".join(format_summary(r) for r in results if "error" not in r))
    sys.stdout.flush()


def main(args) -> int:
    logging.basicConfig(level=getattr(logging, args.log_level), format="%(levelname)s %(name)s: %(message)s")
    jobs = _preflight(args)
    if jobs is None:
        return 2
    if args.jobs > 1 and len(jobs) > 1:
        from concurrent.futures import ProcessPoolExecutor

        with ProcessPoolExecutor(max_workers=min(args.jobs, len(jobs))) as pool:
            results = list(pool.map(_worker, jobs))
    else:
        tty = sys.stderr.isatty()
        results = [_replay(job, progress=tty) for job in jobs]
    try:
        _print_results(results, args.json)
    except BrokenPipeError:
        # the reader went away (``mavekf replay X | head``): not an error of ours;
        # point stdout at /dev/null so that the interpreter's final flush is quiet too
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        return 141  # 128 + SIGPIPE, as a shell reports a writer the pipe ended
    return 1 if any("error" in r for r in results) else 0
