"""The pitot-health monitor on synthetic truth: a probe that blocks slowly is
dropped while the estimator's wind (which absorbs part of the error, as a
filter fed that probe does) is not trusted to judge it, a noisy but healthy
probe in gusts is not, and a probe that agrees again is taken back."""

from __future__ import annotations

import math
import random

from mavekf.estimation.airspeed_health import AirspeedHealth
from mavekf.estimation.settings import PitotHealthConfig

WN, WE = 3.0, -4.0  # the air moves towards north-west-ish


def _fly(seconds, va_of_t, reading_of_t, absorb=0.0, gust_sd=0.0, seed=1, monitor=None, t0=0.0):
    """A wing circling at ``va_of_t(t)`` true airspeed in a steady wind (5 Hz
    GPS); the probe reads ``reading_of_t(t)``; the estimator's wind absorbs
    ``absorb`` of the probe's error along the heading (what a filter does in
    straight flight). Returns the monitor and its verdict changes (t, what)."""
    rng = random.Random(seed)
    m = monitor or AirspeedHealth()
    changes = []
    g_n = g_e = 0.0
    for i in range(int(seconds * 5)):
        t = t0 + i * 0.2
        psi = 2.0 * math.pi * t / 120.0  # a 2-minute circle: every heading
        va = va_of_t(t)
        # gusts: first-order Gauss-Markov, 10 s correlation
        g_n += -0.02 * g_n + gust_sd * math.sqrt(0.04) * rng.gauss(0, 1)
        g_e += -0.02 * g_e + gust_sd * math.sqrt(0.04) * rng.gauss(0, 1)
        vn = va * math.cos(psi) + WN + g_n
        ve = va * math.sin(psi) + WE + g_e
        reading = reading_of_t(t) + rng.gauss(0, 0.2)
        err = reading - va
        # the estimator's wind follows the gusts and soaks up part of the probe's error
        wn = WN + g_n - absorb * err * math.cos(psi)
        we = WE + g_e - absorb * err * math.sin(psi)
        what = m.update(t, reading, 0.3, vn, ve, 0.0, wn, we, 0.5)
        if what:
            changes.append((round(t, 1), what))
    return m, changes


def test_slow_blockage_is_dropped_and_stays_dropped():
    """40 % low over 30 s from t = 200 s (after the 120 s warm-up), then stays;
    the estimator's wind soaks up half the error: dropped once, within the
    ramp, never re-admitted."""
    def reading(t):
        return 16.0 * (1.0 - 0.4 * min(1.0, max(0.0, (t - 200.0) / 30.0)))

    m, changes = _fly(500, lambda t: 16.0, reading, absorb=0.5, gust_sd=1.0)
    assert len(changes) == 1 and changes[0][1] == "dropped"
    assert 205.0 < changes[0][0] < 232.0
    assert not m.usable and "disagrees" in m.reason
    assert m.error_mps < -5.0  # -6.4 m/s against the frozen reference wind


def test_healthy_probe_in_gusts_is_never_dropped():
    """Gusts of σ 1 m/s per axis, 10 s correlation, that the estimator's wind
    follows and the slow reference does not: 20 minutes, three seeds."""
    for seed in (1, 2, 3):
        m, changes = _fly(1200, lambda t: 16.0, lambda t: 16.0, gust_sd=1.0, seed=seed)
        assert changes == [], seed
        assert m.usable and m.test_ratio < 1.0


def test_readmitted_when_it_agrees_again():
    """Blocked 200-230 s, cleared at 300 s (the water ran out): dropped, then
    taken back after readmit_after_s of agreement with the frozen reference."""
    def reading(t):
        if t >= 300.0:
            return 16.0
        return 16.0 * (1.0 - 0.4 * min(1.0, max(0.0, (t - 200.0) / 30.0)))

    cfg = PitotHealthConfig()
    m, changes = _fly(400, lambda t: 16.0, reading, absorb=0.5, monitor=AirspeedHealth(cfg))
    assert [w for _, w in changes] == ["dropped", "readmitted"]
    t_back = changes[1][0]
    assert 300.0 + cfg.readmit_after_s <= t_back < 300.0 + cfg.readmit_after_s + 5.0
    assert m.usable and m.reason == ""


def test_a_wind_shear_is_learnt_not_taken_for_a_blockage():
    """The wind turns by 4 m/s over 60 s (a descent through a shear): the
    disagreement stays under the limit and the reference learns the new wind."""
    def wind_change(t):
        return min(1.0, max(0.0, (t - 200.0) / 60.0)) * 4.0

    m = AirspeedHealth()
    changes = []
    for i in range(400 * 5):
        t = i * 0.2
        psi = 2.0 * math.pi * t / 120.0
        wn = WN + wind_change(t)
        vn, ve = 16.0 * math.cos(psi) + wn, 16.0 * math.sin(psi) + WE
        what = m.update(t, 16.0, 0.3, vn, ve, 0.0, wn, WE, 0.5)
        if what:
            changes.append(what)
    assert changes == [] and abs(m.reference_wind[0] - (WN + 4.0)) < 0.3


def test_no_judgement_on_the_ground_or_without_inputs():
    m = AirspeedHealth()
    for i in range(200):
        assert m.update(i * 0.2, 1.0, 0.3, 0.0, 0.0, 0.0, 0.0, 0.0) is None  # taxiing: pitot reads noise
        assert m.update(i * 0.2, math.nan, 0.3, 10.0, 0.0, 0.0, 0.0, 0.0) is None
    assert m.usable


def test_disabled_never_drops():
    m, changes = _fly(300, lambda t: 16.0, lambda t: 9.0 if t > 50 else 16.0,
                      monitor=AirspeedHealth(PitotHealthConfig(enabled=False)))
    assert changes == [] and m.usable
