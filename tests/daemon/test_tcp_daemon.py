"""``mavekf run --master tcp:HOST:PORT`` against a scripted autopilot serving TCP
(as ArduPilot SITL does on 5760): the server going away and coming back."""

from __future__ import annotations

import socket
import time

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from mavekf.config import load_config

from daemon_helpers import DaemonThread, ScriptedAutopilot, of


def serve(server, ap, steps, rate_hz=300.0):
    server.settimeout(5)
    conn, _ = server.accept()
    conn.setblocking(False)
    parser = mavlink.MAVLink(None)
    got = []
    t0 = time.monotonic()
    for i in range(steps):
        for pkt in ap.step():
            conn.sendall(pkt)
        try:
            while True:
                data = conn.recv(65536)
                if not data:
                    break
                got.extend(parser.parse_buffer(data) or [])
        except BlockingIOError:
            pass
        d = t0 + (i + 1) / rate_hz - time.monotonic()
        if d > 0:
            time.sleep(d)
    return conn, got


def test_tcp_server_going_away_and_returning():
    cfg = load_config()
    cfg.link.reconnect_delay_s = 0.2
    server = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
    server.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
    server.bind(("127.0.0.1", 0))
    port = server.getsockname()[1]
    server.listen(1)
    ap = ScriptedAutopilot()
    with DaemonThread(f"tcp:127.0.0.1:{port}", config=cfg) as d:
        conn, got = serve(server, ap, 300)
        assert len(of(got, "ATTITUDE")) > 40  # the master link gets the light profile: ATTITUDE 10 Hz
        conn.close()
        server.close()  # the autopilot goes away entirely
        time.sleep(1.0)
        assert not d.master.up
        cpu0 = time.process_time()
        time.sleep(1.0)
        assert time.process_time() - cpu0 < 0.3  # no busy loop while it is gone
        server = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
        server.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        server.bind(("127.0.0.1", port))
        server.listen(1)
        conn, got = serve(server, ap, 300)
        assert d.master.up and d.master.reconnects == 1
        conn.close()
    server.close()
    assert len(of(got, "ATTITUDE")) > 40
