"""``mavekf replay FILE [...]``: recorded flights through the live estimator, as fast as possible.

The same :class:`~mavekf.decode.mavlink_to_si.MavlinkDecoder`,
:class:`~mavekf.pipeline.Pipeline` and estimator as ``mavekf run``, built from
the same configuration; only the source (a tlog or a DataFlash log instead of
a link) and the sinks (an output tlog, a CSV, a PNG report, the error
statistics) differ, so a replayed flight reproduces what the daemon did.

Sources: :class:`~mavekf.link.tlog_source.TlogSource` (damage-tolerant, only
the message types the decoder uses are decoded unless ``--out`` needs all the
packets) and :class:`~mavekf.link.dataflash_source.DataflashSource` with
:class:`~mavekf.decode.dataflash_to_si.DataflashDecoder`. The format is told
by the file's first bytes, not its name.

The summary (text or ``--json``) gives duration, message counts and rates,
what the reader skipped, rejected inputs, what the log lacks and what that
costs, and the error statistics of :mod:`mavekf.evaluation` against every
reference in the log (simulator truth, the autopilot's own estimate) per
flight phase.
"""

from __future__ import annotations

import json
import logging
import math
import sys
import time
from pathlib import Path
from typing import Optional

log = logging.getLogger("mavekf.replay")

LOW_IMU_RATE_HZ = 20.0


def add_arguments(parser) -> None:
    from mavekf.wiring import ESTIMATOR_KINDS

    parser.add_argument("files", nargs="+", metavar="FILE", help=".tlog or DataFlash .bin log(s)")
    parser.add_argument("--out", metavar="TLOG", help="write a tlog: every input packet plus our ATTITUDE, ATTITUDE_QUATERNION, WIND, GLOBAL_POSITION_INT (compid 191)")
    parser.add_argument("--csv", metavar="CSV", help="write one row per estimate")
    parser.add_argument("--plot", metavar="PNG", help="write a PNG report (ours vs the autopilot vs truth)")
    parser.add_argument("--json", action="store_true", help="print the summary as JSON")
    parser.add_argument("--jobs", type=int, default=1, metavar="N", help="worker processes for several files (default 1)")
    parser.add_argument("--config", metavar="FILE", help="TOML configuration (the same file as mavekf run)")
    parser.add_argument("--estimator", choices=ESTIMATOR_KINDS, default="ekf", help="cascaded EKF (default) or the VGO baseline")
    parser.add_argument("--dialect", default="ardupilotmega", help="pymavlink dialect for tlogs (default ardupilotmega)")
    parser.add_argument("--log-level", default="WARNING", help="logging level (default WARNING)")


def _derived(path: Optional[str], src: Path, many: bool) -> Optional[Path]:
    """With several inputs, ``est.tlog`` becomes ``est_<input stem>.tlog``."""
    if not path:
        return None
    p = Path(path)
    return p.with_name(f"{p.stem}_{src.stem}{p.suffix}") if many else p


