"""``mavekf demo``: the fake autopilot, the daemon, and how well it did.

Starts ``mavekf-sitl`` (the simulator) as a separate process sending over UDP
loopback, runs the real ``mavekf run`` daemon against it in this process, shows
a one-line live view (our estimate beside the simulator's truth), and ends with
the RMS errors against the truth. The simulator flies its default mission
(climb, cruise legs, loiter, descent) compressed into ``--duration`` seconds of
flight, ``--speedup`` times faster than real time.

The comparison is honest about timing: our estimate at time t is compared with
the truth interpolated to t (truth comes at 50 Hz on the same autopilot clock),
and the first ``--warmup`` seconds (initial alignment) are left out.
"""

from __future__ import annotations

import math
import subprocess
import sys
import time
from collections import deque

from mavekf.constants import wrap_pi
from mavekf.pipeline import ATTITUDE, Sink
from mavekf.sitl_process import free_udp_port, sitl_command

EARTH_R = 6378137.0


def add_arguments(parser) -> None:
    parser.add_argument("--duration", type=float, default=120.0, metavar="S", help="seconds of simulated flight (default 120)")
    parser.add_argument("--speedup", type=float, default=10.0, metavar="N", help="times faster than real time (default 10)")
    parser.add_argument("--seed", type=int, default=1, help="simulator random seed (default 1)")
    parser.add_argument("--warmup", type=float, default=20.0, metavar="S", help="leave the first S seconds out of the statistics (default 20)")
    parser.add_argument("--config", metavar="FILE", help="daemon TOML configuration")
    parser.add_argument("--sitl-arg", action="append", default=[], metavar="ARG", help="extra argument for mavekf-sitl (repeatable), e.g. --sitl-arg=--fault=gps_outage@60+10")
    parser.add_argument("--out", metavar="URL", action="append", default=[], help="also publish our estimates here (e.g. udpout:127.0.0.1:14550 for a ground station)")
    parser.add_argument("--json", action="store_true", help="print the summary as JSON")
    parser.add_argument("-q", "--quiet", action="store_true", help="no live view")


class _Stat:
    __slots__ = ("n", "s", "ss", "mx")

    def __init__(self):
        self.n = 0
        self.s = 0.0
        self.ss = 0.0
        self.mx = 0.0

    def add(self, e: float) -> None:
        self.n += 1
        self.s += e
        self.ss += e * e
        if abs(e) > self.mx:
            self.mx = abs(e)

    def rms(self) -> float:
        return math.sqrt(self.ss / self.n) if self.n else math.nan

    def mean(self) -> float:
        return self.s / self.n if self.n else math.nan


QUANTITIES = ("roll_deg", "pitch_deg", "yaw_deg", "hpos_m", "alt_m", "wind_mps", "airspeed_mps")


class TruthComparison(Sink):
    """Our estimates against the simulator's truth (a pipeline sink)."""

    def __init__(self, warmup_s: float = 20.0, live=None):
        self.warmup_s = warmup_s
        self.live = live
        self.pending = deque()
        self.prev = None  # (t, roll, pitch, yaw, lat, lon, alt)
        self.wind = [None, None]
        self.airspeed = None
        self.phase = None
        self.t0 = None
        self.last = None
        self.stats = {}
        self.estimates = 0

    def _stat(self, phase: str, q: str) -> _Stat:
        d = self.stats.setdefault(phase, {})
        if q not in d:
            d[q] = _Stat()
        return d[q]

    def on_estimate(self, est, due, log_time_s, boot_time_s):
        if not due & ATTITUDE:
            return
        self.estimates += 1
        if self.t0 is None:
            self.t0 = est.time_s
        self.pending.append(est)
        if len(self.pending) > 500:
            self.pending.popleft()
        if self.live is not None:
            self.live(self, est)

    def on_reference(self, ref, log_time_s):
        if ref.source != "truth":
            return
        if ref.phase is not None:
            self.phase = ref.phase
        if ref.wind_north_mps is not None:
            self.wind[0] = ref.wind_north_mps
        if ref.wind_east_mps is not None:
            self.wind[1] = ref.wind_east_mps
        if ref.airspeed_mps is not None:
            self.airspeed = ref.airspeed_mps
        if ref.roll_rad is None or ref.alt_m is None:
            return  # SIM_STATE (full state) is the interpolation anchor
        cur = (ref.time_s, ref.roll_rad, ref.pitch_rad, ref.yaw_rad, ref.lat_deg, ref.lon_deg, ref.alt_m)
        prev = self.prev
        self.prev = cur
        if prev is None or cur[0] <= prev[0]:
            self.pending.clear()
            return
        while self.pending and self.pending[0].time_s <= cur[0]:
            est = self.pending.popleft()
            if est.time_s >= prev[0]:
                self._compare(est, prev, cur)

    def _compare(self, est, a, b) -> None:
        f = (est.time_s - a[0]) / (b[0] - a[0])
        roll = a[1] + f * (b[1] - a[1])
        pitch = a[2] + f * (b[2] - a[2])
        yaw = a[3] + f * wrap_pi(b[3] - a[3])
        lat = a[4] + f * (b[4] - a[4])
        lon = a[5] + f * (b[5] - a[5])
        alt = a[6] + f * (b[6] - a[6])
        self.last = (est, roll, pitch, yaw, lat, lon, alt)
        if est.time_s - self.t0 < self.warmup_s:
            return
        phase = self.phase or "flight"
        errs = {
            "roll_deg": math.degrees(wrap_pi(est.roll_rad - roll)),
            "pitch_deg": math.degrees(wrap_pi(est.pitch_rad - pitch)),
        }
        if est.health.heading_ok:
            errs["yaw_deg"] = math.degrees(wrap_pi(est.yaw_rad - yaw))
        if math.isfinite(est.lat_deg) and math.isfinite(est.lon_deg):
            dn = math.radians(est.lat_deg - lat) * EARTH_R
            de = math.radians(est.lon_deg - lon) * EARTH_R * math.cos(math.radians(lat))
            errs["hpos_m"] = math.hypot(dn, de)
        if math.isfinite(est.alt_m):
            errs["alt_m"] = est.alt_m - alt
        wn, we = self.wind
        if wn is not None and we is not None and math.isfinite(est.wind_north_mps):
            errs["wind_mps"] = math.hypot(est.wind_north_mps - wn, est.wind_east_mps - we)
        if self.airspeed is not None and math.isfinite(est.airspeed_mps):
            errs["airspeed_mps"] = est.airspeed_mps - self.airspeed
        for q, e in errs.items():
            self._stat(phase, q).add(e)
            self._stat("all", q).add(e)

    def summary(self) -> dict:
        out = {}
        for phase, d in self.stats.items():
            out[phase] = {q: {"rms": round(s.rms(), 3), "mean": round(s.mean(), 3), "max": round(s.mx, 3), "n": s.n} for q, s in d.items()}
        return out


