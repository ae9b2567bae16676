"""STATUSTEXT says what matters once: initialised, degraded, recovered; the rest
of an estimator's events stay in the log."""

from __future__ import annotations

import time
from types import SimpleNamespace

import pytest

from mavekf.publish.statustext import StatusTextPolicy

from daemon_helpers import DaemonThread, UdpAutopilot, free_udp_port, of, pump


def health(att=True, hdg=True, nav=True, mag=True, pitot=True):
    return SimpleNamespace(attitude_ok=att, heading_ok=hdg, navigation_ok=nav, gps_ok=nav, mag_used=mag, airspeed_measured=pitot)


class Clock:
    def __init__(self):
        self.t = 0.0

    def __call__(self):
        return self.t


@pytest.mark.no_wall_clock
def test_start_up_notices_become_one_initialised_line():
    clock = Clock()
    p = StatusTextPolicy(clock=clock)
    out = []
    for text in ("attitude aligned: roll 0.1 deg", "magnetometer in use for heading", "navigation origin 47.1, 8.5", "GPS fused"):
        out += p.on_event(text, 5)
        out += p.on_health(health(nav=False))
        clock.t += 0.5
    out += p.on_health(health())
    out += p.on_event("baro offset from GPS altitude: +0.3 m", 5)  # the tail of the start-up: still held
    assert out == [("mavekf initialised: attitude, heading (magnetometer), navigation (GPS), airspeed sensor", 5)]
    assert p.on_event("vehicle type 1", 6) == []  # informational: the log only


@pytest.mark.no_wall_clock
def test_degraded_and_recovered_once_each_and_no_flood():
    clock = Clock()
    p = StatusTextPolicy(clock=clock)
    p.on_health(health())
    clock.t = 10.0
    assert p.on_event("GPS lost: navigation dead-reckoning", 4) == [("GPS lost: navigation dead-reckoning", 4)]
    assert p.on_health(health(nav=False)) == []
    clock.t = 20.0
    assert p.on_health(health()) == [("mavekf recovered: attitude, heading (magnetometer), navigation (GPS), airspeed sensor", 5)]
    clock.t = 30.0
    assert p.on_event("magnetometer in use for heading", 5)  # a notice while settled is a recovery: sent
    # a GPS that flaps every second: the same warning and recovery at most once per 30 s
    sent = []
    for k in range(60):
        clock.t = 40.0 + k
        sent += p.on_event("GPS lost: navigation dead-reckoning", 4) + p.on_health(health(nav=k % 2 == 1))
    assert len(sent) == 4 and p.suppressed > 50
    # at most 5 lines per 10 s, whatever they say
    clock.t = 200.0
    burst = [line for k in range(20) for line in p.on_event(f"stage reset {k}", 4)]
    assert len(burst) == 5


@pytest.mark.no_wall_clock
def test_without_gps_one_line_says_so():
    clock = Clock()
    p = StatusTextPolicy(clock=clock)
    out = []
    for k in range(40):
        clock.t = float(k)
        out += p.on_health(health(nav=False, mag=True))
    assert out == [("mavekf running without navigation (no GPS fix yet): attitude, heading (magnetometer)", 5)]
    clock.t = 50.0
    assert p.on_health(health())[0][0].startswith("mavekf initialised")


def test_daemon_start_up_and_gps_outage_statustexts():
    port = free_udp_port()
    with DaemonThread(f"udpin:127.0.0.1:{port}"):
        ap = UdpAutopilot(port)
        pump(ap, 1000)  # 20 s: start-up
        start = [m.text for m in of(ap.received, "STATUSTEXT")]
        ap.received.clear()
        # 10 s without GPS_RAW_INT, then 15 s with it again
        for k in range(500):
            for pkt in ap.ap.step():
                if pkt[7:10] != bytes((24, 0, 0)):  # MAVLink 2 msgid 24 = GPS_RAW_INT
                    ap.send_raw(pkt)
            if k % 4 == 0:
                ap.drain()
            time.sleep(0.0025)
        pump(ap, 750)
    texts = [(m.severity, m.text) for m in of(ap.received, "STATUSTEXT") if m.text]
    # one line (two 50-character chunks) at start-up instead of sixteen
    assert "".join(start).startswith("mavekf initialised: attitude, heading (magnetometer), navigation (GPS)"), start
    assert len(start) <= 2
    warnings = [t for s, t in texts if s <= 4]
    assert any("GPS lost" in t for t in warnings), texts
    assert any("mavekf recovered" in t for s, t in texts if s == 5), texts
    assert len(texts) <= 6, texts
