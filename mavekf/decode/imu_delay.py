"""How far behind its time stamp an autopilot's IMU data is: its own low-pass.

ArduPilot sends (RAW_IMU, SCALED_IMU/2/3) and logs (DataFlash IMU) the gyro
and accelerometer *after* its INS filters (``AP_InertialSensor::get_gyro``):
a second-order Butterworth low-pass at ``INS_GYRO_FILTER`` /
``INS_ACCEL_FILTER`` Hz (20 by default on Plane and Copter; Rover's 4 / 10 Hz
are not assumed: its parameter says them), run at the sensor's kHz rate.
Below its cut-off such a filter is a delay of ``√2 / (2π f_c)`` (its group
delay at 0 Hz: 11.3 ms at 20 Hz), so a sample stamped ``t`` describes the
motion of ``t − that``. On the shared ArduPlane SITL flight the RAW_IMU
rates match SIMSTATE's true rates of 10 ms earlier (tools/sensor_timing.py),
and both estimators' roll and pitch lagged the truth by 10-12 ms on their
rates until the samples were stamped so (docs/estimator.md §14.1).

The decoders stamp each IMU sample at its time of validity, ``t −
delay_s``, so that the IMU, the GPS (``GpsFix.delay_s``) and the
magnetometer (``ImuSample.mag_age_s``, counted from the sample's time) meet
on one clock; the estimates are stamped with it too. PX4 publishes the
integrated raw samples (HIGHRES_IMU, ULog ``sensor_combined``): 0.

Sources: ``[input] imu_filter_delay_s`` >= 0; else ArduPilot's
``INS_GYRO_FILTER`` (PARAM_VALUE, DataFlash PARM; 0 = no filter); else its
20 Hz default (``ARDUPILOT_DEFAULT_FILTER_HZ``).
"""

from __future__ import annotations

import math

ARDUPILOT_DEFAULT_FILTER_HZ = 20.0
"""INS_GYRO_FILTER's default on ArduPlane and ArduCopter (AP_InertialSensor)."""
ARDUPILOT_PARAMS = ("INS_GYRO_FILTER",)
_MAX_S = 0.2
"""A longer delay is a filter below 1.1 Hz: no autopilot flies on that (a wrong unit)."""


def butterworth2_delay_s(cutoff_hz: float) -> float:
    """The group delay at 0 Hz of a second-order Butterworth low-pass, s (0 for no filter)."""
    return math.sqrt(2.0) / (2.0 * math.pi * cutoff_hz) if cutoff_hz > 0.0 else 0.0


class ImuFilterDelay:
    """The IMU delay of one autopilot (:class:`~mavekf.decode.autopilot_params.AutopilotParams`)."""

    def __init__(self, config, events: list):
        from mavekf.config import ConfigError

        forced = config.imu_filter_delay_s
        if not (math.isfinite(forced) and forced <= _MAX_S):
            raise ConfigError(f"input.imu_filter_delay_s: must be <= {_MAX_S:g} s (< 0 = the autopilot's), got {forced!r}")
        self.events = events
        self.forced = forced >= 0.0
        self.ardupilot_s: float = forced if self.forced else butterworth2_delay_s(ARDUPILOT_DEFAULT_FILTER_HZ)
        """The delay of an ArduPilot's IMU messages, s (what the decoders subtract)."""
        self.other_s: float = forced if self.forced else 0.0
        """The delay of any other autopilot's, s."""
        self.params: dict = {}

    def stamp(self, t: float, mag_age_s: float, ardupilot: bool) -> tuple:
        """``(time of validity, the field's age counted from it, the delay
        taken off)`` of an IMU sample whose message is stamped ``t``."""
        d = self.ardupilot_s if ardupilot else self.other_s
        if not d:
            return t, mag_age_s, 0.0
        return t - d, (mag_age_s - d if mag_age_s > d else 0.0), d

    def wanted_params(self, autopilot_type) -> tuple:
        return () if autopilot_type == 12 else tuple(n for n in ARDUPILOT_PARAMS if n not in self.params)

    def param(self, name: str, value) -> None:
        if name != "INS_GYRO_FILTER" or not (isinstance(value, (int, float)) and math.isfinite(value)):
            return
        if self.params.get(name) == value:
            return
        self.params[name] = value
        s = butterworth2_delay_s(float(value))
        if value < 0.0 or not s <= _MAX_S:
            self.events.append(("imu_delay", f"INS_GYRO_FILTER={value:g} Hz is no filter an autopilot flies on: ignored"))
            return
        if self.forced:
            if abs(s - self.ardupilot_s) > 0.001:
                self.events.append(("imu_delay", f"IMU filter delay {1e3 * s:.1f} ms from INS_GYRO_FILTER={value:g} "
                                    f"disagrees with input.imu_filter_delay_s = {1e3 * self.ardupilot_s:.1f} ms: the config's is used"))
            return
        if s != self.ardupilot_s:
            self.events.append(("imu_delay", f"IMU samples stamped {1e3 * s:.1f} ms before their messages "
                                f"(INS_GYRO_FILTER={value:g} Hz; was {1e3 * self.ardupilot_s:.1f} ms)"))
            self.ardupilot_s = s
