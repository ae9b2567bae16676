"""Real links on 127.0.0.1 and a real pty: the CLI as a subprocess, commands
honoured like ArduPilot, clean exits."""

import os
import signal
import socket
import subprocess
import sys
import time

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink

SITL = [sys.executable, "-m", "sitl.cli"]


def _gcs():
    mav = mavlink.MAVLink(None, srcSystem=255, srcComponent=190)
    parser = mavlink.MAVLink(None)
    parser.robust_parsing = True
    return mav, parser


class UdpPeer:
    """A GCS on an ephemeral port; the simulator sends to it (udpout)."""

    def __init__(self):
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4 << 20)   # no loss on a loaded CI machine
        self.sock.bind(("127.0.0.1", 0))
        self.sock.settimeout(0.2)
        self.port = self.sock.getsockname()[1]
        self.mav, self.parser = _gcs()
        self.addr = None

    def recv_for(self, seconds):
        out, end = [], time.monotonic() + seconds
        while time.monotonic() < end:
            try:
                data, self.addr = self.sock.recvfrom(65535)
            except socket.timeout:
                continue
            out.extend(m for m in self.parser.parse_buffer(data) or [] if m.get_type() != "BAD_DATA")
        return out

    def params_for(self, n, seconds, settle_s=0.3):
        """PARAM_VALUE answers: until ``n`` came (None: a whole list, its
        param_count) or ``seconds`` passed, then ``settle_s`` more for any
        answer that should not be there."""
        got, end = [], time.monotonic() + seconds
        while time.monotonic() < end:
            got += [m for m in self.recv_for(0.05) if m.get_type() == "PARAM_VALUE"]
            if got and len(got) >= (n if n is not None else got[0].param_count):
                break
        return got + [m for m in self.recv_for(settle_s) if m.get_type() == "PARAM_VALUE"]

    def send(self, msg):
        self.sock.sendto(msg.pack(self.mav), self.addr)

    def command(self, cmd, p1=0.0, p2=0.0):
        self.send(self.mav.command_long_encode(1, 1, cmd, 0, p1, p2, 0, 0, 0, 0, 0))


def _rate(msgs, name, key="time_usec", scale=1e-6):
    t = [getattr(m, key) * scale for m in msgs if m.get_type() == name]
    if len(t) < 3:
        return 0.0
    return (len(t) - 1) / (t[-1] - t[0])


