"""Replay of a simulated flight: estimates, error statistics, output tlog, CSV, plot."""

from __future__ import annotations

import csv
import json
import math

import pytest
from pymavlink import mavutil

from mavekf.replay import replay_file

REQUIRED_CSV = ["log_time_s", "boot_time_s", "roll_deg", "pitch_deg", "yaw_deg", "north_m", "east_m", "alt_msl_m",
                "lat_deg", "lon_deg", "groundspeed_mps", "course_deg", "airspeed_mps", "wind_n_mps", "wind_e_mps"]
ESTIMATED = ["roll_deg", "pitch_deg", "yaw_deg", "north_m", "east_m", "alt_msl_m", "lat_deg", "lon_deg", "groundspeed_mps",
             "course_deg", "airspeed_mps", "wind_n_mps", "wind_e_mps"]


@pytest.fixture(scope="module")
def replayed(sim_tlog, tmp_path_factory):
    d = tmp_path_factory.mktemp("out")
    s = replay_file(sim_tlog, out=d / "est.tlog", csv=d / "est.csv", plot=d / "report.png", keep_recorder=True)
    return s, d


def test_estimates_and_error_statistics(replayed):
    s, _ = replayed
    assert s["format"] == "tlog"
    assert s["samples"]["imu"] > 5000  # 100 Hz for 60 s
    assert s["estimates"] > 2000
    rec = s["recorder"]
    E = rec.estimates()
    assert E.shape[0] == s["estimates"]
    # every attitude estimate finite once initialised
    from mavekf.evaluation import EST_INDEX

    assert all(math.isfinite(v) for v in E[:, EST_INDEX["roll"]])
    truth = s["errors"]["truth"]
    assert set(truth) >= {"all", "climb", "cruise", "loiter", "descent"}
    for q in ("roll_deg", "pitch_deg", "yaw_deg", "hpos_m", "alt_m", "groundspeed_mps", "airspeed_mps", "wind_mps"):
        st = truth["all"][q]
        assert st["n"] > 100, q
        for k in ("mean", "var", "rms"):
            assert math.isfinite(st[k]), (q, k)
        assert st["rms"] >= st["mean"] - 1e-9  # RMS ≥ mean absolute deviation, always
    # no estimator exception was caught (and the filter reset) on the way
    assert s["pipeline_errors"] == {}
    # accuracy guarded near today's figures (~1.5x), so that a regression fails: measured at the
    # simulator's field anomaly and 0.12 s GPS lag (seed 3, 60 s), RMS roll 1.48°, pitch 0.54°,
    # yaw 1.99°, horizontal 1.97 m, altitude 4.57 m, ground speed 0.14 m/s
    bounds = {"roll_deg": 2.2, "pitch_deg": 0.8, "yaw_deg": 3.0, "hpos_m": 3.0, "alt_m": 7.0, "groundspeed_mps": 0.2}
    for q, bound in bounds.items():
        assert truth["all"][q]["rms"] < bound, (q, truth["all"][q]["rms"])
    # message counts and rates per type on the autopilot clock
    raw = s["messages_by_type"]["RAW_IMU"]
    assert raw["count"] == s["samples"]["imu"]
    assert 90.0 < raw["rate_hz"] < 110.0
    assert not any("IMU rate limits" in n for n in s["notes"])
    json.dumps({k: v for k, v in s.items() if k != "recorder"})  # the summary is JSON-able


def test_output_tlog_interleaves_our_messages(replayed, sim_tlog):
    s, d = replayed
    ours = {"ATTITUDE": 0, "ATTITUDE_QUATERNION": 0, "WIND": 0, "GLOBAL_POSITION_INT": 0}
    inp = mavutil.mavlink_connection(str(sim_tlog), dialect="ardupilotmega")
    out = mavutil.mavlink_connection(str(d / "est.tlog"), dialect="ardupilotmega")
    prev = None
    n_input = 0
    checked_att = 0
    while True:
        m = out.recv_match()
        if m is None:
            break
        assert m.get_type() != "BAD_DATA"
        if m.get_srcComponent() == 191:
            ours[m.get_type()] += 1
            assert prev is not None
            # stamped with the tlog time of the input message that produced it ...
            assert m._timestamp == prev._timestamp
            # ... which is the IMU sample; time_boot_ms is that sample's autopilot time
            assert prev.get_type() == "RAW_IMU"
            if m.get_type() in ("ATTITUDE", "ATTITUDE_QUATERNION", "GLOBAL_POSITION_INT"):
                assert m.time_boot_ms == round(prev.time_usec / 1000.0)
            if m.get_type() == "ATTITUDE":
                checked_att += 1
                assert all(math.isfinite(v) for v in (m.roll, m.pitch, m.yaw))
            assert m.get_srcSystem() == 1
            continue
        # every input packet, in order, with its own time stamp
        ref = inp.recv_match()
        assert ref is not None
        assert m.get_type() == ref.get_type()
        assert m.get_msgbuf() == ref.get_msgbuf()
        assert abs(m._timestamp - ref._timestamp) < 1e-6
        prev = m
        n_input += 1
    assert inp.recv_match() is None  # nothing lost
    assert n_input == s["messages"]
    assert all(n > 0 for n in ours.values()), ours
    assert ours["ATTITUDE"] == ours["ATTITUDE_QUATERNION"] > 2000
    assert checked_att == ours["ATTITUDE"]
    assert s["out"]["our_packets"] == sum(ours.values())


