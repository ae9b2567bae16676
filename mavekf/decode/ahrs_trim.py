"""The autopilot's AHRS trim: the IMU board's axes → the vehicle's body axes.

An ArduPilot reports its attitude (ATTITUDE, AHRS2, DataFlash ATT) for the
*vehicle's* body, not for the board its IMU sits on. The two differ by the
trim ``AHRS_TRIM_X`` (roll) and ``AHRS_TRIM_Y`` (pitch), in radians (±10°;
``AHRS_TRIM_Z`` is read since ArduPilot 4.x passes it too and is 0 in
practice). The accelerometer calibration's "level" step, or "calibrate
level" alone, sets them from the board's tilt while the vehicle sits level,
so most real aircraft carry a few tenths of a degree to a degree or two.
The IMU and compass data the autopilot sends and logs (RAW_IMU,
SCALED_IMU/2/3, HIGHRES_IMU where it sends it, DataFlash IMU and MAG) are
in the board's axes (after
``AHRS_ORIENTATION`` and the calibrations, before the trim).

AP_AHRS builds ``R_trim`` = ``from_euler(trim_x, trim_y, trim_z)`` (Z-Y-X,
the usual body-to-earth DCM of those angles) and reports
``R_vehicle→NED = R_board→NED · R_trimᵀ``. A vector measured in board axes
is therefore ``v_vehicle = R_trim · v_board`` in the vehicle's. The decoders
turn every ArduPilot IMU sample (gyro, accelerometer, magnetometer) this way,
so the estimators work in the vehicle's axes, the frame their flight models
(airspeed along body x, sideslip about body z) mean, and the attitude we
publish is in the frame the autopilot's own is. A positive trim X makes the
reported roll smaller than the board's: with the vehicle level and the board
rolled right by ``trim_x``, both read 0.

Measured on the shared DataFlash log of a real ArduCopter (AHRS_TRIM_X
0.0205 rad = 1.18°): on the ground, both estimators' roll was 1.21° above
the autopilot's reported roll in the board's axes, 0.04° in the vehicle's
(docs/estimator.md §14.1 has the other logs).

PX4 applies its board offsets (``SENS_BOARD_X_OFF``…) to the sensor data
before HIGHRES_IMU and ``sensor_combined``: nothing to do for it.

Sources: the autopilot's parameters (PARAM_VALUE on a link or in a tlog,
DataFlash PARM; a change mid-stream applies from then on, said once);
``[input] ahrs_trim = "off"`` keeps the board's axes (and so reports the
board's attitude).
"""

from __future__ import annotations

import math

from mavekf.samples import ImuSample

ARDUPILOT_PARAMS = ("AHRS_TRIM_X", "AHRS_TRIM_Y", "AHRS_TRIM_Z")
"""What the daemon asks an ArduPilot for."""
_AXIS = {"AHRS_TRIM_X": 0, "AHRS_TRIM_Y": 1, "AHRS_TRIM_Z": 2}
_MAX_RAD = math.radians(10.0) + 1e-6
"""ArduPilot's range for each trim (AP_AHRS): a larger value is a wrong unit or a broken parameter."""
CHOICES = ("autopilot", "off")


def trim_matrix(roll: float, pitch: float, yaw: float) -> tuple:
    """``R_trim`` row by row (9 floats): Z-Y-X Euler angles, rad, body to earth."""
    cr, sr = math.cos(roll), math.sin(roll)
    cp, sp = math.cos(pitch), math.sin(pitch)
    cy, sy = math.cos(yaw), math.sin(yaw)
    return (cp * cy, sr * sp * cy - cr * sy, cr * sp * cy + sr * sy,
            cp * sy, sr * sp * sy + cr * cy, cr * sp * sy - sr * cy,
            -sp, sr * cp, cr * cp)


class AhrsTrim:
    """The trim of one autopilot (:class:`~mavekf.decode.autopilot_params.AutopilotParams`).

    ``active`` is False while the trim is zero (or ``input.ahrs_trim = "off"``):
    the decoders then pass the samples on untouched. ``rotate(x, y, z)`` turns
    a board-axes vector into vehicle axes."""

    def __init__(self, config, events: list):
        choice = config.ahrs_trim
        if choice not in CHOICES:
            from mavekf.config import ConfigError

            raise ConfigError(f"input.ahrs_trim: {choice!r} is not one of {', '.join(CHOICES)}")
        self.enabled = choice == "autopilot"
        self.events = events
        self.angles_rad = [0.0, 0.0, 0.0]
        self.params: dict = {}
        self.active = False
        self._m = trim_matrix(0.0, 0.0, 0.0)

    def wanted_params(self, autopilot_type) -> tuple:
        if not self.enabled or autopilot_type == 12:  # PX4 rotates its own data
            return ()
        return tuple(n for n in ARDUPILOT_PARAMS if n not in self.params)

    def param(self, name: str, value) -> None:
        axis = _AXIS.get(name)
        if axis is None or not (isinstance(value, (int, float)) and math.isfinite(value)):
            return
        if self.params.get(name) == value:
            return
        self.params[name] = value
        if not -_MAX_RAD <= value <= _MAX_RAD:
            self.events.append(("trim", f"{name}={value:g} rad is outside ArduPilot's ±10°: ignored"))
            return
        if not self.enabled:
            if value:
                self.events.append(("trim", f"{name}={math.degrees(value):.2f}° not applied (input.ahrs_trim = \"off\"): "
                                    "the attitude is the IMU board's, not the vehicle's the autopilot reports"))
            return
        if value == self.angles_rad[axis]:
            return
        self.angles_rad[axis] = float(value)
        r, p, y = self.angles_rad
        self._m = trim_matrix(r, p, y)
        self.active = bool(r or p or y)
        self.events.append(("trim", f"IMU turned into the vehicle's axes by the autopilot's AHRS trim: roll {math.degrees(r):.2f}°, "
                            f"pitch {math.degrees(p):.2f}°, yaw {math.degrees(y):.2f}° ({name})"))

    def rotate(self, x: float, y: float, z: float) -> tuple:
        m = self._m
        return (m[0] * x + m[1] * y + m[2] * z,
                m[3] * x + m[4] * y + m[5] * z,
                m[6] * x + m[7] * y + m[8] * z)

    def sample(self, s: ImuSample) -> ImuSample:
        """``s`` with its gyro, accelerometer and magnetometer in vehicle axes."""
        p, q, r = self.rotate(s.p_rps, s.q_rps, s.r_rps)
        ax, ay, az = self.rotate(s.ax_mps2, s.ay_mps2, s.az_mps2)
        mag = s.mag_gauss
        if mag is not None:
            mag = self.rotate(*mag)
        return s._replace(p_rps=p, q_rps=q, r_rps=r, ax_mps2=ax, ay_mps2=ay, az_mps2=az, mag_gauss=mag)