def replay_file(path, config=None, out=None, csv=None, plot=None, estimator: str = "ekf",
                progress: bool = False, dialect: str = "ardupilotmega", keep_recorder: bool = False) -> dict:
    """Replay one log; returns the summary dict (``recorder`` included if asked)."""
    from mavekf.evaluation import Recorder, evaluate
    from mavekf.wiring import build_pipeline, open_log, run_log

    path = Path(path)
    t_wall = time.perf_counter()
    # with a progress bar, read in ~1/200 of the file at a time so the bar moves smoothly
    chunk = max(1 << 16, path.stat().st_size // 200) if progress and path.is_file() else None
    log_in = open_log(path, config, dialect=dialect, copy_input=bool(out), chunk_size=chunk)
    cfg, decoder, source = log_in.config, log_in.decoder, log_in.source
    dataflash = log_in.format == "dataflash"
    oc = cfg.output
    recorder = Recorder(boot_of=lambda: decoder.boot)
    sinks = [recorder]
    writer = csv_sink = None
    if out:
        from mavekf.publish.si_to_mavlink import MavlinkEncoder
        from mavekf.publish.tlog_writer import TlogWriterSink

        enc = MavlinkEncoder(sysid=oc.sysid or 1, compid=oc.compid)
        writer = TlogWriterSink(out, enc, oc, sysid_of=(None if oc.sysid else (lambda: decoder.sysid)),
                                copy_input=log_in.format == "tlog")
        sinks.append(writer)
    if csv:
        from mavekf.publish.csv_writer import CsvWriterSink

        csv_sink = CsvWriterSink(csv)
        sinks.append(csv_sink)
    pipe = build_pipeline(decoder, cfg, estimator, sinks)
    est = pipe.estimator
    t_loop0, c_loop0 = time.perf_counter(), time.process_time()
    if progress:
        from tqdm import tqdm

        with tqdm(total=1000, unit="‰", desc=path.name, leave=False, file=sys.stderr) as bar:
            run_log(pipe, source, lambda f: bar.update(max(0, int(f * 1000) - bar.n)))
    else:
        run_log(pipe, source)
    t_loop = time.perf_counter() - t_loop0
    c_loop = time.process_time() - c_loop0
    summary = _summary(path, dataflash, source, decoder, est, pipe, recorder, estimator)
    summary["errors"] = evaluate(recorder)
    _reference_notes(summary, recorder)
    summary["wall_s"] = round(time.perf_counter() - t_wall, 3)
    summary["replay_msgs_per_s"] = round(summary["messages"] / t_loop) if t_loop > 0 else None
    summary["replay_loop_cpu_s"] = round(c_loop, 4)
    summary["replay_loop_wall_s"] = round(t_loop, 4)
    if writer is not None:
        summary["out"] = {"file": str(out), "input_packets": writer.input_packets, "our_packets": writer.our_packets}
    if csv_sink is not None:
        summary["csv"] = {"file": str(csv), "rows": csv_sink.rows}
    if plot:
        from mavekf.publish.plot import make_report

        make_report(recorder, plot, title=f"{path.name} — {estimator}")
        summary["plot"] = str(plot)
    if keep_recorder:
        summary["recorder"] = recorder
    return summary


def _summary(path, dataflash, source, decoder, est, pipe, rec, estimator_kind) -> dict:
    import numpy as np

    from mavekf.evaluation import _COL

    if dataflash:
        counts = source.type_counts()
        reader = {"notes": source.stderr_notes.strip()[:500]} if source.stderr_notes.strip() else {}
        first = last = None
    else:
        counts = source.type_counts()
        st = source.stats
        reader = {"bytes_read": st.bytes_read, "bytes_skipped": st.bytes_skipped, "damaged_regions": st.resyncs,
                  "bad_packets": st.bad_packets, "unknown_packets": st.unknown_packets,
                  "truncated_tail_bytes": st.truncated_tail_bytes, "status": st.describe()}
        first, last = st.first_time_s, st.last_time_s
    E = rec.estimates()
    # autopilot time covered: per boot, the span of the estimates (else of the references)
    span = 0.0
    if E.shape[0]:
        for b in np.unique(E[:, _COL["boot"]]):
            tb = E[E[:, _COL["boot"]] == b, _COL["boot_time_s"]]
            span += float(tb.max() - tb.min())
    if dataflash and E.shape[0]:
        lt = E[:, _COL["log_time_s"]]
        lt = lt[np.isfinite(lt)]
        if lt.size:
            first, last = float(lt.min()), float(lt.max())
    log_span = (last - first) if first is not None and last is not None else None
    per_s = span if span > 1.0 else (log_span or 0.0)
    n_total = int(sum(counts.values()))
    by_type = {k: {"count": v, "rate_hz": round(v / per_s, 3) if per_s > 0 else None} for k, v in counts.items()}
    n_imu = pipe.n_samples.get("imu", 0)
    imu_rate = n_imu / span if span > 1.0 else None
    final = est.estimate
    health = final.health if final is not None else None
    s = {
        "file": str(path),
        "format": "dataflash" if dataflash else "tlog",
        "estimator": estimator_kind,
        "duration_s": round(log_span, 3) if log_span is not None else None,
        "autopilot_time_s": round(span, 3),
        "messages": n_total,
        "messages_by_type": by_type,
        "reader": reader,
        "samples": dict(pipe.n_samples),
        "imu_rate_hz": round(imu_rate, 2) if imu_rate else None,
        "estimates": pipe.n_estimates,
        "rejected": {"decoder": dict(sorted(decoder.rejected.items())),
                     "estimator": dict(sorted(health.rejected.items())) if health else {}},
        "ignored": dict(sorted(getattr(decoder, "ignored", {}).items())),
        "resets": dict(health.resets) if health else {},
        "vehicle": {"sysid": getattr(decoder, "sysid", None),
                    "type": getattr(decoder, "vehicle_type", getattr(decoder, "vehicle", None)),
                    "fixed_wing": bool(getattr(decoder, "fixed_wing", False))},
        "sensors": {},
        "notes": [],
        "events": [f"{e[2]}" for e in rec.events[:40]],
        "pipeline_errors": dict(pipe.errors),
    }
    notes = s["notes"]
    if reader.get("status") and reader["status"] != "file intact":
        notes.append(f"damaged file read past: {reader['status']}")
    if n_imu == 0:
        notes.append("no IMU data (RAW_IMU / SCALED_IMU / HIGHRES_IMU, or DataFlash IMU): nothing to estimate")
    elif imu_rate is not None and imu_rate < LOW_IMU_RATE_HZ:
        notes.append(f"IMU at only {imu_rate:.1f} Hz (a ground-station stream rate): the IMU rate limits the accuracy; "
                     "the autopilot's DataFlash .bin log carries 50-400 Hz")
    if E.shape[0]:
        frac = lambda c: float(np.mean(E[:, _COL[c]]))  # noqa: E731
        s["sensors"] = {"magnetometer_used": round(frac("mag_used"), 3), "gps_ok": round(frac("gps_ok"), 3),
                        "navigation_ok": round(frac("navigation_ok"), 3),
                        "airspeed_measured": round(frac("airspeed_measured"), 3)}
        if frac("mag_used") == 0.0:
            notes.append("no magnetometer used: two-stage mode, heading from GPS course and the wind triangle (needs motion)")
        if pipe.n_samples.get("gps", 0) == 0:
            notes.append("no GPS data: position, ground speed and wind not estimated (attitude and heading only)")
        elif frac("navigation_ok") == 0.0:
            notes.append("GPS never gave a usable fix: position, ground speed and wind not estimated")
        elif frac("gps_ok") < 0.9:
            lost = (1.0 - frac("gps_ok")) * span
            notes.append(f"GPS without a usable fix for about {lost:.0f} s of {span:.0f} s: dead reckoning meanwhile")
        if frac("airspeed_measured") == 0.0:
            if not s["vehicle"]["fixed_wing"]:
                notes.append("not a fixed wing: press_diff is a barometer delta, never airspeed; airspeed from the wind triangle")
            else:
                notes.append("no usable airspeed sensor reading: airspeed from the wind triangle")
    elif n_imu:
        notes.append("the estimator never initialised: no estimate to compare")
    if pipe.errors:
        notes.append("internal error(s) caught and the estimator reset: " + ", ".join(f"{k} {v}" for k, v in pipe.errors.items())
                     + " (a bug: see the log)")
    notes.extend(e for e in s["events"] if e.startswith("IMU at "))  # the gap guard followed a slow IMU
    reboots = [e for e in s["events"] if "reboot" in e or "jumped" in e]
    if reboots:
        notes.append(f"{len(reboots)} autopilot reboot(s) / time jump(s): the estimator was reset each time")
    return s


def _reference_notes(summary: dict, rec) -> None:
    errs = summary["errors"]
    notes = summary["notes"]
    if not errs:
        notes.append("no reference in the log (no simulator truth, no autopilot ATTITUDE/AHRS2): no error statistics")
        return
    # ArduPilot SITL with AHRS_EKF_TYPE=10 sends the simulator's truth as ATTITUDE
    import numpy as np

    T = rec.reference_series("truth", ("roll_rad", "pitch_rad"))
    A = rec.reference_series("autopilot", ("roll_rad", "pitch_rad"))
    if T is not None and A is not None and T.shape[0] > 10 and A.shape[0] > 10:
        sel = A[:, 0] == A[0, 0]
        Tb = T[T[:, 0] == A[0, 0]]
        if Tb.shape[0] > 10:
            d = np.interp(A[sel, 1], Tb[:, 1], Tb[:, 2]) - A[sel, 2]
            if float(np.sqrt(np.mean(d * d))) < math.radians(0.1):
                notes.append("the autopilot's ATTITUDE equals the simulator truth here (SITL with AHRS_EKF_TYPE=10): "
                             "compare with 'truth'; 'autopilot2' (AHRS2) is the autopilot's own estimator")


# ---------------------------------------------------------------- text output

def format_summary(s: dict) -> str:
    L = []
    L.append(f"{s['file']}  [{s['format']}, {s['estimator']}]")
    dur = f"{s['duration_s']:.1f} s log time, " if s.get("duration_s") is not None else ""
    L.append(f"  {dur}{s['autopilot_time_s']:.1f} s autopilot time, {s['messages']} messages, "
             f"{s['estimates']} estimates, replayed at {s.get('replay_msgs_per_s') or 0:.0f} msg/s")
    top = sorted(s["messages_by_type"].items(), key=lambda kv: -kv[1]["count"])[:12]
    L.append("  messages: " + ", ".join(f"{k} {v['count']}" + (f" ({v['rate_hz']:.1f} Hz)" if v["rate_hz"] else "") for k, v in top))
    L.append(f"  samples: {s['samples']}" + (f", IMU {s['imu_rate_hz']:.1f} Hz" if s.get("imu_rate_hz") else ""))
    rej = {**s["rejected"]["decoder"], **s["rejected"]["estimator"]}
    if rej:
        L.append("  rejected: " + ", ".join(f"{k} {v}" for k, v in sorted(rej.items(), key=lambda kv: -kv[1])[:12]))
    if s["resets"]:
        L.append(f"  stage resets: {s['resets']}")
    for n in s["notes"]:
        L.append(f"  NOTE: {n}")
    for src, phases in s["errors"].items():
        if not any(phases.values()):
            continue
        L.append(f"  error vs {src} (RMS):")
        for ph in ("all", "climb", "cruise", "loiter", "descent"):
            qs = phases.get(ph)
            if not qs:
                continue
            cells = []
            for q in ("roll_deg", "pitch_deg", "yaw_deg", "hpos_m", "alt_m", "groundspeed_mps", "airspeed_mps", "wind_mps", "wind_dir_deg"):
                st = qs.get(q)
                if st:
                    cells.append(f"{q} {st['rms']:.2f}")
            L.append(f"    {ph:8s} " + ", ".join(cells))
    for k in ("out", "csv", "plot"):
        if k in s:
            L.append(f"  wrote {s[k]['file'] if isinstance(s[k], dict) else s[k]}")
    return "\n".join(L)


def _worker(job):
    path, cfg_path, out, csv, plot, estimator, dialect = job
    cfg = _load_config(cfg_path)
    try:
        return replay_file(path, cfg, out, csv, plot, estimator, progress=False, dialect=dialect)
    except Exception as exc:  # one bad file must not lose the others' results
        return {"file": str(path), "error": f"{type(exc).__name__}: {exc}"}


def _load_config(path):
    from mavekf.config import MavekfConfig, load_config

    return load_config(path) if path else MavekfConfig()


def _jsonable(x):
    if isinstance(x, float):
        return x if math.isfinite(x) else None
    if isinstance(x, dict):
        return {str(k): _jsonable(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_jsonable(v) for v in x]
    return x


def main(args) -> int:
    logging.basicConfig(level=getattr(logging, str(args.log_level).upper(), logging.WARNING),
                        format="%(levelname)s %(name)s: %(message)s")
    from mavekf.config import ConfigError

    try:
        _load_config(args.config)
    except ConfigError as exc:
        print(f"mavekf replay: {exc}", file=sys.stderr)
        return 2
    files = [Path(f) for f in args.files]
    missing = [f for f in files if not f.is_file()]
    for f in missing:
        print(f"mavekf replay: {f}: no such file", file=sys.stderr)
    files = [f for f in files if f.is_file()]
    if not files:
        return 2
    many = len(files) > 1
    jobs = [(str(f), args.config, _derived(args.out, f, many), _derived(args.csv, f, many), _derived(args.plot, f, many),
             args.estimator, args.dialect) for f in files]
    results = []
    if args.jobs > 1 and many:
        from concurrent.futures import ProcessPoolExecutor

        with ProcessPoolExecutor(max_workers=min(args.jobs, len(jobs))) as pool:
            results = list(pool.map(_worker, jobs))
    else:
        tty = sys.stderr.isatty()
        for job in jobs:
            try:
                cfg = _load_config(job[1])
                results.append(replay_file(job[0], cfg, *job[2:6], progress=tty, dialect=job[6]))
            except Exception as exc:
                log.exception("replay of %s failed", job[0])
                results.append({"file": job[0], "error": f"{type(exc).__name__}: {exc}"})
    for r in results:
        r.pop("recorder", None)
    if args.json:
        print(json.dumps(_jsonable(results[0] if len(results) == 1 else results), indent=1))
    else:
        for r in results:
            print(f"{r['file']}: FAILED: {r['error']}" if "error" in r else format_summary(r))
    return 1 if any("error" in r for r in results) or missing else 0
