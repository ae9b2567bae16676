"""``mavekf bench accuracy``: the paper's Table 3, measured here: the cascaded EKF, the VGO baseline and the full-state filter side by side.

For each seed the default simulated mission (the paper's 15 kg flying wing and
sensor set: climb, cruise, loiter, descent, with wind) is flown by the fake
autopilot, **run as a separate process** (``mavekf-sitl --tlog FILE``: mavekf
never imports the simulator, so the two cannot share a mistake), and the tlog
is replayed through the cascaded EKF, the VGO baseline and the full-state
navigation filter (``ins``) with ``mavekf.replay.replay_file`` — the same decoder and pipeline as ``mavekf run``.
Errors against the simulator's truth (SIM_STATE, TRUE_WN/WE/VA) are pooled
over all seeds per phase (the simulator's PHASE labels) and quantity; see
:mod:`mavekf.evaluation` for their exact definitions: ``mean`` is the mean
absolute deviation (the paper's "deviation"), ``var`` the variance of the
error, ``rms`` its root mean square. ``--estimator`` names the estimator
whose RMS is judged against the targets (the cascade's are issue 5's, the
full-state filter's issue 9's); the JSON keys are ``ekf`` (the cascade),
``vgo`` and ``ins``.

Seeds run in two worker processes (the machine has two cores).
"""

from __future__ import annotations

import json
import math
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from mavekf.evaluation import PHASES, QUANTITIES
from mavekf.sitl_process import sitl_command

# Paper Table 3 (docs/estimator.md §13; cascaded EKF; deviation in the unit of the row, variance as printed).
PAPER = {
    "cruise": {
        "roll_deg": {"mean": 0.38, "var": 1.19, "rms": None},
        "pitch_deg": {"mean": 1.02, "var": 4.18, "rms": None},
        "yaw_deg": {"mean": 1.41, "var": 0.29, "rms": None},
        "hpos_m": {"mean": 23.5, "var": 39.6, "rms": None},
        "alt_m": {"mean": 12.2, "var": 1.25, "rms": None},
    },
    "loiter": {
        "roll_deg": {"mean": 0.45, "var": 5.31, "rms": None},
        "pitch_deg": {"mean": 0.53, "var": 4.16, "rms": None},
        "yaw_deg": {"mean": 3.10, "var": None, "rms": None},
        "hpos_m": {"mean": 35.6, "var": 112.9, "rms": None},
        "alt_m": {"mean": 12.0, "var": 0.4, "rms": None},
    },
}
# Issue 5 targets: half of every printed deviation (both phases), wind RMS 0.5 m/s.
TARGETS = {"roll_deg": 0.19, "pitch_deg": 0.26, "yaw_deg": 0.7, "hpos_m": 3.0, "alt_m": 4.0, "wind_mps": 0.5}
# Issue 9 targets for the full-state filter (cruise and loiter; wind everywhere).
INS_TARGETS = {"roll_deg": 0.19, "pitch_deg": 0.26, "yaw_deg": 0.7, "hpos_m": 2.0, "alt_m": 3.0, "wind_mps": 0.5}
KINDS = ("ekf", "vgo", "ins")
"""Result keys; ``ekf`` is the cascade (``--estimator cascade``)."""
LABELS = {"ekf": "EKF", "vgo": "VGO", "ins": "INS"}


def _key(kind: str) -> str:
    from mavekf.estimation import estimator_kind

    k = estimator_kind(kind)
    return "ekf" if k == "cascade" else k


def targets_for(kind: str) -> dict:
    return INS_TARGETS if _key(kind) == "ins" else TARGETS


def add_arguments(parser) -> None:
    parser.add_argument("--estimator", choices=("cascade", "ins", "vgo", "ekf"), default=None,
                        help="the estimator judged against the targets (all three are printed; default: the "
                             "configuration's, ins)")
    parser.add_argument("--seeds", type=int, default=5, help="number of simulated flights (seeds 1..N; default 5)")
    parser.add_argument("--duration", type=float, default=None, help="flight time per seed, s (default: the simulator's full mission)")
    parser.add_argument("--jobs", type=int, default=2, help="worker processes (default 2)")
    parser.add_argument("--json", action="store_true", help="print one JSON object")
    parser.add_argument("--markdown", action="store_true", help="print the tables as Markdown (for docs/RESULTS.md)")
    parser.add_argument("--config", metavar="FILE", help="TOML configuration for the estimators")
    parser.add_argument("--keep", metavar="DIR", help="keep the simulated tlogs in DIR")
    parser.add_argument("--sitl-args", default="", metavar="ARGS",
                        help="extra mavekf-sitl arguments for a diagnosis, e.g. --sitl-args='--ideal-sensors' or --sitl-args='--turbulence none' "
                             "(the default mission and datasheet sensors are the benchmark)")


