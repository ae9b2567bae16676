"""What each link gets from ``mavekf run``: its own sequence numbers (no gaps, so
receivers count 0 % loss), its own rate profile, its bytes/s in the status line.

Real UDP sockets on 127.0.0.1, the scripted autopilot's real MAVLink bytes, and
pymavlink's own ``mavutil`` as the receiver that counts loss (as MAVProxy does).
"""

from __future__ import annotations

import socket
import threading

import pytest
from pymavlink import mavutil
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from mavekf.config import load_config

from daemon_helpers import DaemonThread, UdpAutopilot, free_udp_port, of, pump

FLIGHT_STEPS = 1000  # 20 s of the scripted autopilot's 50 Hz IMU
FLIGHT_S = FLIGHT_STEPS / 50.0


def seq_gaps(msgs, sysid=1, compid=191) -> tuple:
    """(packets seen, packets missing by their sequence numbers) for one sender."""
    seqs = [m.get_seq() for m in msgs if (m.get_srcSystem(), m.get_srcComponent()) == (sysid, compid)]
    missing = sum((b - a - 1) % 256 for a, b in zip(seqs, seqs[1:]))
    return len(seqs), missing


class Receiver(threading.Thread):
    """A ground station on udpin: pymavlink's mavutil, which counts lost packets
    from the sequence numbers the way MAVProxy's ``link`` and ``mavloss`` do."""

    def __init__(self, port):
        super().__init__(daemon=True)
        self.conn = mavutil.mavlink_connection(f"udpin:127.0.0.1:{port}", dialect="ardupilotmega")
        self.msgs = []
        self.bytes = 0
        self.stop = False

    def run(self):
        while not self.stop:
            m = self.conn.recv_match(blocking=True, timeout=0.1)
            if m is not None and m.get_type() != "BAD_DATA":
                self.msgs.append(m)
                self.bytes += len(m.get_msgbuf())

    def close(self):
        self.stop = True
        self.join(2)
        self.conn.close()


def rate(msgs, name, seconds=FLIGHT_S):
    return len(of(msgs, name)) / seconds


@pytest.fixture(scope="module")
def three_links():
    """Master (light by default), one --out with the default full profile, one with ?profile=light."""
    cfg = load_config()
    cfg.output.external_wind_estimate = True
    cfg.output.external_wind_period_s = 2.0
    port, p_full, p_light = free_udp_port(), free_udp_port(), free_udp_port()
    full, light = Receiver(p_full), Receiver(p_light)
    full.start()
    light.start()
    with DaemonThread(f"udpin:127.0.0.1:{port}", [f"udpout:127.0.0.1:{p_full}", f"udpout:127.0.0.1:{p_light}?profile=light"], config=cfg) as d:
        ap = UdpAutopilot(port)
        pump(ap, FLIGHT_STEPS, rate_hz=250.0)
        status = d._status.line()
    full.close()
    light.close()
    return {"daemon": d, "master": ap.received, "full": full, "light": light, "status": status}


def test_each_link_has_its_own_gapless_sequence(three_links):
    master = three_links["master"]
    n, missing = seq_gaps(master)
    assert n > 300 and missing == 0  # ours, stream requests included, on the autopilot's link
    for name in ("full", "light"):
        rx = three_links[name]
        n, missing = seq_gaps(rx.msgs)
        assert n > 100 and missing == 0, name
        # mavutil's own count, as MAVProxy's "link" shows it: 0 % loss
        assert rx.conn.mav_loss == 0 and rx.conn.mav_count >= n, name
    # the sequences are per link: the full link has sent far more packets than the light one
    seqs = [m.get_seq() for m in of(three_links["full"].msgs, "ATTITUDE")]
    wraps = sum(1 for a, b in zip(seqs, seqs[1:]) if b < a)
    # wrapped around several times; which values ATTITUDE gets depends on the mix of messages sent between two
    assert wraps >= 3 and len(set(seqs)) > 200


def test_profiles_set_each_links_rates(three_links):
    full, light, master = three_links["full"].msgs, three_links["light"].msgs, three_links["master"]
    # full: every message at its [output] rate
    assert rate(full, "ATTITUDE") == pytest.approx(50, rel=0.1)
    assert rate(full, "ATTITUDE_QUATERNION") == pytest.approx(50, rel=0.1)
    assert rate(full, "WIND_COV") == pytest.approx(5, rel=0.15)
    assert rate(full, "GLOBAL_POSITION_INT") == pytest.approx(5, rel=0.15)
    # light, on the master link (default) and on the ?profile=light output alike
    for msgs in (master, light):
        assert rate(msgs, "ATTITUDE") == pytest.approx(10, rel=0.12)
        assert not of(msgs, "ATTITUDE_QUATERNION")
        for name in ("WIND", "WIND_COV", "GLOBAL_POSITION_INT", "ESTIMATOR_STATUS"):
            assert rate(msgs, name) == pytest.approx(1, abs=0.2), name
    # MAV_CMD_EXTERNAL_WIND_ESTIMATE is for the autopilot: its link only
    assert [m for m in of(master, "COMMAND_LONG") if m.command == 43004]
    for msgs in (full, light):
        assert not [m for m in of(msgs, "COMMAND_LONG") if m.command == 43004]
    # HEARTBEAT on every link
    for msgs in (master, full, light):
        assert of(msgs, "HEARTBEAT")


