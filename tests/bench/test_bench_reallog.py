"""``mavekf bench reallog``: pairing, window and wind on hand-made series with known errors, and the
issue-10 reference figures of ArduPilot's EKF3 and DCM on the shared ArduPlane SITL flight."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from mavekf.bench.reallog import compare, parse_wind
from mavekf.evaluation import Recorder
from mavekf.samples import Estimate, EstimatorHealth, Reference

D2R = math.pi / 180.0
LAT0, LON0 = -35.0, 149.0
M_PER_DEG = 6378137.0 * math.pi / 180.0


def _estimate(t, roll, pitch, yaw, lat, lon, wn, we, alt=100.0):
    h = EstimatorHealth(attitude_ok=True, heading_ok=True, navigation_ok=True, gps_ok=True, mag_used=True,
                        airspeed_measured=True, attitude_test_ratio=0.0, heading_test_ratio=0.0,
                        navigation_test_ratio=0.0, rejected={}, resets={})
    nan = math.nan
    return Estimate(time_s=t, roll_rad=roll, pitch_rad=pitch, yaw_rad=yaw, roll_sd=nan, pitch_sd=nan, yaw_sd=nan,
                    north_m=0.0, east_m=0.0, alt_m=alt, north_sd=nan, east_sd=nan, alt_sd=nan, lat_deg=lat, lon_deg=lon,
                    groundspeed_mps=20.0, course_rad=0.0, groundspeed_sd=nan, course_sd=nan,
                    wind_north_mps=wn, wind_east_mps=we, wind_north_sd=nan, wind_east_sd=nan,
                    airspeed_mps=20.0, airspeed_sd=nan, climb_rate_mps=0.0, climb_rate_sd=nan,
                    p_rps=0.0, q_rps=0.0, r_rps=0.0, health=h)


def _flight(n=1000, dt=0.02):
    """Truth at 50 Hz; ours with known errors; the autopilot's ATTITUDE and AHRS2.

    The references carry an autopilot time one loop (20 ms) late, as a message
    without a time of its own gets; their log time is right. In the first 20 %
    ours is 30° off: that must not count."""
    rec = Recorder()
    for k in range(n):
        t = k * dt
        roll = 1.0 * math.sin(0.5 * t)  # fast enough that one loop of mis-pairing shows
        pitch, yaw = 0.1, 1.0 + 0.2 * t
        lat, lon = LAT0 + 1e-5 * t, LON0
        rec.on_reference(Reference(t + dt, "truth", roll, pitch, yaw, lat, lon, 100.0), t)
        rec.on_reference(Reference(t + dt, "autopilot", roll + 0.5 * D2R, pitch, yaw), t)
        if k % 2 == 0:
            rec.on_reference(Reference(t + dt, "autopilot2", roll, pitch - 0.3 * D2R, yaw + 2.0 * D2R), t)
        early = 30.0 * D2R if k < 0.15 * n else 0.0
        rec.on_estimate(_estimate(t, roll + 1.0 * D2R + early, pitch, yaw - 2.0 * D2R,
                                  lat + 3.0 / M_PER_DEG, lon, 1.0 + 3.0, 2.0, alt=101.5), 0, t, t)
    return rec


def test_pairs_nearest_in_log_time_and_skips_the_first_fifth():
    res = compare(_flight(), truth_wind=(3.0, 2.0))
    assert res["reference"] == "truth" and res["clock"] == "log"
    ours, ap, ap2 = res["rows"]["ours"], res["rows"]["autopilot"], res["rows"]["autopilot2"]
    assert ours["roll_deg"]["rms"] == pytest.approx(1.0, abs=1e-6)
    assert ours["roll_deg"]["n"] == pytest.approx(800, abs=2)
    assert ours["pitch_deg"]["rms"] == pytest.approx(0.0, abs=1e-6)
    assert ours["yaw_deg"]["bias"] == pytest.approx(-2.0, abs=1e-6)
    assert ours["hpos_m"]["rms"] == pytest.approx(3.0, rel=1e-3)
    assert ours["alt_m"]["bias"] == pytest.approx(1.5, abs=1e-9) and ours["alt_m"]["n"] == ours["hpos_m"]["n"]
    assert ours["wind_vec_mps"]["rms"] == pytest.approx(1.0, abs=1e-9)
    assert ap["roll_deg"]["rms"] == pytest.approx(0.5, abs=1e-6)
    assert ap2["pitch_deg"]["rms"] == pytest.approx(0.3, abs=1e-6) and ap2["yaw_deg"]["rms"] == pytest.approx(2.0, abs=1e-6)
    assert "wind_vec_mps" not in ap and "hpos_m" not in ap and "alt_m" not in ap


def test_autopilot_clock_shows_the_one_loop_mispairing():
    """On autopilot time the references stamped one loop late pair with the wrong truth."""
    log = compare(_flight())["rows"]["autopilot"]["roll_deg"]["rms"]
    boot = compare(_flight(), clock="autopilot")["rows"]
    assert log == pytest.approx(0.5, abs=1e-6)
    assert boot["ours"]["roll_deg"]["rms"] != pytest.approx(1.0, abs=0.01)  # ours (stamped right) now pairs 20 ms off
    assert boot["ours"]["roll_deg"]["max_abs"] > 1.2


def test_without_truth_the_autopilot_is_the_reference():
    rec = Recorder()
    for k in range(500):
        t = k * 0.1
        rec.on_reference(Reference(t, "autopilot", 0.0, 0.0, 0.0, LAT0, LON0, 50.0), t)
        rec.on_estimate(_estimate(t, 0.0, 2.0 * D2R, 0.0, LAT0, LON0 + 4.0 / (M_PER_DEG * math.cos(LAT0 * D2R)), 0.0, 0.0), 0, t, t)
    res = compare(rec)
    assert res["reference"] == "autopilot" and set(res["rows"]) == {"ours"}
    assert res["rows"]["ours"]["pitch_deg"]["rms"] == pytest.approx(2.0, abs=1e-6)
    assert res["rows"]["ours"]["hpos_m"]["rms"] == pytest.approx(4.0, rel=1e-3)
    assert "wind_vec_mps" not in res["rows"]["ours"] or not math.isfinite(res["rows"]["ours"]["wind_vec_mps"]["rms"])


def test_truth_wind_option():
    n, e = parse_wind("9@250")
    assert math.hypot(n, e) == pytest.approx(9.0)
    assert math.degrees(math.atan2(e, n)) % 360.0 == pytest.approx(70.0)  # the air moves towards 070°
    for bad in ("9", "9@", "x@250", "-1@10", "nan@3"):
        with pytest.raises(ValueError):
            parse_wind(bad)


def test_cli_rejects_a_bad_wind_and_a_missing_log(tmp_path, capsys):
    from mavekf.cli import main

    assert main(["bench", "reallog", str(tmp_path / "none.tlog")]) == 2
    assert main(["bench", "reallog", str(tmp_path / "none.tlog"), "--truth-wind", "9"]) == 2
    assert "SPEED@FROM_DEG" in capsys.readouterr().err


def test_cli_json_and_table(bench_tlog, capsys):
    """The command on a simulator log (with its truth wind): JSON with every row, and the table."""
    from mavekf.cli import main

    assert main(["bench", "reallog", str(bench_tlog), "--json"]) == 0
    res = json.loads(capsys.readouterr().out)
    assert res["reference"] == "truth" and res["clock"] == "log" and res["truth_wind"] is None
    ours = res["rows"]["ours"]
    assert set(ours) == {"roll_deg", "pitch_deg", "yaw_deg", "hpos_m", "alt_m", "wind_vec_mps"}
    assert all(ours[q]["n"] > 100 and math.isfinite(ours[q]["rms"]) for q in ours)
    assert main(["bench", "reallog", str(bench_tlog)]) == 0
    table = capsys.readouterr().out
    assert "mavekf ins" in table and "wind_vec_mps" in table  # the default estimator's row and "RMS against truth" in table


@pytest.mark.slow
def test_reproduces_the_issue_reference_figures(arduplane_replay):
    """The shared ArduPlane SITL flight, read compressed: ArduPilot's EKF3 (ATTITUDE,
    GLOBAL_POSITION_INT, WIND) 0.20 / 0.33 / 0.80°, 0.95 m, 0.57 m/s and DCM (AHRS2)
    0.43 / 0.47 / 1.07° against SIMSTATE, as issue 10 and the data README state them
    (``mavekf bench reallog LOG --truth-wind 9@250``; the one shared replay of tests/conftest.py)."""
    res = compare(arduplane_replay[1], parse_wind("9@250"))
    ekf3, dcm = res["rows"]["autopilot"], res["rows"]["autopilot2"]
    for q, want in (("roll_deg", 0.20), ("pitch_deg", 0.33), ("yaw_deg", 0.80), ("hpos_m", 0.95), ("wind_vec_mps", 0.57)):
        assert ekf3[q]["rms"] == pytest.approx(want, abs=0.01), q
    for q, want in (("roll_deg", 0.43), ("pitch_deg", 0.47), ("yaw_deg", 1.07)):
        assert dcm[q]["rms"] == pytest.approx(want, abs=0.01), q
    ours = res["rows"]["ours"]
    assert all(np.isfinite(ours[q]["rms"]) for q in ("roll_deg", "pitch_deg", "yaw_deg", "hpos_m", "wind_vec_mps"))
