"""A PX4-style tlog (HIGHRES_IMU in SI, GPS_RAW_INT, ATTITUDE) written with pymavlink replays too."""

from __future__ import annotations

import math
import random

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from mavekf.replay import replay_file

from replay_helpers import TlogMaker


def test_px4_highres_imu_log(tmp_path):
    rng = random.Random(5)
    mk = TlogMaker(tmp_path / "px4.tlog")
    hb = mavlink.MAVLink_heartbeat_message(1, 12, 0, 0, 4, 3)  # fixed wing, MAV_AUTOPILOT_PX4
    roll = math.radians(3.0)  # standing still, banked 3° on the ground
    g = 9.80665
    for i in range(3000):  # 60 s at 50 Hz
        t = i * 0.02
        tu = int(t * 1e6) + 5000
        if i % 50 == 0:
            mk.write(hb, t)
        n = lambda s: rng.gauss(0.0, s)  # noqa: E731
        imu = mavlink.MAVLink_highres_imu_message(
            tu, n(0.05), -g * math.sin(roll) + n(0.05), -g * math.cos(roll) + n(0.05),  # f = C_bn (0, 0, -g)
            n(0.002), n(0.002), n(0.002), 0.21 + n(0.002), 0.01 + n(0.002), 0.42 + n(0.002),
            1013.25 + n(0.01), 0.0, 0.0, 25.0, 0x1FFF if i % 5 == 0 else 0x003F, 0)
        mk.write(imu, t)
        if i % 10 == 0:
            gps = mavlink.MAVLink_gps_raw_int_message(tu, 3, 473977420, 85455940, 500000, 80, 120, 0, 0, 14,
                                                      0, 1200, 2000, 200, 0, 0)
            mk.write(gps, t)
        if i % 5 == 0:
            mk.write(mavlink.MAVLink_attitude_message(int(t * 1000) + 5, roll, 0.0, 0.0, 0.0, 0.0, 0.0), t)
            # simulator truth as PX4 SITL / HIL sends it: attitude quaternion, position, speeds
            q = [math.cos(roll / 2), math.sin(roll / 2), 0.0, 0.0]
            mk.write(mavlink.MAVLink_hil_state_quaternion_message(tu, q, 0.0, 0.0, 0.0, 473977420, 85455940, 500000,
                                                                  0, 0, 0, 0, 0, 0, 0, -1000), t)
    mk.close()
    s = replay_file(tmp_path / "px4.tlog")
    assert s["samples"]["imu"] == 3000
    assert s["samples"]["pressure"] >= 500      # HIGHRES_IMU's pressure field, when flagged new
    assert s["estimates"] > 1000
    a = s["errors"]["autopilot"]["all"]
    assert a["roll_deg"]["n"] > 400
    assert a["roll_deg"]["rms"] < 1.0 and a["pitch_deg"]["rms"] < 1.0
    assert s["vehicle"]["fixed_wing"]
    t = s["errors"]["truth"]["all"]
    assert t["roll_deg"]["n"] > 400 and t["roll_deg"]["rms"] < 1.0
    assert t["hpos_m"]["n"] > 400 and t["hpos_m"]["rms"] < 10.0
