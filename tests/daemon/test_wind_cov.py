"""WIND_COV as its MAVLink definition has it: NaN for what we do not estimate,
``var_horiz`` the wind's variability (1σ of the 1 Hz low-passed estimate),
``horiz_accuracy`` our 1σ."""

from __future__ import annotations

import math
import random

import pytest

from mavekf.config import load_config
from mavekf.publish.si_to_mavlink import WindVariability, nonfinite_fields

from daemon_helpers import DaemonThread, UdpAutopilot, free_udp_port, of, pump


def feed(v, seconds, rate_hz, wind):
    for k in range(int(seconds * rate_hz)):
        t = k / rate_hz
        v.update(t, *wind(t))


@pytest.mark.no_wall_clock
def test_variability_of_a_steady_wind_is_zero_and_unknown_at_first():
    v = WindVariability()
    feed(v, 5.0, 5.0, lambda t: (3.0, -2.0))
    assert math.isnan(v.sd_mps)  # under 10 s: unknown
    feed(v, 30.0, 5.0, lambda t: (3.0, -2.0))
    assert v.sd_mps == pytest.approx(0.0, abs=1e-9)


@pytest.mark.no_wall_clock
def test_variability_follows_slow_gusts_not_fast_noise():
    # a 0.05 Hz gust of amplitude 2 m/s on the north component: σ = 2/√2 = 1.41 m/s
    slow = WindVariability()
    feed(slow, 300.0, 5.0, lambda t: (2.0 * math.sin(2 * math.pi * 0.05 * t), 0.0))
    assert slow.sd_mps == pytest.approx(2.0 / math.sqrt(2.0), rel=0.15)
    # 2 m/s of white noise at 50 Hz: mostly above the 1 Hz low-pass (σ ≈ 2·√(2π·1/2/50) ≈ 0.5)
    rng = random.Random(1)
    fast = WindVariability()
    feed(fast, 300.0, 50.0, lambda t: (rng.gauss(0, 2.0), rng.gauss(0, 2.0)))
    assert 0.3 < fast.sd_mps < 1.0


@pytest.mark.no_wall_clock
def test_variability_restarts_after_a_reboot():
    v = WindVariability()
    feed(v, 60.0, 5.0, lambda t: (2.0 * math.sin(t), 0.0))
    assert v.sd_mps > 0.5
    v.update(1.0, 0.0, 0.0)  # the clock went back
    assert math.isnan(v.sd_mps)


def test_published_wind_cov_fields():
    cfg = load_config()
    cfg.output.master_profile = "full"
    port = free_udp_port()
    with DaemonThread(f"udpin:127.0.0.1:{port}", config=cfg):
        ap = UdpAutopilot(port)
        pump(ap, 1500)  # 30 s
    covs = of(ap.received, "WIND_COV")
    assert len(covs) > 100
    for c in covs:
        assert math.isnan(c.wind_z) and math.isnan(c.var_vert) and c.vert_accuracy == 0.0  # vertical wind: not estimated
        assert c.horiz_accuracy > 0.0 and math.isfinite(c.wind_x) and math.isfinite(c.wind_y)
        assert c.wind_alt == pytest.approx(500.0, abs=20.0)  # our altitude, MSL
        assert not nonfinite_fields(c)
    first_t = covs[0].time_usec
    early = [c for c in covs if c.time_usec - first_t < 9e6]
    late = [c for c in covs if c.time_usec - first_t > 11e6]
    assert early and all(math.isnan(c.var_horiz) for c in early)
    # still air in the scripted flight: the wind hardly varies, and its variability is not our σ
    assert late and all(0.0 <= c.var_horiz < 0.5 for c in late)
    assert all(c.var_horiz != pytest.approx(c.horiz_accuracy) for c in late)
