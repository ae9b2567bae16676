"""The ``mavekf`` command line: every advertised subcommand is really there."""

import subprocess
import sys

import pytest

from mavekf.bench.cli import KINDS
from mavekf.cli import COMMANDS, build_parser, main


def test_every_command_and_bench_kind_is_installed():
    args_missing = []
    parser = build_parser()
    for name in COMMANDS:
        ns = parser.parse_args([name] + (["speed"] if name == "bench" else []) + (["x.tlog"] if name in ("replay", "calibrate") else []))
        if getattr(ns, "_missing", None):
            args_missing.append(name)
    for kind in KINDS:
        ns = parser.parse_args(["bench", kind] + (["x.tlog"] if kind == "reallog" else []))
        if getattr(ns, "_bench_missing", None):
            args_missing.append(f"bench {kind}")
    assert args_missing == []


@pytest.mark.parametrize("argv", [[], ["bench"]])
def test_no_command_is_a_usage_error(argv, capsys):
    assert main(argv) == 2


def test_console_script_runs():
    out = subprocess.run([sys.executable, "-m", "mavekf.cli", "--version"], capture_output=True, text=True, timeout=60)
    assert out.returncode == 0 and out.stdout.startswith("mavekf ")


def test_python_dash_m_mavekf_is_the_command():
    out = subprocess.run([sys.executable, "-m", "mavekf", "bench", "--help"], capture_output=True, text=True, timeout=60)
    assert out.returncode == 0 and "latency" in out.stdout
    out = subprocess.run([sys.executable, "-m", "mavekf", "no-such-command"], capture_output=True, text=True, timeout=60)
    assert out.returncode == 2 and "invalid choice" in out.stderr