class LiveView:
    """One line, rewritten in place on a terminal (every 2 s of flight as plain lines otherwise)."""

    def __init__(self, stream=sys.stdout):
        self.stream = stream
        self.tty = stream.isatty()
        self._next_wall = 0.0
        self._next_sim = 0.0

    def __call__(self, cmp: TruthComparison, est) -> None:
        if self.tty:
            now = time.monotonic()
            if now < self._next_wall:
                return
            self._next_wall = now + 0.2
        else:
            if est.time_s < self._next_sim:
                return
            self._next_sim = est.time_s + 10.0
        last = cmp.last
        if last is None:
            return
        e, roll, pitch, yaw, lat, lon, alt = last
        wn, we = cmp.wind
        w_true = f"{math.hypot(wn, we):4.1f}" if wn is not None and we is not None else "  ? "
        w_est = math.hypot(e.wind_north_mps, e.wind_east_mps) if math.isfinite(e.wind_north_mps) else math.nan
        line = (f"t {e.time_s:6.1f} s {cmp.phase or '':8s} "
                f"roll {math.degrees(e.roll_rad):+6.1f}/{math.degrees(roll):+6.1f}  "
                f"pitch {math.degrees(e.pitch_rad):+5.1f}/{math.degrees(pitch):+5.1f}  "
                f"yaw {math.degrees(e.yaw_rad) % 360:5.1f}/{math.degrees(yaw) % 360:5.1f}  "
                f"alt {e.alt_m:6.1f}/{alt:6.1f}  wind {w_est:4.1f}/{w_true} m/s  (ours/truth)")
        if self.tty:
            self.stream.write("\r" + line + "\x1b[K")
        else:
            self.stream.write(line + "\n")
        self.stream.flush()

    def done(self) -> None:
        if self.tty:
            self.stream.write("\n")
            self.stream.flush()


def sitl_flight(port: int, duration: float, speedup: float, seed: int, extra=()) -> list:
    """The simulator flying to 127.0.0.1:``port``, as a separate process (it must never share code with us)."""
    return sitl_command("--out", f"udpout:127.0.0.1:{port}", "--duration", f"{duration:g}", "--speedup", f"{speedup:g}",
                        "--seed", str(seed), "-q", *extra)


def run_demo(duration=120.0, speedup=10.0, seed=1, warmup=20.0, config=None, sitl_args=(), outs=(), live=True):
    """Run the simulator and the daemon; returns (summary dict, daemon)."""
    from mavekf.config import load_config
    from mavekf.daemon import Daemon

    cfg = config or load_config()
    cfg.logging.status_interval_s = 0
    port = free_udp_port()
    view = LiveView() if live else None
    cmp = TruthComparison(warmup, view)
    daemon = Daemon(cfg, f"udpin:127.0.0.1:{port}", list(outs), extra_sinks=[cmp])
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
        "flight_s": duration,
        "wall_s": round(wall, 1),
        "speedup": speedup,
        "messages": d.pipeline.n_messages,
        "samples": dict(d.pipeline.n_samples),
        "rejected": dict(d.decoder.rejected),
        "published": dict(d.encoder.sent),
        "estimates_compared": cmp.estimates,
        "errors": cmp.summary(),
        "sitl_returncode": proc.returncode,
        "sitl_stderr": err.decode("utf-8", "replace")[-2000:] if err else "",
    }
    return summary, daemon


def format_summary(s: dict) -> str:
    lines = [f"{s['flight_s']:.0f} s of simulated flight in {s['wall_s']:.1f} s wall ({s['speedup']:g}x); "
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
