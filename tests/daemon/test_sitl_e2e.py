"""End to end with the real parts: ``mavekf-sitl`` (a separate process) → UDP
loopback → ``mavekf run`` (a separate process) → a pymavlink listener and MAVSDK.

The simulator also sends its own stream (with truth) to the listener, so the test
compares what we publish with the simulator's truth on the autopilot clock.

Bounds (after a 20 s warm-up, light turbulence, paper sensor set): roll and pitch
RMS < 3°, yaw RMS < 6°, wind vector RMS < 2 m/s (the truth includes the
turbulence, which no estimator tracks), horizontal position RMS < 10 m. They
are loose on purpose: this checks the plumbing (units, signs, clocks, wind
direction convention) — a sign error or a unit slip gives errors of tens of
degrees or metres; the accuracy itself is `mavekf bench accuracy`'s job.
"""

from __future__ import annotations

import json
import math
import signal
import socket
import subprocess
import sys
import threading
import time

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from mavekf.constants import wrap_pi
from mavekf.demo import sitl_flight
from mavekf.sitl_process import free_udp_port as free_port

FLIGHT_S = 80.0
SPEEDUP = 10.0
WARMUP_S = 20.0
EARTH_R = 6378137.0




def mavekf_cmd(*args):
    return [sys.executable, "-m", "mavekf.cli", *args]


class Listener(threading.Thread):
    """Collects every message arriving on a UDP port, with a parser per datagram."""

    def __init__(self, port):
        super().__init__(daemon=True)
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", port))
        self.sock.settimeout(0.2)
        self.msgs = []
        self.stop = False

    def run(self):
        while not self.stop:
            try:
                data, _ = self.sock.recvfrom(65535)
            except socket.timeout:
                continue
            p = mavlink.MAVLink(None)
            p.robust_parsing = True
            self.msgs.extend(m for m in (p.parse_buffer(data) or []) if m.get_type() != "BAD_DATA")

    def close(self):
        self.stop = True
        self.join(2)
        self.sock.close()


