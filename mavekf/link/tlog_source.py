"""A fast, damage-tolerant reader of telemetry logs (``.tlog``).

A tlog is what Mission Planner, QGroundControl and MAVProxy write: each MAVLink
packet preceded by the 8-byte big-endian microsecond Unix time at which the
ground station received it::

    [u64 BE time_us][MAVLink v1 or v2 packet][u64 BE time_us][packet]...

pymavlink's own ``mavutil.mavlink_connection(file)`` reads this byte by byte
through ``parse_char`` and a per-message dispatch (``recv_match``), which tops
out at ~40 000 messages/s. Here the file is read in large chunks, each record
is *framed* from its header (magic, payload length, signature flag: the three
bytes ``MAVLink.bytes_needed`` looks at) and the packet is handed whole to
pymavlink's ``MAVLink.decode``, which checks the CRC (with ``fastcrc``) and
unpacks it. The packet bytes are never interpreted here beyond their length:
pymavlink stays the only MAVLink parser.

Damage (a truncated tail, garbage written into the middle, a packet with a bad
CRC, a dialect we do not know) is read past: after a failure the reader
searches forward for the next position where a plausible timestamp is followed
by a packet that pymavlink decodes with a valid CRC, and counts the skipped
bytes and packets in :class:`TlogStats`. Nothing raises for bad data; an
unreadable file raises ``OSError`` as usual. A compressed file (``.tlog.xz``,
``.gz``, ``.bz2``, ``.zst``) is read through its decompressor
(:mod:`mavekf.link.log_files`).
"""

from __future__ import annotations

import itertools
import struct
from dataclasses import dataclass, field
from pathlib import Path
from typing import Iterable, Iterator, Optional

_CHUNK = 1 << 22  # 4 MiB: large enough to amortise reads, small enough for a Pi's RAM
_BATCH_BYTES = 1 << 14
_MIN_RECORD = 8 + 8  # timestamp + the smallest MAVLink v1 packet (empty payload)
_V1 = 0xFE
_V2 = 0xFD
# During resynchronisation only: a timestamp farther than this from the last
# good one is taken for garbage (real logs have gaps of an hour, not a year).
_RESYNC_MAX_BACK_US = 3600 * 1_000_000
_RESYNC_MAX_FWD_US = 7 * 86400 * 1_000_000


def _next_record_plausible(buf, end: int, n: int, last_ts) -> bool:
    """After a record whose CRC could not be checked (ending at ``end``): does a
    record start there, i.e. a magic byte after a timestamp near ``last_ts``?"""
    nxt = end + 8
    if nxt >= n:
        return True
    if buf[nxt] != _V2 and buf[nxt] != _V1:
        return False
    if last_ts is None:
        return True
    ts = int.from_bytes(buf[end:nxt], "big")
    return last_ts - _RESYNC_MAX_BACK_US <= ts <= last_ts + _RESYNC_MAX_FWD_US


def load_dialect(name: str = "ardupilotmega"):
    """The pymavlink MAVLink 2 dialect module ``name`` (ardupilotmega by default:
    pymavlink's own default, ``all``, is slower to load and not what autopilots speak)."""
    import importlib

    return importlib.import_module(f"pymavlink.dialects.v20.{name}")


class RawPacket:
    """A packet that was framed and counted but deliberately not decoded (its
    type was not asked for). Keeps the bytes so an output tlog can copy it."""

    __slots__ = ("id", "_msgbuf", "_type")

    def __init__(self, msgid: int, msgbuf: bytes, type_name: str):
        self.id = msgid
        self._msgbuf = msgbuf
        self._type = type_name  # the attribute pymavlink messages carry, for decoders' dispatch

    def get_type(self) -> str:
        return self._type

    def get_msgbuf(self) -> bytes:
        return self._msgbuf

    def __repr__(self) -> str:  # pragma: no cover - debugging aid
        return f"RawPacket({self._type}, {len(self._msgbuf)} bytes)"


