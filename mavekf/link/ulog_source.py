"""PX4 ULog files (``.ulg``), read with pyulog.

A ULog holds uORB topics (``sensor_combined``, ``vehicle_air_data``, ...),
each a table of samples stamped with the autopilot's clock in µs
(``timestamp``), plus the parameters at start-up and their later changes.
pyulog parses the file into one numpy table per topic and instance;
:class:`UlogSource` merges the tables the decoder asks for into one stream in
time order and yields ``(log_time_s, UlogRecord)`` like the other sources,
``log_time_s`` being the sample's ``timestamp`` in seconds. Parameters come
first (``topic == "parameter"``, ``fields = {"name", "value"}``), changes
at their time. The values stay in the log's own units; the conversion to SI
happens in :mod:`mavekf.decode.ulog_to_si`.

pyulog is in the ``replay`` extra (``pip install 'mavekf[replay]'``).
"""

from __future__ import annotations

import datetime as dt
from pathlib import Path
from typing import Iterator, NamedTuple, Optional

from mavekf.link.log_files import LogError, LogFile

ULOG_INSTALL_HINT = "reading a PX4 ULog needs pyulog: pip install 'mavekf[replay]'"


class UlogRecord(NamedTuple):
    """One sample of one topic instance."""

    topic: str
    instance: int
    timestamp_us: int
    fields: dict

    def get_type(self) -> str:
        return self.topic


class UlogSource:
    """Iterate ``(log_time_s, UlogRecord)`` over the ``topics`` of a ULog.

    ``topics``: ``{topic: field names wanted}`` (names the file lacks are left
    out of ``fields``); ``fallbacks``: ``{topic: preferred}``, read ``topic``
    only when the file has no ``preferred`` (``sensor_gps`` when there is no
    ``vehicle_gps_position``). The file is parsed when the source is made: a
    file pyulog cannot read raises :class:`LogError`."""

    def __init__(self, path: str | Path, topics: dict, fallbacks: Optional[dict] = None):
        try:
            from pyulog import ULog
        except ImportError:
            raise LogError(f"{path}: {ULOG_INSTALL_HINT}") from None
        self.path = Path(path)
        with LogFile(self.path) as f:
            try:
                self.ulog = ULog(f.stream, list(topics), True)
            except Exception as exc:  # pyulog raises its own and plain exceptions for a bad file
                raise LogError(f"{self.path}: not a readable ULog ({type(exc).__name__}: {exc})") from None
        present = {d.name for d in self.ulog.data_list}
        skip = {t for t, pref in (fallbacks or {}).items() if pref in present}
        self._tables = [d for d in self.ulog.data_list if d.name in topics and d.name not in skip]
        self._fields = {d.name: topics[d.name] for d in self._tables}
        self.counts: dict = {}
        self._n = sum(len(d.data["timestamp"]) for d in self._tables)
        self._done = 0
        self.first_time_s = self.ulog.start_timestamp * 1e-6
        self.last_time_s = self.ulog.last_timestamp * 1e-6
        self.parameters = dict(self.ulog.initial_parameters)
        self.notes = self._describe()

    def _describe(self) -> str:
        parts = []
        drops = self.ulog.dropouts
        if drops:
            parts.append(f"{len(drops)} dropouts ({sum(d.duration for d in drops)} ms of data lost by the logger)")
        if getattr(self.ulog, "file_corruption", False):
            parts.append("the file is corrupt in places (pyulog read past it)")
        return "; ".join(parts)

    def start_utc(self) -> Optional[dt.datetime]:
        """When the log was recorded, from the GPS's UTC time (``time_utc_usec``), if any."""
        for d in self.ulog.data_list:
            if d.name in ("vehicle_gps_position", "sensor_gps") and "time_utc_usec" in d.data:
                v = d.data["time_utc_usec"]
                v = v[v > 0]
                if v.size:
                    when = dt.datetime.fromtimestamp(int(v[0]) * 1e-6, tz=dt.timezone.utc)
                    return when if 2000 <= when.year <= 2100 else None
        return None

    def progress(self) -> float:
        return self._done / self._n if self._n else 1.0

    def type_counts(self) -> dict:
        return dict(sorted(self.counts.items()))

    def __iter__(self) -> Iterator[tuple[float, UlogRecord]]:
        import numpy as np

        counts = self.counts
        t0 = self.ulog.start_timestamp
        for name, value in sorted(self.parameters.items()):
            counts["parameter"] = counts.get("parameter", 0) + 1
            yield t0 * 1e-6, UlogRecord("parameter", 0, t0, {"name": name, "value": value})
        rows = []  # per table: (topic, instance, field names, column lists)
        stamps, owners = [], []
        for i, d in enumerate(self._tables):
            names = tuple(f for f in self._fields[d.name] if f in d.data)
            rows.append((d.name, d.multi_id, names, [d.data[f].tolist() for f in names]))
            stamps.append(d.data["timestamp"])
            owners.append(np.full(len(d.data["timestamp"]), i, dtype=np.int32))
        changes = sorted(self.ulog.changed_parameters)
        if not stamps:
            return
        ts = np.concatenate(stamps)
        own = np.concatenate(owners)
        idx = np.concatenate([np.arange(len(s)) for s in stamps])
        order = np.argsort(ts, kind="stable")
        ci = 0
        for k in order.tolist():
            t_us = int(ts[k])
            while ci < len(changes) and changes[ci][0] <= t_us:
                ct, cname, cvalue = changes[ci]
                ci += 1
                counts["parameter"] = counts.get("parameter", 0) + 1
                yield ct * 1e-6, UlogRecord("parameter", 0, ct, {"name": cname, "value": cvalue})
            topic, inst, names, cols = rows[own[k]]
            j = idx[k]
            counts[topic] = counts.get(topic, 0) + 1
            self._done += 1
            yield t_us * 1e-6, UlogRecord(topic, inst, t_us, {n: c[j] for n, c in zip(names, cols)})
