"""``mavekf run`` over real UDP sockets on 127.0.0.1 against a scripted autopilot
(real pymavlink bytes): what it publishes, what it survives, what it answers."""

from __future__ import annotations

import math
import random

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from mavekf.config import load_config

from daemon_helpers import DaemonThread, UdpAutopilot, free_udp_port, of, pump, settle


def finite_fields(m):
    """No NaN/inf except where the message's definition says "NaN if unknown"."""
    from mavekf.publish.si_to_mavlink import nonfinite_fields

    return not nonfinite_fields(m)


def test_publishes_attitude_wind_heartbeat_from_compid_191():
    cfg = load_config()
    cfg.output.master_profile = "full"  # every message at its [output] rate
    port = free_udp_port()
    with DaemonThread(f"udpin:127.0.0.1:{port}", config=cfg) as d:
        ap = UdpAutopilot(port)
        pump(ap, 1000)  # 20 s of flight at 50 Hz
    got = ap.received
    att, wind, hb = of(got, "ATTITUDE"), of(got, "WIND"), of(got, "HEARTBEAT")
    assert len(att) > 500 and len(wind) > 50 and len(hb) >= 2
    assert all(m.get_srcSystem() == 1 for m in att + wind + hb)
    assert hb[-1].type == mavlink.MAV_TYPE_ONBOARD_CONTROLLER and hb[-1].autopilot == mavlink.MAV_AUTOPILOT_INVALID
    # straight and level, due north, still air (the scripted physics)
    last = att[-1]
    assert abs(math.degrees(last.roll)) < 2 and abs(math.degrees(last.pitch)) < 2 and abs(math.degrees(last.yaw)) < 3
    assert wind[-1].speed < 2.0
    # time_boot_ms is the autopilot's clock: the last one lies within the 20 s flown
    assert 15_000 < last.time_boot_ms <= 20_000
    assert all(finite_fields(m) for m in got if m.get_srcComponent() == 191)
    for name in ("ATTITUDE_QUATERNION", "WIND_COV", "GLOBAL_POSITION_INT", "ESTIMATOR_STATUS"):
        assert of(got, name), name
    q = of(got, "ATTITUDE_QUATERNION")[-1]
    assert q.q1 ** 2 + q.q2 ** 2 + q.q3 ** 2 + q.q4 ** 2 == pytest.approx(1.0, abs=1e-5)
    cmds = [m for m in got if m.get_type() == "COMMAND_LONG" and m.command == 511]
    assert {int(m.param1) for m in cmds} >= {27, 29, 24}  # asked for RAW_IMU, SCALED_PRESSURE, GPS_RAW_INT
    assert d.decoder.rejected == {}


