"""UDP datagrams into messages: the one-frame path and the types nobody reads.

``parse_datagram`` hands a datagram that is exactly one MAVLink 2 frame to
pymavlink's ``decode`` and everything else to pymavlink's stream parser
(``parse_datagram_robust``); with ``wanted`` it leaves frames of other known
types undecoded. Here: the two paths give the same messages for every
datagram of a simulator flight and for hostile ones, and over a real UDP
socket a link decodes exactly the wanted types, counts the others, and still
counts every damaged frame.
"""

from __future__ import annotations

import random
import socket
import subprocess
import time

import pytest

from mavekf.config import load_config
from mavekf.decode.mavlink_to_si import TRUTH_TYPES, MavlinkDecoder
from mavekf.link.connections import Link, parse_datagram, parse_datagram_robust, setup_dialect
from mavekf.pipeline import Sink
from mavekf.sitl_process import free_udp_port, sitl_command

mavlink = setup_dialect("ardupilotmega")


@pytest.fixture(scope="module")
def sim_datagrams(tmp_path_factory) -> list:
    """Every packet of a 20-s simulator flight (truth messages included), as bytes."""
    from pymavlink import mavutil

    path = tmp_path_factory.mktemp("udp") / "sim20.tlog"
    subprocess.run(sitl_command("--tlog", str(path), "--duration", "20", "--seed", "4", "-q"), check=True, capture_output=True, timeout=120)
    conn = mavutil.mavlink_connection(str(path), dialect="ardupilotmega")
    out = []
    while (m := conn.recv_msg()) is not None:
        if m.get_type() != "BAD_DATA":
            out.append(bytes(m.get_msgbuf()))
    conn.close()
    return out


def _key(m):
    return (m.get_type(), bytes(m.get_msgbuf()) if m.get_type() != "BAD_DATA" else bytes(m.data), m.to_dict() if m.get_type() != "BAD_DATA" else None)


def _same(a: list, b: list) -> bool:
    return [_key(m) for m in a] == [_key(m) for m in b]


def _parser():
    p = mavlink.MAVLink(None)
    p.robust_parsing = True
    return p


def _hostile(rng: random.Random, good: list) -> list:
    """Datagrams that are not one clean frame, or one damaged frame."""
    out = []
    for _ in range(400):
        g = rng.choice(good)
        kind = rng.randrange(7)
        if kind == 0:  # a CRC failure
            d = bytearray(g)
            d[rng.randrange(10, len(d))] ^= 1 << rng.randrange(8)
            out.append(bytes(d))
        elif kind == 1:  # two frames in one datagram
            out.append(g + rng.choice(good))
        elif kind == 2:  # a frame with garbage before or after
            junk = bytes(rng.getrandbits(8) for _ in range(rng.randint(1, 30)))
            out.append(junk + g if rng.random() < 0.5 else g + junk)
        elif kind == 3:  # truncated
            out.append(g[:rng.randrange(1, len(g))])
        elif kind == 4:  # an unknown message id, CRC "right" for nothing
            d = bytearray(g)
            d[7], d[8], d[9] = 0xFE, 0xFF, 0x00
            out.append(bytes(d))
        elif kind == 5:  # a length byte that no longer matches
            d = bytearray(g)
            d[1] = (d[1] + rng.randint(1, 40)) & 0xFF
            out.append(bytes(d))
        else:  # pure noise starting with the magic byte
            out.append(b"\xfd" + bytes(rng.getrandbits(8) for _ in range(rng.randint(11, 60))))
    return out


@pytest.mark.no_wall_clock
def test_one_frame_path_equals_pymavlink_stream_parser(sim_datagrams):
    fast, robust = _parser(), _parser()
    n_fast = 0
    for d in sim_datagrams + _hostile(random.Random(5), sim_datagrams):
        a = parse_datagram(fast, d)
        b = parse_datagram_robust(robust, d)
        assert a is not None and _same(a, b), d.hex()
        n_fast += len(a) == 1 and a[0].get_type() != "BAD_DATA"
    assert n_fast == len(sim_datagrams)  # every clean datagram one message; no hostile one


