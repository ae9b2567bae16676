"""Outputs and masters that fail must never stall the estimator, and must be
said in the log: a host name that does not resolve (a DNS timeout took the
IMU rate from 50 Hz to 11 Hz), writes that fail, a master that sends nothing.

The DNS server is the one thing replaced here (tests talk only to 127.0.0.1):
``socket.getaddrinfo`` / ``gethostbyname`` answer for ``*.invalid`` names
after 2 s, as a resolver that times out does. Everything else is real.
"""

from __future__ import annotations

import logging
import socket
import time

import pytest

from mavekf.config import load_config

from daemon_helpers import DaemonThread, UdpAutopilot, free_udp_port, of, pump

SLOW_DNS_S = 2.0


@pytest.fixture
def slow_dns(monkeypatch):
    """Names ending in .invalid take SLOW_DNS_S and then fail; late.test resolves
    to 127.0.0.1 after SLOW_DNS_S; anything else is the real resolver."""
    real_getaddrinfo, real_gethostbyname = socket.getaddrinfo, socket.gethostbyname
    calls = []

    def answer(host):
        calls.append(host)
        time.sleep(SLOW_DNS_S)
        if host == "late.test":
            return "127.0.0.1"
        raise socket.gaierror(socket.EAI_NONAME, "Name or service not known")

    def getaddrinfo(host, port, *a, **kw):
        if isinstance(host, str) and (host.endswith(".invalid") or host == "late.test"):
            return real_getaddrinfo(answer(host), port, *a, **kw)
        return real_getaddrinfo(host, port, *a, **kw)

    def gethostbyname(host):
        if host.endswith(".invalid") or host == "late.test":
            return answer(host)
        return real_gethostbyname(host)

    monkeypatch.setattr(socket, "getaddrinfo", getaddrinfo)
    monkeypatch.setattr(socket, "gethostbyname", gethostbyname)
    return calls


def test_unresolvable_out_host_never_slows_the_estimator(slow_dns, caplog):
    caplog.set_level(logging.INFO, logger="mavekf")  # other tests (bench) may have left it at ERROR
    port = free_udp_port()
    t0 = time.monotonic()
    with DaemonThread(f"udpin:127.0.0.1:{port}", ["udpout:gcs.invalid:14550"]) as d:
        assert time.monotonic() - t0 < 1.0  # start-up does not wait for the resolver either
        ap = UdpAutopilot(port)
        pump(ap, 1000, rate_hz=200.0)  # 20 s of flight in 5 s of wall time, resolver stuck all along
        assert d.decoder.accepted["imu"] == 1000  # every IMU sample processed, none late or lost
        est = d.pipeline.last_estimate
        assert est.health.attitude_ok and est.health.heading_ok and est.health.navigation_ok
        assert not est.health.resets
        assert not d.outs[0].up
    att = of(ap.received, "ATTITUDE")
    assert len(att) == pytest.approx(10 * 20, rel=0.1)  # the master's light profile, on time
    assert slow_dns and set(slow_dns) == {"gcs.invalid"}
    errors = [r for r in caplog.records if r.levelno >= logging.ERROR and "gcs.invalid" in r.getMessage()]
    assert len(errors) == 1 and "cannot resolve 'gcs.invalid'" in errors[0].getMessage(), [r.getMessage() for r in caplog.records]
    texts = [m.text for m in of(ap.received, "STATUSTEXT")]
    assert not [t for t in texts if "reset" in t or "lost" in t], texts


def test_out_host_that_resolves_late_comes_up(slow_dns):
    port, p_gcs = free_udp_port(), free_udp_port()
    gcs = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    gcs.bind(("127.0.0.1", p_gcs))
    gcs.settimeout(0.05)
    with DaemonThread(f"udpin:127.0.0.1:{port}", [f"udpout:late.test:{p_gcs}"]) as d:
        ap = UdpAutopilot(port)
        pump(ap, 600, rate_hz=200.0)  # 3 s: the name resolves after 2
        assert d.outs[0].up and d.decoder.accepted["imu"] == 600
    got = 0
    try:
        while True:
            gcs.recvfrom(65535)
            got += 1
    except socket.timeout:
        pass
    gcs.close()
    assert got > 20


def test_failing_writes_are_warned_about_once_not_per_packet(caplog):
    """Broadcast address without SO_BROADCAST: every sendto fails (EACCES)."""
    caplog.set_level(logging.INFO, logger="mavekf")  # other tests (bench) may have left it at ERROR
    port = free_udp_port()
    with DaemonThread(f"udpin:127.0.0.1:{port}", ["udpout:255.255.255.255:14550"]) as d:
        ap = UdpAutopilot(port)
        pump(ap, 500, rate_hz=250.0)
        assert d.decoder.accepted["imu"] == 500
        assert d.outs[0].write_failures > 100
    warnings = [r.getMessage() for r in caplog.records if r.levelno == logging.WARNING and "255.255.255.255" in r.getMessage()]
    assert len(warnings) == 1 and "writes failed" in warnings[0], warnings
    assert len(of(ap.received, "ATTITUDE")) > 80  # the master link unaffected


def test_silent_master_is_a_warning_and_its_return_is_said(caplog):
    caplog.set_level(logging.INFO, logger="mavekf")  # other tests (bench) may have left it at ERROR
    cfg = load_config()
    cfg.link.silence_warning_s = 1.0
    port = free_udp_port()
    with DaemonThread(f"udpin:127.0.0.1:{port}", config=cfg):
        time.sleep(1.6)
        warned = [r.getMessage() for r in caplog.records if r.levelno == logging.WARNING and "nothing received from master" in r.getMessage()]
        assert len(warned) == 1 and "is the autopilot or router sending to" in warned[0], warned
        ap = UdpAutopilot(port)
        pump(ap, 100)
    back = [r.getMessage() for r in caplog.records if "data again" in r.getMessage()]
    assert len(back) == 1