def test_garbage_corrupt_and_absurd_packets_mixed_with_good_data():
    rng = random.Random(7)
    port = free_udp_port()
    bad_mav = mavlink.MAVLink(None, srcSystem=1, srcComponent=1)
    n_bad = {"random": 0, "corrupt": 0, "absurd": 0}

    def extra(i):
        out = []
        if i % 3 == 0:
            out.append(bytes(rng.getrandbits(8) for _ in range(rng.randint(1, 300))))
            n_bad["random"] += 1
        if i % 5 == 0:
            pkt = bytearray(mavlink.MAVLink_raw_imu_message(123, 1, 2, 3, 4, 5, 6, 7, 8, 9, 0, 0).pack(bad_mav))
            pkt[rng.randrange(10, len(pkt))] ^= 0x5A  # CRC no longer matches
            out.append(bytes(pkt))
            n_bad["corrupt"] += 1
        if i % 7 == 0:
            ms = int(ap.ap.time_s() * 1000)
            out.append(mavlink.MAVLink_scaled_pressure_message(ms, float("nan"), 0.0, 2000, 0).pack(bad_mav))
            out.append(mavlink.MAVLink_attitude_message(ms, float("inf"), 0.0, 0.0, 0, 0, 0).pack(bad_mav))
            out.append(mavlink.MAVLink_gps_raw_int_message(ms * 1000, 3, 2_000_000_000, i, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0).pack(bad_mav))
            n_bad["absurd"] += 3
        return out

    with DaemonThread(f"udpin:127.0.0.1:{port}") as d:
        ap = UdpAutopilot(port)
        pump(ap, 600, extra=extra)
        assert settle(d, 600) == 600  # no good RAW_IMU lost among the garbage
        assert d.master.bad_frames >= n_bad["corrupt"]  # each corrupt packet counted (and pieces of the random bytes)
        rej = d.decoder.rejected_by_reason()
        assert rej.get("nonfinite", 0) >= 2 * (600 // 7) and rej.get("absurd", 0) >= 600 // 7
        est = d.pipeline.last_estimate
        assert est is not None and est.health.attitude_ok
    att = of(ap.received, "ATTITUDE")
    assert len(att) > 80 and abs(att[-1].roll) < 0.05  # the master link gets the light profile: ATTITUDE 10 Hz
    assert all(finite_fields(m) for m in ap.received if m.get_srcComponent() == 191)


def test_autopilot_reboot_mid_stream_is_survived():
    port = free_udp_port()
    with DaemonThread(f"udpin:127.0.0.1:{port}") as d:
        ap = UdpAutopilot(port, boot_offset_s=300.0)
        pump(ap, 400)
        before = of(ap.received, "ATTITUDE")[-1].time_boot_ms
        ap.ap.reboot(boot_offset_s=2.0)
        ap.received.clear()
        pump(ap, 600)
        assert d.decoder.boot == 1
    att = of(ap.received, "ATTITUDE")
    assert before > 300_000
    assert att and att[-1].time_boot_ms < 15_000  # publishing again, on the new clock
    assert abs(att[-1].roll) < 0.05
    texts = [m.text for m in of(ap.received, "STATUSTEXT")]
    assert any("rebooted" in t for t in texts)
    # a rebooted autopilot is back at its default stream rates: asked again
    assert [m for m in of(ap.received, "COMMAND_LONG") if m.command == 511]


def test_answers_requests_and_ignores_the_rest():
    port = free_udp_port()
    mav = mavlink.MAVLink(None, srcSystem=255, srcComponent=190)  # a ground station
    with DaemonThread(f"udpin:127.0.0.1:{port}") as d:
        ap = UdpAutopilot(port)
        pump(ap, 200)
        ap.received.clear()
        reqs = [
            mavlink.MAVLink_command_long_message(1, 191, 512, 0, 30, 0, 0, 0, 0, 0, 0),  # REQUEST_MESSAGE ATTITUDE
            mavlink.MAVLink_command_long_message(1, 191, 512, 0, 148, 0, 0, 0, 0, 0, 0),  # AUTOPILOT_VERSION: not ours
            mavlink.MAVLink_command_long_message(1, 191, 400, 0, 1, 0, 0, 0, 0, 0, 0),  # ARM: never
            mavlink.MAVLink_command_long_message(1, 1, 400, 0, 1, 0, 0, 0, 0, 0, 0),  # for the autopilot, not us
            mavlink.MAVLink_file_transfer_protocol_message(0, 1, 191, [0] * 3 + [4] + [0] * 247),  # FTP OpenFileRO
            mavlink.MAVLink_param_request_list_message(1, 191),
            mavlink.MAVLink_param_request_read_message(1, 191, b"FOO", -1),
        ]
        for r in reqs:
            ap.send_raw(r.pack(mav))
        pump(ap, 50)
        assert d.requests.handled.get("command_400") == 1
    acks = of(ap.received, "COMMAND_ACK")
    by_cmd = {(a.command, a.result) for a in acks}
    assert (512, 0) in by_cmd  # ACCEPTED, and the ATTITUDE came with it
    assert (512, 3) in by_cmd and (400, 3) in by_cmd  # UNSUPPORTED
    assert len([a for a in acks if a.command == 400]) == 1  # the one for compid 1 is not ours to answer
    assert all(a.target_system == 255 and a.target_component == 190 for a in acks)
    ftp = of(ap.received, "FILE_TRANSFER_PROTOCOL")
    assert len(ftp) == 1 and ftp[0].payload[3] == 129  # NAK
    # PARAM_REQUEST_LIST to us: our read-only parameters (tests/daemon/test_params.py); FOO is nobody's: no answer
    from mavekf.publish.params import PARAMETERS

    values = of(ap.received, "PARAM_VALUE")
    assert len(values) == len(PARAMETERS) and not [v for v in values if v.param_id == "FOO"]


def test_signed_output_with_key_file(tmp_path):
    key = bytes(range(32))
    (tmp_path / "key").write_bytes(key)
    cfg = load_config()
    cfg.link.signing_key_file = str(tmp_path / "key")
    port = free_udp_port()
    with DaemonThread(f"udpin:127.0.0.1:{port}", config=cfg):
        ap = UdpAutopilot(port)
        ap.parser.signing.secret_key = key  # a receiver with the key verifies every packet
        ap.parser.signing.sign_outgoing = False
        pump(ap, 200)
    ours = [m for m in ap.received if m.get_srcComponent() == 191]
    assert len(of(ours, "ATTITUDE")) > 25  # the master link gets the light profile: ATTITUDE 10 Hz
    assert all(m._signed for m in ours)
    import time

    # signing timestamps (10 µs since 2015) stay near the wall clock, as receivers require
    assert abs(ap.parser.signing.stream_timestamps[(0, 1, 191)] / 1e5 + 1420070400 - time.time()) < 60
    wrong = mavlink.MAVLink(None)
    wrong.signing.secret_key = bytes(32)
    wrong.robust_parsing = True
    # re-parse with the wrong key: every one of our signed packets must fail verification
    good = [m for m in (wrong.parse_buffer(b"".join(m.get_msgbuf() for m in ours[:20])) or []) if m.get_type() != "BAD_DATA"]
    assert good == []


def test_crosscheck_warns_when_the_autopilot_disagrees():
    cfg = load_config()
    cfg.crosscheck.duration_s = 1.0
    port = free_udp_port()
    with DaemonThread(f"udpin:127.0.0.1:{port}", config=cfg) as d:
        ap = UdpAutopilot(port)
        pump(ap, 200)
        assert not d.pipeline.crosscheck.disagreeing.get("autopilot")
        # the autopilot's own ATTITUDE now claims a 20° bank while the aircraft flies level
        ap.ap.attitude_roll = math.radians(20)
        pump(ap, 150)  # 3 s > duration_s
        assert d.pipeline.crosscheck.disagreeing.get("autopilot")
    texts = [m.text for m in of(ap.received, "STATUSTEXT")]
    warn = [m for m in of(ap.received, "STATUSTEXT") if "disagrees" in m.text]
    assert warn and warn[0].severity == 4, texts


def test_external_wind_estimate_only_when_enabled():
    cfg = load_config()
    cfg.output.external_wind_estimate = True
    cfg.output.external_wind_period_s = 2.0
    port = free_udp_port()
    with DaemonThread(f"udpin:127.0.0.1:{port}", config=cfg):
        ap = UdpAutopilot(port)
        pump(ap, 500)  # 10 s
    cmds = [m for m in of(ap.received, "COMMAND_LONG") if m.command == 43004]
    assert 3 <= len(cmds) <= 6  # one per 2 s once navigation runs
    c = cmds[-1]
    assert (c.target_system, c.target_component) == (1, 1)
    wind = of(ap.received, "WIND")[-1]
    assert c.param1 == pytest.approx(wind.speed, abs=0.5) and 0.0 <= c.param3 < 360.0 and c.param2 > 0
    # off by default
    port = free_udp_port()
    with DaemonThread(f"udpin:127.0.0.1:{port}"):
        ap = UdpAutopilot(port)
        pump(ap, 300)
    assert not [m for m in of(ap.received, "COMMAND_LONG") if m.command == 43004]


def test_udpout_master_announces_itself_to_a_listening_autopilot():
    """An autopilot or router on udpin learns our address only from what we send."""
    import socket

    from daemon_helpers import ScriptedAutopilot

    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.bind(("127.0.0.1", 0))
    sock.settimeout(5)
    port = sock.getsockname()[1]
    with DaemonThread(f"udpout:127.0.0.1:{port}"):
        data, addr = sock.recvfrom(65535)  # our HEARTBEAT, before any autopilot is known
        p = mavlink.MAVLink(None)
        (hb,) = p.parse_buffer(data)
        assert hb.get_type() == "HEARTBEAT" and hb.get_srcComponent() == 191
        ap = ScriptedAutopilot()
        got = []
        sock.settimeout(0.002)
        for _ in range(300):
            for pkt in ap.step():
                sock.sendto(pkt, addr)
            try:
                while True:
                    got.extend(p.parse_buffer(sock.recvfrom(65535)[0]) or [])
            except (socket.timeout, BlockingIOError):
                pass
    sock.close()
    assert len(of(got, "ATTITUDE")) > 40  # the master link gets the light profile: ATTITUDE 10 Hz


def test_signing_clock_refresh_catches_up_with_the_wall_clock():
    import time

    from mavekf.publish.si_to_mavlink import MavlinkEncoder

    enc = MavlinkEncoder(1, 191, signing_key=bytes(32))
    enc.mav.signing.timestamp -= 120 * 100_000  # two minutes behind, as after ~10^7 packets
    enc.refresh_signing_clock()
    assert abs(enc.mav.signing.timestamp / 1e5 + 1420070400 - time.time()) < 2
    ahead = enc.mav.signing.timestamp + 10**9
    enc.mav.signing.timestamp = ahead
    enc.refresh_signing_clock()
    assert enc.mav.signing.timestamp == ahead  # never backwards


def test_old_firmware_gets_request_data_stream_and_px4_gets_highres_imu():
    """An autopilot that ignores SET_MESSAGE_INTERVAL and streams nothing until
    asked with REQUEST_DATA_STREAM (ArduPilot before 4.0)."""
    import socket
    import time

    from mavekf.link.connections import stream_plan

    from daemon_helpers import ScriptedAutopilot

    port = free_udp_port()
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.settimeout(0.01)
    ap = ScriptedAutopilot()
    hb = mavlink.MAVLink_heartbeat_message(1, 3, 0, 0, 4, 3).pack(mavlink.MAVLink(None, srcSystem=1, srcComponent=1))
    parser = mavlink.MAVLink(None)
    got, streaming, t_rds = [], False, None
    with DaemonThread(f"udpin:127.0.0.1:{port}"):
        t0 = time.monotonic()
        while time.monotonic() - t0 < 8:
            if streaming:
                for pkt in ap.step():
                    sock.sendto(pkt, ("127.0.0.1", port))
            else:
                sock.sendto(hb, ("127.0.0.1", port))
                time.sleep(0.05)
            try:
                while True:
                    for m in parser.parse_buffer(sock.recvfrom(65535)[0]) or []:
                        got.append(m)
                        if m.get_type() == "REQUEST_DATA_STREAM" and not streaming:
                            streaming, t_rds = True, time.monotonic() - t0
            except socket.timeout:
                pass
            if streaming and len(of(got, "ATTITUDE")) > 20:
                break
    kinds = [m.get_type() for m in got if m.get_type() in ("COMMAND_LONG", "REQUEST_DATA_STREAM")]
    assert kinds[0] == "COMMAND_LONG" and "REQUEST_DATA_STREAM" in kinds  # SET_MESSAGE_INTERVAL first, then the fallback
    assert t_rds is not None and 1.5 < t_rds < 5.0
    streams = {m.req_stream_id: m.req_message_rate for m in got if m.get_type() == "REQUEST_DATA_STREAM"}
    assert streams[1] == 100 and streams[2] == 5  # RAW_SENSORS at the IMU rate, EXTENDED_STATUS (GPS) at 5 Hz
    assert len(of(got, "ATTITUDE")) > 20  # the master link gets the light profile: ATTITUDE 10 Hz
    names = [n for n, _ in stream_plan(load_config().link, 12)]
    assert "HIGHRES_IMU" in names and "RAW_IMU" not in names and "AHRS2" not in names
