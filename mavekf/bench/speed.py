"""``mavekf bench speed``: cost per IMU sample, replay throughput against two floors, memory.

Figures (one run, same machine, same file):

``us_per_imu_sample``
    What the daemon pays the estimator per IMU sample: its updates (for the
    cascade stage-1 prediction and correction at every IMU sample plus the
    amortised magnetometer, pressure and GPS updates) *and* the ``Estimate``
    built whenever an output is due at the ``[output]`` default rates, both
    driven by the real :class:`~mavekf.pipeline.Pipeline` with no sink, on
    samples decoded beforehand from a simulated log (neither parsing nor
    decoding is counted). The log is cut into blocks of 1000 IMU samples
    (with the pressure and GPS samples between them); the median of the
    per-block µs/IMU sample is reported (robust to a scheduler hiccup).
    ``us_per_imu_updates_only`` is the same without the outputs.
``kinds``
    For each estimator kind (cascade, ins, vgo) side by side: both µs per IMU
    sample figures and its replay rate on the same file.
``jobs``
    ``mavekf replay --jobs 1`` and ``--jobs N`` (default 2) on a folder of
    copies of the first minutes of the log, wall time of each and the speed-up.
``replay_msgs_per_s``
    ``mavekf replay`` (the real code path: reader → decoder → pipeline →
    estimator → recorder for the error statistics) on a 20-minute simulated
    tlog, messages of the file per second of the replay loop.
``replay_no_estimator_msgs_per_s``
    The same replay with an estimator that does nothing (reader, decoder,
    pipeline, recorder): the best a replay with estimation could reach; with
    ``us_per_msg`` (µs of CPU per message of the file: the mavutil loop, the
    replay, the replay without estimator, their difference = the estimator's
    share, and the budget 1.5× the mavutil loop leaves).
``parse_floor_msgs_per_s``
    The same reader, configured as replay configures it (the decoder's message
    types decoded, the others framed and counted), doing nothing else.
``parse_floor_all_msgs_per_s``
    The same reader decoding every message (what a generic tool must do).
``mavutil_loop_msgs_per_s``
    ``mavutil.mavlink_connection(file).recv_match()`` until the end: the loop of
    mavlogdump and MAVExplorer.
``peak_rss_mb``
    Peak resident memory of a ``mavekf replay FILE --json`` child process
    (``wait4`` rusage), i.e. the whole command including its imports.
``load_average``
    The machine's 1-minute load average before and after (``os.getloadavg``):
    on a shared machine a figure means little without it.
"""

from __future__ import annotations

import json
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Optional


def add_arguments(parser) -> None:
    from mavekf.wiring import ESTIMATOR_KINDS

    parser.add_argument("--json", action="store_true", help="print one JSON object")
    parser.add_argument("--markdown", action="store_true", help="print a Markdown table (for docs/RESULTS.md)")
    parser.add_argument("--duration", type=float, default=1200.0, help="simulated flight for the throughput test, s (default 1200 = 20 min)")
    parser.add_argument("--tlog", metavar="FILE", help="use this tlog instead of simulating one")
    parser.add_argument("--estimator", choices=ESTIMATOR_KINDS, default=None,
                        help="the estimator of the headline figures (default: the configuration's default, ins)")
    parser.add_argument("--repeat", type=int, default=3, help="best of N interleaved runs of each measurement (default 3)")
    parser.add_argument("--kinds", default="cascade,ins,vgo",
                        help="estimator kinds measured side by side (comma-separated; default cascade,ins,vgo; '' for none)")
    parser.add_argument("--jobs", type=int, default=2, metavar="N",
                        help="also time `mavekf replay --jobs 1` against `--jobs N` on a folder of logs (0: skip; default 2)")


def decode_samples(tlog: Path) -> list:
    """The SI samples (no references) of a tlog, in order, via the real decoder."""
    from mavekf.decode.mavlink_to_si import MavlinkDecoder
    from mavekf.link.tlog_source import TlogSource
    from mavekf.samples import Reference

    dec = MavlinkDecoder()
    src = TlogSource(tlog, decode_types=dec.message_types, yield_raw=False)
    out = []
    for _, m in src:
        for s in dec.feed(m):
            if type(s) is not Reference:
                out.append(s)
        dec.pop_events()
    return out


class _Decoded:
    """The pipeline's decoder interface over samples decoded beforehand."""

    events = ()

    def feed(self, s):
        return (s,)


