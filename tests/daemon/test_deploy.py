"""The shipped example configuration and systemd unit are usable as they stand."""

from __future__ import annotations

import configparser
import shlex
from pathlib import Path

from mavekf.config import MavekfConfig, load_config
from mavekf.link.connections import parse_url

DEPLOY = Path(__file__).resolve().parents[2] / "deploy"


def test_example_config_loads_and_its_urls_parse():
    cfg = load_config(DEPLOY / "mavekf.toml")
    assert cfg != MavekfConfig()
    assert parse_url(cfg.link.master) == ("serial", "/dev/serial0", 921600)
    for u in cfg.link.outs:
        assert parse_url(u)[0] == "udpout"


def test_systemd_unit_runs_mavekf_with_the_example_config():
    unit = configparser.ConfigParser(strict=False, interpolation=None)
    unit.optionxform = str
    unit.read(DEPLOY / "mavekf.service")
    argv = shlex.split(unit["Service"]["ExecStart"])
    assert argv[0].endswith("/mavekf") and argv[1] == "run" and argv[argv.index("--config") + 1] == "/etc/mavekf/mavekf.toml"
    assert unit["Service"]["KillSignal"] == "SIGTERM" and "dialout" in unit["Service"]["SupplementaryGroups"]
    assert unit["Install"]["WantedBy"] == "multi-user.target"


def test_url_forms():
    assert parse_url("/dev/ttyACM0") == ("serial", "/dev/ttyACM0", 921600)
    assert parse_url("/dev/ttyUSB0,57600") == ("serial", "/dev/ttyUSB0", 57600)
    assert parse_url("udpin:0.0.0.0:14550") == ("udpin", "0.0.0.0:14550", None)
    assert parse_url("tcp:127.0.0.1:5760")[0] == "tcp"
    for bad in ("udp:1.2.3.4:5", "udpin:nope", "localhost:14550", "tcp:host:port"):
        try:
            parse_url(bad)
        except ValueError as exc:
            assert bad.split(":")[0] in str(exc)
        else:
            raise AssertionError(bad)


def test_cli_errors_are_clear():
    import socket
    import subprocess
    import sys

    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.bind(("127.0.0.1", 0))
    port = s.getsockname()[1]
    try:
        for url, words in ((f"udpin:127.0.0.1:{port}", "in use"), ("localhost:14550", "not a serial device"), ("udp:1.2.3.4:5", "udpin")):
            r = subprocess.run([sys.executable, "-m", "mavekf.cli", "run", "--master", url], capture_output=True, text=True, timeout=30)
            assert r.returncode == 2 and words in r.stderr, (url, r.stderr)
        r = subprocess.run([sys.executable, "-m", "mavekf.cli", "run"], capture_output=True, text=True, timeout=30)
        assert r.returncode == 2 and "--master" in r.stderr
    finally:
        s.close()
