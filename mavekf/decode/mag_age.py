"""How old a magnetometer reading is when the autopilot reports it.

The estimators fuse a reading against their state of its own instant
(``ImuSample.mag_age_s`` before the sample's time): fused at arrival, a
reading ``a`` s old puts the heading ``a·ψ'`` behind in a turn, 2° for 55 ms
at 36°/s (a 60° bank at 27 m/s), and the heading stage takes that as an
error of the state.

* **ArduPilot** (RAW_IMU, SCALED_IMU/2/3, DataFlash MAG): the compass
  drivers accumulate the sensor's samples and the vehicle reads their mean
  at 10 Hz (``update_compass`` in the Plane, Copter and Rover schedulers;
  ``AP_Compass_Backend`` drains the accumulated samples): a reading is the
  mean over the interval since the previous one, half an interval old when
  it is read, and the IMU messages carry the newest. On an ArduPlane SITL
  flight the field changes every 100 ms and its heading is that of the true
  attitude 55 ms before the RAW_IMU that carries it first (0.19° RMS there,
  1.65° against the attitude of the message's own time; tools/sensor_timing.py
  prints the scan); ArduPilot's own EKF2/EKF3 assume 60 ms (``magDelay_ms``).
  So the age is half the interval between new readings, tracked as they
  come, plus, where the reading has its own time stamp (DataFlash MAG), the
  time from that stamp to the IMU sample that carries it.
* **PX4** (HIGHRES_IMU, ULog ``vehicle_magnetometer``): each sample is
  published as it is read; the age is the time from its stamp (ULog) or 0.
* **Anything else**: 0.

``[input] mag_delay_s`` >= 0 replaces the rule for every source.
"""

from __future__ import annotations

import math

MAX_SETTING_S = 0.1
"""``[input] mag_delay_s`` at most this: the estimators fuse a reading at its
own instant up to 0.1 s back (mavekf/estimation/frontend.py ``MAX_MAG_AGE_S``)."""

MAX_INTERVAL_S = 0.5
"""A longer interval between new readings is a gap (or a field too steady to
change by a count), not the sensor's rate: not tracked."""


def checked_setting(setting_s: float) -> float:
    """``[input] mag_delay_s`` as given, or a ConfigError (a decoder checks it
    when it is made, not at the first reading)."""
    if not (math.isfinite(setting_s) and setting_s <= MAX_SETTING_S):
        from mavekf.config import ConfigError

        raise ConfigError(f"input.mag_delay_s: must be <= {MAX_SETTING_S:g} s (< 0 = the autopilot's), got {setting_s!r}")
    return setting_s


class MagAge:
    """The age of the readings of one magnetometer stream."""

    __slots__ = ("setting", "interval", "t_new")

    def __init__(self, setting_s: float = -1.0):
        self.setting = checked_setting(setting_s)
        """>= 0: this age for every reading; negative: the rule above."""
        self.interval = 0.0
        """The interval between new readings, low-passed (0 before two), s."""
        self.t_new: float | None = None

    def averaged(self, t: float, stamp_age_s: float = 0.0) -> float:
        """A new reading at ``t`` of a compass that reports the mean since its
        previous reading (ArduPilot); ``stamp_age_s``: how long before ``t``
        it was read, where it says (DataFlash MAG's TimeUS)."""
        tn, self.t_new = self.t_new, t
        if tn is not None and 0.0 < t - tn < MAX_INTERVAL_S:
            iv = self.interval
            self.interval = t - tn if iv == 0.0 else iv + 0.05 * (t - tn - iv)
        if self.setting >= 0.0:
            return self.setting
        return 0.5 * self.interval + (stamp_age_s if stamp_age_s > 0.0 else 0.0)

    def sampled(self, stamp_age_s: float = 0.0) -> float:
        """A reading published as it was read (PX4), ``stamp_age_s`` before
        the IMU sample that carries it."""
        if self.setting >= 0.0:
            return self.setting
        return stamp_age_s if stamp_age_s > 0.0 else 0.0
