"""tools/thin_imu_stream.py: one IMU message in N kept, everything else copied byte for byte."""

from __future__ import annotations

import struct


def test_one_imu_message_in_n_is_kept_and_the_rest_copied(tmp_path, load_tool):
    from pymavlink import mavutil
    from pymavlink.dialects.v20 import ardupilotmega as mav

    m = mav.MAVLink(None, srcSystem=1, srcComponent=1)
    src = tmp_path / "in.tlog"
    with open(src, "wb") as f:
        for k in range(12):
            t = 1.7e9 + 0.02 * k
            f.write(struct.pack(">Q", int(t * 1e6)) + m.raw_imu_encode(int(k * 20e3), k, 0, -1000, 0, 0, 0, 0, 0, 0).pack(m))
            if k % 4 == 0:
                f.write(struct.pack(">Q", int(t * 1e6)) + m.heartbeat_encode(1, 3, 0, 0, 0).pack(m))
    dst = tmp_path / "out.tlog"
    assert load_tool("thin_imu_stream").thin(src, dst, 3) == {"RAW_IMU": 4}
    conn = mavutil.mavlink_connection(str(dst), dialect="ardupilotmega")
    got = []
    while (msg := conn.recv_msg()) is not None:
        got.append((msg.get_type(), getattr(msg, "xacc", None), round(msg._timestamp, 2)))
    assert [g for g in got if g[0] == "RAW_IMU"] == [("RAW_IMU", k, round(1.7e9 + 0.02 * k, 2)) for k in (0, 3, 6, 9)]
    assert sum(1 for g in got if g[0] == "HEARTBEAT") == 3
