"""One replay: a log through the same decoder, pipeline and estimator as ``mavekf run``, into its outputs.

The log is opened by :func:`mavekf.wiring.open_log` (tlog, DataFlash, PX4
ULog; plain or compressed) and run through :func:`mavekf.wiring.run_log`; a
:class:`~mavekf.evaluation.Recorder` keeps every estimate and reference. The
outputs (an output tlog copying every input packet with our messages
interleaved, a CSV, a PNG report) are written to temporary files and renamed
onto their names only when the replay succeeded (:mod:`mavekf.replay.outputs`).

A file in which no log record is found, and a log without IMU data, are
errors (:class:`~mavekf.wiring.LogError`), not an empty success.
"""

from __future__ import annotations

import contextlib
import logging
import sys
import time
from pathlib import Path
from typing import Optional

from mavekf.estimation import estimator_kind
from mavekf.replay.outputs import AtomicOutput
from mavekf.replay.summary import build_summary, reference_notes
from mavekf.wiring import LogError, build_pipeline, open_log, run_log

PLOT_INSTALL_HINT = "--plot needs matplotlib: pip install 'mavekf[plot]'"


def require_plotting() -> None:
    """Raise :class:`LogError` with the install hint when matplotlib is missing."""
    try:
        import matplotlib  # noqa: F401
    except ImportError:
        raise LogError(PLOT_INSTALL_HINT) from None


def _progress_bar(name: str):
    """A tqdm bar on stderr (and log records printed above it, not glued to it), or
    ``None`` when tqdm is not installed (it is only in the ``replay`` extra)."""
    try:
        from tqdm import tqdm
        from tqdm.contrib.logging import logging_redirect_tqdm
    except ImportError:
        return None
    bar = tqdm(total=1000, desc=name, leave=False, file=sys.stderr, bar_format="{desc}: {percentage:3.0f}%|{bar}| {elapsed}<{remaining}")
    redirect = logging_redirect_tqdm(loggers=[logging.getLogger()], tqdm_class=tqdm)
    return bar, redirect


def _check_found(log_in, pipe) -> None:
    """Raise :class:`LogError` when the file held no record at all, or no IMU data."""
    src = log_in.source
    if log_in.format == "tlog" and src.stats.verified_packets == 0:
        raise LogError(f"{log_in.path}: no MAVLink record found: not a tlog, DataFlash .bin or PX4 .ulg log")
    n = int(sum(src.type_counts().values()))
    if n == 0:
        raise LogError(f"{log_in.path}: no {log_in.format} record found in the file")
    if pipe.n_samples.get("imu", 0) == 0:
        raise LogError(f"{log_in.path}: {n} {log_in.format} records but no IMU data "
                       "(RAW_IMU / SCALED_IMU / HIGHRES_IMU, DataFlash IMU, ULog sensor_combined): nothing to estimate")


def replay_file(path, config=None, out=None, csv=None, plot=None, estimator: Optional[str] = None,
                progress: bool = False, dialect: str = "ardupilotmega", keep_recorder: bool = False,
                reference: bool = False) -> dict:
    """Replay one log; returns the summary dict (``recorder`` included if asked).

    ``out``/``csv``/``plot``: output files (written whole, or not at all);
    ``reference``: the CSV also carries the log's references interpolated to
    each row. Raises :class:`LogError` for a file that is no usable log."""
    from mavekf.evaluation import Recorder, evaluate

    path = Path(path)
    t_wall = time.perf_counter()
    if plot:
        require_plotting()
    # with a progress bar, read in ~1/200 of the file at a time so the bar moves smoothly
    chunk = max(1 << 16, path.stat().st_size // 200) if progress and path.is_file() else None
    log_in = open_log(path, config, dialect=dialect, copy_input=bool(out), chunk_size=chunk)
    estimator = estimator_kind(estimator, log_in.config.estimator)
    with contextlib.ExitStack() as stack:
        outputs = {k: stack.enter_context(AtomicOutput(p)) for k, p in (("out", out), ("csv", csv), ("plot", plot)) if p}
        recorder = Recorder(boot_of=lambda: log_in.decoder.boot)
        sinks = [recorder]
        writer = None
        if out:
            writer = _tlog_writer(outputs["out"].temp, log_in)
            sinks.append(writer)
        pipe = build_pipeline(log_in.decoder, log_in.config, estimator, sinks)
        t_loop0, c_loop0 = time.perf_counter(), time.process_time()
        bar = _progress_bar(path.name) if progress else None
        if bar is not None:
            with bar[0], bar[1]:
                run_log(pipe, log_in.source, lambda f: bar[0].update(max(0, int(f * 1000) - bar[0].n)))
        else:
            run_log(pipe, log_in.source)
        t_loop, c_loop = time.perf_counter() - t_loop0, time.process_time() - c_loop0
        _check_found(log_in, pipe)
        s = build_summary(log_in, pipe, recorder, estimator)
        ready = getattr(log_in.decoder, "autopilot_ready", None)
        s["errors"] = evaluate(recorder, {"autopilot": ready} if ready else None)
        # {boot: autopilot time, s}: where the comparison with the autopilot's estimate starts
        s["autopilot_compared_from_s"] = {b: round(t, 3) for b, t in sorted(ready.items())} if ready else {}
        reference_notes(s, recorder)
        s["replay_msgs_per_s"] = round(s["messages"] / t_loop) if t_loop > 0 else None
        s["replay_loop_cpu_s"] = round(c_loop, 4)
        s["replay_loop_wall_s"] = round(t_loop, 4)
        if writer is not None:
            s["out"] = {"file": str(out), "input_packets": writer.input_packets, "our_packets": writer.our_packets}
        if csv:
            from mavekf.publish.csv_writer import write_csv

            s["csv"] = {"file": str(csv), "rows": write_csv(outputs["csv"].temp, recorder, reference=reference),
                        "reference_columns": bool(reference)}
        if plot:
            from mavekf.publish.plot import make_report

            make_report(recorder, outputs["plot"].temp, title=f"{path.name} — {estimator}", fmt="png")
            s["plot"] = str(plot)
        for o in outputs.values():
            o.commit()
    s["wall_s"] = round(time.perf_counter() - t_wall, 3)
    if keep_recorder:
        s["recorder"] = recorder
    return s


def _tlog_writer(temp: Path, log_in):
    from mavekf.publish.si_to_mavlink import MavlinkEncoder
    from mavekf.publish.tlog_writer import TlogWriterSink

    oc = log_in.config.output
    enc = MavlinkEncoder(sysid=oc.sysid or 1, compid=oc.compid)
    decoder = log_in.decoder
    return TlogWriterSink(temp, enc, oc, sysid_of=(None if oc.sysid else (lambda: decoder.sysid)),
                          copy_input=log_in.format == "tlog")
