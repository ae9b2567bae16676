"""Our MAVLink parameters: a read-only view of the daemon's configuration.

QGroundControl and MAVProxy ask every component they see for its parameters
(PARAM_REQUEST_LIST), and one that never answers keeps them waiting. We answer
with a few values a user may want to see on the ground: which estimator runs,
the rates we publish at, the stream rates we ask the autopilot for, and key
tunings. They are **read-only**: the TOML file is our configuration (a
PARAM_SET is answered with the unchanged value, which is how the parameter
protocol says "not accepted", plus a STATUSTEXT saying so).

All values are MAV_PARAM_TYPE_REAL32 (exact for the small integers among
them, so no integer encoding question arises). Values are read when asked, so
a live one (the airspeed ratio in use) is current. The table is
:data:`PARAMETERS`; README.md lists it.
"""

from __future__ import annotations

import logging
import math
from typing import Callable, NamedTuple

log = logging.getLogger("mavekf.publish")

MAV_PARAM_TYPE_REAL32 = 9
PROFILE_CODES = {"none": 0, "light": 1, "full": 2}
ESTIMATOR_CODES = {"CascadedEKF": 0, "VGO": 1}


class Parameter(NamedTuple):
    name: str
    """At most 16 characters (PARAM_VALUE.param_id)."""
    value: Callable
    """``value(daemon) -> float``."""
    doc: str


def _estimator_code(d) -> float:
    name = type(d.estimator).__name__
    if name in ESTIMATOR_CODES:
        return float(ESTIMATOR_CODES[name])
    return 2.0 if "ins" in name.lower() else -1.0


def _ratio(d) -> float:
    cal = getattr(d.decoder, "airspeed_cal", None)
    try:
        return float(cal.ratio(0)) if cal is not None else math.nan
    except Exception:
        return math.nan


def _antenna(axis: int):
    """The GPS antenna's offset from the IMU in use, m, body axis ``axis`` (0 at the IMU)."""
    def value(d):
        ap = getattr(d.decoder, "autopilot_params", None)
        r = ap.antenna.offset_m if ap is not None else None
        return float(r[axis]) if r is not None else 0.0
    return value


def _master_rate(field: str, full_field: str):
    """The rate of one message on the autopilot's link: its profile's, at most the [output] one."""
    def value(d):
        full = getattr(d.cfg.output, full_field)
        r = getattr(d.master_out.profile, field)
        return float(full if r is None else min(r, full))
    return value


PARAMETERS = (
    Parameter("MEKF_ESTIMATOR", _estimator_code, "estimator running: 0 cascaded EKF, 1 VGO, 2 INS ([estimator], --estimator)"),
    Parameter("MEKF_STAGES", lambda d: 2.0 if d.cfg.estimator.mode == "two_stage" else 3.0,
              "3 = three stages (magnetometer heading), 2 = two stages (heading from GPS course) ([estimator] mode)"),
    Parameter("MEKF_ATT_HZ", lambda d: d.cfg.output.attitude_rate_hz, "ATTITUDE rate of the full profile, Hz ([output] attitude_rate_hz)"),
    Parameter("MEKF_WIND_HZ", lambda d: d.cfg.output.wind_rate_hz, "WIND / WIND_COV rate of the full profile, Hz"),
    Parameter("MEKF_POS_HZ", lambda d: d.cfg.output.position_rate_hz, "GLOBAL_POSITION_INT rate of the full profile, Hz"),
    Parameter("MEKF_STAT_HZ", lambda d: d.cfg.output.status_rate_hz, "ESTIMATOR_STATUS rate of the full profile, Hz"),
    Parameter("MEKF_AP_PROFILE", lambda d: float(PROFILE_CODES[d.master_out.profile_name]),
              "profile on the autopilot's link: 0 none, 1 light, 2 full ([output] master_profile)"),
    Parameter("MEKF_AP_ATT_HZ", _master_rate("attitude_rate_hz", "attitude_rate_hz"), "ATTITUDE rate on the autopilot's link, Hz"),
    Parameter("MEKF_AP_WIND_HZ", _master_rate("wind_cov_rate_hz", "wind_rate_hz"), "WIND_COV rate on the autopilot's link, Hz"),
    Parameter("MEKF_OUT_PROFILE", lambda d: float(PROFILE_CODES[d.cfg.output.out_profile]),
              "default profile of each --out: 0 none, 1 light, 2 full ([output] out_profile)"),
    Parameter("MEKF_IMU_HZ", lambda d: d.cfg.link.imu_rate_hz, "IMU stream rate asked of the autopilot, Hz ([link] imu_rate_hz)"),
    Parameter("MEKF_BARO_HZ", lambda d: d.cfg.link.pressure_rate_hz, "SCALED_PRESSURE rate asked of the autopilot, Hz"),
    Parameter("MEKF_GPS_HZ", lambda d: d.cfg.link.gps_rate_hz, "GPS_RAW_INT rate asked of the autopilot, Hz"),
    Parameter("MEKF_ACC_NOISE", lambda d: d.cfg.estimator.attitude.accel_noise_mps2,
              "accelerometer noise of the attitude stage, m/s² ([estimator.attitude] accel_noise_mps2)"),
    Parameter("MEKF_MAG_NOISE", lambda d: d.cfg.estimator.heading.mag_noise_gauss,
              "magnetometer noise of the heading stage, gauss ([estimator.heading] mag_noise_gauss)"),
    Parameter("MEKF_GPS_NOISE", lambda d: d.cfg.estimator.navigation.gps_position_noise_m,
              "GPS position noise when the receiver gives no accuracy, m ([estimator.navigation] gps_position_noise_m)"),
    Parameter("MEKF_WIND_PSD", lambda d: d.cfg.estimator.navigation.wind_psd_m2ps3,
              "wind random-walk PSD, m²/s³ ([estimator.navigation] wind_psd_m2ps3)"),
    Parameter("MEKF_ARSPD_RATIO", _ratio, "airspeed ratio in use (the autopilot's ARSPD_RATIO, or [input] airspeed_ratio)"),
    Parameter("MEKF_GPS_ANT_X", _antenna(0), "GPS antenna forward of the IMU, m, in use (the autopilot's GPS_POS1_X less INS_POS1_X, or [input] gps_antenna_m)"),
    Parameter("MEKF_GPS_ANT_Y", _antenna(1), "GPS antenna right of the IMU, m, in use"),
    Parameter("MEKF_GPS_ANT_Z", _antenna(2), "GPS antenna below the IMU, m, in use"),
    Parameter("MEKF_XCHK_TILT", lambda d: d.cfg.crosscheck.tilt_threshold_deg,
              "roll/pitch difference to the autopilot's attitude that raises a warning, deg ([crosscheck])"),
    Parameter("MEKF_XCHK_YAW", lambda d: d.cfg.crosscheck.yaw_threshold_deg, "heading difference that raises a warning, deg"),
    Parameter("MEKF_EXT_WIND", lambda d: 1.0 if d.cfg.output.external_wind_estimate else 0.0,
              "1 = our wind handed to the autopilot (MAV_CMD_EXTERNAL_WIND_ESTIMATE)"),
)
assert all(len(p.name) <= 16 for p in PARAMETERS)
_BY_NAME = {p.name: i for i, p in enumerate(PARAMETERS)}


