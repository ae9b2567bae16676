"""How a log or a link becomes a running estimator: the one place the parts are put together.

``mavekf run`` (:mod:`mavekf.daemon`), ``mavekf replay``, ``mavekf calibrate``
and the benchmarks all build their estimator and their
:class:`~mavekf.pipeline.Pipeline` here, so that a replayed flight is
estimated exactly as the daemon would have estimated it live, and a benchmark
measures what the user runs:

* :func:`make_estimator` — the estimator of a kind (``ESTIMATOR_KINDS``) from
  the configuration's ``[estimator]`` section;
* :func:`build_pipeline` — decoder → estimator → sinks with the ``[output]``
  schedule and the ``[crosscheck]`` of the configuration;
* :func:`open_log` — a log file on disk (tlog, DataFlash, PX4 ULog; plain or
  compressed) as its source, its decoder and the configuration to use for it
  (the World Magnetic Model at the log's date unless the configuration fixes
  the year: declination drifts by up to ~0.2°/year, and a replay must not
  depend on the day it is run);
* :func:`run_log` — the replay loop.
"""

from __future__ import annotations

import copy
import datetime as dt
import itertools
from dataclasses import dataclass
from pathlib import Path
from typing import Callable, Iterable, Optional

from mavekf.estimation import CLI_CHOICES
from mavekf.link.log_files import LogError, log_format

__all__ = ["ESTIMATOR_KINDS", "LogError", "LogInput", "build_pipeline", "make_estimator", "open_log", "run_log"]

ESTIMATOR_KINDS = CLI_CHOICES
"""``--estimator`` choices: ``ins`` (the full-state navigation filter,
default), ``cascade`` (the three-stage EKF), ``vgo`` (the baseline); ``ekf`` is an old
name of ``cascade``."""

_BATCH = 256


def make_estimator(kind: Optional[str], config):
    """The estimator ``kind`` (one of :data:`ESTIMATOR_KINDS`; ``None`` = the
    configuration's ``[estimator] kind``) built from ``config.estimator``
    (``config``: a :class:`~mavekf.config.MavekfConfig`)."""
    from mavekf.estimation import make_estimator as make

    return make(kind, config.estimator)


def build_pipeline(decoder, config, estimator=None, sinks: Iterable = ()):
    """The :class:`~mavekf.pipeline.Pipeline` of ``decoder`` → estimator → ``sinks``.

    ``estimator``: a kind for :func:`make_estimator` (str or ``None``), or an
    estimator object already built. ``config``: a
    :class:`~mavekf.config.MavekfConfig` (its output schedule and cross-check)."""
    from mavekf.pipeline import Pipeline

    est = make_estimator(estimator, config) if estimator is None or isinstance(estimator, str) else estimator
    return Pipeline(decoder, est, list(sinks), config.output, config.crosscheck)


@dataclass
class LogInput:
    """A log opened for replay (see :func:`open_log`)."""

    path: Path
    format: str
    """``"tlog"``, ``"dataflash"`` or ``"ulog"``."""
    source: object
    """Iterable of ``(log_time_s, message)``; ``source.progress()`` is the fraction read."""
    decoder: object
    """Turns the source's messages into SI samples (``feed``); ``message_types`` is what it reads."""
    config: object
    """The :class:`~mavekf.config.MavekfConfig` to build the estimator from for this log."""
    log_start_utc: Optional[dt.datetime] = None
    """When the log was recorded, if it says (tlog stamps, DataFlash and ULog GPS time)."""


def open_log(path, config=None, dialect: str = "ardupilotmega", copy_input: bool = False,
             chunk_size: Optional[int] = None) -> LogInput:
    """Open a flight log for replay: its source, decoder and configuration.

    ``copy_input``: every packet of a tlog is yielded (undecoded ones as raw
    bytes) so that an output tlog can copy it; otherwise only the types the
    decoder reads are decoded and the rest is skipped. ``chunk_size``: bytes
    per read of a tlog (smaller makes a progress bar move smoothly).

    Raises :class:`LogError` (one line) for a folder, an empty file, an
    unknown dialect or a PX4 ULog without ``pyulog`` installed."""
    from mavekf.config import MavekfConfig

    cfg = config or MavekfConfig()
    path = Path(path)
    fmt = log_format(path)
    when = None
    if fmt == "dataflash":
        from mavekf.decode.dataflash_to_si import DataflashDecoder
        from mavekf.link.dataflash_source import DataflashSource

        decoder = DataflashDecoder(cfg.input)
        source = DataflashSource(path, decoder.message_types)
        when = source.start_utc()
    elif fmt == "ulog":
        from mavekf.decode.ulog_to_si import ULOG_FALLBACKS, ULOG_FIELDS, UlogDecoder
        from mavekf.link.ulog_source import UlogSource

        decoder = UlogDecoder(cfg.input)
        source = UlogSource(path, ULOG_FIELDS, ULOG_FALLBACKS)
        when = source.start_utc()
    else:
        from mavekf.decode.mavlink_to_si import MavlinkDecoder
        from mavekf.link.tlog_source import TlogSource, first_record_utc

        decoder = MavlinkDecoder(cfg.input, own_compid=cfg.output.compid)
        try:
            source = TlogSource(path, dialect=dialect, decode_types=decoder.message_types, yield_raw=copy_input,
                                chunk_size=chunk_size or (1 << 22))
        except ModuleNotFoundError:
            raise LogError(f"unknown MAVLink dialect {dialect!r} (pymavlink has no dialects.v20.{dialect})") from None
        when = first_record_utc(path)
    return LogInput(path, fmt, source, decoder, field_model_at(cfg, when), when)


def field_model_at(cfg, when: Optional[dt.datetime]):
    """``cfg`` with the magnetic field model evaluated at ``when`` (a copy), unless
    the configuration sets the year itself (the user's choice wins) or the
    date is unknown (the model's default: today)."""
    mag = getattr(getattr(cfg, "estimator", None), "magnetics", None)
    if mag is None or mag.wmm_decimal_year is not None or when is None:
        return cfg
    from mavekf.estimation.magnetics import decimal_year

    cfg = copy.deepcopy(cfg)
    cfg.estimator.magnetics.wmm_decimal_year = round(decimal_year(when), 3)
    return cfg


def run_log(pipeline, source, progress: Optional[Callable[[float], None]] = None) -> int:
    """Feed every ``(log_time_s, message)`` of ``source`` to ``pipeline``, then close it.

    Messages are read in batches and then processed: alternating pymavlink's
    decode and the estimator one message at a time thrashes the CPU caches
    (measured: ~27 -> ~21 µs per message on the 2-core VM); a source with a
    ``batches()`` method (the tlog reader) hands its own lists over.
    ``progress`` is called with ``source.progress()`` (0..1) about every 2048
    messages and at the end. Returns the number of messages fed."""
    process = pipeline.process
    batches = getattr(source, "batches", None)
    if batches is not None:
        it = batches()  # the tlog reader hands over lists of records itself
    else:
        records = iter(source)
        islice = itertools.islice
        it = iter(lambda: list(islice(records, _BATCH)), [])
    n = 0
    nxt = 0x800
    try:
        for batch in it:
            for lt, msg in batch:
                process(msg, lt)
            n += len(batch)
            if progress is not None and n >= nxt:
                nxt = n + 0x800
                progress(source.progress())
        if progress is not None:
            progress(1.0)
    finally:
        pipeline.close()
    return n