def test_light_profile_fits_a_telemetry_radio(three_links):
    """Bytes per second of flight: light <= 1.5 kB/s (what the autopilot routes on
    to a 57.6 kbaud radio), full about 4.9 kB/s."""
    light = three_links["light"]
    full = three_links["full"]
    light_bps = light.bytes / FLIGHT_S
    full_bps = full.bytes / FLIGHT_S
    assert 300 < light_bps < 1500, light_bps
    assert 4000 < full_bps < 6000, full_bps


def test_status_line_shows_bytes_per_second_per_link(three_links):
    status = three_links["status"]
    d = three_links["daemon"]
    assert status.count("kB/s") == 3, status
    for o in d.outputs:
        assert o.name in status
    assert [o.profile_name for o in d.outputs] == ["light", "full", "light"]


def drain(sock, parser, got):
    """Everything waiting on ``sock``; returns the last sender's address."""
    peer = None
    while True:
        try:
            data, peer = sock.recvfrom(65535)
        except socket.timeout:
            return peer
        got.extend(parser.parse_buffer(data) or [])


def test_requests_are_answered_on_the_link_they_came_from():
    """A ground station on an --out asks for ATTITUDE: the answer and the ACK come
    back on that link, in its sequence (no gap for the GCS, none on the master)."""
    port, p_gcs = free_udp_port(), free_udp_port()
    gcs = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    gcs.bind(("127.0.0.1", p_gcs))
    gcs.settimeout(0.05)
    mav = mavlink.MAVLink(None, srcSystem=255, srcComponent=190)
    parser = mavlink.MAVLink(None)
    got = []
    with DaemonThread(f"udpin:127.0.0.1:{port}", [f"udpout:127.0.0.1:{p_gcs}"]):
        ap = UdpAutopilot(port)
        pump(ap, 200)
        peer = drain(gcs, parser, got)
        assert peer is not None
        gcs.sendto(mavlink.MAVLink_command_long_message(1, 191, 512, 0, 30, 0, 0, 0, 0, 0, 0).pack(mav), peer)
        pump(ap, 100)
        drain(gcs, parser, got)
    gcs.close()
    acks = [m for m in of(got, "COMMAND_ACK") if m.command == 512]
    assert len(acks) == 1 and acks[0].result == 0
    assert not [m for m in of(ap.received, "COMMAND_ACK") if m.command == 512]
    assert seq_gaps(got)[1] == 0 and seq_gaps(ap.received)[1] == 0


def test_replay_out_tlog_has_a_gapless_sequence(tmp_path):
    """Our packets in a replay --out tlog: seq advancing by one, as mavloss.py reads them."""
    import struct

    from mavekf.replay import replay_file

    from daemon_helpers import ScriptedAutopilot

    src = tmp_path / "in.tlog"
    ap = ScriptedAutopilot()
    with open(src, "wb") as f:
        for _ in range(3000):  # 60 s
            stamp = struct.pack(">Q", 1_700_000_000_000_000 + int(ap.time_s() * 1e6))
            for pkt in ap.step():
                f.write(stamp + pkt)
    out = tmp_path / "out.tlog"
    replay_file(str(src), out=str(out))
    log = mavutil.mavlink_connection(str(out), dialect="ardupilotmega")
    ours = []
    while True:
        m = log.recv_match()
        if m is None:
            break
        if m.get_srcComponent() == 191:
            ours.append(m)
    n, missing = seq_gaps(ours)
    assert n > 1000 and missing == 0


def test_profile_config_names_and_partial_tables(tmp_path):
    from mavekf.config import ConfigError, MavekfConfig
    from mavekf.daemon import Daemon

    (tmp_path / "c.toml").write_text("[output.light]\nattitude_rate_hz = 5.0\n")
    light = load_config(tmp_path / "c.toml").output.profile("light")
    assert light.attitude_rate_hz == 5.0 and light.position_rate_hz == 1.0 and light.attitude_quaternion_rate_hz == 0.0
    none = MavekfConfig().output.profile("none")
    assert none.attitude_rate_hz == 0.0 and not none.statustext
    cfg = MavekfConfig()
    cfg.output.master_profile = "lite"
    with pytest.raises(ValueError, match="unknown output profile 'lite'"):
        Daemon(cfg, f"udpin:127.0.0.1:{free_udp_port()}")
    with pytest.raises(ValueError, match="unknown option"):
        Daemon(MavekfConfig(), f"udpin:127.0.0.1:{free_udp_port()}", ["udpout:127.0.0.1:9?rate=5"])
    (tmp_path / "bad.toml").write_text("[output.light]\nattitude_hz = 5.0\n")
    with pytest.raises(ConfigError, match="output.light.attitude_hz"):
        load_config(tmp_path / "bad.toml")