def us_per_imu(samples: list, kind: str = "ekf", block: int = 1000, outputs: bool = True) -> dict:
    """µs of CPU per IMU sample: the estimator's updates, plus (``outputs``) the
    ``Estimate`` built for every output due at the ``[output]`` default rates,
    through the real :class:`~mavekf.pipeline.Pipeline` (no sink)."""
    from mavekf.config import MavekfConfig
    from mavekf.pipeline import Pipeline
    from mavekf.samples import GpsFix, ImuSample, PressureSample
    from mavekf.wiring import make_estimator

    cfg = MavekfConfig()
    est = make_estimator(kind, cfg)
    if outputs:
        pipe = Pipeline(_Decoded(), est, (), cfg.output)
        ui = up = ug = pipe.process
    else:
        pipe = None
        ui, up, ug = est.update_imu, est.update_pressure, est.update_gps
    per = []
    n_imu = 0
    perf = clock
    t0 = perf()
    total0 = t0
    for s in samples:
        k = type(s)
        if k is ImuSample:
            ui(s)
            n_imu += 1
            if n_imu % block == 0:
                t1 = perf()
                per.append((t1 - t0) * 1e6 / block)
                t0 = t1
        elif k is PressureSample:
            up(s)
        elif k is GpsFix:
            ug(s)
    total = perf() - total0
    # the first block holds initialisation; keep it (median is robust) but report both
    return {"median": statistics.median(per) if per else None, "mean": total * 1e6 / max(1, n_imu),
            "blocks": len(per), "imu_samples": n_imu, "initialised": bool(getattr(est, "initialised", False)),
            "estimates": pipe.n_estimates if pipe is not None else 0,
            "errors": dict(pipe.errors) if pipe is not None else {}}


def jobs_scaling(tlog: Path, jobs: int = 2, files: int = 4, mb: float = 5.0) -> dict:
    """Wall time of ``mavekf replay F1 .. Fn --jobs 1`` and ``--jobs N`` (fresh
    processes) on ``files`` copies of the first ``mb`` MB of ``tlog`` (a cut
    tlog: its last record is counted as a truncated tail)."""
    import os
    import resource

    with tempfile.TemporaryDirectory(prefix="mavekf-jobs-") as d:
        with open(tlog, "rb") as f:
            head = f.read(int(mb * 1e6))
        paths = []
        for i in range(files):
            p = Path(d) / f"log{i}.tlog"
            p.write_bytes(head)
            paths.append(str(p))
        out = {"jobs": jobs, "files": files, "file_mb": round(len(head) / 1e6, 2), "cores": os.cpu_count()}
        for n in (1, jobs):
            c0 = resource.getrusage(resource.RUSAGE_CHILDREN)
            t0 = time.perf_counter()
            r = subprocess.run([sys.executable, "-m", "mavekf.cli", "replay", *paths, "--jobs", str(n), "--json"],
                               capture_output=True, text=True)
            wall = time.perf_counter() - t0
            c1 = resource.getrusage(resource.RUSAGE_CHILDREN)
            out[f"wall_s_jobs{n}"] = round(wall, 2)
            out[f"cpu_s_jobs{n}"] = round((c1.ru_utime - c0.ru_utime) + (c1.ru_stime - c0.ru_stime), 2)
            out[f"exit_code_jobs{n}"] = r.returncode
        out["speedup"] = round(out["wall_s_jobs1"] / out[f"wall_s_jobs{jobs}"], 2) if out[f"wall_s_jobs{jobs}"] > 0 else None
        return out


# Throughputs are messages per second of *CPU time* of this (single-threaded)
# process: on an idle machine that equals wall time, and on a shared one
# (other jobs on the two cores) it is not inflated by time spent waiting for a core.
clock = time.process_time


def parse_floor(tlog: Path, decode_types) -> tuple:
    from mavekf.link.tlog_source import TlogSource

    src = TlogSource(tlog, decode_types=decode_types, yield_raw=False)
    t0 = clock()
    for _ in src:
        pass
    dt = clock() - t0
    return src.stats.packets / dt, src.stats.packets


class NullEstimator:
    """The estimator interface doing nothing: what replay costs without estimation."""

    estimate = None
    initialised = False

    def update_imu(self, s) -> None:
        pass

    update_pressure = update_gps = update_imu

    def reset_all(self, reason) -> None:
        pass

    def pop_events(self) -> list:
        return []