def test_a_link_decodes_only_the_wanted_types_and_counts_every_damaged_frame(sim_datagrams):
    rng = random.Random(9)
    wanted = MavlinkDecoder().message_types - TRUTH_TYPES
    sent = [mavlink.MAVLink(None).decode(bytearray(d)).get_type() for d in sim_datagrams]
    n_unwanted = sum(t not in wanted for t in sent)
    assert n_unwanted > 1000 and len(sent) - n_unwanted > 1000  # the simulator's truth, and the sensors
    # damaged frames: CRC failures of wanted types, counted as bad; of unwanted types, only skipped (never decoded)
    damaged = []
    for d, t in zip(sim_datagrams, sent):
        if t in wanted and rng.random() < 0.05:
            b = bytearray(d)
            b[-1] ^= 0x55
            damaged.append(bytes(b))
    port = free_udp_port()
    link = Link(f"udpin:127.0.0.1:{port}")
    link.conn.port.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 22)
    link.want(wanted)
    tx = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    got = []
    try:
        everything = sim_datagrams + damaged
        for i in range(0, len(everything), 64):
            for d in everything[i:i + 64]:
                tx.sendto(d, ("127.0.0.1", port))
            deadline = time.monotonic() + 2.0
            while len(got) + link.skipped_frames < min(i + 64, len(sim_datagrams)) and time.monotonic() < deadline:
                got.extend(link.recv())
        idle = 0
        while idle < 5:  # what loopback still holds
            msgs = link.recv()
            got.extend(msgs)
            idle = 0 if msgs else idle + 1
            time.sleep(0.01)
    finally:
        tx.close()
        link.close()
    assert [m.get_type() for m in got] == [t for t in sent if t in wanted]
    assert link.skipped_frames == n_unwanted
    assert link.bad_frames >= len(damaged) > 50  # each at least once (the parser's restarts inside it count too)
    assert link.bytes_in == sum(map(len, everything))


class _RefSink(Sink):
    def on_reference(self, ref, log_time_s):
        pass


class _InputSink(Sink):
    def on_input(self, msg, log_time_s):
        pass


@pytest.mark.parametrize("sink, truth_decoded, everything", [(None, False, False), (_RefSink(), True, False), (_InputSink(), True, True)])
def test_the_daemon_decodes_what_its_sinks_read(sink, truth_decoded, everything):
    from mavekf.daemon import Daemon

    d = Daemon(load_config(), f"udpin:127.0.0.1:{free_udp_port()}", [f"udpout:127.0.0.1:{free_udp_port()}"],
               extra_sinks=[sink] if sink is not None else [])
    try:
        ids = {n: i for i, c in mavlink.mavlink_map.items() for n in [c.msgname]}
        if everything:
            assert d.master.wanted is None
        else:
            assert d.master.wanted is not None
            assert {ids["RAW_IMU"], ids["SCALED_PRESSURE"], ids["COMMAND_LONG"], ids["PARAM_REQUEST_LIST"]} <= d.master.wanted
            assert (ids["SIMSTATE"] in d.master.wanted) == truth_decoded
            assert ids["SYSTEM_TIME"] not in d.master.wanted
        out = d.outs[0]
        assert out.wanted is not None and ids["COMMAND_LONG"] in out.wanted and ids["RAW_IMU"] not in out.wanted
    finally:
        d.close()


def test_a_sink_added_later_sees_what_it_reads():
    """The daemon re-derives what its master decodes when a sink joins the
    pipeline after start-up: a SIMSTATE datagram over a real socket is skipped
    before, decoded once a reference sink is added, and a SYSTEM_TIME (read by
    nothing in the estimator) once a sink wants every input."""
    from mavekf.daemon import Daemon

    port = free_udp_port()
    d = Daemon(load_config(), f"udpin:127.0.0.1:{port}", [])
    tx = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    src = mavlink.MAVLink(None, srcSystem=1, srcComponent=1)
    simstate = src.simstate_encode(0.1, -0.2, 1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 473977418, 85455939).pack(src)
    system_time = src.system_time_encode(1_700_000_000_000_000, 1234).pack(src)

    def received(datagram) -> list:
        tx.sendto(datagram, ("127.0.0.1", port))
        skipped = d.master.skipped_frames
        deadline = time.monotonic() + 2.0
        while time.monotonic() < deadline:
            msgs = d.master.recv()
            if msgs or d.master.skipped_frames > skipped:
                return [m.get_type() for m in msgs]
            time.sleep(0.005)
        raise AssertionError("nothing arrived")

    try:
        assert received(simstate) == []
        d.pipeline.add_sink(_RefSink())
        assert received(simstate) == ["SIMSTATE"]
        assert received(system_time) == []
        d.pipeline.add_sink(_InputSink())
        assert d.master.wanted is None
        assert received(system_time) == ["SYSTEM_TIME"]
    finally:
        tx.close()
        d.close()
