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


def tlog_records(data: bytes) -> list:
    """(start, end, message id) of each record of an intact tlog (framing only, for
    building damage or taking records out): an 8-byte stamp, then a MAVLink 2 frame
    (id: 24 bits from its byte 7) or a MAVLink 1 frame (id: its byte 5)."""
    out, i = [], 0
    while i < len(data):
        f = i + 8
        magic, ln = data[f], data[f + 1]
        if magic == 0xFD:
            n = 8 + ln + 12 + (13 if data[f + 2] & 1 else 0)
            msgid = data[f + 7] | data[f + 8] << 8 | data[f + 9] << 16
        else:
            n, msgid = 8 + ln + 8, data[f + 5]
        out.append((i, i + n, msgid))
        i += n
    return out
