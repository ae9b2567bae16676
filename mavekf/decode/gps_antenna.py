"""Where the GPS antenna is: the lever arm from the IMU to it.

A receiver measures its antenna, not the IMU. With the antenna at ``r``
(body axes x forward, y right, z down, m, from the IMU) a fix is the
position ``p + R r`` and the velocity ``v + R (ω × r)`` of the IMU's ``p``,
``v`` (``R`` body → NED, ``ω`` the body rate). On a small wing the antenna
sits 0.1-0.5 m from the autopilot (on the wing, clear of the motor and the
electronics): 0.5 m off the roll axis, a 2 rad/s roll entry moves it at
1 m/s the IMU does not, and a filter fusing the fix as the IMU's reads it
as acceleration, and so as tilt. ArduPilot's EKF3 and PX4's EKF2 both model
it from their parameters; so does the full-state filter here
(:func:`~mavekf.estimation.ins.model.h_gps_antenna`). This module is the one
place that knows where the autopilot says it is; the decoders put the
result on every :class:`~mavekf.samples.GpsFix` (``antenna_m``).

Sources (a later one replaces an earlier one; each change is said once as
a ``("gps_antenna", text)`` event):

1. ``[input] gps_antenna_m = [x, y, z]``: this value (the autopilot's is
   still read, and a disagreement said).
2. ArduPilot: ``GPS_POS1_X/Y/Z`` (``GPS1_POS_X/Y/Z`` from 4.6, the antenna
   from the vehicle's origin) less ``INS_POS1_X/Y/Z`` (the first IMU's
   accelerometer from the same origin): what EKF3 uses (its GPS body offset
   minus the accelerometer's). PX4: ``EKF2_GPS_POS_X/Y/Z`` less
   ``EKF2_IMU_POS_X/Y/Z``. A parameter never reported counts as 0, as in the
   autopilot.
3. Otherwise the antenna is at the IMU (``antenna_m`` None: no lever arm).
"""

from __future__ import annotations

import math

_MAX_M = 5.0
"""ArduPilot's range for each offset (±5 m): a larger value is a wrong unit or a broken parameter."""

_GPS = {"GPS_POS1_X": 0, "GPS_POS1_Y": 1, "GPS_POS1_Z": 2,
        "GPS1_POS_X": 0, "GPS1_POS_Y": 1, "GPS1_POS_Z": 2,
        "EKF2_GPS_POS_X": 0, "EKF2_GPS_POS_Y": 1, "EKF2_GPS_POS_Z": 2}
_IMU = {"INS_POS1_X": 0, "INS_POS1_Y": 1, "INS_POS1_Z": 2,
        "EKF2_IMU_POS_X": 0, "EKF2_IMU_POS_Y": 1, "EKF2_IMU_POS_Z": 2}
ARDUPILOT_PARAMS = ("GPS_POS1_X", "GPS_POS1_Y", "GPS_POS1_Z", "GPS1_POS_X", "GPS1_POS_Y", "GPS1_POS_Z",
                    "INS_POS1_X", "INS_POS1_Y", "INS_POS1_Z")
"""What the daemon asks an ArduPilot for (a firmware answers only to the names it has)."""
PX4_PARAMS = ("EKF2_GPS_POS_X", "EKF2_GPS_POS_Y", "EKF2_GPS_POS_Z", "EKF2_IMU_POS_X", "EKF2_IMU_POS_Y", "EKF2_IMU_POS_Z")


def checked_setting(value) -> tuple | None:
    """``[input] gps_antenna_m`` as a 3-tuple of metres (None when empty: the
    autopilot's), or a ConfigError."""
    from mavekf.config import ConfigError

    if value is None or len(value) == 0:
        return None
    if len(value) != 3 or not all(isinstance(v, (int, float)) and math.isfinite(v) and abs(v) <= _MAX_M
                                   for v in value):
        raise ConfigError(f"input.gps_antenna_m: three numbers in metres within ±{_MAX_M:g} "
                          f"(body x forward, y right, z down, from the IMU), or [] for the autopilot's; got {value!r}")
    return (float(value[0]), float(value[1]), float(value[2]))


class GpsAntenna:
    """The GPS antenna's position from the IMU, of one autopilot (shared by every
    decoder through :class:`~mavekf.decode.autopilot_params.AutopilotParams`)."""

    def __init__(self, config, events: list):
        self.events = events
        self.forced = checked_setting(config.gps_antenna_m)
        self.params: dict = {}
        self._gps = [0.0, 0.0, 0.0]
        self._imu = [0.0, 0.0, 0.0]
        self.offset_m: tuple | None = self.forced if self.forced and any(self.forced) else None
        """The antenna from the IMU, body axes, m; None = at the IMU: what the decoders put on every fix."""
        self.source = "config" if self.forced is not None else "default"
        self._changed = ""  # the last parameter that moved it since the last fix

    def wanted_params(self, autopilot_type) -> tuple:
        names = PX4_PARAMS if autopilot_type == 12 else ARDUPILOT_PARAMS
        return tuple(n for n in names if n not in self.params)

    def param(self, name: str, value) -> None:
        which = self._gps if name in _GPS else self._imu if name in _IMU else None
        if which is None or not (isinstance(value, (int, float)) and math.isfinite(value)):
            return
        if self.params.get(name) == value:
            return
        self.params[name] = value
        if abs(value) > _MAX_M:
            self.events.append(("gps_antenna", f"{name}={value:g} m is outside the autopilot's ±{_MAX_M:g} m: ignored"))
            return
        axis = (_GPS if which is self._gps else _IMU)[name]
        if which[axis] != value:
            which[axis] = float(value)
            self._changed = name  # said at the next fix: the three axes come one by one

    def fix_offset(self) -> tuple | None:
        """The antenna's offset for a fix being decoded now (what :attr:`offset_m`
        says; a change since the last fix is said here, once)."""
        name = self._changed
        if name:
            self._changed = ""
            r = tuple(g - i for g, i in zip(self._gps, self._imu))
            said = _families(self.params)
            if self.forced is not None:
                if max(abs(a - b) for a, b in zip(r, self.forced)) > 0.005:
                    self.events.append(("gps_antenna", f"the autopilot's GPS antenna is {_fmt(r)} m from the IMU "
                                        f"({said}), input.gps_antenna_m = {_fmt(self.forced)} m: the config's is used"))
            else:
                self.offset_m = r if any(r) else None
                self.source = "autopilot"
                self.events.append(("gps_antenna", f"GPS antenna {_fmt(r)} m from the IMU (forward, right, down; "
                                    f"{said}): its lever arm is fused" if any(r) else
                                    f"GPS antenna at the IMU ({said})"))
        return self.offset_m


def _families(params: dict) -> str:
    """Which parameters said it, e.g. ``GPS1_POS_X/Y/Z less INS_POS1_X/Y/Z``."""
    gps = sorted({n[:-1] + "X/Y/Z" for n, v in params.items() if n in _GPS})
    imu = sorted({n[:-1] + "X/Y/Z" for n, v in params.items() if n in _IMU and v})
    return " ".join(gps) + (" less " + " ".join(imu) if imu else "")


def _fmt(r) -> str:
    return ", ".join(f"{v:+.2f}" for v in r)
