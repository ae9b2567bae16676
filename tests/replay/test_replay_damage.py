"""The tlog reader: same messages as pymavlink's own reader, and damage read past with counts."""

from __future__ import annotations

import random
import struct

import pytest
from pymavlink import mavutil
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from mavekf.link.tlog_source import TlogSource
from mavekf.replay import replay_file
from mavekf.wiring import LogError

from replay_helpers import TlogMaker, tlog_records


def test_same_messages_as_mavutil(sim_tlog):
    ours = [(round(t, 6), m.get_type(), bytes(m.get_msgbuf())) for t, m in TlogSource(sim_tlog)]
    c = mavutil.mavlink_connection(str(sim_tlog), dialect="ardupilotmega")
    theirs = []
    while (m := c.recv_match()) is not None:
        theirs.append((round(m._timestamp, 6), m.get_type(), bytes(m.get_msgbuf())))
    assert ours == theirs


def test_type_filter_yields_raw_packets_with_their_bytes(sim_tlog):
    all_ = list(TlogSource(sim_tlog))
    filt = list(TlogSource(sim_tlog, decode_types={"RAW_IMU"}))
    assert len(filt) == len(all_)
    for (t1, a), (t2, b) in zip(all_, filt):
        assert t1 == t2 and a.get_type() == b.get_type()
        assert bytes(a.get_msgbuf()) == bytes(b._msgbuf)
    assert sum(1 for _, m in filt if m.get_type() == "RAW_IMU" and hasattr(m, "xacc")) > 5000
    dropped = list(TlogSource(sim_tlog, decode_types={"RAW_IMU"}, yield_raw=False))
    assert {m.get_type() for _, m in dropped} == {"RAW_IMU"}


def test_garbage_bad_crc_and_truncation_are_read_past(sim_tlog, tmp_path):
    data = sim_tlog.read_bytes()
    recs = [(a, b) for a, b, _ in tlog_records(data)]
    ids = [m for _, _, m in tlog_records(data)]
    n = len(recs)
    rng = random.Random(7)
    garbage = bytes(rng.randrange(256) for _ in range(5000))
    a = recs[n // 3][0]            # garbage inserted between two records
    # one packet with a flipped payload byte (CRC fails): a RAW_IMU, which the replay decodes
    # (a packet of a type no sink reads is passed over undecoded, its CRC unchecked)
    k = next(k for k in range(n // 2, n) if ids[k] == 27)
    bad_s, bad_e = recs[k]
    cut_s, cut_e = recs[-1]        # the last record cut in half
    damaged = bytearray(data[:a] + garbage + data[a:bad_s])
    pkt = bytearray(data[bad_s:bad_e])
    pkt[8 + 12] ^= 0x5A
    damaged += pkt + data[bad_e:cut_s] + data[cut_s:cut_s + (cut_e - cut_s) // 2]
    f = tmp_path / "damaged.tlog"
    f.write_bytes(bytes(damaged))

    src = TlogSource(f)
    got = list(src)
    st = src.stats
    assert len(got) == n - 2                 # only the two damaged packets are lost
    assert st.bytes_skipped == 5000 + (bad_e - bad_s)
    assert st.bad_packets == 1
    assert st.resyncs == 2
    assert st.truncated_tail_bytes == (cut_e - cut_s) // 2
    assert st.damaged and "5" in st.describe()
    # the good packets are exactly the originals
    good = [bytes(m.get_msgbuf()) for _, m in TlogSource(sim_tlog)]
    del good[n - 1]
    del good[k]
    assert [bytes(m.get_msgbuf()) for _, m in got] == good

    s = replay_file(f)
    assert s["reader"]["bytes_skipped"] == st.bytes_skipped
    assert any("damaged file read past" in x for x in s["notes"])
    assert s["estimates"] > 2000


def test_garbage_at_start_and_a_file_of_garbage(tmp_path):
    mk = TlogMaker(tmp_path / "g.tlog")
    for i in range(50):
        mk.write(mavlink.MAVLink_heartbeat_message(1, 3, 0, 0, 4, 3), i * 1.0)
    mk.close()
    good = (tmp_path / "g.tlog").read_bytes()
    f = tmp_path / "start.tlog"
    f.write_bytes(b"\xfe\xfd\x00garbage" * 20 + good)
    src = TlogSource(f)
    assert len(list(src)) == 50
    assert src.stats.bytes_skipped == 200
    junk = tmp_path / "junk.tlog"
    junk.write_bytes(bytes(random.Random(1).randrange(256) for _ in range(20000)))
    src = TlogSource(junk)
    assert list(src) == []
    assert src.stats.bytes_skipped + src.stats.truncated_tail_bytes == 20000
    with pytest.raises(LogError, match="no MAVLink record found"):
        replay_file(junk)
    empty = tmp_path / "empty.tlog"
    empty.write_bytes(b"")
    assert list(TlogSource(empty)) == []


def test_unknown_message_id_is_counted_not_fatal(tmp_path):
    """A message id the dialect does not know (another vendor's) is passed over."""
    mk = TlogMaker(tmp_path / "u.tlog")
    hb = mavlink.MAVLink_heartbeat_message(1, 3, 0, 0, 4, 3)
    mk.write(hb, 0.0)
    # a valid MAVLink 2 frame with msgid 0xABCDE (unknown): header + 4-byte payload + crc
    payload = b"\x01\x02\x03\x04"
    hdr = struct.pack("<BBBBBBBHB", 0xFD, len(payload), 0, 0, 7, 1, 1, 0xBCDE, 0x0A)
    mk.f.write(struct.pack(">Q", mk.t0 + 500_000) + hdr + payload + b"\x00\x00")
    mk.write(hb, 1.0)
    mk.close()
    src = TlogSource(tmp_path / "u.tlog")
    got = list(src)
    assert [m.get_type() for _, m in got][0] == "HEARTBEAT" and got[-1][1].get_type() == "HEARTBEAT"
    assert src.stats.unknown_packets == 1 and src.stats.bytes_skipped == 0
