"""Output tlog: every input packet, with our estimates interleaved.

:class:`TlogWriterSink` is a pipeline sink. For each input message it writes
the packet's original bytes behind its original 8-byte big-endian µs tlog
timestamp; for each estimate that is due it writes our ATTITUDE,
ATTITUDE_QUATERNION, WIND and GLOBAL_POSITION_INT (packed by the one SI→MAVLink
encoder, :class:`~mavekf.publish.si_to_mavlink.MavlinkEncoder`, from compid
191) right after the input message that produced the estimate and stamped with
that message's tlog time. The messages' own ``time_boot_ms`` are on the
autopilot's clock, so MAVExplorer / QGroundControl plot our ATTITUDE and the
autopilot's on one axis.

Input that is not MAVLink (a DataFlash log) has no packets to copy: then only
our messages are written, stamped with the DataFlash log time.
"""

from __future__ import annotations

import struct
from pathlib import Path
from typing import Optional

from mavekf.pipeline import ATTITUDE, POSITION, WIND, Sink

_TS = struct.Struct(">Q")


class TlogWriterSink(Sink):
    def __init__(self, path: str | Path, encoder, output_config=None, sysid_of=None, copy_input: bool = True):
        from mavekf.config import OutputConfig

        self.path = Path(path)
        self.f = open(self.path, "wb", buffering=1 << 20)
        self.enc = encoder
        self.cfg = output_config or OutputConfig()
        self.copy_input = copy_input
        self._sysid_of = sysid_of
        self._sysid_set = False
        self.input_packets = 0
        self.our_packets = 0
        self._last_ts = 0

    def on_input(self, msg, log_time_s: Optional[float]) -> None:
        if not self.copy_input or log_time_s is None:
            return
        buf = getattr(msg, "_msgbuf", None)
        if buf is None:
            return
        ts = int(round(log_time_s * 1e6))
        self._last_ts = ts
        self.f.write(_TS.pack(ts) + bytes(buf))
        self.input_packets += 1

    def on_estimate(self, est, due, log_time_s, boot_time_s) -> None:
        if not self._sysid_set and self._sysid_of is not None:
            sysid = self._sysid_of()
            if sysid:
                self.enc.sysid = sysid
                self._sysid_set = True
        ts = int(round(log_time_s * 1e6)) if log_time_s is not None else self._last_ts
        stamp = _TS.pack(ts)
        enc, c = self.enc, self.cfg
        msgs = []
        if due & ATTITUDE:
            if c.attitude:
                msgs.append(enc.attitude_msg(est, boot_time_s))
            if c.attitude_quaternion:
                msgs.append(enc.attitude_quaternion_msg(est, boot_time_s))
        if due & WIND and c.wind:
            msgs.append(enc.wind_msg(est))
        if due & POSITION and c.global_position:
            msgs.append(enc.global_position_msg(est, boot_time_s))
        w = self.f.write
        for m in msgs:
            if m is not None:
                w(stamp + enc.pack(m))
                self.our_packets += 1

    def close(self) -> None:
        if not self.f.closed:
            self.f.close()
