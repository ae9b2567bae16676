"""Physical constants and angle conventions shared by the whole package.

One definition of each: the decoders, the estimators, the evaluation and the
benchmarks import them from here. The module imports nothing but ``math`` and
``numpy`` (no MAVLink, no I/O), so ``mavekf/estimation/`` may use it.
``sitl/`` keeps its own copies on purpose: the simulator shares no code with
the estimator it is used to judge.

Angle conventions: angles are radians inside the package. A heading, yaw or
course *difference* is wrapped to (−π, π] with :func:`wrap_pi`; an angle
measured against a prediction is shifted next to it with :func:`wrap_near`;
arrays (evaluation, benchmarks, CSV) use :func:`wrap_deg` and :func:`wrap_rad`.
"""

from __future__ import annotations

import math

import numpy as np

G0 = 9.80665
"""Standard gravity, m/s² (the value that defines the MAVLink milli-g)."""

TWO_PI = 2.0 * math.pi


def wrap_pi(a: float) -> float:
    """Angle ``a`` (rad) wrapped to (−π, π]; any size of ``a``.

    Cheap for the common case of an angle already in range (one comparison),
    which is why the estimator's hot paths call it rather than
    ``atan2(sin a, cos a)``."""
    if -math.pi < a <= math.pi:
        return a
    a = math.fmod(a + math.pi, TWO_PI)
    if a <= 0.0:
        a += TWO_PI
    return a - math.pi


def wrap_near(measured: float, predicted: float) -> float:
    """``measured`` (rad) shifted by 2πk to lie within ±π of ``predicted``,
    so that ``measured - predicted`` is the short way round."""
    return predicted + wrap_pi(measured - predicted)


def wrap_deg(x):
    """Angles in degrees wrapped to [−180, 180): a float for a number, an
    array for anything else (longitudes, error series)."""
    if isinstance(x, (int, float)):
        return (x + 180.0) % 360.0 - 180.0
    return (np.asarray(x, dtype=float) + 180.0) % 360.0 - 180.0


EARTH_RADIUS_M = 6371008.8
"""Mean Earth radius, m, for moving a position by a few metres (a GPS antenna's lever
arm, an estimate carried 11 ms forward): over metres the ellipsoid's radii change nothing."""


def offset_latlon(lat_deg: float, lon_deg: float, north_m: float, east_m: float) -> tuple:
    """``(lat, lon)`` degrees moved ``north_m``, ``east_m`` (metres: flat Earth), the
    longitude wrapped to [−180, 180)."""
    lat = lat_deg + math.degrees(north_m / EARTH_RADIUS_M)
    lon = lon_deg + math.degrees(east_m / (EARTH_RADIUS_M * max(math.cos(math.radians(lat_deg)), 1e-6)))
    return lat, wrap_deg(lon)


def wrap_rad(x):
    """Angles in radians wrapped to [−π, π): a float for a number, an array
    for anything else (the vectorised counterpart of :func:`wrap_pi`, whose
    interval is (−π, π])."""
    if isinstance(x, (int, float)):
        return (x + math.pi) % TWO_PI - math.pi
    return (np.asarray(x, dtype=float) + math.pi) % TWO_PI - math.pi
