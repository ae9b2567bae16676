"""Test logs for replay: a short flight of the fake autopilot (a separate process,
as mavekf only ever runs it) and tlogs written with pymavlink directly."""

from __future__ import annotations

import struct
import subprocess
from pathlib import Path

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from mavekf.sitl_process import sitl_command


def make_sim_tlog(path: Path, duration: float = 60.0, seed: int = 1, extra=()) -> Path:
    subprocess.run(sitl_command("--tlog", str(path), "--duration", str(duration), "--seed", str(seed), "-q", *extra),
                   check=True, capture_output=True, timeout=120)
    return path


class TlogMaker:
    """Packs messages as a sender and writes them with tlog framing (8-byte BE µs + packet)."""

    def __init__(self, path: Path, sysid: int = 1, compid: int = 1, t0_us: int = 1_700_000_000_000_000):
        self.f = open(path, "wb")
        self.mav = mavlink.MAVLink(None, srcSystem=sysid, srcComponent=compid)
        self.t0 = t0_us

    def write(self, msg, t_s: float) -> None:
        self.f.write(struct.pack(">Q", self.t0 + int(round(t_s * 1e6))) + msg.pack(self.mav))

    def close(self) -> None:
        self.f.close()
