"""``bench latency``'s steady measurement: the real daemon, real sockets, a
simulator flight stepped datagram by datagram (the live measurement is a
20-s real-time run, left to the benchmark itself)."""

from __future__ import annotations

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