def replay_without_estimator(tlog: Path) -> tuple:
    """Replay's code path with a :class:`NullEstimator`: the tlog reader, the
    decoder, the pipeline and the recorder of the error statistics, msg/s of
    CPU time. What a replay with an estimator could reach at best: an
    estimator's cost per message comes on top."""
    from mavekf.evaluation import Recorder
    from mavekf.wiring import build_pipeline, open_log, run_log

    log_in = open_log(tlog)
    recorder = Recorder(boot_of=lambda: log_in.decoder.boot)
    pipe = build_pipeline(log_in.decoder, log_in.config, NullEstimator(), [recorder])
    t0 = clock()
    run_log(pipe, log_in.source)
    dt = clock() - t0
    return log_in.source.stats.packets / dt, log_in.source.stats.packets


def mavutil_loop(tlog: Path) -> tuple:
    from pymavlink import mavutil

    t0 = clock()
    c = mavutil.mavlink_connection(str(tlog), dialect="ardupilotmega")
    n = 0
    recv = c.recv_match
    while recv() is not None:
        n += 1
    dt = clock() - t0
    c.close()
    return n / dt, n


_CHILD = """
import sys
from mavekf.cli import main
rc = main(["replay", sys.argv[1], "--json", "--estimator", sys.argv[2]])
sys.stdout.flush()
# VmHWM belongs to this process image only; ru_maxrss would include the
# parent's pages copied by fork() before exec (the benchmark's own memory).
with open("/proc/self/status") as f:
    hwm = [l for l in f if l.startswith("VmHWM")]
print(hwm[0].split()[1] if hwm else "", file=sys.stderr)
sys.exit(rc)
"""


def child_rss(tlog: Path, kind: str) -> tuple:
    """Peak RSS (MB) and wall time of ``mavekf replay FILE --json`` in a fresh process."""
    t0 = time.perf_counter()
    p = subprocess.run([sys.executable, "-c", _CHILD, str(tlog), kind], capture_output=True, text=True)
    wall = time.perf_counter() - t0
    try:
        summary = json.loads(p.stdout)
    except ValueError:
        summary = {}
    lines = p.stderr.strip().splitlines()
    try:
        rss_mb = int(lines[-1]) / 1024.0
    except (IndexError, ValueError):
        import resource

        rss_mb = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss / 1024.0
    return rss_mb, wall, summary, p.returncode


def breakdown(tlog: Path, kind: str = "ekf", limit: int = 100_000) -> dict:
    """Where the replay's time goes, per message of the file (first ``limit``
    messages, held in memory so that each stage is timed alone):
    reader, decoder, pipeline + recorder with a do-nothing estimator, the
    estimator's updates, and its ``estimate`` property (read by the pipeline
    whenever an output is due, 50 Hz by default)."""
    import itertools

    from mavekf.config import MavekfConfig
    from mavekf.decode.mavlink_to_si import MavlinkDecoder
    from mavekf.evaluation import Recorder
    from mavekf.link.tlog_source import TlogSource
    from mavekf.samples import GpsFix, ImuSample, PressureSample
    from mavekf.wiring import build_pipeline, make_estimator

    cfg = MavekfConfig()
    wanted = MavlinkDecoder().message_types
    perf = clock
    t0 = perf()
    src = TlogSource(tlog, decode_types=wanted, yield_raw=False)
    msgs = list(itertools.islice(src, limit))
    n = len(msgs)
    t_read = perf() - t0
    def decode_all(collect: bool) -> tuple:
        dec = MavlinkDecoder(cfg.input)
        out_samples = []
        t0 = perf()
        for _, m in msgs:
            out = dec.feed(m)
            if collect and out:
                out_samples.extend(out)
            if dec.events:
                dec.pop_events()
        return perf() - t0, out_samples

    t_dec = min(decode_all(False)[0], decode_all(False)[0])
    samples = decode_all(True)[1]

    def pipe_all() -> float:
        pipe = build_pipeline(MavlinkDecoder(cfg.input), cfg, NullEstimator(), [Recorder()])
        t0 = perf()
        for lt, m in msgs:
            pipe.process(m, lt)
        return perf() - t0

    t_pipe = min(pipe_all(), pipe_all())
    def feed(with_estimate: bool) -> tuple:
        e = make_estimator(kind, cfg)
        ui, up, ug = e.update_imu, e.update_pressure, e.update_gps
        n_i = n_c = 0
        t_e = 0.0
        wall = time.perf_counter  # per read: cheaper than the process clock's system call
        t0 = perf()
        for s in samples:
            k = type(s)
            if k is ImuSample:
                ui(s)
                n_i += 1
                # the Estimate is built when the pipeline asks for it (an output
                # due: every 2nd IMU sample at 50 Hz out of 100 Hz); a repeated
                # read is cached, so time it the way the pipeline uses it, each
                # read on its own (the difference of two whole runs was noise:
                # 0.00 µs in one run)
                if with_estimate and n_i & 1:
                    ta = wall()
                    _ = e.estimate
                    t_e += wall() - ta
                    n_c += 1
            elif k is PressureSample:
                up(s)
            elif k is GpsFix:
                ug(s)
        return perf() - t0, n_i, n_c, t_e

    t_est, n_imu, _, _ = min(feed(False), feed(False))  # best of two
    _, _, n_calls, t_e = min(feed(True), feed(True), key=lambda r: r[3])
    t_prop = t_e / max(1, n_calls)
    return {
        "messages": n,
        "imu_per_message": round(n_imu / n, 3) if n else None,
        "reader_us_per_msg": round(t_read * 1e6 / n, 2),
        "decoder_us_per_msg": round(t_dec * 1e6 / n, 2),
        "pipeline_null_estimator_us_per_msg": round(t_pipe * 1e6 / n, 2),
        "estimator_updates_us_per_msg": round(t_est * 1e6 / n, 2),
        "estimate_property_us_per_call": round(t_prop * 1e6, 2),
    }


