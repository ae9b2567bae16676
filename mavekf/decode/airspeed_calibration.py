"""The autopilot's pitot calibration: raw differential pressure → dynamic pressure.

Every decoder hands the estimator ``PressureSample.diff_pa`` as the **dynamic
pressure q = ½·ρ0·EAS²** (Pa, ρ0 = 1.225 kg/m³, EAS the equivalent airspeed
the autopilot itself would compute). The estimator's model is then simply
q = ½ρV² with the local density: TAS = √(2q/ρ). This module is the one place
that knows how each autopilot turns its pressure reading into airspeed, so a
convention changes here and nowhere else.

ArduPilot (AP_Airspeed)
    ``SCALED_PRESSURE.press_diff`` (hPa) is airspeed sensor 1's differential
    pressure with the zero offset (``ARSPD_OFFSET``) already removed, and
    ``SCALED_PRESSURE2.press_diff`` is sensor 2's. The autopilot's airspeed is
    ``EAS = √(ARSPD_RATIO · Δp)`` (``ARSPD2_RATIO`` for sensor 2). The ratio
    is 1.9936 by default, not the ideal 2/ρ0 = 1.633: it absorbs the pressure
    a real probe and its tubing lose. Read as ½ρV², an ArduPilot Δp gives an
    airspeed 10 % low. So ``q = ½·ρ0·ratio·Δp``.

    ``ARSPD_TYPE`` / ``ARSPD2_TYPE`` = 0: no sensor. ``ARSPD_USE`` /
    ``ARSPD2_USE`` = 0: the autopilot does not use the sensor for flight, and
    its EKF3 does not fuse it either (``allowFusion = healthy && use``); we do
    the same unless ``input.airspeed = "on"``. ``ARSPD_PRIMARY`` = 1: the
    autopilot flies on sensor 2, so its pressure (SCALED_PRESSURE2 / ARSP I=1)
    is the one to use.

PX4 (sensors module, airspeed_selector)
    ``HIGHRES_IMU.diff_pressure`` and ``SCALED_PRESSURE.press_diff`` carry the
    driver's raw reading; PX4 subtracts ``SENS_DPRES_OFF`` itself, computes
    ``IAS = √(2 |Δp| / ρ0)`` and ``CAS = ASPD_SCALE_1 · IAS`` (``ASPD_SCALE``
    before PX4 1.13). So ``q = ASPD_SCALE_1² · (Δp − SENS_DPRES_OFF)``.

The zero calibration (ArduPilot)
    At boot (and on a preflight calibration) ArduPilot measures its pitot's
    zero for a second or two, saying ``Airspeed N calibration started`` and
    then ``Airspeed N calibrated`` in STATUSTEXT (DataFlash MSG) and
    reporting the new ``ARSPD_OFFSET``. Until then ``press_diff`` carries the
    old offset: SITL's sensor reads ~2 kPa at rest before its first
    calibration, 63 m/s. Between the two texts (or the offset's report, or
    ``ZERO_CAL_TIMEOUT_S`` when the second text is lost) the sensor's Δp is
    not airspeed: :meth:`AirspeedCalibration.calibrating`.

Sources of the numbers, in order: ``[input]`` config (``airspeed_ratio``,
``airspeed2_ratio``, ``px4_airspeed_scale``; a value > 0 wins, and a
disagreement with the autopilot's is said once), the autopilot's parameter
(PARAM_VALUE on a link or in a tlog, PARM in a DataFlash log; a value that
arrives mid-stream applies from then on, said once), else
``default_airspeed_ratio`` (ArduPilot's default) and scale 1, offset 0.
"""

from __future__ import annotations

import math
import re
from typing import Optional

RHO0 = 1.225
"""Sea-level standard density, kg/m³: the density at which EAS = TAS."""
ARDUPILOT_DEFAULT_RATIO = 1.9936
"""ArduPilot's ARSPD_RATIO default (AP_Airspeed)."""

ARDUPILOT_PARAMS = ("ARSPD_RATIO", "ARSPD2_RATIO", "ARSPD_TYPE", "ARSPD2_TYPE", "ARSPD_USE", "ARSPD2_USE", "ARSPD_PRIMARY")
"""What the daemon asks an ArduPilot for (PARAM_REQUEST_READ)."""
PX4_PARAMS = ("ASPD_SCALE_1", "SENS_DPRES_OFF")
"""What the daemon asks a PX4 for (``ASPD_SCALE`` is the pre-1.13 name, read when it comes)."""