@dataclass
class TlogStats:
    """What the reader saw; ``bytes_skipped`` and ``bad_packets`` say how damaged the file was."""

    bytes_read: int = 0
    packets: int = 0
    """Records yielded (decoded or raw)."""
    bad_packets: int = 0
    """Framed packets pymavlink rejected (CRC, length, incompat flags)."""
    unknown_packets: int = 0
    """Packets whose message id the dialect does not define (yielded as pymavlink's MAVLink_unknown)."""
    bytes_skipped: int = 0
    """Bytes thrown away while searching for the next good record (garbage, damage)."""
    resyncs: int = 0
    """Number of damaged regions the reader had to search past."""
    truncated_tail_bytes: int = 0
    """An incomplete record at the end of the file (a log cut off mid-write)."""
    verified_packets: int = 0
    """Records whose CRC pymavlink checked (a file with none is not a tlog)."""
    counts_by_id: dict = field(default_factory=dict)
    """Records per MAVLink message id (names via :meth:`TlogSource.type_counts`)."""
    first_time_s: Optional[float] = None
    last_time_s: Optional[float] = None

    @property
    def damaged(self) -> bool:
        return bool(self.bytes_skipped or self.bad_packets or self.truncated_tail_bytes)

    def describe(self) -> str:
        if not self.damaged:
            return "file intact"
        parts = []
        if self.bytes_skipped:
            parts.append(f"{self.bytes_skipped} bytes skipped in {self.resyncs} damaged region(s)")
        if self.bad_packets:
            parts.append(f"{self.bad_packets} packets rejected by pymavlink (CRC/length)")
        if self.truncated_tail_bytes:
            parts.append(f"truncated: {self.truncated_tail_bytes} bytes of an incomplete last record")
        return "; ".join(parts)


