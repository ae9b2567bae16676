"""``mavekf bench faults`` on the command line: scenarios × seeds in worker processes."""

from __future__ import annotations

import json
import os
import shutil
import sys
import time
from pathlib import Path

from .analysis import combine
from .report import markdown, table
from .runner import reference_errors, run_scenario
from .scenarios import DURATION_S, SCENARIOS

DEFAULT_SEEDS = 3


def _estimator_kinds() -> tuple:
    try:
        from mavekf.wiring import ESTIMATOR_KINDS

        return tuple(ESTIMATOR_KINDS)
    except ImportError:
        return ("ekf", "vgo")


def add_arguments(parser) -> None:
    parser.add_argument("--json", action="store_true",
                        help="print {\"scenarios\": {NAME: {\"pass\": bool, \"seeds\": {SEED: {...}}}}, ...}")
    parser.add_argument("--markdown", action="store_true", help="print the results as Markdown tables")
    parser.add_argument("--seeds", type=int, default=DEFAULT_SEEDS,
                        help=f"simulator seeds per scenario (default {DEFAULT_SEEDS}); a scenario passes when it "
                             "passes on every one")
    parser.add_argument("--seed", type=int, default=1, help="first seed (default 1): seeds SEED .. SEED+N-1")
    parser.add_argument("--jobs", type=int, default=2, help="worker processes (default 2)")
    parser.add_argument("--only", action="append", metavar="NAME", choices=sorted(SCENARIOS),
                        help="run only this scenario (repeatable)")
    parser.add_argument("--estimator", choices=_estimator_kinds(), default=None,
                        help="estimator under test (default: the configuration's default, ins)")
    parser.add_argument("--keep", metavar="DIR", help="keep the generated tlogs in DIR/SCENARIO/seedN.tlog")
    parser.add_argument("--config", metavar="FILE",
                        help="TOML configuration for the estimator (e.g. a setting measured on or off)")


def run(names, seeds, estimator="ekf", jobs=2, keep=None, config=None) -> dict:
    """Every scenario of ``names`` on every seed; returns the summary dict.
    ``config``: a TOML file for the replays (``None``: the defaults)."""
    from concurrent.futures import ProcessPoolExecutor

    t0 = time.perf_counter()
    per: dict = {n: {} for n in names}

    def workdir(n):
        return os.path.join(keep, n) if keep else None

    def failed(exc):  # a crash of the whole scenario: reported as a failure
        return {"pass": False, "why": [f"scenario crashed: {type(exc).__name__}: {exc}"], "crashes": 1}

    refs: dict = {}
    with ProcessPoolExecutor(max_workers=max(1, jobs)) as pool:
        ref_futs = {s: pool.submit(reference_errors, s, estimator, config=config) for s in seeds}
        futs = {}
        for s in seeds:
            try:
                refs[s] = ref_futs[s].result()
            except Exception as exc:
                refs[s] = None
                print(f"mavekf bench faults: seed {s}: no no-fault reference ({exc}); "
                      "thresholds from the minute before", file=sys.stderr)
            for n in names:
                futs[n, s] = pool.submit(run_scenario, n, s, workdir(n), estimator, refs[s], config)
        for (n, s), f in futs.items():
            try:
                per[n][s] = f.result()
            except Exception as exc:
                per[n][s] = failed(exc)
    for path in refs.values():
        if path:
            shutil.rmtree(Path(path).parent, ignore_errors=True)
    scenarios = {n: combine(per[n]) for n in names}
    return {"scenarios": scenarios, "seeds": list(seeds), "duration_s": DURATION_S, "estimator": estimator,
            "config": config, "passed": sum(1 for c in scenarios.values() if c["pass"]), "total": len(scenarios),
            "wall_s": round(time.perf_counter() - t0, 1)}


def main(args) -> int:
    n = max(1, int(getattr(args, "seeds", DEFAULT_SEEDS) or 1))
    first = int(getattr(args, "seed", 1))
    seeds = list(range(first, first + n))
    names = args.only or list(SCENARIOS)
    from mavekf.config import ConfigError, load_config
    from mavekf.estimation import estimator_kind

    config = getattr(args, "config", None)
    try:
        cfg = load_config(config)  # a bad file is one line here, not a crash in every worker
    except ConfigError as exc:
        print(f"mavekf bench faults: {exc}", file=sys.stderr)
        return 2
    summary = run(names, seeds, estimator_kind(getattr(args, "estimator", None), cfg.estimator),
                  int(getattr(args, "jobs", 2) or 1), getattr(args, "keep", None), config)
    if args.json:
        print(json.dumps(summary, indent=1, default=str))
    elif getattr(args, "markdown", False):
        print(markdown(summary))
    else:
        print(table(summary))
        print(f"{summary['passed']}/{summary['total']} scenarios pass on every seed (seeds {seeds[0]}-{seeds[-1]}, "
              f"{DURATION_S:g} s missions, estimator {summary['estimator']}"
              + (f", configuration {config}" if config else "") + f", {summary['wall_s']} s wall)")
    return 0 if summary["passed"] == summary["total"] else 1