US_PER_IMU_TARGET = {"cascade": 15.0, "vgo": 15.0, "ins": 60.0}
"""µs per IMU sample asked of each estimator (the full-state filter's
20-state covariance costs more: 60 µs keeps a 100 Hz IMU at 0.6 % of a core
here, a few per cent on a Raspberry Pi)."""


def run(duration: float = 1200.0, tlog=None, kind: Optional[str] = None, repeat: int = 3,
        kinds=("cascade", "ins", "vgo"), jobs: int = 2) -> dict:
    from mavekf.bench.accuracy import simulate
    from mavekf.decode.mavlink_to_si import MavlinkDecoder
    from mavekf.replay import replay_file

    tmp = None
    if tlog is None:
        tmp = tempfile.TemporaryDirectory(prefix="mavekf-speed-")
        tlog = Path(tmp.name) / "mission20.tlog"
        simulate(tlog, seed=1, duration=duration)
    tlog = Path(tlog)
    try:
        import os

        from mavekf.estimation import estimator_kind

        kind = estimator_kind(kind)
        kinds = list(dict.fromkeys([kind, *(estimator_kind(k) for k in kinds)]))
        res: dict = {"file": str(tlog), "file_mb": round(tlog.stat().st_size / 1e6, 2), "estimator": kind,
                     "load_average": {"before": round(os.getloadavg()[0], 2)}}
        samples = decode_samples(tlog)
        per_kind: dict = {}
        for k in kinds:
            r = us_per_imu(samples, k)
            u = us_per_imu(samples, k, outputs=False)
            per_kind[k] = {"us_per_imu_sample": round(r["median"], 2) if r["median"] else None,
                           "us_per_imu_sample_mean": round(r["mean"], 2),
                           "us_per_imu_updates_only": round(u["median"], 2) if u["median"] else None,
                           "estimates_per_imu_sample": round(r["estimates"] / max(1, r["imu_samples"]), 3),
                           "imu_samples": r["imu_samples"], "pipeline_errors": r["errors"]}
        res.update({f: per_kind[kind][f] for f in ("us_per_imu_sample", "us_per_imu_sample_mean",
                                                   "us_per_imu_updates_only", "imu_samples")})
        del samples
        wanted = MavlinkDecoder().message_types
        # interleaved, best of N each: the machine is shared, and a slow run
        # of one side must not decide a ratio
        floor = floor_all = mav_rate = rep = rep_null = 0.0
        for _ in range(repeat):
            floor = max(floor, parse_floor(tlog, wanted)[0])
            floor_all = max(floor_all, parse_floor(tlog, None)[0])
            r_m, n_mav = mavutil_loop(tlog)
            mav_rate = max(mav_rate, r_m)
            s = replay_file(tlog, estimator=kind)
            rep = max(rep, s["messages"] / s["replay_loop_cpu_s"])
            rep_null = max(rep_null, replay_without_estimator(tlog)[0])
        per_kind[kind]["replay_msgs_per_s"] = round(rep)
        for k in kinds[1:]:
            best = 0.0
            for _ in range(repeat):
                sk = replay_file(tlog, estimator=k)
                best = max(best, sk["messages"] / sk["replay_loop_cpu_s"])
            per_kind[k]["replay_msgs_per_s"] = round(best)
        for v in per_kind.values():
            v["replay_to_mavutil_ratio"] = round(v["replay_msgs_per_s"] / mav_rate, 3)
        res["kinds"] = per_kind
        res.update({
            "messages": s["messages"],
            "autopilot_time_s": s["autopilot_time_s"],
            "replay_msgs_per_s": round(rep),
            "replay_wall_s": s["wall_s"],
            "parse_floor_msgs_per_s": round(floor),
            "replay_to_floor_ratio": round(rep / floor, 3),
            "parse_floor_all_msgs_per_s": round(floor_all),
            "replay_to_floor_all_ratio": round(rep / floor_all, 3),
            "mavutil_loop_msgs_per_s": round(mav_rate),
            "mavutil_messages": n_mav,
            "replay_to_mavutil_ratio": round(rep / mav_rate, 3),
            "replay_no_estimator_msgs_per_s": round(rep_null),
            "replay_no_estimator_to_mavutil_ratio": round(rep_null / mav_rate, 3),
        })
        # µs per message of the file: the estimator's share is what replay
        # costs beyond the same replay with the null estimator
        us_rep, us_null, us_mav = 1e6 / rep, 1e6 / rep_null, 1e6 / mav_rate
        res["us_per_msg"] = {"mavutil_loop": round(us_mav, 2), "replay": round(us_rep, 2),
                             "replay_no_estimator": round(us_null, 2), "estimator": round(us_rep - us_null, 2),
                             "budget_at_1_5x_mavutil": round(us_mav / 1.5, 2)}
        res["breakdown"] = b = breakdown(tlog, kind)
        b["estimate_calls_per_msg"] = round(s["estimates"] / max(1, s["messages"]), 3)
        rss, wall, child, rc = child_rss(tlog, kind)
        res["peak_rss_mb"] = round(rss, 1)
        res["child_replay_wall_s"] = round(wall, 2)
        res["child_replay_msgs_per_s"] = child.get("replay_msgs_per_s")
        res["child_exit_code"] = rc
        if jobs and jobs > 1:
            res["jobs"] = jobs_scaling(tlog, jobs)
        res["load_average"]["after"] = round(os.getloadavg()[0], 2)
        res["targets"] = {"us_per_imu_sample": US_PER_IMU_TARGET.get(kind, 15.0), "replay_to_floor_ratio": 0.7,
                          "replay_to_mavutil_ratio": 1.5}
        return res
    finally:
        if tmp is not None:
            tmp.cleanup()


