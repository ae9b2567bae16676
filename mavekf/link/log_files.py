"""Flight-log files on disk: which format a file holds, and reading it through its compression.

A log is told by its first bytes, never by its name: a DataFlash ``.bin``
starts ``A3 95``, a PX4 ULog ``ULog`` + ``01 12 35``, and anything else is
read as a tlog (whose framing has no magic: the reader decides by finding
CRC-valid MAVLink records, see :mod:`mavekf.link.tlog_source`).

Compressed files are read directly, told by their own magic bytes as well:
xz, gzip and bzip2 with the standard library, zstd with the ``zstandard``
package when it is installed (``pip install 'mavekf[replay]'``). A tlog or a
ULog is decompressed as a stream; a DataFlash log is decompressed into a
temporary file first, because pymavlink's DFReader memory-maps its input.

Every failure to use a file is a :class:`LogError` with one line that names the
file and says what is wrong (a folder, an empty file, not a flight log).
"""

from __future__ import annotations

import bz2
import contextlib
import gzip
import lzma
import os
import shutil
import tempfile
from pathlib import Path
from typing import BinaryIO, Iterator, Optional

DATAFLASH_MAGIC = b"\xa3\x95"
ULOG_MAGIC = b"ULog\x01\x12\x35"

_COMPRESSION_MAGIC = (
    (b"\xfd7zXZ\x00", "xz"),
    (b"\x1f\x8b", "gzip"),
    (b"BZh", "bzip2"),
    (b"\x28\xb5\x2f\xfd", "zstd"),
)


class LogError(Exception):
    """A file that cannot be replayed; ``str()`` is the one line to show the user."""


def compression_of(path: str | Path) -> Optional[str]:
    """``"xz"``, ``"gzip"``, ``"bzip2"``, ``"zstd"`` or ``None`` (not compressed), from the first bytes."""
    with open(path, "rb") as f:
        head = f.read(6)
    for magic, name in _COMPRESSION_MAGIC:
        if head.startswith(magic):
            return name
    return None


def _decompressing(raw: BinaryIO, kind: Optional[str], path: Path) -> BinaryIO:
    if kind is None:
        return raw
    if kind == "xz":
        return lzma.open(raw, "rb")
    if kind == "gzip":
        return gzip.open(raw, "rb")
    if kind == "bzip2":
        return bz2.open(raw, "rb")
    try:
        import zstandard
    except ImportError:
        raise LogError(f"{path}: zstd-compressed; reading it needs the zstandard package "
                       "(pip install 'mavekf[replay]', or unpack it with unzstd)") from None
    return zstandard.ZstdDecompressor().stream_reader(raw)


class LogFile:
    """A log file opened for reading through its compression.

    ``stream`` yields the uncompressed bytes; :meth:`progress` is the fraction
    of the file *on disk* consumed so far (for a progress bar: the uncompressed
    size of a stream is not known in advance)."""

    def __init__(self, path: str | Path):
        self.path = Path(path)
        self.size = self.path.stat().st_size
        self.compression = compression_of(self.path)
        self._raw = open(self.path, "rb")
        try:
            self.stream = _decompressing(self._raw, self.compression, self.path)
        except BaseException:
            self._raw.close()
            raise

    def progress(self) -> float:
        try:
            return min(1.0, self._raw.tell() / self.size) if self.size else 1.0
        except (OSError, ValueError):  # closed
            return 1.0

    def read(self, n: int = -1) -> bytes:
        try:
            return self.stream.read(n)
        except (OSError, EOFError, lzma.LZMAError) as exc:
            # a damaged or cut-off compressed file: what was read so far is kept
            raise LogError(f"{self.path}: the {self.compression} data is damaged ({exc})") from None

    def close(self) -> None:
        with contextlib.suppress(Exception):
            self.stream.close()
        self._raw.close()

    def __enter__(self) -> "LogFile":
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def check_readable(path: str | Path) -> Path:
    """The path, if it names a non-empty regular file; else :class:`LogError`."""
    p = Path(path)
    if p.is_dir():
        raise LogError(f"{p}: is a folder, not a log file")
    if not p.exists():
        raise LogError(f"{p}: no such file")
    if not p.is_file():
        raise LogError(f"{p}: not a regular file")
    if not os.access(p, os.R_OK):
        raise LogError(f"{p}: not readable (permission denied)")
    if p.stat().st_size == 0:
        raise LogError(f"{p}: empty file")
    return p


def log_format(path: str | Path) -> str:
    """``"dataflash"``, ``"ulog"`` or ``"tlog"`` from the (uncompressed) first bytes.

    Raises :class:`LogError` for a file that is a folder, empty, or whose
    compressed content is empty or damaged."""
    p = check_readable(path)
    with LogFile(p) as f:
        head = f.read(len(ULOG_MAGIC))
    if not head:
        raise LogError(f"{p}: empty once decompressed")
    if head.startswith(DATAFLASH_MAGIC):
        return "dataflash"
    if head.startswith(ULOG_MAGIC):
        return "ulog"
    return "tlog"


@contextlib.contextmanager
def plain_file(path: str | Path) -> Iterator[Path]:
    """A path to the uncompressed content: the file itself, or a temporary
    copy (removed on exit) for a compressed one (DFReader needs a real file)."""
    p = Path(path)
    if compression_of(p) is None:
        yield p
        return
    fd, tmp = tempfile.mkstemp(prefix="mavekf-", suffix="-" + p.name.rsplit(".", 1)[0])
    try:
        with os.fdopen(fd, "wb") as out, LogFile(p) as f:
            shutil.copyfileobj(f, out, 1 << 20)
        yield Path(tmp)
    finally:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
