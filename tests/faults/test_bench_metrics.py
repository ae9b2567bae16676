"""The arithmetic of ``mavekf bench faults`` and of the one evaluation it
shares with replay and accuracy, on hand-made series whose answer is known:
truth interpolation, angle wrapping, metres from degrees, windows, recovery
time, seeds combined."""

from __future__ import annotations

import math
from types import SimpleNamespace

import numpy as np
import pytest

from mavekf.bench.faults import SCENARIOS, combine, flight_errors, recovery_time, value_at, window_stats
from mavekf.constants import wrap_rad
from mavekf.evaluation import Recorder, error_series
from mavekf.samples import Reference

EPOCH = 1750000000.0


def _estimate(t, roll, pitch, yaw, lat, lon, heading_ok=True):
    health = SimpleNamespace(attitude_test_ratio=0.0, heading_test_ratio=0.0, navigation_test_ratio=0.0,
                             attitude_ok=True, heading_ok=heading_ok, navigation_ok=True, gps_ok=True,
                             mag_used=True, airspeed_measured=True, rejected={}, resets={})
    nan = math.nan
    return SimpleNamespace(time_s=t, roll_rad=roll, pitch_rad=pitch, yaw_rad=yaw, roll_sd=nan, pitch_sd=nan,
                           yaw_sd=nan, north_m=nan, east_m=nan, alt_m=500.0, north_sd=nan, east_sd=nan, alt_sd=nan,
                           lat_deg=lat, lon_deg=lon, groundspeed_mps=nan, course_rad=nan, groundspeed_sd=nan,
                           course_sd=nan, wind_north_mps=nan, wind_east_mps=nan, wind_north_sd=nan, wind_east_sd=nan,
                           airspeed_mps=nan, airspeed_sd=nan, climb_rate_mps=nan, climb_rate_sd=nan, health=health)


def _truth(t):
    # yaw sweeping through ±180°, lat/lon moving north-east
    yaw = wrap_rad(np.radians(170.0 + 2.0 * t))
    return np.column_stack([np.radians(5.0) * np.ones_like(t), np.zeros_like(t), yaw,
                            34.0 + 1e-5 * t, 108.0 + 1e-5 * t])


def _record(te, est, tt, tr, heading_ok=None):
    """A Recorder fed as the pipeline feeds it: estimates and truth on the
    autopilot clock, logged at EPOCH + that time."""
    rec = Recorder(boot_of=lambda: 0)
    events = [(t, "ref", row) for t, row in zip(tt, tr)] + [(t, "est", row) for t, row in zip(te, est)]
    for t, kind, row in sorted(events, key=lambda e: e[0]):
        if kind == "ref":
            rec.on_reference(Reference(float(t), "truth", *map(float, row)), EPOCH + t)
        else:
            ok = True if heading_ok is None else bool(heading_ok(t))
            rec.on_estimate(_estimate(float(t), *map(float, row[:5]), heading_ok=ok), 1, EPOCH + t, float(t))
    return rec


def test_errors_interpolated_wrapped_and_in_metres():
    tt = np.arange(0.0, 20.0, 0.02)  # truth at 50 Hz
    te = np.arange(0.01, 19.9, 0.01)  # estimates at 100 Hz, between truth samples
    ref = _truth(te)
    est = np.column_stack([ref[:, 0] + np.radians(1.0), ref[:, 1], ref[:, 2] - np.radians(2.0),
                           ref[:, 3] + 10.0 / 6378137.0 * 180 / math.pi, ref[:, 4]])
    err = error_series(_record(te, est, tt, _truth(tt)), "truth")
    fin = np.isfinite(err["roll_deg"].error)
    assert fin.sum() > 900
    assert np.allclose(err["roll_deg"].error[fin], 1.0, atol=1e-6)
    assert np.allclose(err["pitch_deg"].error[fin], 0.0, atol=1e-9)
    # yaw crosses ±180° at t = 5 s: the error must stay -2°, not jump by 360°
    assert np.allclose(err["yaw_deg"].error[fin], -2.0, atol=1e-3)
    assert np.allclose(err["hpos_m"].error[np.isfinite(err["hpos_m"].error)], 10.0, atol=0.01)
    # each error carries the log time of its truth sample
    assert err["roll_deg"].log_time_s[fin][0] == pytest.approx(EPOCH + 0.02)


def test_the_fault_benchmark_counts_what_the_estimator_does_not_claim():
    """Accuracy compares yaw only where the estimator says heading_ok; the
    fault benchmark compares every estimate, so a lost heading counts."""
    tt = np.arange(0.0, 20.0, 0.02)
    te = np.arange(0.01, 19.9, 0.01)
    est = _truth(te)
    est[:, 2] += np.where((te > 5) & (te < 10), np.radians(40.0), 0.0)
    rec = _record(te, est, tt, _truth(tt), heading_ok=lambda t: not 5 < t < 10)
    claimed = error_series(rec, "truth")["yaw_deg"].error
    assert np.nanmax(np.abs(claimed)) < 1e-3
    err = flight_errors(rec)
    t, yaw = err["yaw_deg"]
    assert np.nanmax(np.abs(yaw[(t > 6) & (t < 9)])) == pytest.approx(40.0, abs=1e-3)
    # seconds from the log's first message (the truth at 0, before the first estimate: unknown)
    assert t[0] == 0.0 and np.isnan(yaw[0]) and t[np.isfinite(yaw)][0] == pytest.approx(0.02, abs=1e-6)


