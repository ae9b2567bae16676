"""Parameters answered (read-only): PARAM_REQUEST_LIST / PARAM_REQUEST_READ /
PARAM_SET addressed to us, by a pymavlink client and by MAVProxy's ``param``
module as a real client (it fetches every parameter of its target component
and saves them to ``mav_1_191.parm``)."""

from __future__ import annotations

import math
import os
import shutil
import socket
import subprocess
import sys
import time

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from mavekf.config import load_config
from mavekf.publish.params import PARAMETERS

from daemon_helpers import DaemonThread, UdpAutopilot, free_udp_port, of, pump, stop_process


class Gcs:
    """A ground station on the daemon's --out port (255/190)."""

    def __init__(self, port):
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", port))
        self.sock.settimeout(0.05)
        self.mav = mavlink.MAVLink(None, srcSystem=255, srcComponent=190)
        self.parser = mavlink.MAVLink(None)
        self.parser.robust_parsing = True
        self.got = []
        self.peer = None

    def drain(self):
        while True:
            try:
                data, self.peer = self.sock.recvfrom(65535)
            except socket.timeout:
                return
            self.got.extend(self.parser.parse_buffer(data) or [])

    def send(self, msg):
        self.sock.sendto(msg.pack(self.mav), self.peer)

    def values(self):
        return [m for m in of(self.got, "PARAM_VALUE")]


def test_parameters_list_read_and_read_only_set():
    cfg = load_config()
    cfg.output.attitude_rate_hz = 40.0
    port, p_gcs = free_udp_port(), free_udp_port()
    gcs = Gcs(p_gcs)
    with DaemonThread(f"udpin:127.0.0.1:{port}", [f"udpout:127.0.0.1:{p_gcs}"], config=cfg) as d:
        ap = UdpAutopilot(port)
        pump(ap, 100)
        gcs.drain()
        assert gcs.peer is not None
        gcs.send(mavlink.MAVLink_param_request_list_message(1, 191))
        pump(ap, 20)
        gcs.drain()
        listed = gcs.values()
        gcs.got.clear()
        gcs.send(mavlink.MAVLink_param_request_read_message(1, 191, b"MEKF_AP_PROFILE", -1))
        gcs.send(mavlink.MAVLink_param_request_read_message(1, 0, b"", 0))  # by index, to every component
        gcs.send(mavlink.MAVLink_param_request_read_message(1, 191, b"ARSPD_RATIO", -1))  # the autopilot's: not ours
        gcs.send(mavlink.MAVLink_param_request_list_message(1, 1))  # for the autopilot only
        gcs.send(mavlink.MAVLink_param_set_message(1, 191, b"MEKF_ATT_HZ", 10.0, 9))
        pump(ap, 20)
        gcs.drain()
        assert d.cfg.output.attitude_rate_hz == 40.0  # read-only
    n = len(PARAMETERS)
    assert len(listed) == n and sorted(v.param_index for v in listed) == list(range(n))
    assert all(v.param_count == n and v.param_type == 9 and v.get_srcComponent() == 191 for v in listed)
    by = {v.param_id: v.param_value for v in listed}
    assert by["MEKF_ATT_HZ"] == 40.0 and by["MEKF_AP_PROFILE"] == 1.0 and by["MEKF_OUT_PROFILE"] == 2.0
    assert by["MEKF_ESTIMATOR"] == 2.0 and by["MEKF_AP_ATT_HZ"] == 10.0 and by["MEKF_IMU_HZ"] == 100.0  # 2: the INS, the default
    assert by["MEKF_ACC_NOISE"] == pytest.approx(cfg.estimator.attitude.accel_noise_mps2)
    assert all(math.isfinite(x) for x in by.values())
    after = gcs.values()
    assert [(v.param_id, v.param_value) for v in after] == [("MEKF_AP_PROFILE", 1.0), (PARAMETERS[0].name, 2.0), ("MEKF_ATT_HZ", 40.0)]
    texts = [m.text for m in of(gcs.got, "STATUSTEXT")]
    assert any("MEKF_ATT_HZ is read-only" in t for t in texts), texts


def mavproxy_exe() -> str:
    exe = shutil.which("mavproxy.py", path=os.path.dirname(sys.executable)) or shutil.which("mavproxy.py")
    assert exe, "MAVProxy is part of the test extra: pip install -e '.[test]'"
    return exe


@pytest.mark.slow
def test_mavproxy_fetches_our_parameters(tmp_path):
    port, p_mp = free_udp_port(), free_udp_port()
    state = tmp_path / "state"
    mp = subprocess.Popen([mavproxy_exe(), f"--master=udpin:127.0.0.1:{p_mp}", "--target-system=1", "--target-component=191",
                           "--non-interactive", f"--state-basedir={state}", "--default-modules=link,param", "--streamrate=-1"],
                          cwd=tmp_path, stdin=subprocess.DEVNULL, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    parm = state / "mav_1_191.parm"
    try:
        with DaemonThread(f"udpin:127.0.0.1:{port}", [f"udpout:127.0.0.1:{p_mp}"]):
            ap = UdpAutopilot(port)
            deadline = time.monotonic() + 30
            while not parm.exists() and time.monotonic() < deadline:
                pump(ap, 25)
            time.sleep(0.5)
    finally:
        out, _ = stop_process(mp)
    assert parm.exists(), out[-2000:]
    saved = dict(line.split() for line in parm.read_text().splitlines() if line.strip())
    assert set(saved) == {p.name for p in PARAMETERS}, out[-2000:]
    assert float(saved["MEKF_ATT_HZ"]) == 50.0 and float(saved["MEKF_AP_PROFILE"]) == 1.0
    assert f"Received {len(PARAMETERS)} parameters" in out


@pytest.mark.no_wall_clock
def test_readme_lists_every_parameter():
    from pathlib import Path

    readme = (Path(__file__).resolve().parents[2] / "README.md").read_text()
    for p in PARAMETERS:
        assert f"| `{p.name}` | {p.doc} |" in readme, p.name