def test_csv_header_and_values(replayed):
    s, d = replayed
    with open(d / "est.csv", newline="") as f:
        rows = list(csv.reader(f))
    header, body = rows[0], rows[1:]
    for col in REQUIRED_CSV:
        assert col in header, col
    for col in ESTIMATED:
        assert col + "_sd" in header, col
        assert header.index(col + "_sd") == header.index(col) + 1  # beside its quantity
    assert len(body) == s["csv"]["rows"] == s["estimates"]
    idx = {c: i for i, c in enumerate(header)}
    last = body[-1]
    for col in ESTIMATED + ["lat_deg", "lon_deg"]:
        v = float(last[idx[col]])
        assert math.isfinite(v), col
    assert float(last[idx["roll_deg_sd"]]) > 0.0
    boot = [float(r[idx["boot_time_s"]]) for r in body]
    assert all(b2 >= b1 for b1, b2 in zip(boot, boot[1:]))
    # log_time_s is the tlog time (Unix seconds), boot_time_s the autopilot clock
    assert float(body[0][idx["log_time_s"]]) > 1e9
    assert 0.0 <= boot[0] < 5.0
    # nothing non-finite in the file: unknown values are empty cells
    assert not any("nan" in c.lower() or "inf" in c.lower() for r in body for c in r)


def test_plot_written(replayed):
    s, d = replayed
    png = d / "report.png"
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert png.stat().st_size > 50_000


def test_vgo_through_the_same_path(sim_tlog):
    s = replay_file(sim_tlog, estimator="vgo")
    assert s["estimator"] == "vgo"
    assert s["estimates"] > 2000
    assert math.isfinite(s["errors"]["truth"]["all"]["roll_deg"]["rms"])


def test_cli_jobs_and_json(sim_tlog, shared_data, capsys):
    from mavekf.cli import main

    other = shared_data / "jschall__magfit_scaling__test.tlog"
    rc = main(["replay", str(sim_tlog), str(other), "--jobs", "2", "--json"])
    out = json.loads(capsys.readouterr().out)
    assert rc == 0
    assert [r["file"] for r in out] == [str(sim_tlog), str(other)]
    assert all("errors" in r and "error" not in r for r in out)


def test_cli_missing_file(tmp_path, capsys):
    from mavekf.cli import main

    assert main(["replay", str(tmp_path / "nope.tlog")]) == 2
    assert "no such file" in capsys.readouterr().err


def test_replaying_the_output_tlog_reproduces_the_estimates(replayed):
    """Our compid-191 messages in est.tlog are ignored by the decoder (own output):
    replaying it gives the estimates of the original log."""
    s, d = replayed
    again = replay_file(d / "est.tlog", keep_recorder=True)
    assert again["estimates"] == s["estimates"]
    # every one of ours the decoder handles is ignored as own output (ATTITUDE_QUATERNION is not even decoded)
    n_quat = again["messages_by_type"]["ATTITUDE_QUATERNION"]["count"]
    assert "ATTITUDE_QUATERNION" not in s["messages_by_type"]
    assert again["ignored"].get("own_output", 0) == s["out"]["our_packets"] - n_quat
    a, b = s["recorder"].estimates(), again["recorder"].estimates()
    import numpy as np

    # equal to rounding (~1e-11: the estimator's World Magnetic Model date comes from the wall clock)
    assert np.allclose(a, b, rtol=0.0, atol=1e-6, equal_nan=True)