@pytest.mark.slow
def test_udp_set_message_interval_and_streams():
    peer = UdpPeer()
    proc = subprocess.Popen(SITL + ["--out", f"udpout:127.0.0.1:{peer.port}", "--speedup", "4", "--duration", "600"],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    try:
        first = peer.recv_for(1.5)
        assert _rate(first, "RAW_IMU") == pytest.approx(100.0, rel=0.05)
        peer.command(mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, 27, 20000)    # RAW_IMU 50 Hz
        peer.command(mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, 24, -1)       # GPS_RAW_INT off
        peer.command(mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, 9999, 1000)   # no such message
        peer.command(mavlink.MAV_CMD_GET_MESSAGE_INTERVAL, 29)
        peer.command(mavlink.MAV_CMD_DO_SET_MODE, 1, 10)                   # not supported here
        peer.send(peer.mav.request_data_stream_encode(1, 1, mavlink.MAV_DATA_STREAM_EXTRA1, 2, 1))
        msgs = peer.recv_for(0.6)
        acks = [m for m in msgs if m.get_type() == "COMMAND_ACK"]
        res = {m.command: m.result for m in acks}
        assert res[mavlink.MAV_CMD_SET_MESSAGE_INTERVAL] in (mavlink.MAV_RESULT_ACCEPTED, mavlink.MAV_RESULT_UNSUPPORTED)
        sm = [m.result for m in acks if m.command == mavlink.MAV_CMD_SET_MESSAGE_INTERVAL]
        assert sm == [mavlink.MAV_RESULT_ACCEPTED, mavlink.MAV_RESULT_ACCEPTED, mavlink.MAV_RESULT_UNSUPPORTED]
        assert res[mavlink.MAV_CMD_GET_MESSAGE_INTERVAL] == mavlink.MAV_RESULT_ACCEPTED
        assert res[mavlink.MAV_CMD_DO_SET_MODE] == mavlink.MAV_RESULT_UNSUPPORTED
        assert all(m.target_system == 255 and m.target_component == 190 for m in acks)
        iv = [m for m in msgs if m.get_type() == "MESSAGE_INTERVAL"]
        assert iv and iv[0].message_id == 29 and iv[0].interval_us == 50000
        later = peer.recv_for(2.0)
        assert _rate(later, "RAW_IMU") == pytest.approx(50.0, rel=0.05)
        assert not [m for m in later if m.get_type() == "GPS_RAW_INT"]
        assert _rate(later, "ATTITUDE", "time_boot_ms", 1e-3) == pytest.approx(2.0, rel=0.2)
        assert [m for m in later if m.get_type() == "SIM_STATE"]          # truth is not a stream: unchanged
        peer.command(mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, 27, 0)        # back to default
        peer.recv_for(0.3)
        assert _rate(peer.recv_for(1.0), "RAW_IMU") == pytest.approx(100.0, rel=0.05)
    finally:
        proc.send_signal(signal.SIGINT)
        _, err = proc.communicate(timeout=10)
        peer.sock.close()
    assert proc.returncode == 0, err
    assert b"stopped by signal" in err


@pytest.mark.slow
def test_imu_1khz_on_request_over_udpin():
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.bind(("127.0.0.1", 0))
    port = s.getsockname()[1]
    s.close()
    proc = subprocess.Popen(SITL + ["--out", f"udpin:127.0.0.1:{port}", "--speedup", "1", "--duration", "600", "-q"],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    peer = UdpPeer()
    peer.addr = ("127.0.0.1", port)
    try:
        end = time.monotonic() + 15.0  # the simulator starting on a busy machine: wait until it listens
        while time.monotonic() < end:
            try:
                peer.send(peer.mav.heartbeat_encode(6, 8, 0, 0, 0))
                if peer.recv_for(0.2):
                    break
            except ConnectionRefusedError:  # ICMP from the port nobody has bound yet
                time.sleep(0.1)
        import random
        rnd = random.Random(1)
        for _ in range(200):                                                # garbage is counted, never fatal
            peer.sock.sendto(bytes(rnd.randrange(256) for _ in range(rnd.randrange(1, 300))), peer.addr)
        peer.sock.sendto(b"\xfd\x09" + bytes(20), peer.addr)                 # a truncated v2 frame
        peer.send(peer.mav.heartbeat_encode(6, 8, 0, 0, 0))                # introduce ourselves
        assert peer.recv_for(0.5)
        peer.command(mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, 27, 1000)
        peer.recv_for(0.3)
        msgs = peer.recv_for(1.0)
        assert _rate(msgs, "RAW_IMU") == pytest.approx(1000.0, rel=0.02)
        t = [m.time_usec for m in msgs if m.get_type() == "RAW_IMU"]
        assert all(b - a == 1000 for a, b in zip(t, t[1:]) if b - a < 5000)
    finally:
        proc.terminate()
        _, err = proc.communicate(timeout=10)
        peer.sock.close()
    assert proc.returncode == 0, err


def test_missing_udp_peer_and_duration_end_exit_cleanly():
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.bind(("127.0.0.1", 0))
    port = s.getsockname()[1]
    s.close()   # nobody listens there: ICMP port unreachable
    r = subprocess.run(SITL + ["--out", f"udpout:127.0.0.1:{port}", "--fast", "--duration", "5"],
                       capture_output=True, timeout=60)
    assert r.returncode == 0, r.stderr
    assert b"duration reached" in r.stderr


def test_tcp_server_serves_a_client():
    s = socket.socket()
    s.bind(("127.0.0.1", 0))
    port = s.getsockname()[1]
    s.close()
    proc = subprocess.Popen(SITL + ["--out", f"tcpin:127.0.0.1:{port}", "--speedup", "2", "--duration", "60", "-q"],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    try:
        c = None
        for _ in range(50):
            try:
                c = socket.create_connection(("127.0.0.1", port), timeout=1)
                break
            except OSError:
                time.sleep(0.1)
        assert c is not None
        mav, parser = _gcs()
        c.sendall(mav.command_long_encode(1, 1, mavlink.MAV_CMD_REQUEST_MESSAGE, 0,
                                          mavlink.MAVLINK_MSG_ID_AUTOPILOT_VERSION, 0, 0, 0, 0, 0, 0).pack(mav))
        got, end = [], time.monotonic() + 2.0
        while time.monotonic() < end:
            data = c.recv(65536)
            got.extend(m for m in parser.parse_buffer(data) or [] if m.get_type() != "BAD_DATA")
        types = {m.get_type() for m in got}
        assert {"HEARTBEAT", "RAW_IMU", "AUTOPILOT_VERSION", "COMMAND_ACK"} <= types
        c.close()
    finally:
        proc.send_signal(signal.SIGTERM)
        _, err = proc.communicate(timeout=10)
    assert proc.returncode == 0, err


def test_serial_pty():
    import tty

    master, slave = os.openpty()
    tty.setraw(master)
    tty.setraw(slave)
    name = os.ttyname(slave)
    proc = subprocess.Popen(SITL + ["--out", f"{name}:921600", "--speedup", "2", "--duration", "60", "-q"],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    try:
        mav, parser = _gcs()
        got, end = [], time.monotonic() + 1.5
        os.set_blocking(master, False)
        while time.monotonic() < end:
            try:
                data = os.read(master, 65536)
            except BlockingIOError:
                time.sleep(0.01)
                continue
            got.extend(m for m in parser.parse_buffer(data) or [] if m.get_type() != "BAD_DATA")
        types = {m.get_type() for m in got}
        assert {"HEARTBEAT", "RAW_IMU", "GPS_RAW_INT", "SCALED_PRESSURE"} <= types
        # commands come back over the same serial line
        os.write(master, mav.command_long_encode(1, 1, mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, 0, 30, 500000,
                                                 0, 0, 0, 0, 0).pack(mav))
        acks, end = [], time.monotonic() + 1.0
        while time.monotonic() < end and not acks:
            try:
                data = os.read(master, 65536)
            except BlockingIOError:
                time.sleep(0.01)
                continue
            acks.extend(m for m in parser.parse_buffer(data) or [] if m.get_type() == "COMMAND_ACK")
        assert acks and acks[0].result == mavlink.MAV_RESULT_ACCEPTED
    finally:
        proc.send_signal(signal.SIGTERM)
        _, err = proc.communicate(timeout=10)
        os.close(master)
        os.close(slave)
    assert proc.returncode == 0, err


def test_bad_arguments_are_clear_errors():
    r = subprocess.run(SITL + ["--tlog", "/tmp/x.tlog", "--fault", "bogus"], capture_output=True, timeout=30)
    assert r.returncode == 2 and b"unknown fault" in r.stderr
    r = subprocess.run(SITL + ["--out", "carrier-pigeon:1"], capture_output=True, timeout=30)
    assert r.returncode == 2 and b"unknown output" in r.stderr
    r = subprocess.run(SITL, capture_output=True, timeout=30)
    assert r.returncode == 2


def test_param_request_read_and_list_like_ardupilot():
    """The airspeed calibration an estimator needs, answered as ArduPilot does:
    by name, by index, the whole list; an unknown name gets no answer."""
    peer = UdpPeer()
    proc = subprocess.Popen(SITL + ["--out", f"udpout:127.0.0.1:{peer.port}", "--speedup", "1", "--duration", "600",
                                    "--arspd-ratio", "2.35", "-q"], stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    try:
        end = time.monotonic() + 15.0
        while not peer.recv_for(0.2) and time.monotonic() < end:  # the simulator starting on a busy machine
            pass
        peer.send(peer.mav.param_request_read_encode(1, 1, b"ARSPD_RATIO", -1))
        peer.send(peer.mav.param_request_read_encode(1, 1, b"NO_SUCH_PARAM", -1))
        peer.send(peer.mav.param_request_read_encode(1, 1, b"", 2))
        got = peer.params_for(2, 2.0)
        assert [(m.param_id, m.param_index) for m in got] == [("ARSPD_RATIO", 4), ("ARSPD_USE", 2)]
        assert got[0].param_value == pytest.approx(2.35, rel=1e-6)
        assert got[0].param_type == mavlink.MAV_PARAM_TYPE_REAL32 and got[1].param_value == 1.0
        peer.send(peer.mav.param_request_list_encode(1, 1))
        listed = peer.params_for(None, 2.0)
        assert [m.param_index for m in listed] == list(range(listed[0].param_count))
        assert {"ARSPD_TYPE", "ARSPD_RATIO", "ARSPD2_RATIO", "ARSPD_PRIMARY"} <= {m.param_id for m in listed}
    finally:
        proc.terminate()
        _, err = proc.communicate(timeout=10)
        peer.sock.close()
    assert proc.returncode == 0, err
