"""``mavekf demo``: the fake autopilot, the daemon, and how well it did.

Starts ``mavekf-sitl`` (the simulator) as a separate process sending over UDP
loopback, runs the real ``mavekf run`` daemon against it in this process, shows
a one-line live view (our estimate beside the simulator's truth), and ends with
the RMS errors against the truth. The simulator flies its default mission
(climb, cruise legs, loiter, descent) compressed into ``--duration`` seconds of
flight, ``--speedup`` times faster than real time.

The comparison is :mod:`mavekf.evaluation`'s, the same as ``mavekf replay``
and the benchmarks: at each truth sample (50 Hz, on the autopilot clock) our
estimate is interpolated to its time; the first ``--warmup`` seconds of the
flight (initial alignment) are left out.
"""

from __future__ import annotations

import math
import subprocess
import sys
import time

from mavekf.estimation import CLI_CHOICES, estimator_kind
from mavekf.pipeline import ATTITUDE, Sink
from mavekf.sitl_process import free_udp_port, sitl_command


def add_arguments(parser) -> None:
    parser.add_argument("--duration", type=float, default=120.0, metavar="S", help="seconds of simulated flight (default 120)")
    parser.add_argument("--speedup", type=float, default=10.0, metavar="N", help="times faster than real time (default 10)")
    parser.add_argument("--seed", type=int, default=1, help="simulator random seed (default 1)")
    parser.add_argument("--warmup", type=float, default=20.0, metavar="S", help="leave the first S seconds out of the statistics (default 20)")
    parser.add_argument("--config", metavar="FILE", help="daemon TOML configuration")
    parser.add_argument("--estimator", choices=CLI_CHOICES, default=None,
                        help="cascade, ins or vgo (default: [estimator] kind of the config, ins)")
    parser.add_argument("--sitl-arg", action="append", default=[], metavar="ARG", help="extra argument for mavekf-sitl (repeatable), e.g. --sitl-arg=--fault=gps_outage@60+10")
    parser.add_argument("--out", metavar="URL", action="append", default=[], help="also publish our estimates here (e.g. udpout:127.0.0.1:14550 for a ground station)")
    parser.add_argument("--json", action="store_true", help="print the summary as JSON")
    parser.add_argument("-q", "--quiet", action="store_true", help="no live view")


QUANTITIES = ("roll_deg", "pitch_deg", "yaw_deg", "hpos_m", "alt_m", "wind_mps", "airspeed_mps")
"""The rows of the summary (definitions: :mod:`mavekf.evaluation`)."""


class LiveView(Sink):
    """One line, rewritten in place on a terminal (every 10 s of flight as
    plain lines otherwise): our latest estimate beside the latest truth. Only
    a display; the statistics are :mod:`mavekf.evaluation`'s."""

    def __init__(self, stream=sys.stdout):
        self.stream = stream
        self.tty = stream.isatty()
        self._next_wall = 0.0
        self._next_sim = 0.0
        self.truth = None  # (roll, pitch, yaw, alt)
        self.wind = [None, None]
        self.phase = None

    def on_reference(self, ref, log_time_s):
        if ref.source != "truth":
            return
        if ref.phase is not None:
            self.phase = ref.phase
        if ref.wind_north_mps is not None:
            self.wind[0] = ref.wind_north_mps
        if ref.wind_east_mps is not None:
            self.wind[1] = ref.wind_east_mps
        if ref.roll_rad is not None and ref.alt_m is not None:
            self.truth = (ref.roll_rad, ref.pitch_rad, ref.yaw_rad, ref.alt_m)

    def on_estimate(self, e, due, log_time_s, boot_time_s):
        if not due & ATTITUDE or self.truth is None:
            return
        if self.tty:
            now = time.monotonic()
            if now < self._next_wall:
                return
            self._next_wall = now + 0.2
        else:
            if e.time_s < self._next_sim:
                return
            self._next_sim = e.time_s + 10.0
        roll, pitch, yaw, alt = self.truth
        wn, we = self.wind
        w_true = f"{math.hypot(wn, we):4.1f}" if wn is not None and we is not None else "  ? "
        # (no wind yet: the INS starts its wind states once flying with a heading)
        w_est = f"{math.hypot(e.wind_north_mps, e.wind_east_mps):4.1f}" if math.isfinite(e.wind_north_mps) else "  - "
        line = (f"t {e.time_s:6.1f} s {self.phase or '':8s} "
                f"roll {math.degrees(e.roll_rad):+6.1f}/{math.degrees(roll):+6.1f}  "
                f"pitch {math.degrees(e.pitch_rad):+5.1f}/{math.degrees(pitch):+5.1f}  "
                f"yaw {math.degrees(e.yaw_rad) % 360:5.1f}/{math.degrees(yaw) % 360:5.1f}  "
                f"alt {e.alt_m:6.1f}/{alt:6.1f}  wind {w_est}/{w_true} m/s  (ours/truth)")
        if self.tty:
            self.stream.write("\r" + line + "\x1b[K")
        else:
            self.stream.write(line + "\n")
        self.stream.flush()

    def done(self) -> None:
        if self.tty:
            self.stream.write("\n")
            self.stream.flush()


