"""Fuzz the whole input path: bytes → pymavlink (the live links' resynchronising
parser, and the tlog reader) → MavlinkDecoder → Pipeline → CascadedEKF.

More than 100 000 hostile frames (random bytes, bit flips, truncated frames,
false lengths, NaN / absurd fields with a valid CRC, stale re-sends, unknown
message ids, another vehicle's IMU; see ``faultgen``) are spread at random
between the frames of a valid 300 s autopilot stream, and the stream is cut
into reads of arbitrary size as a serial port delivers it. Nothing may raise,
every estimate must stay finite, and every good message must come out as
exactly one sample: the count of good messages accepted equals the count sent.
"""

from __future__ import annotations

import math
import random
import struct

import pytest

from mavekf.config import MavekfConfig
from mavekf.decode.mavlink_to_si import MavlinkDecoder
from mavekf.estimation.cascade import CascadedEKF
from mavekf.link.connections import parse_all, setup_dialect
from mavekf.pipeline import Pipeline, Sink
from mavekf.samples import GpsFix, ImuSample, PressureSample
from mavekf.sitl_process import free_udp_port

from faultgen import BAD_KINDS, FlightStream, mixed_stream

N_BAD = 100_000
DURATION_S = 300.0


class Collect(Sink):
    """Checks every estimate as it is made."""

    def __init__(self):
        self.n = 0
        self.bad = []
        self.nav_seen = False

    def on_estimate(self, est, due, log_time_s, boot_time_s):
        self.n += 1
        h = est.health
        # unknown is NaN inside the program (never published); known must be finite
        att = (est.roll_rad, est.pitch_rad, est.p_rps, est.q_rps, est.r_rps)
        if h.attitude_ok and not all(math.isfinite(v) for v in att):
            self.bad.append((est.time_s, "attitude", att))
        if h.heading_ok and not math.isfinite(est.yaw_rad):
            self.bad.append((est.time_s, "heading", est.yaw_rad))
        if not all(math.isfinite(v) for v in (est.p_rps, est.q_rps, est.r_rps)):
            self.bad.append((est.time_s, "rates", att))
        if est.health.navigation_ok:
            self.nav_seen = True
            nav = (est.lat_deg, est.lon_deg, est.north_m, est.east_m, est.groundspeed_mps, est.course_rad,
                   est.wind_north_mps, est.wind_east_mps, est.airspeed_mps)
            if not all(math.isfinite(v) for v in nav):
                self.bad.append((est.time_s, "navigation", nav))


class CountingDecoder(MavlinkDecoder):
    """The production decoder; records which samples it handed on (by time)."""

    def __init__(self, *a, **k):
        super().__init__(*a, **k)
        self.out = {"imu": [], "pressure": [], "gps": []}

    def feed(self, msg):
        samples = super().feed(msg)
        for s in samples:
            k = type(s)
            if k is ImuSample:  # by its message's time (the sample is stamped before the INS low-pass: imu_delay.py)
                self.out["imu"].append(round(s.time_s + self.imu_delay_s, 4))
            elif k is PressureSample:
                self.out["pressure"].append((round(s.time_s, 4), s.diff_pa is not None))
            elif k is GpsFix:
                self.out["gps"].append((round(s.time_s, 4), s.fix_type))
        return samples


def _good_times(duration_s, imu_hz=100):
    """The times of the good IMU / pressure / GPS frames the generator sends."""
    fs = FlightStream(0, imu_hz=imu_hz)
    per_p, per_g = imu_hz // 20, imu_hz // 5
    n = int(round(duration_s * imu_hz))
    imu = [round(fs.t0 + i / imu_hz, 4) for i in range(n)]
    return imu, imu[::per_p], imu[::per_g]