_RATIO = {"ARSPD_RATIO": 0, "ARSPD2_RATIO": 1}
_TYPE = {"ARSPD_TYPE": 0, "ARSPD2_TYPE": 1}
_USE = {"ARSPD_USE": 0, "ARSPD2_USE": 1}
_OFFSET = {"ARSPD_OFFSET": 0, "ARSPD2_OFFSET": 1}
_ZERO_CAL = re.compile(r"^airspeed\s+(?:sensor\s+)?(\d)?\s*calibrat(ion started|ed|ion failed|ion complete)", re.IGNORECASE)
ZERO_CAL_TIMEOUT_S = 5.0
"""Longest an ArduPilot zero calibration is waited for, s (it takes 1-2 s): a
lost ``calibrated`` text costs this much airspeed, not the flight's."""
ZERO_CAL_SETTLE_S = 0.2
"""After the end, Δp stamped within this long still carries the old zero: ArduPilot reads
its pitot at 10 Hz and its SCALED_PRESSURE repeats the last reading at the stream rate
(in the shared SITL flight the first message after ``calibrated``, 80 ms later, still read
2 kPa; the next reading, 240 ms later, 0.7 Pa): two read periods."""
_PENDING = object()  # an end whose time is the next Δp sample's
ZERO_CAL_LEAD_S = 0.5
"""Pressure samples stamped up to this long before the ``started`` text
(which has no time of its own and may travel behind them) are in the window."""
_DISAGREE_REL = 0.005
"""Relative difference between two ratios worth a word (ArduPilot stores floats)."""


