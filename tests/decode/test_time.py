"""Time handling: the messages' own clocks, duplicates, reordering, reboots, jumps."""

from __future__ import annotations

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from mavekf.config import InputConfig
from mavekf.decode.mavlink_to_si import MavlinkDecoder
from mavekf.decode.timebase import DUPLICATE, NEW, REORDERED, SUSPECT, TimeBase
from mavekf.samples import GpsFix, ImuSample, PressureSample

from decode_helpers import Wire, gps_raw, heartbeat, raw_imu, scaled_pressure

MESSAGE_TIMES = InputConfig(imu_filter_delay_s=0.0)
"""IMU samples at their messages' times (not before ArduPilot's INS low-pass, imu_delay.py): the time
base is what these tests are about."""


def run(dec, wire, msgs):
    out = []
    for m in msgs:
        out.extend(dec.feed(wire.msg(m)))
    return out


def imus(samples):
    return [s for s in samples if isinstance(s, ImuSample)]


def test_timebase_classification():
    tb = TimeBase(reboot_back_s=5.0, max_jump_s=10.0, confirm=3)
    assert tb.stamp("a", 100.0) == NEW
    assert tb.stamp("a", 100.0) == DUPLICATE
    assert tb.stamp("a", 100.02) == NEW
    assert tb.stamp("a", 100.01) == REORDERED
    assert tb.stamp("b", 100.01) == NEW  # another stream may lag the clock a little
    assert tb.stamp("a", 3.0) == SUSPECT and tb.boot == 0
    assert tb.stamp("a", 100.04) == NEW  # one odd stamp: not a reboot
    assert tb.now == pytest.approx(100.04)


def test_duplicate_packets_dropped_and_counted():
    dec, w = MavlinkDecoder(MESSAGE_TIMES), Wire()
    out = run(dec, w, [heartbeat(1), raw_imu(1_000_000), raw_imu(1_000_000), raw_imu(1_020_000), raw_imu(1_020_000)])
    assert [s.time_s for s in imus(out)] == pytest.approx([1.0, 1.02])
    assert dec.rejected["RAW_IMU.duplicate"] == 2


def test_reordered_samples_dropped():
    dec, w = MavlinkDecoder(MESSAGE_TIMES), Wire()
    out = run(dec, w, [heartbeat(1), raw_imu(1_000_000), raw_imu(1_040_000), raw_imu(1_020_000), raw_imu(1_060_000)])
    assert [s.time_s for s in imus(out)] == pytest.approx([1.0, 1.04, 1.06])
    assert dec.rejected["RAW_IMU.reordered"] == 1


