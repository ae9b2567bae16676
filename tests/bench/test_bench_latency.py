"""``bench latency``'s steady measurement: the real daemon, real sockets, a
simulator flight stepped datagram by datagram (the live measurement is a
20-s real-time run, left to the benchmark itself)."""

from __future__ import annotations

import time

import pytest

from mavekf.bench.latency import flight_packets, measure_steady


def test_steady_cpu_is_measured_over_a_daemon_that_publishes():
    packets = flight_packets(100.0, 6.0, truth=True)
    n_imu = sum(1 for p in packets if p[2] is not None)
    assert 550 <= n_imu <= 650
    r = measure_steady(packets, 2.0)
    # the udpout link's full profile: ATTITUDE and ATTITUDE_QUATERNION at 50 Hz, in one datagram per estimate
    assert r["steady_datagrams_out"] >= 0.9 * 50 * 5.0
    assert 1.0 < r["cpu_us_per_imu_sample_steady"] < 20_000.0
    r_ins = measure_steady(packets, 2.0, estimator="ins")
    assert r_ins["steady_datagrams_out"] >= 0.9 * 50 * 5.0


def test_wake_ups_are_counted_and_their_floor_measured():
    """A process that sleeps 30 times is woken at least 30 times; the floor of
    a wake-up (an idle Python reader of 100 datagrams/s) is a real CPU time,
    below the 10 ms between datagrams."""
    import math
    import subprocess
    import sys

    from mavekf.bench.latency import _wakes, measure_wake_floor

    child = subprocess.Popen([sys.executable, "-c", "import time, sys\nsys.stdin.readline()\n"
                              "for _ in range(30): time.sleep(0.01)\nsys.stdin.readline()"],
                             stdin=subprocess.PIPE, text=True)
    try:
        before = _wakes(child.pid)
        child.stdin.write("\n")
        child.stdin.flush()
        time.sleep(1.0)
        assert _wakes(child.pid) - before >= 30
    finally:
        child.communicate("\n", timeout=10)
    floor = measure_wake_floor(100.0, 2.0)
    assert math.isfinite(floor) and 1.0 < floor < 10_000.0


@pytest.mark.realtime
def test_the_live_measurement_reports_cpu_per_imu_sample_and_the_estimator():
    """A short live run (the daemon as its own process, the flight sent in real
    time): the CPU per IMU sample beside the percentage of a core, the two
    consistent with the samples in the window, and the estimator that ran (one
    that is not the default, so that the choice is seen to reach the daemon)."""
    from mavekf.bench.latency import measure

    packets = flight_packets(100.0, 5.0, truth=False)
    kind = "cascade"
    r = measure(100.0, 3.0, 2.0, truth=False, estimator=kind, packets=packets)
    assert r["estimator"] == kind and r["truth_messages"] is False
    assert 250 <= r["imu_samples"] <= 350 and r["attitude_received"] > 100
    per_sample = r["cpu_us_per_imu_sample"]
    assert 1.0 < per_sample < 20_000.0
    implied = 100.0 * per_sample * 1e-6 * r["imu_samples"] / r["window_s"]
    assert abs(implied - r["cpu_percent_of_one_core"]) <= 0.02 * r["cpu_percent_of_one_core"] + 0.02
    assert 0.0 < r["latency_median_ms"] < 1000.0
    assert r["wakes_per_imu_sample"] > 0.1 and r["preempted_per_imu_sample"] >= 0.0