def _rounded(stats: dict) -> dict:
    return {ph: {q: {k: (round(v, 3) if isinstance(v, float) else v) for k, v in st.items()} for q, st in qs.items()}
            for ph, qs in stats.items()}


def sitl_flight(port: int, duration: float, speedup: float, seed: int, extra=()) -> list:
    """The simulator flying to 127.0.0.1:``port``, as a separate process (it must never share code with us)."""
    return sitl_command("--out", f"udpout:127.0.0.1:{port}", "--duration", f"{duration:g}", "--speedup", f"{speedup:g}",
                        "--seed", str(seed), "-q", *extra)


def run_demo(duration=120.0, speedup=10.0, seed=1, warmup=20.0, config=None, sitl_args=(), outs=(), live=True):
    """Run the simulator and the daemon; returns (summary dict, daemon)."""
    from mavekf.config import load_config
    from mavekf.daemon import Daemon
    from mavekf.evaluation import Recorder, summarise

    cfg = config or load_config()
    cfg.logging.status_interval_s = 0
    port = free_udp_port()
    view = LiveView() if live else None
    daemon = None
    rec = Recorder(boot_of=lambda: daemon.decoder.boot if daemon is not None else 0)
    daemon = Daemon(cfg, f"udpin:127.0.0.1:{port}", list(outs), extra_sinks=[rec] + ([view] if view else []))
    proc = subprocess.Popen(sitl_flight(port, duration, speedup, seed, sitl_args), stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    wall_limit = duration / max(speedup, 0.1) + 30.0
    t0 = time.monotonic()
    try:
        daemon.run(wall_limit, until=lambda: proc.poll() is not None)
    finally:
        if proc.poll() is None:
            proc.terminate()
        try:
            _, err = proc.communicate(timeout=10)
        except subprocess.TimeoutExpired:
            proc.kill()
            _, err = proc.communicate()
        if view is not None:
            view.done()
    wall = time.monotonic() - t0
    d = daemon
    summary = {
        "estimator": cfg.estimator.kind,
        "flight_s": duration,
        "wall_s": round(wall, 1),
        "speedup": speedup,
        "messages": d.pipeline.n_messages,
        "samples": dict(d.pipeline.n_samples),
        "rejected": dict(d.decoder.rejected),
        "published": dict(d.encoder.sent),
        "estimates_compared": rec.n_estimates,
        "errors": _rounded(summarise(rec, "truth", warmup)),
        "sitl_returncode": proc.returncode,
        "sitl_stderr": err.decode("utf-8", "replace")[-2000:] if err else "",
    }
    return summary, daemon


def format_summary(s: dict) -> str:
    lines = [f"estimator {s['estimator']}: {s['flight_s']:.0f} s of simulated flight in {s['wall_s']:.1f} s wall ({s['speedup']:g}x); "
             f"{s['messages']} messages in, IMU samples {s['samples'].get('imu', 0)}, published "
             + ", ".join(f"{k} {v}" for k, v in sorted(s["published"].items()) if k in ("ATTITUDE", "WIND", "GLOBAL_POSITION_INT", "HEARTBEAT"))]
    rej = sum(s["rejected"].values())
    lines.append(f"rejected inputs: {rej}" + (" (" + ", ".join(f"{k} {v}" for k, v in sorted(s["rejected"].items())) + ")" if rej else ""))
    errs = s["errors"]
    if not errs:
        lines.append("no estimate could be compared with the truth (did the simulator run?)")
        return "\n".join(lines)
    lines.append("RMS error vs the simulator's truth (after warm-up):")
    phases = [p for p in ("climb", "cruise", "loiter", "descent") if p in errs] + ["all"]
    head = f"  {'':14s}" + "".join(f"{p:>9s}" for p in phases)
    lines.append(head)
    for q in QUANTITIES:
        row = f"  {q:14s}"
        for p in phases:
            v = errs.get(p, {}).get(q)
            row += f"{v['rms']:9.2f}" if v else f"{'-':>9s}"
        lines.append(row)
    return "\n".join(lines)


def main(args) -> int:
    import json
    import logging

    from mavekf.config import ConfigError, load_config
    from mavekf.daemon import setup_logging

    try:
        cfg = load_config(args.config)
    except ConfigError as exc:
        print(f"mavekf demo: {exc}", file=sys.stderr)
        return 2
    if args.estimator:
        cfg.estimator.kind = estimator_kind(args.estimator)
    setup_logging("WARNING")
    logging.getLogger("mavekf.pipeline").setLevel(logging.ERROR)  # the live view says it better
    if not args.json:
        print(f"mavekf demo: simulator -> UDP 127.0.0.1 -> mavekf run -> ATTITUDE/WIND out; "
              f"{args.duration:g} s of flight at {args.speedup:g}x", flush=True)
    summary, _ = run_demo(args.duration, args.speedup, args.seed, args.warmup, cfg, args.sitl_arg, args.out, live=not (args.quiet or args.json))
    if args.json:
        print(json.dumps(summary, indent=2))
    else:
        print(format_summary(summary))
    if not summary["errors"]:
        if summary["sitl_stderr"]:
            print(summary["sitl_stderr"], file=sys.stderr)
        return 1
    return 0