def format_result(r: dict) -> str:
    t = r["targets"]

    def mark(ok):
        return "ok" if ok else "MISS"

    us = r["us_per_imu_sample"]
    L = [f"mavekf bench speed ({r['estimator']}): {r['file_mb']} MB tlog, {r['messages']} messages, {r['autopilot_time_s']:.0f} s of flight",
         f"  {r['estimator']:16s} {us:8.2f} µs per IMU sample, updates + Estimate for the outputs at the default rates (median of 1000-sample blocks; mean {r['us_per_imu_sample_mean']:.2f}; updates only {r['us_per_imu_updates_only']:.2f})   target ≤ {t['us_per_imu_sample']:g}: {mark(us <= t['us_per_imu_sample'])}",
         f"  replay           {r['replay_msgs_per_s']:8.0f} msg/s (loop; whole command {r['replay_wall_s']:.1f} s)",
         f"  parse floor      {r['parse_floor_msgs_per_s']:8.0f} msg/s (same reader, decoder's types)   ratio {r['replay_to_floor_ratio']:.2f}   target ≥ {t['replay_to_floor_ratio']}: {mark(r['replay_to_floor_ratio'] >= t['replay_to_floor_ratio'])}",
         f"  parse floor all  {r['parse_floor_all_msgs_per_s']:8.0f} msg/s (same reader, every message decoded)   ratio {r['replay_to_floor_all_ratio']:.2f}",
         f"  mavutil loop     {r['mavutil_loop_msgs_per_s']:8.0f} msg/s (recv_match)   ratio {r['replay_to_mavutil_ratio']:.2f}   target ≥ {t['replay_to_mavutil_ratio']}: {mark(r['replay_to_mavutil_ratio'] >= t['replay_to_mavutil_ratio'])}",
         f"  peak RSS         {r['peak_rss_mb']:8.1f} MB (mavekf replay FILE --json, fresh process, VmHWM)"]
    if "replay_no_estimator_msgs_per_s" in r:
        u = r["us_per_msg"]
        L.append(f"  no estimator     {r['replay_no_estimator_msgs_per_s']:8.0f} msg/s (replay's reader, decoder, pipeline, recorder)   "
                 f"ratio to the mavutil loop {r['replay_no_estimator_to_mavutil_ratio']:.2f}")
        L.append(f"  µs per message   mavutil loop {u['mavutil_loop']:.2f} | replay {u['replay']:.2f} = {u['replay_no_estimator']:.2f} without "
                 f"the estimator + {u['estimator']:.2f} of {r['estimator']} | 1.5× the mavutil loop leaves {u['budget_at_1_5x_mavutil']:.2f} for all of it")
    for k, v in r.get("kinds", {}).items():
        L.append(f"  {k:8s} {v['us_per_imu_sample']:7.2f} µs per IMU sample ({v['us_per_imu_updates_only']:.2f} updates only)   "
                 f"replay {v['replay_msgs_per_s']:7.0f} msg/s = {v['replay_to_mavutil_ratio']:.2f}× the mavutil loop")
    j = r.get("jobs")
    if j:
        wall_n = j[f"wall_s_jobs{j['jobs']}"]
        L.append(f"  --jobs {j['jobs']}: {j['files']} logs of {j['file_mb']} MB in {wall_n:.1f} s wall "
                 f"against {j['wall_s_jobs1']:.1f} s with --jobs 1: {j['speedup']:.2f}× on {j['cores']} cores")
    la = r.get("load_average")
    if la:
        L.append(f"  load average {la['before']} before, {la.get('after')} after")
    b = r.get("breakdown")
    if b:
        L.append(f"  where the time goes (µs per message of the file, first {b['messages']} messages, {b['imu_per_message']} IMU samples per message):")
        L.append(f"    reader {b['reader_us_per_msg']:.2f} | decoder {b['decoder_us_per_msg']:.2f} | pipeline+recorder with a null estimator "
                 f"{b['pipeline_null_estimator_us_per_msg']:.2f} (incl. decoder) | estimator updates {b['estimator_updates_us_per_msg']:.2f} | "
                 f"building the Estimate {b['estimate_property_us_per_call']:.2f} µs per call × {b['estimate_calls_per_msg']} calls per message")
    return "\n".join(L)


