"""``mavekf run`` with the paper's cascade (``--estimator cascade``, the lighter
choice) on the simulator, through the demo (the simulator a separate process,
UDP on 127.0.0.1, the daemon's pipeline and publishers), as a user runs it.
The default, the full-state filter, is tests/daemon/test_demo.py's."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest


@pytest.mark.slow
def test_daemon_runs_the_cascade_on_the_simulator():
    r = subprocess.run([sys.executable, "-m", "mavekf.cli", "demo", "--estimator", "cascade", "--duration", "50",
                        "--speedup", "10", "--json"], capture_output=True, text=True, timeout=180)
    assert r.returncode == 0, r.stderr[-3000:]
    s = json.loads(r.stdout)
    assert s["sitl_returncode"] == 0 and s["estimator"] == "cascade"
    assert s["published"]["ATTITUDE"] > 0.9 * 10 * 50 and s["published"]["WIND"] > 0.9 * 1 * 50
    err = s["errors"]["all"]
    assert err["roll_deg"]["n"] > 1000
    # plumbing bounds (a sign, frame or unit slip gives tens of degrees / metres); the
    # accuracy itself is bench accuracy's (docs/RESULTS.md: roll/pitch ~0.3°, yaw ~1.7°)
    assert err["roll_deg"]["rms"] < 2 and err["pitch_deg"]["rms"] < 2 and err["yaw_deg"]["rms"] < 6
    assert err["hpos_m"]["rms"] < 10 and abs(err["alt_m"]["bias"]) < 10 and err["wind_mps"]["rms"] < 2