class TlogSource:
    """Iterate ``(log_time_s, message)`` over a tlog, fast and past damage.

    ``log_time_s`` is the ground station's receive time (Unix seconds) from the
    tlog framing; the autopilot's own clock is in the messages' ``time_boot_ms``
    / ``time_usec`` fields, which the decoder uses.

    ``decode_types``: names of message types to decode (e.g. the decoder's
    needs); other packets are framed, counted and yielded as :class:`RawPacket`
    (bytes kept, CRC not checked) when ``yield_raw`` is true, else dropped.
    ``None`` (the default) decodes everything, like ``mavutil``.
    """

    def __init__(self, path: str | Path, dialect: str = "ardupilotmega",
                 decode_types: Optional[Iterable[str]] = None, yield_raw: bool = True,
                 chunk_size: int = _CHUNK):
        self.path = Path(path)
        self.chunk_size = max(4096, int(chunk_size))
        """Bytes per read; ``stats.bytes_read`` advances by this much (a progress bar uses smaller chunks)."""
        self.dialect = load_dialect(dialect)
        self.stats = TlogStats()
        self._mav = self.dialect.MAVLink(None)
        self._decode_ids: Optional[frozenset] = None
        if decode_types is not None:
            wanted = {str(t).upper() for t in decode_types}
            self._decode_ids = frozenset(mid for mid, cls in self.dialect.mavlink_map.items()
                                         if cls.msgname in wanted)
        self._yield_raw = yield_raw
        self._file = None

    def progress(self) -> float:
        """Fraction of the file on disk read so far (0..1; compressed bytes for a compressed file)."""
        f = self._file
        return f.progress() if f is not None else 0.0

    def type_counts(self) -> dict[str, int]:
        """Records per message type name (unknown ids as ``UNKNOWN_<id>``)."""
        names = {}
        mmap = self.dialect.mavlink_map
        for mid, n in sorted(self.stats.counts_by_id.items()):
            cls = mmap.get(mid)
            names[cls.msgname if cls is not None else f"UNKNOWN_{mid}"] = n
        return names

    def __iter__(self) -> Iterator[tuple[float, object]]:
        return itertools.chain.from_iterable(self._records())

    def batches(self) -> Iterator[list[tuple[float, object]]]:
        """The records as lists of ``(log_time_s, message)``, a few hundred at a
        time (what replay's loop wants: no generator step per record)."""
        return self._records()

    # The hot loop: every local lookup hoisted, one struct call per record header;
    # records are collected into a list per buffer refill and the list yielded.
    def _records(self) -> Iterator[list[tuple[float, object]]]:
        stats = self.stats
        counts = stats.counts_by_id
        decode = self._mav.decode
        decode_ids = self._decode_ids
        yield_raw = self._yield_raw
        mavlink_map = self.dialect.mavlink_map
        MAVError = self.dialect.MAVError
        unknown_cls = self.dialect.MAVLink_unknown
        ts_unpack = struct.Struct(">Q").unpack_from
        # 8-byte stamp, then the v2 header's magic, length, incompat flags, 4 bytes
        # not read here (compat flags, seq, sysid, compid) and the 3-byte message id
        head_unpack = struct.Struct(">QBBB4xBBB").unpack_from
        back_us, fwd_us = _RESYNC_MAX_BACK_US, _RESYNC_MAX_FWD_US
        # longest payload of each known type: a longer one is damage (checked
        # for the records we frame without decoding, whose CRC nobody checks)
        max_len = {mid: cls.unpacker.size for mid, cls in mavlink_map.items()}
        chunk_size = self.chunk_size
        last_ts = None
        resyncing = False
        buf = bytearray()  # a slice of a bytearray is the bytearray decode() wants: one copy per packet
        pos = 0
        eof = False
        from mavekf.link.log_files import LogFile

        with LogFile(self.path) as f:
            self._file = f
            while True:
                # Refill when fewer than a maximal record (8 + 280 bytes) remain.
                if not eof and len(buf) - pos <= 300:
                    chunk = f.read(chunk_size)
                    stats.bytes_read += len(chunk)
                    if not chunk:
                        eof = True
                    buf = buf[pos:] + chunk
                    pos = 0
                n = len(buf)
                if n - pos < _MIN_RECORD:
                    if eof:
                        if n - pos:
                            stats.truncated_tail_bytes += n - pos
                        break
                    continue
                limit = n - 300 if not eof else n
                # a batch of ~16 KiB of the file (~300 records): small enough
                # that the consumer's working set stays in the CPU caches
                limit = min(limit, pos + _BATCH_BYTES)
                out: list = []
                append = out.append
                # per-record counts kept in locals, written to ``stats`` once a batch
                n_packets = n_verified = 0
                while pos < limit:
                    if n - pos < _MIN_RECORD:
                        # eof here (else limit stops us earlier): a cut-off record.
                        stats.truncated_tail_bytes += n - pos
                        pos = n
                        break
                    if pos + 18 <= n:
                        # stamp, magic, length, incompat flags (v2) and the v2 message id in one call
                        ts, magic, mlen, iflags, id0, id1, id2 = head_unpack(buf, pos)
                    else:  # the file's last few bytes: a v1 record of 16-17 bytes, or a cut-off one
                        ts, magic, mlen, iflags = ts_unpack(buf, pos)[0], buf[pos + 8], buf[pos + 9], buf[pos + 10]
                        id0 = id1 = id2 = 0  # (a v2 record is 20 bytes at least: cut off below)
                    ok = False
                    if magic == _V2:
                        flen = mlen + (25 if iflags & 1 else 12)
                        ok = not (iflags & 0xFE)
                        msgid = id0 | (id1 << 8) | (id2 << 16)
                    elif magic == _V1:
                        flen = mlen + 8
                        msgid = buf[pos + 13]
                        ok = True
                    if ok:
                        end = pos + 8 + flen
                        if end > n:
                            # Only possible at eof: the file was cut off mid-record.
                            stats.truncated_tail_bytes += n - pos
                            pos = n
                            break
                        msg = None
                        verified = False
                        if resyncing and last_ts is not None and not (-back_us <= ts - last_ts <= fwd_us):
                            ok = False
                        elif decode_ids is not None and msgid not in decode_ids:
                            # Unverifiable (no CRC check): only trust it if the
                            # next record is framed where it should be (always:
                            # garbage claiming a long length would swallow good records).
                            ok = mlen <= max_len.get(msgid, 255) and _next_record_plausible(buf, end, n, last_ts)
                            if ok and yield_raw:
                                cls = mavlink_map.get(msgid)
                                msg = RawPacket(msgid, bytes(buf[pos + 8:end]),
                                                cls.msgname if cls is not None else f"UNKNOWN_{msgid}")
                        else:
                            try:
                                msg = decode(buf[pos + 8:end])
                            except (MAVError, struct.error, TypeError, ValueError, IndexError):
                                if not resyncing:
                                    stats.bad_packets += 1
                                ok = False
                            else:
                                if msg.__class__ is unknown_cls:
                                    if not _next_record_plausible(buf, end, n, last_ts):
                                        ok = False
                                    else:
                                        stats.unknown_packets += 1
                                else:
                                    verified = True
                                    n_verified += 1
                        if ok:
                            resyncing = False
                            try:
                                counts[msgid] += 1
                            except KeyError:
                                counts[msgid] = 1
                            n_packets += 1
                            if last_ts is None:
                                stats.first_time_s = ts * 1e-6
                                last_ts = ts
                            elif verified and -back_us <= ts - last_ts <= fwd_us:
                                # only a CRC-checked packet with a plausible stamp moves the
                                # clock: one wild stamp would make every later record fail
                                # the resynchronisation window and the rest of the file be skipped
                                last_ts = ts
                            pos = end
                            if msg is not None:
                                append((ts * 1e-6, msg))
                            continue
                    # Damage: search forward for the next candidate magic byte
                    # (C-speed find), counting the bytes we give up on.
                    if not resyncing:
                        resyncing = True
                        stats.resyncs += 1
                    a = buf.find(b"\xfd", pos + 9)
                    b = buf.find(b"\xfe", pos + 9)
                    nxt = min(x for x in (a, b, n + 8) if x >= 0) - 8
                    if eof and nxt >= n:
                        nxt = n
                    stats.bytes_skipped += nxt - pos
                    pos = nxt
                stats.packets += n_packets
                stats.verified_packets += n_verified
                if out:
                    yield out
                if pos >= n and eof:
                    break
        if last_ts is not None:
            stats.last_time_s = last_ts * 1e-6

    def read_all(self) -> list[tuple[float, object]]:
        """Every record as a list (tests, small files)."""
        return list(self)


def parse_floor(path: str | Path, dialect: str = "ardupilotmega",
                decode_types: Optional[Iterable[str]] = None) -> tuple[int, TlogStats]:
    """Read a whole file with :class:`TlogSource` and do nothing else: the
    speed floor that replay is measured against."""
    src = TlogSource(path, dialect=dialect, decode_types=decode_types)
    n = 0
    for _ in src:
        n += 1
    return n, src.stats


def first_record_utc(path: str | Path):
    """When the tlog was recorded: the UNIX time (µs) that frames its first
    record, as a UTC datetime; ``None`` when the stamp is not a plausible wall
    clock (2000-2100) or the file cannot be read."""
    import datetime as dt

    from mavekf.link.log_files import LogError, LogFile

    try:
        with LogFile(path) as f:
            head = f.read(8)
        (usec,) = struct.unpack(">Q", head)
        when = dt.datetime.fromtimestamp(usec * 1e-6, tz=dt.timezone.utc)
    except (OSError, LogError, struct.error, ValueError, OverflowError):
        return None
    return when if 2000 <= when.year <= 2100 else None
