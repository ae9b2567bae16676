"""``mavekf replay FILE [...]``: recorded flights through the live estimator, as fast as possible.

The same decoder, :class:`~mavekf.pipeline.Pipeline` and estimator as
``mavekf run``, built by :mod:`mavekf.wiring` from the same configuration;
only the source (a log file instead of a link) and the sinks (an output tlog,
a CSV, a PNG report, the error statistics) differ, so a replayed flight
reproduces what the daemon did.

Formats, told by the file's first bytes and not its name: MAVLink telemetry
logs (``.tlog``), ArduPilot DataFlash logs (``.bin``), PX4 ULogs (``.ulg``),
each also compressed with xz, gzip, bzip2 or zstd.

The modules: :mod:`~mavekf.replay.cli` (arguments, checks before any work,
errors as one line), :mod:`~mavekf.replay.run` (one replay and its outputs),
:mod:`~mavekf.replay.outputs` (no overwritten logs, no half files),
:mod:`~mavekf.replay.summary` (what the replay found) and
:mod:`~mavekf.replay.report` (the summary as text or JSON).
"""

from mavekf.replay.cli import add_arguments, main
from mavekf.replay.report import format_summary
from mavekf.replay.run import replay_file

__all__ = ["add_arguments", "format_summary", "main", "replay_file"]
