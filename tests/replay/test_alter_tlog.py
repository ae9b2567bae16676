"""tools/alter_tlog.py: the sensors changed as asked, everything else as it was."""

from __future__ import annotations

import struct

import pytest


def _log(path):
    from pymavlink.dialects.v20 import ardupilotmega as mav

    m = mav.MAVLink(None, srcSystem=1, srcComponent=1)
    with open(path, "wb") as f:
        for k in range(20):
            t = 1.7e9 + 0.02 * k
            f.write(struct.pack(">Q", int(t * 1e6)) + m.raw_imu_encode(int(k * 20e3 + 5e6), 10, -20, -1000, 1, 2, 3, 100, 200, 300).pack(m))
            f.write(struct.pack(">Q", int(t * 1e6)) + m.scaled_pressure_encode(int(k * 20 + 5000), 1000.0, 2.0, 2500).pack(m))


def _read(path):
    from pymavlink import mavutil

    conn = mavutil.mavlink_connection(str(path), dialect="ardupilotmega")
    out = []
    while (msg := conn.recv_msg()) is not None:
        out.append(msg)
    return out


def test_offsets_scale_and_start_are_applied_and_the_rest_kept(tmp_path, load_tool):
    src, dst = tmp_path / "in.tlog", tmp_path / "out.tlog"
    _log(src)
    tool = load_tool("alter_tlog")
    alt = tool.parse_alterations(["mag-offset=30,-20,25", "gyro-bias=5,0,-5", "pitot-scale=0.5", "start=5.1"])
    counts = tool.alter(src, dst, alt)
    before, after = _read(src), _read(dst)
    assert counts["dropped"] == 10  # boot time 5.0-5.08 s: 5 IMU + 5 pressure messages
    imu = [m for m in after if m.get_type() == "RAW_IMU"]
    assert [m.time_usec for m in imu] == [m.time_usec for m in before if m.get_type() == "RAW_IMU"][5:]
    assert (imu[0].xmag, imu[0].ymag, imu[0].zmag) == (130, 180, 325)
    assert (imu[0].xgyro, imu[0].ygyro, imu[0].zgyro) == (6, 2, -2) and imu[0].xacc == 10
    assert {m.press_diff for m in after if m.get_type() == "SCALED_PRESSURE"} == {1.0}
    assert [round(m._timestamp, 2) for m in after] == [round(m._timestamp, 2) for m in before][10:]
    assert [m.get_seq() for m in after] == [m.get_seq() for m in before][10:]


def test_losses_and_noise_follow_the_seed(tmp_path, load_tool):
    src = tmp_path / "in.tlog"
    _log(src)
    tool = load_tool("alter_tlog")
    alt = tool.parse_alterations(["drop=0.3", "imu-noise=10,30"])
    runs = []
    for name, seed in (("a", 1), ("b", 1), ("c", 2)):
        tool.alter(src, tmp_path / f"{name}.tlog", alt, seed)
        runs.append([(m.get_type(), getattr(m, "xgyro", None)) for m in _read(tmp_path / f"{name}.tlog")])
    assert runs[0] == runs[1] and runs[0] != runs[2]
    assert 20 <= len(runs[0]) < 40


def test_an_unknown_alteration_is_refused(load_tool):
    with pytest.raises(ValueError, match="unknown alteration"):
        load_tool("alter_tlog").parse_alterations(["mag-offsets=1,2,3"])
    with pytest.raises(ValueError):
        load_tool("alter_tlog").parse_alterations(["gyro-bias=1,2"])


def test_gps_antenna_moves_each_fix_by_the_truths_attitude_and_rates(tmp_path, load_tool):
    """Heading east, level, yawing right at 0.5 rad/s, the antenna 1 m ahead
    of the IMU: the fixes move 1 m east and their velocity 0.5 m/s south; a
    repeated fix moves alike; GPS1_POS_X/Y/Z are sent first."""
    import math

    from pymavlink.dialects.v20 import ardupilotmega as mav

    src, dst = tmp_path / "in.tlog", tmp_path / "out.tlog"
    m = mav.MAVLink(None, srcSystem=1, srcComponent=1)
    with open(src, "wb") as f:
        def put(msg, t):
            f.write(struct.pack(">Q", int((1.7e9 + t) * 1e6)) + msg.pack(m))
        put(m.heartbeat_encode(1, 3, 0, 0, 0), 0.0)
        for k in range(60):
            t = 5.0 + 0.02 * k
            put(m.raw_imu_encode(int(t * 1e6), 0, 0, -1000, 0, 0, 500, 200, 0, 400), t)
            put(m.simstate_encode(0.0, 0.0, math.pi / 2, 0, 0, -9.8, 0.0, 0.0, 0.5, 473977420, 85455940), t)
            if k % 5 == 4:  # a 10 Hz stream of 5 Hz fixes
                fix_us = int(round((5.0 + 0.02 * (k - k % 10)) * 1e6))
                put(m.gps_raw_int_encode(fix_us, 3, 473977420, 85455940, 500000, 100, 150, 2000, 9000, 12), t)
    tool = load_tool("alter_tlog")
    tool.alter(src, dst, tool.parse_alterations(["gps-antenna=1,0,0"]))
    after = _read(dst)
    params = [(x.param_id, x.param_value) for x in after if x.get_type() == "PARAM_VALUE"]
    assert params == [("GPS1_POS_X", 1.0), ("GPS1_POS_Y", 0.0), ("GPS1_POS_Z", 0.0)]
    gps = [x for x in after if x.get_type() == "GPS_RAW_INT"]
    assert len(gps) == 12
    east_m = (gps[0].lon - 85455940) * 1e-7 * math.pi / 180 * 6378137.0 * math.cos(math.radians(47.397742))
    assert east_m == pytest.approx(1.0, abs=0.02) and gps[0].lat == 473977420 and gps[0].alt == 500000
    vn = gps[0].vel * 0.01 * math.cos(math.radians(gps[0].cog * 0.01))
    ve = gps[0].vel * 0.01 * math.sin(math.radians(gps[0].cog * 0.01))
    assert (vn, ve) == (pytest.approx(-0.5, abs=0.01), pytest.approx(20.0, abs=0.01))
    for a, b in zip(gps[0::2], gps[1::2]):
        assert a.time_usec == b.time_usec and (a.lat, a.lon, a.vel, a.cog) == (b.lat, b.lon, b.vel, b.cog)
