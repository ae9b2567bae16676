"""Our outgoing frames are pymavlink's, byte for byte.

``MavlinkStream.pack`` frames unsigned messages itself (``si_to_mavlink.frame``:
header, trimmed payload and CRC without pymavlink's per-message objects). Here
every message type of the dialect, with random field values (zeros, NaN,
extremes, short strings: the trailing-zero trimming), and every message our
encoder builds from real estimates, must come out exactly as pymavlink's own
``msg.pack(mav)`` writes it, and parse back through pymavlink.
"""

from __future__ import annotations

import copy
import math
import struct

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from mavekf.link.connections import setup_dialect
from mavekf.publish.si_to_mavlink import MavlinkEncoder, Wire, frame

mavlink = setup_dialect("ardupilotmega")

_INT_RANGES = {
    "uint8_t": (0, 255), "int8_t": (-128, 127), "uint16_t": (0, 65535), "int16_t": (-32768, 32767),
    "uint32_t": (0, 2**32 - 1), "int32_t": (-2**31, 2**31 - 1), "uint64_t": (0, 2**64 - 1), "int64_t": (-2**63, 2**63 - 1),
    "uint8_t_mavlink_version": (0, 255),
}


def _scalar(ftype: str):
    if ftype in ("float", "double"):
        f = st.floats(width=32 if ftype == "float" else 64, allow_nan=True, allow_infinity=True)
        return st.one_of(st.just(0.0), st.just(-0.0), f)
    lo, hi = _INT_RANGES[ftype]
    return st.one_of(st.just(0), st.just(hi), st.just(lo), st.integers(lo, hi))


def _field(ftype: str, n: int):
    if ftype == "char":
        return st.binary(min_size=1, max_size=1) if n == 0 else st.binary(max_size=n).map(lambda b: b.rstrip(b"\0"))
    if n == 0:
        return _scalar(ftype)
    return st.lists(_scalar(ftype), min_size=n, max_size=n)


_CLASSES = sorted(mavlink.mavlink_map.values(), key=lambda c: c.msgname)


@st.composite
def _values(draw):
    """A dialect class and its constructor's arguments."""
    cls = draw(st.sampled_from(_CLASSES))
    lengths = dict(zip(cls.ordered_fieldnames, cls.array_lengths))  # array_lengths are in wire order
    return cls, tuple(draw(_field(t, lengths[name])) for name, t in zip(cls.fieldnames, cls.fieldtypes))


def _messages():
    return _values().map(lambda cv: cv[0](*cv[1]))


@pytest.fixture(scope="module")
def sim_estimates(tmp_path_factory):
    """``(Estimate, time_s)`` at the output rates of a 40-s simulator flight
    (``mavekf-sitl``, replayed through the tlog reader, decoder and cascade)."""
    import subprocess

    from mavekf.config import MavekfConfig
    from mavekf.pipeline import Sink
    from mavekf.sitl_process import sitl_command
    from mavekf.wiring import build_pipeline, open_log, run_log

    path = tmp_path_factory.mktemp("enc") / "sim40.tlog"
    subprocess.run(sitl_command("--tlog", str(path), "--duration", "40", "--seed", "2", "-q"), check=True, capture_output=True, timeout=120)
    got = []

    class Grab(Sink):
        def on_estimate(self, est, due, log_time_s, boot_time_s):
            got.append((est, boot_time_s))

    log = open_log(path, MavekfConfig())
    run_log(build_pipeline(log.decoder, log.config, None, [Grab()]), log.source)
    return got


def _pymavlink_bytes(msg, seq: int, sysid: int, compid: int) -> bytes:
    mav = mavlink.MAVLink(None, srcSystem=sysid, srcComponent=compid)
    mav.seq = seq
    return bytes(copy.deepcopy(msg).pack(mav))


def _same_values(a, b) -> bool:
    for name in a.fieldnames:
        x, y = getattr(a, name), getattr(b, name)
        if isinstance(x, float) and math.isnan(x):
            if not math.isnan(y):
                return False
        elif isinstance(x, list):
            if struct.pack(f"{len(x)}d", *map(float, x)) != struct.pack(f"{len(y)}d", *map(float, y)):
                return False
        elif x != y and not (isinstance(x, float) and struct.pack("<f", x) == struct.pack("<f", y)):
            return False
    return True


@settings(max_examples=800, deadline=None)
@given(_messages(), st.integers(0, 255), st.integers(1, 255), st.integers(0, 255))
def test_every_message_type_frames_as_pymavlink_packs_it(msg, seq, sysid, compid):
    ours = frame(msg, seq, sysid, compid)
    assert ours == _pymavlink_bytes(msg, seq, sysid, compid)
    # a second framing (another link: its own sequence number) reuses the payload and is still exact
    assert frame(msg, (seq + 1) & 0xFF, sysid, compid) == _pymavlink_bytes(msg, (seq + 1) & 0xFF, sysid, compid)
    parsed = mavlink.MAVLink(None).decode(bytearray(ours))
    assert parsed.get_type() == msg.get_type() and parsed.get_seq() == seq


