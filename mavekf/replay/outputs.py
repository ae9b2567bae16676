"""Output files of a replay: never overwrite a flight log, never leave half a file.

Before any work, :func:`check_outputs` refuses an output that names one of the
inputs or exists already (unless ``force``), one whose folder does not exist,
and two outputs that name the same file. Each output is then written to a
temporary file beside its target (:class:`AtomicOutput`) and renamed onto it
only when the replay has finished: an interrupted or failed replay leaves the
target as it was, and a reader never sees a half-written file.
"""

from __future__ import annotations

import contextlib
import os
import tempfile
from pathlib import Path
from typing import Iterable, Optional


def _same(a: Path, b: Path) -> bool:
    try:
        return a.exists() and b.exists() and os.path.samefile(a, b)
    except OSError:
        return False


def check_outputs(inputs: Iterable[Path], outputs: Iterable[Optional[Path]], force: bool = False) -> list[str]:
    """One line per problem with the planned ``outputs`` (``None`` entries are skipped); empty if all is well."""
    problems = []
    ins = [Path(p) for p in inputs]
    seen: dict = {}
    for out in outputs:
        if out is None:
            continue
        out = Path(out)
        key = os.path.abspath(out)
        if key in seen:
            problems.append(f"{out}: named for two outputs")
            continue
        seen[key] = out
        folder = out.parent
        if not folder.is_dir():
            problems.append(f"{out}: folder {folder} does not exist")
        elif out.is_dir():
            problems.append(f"{out}: is a folder")
        elif any(_same(out, i) or os.path.abspath(i) == key for i in ins):
            if not force:
                problems.append(f"{out}: is an input log; refusing to overwrite it (--force to do it anyway)")
        elif out.exists() and not force:
            problems.append(f"{out}: exists; refusing to overwrite it (--force to replace it)")
        elif not os.access(folder, os.W_OK):
            problems.append(f"{out}: folder {folder} is not writable")
    return problems


class AtomicOutput:
    """A temporary file beside ``target`` (``temp``), renamed onto it by :meth:`commit`.

    :meth:`discard` (or leaving a ``with`` block on an exception) removes the
    temporary file and leaves ``target`` untouched."""

    def __init__(self, target: str | Path):
        self.target = Path(target)
        fd, tmp = tempfile.mkstemp(prefix=f".{self.target.name}.", suffix=".part", dir=self.target.parent)
        os.close(fd)
        self.temp = Path(tmp)
        self.done = False

    def commit(self) -> Path:
        # mkstemp makes the file private (0600); an output gets the usual mode (umask)
        umask = os.umask(0)
        os.umask(umask)
        with contextlib.suppress(OSError):
            os.chmod(self.temp, 0o666 & ~umask)
        os.replace(self.temp, self.target)
        self.done = True
        return self.target

    def discard(self) -> None:
        if not self.done:
            with contextlib.suppress(OSError):
                self.temp.unlink()
            self.done = True

    def __enter__(self) -> "AtomicOutput":
        return self

    def __exit__(self, exc_type, *_exc) -> None:
        if exc_type is not None:
            self.discard()
