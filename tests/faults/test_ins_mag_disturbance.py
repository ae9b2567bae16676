"""The full-state filter through the fault benchmark's magnetometer disturbance,
end to end (``mavekf bench faults --estimator ins``: the simulator's tlog with the
field rotated 30° about body z for 20 s from 130 s, replayed through the production
path). On seed 2 the disturbance runs into a waypoint turn: gated in straight
flight, it passed the gate in the turn, where the heading offset and the hard-iron
deviation states could fit part of it, and kept it after the field was back
(12.5° of yaw at a58c91b; 5.3° with the offset state alone). Within
``ins.mag_reset_time_s`` of a gated sample the magnetometer now corrects the
heading but does not teach its calibration states."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest


@pytest.mark.slow
def test_ins_heading_held_through_a_disturbance_into_a_turn(tmp_path):
    cfg = tmp_path / "ins.toml"  # the estimator chosen by a configuration file, as a user would
    cfg.write_text('[estimator]\nkind = "ins"\n')
    r = subprocess.run([sys.executable, "-m", "mavekf", "bench", "faults", "--config", str(cfg), "--only",
                        "mag_disturbance", "--seed", "2", "--seeds", "1", "--jobs", "1", "--json"],
                       capture_output=True, text=True, timeout=600)
    assert r.returncode in (0, 1), r.stderr
    out = json.loads(r.stdout)
    assert out["estimator"] == "ins" and out["config"] == str(cfg)
    sc = out["scenarios"]["mag_disturbance"]
    seed = sc["seeds"]["2"]
    assert seed["during"]["yaw_deg"]["max"] <= 3.0, seed["during"]["yaw_deg"]
    assert seed["after"]["yaw_deg"]["max"] <= 2.0, seed["after"]["yaw_deg"]  # 1.2° measured; 12.5° before
    assert sc["pass"]


def test_a_bad_configuration_is_one_line_before_any_flight(tmp_path):
    cfg = tmp_path / "bad.toml"
    cfg.write_text("[estimator.attitude]\nno_such_key = 1\n")
    r = subprocess.run([sys.executable, "-m", "mavekf", "bench", "faults", "--config", str(cfg)],
                       capture_output=True, text=True, timeout=60)
    assert r.returncode == 2 and r.stdout == ""
    assert r.stderr.count("\n") == 1 and "no_such_key" in r.stderr and r.stderr.startswith("mavekf bench faults:")
