"""``mavekf run`` on a serial line: a real pty pair (os.openpty) opened by pyserial,
with the device vanishing (both ends closed, the device node gone) and returning."""

from __future__ import annotations

import math
import os
import time

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from mavekf.config import load_config

from daemon_helpers import DaemonThread, ScriptedAutopilot, of


class PtyAutopilot:
    """The scripted autopilot on the master side of a pty; the daemon opens a
    stable path (a symlink, like /dev/serial/by-id/...) to the slave side."""

    def __init__(self, path):
        self.path = path
        self.ap = ScriptedAutopilot()
        self.parser = mavlink.MAVLink(None)
        self.parser.robust_parsing = True
        self.received = []
        self.fd = None
        self.plug()

    def plug(self):
        self.fd, self.slave = os.openpty()
        os.set_blocking(self.fd, False)
        if os.path.lexists(self.path):
            os.unlink(self.path)
        os.symlink(os.ttyname(self.slave), self.path)

    def unplug(self):
        os.unlink(self.path)
        os.close(self.fd)
        os.close(self.slave)
        self.fd = None

    def step(self):
        for data in self.ap.step():
            os.write(self.fd, data)
        self.drain()

    def drain(self):
        while True:
            try:
                data = os.read(self.fd, 65536)
            except (BlockingIOError, OSError):
                return
            if not data:
                return
            self.received.extend(m for m in (self.parser.parse_buffer(data) or []) if m.get_type() != "BAD_DATA")

    def pump(self, steps, rate_hz=300.0):
        t0 = time.monotonic()
        for i in range(steps):
            self.step()
            d = t0 + (i + 1) / rate_hz - time.monotonic()
            if d > 0:
                time.sleep(d)
        time.sleep(0.1)
        self.drain()


def test_serial_pty_with_device_vanishing_and_returning(tmp_path):
    path = str(tmp_path / "ttyFC")
    cfg = load_config()
    cfg.link.reconnect_delay_s = 0.2
    ap = PtyAutopilot(path)
    with DaemonThread(f"{path}:921600", config=cfg) as d:
        ap.pump(500)
        att = of(ap.received, "ATTITUDE")
        assert len(att) > 80 and abs(att[-1].roll) < 0.05  # the master link gets the light profile: ATTITUDE 10 Hz
        assert d.master.up and d.master.reconnects == 0
        # the device vanishes (USB pulled) while the autopilot flies on
        ap.unplug()
        for _ in range(100):
            ap.ap.step()  # 2 s of flight nobody hears
        time.sleep(0.8)
        assert not d.master.up
        n_before = d.decoder.accepted["imu"]
        # ... and comes back at the same path
        ap.plug()
        ap.received.clear()
        deadline = time.monotonic() + 5
        while not d.master.up and time.monotonic() < deadline:
            time.sleep(0.05)
        assert d.master.up and d.master.reconnects == 1
        ap.pump(400)
        assert d.decoder.accepted["imu"] >= n_before + 390
    att = of(ap.received, "ATTITUDE")
    assert len(att) > 60, len(att)
    assert att[-1].time_boot_ms > 15_000 and abs(math.degrees(att[-1].roll)) < 3
    assert of(ap.received, "HEARTBEAT")