def simulate(tlog: Path, seed: int, duration=None, extra=()) -> float:
    """Fly one seed into ``tlog`` with ``mavekf-sitl``; returns wall seconds."""
    cmd = sitl_command("--tlog", str(tlog), "--seed", str(seed), "-q", *extra)
    if duration is not None:
        cmd += ["--duration", f"{duration:g}"]
    t0 = time.perf_counter()
    r = subprocess.run(cmd, capture_output=True, text=True, timeout=3600)
    if r.returncode != 0:
        raise RuntimeError(f"{' '.join(cmd)} failed ({r.returncode}): {r.stderr.strip()[-500:]}")
    return time.perf_counter() - t0


def run_seed(job) -> dict:
    """One seed: simulate, replay through EKF and VGO; pooled moments per estimator."""
    seed, duration, workdir, cfg_path, sitl_args = job
    import logging

    logging.getLogger("mavekf").setLevel(logging.ERROR)  # cross-check warnings are not results
    from mavekf.config import load_config
    from mavekf.evaluation import error_series, moments_by_phase
    from mavekf.replay import replay_file

    cfg = load_config(cfg_path)
    tlog = Path(workdir) / f"mission_seed{seed}.tlog"
    sim_s = simulate(tlog, seed, duration, extra=tuple(sitl_args.split()))
    out = {"seed": seed, "sim_wall_s": sim_s}
    for kind in KINDS:
        t0 = time.perf_counter()
        s = replay_file(tlog, cfg, estimator=kind, keep_recorder=True)
        rec = s.pop("recorder")
        mom = moments_by_phase(error_series(rec, "truth"))
        out[kind] = {ph: {q: m.to_list() for q, m in qs.items()} for ph, qs in mom.items()}
        out[kind + "_wall_s"] = time.perf_counter() - t0
        out[kind + "_notes"] = s["notes"]
        out[kind + "_resets"] = s["resets"]
        out[kind + "_pipeline_errors"] = s["pipeline_errors"]
    out["autopilot_time_s"] = s["autopilot_time_s"]
    return out


def pool(results: list, kind: str) -> dict:
    from mavekf.evaluation import Moments

    acc: dict = {}
    for r in results:
        for ph, qs in r[kind].items():
            for q, v in qs.items():
                acc.setdefault(ph, {}).setdefault(q, Moments()).merge(Moments.from_list(v))
    table = {}
    for ph in PHASES:
        table[ph] = {}
        for q in QUANTITIES:
            m = acc.get(ph, {}).get(q)
            st = m.stats() if m is not None else None
            table[ph][q] = {"mean": st["mean"], "var": st["var"], "rms": st["rms"]} if st else {"mean": None, "var": None, "rms": None}
    return table


def run(seeds: int, duration=None, jobs: int = 2, cfg_path=None, keep=None, sitl_args: str = "") -> dict:
    workdir = Path(keep) if keep else Path(tempfile.mkdtemp(prefix="mavekf-bench-"))
    workdir.mkdir(parents=True, exist_ok=True)
    jobs_list = [(seed, duration, str(workdir), cfg_path, sitl_args) for seed in range(1, seeds + 1)]
    t0 = time.perf_counter()
    try:
        if jobs > 1 and seeds > 1:
            from concurrent.futures import ProcessPoolExecutor

            with ProcessPoolExecutor(max_workers=min(jobs, seeds)) as ex:
                results = list(ex.map(run_seed, jobs_list))
        else:
            results = [run_seed(j) for j in jobs_list]
    finally:
        if not keep:
            shutil.rmtree(workdir, ignore_errors=True)
    caught: dict = {k: {} for k in KINDS}
    for r in results:
        for kind in caught:
            for k, v in r[kind + "_pipeline_errors"].items():
                caught[kind][k] = caught[kind].get(k, 0) + v
    # an estimator exception the pipeline caught (it resets and carries on) is a failure, not a figure
    out = {k: pool(results, k) for k in KINDS}
    out.update({"paper": PAPER, "seeds": seeds, "pipeline_errors": caught})
    meta = {"wall_s": time.perf_counter() - t0, "duration_s": duration, "sitl_args": sitl_args,
            "autopilot_time_s_per_seed": [r["autopilot_time_s"] for r in results],
            "notes": sorted({n for r in results for k in KINDS for n in r[k + "_notes"]}),
            "resets": {r["seed"]: {k: r[k + "_resets"] for k in KINDS} for r in results}}
    return out, meta


def _f(x, w=7, p=2):
    return f"{x:{w}.{p}f}" if x is not None and math.isfinite(x) else " " * (w - 1) + "-"


