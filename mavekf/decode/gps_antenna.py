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
   from the vehicle's origin; ``GPS_POS2_*`` / ``GPS2_POS_*`` for a fix from
   GPS2_RAW) less ``INS_POS1_X/Y/Z`` (the accelerometer of the IMU the
   decoder reads, from the same origin: ``INS_POS2_*`` for SCALED_IMU2,
   ``INS_POS3_*`` for SCALED_IMU3): what EKF3 uses (its GPS body offset
   minus the accelerometer's). PX4: ``EKF2_GPS_POS_X/Y/Z`` less
   ``EKF2_IMU_POS_X/Y/Z``. A parameter never reported counts as 0, as in the
   autopilot.
3. Otherwise the antenna is at the IMU (``antenna_m`` None: no lever arm).
"""

from __future__ import annotations

import math

_MAX_M = 5.0
"""ArduPilot's range for each offset (±5 m): a larger value is a wrong unit or a broken parameter."""


def _names(prefixes: tuple) -> dict:
    """``{parameter: (instance, axis)}`` for ``prefixes[k]`` naming instance k."""
    out = {}
    for k, group in enumerate(prefixes):
        for pre in group:
            for axis, a in enumerate("XYZ"):
                out[pre + a] = (k, axis)
    return out


_GPS = _names((("GPS_POS1_", "GPS1_POS_", "EKF2_GPS_POS_"), ("GPS_POS2_", "GPS2_POS_")))
"""The antenna of receiver 1 and 2 (ArduPilot before 4.6, from 4.6; PX4 has one)."""
_IMU = _names((("INS_POS1_", "EKF2_IMU_POS_"), ("INS_POS2_",), ("INS_POS3_",)))
"""The accelerometer of IMU 1, 2 and 3 (RAW_IMU / SCALED_IMU is IMU 1, SCALED_IMU2 IMU 2, SCALED_IMU3 IMU 3)."""
ARDUPILOT_PARAMS = tuple(n for n in (*_GPS, *_IMU) if not n.startswith("EKF2_"))
"""What the daemon asks an ArduPilot for (a firmware answers only to the names it has)."""
PX4_PARAMS = tuple(n for n in (*_GPS, *_IMU) if n.startswith("EKF2_"))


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
        self._gps = [[0.0, 0.0, 0.0], [0.0, 0.0, 0.0]]
        self._imu = [[0.0, 0.0, 0.0], [0.0, 0.0, 0.0], [0.0, 0.0, 0.0]]
        self._offset: dict = {}  # (receiver, imu) -> (the offset in force, the autopilot's) at its last fix: said once
        self.source = "config" if self.forced is not None else "default"

    @property
    def offset_m(self) -> tuple | None:
        """The first receiver's antenna from the first IMU, body axes, m (None: at the IMU)."""
        r = self._offset_of(0, 0)
        return r if any(r) else None

    def _autopilots(self, receiver: int, imu: int) -> tuple:
        return tuple(g - i for g, i in zip(self._gps[min(receiver, 1)], self._imu[min(imu, 2)]))

    def _offset_of(self, receiver: int, imu: int) -> tuple:
        return self.forced if self.forced is not None else self._autopilots(receiver, imu)

    def wanted_params(self, autopilot_type) -> tuple:
        names = PX4_PARAMS if autopilot_type == 12 else ARDUPILOT_PARAMS
        return tuple(n for n in names if n not in self.params)

    def param(self, name: str, value) -> None:
        where = _GPS.get(name)
        table = self._gps
        if where is None:
            where = _IMU.get(name)
            table = self._imu
        if where is None or not (isinstance(value, (int, float)) and math.isfinite(value)):
            return
        if self.params.get(name) == value:
            return
        self.params[name] = value
        if abs(value) > _MAX_M:
            self.events.append(("gps_antenna", f"{name}={value:g} m is outside the autopilot's ±{_MAX_M:g} m: ignored"))
            return
        k, axis = where
        table[k][axis] = float(value)

    def fix_offset(self, receiver: int = 0, imu: int = 0) -> tuple | None:
        """The antenna of ``receiver`` (0, 1) from the accelerometer of ``imu``
        (0-2), for a fix being decoded now (None: at the IMU); a change since
        its last fix is said here, once (the autopilot reports the axes one by one)."""
        ap = self._autopilots(receiver, imu)
        r = self.forced if self.forced is not None else ap
        key = (receiver, imu)
        old = self._offset.get(key)
        if old != (r, ap):  # (the autopilot's too: with the config's in force, a later report still disagrees)
            self._offset[key] = (r, ap)
            said = _families(self.params, receiver, imu)
            if self.forced is not None:
                if said and max(abs(a - b) for a, b in zip(ap, r)) > 0.005:
                    self.events.append(("gps_antenna", f"the autopilot's GPS antenna is {_fmt(ap)} m from the IMU "
                                        f"({said}), input.gps_antenna_m = {_fmt(r)} m: the config's is used"))
            elif any(r) or (old is not None and any(old[0])):
                self.source = "autopilot"
                self.events.append(("gps_antenna", f"GPS antenna {_fmt(r)} m from the IMU (forward, right, down; "
                                    f"{said}): its lever arm is fused" if any(r) else f"GPS antenna at the IMU ({said})"))
        return r if any(r) else None


def _families(params: dict, receiver: int, imu: int) -> str:
    """Which parameters said it, e.g. ``GPS1_POS_X/Y/Z less INS_POS1_X/Y/Z``."""
    gps = sorted({n[:-1] + "X/Y/Z" for n in params if _GPS.get(n, (-1,))[0] == receiver})
    acc = sorted({n[:-1] + "X/Y/Z" for n, v in params.items() if _IMU.get(n, (-1,))[0] == imu and v})
    return " ".join(gps) + (" less " + " ".join(acc) if acc else "")


def _fmt(r) -> str:
    return ", ".join(f"{v:+.2f}" for v in r)