def test_gps_repeats_at_stream_rate_are_deduplicated():
    """ArduPilot sends GPS_RAW_INT at 10 Hz from a 5 Hz receiver: same time_usec twice."""
    dec, w = MavlinkDecoder(MESSAGE_TIMES), Wire()
    msgs = [heartbeat(1)]
    for i in range(10):  # 1 s at 10 Hz
        msgs.append(raw_imu(10_000_000 + 100_000 * i))
        fix_t = 9_900_000 + 200_000 * (i // 2)
        msgs.append(gps_raw(fix_t, lat=473977420 + 10 * (i // 2)))
    fixes = [s for s in run(dec, w, msgs) if isinstance(s, GpsFix)]
    assert len(fixes) == 5
    assert [f.time_s for f in fixes] == pytest.approx([9.9, 10.1, 10.3, 10.5, 10.7])
    assert dec.rejected["GPS_RAW_INT.duplicate"] == 5


def test_scaled_pressure_repeats_of_a_slower_baro_are_dropped():
    dec, w = MavlinkDecoder(MESSAGE_TIMES), Wire()
    msgs = [heartbeat(1)]
    for i in range(10):  # 25 Hz stream, baro updating at 10 Hz: values repeat
        msgs.append(scaled_pressure(1000 + 40 * i, 1000.0 + 0.01 * int(i * 0.4), 0.0, 2000))
    out = [s for s in run(dec, w, msgs) if isinstance(s, PressureSample)]
    assert len(out) == len({round(1000.0 + 0.01 * int(i * 0.4), 4) for i in range(10)}) == 4
    assert dec.rejected["SCALED_PRESSURE.repeat"] == 6


def test_reboot_detected_increments_boot():
    dec, w = MavlinkDecoder(MESSAGE_TIMES), Wire()
    msgs = [heartbeat(1)] + [raw_imu(300_000_000 + 20_000 * i) for i in range(10)]
    msgs += [raw_imu(1_500_000 + 20_000 * i) for i in range(10)]  # clock restarts: rebooted
    out = imus(run(dec, w, msgs))
    events = dec.pop_events()
    assert any(k == "reboot" for k, _ in events)
    assert dec.boot == 1
    before = [s for s in out if s.boot == 0]
    after = [s for s in out if s.boot == 1]
    assert len(before) == 10
    assert len(after) == 8  # two stamps wait for confirmation, the third re-bases the clock
    assert after[0].time_s == pytest.approx(1.54)
    assert dec.rejected["RAW_IMU.time_suspect"] == 2


def test_single_absurd_time_is_not_a_reboot_or_jump():
    dec, w = MavlinkDecoder(MESSAGE_TIMES), Wire()
    msgs = [heartbeat(1), raw_imu(5_000_000), raw_imu(5_020_000), raw_imu(4_000_000_000_000), raw_imu(5_040_000), raw_imu(12), raw_imu(5_060_000)]
    out = imus(run(dec, w, msgs))
    assert [s.time_s for s in out] == pytest.approx([5.0, 5.02, 5.04, 5.06])
    assert dec.boot == 0
    assert not [e for e in dec.pop_events() if e[0] in ("reboot", "jump")]


def test_forward_time_jump_confirmed():
    dec, w = MavlinkDecoder(MESSAGE_TIMES), Wire()
    msgs = [heartbeat(1)] + [raw_imu(5_000_000 + 20_000 * i) for i in range(3)] + [raw_imu(65_000_000 + 20_000 * i) for i in range(5)]
    out = imus(run(dec, w, msgs))
    assert [k for k, _ in dec.pop_events() if k in ("reboot", "jump")] == ["jump"]
    assert dec.boot == 0
    assert out[-1].time_s == pytest.approx(65.08)
    assert len(out) == 3 + 3


def test_messages_without_time_get_latest_autopilot_time():
    dec, w = MavlinkDecoder(MESSAGE_TIMES), Wire()
    sim = mavlink.MAVLink_simstate_message(0.1, 0.2, 0.3, 0, 0, 0, 0, 0, 0, 0, 0)
    out = run(dec, w, [heartbeat(1), sim, raw_imu(7_000_000), mavlink.MAVLink_attitude_message(7010, 0, 0, 0, 0, 0, 0), sim])
    refs = [s for s in out if not isinstance(s, ImuSample)]
    assert [r.source for r in refs] == ["autopilot", "truth"]  # the first SIMSTATE had no clock yet
    assert refs[1].time_s == pytest.approx(7.01)


def test_real_tlog_with_two_reboots(shared_data):
    """A real ArduCopter log whose autopilot rebooted twice (boot time restarts)."""
    import os

    os.environ["MAVLINK20"] = "1"
    from pymavlink import mavutil

    path = shared_data / "brunoolivieri__mavlink-logs__20211208-151717.tlog"
    if not path.exists():
        pytest.skip("log not present")
    conn = mavutil.mavlink_connection(str(path), dialect="ardupilotmega")
    dec = MavlinkDecoder(MESSAGE_TIMES)
    last = {}
    while True:
        m = conn.recv_msg()
        if m is None:
            break
        for s in dec.feed(m):
            if isinstance(s, ImuSample):
                prev = last.get(s.boot)
                assert prev is None or s.time_s > prev  # monotonic within each boot
                last[s.boot] = s.time_s
    assert dec.boot == 2
    assert sorted(last) == [0, 1, 2]


def test_reordered_gps_fix_dropped():
    dec, w = MavlinkDecoder(MESSAGE_TIMES), Wire()
    msgs = [heartbeat(1), raw_imu(10_000_000), gps_raw(9_800_000, lat=1), raw_imu(10_100_000), gps_raw(10_000_000, lat=3),
            gps_raw(9_900_000, lat=2), raw_imu(10_200_000), gps_raw(10_200_000, lat=4)]
    fixes = [s for s in run(dec, w, msgs) if isinstance(s, GpsFix)]
    assert [round(f.time_s, 3) for f in fixes] == [9.8, 10.0, 10.2]
    assert dec.rejected["GPS_RAW_INT.reordered"] == 1