@pytest.fixture(scope="module")
def flight():
    """One simulated flight through the daemon, watched by a listener and by MAVSDK."""
    from mavsdk import ComponentType, Configuration, Mavsdk
    from mavsdk.plugins.mavlink_direct import MavlinkDirect
    from mavsdk.plugins.telemetry import Telemetry

    p_daemon, p_listen, p_mavsdk = free_port(), free_port(), free_port()
    listener = Listener(p_listen)
    listener.start()
    sdk = Mavsdk(Configuration.create_with_component_type(ComponentType.GROUND_STATION))
    from mavsdk import ConnectionResult

    assert sdk.add_any_connection(f"udpin://127.0.0.1:{p_mavsdk}") == ConnectionResult.SUCCESS
    run = subprocess.Popen(mavekf_cmd("run", "--master", f"udpin:127.0.0.1:{p_daemon}", "--out", f"udpout:127.0.0.1:{p_listen}",
                                      "--out", f"udpout:127.0.0.1:{p_mavsdk}", "--duration", str(FLIGHT_S / SPEEDUP + 3), "--status-interval", "2"),
                           stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    time.sleep(0.5)
    sitl = subprocess.Popen(sitl_flight(p_daemon, FLIGHT_S, SPEEDUP, 3, ["--out", f"udpout:127.0.0.1:{p_listen}"]), stderr=subprocess.PIPE)
    sdk_att, sdk_wind, sdk_euler = [], [], []
    t0 = time.monotonic()
    system = None
    while time.monotonic() - t0 < 10 and system is None:
        systems = sdk.get_systems()
        system = systems[0] if systems else None
        time.sleep(0.05)
    assert system is not None, "MAVSDK never discovered our component"
    direct = MavlinkDirect(system)
    direct.subscribe_message("ATTITUDE", lambda m, ud: sdk_att.append((m.component_id, json.loads(m.fields_json))))
    tel = Telemetry(system)
    tel.subscribe_wind(lambda w, ud: sdk_wind.append((w.wind_x_ned_m_s, w.wind_y_ned_m_s)))
    tel.subscribe_attitude_euler(lambda a, ud: sdk_euler.append(a.roll_deg))
    sitl.wait(timeout=FLIGHT_S / SPEEDUP + 30)
    out, err = run.communicate(timeout=30)
    listener.close()
    info = {"ids": (system.get_system_id(), system.component_ids()), "first_autopilot": sdk.first_autopilot(0.2)}
    sdk.destroy()
    return {"msgs": listener.msgs, "rc": run.returncode, "log": err, "sdk_att": sdk_att, "sdk_wind": sdk_wind, "sdk_euler": sdk_euler, "sdk": info}


def truth_series(msgs):
    """Truth from the simulator's own stream, on its clock (timeless messages get the
    latest RAW_IMU time, as the decoder does)."""
    clock = None
    att, pos, wind = {}, [], []
    wn = we = None
    for m in msgs:
        if m.get_srcComponent() != 1:
            continue
        t = m.get_type()
        if t == "RAW_IMU":
            clock = m.time_usec / 1e6
        elif t == "ATTITUDE":  # the simulator's ATTITUDE is its truth
            att[m.time_boot_ms] = (m.roll, m.pitch, m.yaw)
        elif t == "SIM_STATE" and clock is not None:
            pos.append((clock, m.lat, m.lon, m.alt))
        elif t == "NAMED_VALUE_FLOAT":
            if m.name == "TRUE_WN":
                wn = m.value
            elif m.name == "TRUE_WE":
                we = m.value
            if wn is not None and we is not None:
                wind.append((m.time_boot_ms / 1000.0, wn, we))
    return att, pos, wind


def ours(msgs, name):
    return [m for m in msgs if m.get_type() == name and m.get_srcComponent() == 191]


def rms(xs):
    return math.sqrt(sum(x * x for x in xs) / len(xs))


def test_daemon_exits_cleanly_and_logs_status(flight):
    assert flight["rc"] == 0, flight["log"][-3000:]
    assert "in imu" in flight["log"] and "cpu" in flight["log"]  # the status line


def test_attitude_heartbeat_from_191_match_truth(flight):
    msgs = flight["msgs"]
    att_truth, _, _ = truth_series(msgs)
    hb = ours(msgs, "HEARTBEAT")
    assert len(hb) >= FLIGHT_S / SPEEDUP - 2 and all(h.get_srcSystem() == 1 and h.type == 18 for h in hb)
    att = ours(msgs, "ATTITUDE")
    assert len(att) > 0.5 * 50 * FLIGHT_S
    t_first = att[0].time_boot_ms
    errs = []
    for a in att:
        if a.time_boot_ms - t_first < WARMUP_S * 1000:
            continue
        for dt in (0, -10, 10, -5, 5):
            tr = att_truth.get(a.time_boot_ms + dt)
            if tr:
                errs.append((wrap_pi(a.roll - tr[0]), wrap_pi(a.pitch - tr[1]), wrap_pi(a.yaw - tr[2])))
                break
    assert len(errs) > 5 * (FLIGHT_S - WARMUP_S) * 0.8  # the truth comes at 10 Hz
    r, p, y = (math.degrees(rms([e[i] for e in errs])) for i in range(3))
    assert r < 3.0 and p < 3.0 and y < 6.0, (r, p, y)


def test_wind_direction_convention_and_position_match_truth(flight):
    msgs = flight["msgs"]
    _, pos_truth, wind_truth = truth_series(msgs)
    # WIND: direction the wind comes FROM; towards-vector = -speed·(cos, sin)
    winds = ours(msgs, "WIND")
    covs = ours(msgs, "WIND_COV")
    assert len(winds) > 3 * FLIGHT_S and len(covs) == pytest.approx(len(winds), abs=2)
    for w, c in zip(winds[-20:], covs[-20:]):
        a = math.radians(w.direction)
        assert (-w.speed * math.cos(a), -w.speed * math.sin(a)) == pytest.approx((c.wind_x, c.wind_y), abs=1e-3)
        assert 0.0 <= w.direction < 360.0
    t_first = ours(msgs, "ATTITUDE")[0].time_boot_ms / 1000.0
    errs = []
    for c in covs:
        t = c.time_usec / 1e6
        if t - t_first < WARMUP_S:
            continue
        near = [x for x in wind_truth if abs(x[0] - t) <= 0.06]
        if near:
            _, wn, we = near[0]
            errs.append(math.hypot(c.wind_x - wn, c.wind_y - we))
    assert len(errs) > 2 * (FLIGHT_S - WARMUP_S)
    assert rms(errs) < 2.0, rms(errs)
    gpi = ours(msgs, "GLOBAL_POSITION_INT")
    perr = []
    for g in gpi:
        t = g.time_boot_ms / 1000.0
        if t - t_first < WARMUP_S:
            continue
        near = min(pos_truth, key=lambda x: abs(x[0] - t))
        if abs(near[0] - t) <= 0.02:
            dn = math.radians(g.lat / 1e7 - near[1]) * EARTH_R
            de = math.radians(g.lon / 1e7 - near[2]) * EARTH_R * math.cos(math.radians(near[1]))
            perr.append(math.hypot(dn, de))
            assert abs(g.alt / 1000.0 - near[3]) < 15.0
    assert len(perr) > FLIGHT_S - WARMUP_S
    assert rms(perr) < 10.0, rms(perr)


def test_mavsdk_reads_our_attitude_and_wind(flight):
    """What a MAVSDK user does (README): MavlinkDirect filtered on compid 191 for
    ATTITUDE; Telemetry.subscribe_wind (fed by our WIND_COV)."""
    ids = flight["sdk"]["ids"]
    assert ids == (1, [191])
    assert flight["sdk"]["first_autopilot"] is None  # a compid-191-only system is no autopilot to MAVSDK
    att = [f for c, f in flight["sdk_att"] if c == 191]
    assert len(att) > 0.5 * 50 * FLIGHT_S
    assert all(math.isfinite(f["roll"]) and abs(f["roll"]) < 1.0 for f in att)
    assert len(flight["sdk_wind"]) > 2 * FLIGHT_S
    wn, we = flight["sdk_wind"][-1]
    _, _, wind_truth = truth_series(flight["msgs"])
    assert math.hypot(wn - wind_truth[-1][1], we - wind_truth[-1][2]) < 3.0
    assert flight["sdk_euler"]  # Telemetry's own attitude works too (mixes components)


def test_sigterm_is_graceful():
    port = free_port()
    p = subprocess.Popen(mavekf_cmd("run", "--master", f"udpin:127.0.0.1:{port}"), stderr=subprocess.PIPE, text=True)
    seen = []
    for line in p.stderr:  # "mavekf running: ..." once the handlers are installed (start-up takes seconds on a loaded machine)
        seen.append(line)
        if "mavekf running" in line:
            break
    assert "mavekf running" in seen[-1], seen
    p.send_signal(signal.SIGTERM)
    _, err = p.communicate(timeout=10)
    assert p.returncode == 0 and "stopped" in err


@pytest.mark.no_wall_clock
def test_print_config_round_trips_and_bad_config_is_named(tmp_path):
    from mavekf.config import MavekfConfig, load_config

    out = subprocess.run(mavekf_cmd("run", "--print-config"), capture_output=True, text=True, check=True).stdout
    (tmp_path / "c.toml").write_text(out)
    assert load_config(tmp_path / "c.toml") == MavekfConfig()
    (tmp_path / "bad.toml").write_text("[output]\nattitude_rate = 10.0\n")
    r = subprocess.run(mavekf_cmd("run", "--master", "udpin:127.0.0.1:1", "--config", str(tmp_path / "bad.toml")), capture_output=True, text=True)
    assert r.returncode == 2 and "output.attitude_rate" in r.stderr
