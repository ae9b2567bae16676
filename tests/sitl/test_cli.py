"""mavekf-sitl's command line as a user types it."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

from sitl.cli import build_parser, join_negative_pairs


def test_negative_pairs_are_taken_as_the_help_writes_them():
    """``--wind -3,-2`` (the help's own default is -2.83,-2.83) and a negative
    ``--board-trim``: argparse alone refuses a value that starts with '-'."""
    argv = ["--tlog", "x.tlog", "--wind", "-8.5,-8.5", "--board-trim", "-2,3", "--lat", "-33.9",
            "--gps-antenna", "-0.2,0.5,-0.1"]
    args = build_parser().parse_args(join_negative_pairs(argv))
    assert args.wind == "-8.5,-8.5" and args.board_trim == (-2.0, 3.0) and args.lat == -33.9
    assert args.gps_antenna == (-0.2, 0.5, -0.1)
    assert join_negative_pairs(["--wind=1,2", "--seed", "3"]) == ["--wind=1,2", "--seed", "3"]


def test_a_flight_in_a_negative_wind_runs_from_the_shell(tmp_path):
    tlog = tmp_path / "w.tlog"
    exe = Path(sys.executable).with_name("mavekf-sitl")  # the installed command
    r = subprocess.run([str(exe), "--tlog", str(tlog), "--duration", "5", "--wind", "-3,-2", "-q"],
                       capture_output=True, text=True, timeout=60)
    assert r.returncode == 0, r.stderr
    assert tlog.stat().st_size > 10_000
