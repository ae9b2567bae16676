"""``mavekf bench latency``: RAW_IMU in → ATTITUDE out, and the daemon's CPU.

Method (everything real, on UDP loopback):

1. ``mavekf-sitl`` writes a flight (default mission, paper sensor set) to a tlog,
   once with RAW_IMU at 100 Hz and once at 1 kHz.
2. ``mavekf run`` starts as a separate process (default configuration: ATTITUDE
   at 50 Hz) listening on ``udpin:127.0.0.1:P`` and publishing to our listener.
3. This process plays the fake autopilot: it sends every packet of the tlog at
   its recorded time (real time), noting ``perf_counter()`` just before each
   RAW_IMU leaves, and in the same single-threaded ``select`` loop receives our
   ATTITUDE packets, noting their arrival time. An ATTITUDE belongs to the
   RAW_IMU whose ``time_usec`` rounds to its ``time_boot_ms`` (the daemon
   stamps its output with the autopilot clock); the difference of the two
   ``perf_counter()`` readings is the latency, on one clock, including both
   kernel UDP hops, pymavlink parsing, decoding, the cascaded EKF update and
   packing.
4. CPU: the daemon process's CPU time over the measurement window (after a
   warm-up), from the kernel's scheduler account (``/proc/PID/task/*/schedstat``,
   ns; ``psutil``'s tick-counted user + system elsewhere); per IMU sample it is
   that time divided by the RAW_IMU packets sent in the window — everything
   the daemon does (the other messages, heartbeats, output on two links, the
   wake-ups) included.

5. Steady CPU (``cpu_us_per_imu_sample_steady``, :func:`measure_steady`): the
   same flight through the same daemon code in this process, one datagram
   per step without the waits of real time: the code's own cost.
6. Wake-ups: the daemon's wake-ups per IMU sample (its voluntary context
   switches in the window; its preemptions beside them, the involuntary ones),
   and the floor of one wake-up on this machine now
   (``wake_floor_us``, :func:`measure_wake_floor`): the CPU a Python process
   that does nothing but ``poll`` a UDP socket and read a datagram takes per
   datagram at the same rate. Live ≈ steady + wake-ups × (floor + cold caches).

CPU time is not immune to a loaded machine: a process woken ~280 times a
second onto a core another process keeps busy finds its caches cold, and its
CPU time per sample grows with the load average (which the report gives).

Targets (issues 4, 14): median latency < 1 ms; CPU < 5 % of one core at
100 Hz, ≤ 150 µs per IMU sample with and without the truth messages.
"""

from __future__ import annotations

import json
import os
import select
import socket
import statistics
import subprocess
import sys
import tempfile
import time

from mavekf.estimation import CLI_CHOICES, estimator_kind
from mavekf.sitl_process import free_udp_port


def add_arguments(parser) -> None:
    parser.add_argument("--duration", type=float, default=20.0, metavar="S", help="measurement window at 100 Hz, s (default 20; 1 kHz uses half)")
    parser.add_argument("--warmup", type=float, default=5.0, metavar="S", help="seconds sent before measuring (default 5)")
    parser.add_argument("--rates", default="100,1000", help="RAW_IMU rates to measure, Hz (default 100,1000)")
    parser.add_argument("--estimator", choices=CLI_CHOICES, default=None, help="the daemon's estimator (default: the configuration's, ins)")
    parser.add_argument("--no-truth", action="store_true", help="the simulator without its truth messages (SIMSTATE, SIM_STATE, NAMED_VALUE_*): the stream a real ArduPilot sends")
    parser.add_argument("--json", action="store_true", help="print one JSON object")


def _sitl_tlog(path: str, imu_rate: float, duration: float, truth: bool = True) -> None:
    from mavekf.sitl_process import sitl_command

    subprocess.run(sitl_command("--tlog", path, "--duration", f"{duration:g}", "--imu-rate", f"{imu_rate:g}", "-q",
                                *([] if truth else ["--no-truth"])), check=True)


def _packets(path: str) -> list:
    """(time s from the first packet, bytes, RAW_IMU time_usec or None) from a tlog."""
    os.environ["MAVLINK20"] = "1"
    from pymavlink import mavutil

    conn = mavutil.mavlink_connection(path, dialect="ardupilotmega")
    out = []
    t0 = None
    while True:
        m = conn.recv_msg()
        if m is None:
            break
        if m.get_type() == "BAD_DATA":
            continue
        if t0 is None:
            t0 = m._timestamp
        out.append((m._timestamp - t0, bytes(m.get_msgbuf()), m.time_usec if m.get_type() == "RAW_IMU" else None))
    return out