def _check_accounting(dec, stats, duration_s):
    imu_t, p_t, g_t = _good_times(duration_s)
    assert stats.good == {"imu": len(imu_t), "pressure": len(p_t), "gps": len(g_t)}
    # every good IMU message became exactly one sample, and nothing else did
    assert sorted(dec.out["imu"]) == imu_t
    # every good SCALED_PRESSURE became one sample with its airspeed; the only
    # other pressure samples are the NaN-pitot packets, whose static pressure
    # is valid (passed on without differential pressure, the pitot part counted)
    good_p = [t for t, has_diff in dec.out["pressure"] if has_diff]
    assert sorted(good_p) == p_t
    partial = [t for t, has_diff in dec.out["pressure"] if not has_diff]
    assert len(partial) == dec.rejected.get("SCALED_PRESSURE.diff_implausible", 0)
    # every good 3D fix exactly once; a packet can pass MAVLink's 16-bit CRC by
    # chance (about 1 in 65 536 false starts): such a phantom must not be a 3D fix
    fixes = [t for t, fix in dec.out["gps"] if fix >= 3]
    assert sorted(fixes) == g_t
    phantoms = [x for x in dec.out["gps"] if x[1] < 3]
    assert len(phantoms) <= 3
    # the bad ones were seen and counted, by reason
    rej = dec.rejected
    assert rej.get("SCALED_PRESSURE.pressure.nonfinite", 0) > 0
    assert rej.get("GPS_RAW_INT.absurd", 0) > 0
    assert rej.get("RAW_IMU.duplicate", 0) + rej.get("RAW_IMU.reordered", 0) > 0
    assert rej.get("GPS_RAW_INT.duplicate", 0) + rej.get("GPS_RAW_INT.reordered", 0) > 0
    assert dec.ignored.get("other_sender", 0) > 0  # the other vehicle's IMU


def _run_pipeline(messages_iter, dec):
    sink = Collect()
    ekf = CascadedEKF(MavekfConfig().estimator)
    pipe = Pipeline(dec, ekf, [sink])
    for m in messages_iter:
        pipe.process(m)
    return pipe, ekf, sink


@pytest.mark.slow
def test_fuzz_live_parser_decoder_pipeline():
    chunks, stats = mixed_stream(seed=11, duration_s=DURATION_S, n_bad=N_BAD)
    assert sum(stats.bad.values()) == N_BAD >= 100_000
    assert all(stats.bad[k] > 10_000 for k in BAD_KINDS)
    blob = b"".join(chunks)
    # a serial port delivers arbitrary slices of the byte stream
    rng = random.Random(5)
    reads, i = [], 0
    while i < len(blob):
        n = rng.choice((1, 7, 64, 300, 1024, 4096))
        reads.append(blob[i:i + n])
        i += n
    # a stream that goes on: a false length at the very end must not hold the
    # last good frames hostage (live, more bytes always follow)
    reads.append(bytes(300))

    mavlink = setup_dialect()
    mav = mavlink.MAVLink(None)
    mav.robust_parsing = True
    dec = CountingDecoder(MavekfConfig().input)

    def messages():
        for r in reads:
            yield from parse_all(mav, r)

    pipe, ekf, sink = _run_pipeline(messages(), dec)
    assert pipe.errors == {}, pipe.errors          # nothing raised inside either
    assert sink.bad == []                          # every estimate finite
    assert sink.n > 0.9 * DURATION_S * 50          # and they kept coming (50 Hz outputs)
    assert sink.nav_seen and ekf.estimate.health.navigation_ok and ekf.estimate.health.attitude_ok
    _check_accounting(dec, stats, DURATION_S)


