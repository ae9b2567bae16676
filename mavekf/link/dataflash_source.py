"""ArduPilot DataFlash logs (``.bin``), read with pymavlink's DFReader.

The autopilot writes these on its SD card at the sensors' own rates (IMU
50-400 Hz, BARO 10-50 Hz, GPS 5-10 Hz), where a ground-station tlog carries
only the 1-4 Hz of the SRx_RAW_SENS stream: the log to use for accuracy.

:class:`DataflashSource` yields ``(log_time_s, message)`` like
:class:`~mavekf.link.tlog_source.TlogSource`; ``log_time_s`` is DFReader's
``_timestamp`` (Unix time where the log has GPS time, else boot time). The
messages are DFReader's ``DFMessage`` objects in the log's own units; the
conversion to SI happens in :mod:`mavekf.decode.dataflash_to_si`.
"""

from __future__ import annotations

import contextlib
import io
from pathlib import Path
from typing import Iterable, Iterator, Optional

DATAFLASH_MAGIC = b"\xa3\x95"


def is_dataflash(path: str | Path) -> bool:
    """True when the file starts like a DataFlash binary log (0xA3 0x95 header)."""
    try:
        with open(path, "rb") as f:
            return f.read(2) == DATAFLASH_MAGIC
    except OSError:
        return False


class DataflashSource:
    """Iterate ``(log_time_s, DFMessage)`` over a DataFlash ``.bin`` log.

    ``types``: message names to return (DFReader then skips the others using
    its index, which is much faster than reading everything); ``None`` = all.
    """

    def __init__(self, path: str | Path, types: Optional[Iterable[str]] = None):
        self.path = Path(path)
        self.types = set(types) if types is not None else None
        self.counts: dict = {}
        self.stderr_notes = ""
        """What DFReader printed about damage (it writes to stderr)."""
        self._reader = None

    def _open(self):
        from pymavlink import DFReader

        buf = io.StringIO()
        with contextlib.redirect_stderr(buf), contextlib.redirect_stdout(buf):
            reader = DFReader.DFReader_binary(str(self.path), zero_time_base=False)
        self.stderr_notes += buf.getvalue()
        return reader

    def __iter__(self) -> Iterator[tuple[float, object]]:
        reader = self._reader = self._open()
        counts = self.counts
        types = self.types
        notes = io.StringIO()
        try:
            with contextlib.redirect_stderr(notes):
                while True:
                    m = reader.recv_match(type=types) if types is not None else reader.recv_msg()
                    if m is None:
                        break
                    t = m.get_type()
                    counts[t] = counts.get(t, 0) + 1
                    yield m._timestamp, m
        finally:
            self.stderr_notes += notes.getvalue()
            with contextlib.suppress(Exception):
                reader.close()

    @property
    def bytes_read(self) -> int:
        """How far DFReader has got in the file (for a progress bar)."""
        r = self._reader
        return int(getattr(r, "offset", 0)) if r is not None else 0

    def type_counts(self) -> dict:
        return dict(sorted(self.counts.items()))
