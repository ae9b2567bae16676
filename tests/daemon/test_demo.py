"""``mavekf demo``, the README's first command, as a user runs it (a subprocess)."""

from __future__ import annotations

import json
import subprocess
import sys

from mavekf.demo import format_summary


def test_demo_runs_and_reports_accuracy_against_truth():
    r = subprocess.run([sys.executable, "-m", "mavekf.cli", "demo", "--duration", "70", "--speedup", "10", "--json"],
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr[-3000:]
    s = json.loads(r.stdout)
    assert s["sitl_returncode"] == 0 and s["estimator"] == "ins"  # the default
    assert s["samples"]["imu"] > 0.95 * 100 * 70  # the simulator's 100 Hz RAW_IMU, all of it
    # the demo's only link is the autopilot's, which gets the light profile: ATTITUDE 10 Hz, WIND 1 Hz
    assert s["published"]["ATTITUDE"] > 0.9 * 10 * 70 and s["published"]["WIND"] > 0.9 * 1 * 70
    phases = set(s["errors"]) - {"all"}
    assert {"climb", "cruise"} <= phases
    err = s["errors"]["all"]
    assert err["roll_deg"]["n"] > 1000
    # plumbing bounds (a sign, frame or unit slip gives tens of degrees / metres); the
    # accuracy itself is bench accuracy's (docs/RESULTS.md: roll/pitch ~0.1-0.2°, yaw ~0.5°)
    assert err["roll_deg"]["rms"] < 1.5 and err["pitch_deg"]["rms"] < 1.5 and err["yaw_deg"]["rms"] < 5
    assert err["hpos_m"]["rms"] < 10 and abs(err["alt_m"]["bias"]) < 10
    assert err["wind_mps"]["rms"] < 2
    text = format_summary(s)
    assert "RMS error vs the simulator's truth" in text and "roll_deg" in text and text.startswith("estimator ins:")


def test_demo_live_view_is_printed():
    r = subprocess.run([sys.executable, "-m", "mavekf.cli", "demo", "--duration", "30", "--speedup", "15", "--warmup", "5"],
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr[-3000:]
    lines = r.stdout.splitlines()
    assert any(line.startswith("t ") and "(ours/truth)" in line for line in lines)  # the live view (one line per 10 s when not a terminal)
    assert any("RMS error" in line for line in lines)
