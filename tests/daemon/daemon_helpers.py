"""A minimal scripted autopilot for daemon tests that do not need the simulator:
straight and level flight north at 15 m/s in still air, as ArduPilot would send it
(RAW_IMU mG/mrad/s/mgauss, SCALED_PRESSURE hPa, GPS_RAW_INT at 5 Hz, ATTITUDE),
packed by pymavlink into real MAVLink 2 bytes. Physics is deliberately simple and
self-consistent, so an estimator fed this must settle on roll = pitch = yaw = 0,
course north and no wind."""

from __future__ import annotations

import math
import random
import socket
import time

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from mavekf.sitl_process import free_udp_port  # noqa: F401  (the daemon tests import it from here)

LAT0, LON0, ALT0 = 47.3977420, 8.5455940, 500.0
SPEED = 15.0
RHO = 1.225
DECLINATION = math.radians(3.66)  # WMM at LAT0/LON0, the estimator's default source
# flying true north: the field points DECLINATION east of the nose (body y = right = east)
FIELD_BODY_MGAUSS = (210.0 * math.cos(DECLINATION), 210.0 * math.sin(DECLINATION), 430.0)


class ScriptedAutopilot:
    def __init__(self, sysid=1, compid=1, imu_hz=50, seed=1, boot_offset_s=0.0):
        self.mav = mavlink.MAVLink(None, srcSystem=sysid, srcComponent=compid)
        self.imu_hz = imu_hz
        self.rng = random.Random(seed)
        self.k = 0
        self.boot_offset_s = boot_offset_s
        self.attitude_roll = 0.0
        """Roll the autopilot's own ATTITUDE reports (its estimator's opinion), rad."""

    def reboot(self, boot_offset_s=1.0):
        self.k = 0
        self.boot_offset_s = boot_offset_s

    def time_s(self):
        return self.boot_offset_s + self.k / self.imu_hz

    def step(self) -> list:
        """Messages of one IMU period (packed bytes)."""
        t = self.time_s()
        r = self.rng
        ms = int(t * 1000)
        out = []
        if self.k % self.imu_hz == 0:
            out.append(mavlink.MAVLink_heartbeat_message(1, 3, 0, 0, 4, 3))
        out.append(mavlink.MAVLink_raw_imu_message(int(t * 1e6), int(r.gauss(0, 5)), int(r.gauss(0, 5)), int(-1000 + r.gauss(0, 5)),
                                                   int(r.gauss(0, 2)), int(r.gauss(0, 2)), int(r.gauss(0, 2)),
                                                   int(FIELD_BODY_MGAUSS[0] + r.gauss(0, 3)), int(FIELD_BODY_MGAUSS[1] + r.gauss(0, 3)), int(FIELD_BODY_MGAUSS[2] + r.gauss(0, 3)), 0, 4000))
        if self.k % max(1, self.imu_hz // 10) == 0:
            alt = ALT0
            p = 101325.0 * (1 - 2.25577e-5 * alt) ** 5.25588
            q = 0.5 * RHO * SPEED * SPEED
            out.append(mavlink.MAVLink_scaled_pressure_message(ms, (p + r.gauss(0, 2)) / 100.0, (q + r.gauss(0, 2)) / 100.0, 2000, 2000))
        if self.k % max(1, self.imu_hz // 5) == 0:
            north = SPEED * t
            lat = LAT0 + math.degrees(north / 6378137.0)
            out.append(mavlink.MAVLink_gps_raw_int_message(int(t * 1e6), 3, int(lat * 1e7), int(LON0 * 1e7), int(ALT0 * 1000), 80, 120,
                                                           int(SPEED * 100), 0, 14, 0, 1200, 1800, 200, 0, 0))
            out.append(mavlink.MAVLink_attitude_message(ms, self.attitude_roll, 0.0, 0.0, 0.0, 0.0, 0.0))
        self.k += 1
        return [m.pack(self.mav) for m in out]


class UdpAutopilot:
    """Sends a ScriptedAutopilot's bytes to the daemon's udpin port and reads what comes back."""

    def __init__(self, port, **kw):
        self.ap = ScriptedAutopilot(**kw)
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.setblocking(False)
        self.addr = ("127.0.0.1", port)
        self.parser = mavlink.MAVLink(None)
        self.parser.robust_parsing = True
        self.received = []

    def send_raw(self, data: bytes):
        self.sock.sendto(data, self.addr)

    def step(self, extra=()):
        for data in self.ap.step():
            self.send_raw(data)
        for data in extra:
            self.send_raw(data)
        self.drain()

    def drain(self):
        while True:
            try:
                data, _ = self.sock.recvfrom(65535)
            except BlockingIOError:
                return
            for m in self.parser.parse_buffer(data) or []:
                self.received.append(m)

    def close(self):
        self.sock.close()




class DaemonThread:
    """``mavekf run`` (the real Daemon class) in a background thread of the test."""

    def __init__(self, master, outs=(), config=None, **kw):
        import threading

        from mavekf.config import load_config
        from mavekf.daemon import Daemon

        cfg = config or load_config()
        cfg.logging.status_interval_s = 0
        self.daemon = Daemon(cfg, master, outs, **kw)
        self.thread = threading.Thread(target=self.daemon.run, args=(120.0,), daemon=True)

    def __enter__(self):
        self.thread.start()
        return self.daemon

    def __exit__(self, *exc):
        self.daemon.request_stop()
        self.thread.join(10)
        assert not self.thread.is_alive()


def pump(ap, steps, rate_hz=400.0, extra=None):
    """Run the scripted autopilot for ``steps`` IMU periods at ``rate_hz`` steps per
    wall second (faster than real time: the daemon runs on message time)."""
    t0 = time.monotonic()
    for i in range(steps):
        ap.step(extra(i) if extra else ())
        delay = t0 + (i + 1) / rate_hz - time.monotonic()
        if delay > 0:
            time.sleep(delay)
    time.sleep(0.1)
    ap.drain()


def settle(daemon, imu_expected, timeout_s=5.0):
    """Wait until the daemon thread has decoded ``imu_expected`` RAW_IMU (or the
    deadline passes) and return the count: on a loaded machine the datagrams may
    still sit in its socket buffer when ``pump`` returns, which is neither loss
    nor an error of the daemon's."""
    deadline = time.monotonic() + timeout_s
    while daemon.decoder.accepted["imu"] < imu_expected and time.monotonic() < deadline:
        time.sleep(0.02)
    return daemon.decoder.accepted["imu"]


def of(msgs, name, compid=191):
    return [m for m in msgs if m.get_type() == name and m.get_srcComponent() == compid]


def stop_process(proc, timeout=10.0):
    """Terminate a child process (killed if it will not go) and return its (stdout, stderr)."""
    import subprocess

    if proc.poll() is None:
        proc.terminate()
    try:
        return proc.communicate(timeout=timeout)
    except subprocess.TimeoutExpired:
        proc.kill()
        return proc.communicate()


def fly_against_sitl(cfg, sink, sitl_args=(), duration_s=40.0, speedup=10.0, seed=3):
    """``mavekf run`` (a :class:`~mavekf.daemon.Daemon` with ``sink`` added)
    against a ``mavekf-sitl`` process on UDP loopback for ``duration_s`` of
    simulated flight; returns the daemon once the simulator has finished."""
    import subprocess

    from mavekf.daemon import Daemon
    from mavekf.sitl_process import sitl_command

    port = free_udp_port()
    cfg.logging.status_interval_s = 0
    daemon = Daemon(cfg, f"udpin:127.0.0.1:{port}", extra_sinks=[sink])
    proc = subprocess.Popen(sitl_command("--out", f"udpout:127.0.0.1:{port}", "--duration", f"{duration_s:g}",
                                         "--speedup", f"{speedup:g}", "--seed", str(seed), "-q", *sitl_args),
                            stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    try:
        daemon.run(duration_s / speedup + 30.0, until=lambda: proc.poll() is not None)
    finally:
        stop_process(proc)
    return daemon
