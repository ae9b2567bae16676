"""Typed estimator events: what changed, how much it matters, and the line
for STATUSTEXT and logs.

Consumers decide on ``severity`` and ``kind``, never on the words of
``text`` (which may be reworded freely). The severity numbers are the
RFC 5424 (syslog) levels, which MAVLink's ``MAV_SEVERITY`` also uses, so the
publisher passes them through without a table.
"""

from __future__ import annotations

from enum import IntEnum
from typing import NamedTuple


class Severity(IntEnum):
    EMERGENCY = 0
    ALERT = 1
    CRITICAL = 2
    ERROR = 3
    WARNING = 4
    """Something the operator should know: a stage reset, GPS lost, a sensor dropped."""
    NOTICE = 5
    """A normal but significant change: aligned, a sensor source chosen, origin set."""
    INFO = 6
    DEBUG = 7


class EstimatorEvent(NamedTuple):
    kind: str
    """Stable identifier: ``aligned``, ``stage_reset``, ``estimator_reset``,
    ``gps_lost``, ``gps_fused``, ``source`` (a sensor or heading source
    chosen or dropped), ``imu_rate``, ``rough_rates`` (the IMU's rates too
    rough for their sample rate: the INS widened its gyro noise), ``origin``,
    ``field`` (magnetic field model), ``vehicle``, ``info``."""
    severity: Severity
    text: str
    """The line for STATUSTEXT and logs."""
    stage: str = ""
    """``attitude``, ``heading``, ``navigation``, ``altitude``, ``all`` or
    ``""`` (not about one stage)."""


def notice(kind: str, text: str, stage: str = "") -> EstimatorEvent:
    return EstimatorEvent(kind, Severity.NOTICE, text, stage)


def warning(kind: str, text: str, stage: str = "") -> EstimatorEvent:
    return EstimatorEvent(kind, Severity.WARNING, text, stage)
