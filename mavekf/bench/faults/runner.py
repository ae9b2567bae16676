"""Fly a scenario with the simulator as a separate process and replay its tlog.

The fake autopilot (``mavekf-sitl``: mavekf never imports the simulator)
flies a short version of the paper's mission into a tlog with the fault
switched on; the tlog is replayed through the same reader, decoder, pipeline
and estimator as ``mavekf replay``, recorded by
:class:`mavekf.evaluation.Recorder` and checked by :class:`.OutputCheck`.
Every function here runs in a worker process and returns picklable results.
"""

from __future__ import annotations

import shutil
import subprocess
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Optional

from mavekf.sitl_process import sitl_command

from .analysis import analyse, errors_from_arrays, errors_to_arrays, flight_errors
from .output_check import OutputCheck
from .scenarios import DURATION_S, SCENARIOS


def run_sitl(tlog: Path, faults, duration_s: float, seed: int, extra=(), timeout_s: float = 600.0) -> dict:
    """Fly the simulator into ``tlog``; returns the process outcome (never raises on its failure)."""
    cmd = sitl_command("--tlog", str(tlog), "--duration", f"{duration_s:g}", "--seed", str(seed))
    for f in faults:
        cmd += ["--fault", f]
    cmd += list(extra)
    t0 = time.perf_counter()
    try:
        p = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout_s)
        rc, err = p.returncode, p.stderr[-2000:]
    except subprocess.TimeoutExpired:
        rc, err = -1, f"timed out after {timeout_s:g} s"
    return {"cmd": cmd, "returncode": rc, "stderr": err, "wall_s": time.perf_counter() - t0}


@dataclass
class Flight:
    """A replayed flight: what was recorded, what the output check saw, the
    pipeline (its decoder's counters, its caught exceptions), the reader
    (its damage statistics) and an exception that escaped the replay."""

    recorder: Any
    check: OutputCheck
    pipeline: Any
    source: Any
    crash: Optional[str]


def replay(tlog: Path, estimator: str = "ekf", config=None) -> Flight:
    """Replay ``tlog`` exactly as ``mavekf replay`` does (:mod:`mavekf.wiring`:
    the same reader, decoder, configuration at the log's date, estimator
    factory, output schedule and cross-check)."""
    from mavekf.evaluation import Recorder
    from mavekf.wiring import build_pipeline, open_log, run_log

    log = open_log(tlog, config)
    decoder = log.decoder
    rec = Recorder(boot_of=lambda: decoder.boot)
    check = OutputCheck()
    pipe = build_pipeline(decoder, log.config, estimator, [rec, check])
    crash = None
    try:
        run_log(pipe, log.source)
    except Exception as exc:  # the point of the benchmark: report it, do not hide it
        import traceback

        crash = f"{type(exc).__name__}: {exc} | " + traceback.format_exc(limit=4).replace("\n", " ")
    return Flight(rec, check, pipe, log.source, crash)


def fly(faults, seed: int, duration_s: float = DURATION_S, estimator: str = "ekf", workdir=None,
        sitl_args=(), config=None) -> tuple:
    """Simulate with ``faults`` and replay: ``(sim outcome, Flight or None)``
    (None when the simulator failed). The tlog is kept only in ``workdir``;
    ``config``: a TOML file for the replay (``None``: the defaults)."""
    tmp = Path(workdir) if workdir else Path(tempfile.mkdtemp(prefix="mavekf-fault-"))
    tmp.mkdir(parents=True, exist_ok=True)
    tlog = tmp / f"seed{seed}.tlog"
    try:
        sim = run_sitl(tlog, faults, duration_s, seed, extra=("-q", *sitl_args))
        if sim["returncode"] != 0 or not tlog.exists():
            return sim, None
        from mavekf.config import load_config

        return sim, replay(tlog, estimator, load_config(config))  # load_config(None): the defaults
    finally:
        if not workdir:
            shutil.rmtree(tmp, ignore_errors=True)


def reference_errors(seed: int, estimator: str = "ekf", out: Optional[str] = None, config=None) -> str:
    """Fly the same mission and seed without any fault, replay it, and save
    its errors against truth (``.npz``, see :func:`.analysis.errors_to_arrays`);
    returns the file's path."""
    import numpy as np

    sim, flight = fly((), seed, DURATION_S, estimator, config=config)
    if flight is None:
        raise RuntimeError(f"simulator failed without faults: {sim['stderr'][-300:]}")
    path = Path(out) if out else Path(tempfile.mkdtemp(prefix="mavekf-fault-reference-")) / f"seed{seed}.npz"
    np.savez(path, **errors_to_arrays(flight_errors(flight.recorder)))
    return str(path)


def load_reference(path) -> Optional[dict]:
    import numpy as np

    if not path:
        return None
    with np.load(path) as z:
        return errors_from_arrays(z)


def run_scenario(name: str, seed: int = 1, workdir: Optional[str] = None, estimator: str = "ekf",
                 reference: Optional[str] = None, config=None) -> dict:
    """Fly, replay and analyse one scenario on one seed; ``reference``: the
    no-fault errors file of :func:`reference_errors`; ``workdir`` keeps the tlog."""
    sc = SCENARIOS[name]
    t0 = time.perf_counter()
    sim, flight = fly(sc.faults, seed, DURATION_S, estimator, workdir, config=config)
    if flight is None:
        res = {"pass": False, "why": [f"simulator failed (rc {sim['returncode']}): {sim['stderr'][-300:]}"],
               "sim": {"returncode": sim["returncode"], "cmd": " ".join(sim["cmd"])}, "crashes": 1}
    else:
        res = analyse(sc, flight, sim, load_reference(reference))
    res["wall_s"] = round(time.perf_counter() - t0, 2)
    res["sim_cmd"] = " ".join(Path(c).name if i == 0 else c for i, c in enumerate(sim["cmd"]) if not str(c).endswith(".tlog"))
    return res