@settings(max_examples=800, deadline=None)
@given(_values(), st.integers(0, 255), st.integers(1, 255), st.integers(0, 255))
def test_a_wire_message_frames_as_its_pymavlink_message(cv, seq, sysid, compid):
    cls, values = cv
    w = Wire(cls, values)
    assert frame(w, seq, sysid, compid) == _pymavlink_bytes(cls(*values), seq, sysid, compid)
    assert frame(w, (seq + 7) & 0xFF, sysid, compid) == _pymavlink_bytes(cls(*values), (seq + 7) & 0xFF, sysid, compid)
    assert w.message().get_type() == cls.msgname == w.get_type()


def test_pymavlink_reads_back_what_it_was_given():
    # the check above compares bytes; this one that bytes carry the values (a NaN-free, exactly representable message)
    msg = mavlink.MAVLink_attitude_quaternion_message(123456, 0.5, -0.25, 0.125, 1.0, 0.0, -2.0, 4.0, [0.0, 1.5, 0.0, 0.0])
    back = mavlink.MAVLink(None).decode(bytearray(frame(msg, 7, 1, 191)))
    assert _same_values(msg, back)
    assert back.get_srcSystem() == 1 and back.get_srcComponent() == 191


def test_streams_of_real_estimates_are_pymavlink_bytes(sim_estimates):
    """Every message the encoder builds from a real flight's estimates, on two
    streams with different sequence numbers (each message framed on both)."""
    enc = MavlinkEncoder(sysid=7, compid=191)
    a, b = enc.stream(), enc.stream()
    b.mav.seq = 200
    n = 0
    for est, t in sim_estimates:
        enc.observe_wind(est, t)
        msgs = [enc.attitude_msg(est, t), enc.attitude_quaternion_msg(est, t), enc.wind_msg(est), enc.wind_cov_msg(est, t),
                enc.global_position_msg(est, t), enc.estimator_status_msg(est, t), enc.external_wind_msg(est, 1, 1),
                enc.heartbeat_msg(True, est.health.attitude_ok)]
        for m in msgs:
            if m is None:
                continue
            for s in (a, b):
                seq = s.seq
                assert s.pack(m) == _pymavlink_bytes(m, seq, 7, 191)
                n += 1
    assert n > 1000
    # what the live output sends: the same builders with wire=True (no pymavlink object), the same bytes
    w_enc = MavlinkEncoder(sysid=7, compid=191)
    c = w_enc.stream()
    c.mav.seq = 100
    sent: dict = {}
    for est, t in sim_estimates:
        w_enc.observe_wind(est, t)
        ref = [w_enc.attitude_msg(est, t), w_enc.attitude_quaternion_msg(est, t), w_enc.wind_msg(est), w_enc.wind_cov_msg(est, t),
               w_enc.global_position_msg(est, t), w_enc.estimator_status_msg(est, t)]  # (the first call sets the home altitude)
        wires = [w_enc.attitude_msg(est, t, True), w_enc.attitude_quaternion_msg(est, t, True), w_enc.wind_msg(est, True),
                 w_enc.wind_cov_msg(est, t, True), w_enc.global_position_msg(est, t, True),
                 w_enc.estimator_status_msg(est, t, True)]
        for r, w in zip(ref, wires):
            assert (r is None) == (w is None)
            if r is None:
                continue
            sent[r.get_type()] = sent.get(r.get_type(), 0) + 1
            assert isinstance(w, Wire) and not isinstance(r, Wire)
            seq = c.seq
            assert c.pack(w) == _pymavlink_bytes(r, seq, 7, 191)
    assert set(sent) == {"ATTITUDE", "ATTITUDE_QUATERNION", "WIND", "WIND_COV", "GLOBAL_POSITION_INT", "ESTIMATOR_STATUS"}
    assert min(sent.values()) > 100
    for m in enc.statustext_msgs("x" * 120, 6) + [enc.command_ack_msg(512, 0, 255, 190)]:
        seq = a.seq
        assert a.pack(m) == _pymavlink_bytes(m, seq, 7, 191)


def test_signed_streams_keep_pymavlink_packing():
    enc = MavlinkEncoder(sysid=1, compid=191, signing_key=bytes(range(32)))
    s = enc.stream()
    data = s.pack(enc.heartbeat_msg(True))
    assert data[2] & 0x01 and len(data) == 12 + data[1] + 13  # the signed flag, and the 13-byte signature
    w = Wire(mavlink.MAVLink_wind_message, (270.0, 5.0, 0.0))
    data = s.pack(w)
    assert data[2] & 0x01 and len(data) == 12 + data[1] + 13
    reader = mavlink.MAVLink(None)
    reader.signing.secret_key = bytes(range(32))
    m = reader.decode(bytearray(data))
    assert m.get_type() == "WIND" and m._signed and m.direction == 270.0
