"""Shapes and sanity of ``mavekf bench accuracy`` and ``mavekf bench speed`` on very short runs
(the figures themselves come from the full benchmarks, docs/RESULTS.md)."""

from __future__ import annotations

import json
import math

import pytest

from mavekf.evaluation import PHASES, QUANTITIES


@pytest.mark.slow
def test_bench_accuracy_json_shape(capsys):
    from mavekf.cli import main

    assert main(["bench", "accuracy", "--seeds", "2", "--duration", "64", "--json"]) == 0
    res = json.loads(capsys.readouterr().out)
    assert set(res) == {"ekf", "vgo", "ins", "paper", "seeds", "pipeline_errors"}
    assert res["seeds"] == 2
    assert res["pipeline_errors"] == {"ekf": {}, "vgo": {}, "ins": {}}  # no estimator exception caught (and reset) on the way
    for kind in ("ekf", "vgo", "ins"):
        assert set(res[kind]) == set(PHASES)
        for ph in PHASES:
            assert set(res[kind][ph]) == set(QUANTITIES)
            for q in QUANTITIES:
                assert set(res[kind][ph][q]) == {"mean", "var", "rms"}
    # a 64-s mission (50 s of climb) still flies every phase; the attitude rows are filled and sane
    for ph in PHASES:
        for q in ("roll_deg", "pitch_deg", "hpos_m", "alt_m"):
            for kind in ("ekf", "ins"):
                st = res[kind][ph][q]
                assert st["rms"] is not None and math.isfinite(st["rms"]), (ph, q)
                assert st["rms"] >= st["mean"] - 1e-9 and st["var"] >= 0.0
    assert res["paper"]["cruise"]["roll_deg"]["mean"] == 0.38
    assert res["paper"]["loiter"]["hpos_m"]["var"] == 112.9


def test_accuracy_pooling_is_exact():
    """Pooling moments over seeds equals the statistics of the concatenated errors."""
    import numpy as np

    from mavekf.bench.accuracy import pool
    from mavekf.evaluation import Moments

    rng = np.random.default_rng(0)
    a, b = rng.normal(1.0, 2.0, 500), rng.normal(-0.5, 1.0, 300)
    ma, mb = Moments(), Moments()
    ma.add(a)
    mb.add(b)
    runs = [{"ekf": {"cruise": {"roll_deg": ma.to_list()}}}, {"ekf": {"cruise": {"roll_deg": mb.to_list()}}}]
    st = pool(runs, "ekf")["cruise"]["roll_deg"]
    e = np.concatenate([a, b])
    assert st["mean"] == pytest.approx(np.mean(np.abs(e)))
    assert st["var"] == pytest.approx(np.var(e))
    assert st["rms"] == pytest.approx(np.sqrt(np.mean(e * e)))
    assert pool(runs, "ekf")["loiter"]["roll_deg"] == {"mean": None, "var": None, "rms": None}


@pytest.mark.slow
def test_bench_speed_keys(bench_tlog):
    from mavekf.bench.speed import format_result, run

    r = run(tlog=bench_tlog, kind="cascade", repeat=1, kinds=("cascade", "vgo"), jobs=2)
    for k in ("us_per_imu_sample", "us_per_imu_updates_only", "replay_msgs_per_s", "parse_floor_msgs_per_s", "replay_to_floor_ratio",
              "mavutil_loop_msgs_per_s", "replay_to_mavutil_ratio", "peak_rss_mb"):
        assert isinstance(r[k], (int, float)) and r[k] > 0, k
    assert r["child_exit_code"] == 0
    assert r["mavutil_messages"] == r["messages"]  # all three read the same file completely
    assert r["replay_to_floor_ratio"] == pytest.approx(r["replay_msgs_per_s"] / r["parse_floor_msgs_per_s"], rel=1e-2)
    assert 20.0 < r["peak_rss_mb"] < 2000.0
    # without an estimator replay is faster than with one, and the µs per message add up
    assert r["replay_no_estimator_msgs_per_s"] > r["replay_msgs_per_s"]
    u = r["us_per_msg"]
    assert u["replay"] == pytest.approx(u["replay_no_estimator"] + u["estimator"], abs=0.02) and u["estimator"] > 0
    assert u["budget_at_1_5x_mavutil"] == pytest.approx(u["mavutil_loop"] / 1.5, abs=0.01)
    # the outputs' Estimate is counted: the all-in pass builds one per output due (below, 50-56 Hz of
    # the 100 Hz IMU). Its CPU against the updates-only pass is not compared: the two are separate
    # passes, and on a loaded machine their difference (~8 of ~45 µs) is within the noise.
    assert set(r["kinds"]) == {"cascade", "vgo"}
    for v in r["kinds"].values():
        assert v["pipeline_errors"] == {} and 0.5 < v["estimates_per_imu_sample"] < 0.6  # 50-56 Hz of a 100 Hz IMU
        assert v["replay_to_mavutil_ratio"] == pytest.approx(v["replay_msgs_per_s"] / r["mavutil_loop_msgs_per_s"], rel=1e-2)
    j = r["jobs"]
    assert j["exit_code_jobs1"] == j["exit_code_jobs2"] == 0 and j["speedup"] > 0
    assert r["load_average"]["before"] >= 0.0
    text = format_result(r)
    assert "µs per IMU sample" in text and "--jobs 2" in text and "vgo" in text and "no estimator" in text
    from mavekf.bench.speed import format_markdown

    assert "replay without an estimator" in format_markdown(r)