_CONFIG = "[link]\nrequest_streams = false\n[logging]\nlevel = \"WARNING\"\nstatus_interval_s = 0.0\n"
"""The daemon's configuration here: the defaults (ATTITUDE at 50 Hz, two links'
profiles), no stream requests (the fake autopilot ignores them), no status line."""


def flight_packets(imu_rate: float, duration_s: float, truth: bool = True) -> list:
    """``(time s, bytes, RAW_IMU time_usec or None)`` of a simulator flight of ``duration_s``."""
    with tempfile.TemporaryDirectory() as tmp:
        tlog = os.path.join(tmp, f"imu{imu_rate:g}.tlog")
        _sitl_tlog(tlog, imu_rate, duration_s + 1.0, truth)
        return [p for p in _packets(tlog) if p[0] <= duration_s]


def measure(imu_rate: float, window_s: float, warmup_s: float, truth: bool = True, estimator=None, packets=None) -> dict:
    import psutil
    from pymavlink.dialects.v20 import ardupilotmega as mavlink

    total = warmup_s + window_s
    if packets is None:
        packets = flight_packets(imu_rate, total, truth)
    with tempfile.TemporaryDirectory() as tmp:
        cfg = os.path.join(tmp, "bench.toml")
        with open(cfg, "w") as f:
            f.write(_CONFIG)
        p_daemon, p_listen = free_udp_port(), free_udp_port()
        lsock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        lsock.bind(("127.0.0.1", p_listen))
        lsock.setblocking(False)
        daemon = subprocess.Popen([sys.executable, "-m", "mavekf.cli", "run", "--master", f"udpin:127.0.0.1:{p_daemon}",
                                   "--out", f"udpout:127.0.0.1:{p_listen}", "--config", cfg, "--duration", f"{total + 10:g}",
                                   "--estimator", estimator_kind(estimator)],
                                  stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
        try:
            proc = psutil.Process(daemon.pid)
            time.sleep(1.0)  # imports, sockets
            sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
            dest = ("127.0.0.1", p_daemon)
            parser = mavlink.MAVLink(None)
            parser.robust_parsing = True
            sent = {}
            latencies = []
            cpu0 = cpu1 = None
            wakes0 = wakes1 = 0
            preempted0 = preempted1 = 0
            imu_in_window = 0
            start = time.perf_counter()
            i = 0
            n = len(packets)
            while i < n:
                now = time.perf_counter()
                t_rel, data, t_us = packets[i]
                due = start + t_rel
                if now >= due:
                    if t_us is not None:
                        if cpu0 is None and t_rel >= warmup_s:
                            cpu0 = (_cpu_seconds(proc), time.perf_counter())
                            wakes0 = _wakes(daemon.pid)
                            preempted0 = _wakes(daemon.pid, "nonvoluntary")
                        if cpu0 is not None:
                            imu_in_window += 1
                        sent[int(t_us / 1000.0 + 0.5)] = time.perf_counter()
                    sock.sendto(data, dest)
                    i += 1
                    continue
                r, _, _ = select.select([lsock], [], [], due - now)
                if r:
                    _receive(lsock, parser, sent, latencies, cpu0 is not None)
            cpu1 = (_cpu_seconds(proc), time.perf_counter())
            wakes1 = _wakes(daemon.pid)
            preempted1 = _wakes(daemon.pid, "nonvoluntary")
            end = time.perf_counter() + 0.3
            while time.perf_counter() < end:
                r, _, _ = select.select([lsock], [], [], 0.05)
                if r:
                    _receive(lsock, parser, sent, latencies, True)
        finally:
            daemon.terminate()
            try:
                _, err = daemon.communicate(timeout=10)
            except subprocess.TimeoutExpired:
                daemon.kill()
                _, err = daemon.communicate()
            lsock.close()
    if not latencies or cpu0 is None:
        raise RuntimeError(f"no ATTITUDE came back from the daemon: {err.decode(errors='replace')[-1500:]}")
    cpu_s = cpu1[0] - cpu0[0]
    wall = cpu1[1] - cpu0[1]
    lat = sorted(latencies)
    return {
        "imu_rate_hz": imu_rate,
        "estimator": estimator_kind(estimator),
        "truth_messages": truth,
        "messages_per_s": round(len(packets) / total, 1),
        "window_s": round(wall, 2),
        "imu_samples": imu_in_window,
        "attitude_received": len(lat),
        "latency_median_ms": round(statistics.median(lat) * 1e3, 3),
        "latency_p99_ms": round(lat[min(len(lat) - 1, int(0.99 * len(lat)))] * 1e3, 3),
        "latency_max_ms": round(lat[-1] * 1e3, 3),
        "cpu_percent_of_one_core": round(100.0 * cpu_s / wall, 2),
        "cpu_us_per_imu_sample": round(1e6 * cpu_s / max(imu_in_window, 1), 1),
        "wakes_per_imu_sample": round((wakes1 - wakes0) / max(imu_in_window, 1), 2),
        "preempted_per_imu_sample": round((preempted1 - preempted0) / max(imu_in_window, 1), 2),
    }


def measure_steady(packets: list, warmup_s: float, estimator=None) -> dict:
    """The daemon's CPU per IMU sample without real time: the same
    :class:`~mavekf.daemon.Daemon` (configuration, estimator, a udpin master and
    a udpout link, real loopback sockets) in this process, sent one datagram of
    the flight at a time and stepped once per datagram (one wake-up each: every
    packet read, decoded, estimated, encoded and written as live), its timers
    run at the flight's 50 Hz; CPU is this thread's time inside the daemon's
    steps only (``time.thread_time``), over the packets after ``warmup_s``.

    Without the waits between packets, the caches stay warm and other
    processes seldom get in between: this is the code's own cost, much less
    sensitive to a loaded machine than the live figure, and a floor for it."""
    import gc

    from mavekf.config import load_config
    from mavekf.daemon import Daemon

    with tempfile.TemporaryDirectory() as tmp:
        path = os.path.join(tmp, "bench.toml")
        with open(path, "w") as f:
            f.write(_CONFIG)
        cfg = load_config(path)
    cfg.estimator.kind = estimator_kind(estimator, cfg.estimator)
    p_daemon, p_listen = free_udp_port(), free_udp_port()
    lsock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    lsock.bind(("127.0.0.1", p_listen))
    lsock.setblocking(False)
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    daemon = Daemon(cfg, f"udpin:127.0.0.1:{p_daemon}", [f"udpout:127.0.0.1:{p_listen}"])
    dest = ("127.0.0.1", p_daemon)
    cpu = 0.0
    n_imu = n_out = 0
    next_timers = 0.0
    tt = time.thread_time
    gc.collect()
    gc.freeze()  # as Daemon.run does
    daemon.started = time.monotonic()
    try:
        for t_rel, data, t_us in packets:
            sock.sendto(data, dest)
            c0 = tt()
            daemon.step(0.0)
            if t_rel >= next_timers:
                next_timers = t_rel + 0.02
                daemon._timers()
            c1 = tt()
            if t_rel >= warmup_s:
                cpu += c1 - c0
                n_imu += t_us is not None
            while True:
                try:
                    lsock.recv(65535)
                except BlockingIOError:
                    break
                n_out += 1
    finally:
        daemon.close()
        gc.unfreeze()
        lsock.close()
        sock.close()
    return {"cpu_us_per_imu_sample_steady": round(1e6 * cpu / max(n_imu, 1), 1), "steady_datagrams_out": n_out}


def _cpu_seconds(proc) -> float:
    """CPU time of ``proc`` (a ``psutil.Process``), all its threads, s.

    On Linux the scheduler's own account (``/proc/PID/task/*/schedstat``, ns
    of run time): ``psutil``'s user + system times are counted in clock ticks
    (10 ms), a step of ~10 % of the ~100 ms the daemon uses in a 20-s window,
    and sampled at the tick, which misattributes a process that runs for a
    fraction of a tick at a time. Elsewhere ``psutil``."""
    base = f"/proc/{proc.pid}/task"
    try:
        total = 0
        for tid in os.listdir(base):
            with open(f"{base}/{tid}/schedstat") as f:
                total += int(f.read().split()[0])
        return total * 1e-9
    except (OSError, ValueError, IndexError):
        c = proc.cpu_times()
        return c.user + c.system


def _wakes(pid: int, kind: str = "voluntary") -> int:
    """Voluntary context switches of all of ``pid``'s threads (each a sleep and a
    wake-up); with ``kind="nonvoluntary"`` the times they were preempted (another
    process, e.g. this one woken by our ATTITUDE, took the CPU in the middle of
    the daemon's work, which then resumes on caches that process used). 0 off Linux."""
    base = f"/proc/{pid}/task"
    total = 0
    try:
        for tid in os.listdir(base):
            with open(f"{base}/{tid}/status") as f:
                for line in f:
                    if line.startswith(f"{kind}_ctxt_switches:"):
                        total += int(line.split()[1])
    except (OSError, ValueError):
        return 0
    return total


# The floor of a wake-up: poll one UDP socket, read what came, nothing else; CPU by the scheduler's account
_IDLE_READER = """
import os, select, socket, sys
s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
s.bind(("127.0.0.1", 0))
s.setblocking(False)
print(s.getsockname()[1], flush=True)
p = select.poll()
p.register(s.fileno(), select.POLLIN)
n, want, t0 = 0, int(sys.argv[1]), None
def ns():
    with open("/proc/self/schedstat") as f:
        return int(f.read().split()[0])
while n < want:
    p.poll(2000)
    try:
        while True:
            s.recv(2048)
            n += 1
            if n == 50:
                t0 = ns()
    except BlockingIOError:
        pass
print((ns() - t0) / 1e3 / max(n - 50, 1), flush=True)
"""


def measure_wake_floor(rate_hz: float, window_s: float = 5.0) -> float:
    """CPU µs per datagram of a Python process that only waits for and reads a
    40-byte datagram sent ``rate_hz`` times a second (one wake-up each): what
    any Python daemon on this machine pays per wake-up, now. NaN off Linux."""
    if not os.path.exists("/proc/self/schedstat"):
        return float("nan")
    n = int(rate_hz * window_s) + 50
    child = subprocess.Popen([sys.executable, "-c", _IDLE_READER, str(n)], stdout=subprocess.PIPE, text=True)
    try:
        port = int(child.stdout.readline())
        sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        t = time.perf_counter()
        for _ in range(n + 5):
            t += 1.0 / rate_hz
            while (left := t - time.perf_counter()) > 0:
                time.sleep(left)
            sock.sendto(b"\0" * 40, ("127.0.0.1", port))
        sock.close()
        out, _ = child.communicate(timeout=10)
        return round(float(out.strip()), 1)
    except (ValueError, subprocess.TimeoutExpired):
        child.kill()
        child.communicate()
        return float("nan")


def _receive(lsock, parser, sent, latencies, record: bool) -> None:
    while True:
        try:
            data, _ = lsock.recvfrom(65535)
        except BlockingIOError:
            return
        t = time.perf_counter()
        for m in parser.parse_buffer(data) or []:
            if record and m.get_type() == "ATTITUDE" and m.get_srcComponent() == 191:
                t_send = sent.pop(m.time_boot_ms, None)
                if t_send is not None:
                    latencies.append(t - t_send)


def main(args) -> int:
    rates = [float(r) for r in args.rates.split(",") if r.strip()]
    results = []
    for r in rates:
        window = args.duration if r <= 200 else args.duration / 2
        if not args.json:
            print(f"measuring at {r:g} Hz RAW_IMU for {window:g} s (+{args.warmup:g} s warm-up)...", flush=True)
        packets = flight_packets(r, args.warmup + window, not args.no_truth)
        res = measure(r, window, args.warmup, not args.no_truth, args.estimator, packets)
        res.update(measure_steady(packets, args.warmup, args.estimator))
        res["wake_floor_us"] = measure_wake_floor(r)
        results.append(res)
    if args.json:
        print(json.dumps({"results": results, "cpu_count": os.cpu_count(), "load_average": os.getloadavg()}, indent=2))
        return 0
    print(f"input: the simulator's stream {'without' if args.no_truth else 'with'} its truth messages; estimator {estimator_kind(args.estimator)}; "
          f"load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores")
    print(f"{'IMU Hz':>7} {'msg/s':>7} {'median ms':>10} {'p99 ms':>8} {'max ms':>8} {'ATT n':>7} {'CPU %':>7} {'CPU µs/IMU':>11} {'steady µs/IMU':>14} {'wakes/IMU':>10} {'preempted/IMU':>14} {'wake floor µs':>14}")
    for x in results:
        print(f"{x['imu_rate_hz']:7g} {x['messages_per_s']:7.0f} {x['latency_median_ms']:10.3f} {x['latency_p99_ms']:8.3f} {x['latency_max_ms']:8.3f} "
              f"{x['attitude_received']:7d} {x['cpu_percent_of_one_core']:7.2f} {x['cpu_us_per_imu_sample']:11.1f} {x['cpu_us_per_imu_sample_steady']:14.1f} "
              f"{x['wakes_per_imu_sample']:10.2f} {x['preempted_per_imu_sample']:14.2f} {x['wake_floor_us']:14.1f}")
    print("steady: the same daemon stepped datagram by datagram, no real time (warm caches): the code's own cost")
    print("preempted: the daemon's involuntary context switches (another process took the CPU in the middle of its work)")
    print("wake floor: CPU per wake-up of a Python process that only polls a UDP socket and reads, at the same rate, now")
    print("targets: median < 1 ms; CPU < 5 % of one core and <= 150 µs per IMU sample at 100 Hz")
    return 0