def test_fuzz_tlog_reader(tmp_path):
    """The same kind of stream written as a damaged tlog (garbage between
    records, bad packets with plausible timestamps) read by the replay reader."""
    from mavekf.link.tlog_source import TlogSource

    seed, dur, n_bad = 12, 120.0, 20_000
    stream = FlightStream(seed)
    from faultgen import BadFrames

    bad = BadFrames(seed, stream)
    rng = random.Random(seed)
    epoch = 1_750_000_000.0
    parts = []
    sent = {"imu": 0, "pressure": 0, "gps": 0}
    goods = list(stream.frames(dur))
    slots = [0] * len(goods)
    for _ in range(n_bad):
        slots[rng.randrange(1, len(goods))] += 1
    for frame, nb in zip(goods, slots):
        ts = struct.pack(">Q", int((epoch + frame.time_s) * 1e6))
        for _ in range(nb):
            b = bad.make(frame.time_s)
            # half the garbage comes with a tlog timestamp, half raw in the middle
            parts.append((ts if rng.random() < 0.5 else b"") + b.data)
        parts.append(ts + frame.data)
        if frame.kind in sent:
            sent[frame.kind] += 1
            bad.note_good(frame.data)
    path = tmp_path / "damaged.tlog"
    path.write_bytes(b"".join(parts))

    dec = CountingDecoder(MavekfConfig().input)
    src = TlogSource(path, decode_types=dec.message_types, yield_raw=False)
    pipe, ekf, sink = _run_pipeline((m for _, m in src), dec)
    assert pipe.errors == {} and sink.bad == [] and sink.nav_seen
    assert src.stats.damaged and src.stats.bytes_skipped > 0
    imu_t, p_t, g_t = _good_times(dur)
    # Never a sample that was not sent, never one twice, and the whole file read
    # past its damage. A tlog has no resynchronisation marker and the reader
    # frames the packets it does not decode without a CRC check, so a damaged
    # record whose false length ends exactly on a record boundary (about 2 % of
    # the false-length records here, with a valid timestamp before them) can
    # hide the records it covers: at most 0.5 % of the good ones.
    for got, sent_t in ((dec.out["imu"], imu_t), ([t for t, d in dec.out["pressure"] if d], p_t),
                        ([t for t, f in dec.out["gps"] if f >= 3], g_t)):
        assert len(set(got)) == len(got) and set(got) <= set(sent_t)
        assert len(got) >= 0.995 * len(sent_t), (len(got), len(sent_t))
    assert max(dec.out["imu"]) == imu_t[-1]



def test_fuzz_over_real_udp_link():
    """Datagrams of good and hostile frames over a real UDP socket into the
    daemon's :class:`~mavekf.link.connections.Link` (``udpin:``), as a router
    or a noisy radio bridge delivers them. Garbage never spans datagrams here
    in a way that could hide a good frame: each datagram ends on a frame
    boundary, as a MAVLink sender's datagrams do."""
    import socket
    import time

    from mavekf.link.connections import Link

    from faultgen import BadFrames

    seed, dur, n_bad = 13, 60.0, 20_000
    stream = FlightStream(seed)
    bad = BadFrames(seed, stream)
    rng = random.Random(seed)
    goods = list(stream.frames(dur))
    slots = [0] * len(goods)
    for _ in range(n_bad):
        slots[rng.randrange(1, len(goods))] += 1
    datagrams, cur = [], []
    for frame, nb in zip(goods, slots):
        for _ in range(nb):
            cur.append(bad.make(frame.time_s).data)
        cur.append(frame.data)
        if frame.kind != "heartbeat":
            bad.note_good(frame.data)
        if rng.random() < 0.3 or sum(map(len, cur)) > 1000:
            datagrams.append(b"".join(cur))
            cur = []
    datagrams.append(b"".join(cur))

    port = free_udp_port()
    link = Link(f"udpin:127.0.0.1:{port}")
    assert link.up
    link.conn.port.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 22)
    dec = CountingDecoder(MavekfConfig().input)
    sink = Collect()
    pipe = Pipeline(dec, CascadedEKF(MavekfConfig().estimator), [sink])
    tx = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    try:
        for i in range(0, len(datagrams), 32):
            for d in datagrams[i:i + 32]:
                tx.sendto(d, ("127.0.0.1", port))
            idle = 0
            while idle < 3:  # drain what loopback has delivered
                msgs = link.recv()
                if msgs:
                    idle = 0
                    for m in msgs:
                        pipe.process(m)
                else:
                    idle += 1
                    time.sleep(0.0005)
    finally:
        tx.close()
        link.close()
    assert pipe.errors == {} and sink.bad == [] and sink.nav_seen
    assert link.up is False or link.errors == 0
    imu_t, p_t, g_t = _good_times(dur)
    assert sorted(dec.out["imu"]) == imu_t
    assert sorted(t for t, d in dec.out["pressure"] if d) == p_t
    assert sorted(t for t, f in dec.out["gps"] if f >= 3) == g_t
