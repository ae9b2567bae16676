"""The fake autopilot as a separate process: how to start it, and a port to talk to it on.

mavekf never imports the simulator (``sitl/`` shares no code or models with
the estimator); the demo, the benchmarks and the tests run ``mavekf-sitl`` as
a program and read what it sends or writes.
"""

from __future__ import annotations

import shutil
import socket
import sys
from pathlib import Path


def sitl_command(*args: str) -> list:
    """``mavekf-sitl ARGS...`` as an argument list: the console script beside
    this Python (a venv), else the one on PATH, else ``python -m sitl.cli``."""
    here = Path(sys.executable).with_name("mavekf-sitl")
    if here.exists():
        head = [str(here)]
    else:
        found = shutil.which("mavekf-sitl")
        head = [found] if found else [sys.executable, "-m", "sitl.cli"]
    return head + [str(a) for a in args]


def free_udp_port() -> int:
    """A UDP port on 127.0.0.1 that nothing is bound to right now."""
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    try:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]
    finally:
        s.close()
