"""The README's router layout with MAVProxy (pip package MAVProxy) as the real
router between the simulator, ``mavekf run`` and a ground station.

::

    mavekf-sitl ──udp──▶ MAVProxy master 1            MAVProxy --out ──▶ mavekf run --master
                         MAVProxy master 2 ◀── mavekf run --out            (its light profile goes back
                         MAVProxy --out ──▶ ground station                  to MAVProxy, on to the autopilot)

MAVProxy forwards what an *output* sends only to its master (so a mavekf
connected as an output alone never reaches the ground station); what a
*master* sends it forwards to every output. Hence mavekf is also MAVProxy's
second master. ``--streamrate=-1`` keeps MAVProxy from setting the autopilot's
stream rates down to its 4 Hz default under us.

The ground station here is pymavlink's ``mavutil`` (the loss counter MAVProxy's
``link`` command shows): it must see our messages from 1/191 at the full
profile's rates with no sequence gap.
"""

from __future__ import annotations

import os
import shutil
import signal
import subprocess
import sys
import threading
import time

import pytest
from pymavlink import mavutil

from mavekf.demo import sitl_flight
from mavekf.sitl_process import free_udp_port

from daemon_helpers import stop_process

pytestmark = pytest.mark.slow

FLIGHT_S = 30.0  # ~3300 of our messages reach the ground station (the test asks for 2000)
SPEEDUP = 2.0


def mavproxy_exe() -> str:
    exe = shutil.which("mavproxy.py", path=os.path.dirname(sys.executable)) or shutil.which("mavproxy.py")
    assert exe, "MAVProxy is part of the test extra: pip install -e '.[test]'"
    return exe


class GroundStation(threading.Thread):
    def __init__(self, port):
        super().__init__(daemon=True)
        self.conn = mavutil.mavlink_connection(f"udpin:127.0.0.1:{port}", dialect="ardupilotmega")
        self.msgs = []
        self.stop = False

    def run(self):
        while not self.stop:
            m = self.conn.recv_match(blocking=True, timeout=0.2)
            if m is not None and m.get_type() != "BAD_DATA" and m.get_srcComponent() == 191:
                self.msgs.append(m)

    def close(self):
        self.stop = True
        self.join(2)
        self.conn.close()


@pytest.fixture(scope="module")
def through_mavproxy(tmp_path_factory):
    p_sitl, p_ekf_in, p_ekf_out, p_gcs = (free_udp_port() for _ in range(4))
    gcs = GroundStation(p_gcs)
    gcs.start()
    cwd = tmp_path_factory.mktemp("mavproxy")
    router = subprocess.Popen([mavproxy_exe(), f"--master=udpin:127.0.0.1:{p_sitl}", f"--master=udpin:127.0.0.1:{p_ekf_out}",
                               f"--out=udpout:127.0.0.1:{p_ekf_in}", f"--out=udpout:127.0.0.1:{p_gcs}",
                               "--streamrate=-1", "--non-interactive", "--no-state", "--default-modules=link"],
                              cwd=cwd, stdin=subprocess.DEVNULL, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    run = subprocess.Popen([sys.executable, "-m", "mavekf.cli", "run", "--master", f"udpin:127.0.0.1:{p_ekf_in}",
                            "--out", f"udpout:127.0.0.1:{p_ekf_out}", "--duration", str(FLIGHT_S / SPEEDUP + 30), "--status-interval", "3"],
                           stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    sitl = None
    try:
        time.sleep(2.0)  # MAVProxy's start-up
        sitl = subprocess.Popen(sitl_flight(p_sitl, FLIGHT_S, SPEEDUP, 2), stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
        sitl.wait(timeout=FLIGHT_S / SPEEDUP + 60)
        time.sleep(1.0)  # the last packets through MAVProxy; then stopped as systemd stops it
        run.send_signal(signal.SIGTERM)
        _, run_log = run.communicate(timeout=30)
    finally:
        for p in (sitl, run):
            if p is not None:
                stop_process(p)
        router_out, router_err = stop_process(router)
        gcs.close()
    return {"msgs": gcs.msgs, "rc": run.returncode, "log": run_log, "router": router_out + router_err}


def test_ground_station_receives_ours_from_1_191_without_gaps(through_mavproxy):
    msgs = through_mavproxy["msgs"]
    assert through_mavproxy["rc"] == 0, through_mavproxy["log"][-3000:]
    assert "Detected vehicle 1:191" in through_mavproxy["router"]  # MAVProxy sees our component
    assert msgs and all(m.get_srcSystem() == 1 for m in msgs)
    seqs = [m.get_seq() for m in msgs]
    missing = sum((b - a - 1) % 256 for a, b in zip(seqs, seqs[1:]))
    assert len(seqs) > 2000 and missing == 0


def per_s_of_flight(msgs, name):
    """Messages per second of the autopilot's clock (the simulator runs faster than real time)."""
    ms = [m.time_boot_ms if hasattr(m, "time_boot_ms") else m.time_usec // 1000 for m in msgs if m.get_type() == name]
    assert len(ms) > 10, name
    return (len(ms) - 1) / ((ms[-1] - ms[0]) / 1000.0)


def test_ground_station_gets_the_full_profile_rates(through_mavproxy):
    msgs = through_mavproxy["msgs"]
    assert per_s_of_flight(msgs, "ATTITUDE") == pytest.approx(50, rel=0.05)
    assert per_s_of_flight(msgs, "ATTITUDE_QUATERNION") == pytest.approx(50, rel=0.05)
    assert per_s_of_flight(msgs, "WIND_COV") == pytest.approx(5, rel=0.1)
    assert per_s_of_flight(msgs, "GLOBAL_POSITION_INT") == pytest.approx(5, rel=0.1)
    assert per_s_of_flight(msgs, "ESTIMATOR_STATUS") == pytest.approx(1, rel=0.15)
    # the autopilot's streams reached mavekf through MAVProxy at the rates it asked for
    import re

    imu = [int(x) for x in re.findall(r"in imu (\d+)", through_mavproxy["log"])]
    assert imu and max(imu) > 0.8 * 100 * SPEEDUP, through_mavproxy["log"][-2000:]  # RAW_IMU at 100 Hz of flight
