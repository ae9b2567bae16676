"""tools/sensor_timing.py's GPS lag, on a simulator tlog whose lag is known:
with ideal sensors (no receiver noise to bias the scan) the position and the
velocity of each fix meet the truth exactly ``--gps-lag`` before its stamp."""

from __future__ import annotations

import subprocess

import pytest


@pytest.mark.parametrize("lag", [0.08, 0.15])
def test_the_tool_finds_the_simulators_gps_lag(tmp_path, load_tool, lag):
    from mavekf.sitl_process import sitl_command

    path = tmp_path / "flight.tlog"
    subprocess.run(sitl_command("--tlog", str(path), "--duration", "120", "--seed", "2", "--ideal-sensors",
                                "--gps-lag", str(lag), "-q"), check=True, capture_output=True, timeout=120)
    by_position, by_velocity = load_tool("sensor_timing")._gps_lag(str(path))
    assert by_position == pytest.approx(lag, abs=0.003)
    assert by_velocity == pytest.approx(lag, abs=0.003)
