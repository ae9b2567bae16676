"""The arithmetic of ``mavekf bench faults`` on hand-made series whose answer
is known: truth interpolation, angle wrapping, metres from degrees, windows,
recovery time."""

from __future__ import annotations

import math

import numpy as np
import pytest

from mavekf.bench.faults import SCENARIOS, errors_vs_truth, recovery_time, value_at, window_stats


def _truth(t):
    # yaw sweeping through ±180°, lat/lon moving north-east
    yaw = ((np.radians(170.0 + 2.0 * t) + math.pi) % (2 * math.pi)) - math.pi
    return np.column_stack([np.radians(5.0) * np.ones_like(t), np.zeros_like(t), yaw,
                            34.0 + 1e-5 * t, 108.0 + 1e-5 * t])


def test_errors_interpolated_wrapped_and_in_metres():
    tt = np.arange(0.0, 20.0, 0.02)  # truth at 50 Hz
    tr = _truth(tt)
    te = np.arange(0.01, 19.9, 0.01)  # estimates at 100 Hz, between truth samples
    ref = _truth(te)
    est = np.column_stack([ref[:, 0] + np.radians(1.0), ref[:, 1], ref[:, 2] - np.radians(2.0),
                           ref[:, 3] + 10.0 / 6378137.0 * 180 / math.pi, ref[:, 4], np.zeros_like(te)])
    t, err = errors_vs_truth(te, est, tt, tr)
    assert np.allclose(err["roll_deg"], 1.0, atol=1e-6)
    assert np.allclose(err["pitch_deg"], 0.0, atol=1e-9)
    # yaw crosses ±180° at t = 5 s: the error must stay -2°, not jump by 360°
    assert np.allclose(err["yaw_deg"], -2.0, atol=1e-3)
    assert np.allclose(err["hpos_m"], 10.0, atol=0.01)


def test_estimates_outside_the_truth_span_are_not_counted():
    tt = np.arange(5.0, 10.0, 0.02)
    te = np.arange(0.0, 15.0, 0.01)
    t, err = errors_vs_truth(te, np.column_stack([_truth(te), np.zeros_like(te)]), tt, _truth(tt))
    inside = (te >= 5.0) & (te <= tt[-1])
    assert np.isnan(err["roll_deg"][~inside]).all() and np.isfinite(err["roll_deg"][inside]).all()
    w = window_stats(t, err, 0.0, 5.0)
    assert w["roll_deg"] is None  # no truth there: no figure, not a zero


def test_window_stats_max_and_rms():
    t = np.arange(0.0, 10.0, 0.1)
    err = {"roll_deg": np.where(t < 5.0, 1.0, -3.0), "pitch_deg": np.zeros_like(t),
           "yaw_deg": np.zeros_like(t), "hpos_m": np.full_like(t, np.nan)}
    w = window_stats(t, err, 4.0, 6.0)
    assert w["roll_deg"]["max"] == 3.0
    assert w["roll_deg"]["rms"] == pytest.approx(math.sqrt((10 * 1 + 10 * 9) / 20), abs=1e-3)
    assert w["hpos_m"] is None and w["n"] == 20


def test_recovery_time():
    t = np.arange(0.0, 100.0, 0.02)
    thr = {"roll_deg": 2.0, "pitch_deg": 2.0, "yaw_deg": 3.0, "hpos_m": 5.0}

    def errs(hpos):
        z = np.zeros_like(t)
        return {"roll_deg": z, "pitch_deg": z, "yaw_deg": z, "hpos_m": hpos}

    # position 40 m off at the fault's end (t = 50), decaying below 5 m at t = 57
    h = np.where(t < 50.0, 1.0, np.where(t < 57.0, 40.0, 1.0))
    assert recovery_time(t, errs(h), 50.0, 40.0, thr) == pytest.approx(7.0, abs=0.03)
    assert value_at(t, errs(h)["hpos_m"], 57.0) == 40.0
    # never leaves the threshold: 0; still out at the window's end: None
    assert recovery_time(t, errs(np.ones_like(t)), 50.0, 40.0, thr) == 0.0
    assert recovery_time(t, errs(np.where(t < 50.0, 1.0, 40.0)), 50.0, 40.0, thr) is None
    # unknown (NaN) is not recovered
    assert recovery_time(t, errs(np.where(t > 60.0, np.nan, 1.0)), 50.0, 40.0, thr) is None


def test_scenarios_cover_issue_6():
    assert set(SCENARIOS) == {"gps_outage_cruise", "gps_outage_loiter", "gps_glitch", "mag_disturbance",
                              "imu_dropout", "accel_saturation", "reboot", "corrupt_bytes",
                              "duplicate_reorder", "temperature_swing"}
    for sc in SCENARIOS.values():
        assert sc.end_s + sc.after_s <= 400.0
    # the outages sit in their phase of the 400 s mission (cruise 50-190, loiter 190-330)
    assert 50 <= SCENARIOS["gps_outage_cruise"].start_s and SCENARIOS["gps_outage_cruise"].end_s <= 190
    assert 190 <= SCENARIOS["gps_outage_loiter"].start_s and SCENARIOS["gps_outage_loiter"].end_s <= 330