def test_truth_outside_the_estimates_span_is_not_counted():
    tt = np.arange(0.0, 15.0, 0.02)
    te = np.arange(5.0, 10.0, 0.01)
    err = flight_errors(_record(te, _truth(te), tt, _truth(tt)))
    t, roll = err["roll_deg"]
    assert np.isnan(roll[(t < 4.99) | (t > 10.0)]).all() and np.isfinite(roll[(t > 5.01) & (t < 9.98)]).all()
    assert window_stats(err, 0.0, 4.9)["roll_deg"] is None  # no estimate there: no figure, not a zero


def _errs(t, **cols):
    out = {k: (t, np.zeros_like(t)) for k in ("roll_deg", "pitch_deg", "yaw_deg", "hpos_m")}
    out.update({k: (t, v) for k, v in cols.items()})
    return out


def test_window_stats_max_and_rms():
    t = np.arange(0.0, 10.0, 0.1)
    w = window_stats(_errs(t, roll_deg=np.where(t < 5.0, 1.0, -3.0), hpos_m=np.full_like(t, np.nan)), 4.0, 6.0)
    assert w["roll_deg"]["max"] == 3.0
    assert w["roll_deg"]["rms"] == pytest.approx(math.sqrt((10 * 1 + 10 * 9) / 20), abs=1e-3)
    assert w["hpos_m"] is None and w["n"] == 20


def test_recovery_time():
    t = np.arange(0.0, 100.0, 0.02)
    thr = {"roll_deg": 2.0, "pitch_deg": 2.0, "yaw_deg": 3.0, "hpos_m": 5.0}
    # position 40 m off at the fault's end (t = 50), decaying below 5 m at t = 57
    h = np.where(t < 50.0, 1.0, np.where(t < 57.0, 40.0, 1.0))
    assert recovery_time(_errs(t, hpos_m=h), 50.0, 40.0, thr) == pytest.approx(7.0, abs=0.03)
    assert value_at(_errs(t, hpos_m=h), "hpos_m", 57.0) == 40.0
    # the quantities may come on their own time lines: the latest recovery counts
    t2 = np.arange(0.0, 100.0, 0.1)
    mixed = _errs(t, hpos_m=h)
    mixed["yaw_deg"] = (t2, np.where((t2 >= 50.0) & (t2 < 59.0), 10.0, 0.0))
    assert recovery_time(mixed, 50.0, 40.0, thr) == pytest.approx(9.0, abs=0.11)
    # never leaves the threshold: 0; still out at the window's end: None
    assert recovery_time(_errs(t, hpos_m=np.ones_like(t)), 50.0, 40.0, thr) == 0.0
    assert recovery_time(_errs(t, hpos_m=np.where(t < 50.0, 1.0, 40.0)), 50.0, 40.0, thr) is None
    # unknown (NaN) is not recovered
    assert recovery_time(_errs(t, hpos_m=np.where(t > 60.0, np.nan, 1.0)), 50.0, 40.0, thr) is None


def test_a_scenario_passes_only_on_every_seed():
    c = combine({1: {"pass": True, "target_figure": 41.0}, 3: {"pass": False, "target_figure": 64.7},
                 2: {"pass": True, "target_figure": 30.0}})
    assert c["pass"] is False and c["passed_seeds"] == 2 and list(c["seeds"]) == [1, 2, 3]
    assert c["worst_target_figure"] == 64.7
    assert combine({1: {"pass": True}, 2: {"pass": True}})["pass"] is True
    assert combine({})["pass"] is False


def test_scenarios_cover_issue_6_with_its_targets():
    assert set(SCENARIOS) >= {"gps_outage_cruise", "gps_outage_loiter", "gps_glitch", "mag_disturbance",
                              "imu_dropout", "accel_saturation", "reboot", "corrupt_bytes",
                              "duplicate_reorder", "temperature_swing"}
    for sc in SCENARIOS.values():
        assert sc.end_s + sc.after_s <= 400.0
    # the outages sit in their phase of the 400 s mission (cruise 50-190, loiter 190-330)
    assert 50 <= SCENARIOS["gps_outage_cruise"].start_s and SCENARIOS["gps_outage_cruise"].end_s <= 190
    assert 190 <= SCENARIOS["gps_outage_loiter"].start_s and SCENARIOS["gps_outage_loiter"].end_s <= 330
    t = {n: (sc.target.quantity, sc.target.bound, sc.target.where) for n, sc in SCENARIOS.items() if sc.target}
    assert t["gps_outage_cruise"] == t["gps_outage_loiter"] == ("hpos_m", 60.0, "end")
    assert t["gps_glitch"] == ("hpos_m", 5.0, "throughout")
    assert t["mag_disturbance"] == ("yaw_deg", 3.0, "throughout")
    # the blocked pitot (issue 9): reported and dropped within 20 s of reaching 40 % low, wind carried on
    pb = SCENARIOS["pitot_blockage"]
    assert t["pitot_blockage"] == ("wind_mps", 2.5, "after_rms")
    assert (pb.expect_event, pb.dropped_flag, pb.detect_within_s) == ("airspeed sensor dropped", "airspeed_measured", 20.0)
    assert 50 <= pb.start_s and pb.end_s <= 190
