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
import datetime as dt
import io
from pathlib import Path
from typing import Iterable, Iterator, Optional

from mavekf.link.log_files import LogError, log_format, plain_file

_GPS_EPOCH = dt.datetime(1980, 1, 6, tzinfo=dt.timezone.utc)


def is_dataflash(path: str | Path) -> bool:
    """True when the file (compressed or not) starts like a DataFlash binary log (0xA3 0x95 header)."""
    try:
        return log_format(path) == "dataflash"
    except (OSError, LogError):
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
        self._opened: Optional[tuple] = None
        """``(reader, ExitStack of its plain file)`` opened by :meth:`start_utc`
        and not yet read: the pass over the records takes it over, so that
        the log is not indexed (and, compressed, unpacked) twice."""

    def _open(self, path: Path):
        from pymavlink import DFReader

        buf = io.StringIO()
        with contextlib.redirect_stderr(buf), contextlib.redirect_stdout(buf):
            reader = DFReader.DFReader_binary(str(path), zero_time_base=False)
        self.stderr_notes += buf.getvalue()
        return reader

    def _open_plain(self) -> tuple:
        # a compressed log is unpacked to a temporary file first: DFReader memory-maps its input
        stack = contextlib.ExitStack()
        try:
            reader = self._open(stack.enter_context(plain_file(self.path)))
        except BaseException:
            stack.close()
            raise
        return reader, stack

    def __iter__(self) -> Iterator[tuple[float, object]]:
        opened, self._opened = self._opened, None
        reader, stack = opened if opened is not None else self._open_plain()
        with stack:
            yield from self._records(reader)

    def _records(self, reader) -> Iterator[tuple[float, object]]:
        self._reader = reader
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

    def start_utc(self, max_messages: int = 20000) -> Optional[dt.datetime]:
        """When the log was recorded: the GPS time (week and milliseconds of
        week) of the first GPS message that has one, among the first
        ``max_messages`` GPS messages; None without (no lock, an old format).
        The magnetic field model is evaluated at this date (a replay must not
        depend on the day it is run). The reader is rewound and kept for
        the pass over the records."""
        if self._opened is None:
            self._opened = self._open_plain()
        reader = self._opened[0]
        try:
            with contextlib.redirect_stderr(io.StringIO()):
                for _ in range(max_messages):
                    m = reader.recv_match(type="GPS")
                    if m is None:
                        return None
                    week = getattr(m, "GWk", getattr(m, "Week", 0)) or 0
                    ms = getattr(m, "GMS", getattr(m, "TimeMS", 0)) or 0
                    if week > 0 and int(getattr(m, "Status", 0)) >= 3:
                        # GPS time runs ahead of UTC by the leap seconds (18 s): nothing for a date
                        when = _GPS_EPOCH + dt.timedelta(weeks=week, milliseconds=ms)
                        return when if 2000 <= when.year <= 2100 else None
        finally:
            reader.rewind()
        return None

    def progress(self) -> float:
        """Fraction of the log read so far (0..1, for a progress bar)."""
        r = self._reader
        if r is None:
            return 0.0
        size = getattr(r, "data_len", 0)
        return min(1.0, int(getattr(r, "offset", 0)) / size) if size else 1.0

    def type_counts(self) -> dict:
        return dict(sorted(self.counts.items()))