def _param_id(raw) -> str:
    if isinstance(raw, bytes):
        raw = raw.decode("ascii", "replace")
    return raw.split("\x00", 1)[0]


class ParameterServer:
    """Answers PARAM_REQUEST_LIST / PARAM_REQUEST_READ / PARAM_SET addressed to
    us (our sysid or 0, our compid or 0 = MAV_COMP_ID_ALL; PARAM_SET only when
    addressed to our compid) on the link they came from."""

    def __init__(self, daemon):
        self.d = daemon
        self.answered = 0
        self.refused_sets = 0

    def _value_msg(self, index: int):
        from pymavlink.dialects.v20 import ardupilotmega as mavlink

        p = PARAMETERS[index]
        try:
            v = float(p.value(self.d))
        except Exception as exc:  # a parameter must not break the answer to the others
            log.debug("parameter %s: %s", p.name, exc)
            v = math.nan
        return mavlink.MAVLink_param_value_message(p.name.encode("ascii"), v, MAV_PARAM_TYPE_REAL32, len(PARAMETERS), index)

    def handle(self, msg, reply) -> bool:
        """True if ``msg`` was a parameter request for us (answered on ``reply``, an Output)."""
        t = msg._type
        enc = self.d.encoder
        if msg.target_system not in (0, enc.sysid):
            return False
        tc = msg.target_component
        if t == "PARAM_REQUEST_LIST":
            if tc not in (0, enc.compid):
                return False
            reply.send([self._value_msg(i) for i in range(len(PARAMETERS))])
            self.answered += len(PARAMETERS)
            return True
        if t == "PARAM_REQUEST_READ":
            if tc not in (0, enc.compid):
                return False
            index = msg.param_index
            if index < 0:
                index = _BY_NAME.get(_param_id(msg.param_id), -1)
            if not 0 <= index < len(PARAMETERS):
                return False  # not ours: no answer (a broadcast read is for whoever has it)
            reply.send([self._value_msg(index)])
            self.answered += 1
            return True
        if t == "PARAM_SET":
            if tc != enc.compid:
                return False
            name = _param_id(msg.param_id)
            index = _BY_NAME.get(name)
            if index is None:
                return False
            self.refused_sets += 1
            log.warning("PARAM_SET %s = %g from %d/%d refused: mavekf's parameters are read-only (set it in the config file)",
                        name, msg.param_value, msg.get_srcSystem(), msg.get_srcComponent())
            text = f"mavekf: {name} is read-only (config file)"
            reply.send([self._value_msg(index), *enc.statustext_msgs(text, 5)])
            return True
        return False
