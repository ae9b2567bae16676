"""Soak: a 1 kHz IMU stream for 10 minutes of simulated time, at full speed,
through the live input path (pymavlink bytes → resynchronising parser →
MavlinkDecoder → Pipeline → CascadedEKF → a sink), with no growth in memory.

Memory is measured, not assumed: the process RSS (psutil) and the number of
objects the garbage collector tracks, after a one-minute warm-up and at the
end. A leak of one small object per IMU sample would add ~50 MB over the
540 000 samples after the warm-up, one per GPS fix ~300 kB of tracked objects;
the margins (4 MB RSS, 2 000 objects) sit well below both.
"""

from __future__ import annotations

import gc
import math

import psutil
import pytest

from mavekf.config import MavekfConfig
from mavekf.decode.mavlink_to_si import MavlinkDecoder
from mavekf.estimation.cascade import CascadedEKF
from mavekf.link.connections import parse_all, setup_dialect
from mavekf.pipeline import Pipeline, Sink

from faultgen import FlightStream

IMU_HZ = 1000
SIM_S = 600
WARMUP_S = 60


class Last(Sink):
    def __init__(self):
        self.n = 0
        self.bad = 0
        self.events = 0

    def on_estimate(self, est, due, log_time_s, boot_time_s):
        self.n += 1
        # yaw is nan only while the heading is unknown (the sample the attitude aligns at)
        ok = math.isfinite(est.roll_rad) and math.isfinite(est.pitch_rad) and (
            math.isfinite(est.yaw_rad) or not est.health.heading_ok)
        if est.health.navigation_ok:
            ok = ok and math.isfinite(est.north_m) and math.isfinite(est.east_m) and math.isfinite(est.wind_north_mps)
        if not ok:
            self.bad += 1

    def on_event(self, text, severity, log_time_s):
        self.events += 1


@pytest.mark.slow
def test_soak_1khz_ten_minutes_no_memory_growth():
    mavlink = setup_dialect()
    fs = FlightStream(seed=3, imu_hz=IMU_HZ)
    # One second of real bytes, parsed afresh every second (new message objects
    # as a live link makes them), its time and position fields moved on.
    block = b"".join(f.data for f in fs.frames(1.0))
    mav = mavlink.MAVLink(None)
    mav.robust_parsing = True
    cfg = MavekfConfig()
    sink = Last()
    pipe = Pipeline(MavlinkDecoder(cfg.input), CascadedEKF(cfg.estimator), [sink], cfg.output)
    proc = psutil.Process()
    dlat = fs.position(fs.t0 + 1.0)[0] - fs.position(fs.t0)[0]
    dlon = fs.position(fs.t0 + 1.0)[1] - fs.position(fs.t0)[1]
    rss0 = objs0 = None
    for k in range(SIM_S):
        us, ms = k * 1_000_000, k * 1000
        for m in parse_all(mav, block):
            t = m._type
            if t == "RAW_IMU":
                m.time_usec += us
            elif t == "SCALED_PRESSURE":
                m.time_boot_ms += ms
            elif t == "GPS_RAW_INT":
                m.time_usec += us
                m.lat += int(round(k * dlat * 1e7))
                m.lon += int(round(k * dlon * 1e7))
            pipe.process(m)
        if k == WARMUP_S:
            gc.collect()
            rss0 = proc.memory_info().rss
            objs0 = len(gc.get_objects())
    gc.collect()
    rss1 = proc.memory_info().rss
    objs1 = len(gc.get_objects())
    assert pipe.n_samples["imu"] == SIM_S * IMU_HZ  # every sample fused, none lost
    assert pipe.errors == {}
    assert sink.bad == 0 and sink.n >= SIM_S * 50 * 0.99
    h = pipe.estimator.estimate.health
    assert h.attitude_ok and h.heading_ok and h.navigation_ok and h.gps_ok
    assert sum(h.resets.values()) == 0, h.resets
    assert rss1 - rss0 < 4 * 2**20, f"RSS grew {(rss1 - rss0) / 2**20:.1f} MB over {SIM_S - WARMUP_S} s at {IMU_HZ} Hz"
    assert objs1 - objs0 < 2000, f"{objs1 - objs0} more GC-tracked objects"