class AirspeedCalibration:
    """Pitot calibration state of one autopilot (shared by the MAVLink and the
    DataFlash decoders). ``events`` is the decoder's event list: it receives
    ``("airspeed", text)`` when a calibration becomes known, changes, or is
    overridden by the config."""

    def __init__(self, config, events: list):
        self.config = config
        self.events = events
        default = config.default_airspeed_ratio
        if not (default > 0.0 and math.isfinite(default)):
            from mavekf.config import ConfigError

            raise ConfigError(f"input.default_airspeed_ratio: must be > 0, got {default!r}")
        forced = (config.airspeed_ratio, config.airspeed2_ratio)
        for key, v in zip(("airspeed_ratio", "airspeed2_ratio", "px4_airspeed_scale"), (*forced, config.px4_airspeed_scale)):
            if v < 0.0 or not math.isfinite(v):
                from mavekf.config import ConfigError

                raise ConfigError(f"input.{key}: must be >= 0 (0 = the autopilot's), got {v!r}")
        self._ratio = [f if f > 0.0 else default for f in forced]
        self._source = ["config" if f > 0.0 else "default" for f in forced]
        self._autopilot_ratio: list = [None, None]
        self.sensor_type: list = [None, None]
        """ARSPD_TYPE / ARSPD2_TYPE where known (0 = no sensor)."""
        self.use: list = [None, None]
        """ARSPD_USE / ARSPD2_USE where known (0 = not used for flight)."""
        self.primary = 0
        """ArduPilot's ARSPD_PRIMARY: 0 = sensor 1, 1 = sensor 2."""
        self._k = [0.5 * RHO0 * r for r in self._ratio]  # q per Pa of Δp
        self.px4_scale = config.px4_airspeed_scale if config.px4_airspeed_scale > 0.0 else 1.0
        self.px4_scale_source = "config" if config.px4_airspeed_scale > 0.0 else "default"
        self.px4_offset_pa = 0.0
        self._px4_k = self.px4_scale * self.px4_scale
        self.params: dict = {}
        """Every calibration parameter the autopilot or its log reported, by name."""
        self._said: set = set()
        self._zero_cal: list = [None, None]  # per sensor: [start, end] of an ArduPilot zero calibration (autopilot time, s)

    # ------------------------------------------------------------- queries

    def ratio(self, sensor: int = 0) -> float:
        """The ArduPilot ratio in force for sensor 0 (ARSPD_) or 1 (ARSPD2_)."""
        return self._ratio[sensor]

    def source(self, sensor: int = 0) -> str:
        """Where :meth:`ratio` comes from: ``"config"``, ``"autopilot"`` or ``"default"``."""
        return self._source[sensor]

    def wanted_params(self, autopilot_type: Optional[int]) -> tuple:
        """Parameter names not yet known, to ask the autopilot for (3 ArduPilot, 12 PX4)."""
        names: tuple[str, ...] = PX4_PARAMS if autopilot_type == 12 else ARDUPILOT_PARAMS
        if autopilot_type == 12 and "ASPD_SCALE" in self.params:
            names = tuple(n for n in names if n != "ASPD_SCALE_1")
        return tuple(n for n in names if n not in self.params)

    def usable(self, sensor: int) -> bool:
        """False when the autopilot says the sensor is absent (TYPE 0) or not to
        be used (USE 0), unless ``input.airspeed = "on"``."""
        if self.config.airspeed == "on":
            return True
        return self.sensor_type[sensor] != 0 and self.use[sensor] != 0

    def calibrating(self, sensor: int, t: float) -> bool:
        """True while ArduPilot measures sensor ``sensor``'s zero (see the module
        doc): a Δp stamped ``t`` (autopilot time, s) is then no airspeed."""
        z = self._zero_cal[sensor]
        if z is None:
            return False
        start, end = z
        if end is _PENDING:  # ended by a parameter, which has no time: from this sample on
            z[1] = end = t
        if end is not None:
            if start - ZERO_CAL_LEAD_S <= t < end + ZERO_CAL_SETTLE_S:
                return True
            self._zero_cal[sensor] = None
            return False
        if t - start >= ZERO_CAL_TIMEOUT_S or t < start - ZERO_CAL_LEAD_S:  # over, or another boot's clock
            self._zero_cal[sensor] = None
            if t - start >= ZERO_CAL_TIMEOUT_S:
                self._say(f"airspeed sensor {sensor + 1}: no end of the autopilot's zero calibration in "
                          f"{ZERO_CAL_TIMEOUT_S:g} s: its differential pressure is used again")
            return False
        return True

    def statustext(self, text: str, t: Optional[float]) -> None:
        """An autopilot's STATUSTEXT (DataFlash MSG) at autopilot time ``t``:
        ArduPilot's zero calibration of a pitot starts or ends."""
        m = _ZERO_CAL.match(text.strip())
        if m is None or t is None:
            return
        sensor = int(m.group(1)) - 1 if m.group(1) else 0
        if sensor not in (0, 1):
            return
        if m.group(2).lower() == "ion started":
            self._zero_cal[sensor] = [t, None]
            self._say(f"airspeed sensor {sensor + 1}: the autopilot is calibrating its zero: "
                      "its differential pressure is not airspeed until it is done")
        else:
            self._end_zero_cal(sensor, text.strip(), t)

    def _end_zero_cal(self, sensor: int, why: str, t) -> None:
        z = self._zero_cal[sensor]
        if z is not None and z[1] is None:
            z[1] = t
            self._say(f"airspeed sensor {sensor + 1}: zero calibration over ({why}): its differential pressure "
                      "is airspeed again from the autopilot's next reading")

    # ---------------------------------------------------------- conversion

    def q_ardupilot(self, sensor: int, diff_pa: float) -> float:
        """Dynamic pressure, Pa, from ArduPilot's Δp (Pa) of sensor 0 or 1."""
        return self._k[sensor] * diff_pa

    def q_from_eas(self, sensor: int, eas_mps: float, diff_pa: float) -> float:
        """Dynamic pressure from a DataFlash ARSP record: the autopilot's own
        airspeed (EAS, computed with the ratio it had at that moment, autocal
        included) unless the config forces a ratio, then ratio × DiffPress."""
        if self._source[sensor] == "config" or not (eas_mps >= 0.0 and diff_pa >= 0.0):
            return self._k[sensor] * diff_pa
        if diff_pa > 20.0 and eas_mps > 0.0 and "implied" not in self._said:
            implied = eas_mps * eas_mps / diff_pa
            ap = self._autopilot_ratio[sensor]
            if ap is not None and abs(implied - ap) > 0.02 * ap:
                self._said.add("implied")
                self._say(f"airspeed sensor {sensor + 1}: the logged airspeed implies ratio {implied:.4g}, "
                          f"{'ARSPD_RATIO' if sensor == 0 else 'ARSPD2_RATIO'} says {ap:.4g} (ARSPD_AUTOCAL?): the logged airspeed is used")
        return 0.5 * RHO0 * eas_mps * eas_mps

    def q_px4(self, diff_pa: float) -> float:
        """Dynamic pressure, Pa, from PX4's raw Δp (Pa)."""
        return self._px4_k * (diff_pa - self.px4_offset_pa)

    # ------------------------------------------------------------ updates

    def param(self, name: str, value) -> None:
        """A parameter reported by the autopilot (PARAM_VALUE) or its log (PARM)."""
        if not (isinstance(value, (int, float)) and math.isfinite(value)):
            return
        if name in _RATIO:
            self._set_ratio(_RATIO[name], name, float(value))
        elif name in _TYPE:
            self._set_flag(self.sensor_type, _TYPE[name], name, int(value), "no sensor of that kind: its pressure is not airspeed")
        elif name in _USE:
            self._set_flag(self.use, _USE[name], name, int(value), "the autopilot does not fly on it, and neither does mavekf (input.airspeed = \"on\" does)")
        elif name in _OFFSET:
            self._end_zero_cal(_OFFSET[name], f"{name}={value:g} reported", _PENDING)
        elif name == "ARSPD_PRIMARY":
            v = 1 if int(value) == 1 else 0
            if v != self.primary or name not in self.params:
                self.params[name] = v
                if v != self.primary:
                    self.primary = v
                    self._say(f"ARSPD_PRIMARY={v}: the autopilot flies on airspeed sensor {v + 1}; mavekf uses it too")
        elif name in ("ASPD_SCALE_1", "ASPD_SCALE"):
            self._set_px4_scale(name, float(value))
        elif name == "SENS_DPRES_OFF":
            if self.params.get(name) != value:
                self.params[name] = value
                self.px4_offset_pa = float(value)
                self._say(f"SENS_DPRES_OFF={value:g} Pa: subtracted from the PX4 differential pressure")

    def _set_ratio(self, sensor: int, name: str, value: float) -> None:
        if not value > 0.0:
            return
        if self._autopilot_ratio[sensor] == value:
            return  # the same value again (PARAM_REQUEST_LIST, a repeated PARM)
        first = self._autopilot_ratio[sensor] is None
        self._autopilot_ratio[sensor] = value
        self.params[name] = value
        key = "airspeed_ratio" if sensor == 0 else "airspeed2_ratio"
        # sensor 2 is worth a word only where the autopilot flies on it
        quiet = sensor == 1 and self.primary != 1
        if self._source[sensor] == "config":
            if abs(value - self._ratio[sensor]) > _DISAGREE_REL * self._ratio[sensor] and not quiet:
                self._say(f"{name}={value:.5g} from the autopilot disagrees with input.{key} = {self._ratio[sensor]:.5g}: the config's is used")
            return
        was = self._ratio[sensor]
        was_src = self._source[sensor]
        self._ratio[sensor] = value
        self._source[sensor] = "autopilot"
        self._k[sensor] = 0.5 * RHO0 * value
        if quiet:
            pass
        elif first:
            self._say(f"airspeed sensor {sensor + 1}: {name}={value:.5g} from the autopilot (was {was:.5g}, {was_src}); EAS = sqrt({name} * dp)")
        else:
            self._say(f"airspeed sensor {sensor + 1}: {name} changed to {value:.5g} (was {was:.5g}); applies from now on")

    def _set_flag(self, store: list, sensor: int, name: str, value: int, why_zero: str) -> None:
        if self.params.get(name) == value:
            return
        self.params[name] = value
        store[sensor] = value
        if value == 0 and (sensor == 0 or self.primary == 1):
            self._say(f"{name}=0: {why_zero}")

    def _set_px4_scale(self, name: str, value: float) -> None:
        if not value > 0.0 or self.params.get(name) == value:
            return
        self.params[name] = value
        if self.px4_scale_source == "config":
            if abs(value - self.px4_scale) > _DISAGREE_REL * self.px4_scale:
                self._say(f"{name}={value:.5g} from the autopilot disagrees with input.px4_airspeed_scale = {self.px4_scale:.5g}: the config's is used")
            return
        was = self.px4_scale
        self.px4_scale = value
        self.px4_scale_source = "autopilot"
        self._px4_k = value * value
        self._say(f"{name}={value:.5g} from the autopilot (was {was:.5g}): CAS = {name} * IAS")

    def _say(self, text: str) -> None:
        self.events.append(("airspeed", text))