def format_markdown(r: dict) -> str:
    t = r["targets"]
    b = r.get("breakdown", {})

    def v(ok):
        return "met" if ok else "**missed**"

    L = ["| figure | value | target |", "|---|---|---|",
         f"| µs per IMU sample, {r['estimator']}: updates + `Estimate` for the outputs at the default rates (median of 1000-sample blocks) | {r['us_per_imu_sample']:.2f} (mean {r['us_per_imu_sample_mean']:.2f}; updates only {r['us_per_imu_updates_only']:.2f}) | ≤ {t['us_per_imu_sample']:g}: {v(r['us_per_imu_sample'] <= t['us_per_imu_sample'])} |",
         f"| replay, msg/s (reader → decoder → pipeline → {r['estimator'].upper()} → recorder) | {r['replay_msgs_per_s']:.0f} | |",
         f"| parse floor, same reader as replay configures it, msg/s | {r['parse_floor_msgs_per_s']:.0f} | |",
         f"| replay / parse floor | {r['replay_to_floor_ratio']:.2f} | ≥ {t['replay_to_floor_ratio']}: {v(r['replay_to_floor_ratio'] >= t['replay_to_floor_ratio'])} |",
         f"| parse floor, same reader decoding every message, msg/s | {r['parse_floor_all_msgs_per_s']:.0f} | |",
         f"| `mavutil.mavlink_connection(file).recv_match()` loop, msg/s | {r['mavutil_loop_msgs_per_s']:.0f} | |",
         f"| replay / mavutil loop | {r['replay_to_mavutil_ratio']:.2f} | ≥ {t['replay_to_mavutil_ratio']}: {v(r['replay_to_mavutil_ratio'] >= t['replay_to_mavutil_ratio'])} |",
         f"| peak RSS of `mavekf replay FILE --json` (VmHWM), MB | {r['peak_rss_mb']:.1f} | |",
         *([f"| replay without an estimator (reader → decoder → pipeline → recorder), msg/s | {r['replay_no_estimator_msgs_per_s']:.0f} | |",
            f"| replay without an estimator / mavutil loop | {r['replay_no_estimator_to_mavutil_ratio']:.2f} | |",
            f"| µs per message: mavutil loop / replay / replay without estimator / {r['estimator']}'s share (1.5× leaves) | "
            f"{r['us_per_msg']['mavutil_loop']:.2f} / {r['us_per_msg']['replay']:.2f} / {r['us_per_msg']['replay_no_estimator']:.2f} / "
            f"{r['us_per_msg']['estimator']:.2f} ({r['us_per_msg']['budget_at_1_5x_mavutil']:.2f}) | |"]
           if "replay_no_estimator_msgs_per_s" in r else []),
         "",
         f"File: {r['file_mb']} MB, {r['messages']} messages, {r['autopilot_time_s']:.0f} s of flight, {r['imu_samples']} IMU samples."
         + (f" Load average {r['load_average']['before']} before, {r['load_average'].get('after')} after." if r.get("load_average") else ""),
         ]
    kinds = r.get("kinds")
    if kinds:
        L += ["", "| estimator | µs per IMU sample (updates + outputs) | updates only | replay msg/s | replay / mavutil loop |",
              "|---|---|---|---|---|"]
        L += [f"| {k} | {x['us_per_imu_sample']:.2f} | {x['us_per_imu_updates_only']:.2f} | {x['replay_msgs_per_s']:.0f} | {x['replay_to_mavutil_ratio']:.2f} |"
              for k, x in kinds.items()]
    j = r.get("jobs")
    if j:
        n = j["jobs"]
        wall_n, cpu_n = j[f"wall_s_jobs{n}"], j[f"cpu_s_jobs{n}"]
        L += ["", f"`mavekf replay` of {j['files']} logs ({j['file_mb']} MB each): --jobs 1 {j['wall_s_jobs1']:.1f} s, "
              f"--jobs {n} {wall_n:.1f} s wall: {j['speedup']:.2f}× on {j['cores']} cores "
              f"(CPU {j['cpu_s_jobs1']:.1f} s and {cpu_n:.1f} s)."]
    if b:
        L += ["", "Where a replay's time goes, µs per message of the file (each stage timed alone on the first "
              f"{b['messages']} messages; {b['imu_per_message']} IMU samples per message):", "",
              "| stage (owner) | µs per message |", "|---|---|",
              f"| reader: pymavlink `MAVLink.decode` + tlog framing (replay) | {b['reader_us_per_msg']:.2f} (includes holding the messages in a list) |",
              f"| `MavlinkDecoder.feed` (daemon) | {b['decoder_us_per_msg']:.2f} |",
              f"| decoder + `Pipeline.process` + recorder, null estimator (daemon, replay) | {b['pipeline_null_estimator_us_per_msg']:.2f} |",
              f"| estimator updates (estimator) | {b['estimator_updates_us_per_msg']:.2f} |",
              f"| building the `Estimate` when an output is due (estimator) | {b['estimate_property_us_per_call']:.2f} µs × {b['estimate_calls_per_msg']} per message |"]
    return "\n".join(L)


def main(args) -> int:
    try:
        kinds = [k for k in args.kinds.split(",") if k.strip()]
        r = run(args.duration, args.tlog, args.estimator, max(1, args.repeat), kinds, args.jobs)
    except (FileNotFoundError, RuntimeError) as exc:
        print(f"mavekf bench speed: {exc}", file=sys.stderr)
        return 1
    if args.json:
        print(json.dumps(r, indent=1))
    elif args.markdown:
        print(format_markdown(r))
    else:
        print(format_result(r))
    return 0