def format_table(res: dict, meta: dict, judged: str = "cascade") -> str:
    jk = _key(judged)
    tg = targets_for(judged)
    L = [f"mavekf bench accuracy: {res['seeds']} seed(s), errors against the simulator's truth, pooled over seeds"
         + (f" [mavekf-sitl {meta['sitl_args']}]" if meta.get("sitl_args") else ""),
         "mean = mean absolute deviation, var = variance of the error, rms = root mean square (units of the row);",
         f"paper = Table 3 (cascaded EKF: deviation / variance as printed); target = on {LABELS[jk]}'s RMS "
         f"({'issue 9' if jk == 'ins' else 'issue 5'}).", ""]
    cols = " | ".join(f"{LABELS[k] + ' mean':>8s} {'var':>7s} {'rms':>6s}" for k in KINDS)
    head = f"{'quantity':16s} | {cols} | {'paper dev':>9s} {'var':>6s} | {'target':>6s}"
    for ph in PHASES:
        L.append(f"[{ph}]")
        L.append(head)
        L.append("-" * len(head))
        for q in QUANTITIES:
            p = res["paper"].get(ph, {}).get(q, {})
            tgt = tg.get(q)
            e = res[jk][ph][q]
            verdict = ""
            if tgt is not None and e["rms"] is not None and (ph in ("cruise", "loiter") or q == "wind_mps"):
                verdict = "ok" if e["rms"] <= tgt else "MISS"
            rms = {k: res[k][ph][q]["rms"] for k in KINDS if res[k][ph][q]["rms"] is not None}
            best = min(rms, key=rms.get) if rms else None
            cells = " | ".join(f"{_f(res[k][ph][q]['mean'], 8)} {_f(res[k][ph][q]['var'])} {_f(res[k][ph][q]['rms'], 6)}"
                               for k in KINDS)
            L.append(f"{q:16s} | {cells} | {_f(p.get('mean'), 9)} {_f(p.get('var'), 6)} | {_f(tgt, 6)} {verdict:4s}"
                     + (f" best: {LABELS[best]}" if best else ""))
        L.append("")
    L.append(f"wall {meta['wall_s']:.0f} s; autopilot time per seed {', '.join(f'{t:.0f}' for t in meta['autopilot_time_s_per_seed'])} s")
    for kind, errs in res["pipeline_errors"].items():
        if errs:
            L.append(f"FAILED: {kind}: estimator exceptions caught by the pipeline: {errs}")
    for n in meta["notes"]:
        L.append(f"note: {n}")
    return "\n".join(L)


def format_markdown(res: dict, meta: dict, judged: str = "cascade") -> str:
    jk = _key(judged)
    tg = targets_for(judged)

    def c(x, p=2):
        return f"{x:.{p}f}" if x is not None and math.isfinite(x) else "–"

    L = []
    for ph in PHASES:
        L.append(f"**{ph}** (EKF = cascade | VGO | INS = full-state filter | paper Table 3; mean = mean absolute deviation, "
                 f"var = variance, rms; target on {LABELS[jk]})")
        L.append("")
        L.append("| quantity | " + " | ".join(f"{LABELS[k]} mean | {LABELS[k]} var | {LABELS[k]} rms" for k in KINDS)
                 + " | paper dev | paper var | target (rms) |")
        L.append("|---|" + "---|---|---|" * len(KINDS) + "---|---|---|")
        for q in QUANTITIES:
            p = res["paper"].get(ph, {}).get(q, {})
            tgt = tg.get(q) if (ph in ("cruise", "loiter") or q == "wind_mps") else None
            e = res[jk][ph][q]
            verdict = ""
            if tgt is not None and e["rms"] is not None:
                verdict = " met" if e["rms"] <= tgt else " **missed**"
            rms = {k: res[k][ph][q]["rms"] for k in KINDS if res[k][ph][q]["rms"] is not None}
            best = min(rms, key=rms.get) if rms else None
            cells = []
            for k in KINDS:
                st = res[k][ph][q]
                r = f"**{c(st['rms'])}**" if k == best else c(st["rms"])
                cells.append(f"{c(st['mean'])} | {c(st['var'])} | {r}")
            L.append(f"| {q} | " + " | ".join(cells) + f" | {c(p.get('mean'))} | {c(p.get('var'))} | {c(tgt)}{verdict} |")
        L.append("")
    L.append(f"{res['seeds']} seeds, autopilot time per seed {', '.join(f'{t:.0f}' for t in meta['autopilot_time_s_per_seed'])} s, "
             f"wall {meta['wall_s']:.0f} s. Bold rms: the best of the three on that row. Estimator "
             "exceptions caught by the pipeline: " + ("; ".join(f"{k} {v}" for k, v in res["pipeline_errors"].items() if v)
                                                       or "none") + ".")
    return "\n".join(L)


def main(args) -> int:
    if args.seeds < 1:
        print("mavekf bench accuracy: --seeds must be at least 1", file=sys.stderr)
        return 2
    try:
        res, meta = run(args.seeds, args.duration, args.jobs, args.config, args.keep, args.sitl_args)
    except (FileNotFoundError, RuntimeError) as exc:
        print(f"mavekf bench accuracy: {exc}", file=sys.stderr)
        return 1
    from mavekf.config import load_config
    from mavekf.estimation import estimator_kind

    judged = estimator_kind(args.estimator, load_config(args.config).estimator)
    if args.json:
        print(json.dumps(res, indent=1))
    elif args.markdown:
        print(format_markdown(res, meta, judged))
    else:
        print(format_table(res, meta, judged))
    return 1 if any(res["pipeline_errors"].values()) else 0
