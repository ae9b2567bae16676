"""The GPS receiver's lag: how old a fix is when the autopilot reports it.

A fix describes the vehicle ``delay_s`` before its time stamp (the receiver
computes, formats and sends it, the autopilot reads it). An estimator that
fuses it against the present is wrong by the acceleration (velocity) and the
speed (position) times that lag: 25 m/s² × 0.04 s is 1 m/s in a 60° bank.
This module is the one place that knows where an autopilot says its lag;
the decoders put the result on every :class:`~mavekf.samples.GpsFix`
(``delay_s``), and every estimator reads it from there.

Sources, in order (a later, better source replaces an earlier one; each
change is said once as a ``("gps_delay", text)`` event):

1. ``[input] gps_delay_s`` >= 0: this value (the autopilot's is still read,
   and a disagreement said).
2. The simulator's own lag, where the log is of ArduPilot SITL:
   ``SIM_GPS1_LAG_MS`` (``SIM_GPS_LAG_MS`` before ArduPilot 4.5), the delay
   libraries/SITL/SIM_GPS.cpp applies to the physics state it sends as a fix
   (default 100 ms; older SITL counted it in fixes, ``SIM_GPS_DELAY`` at
   ``SIM_GPS_HZ``: 1 at 5 Hz, 200 ms, which the shared VTOL tlog's fixes
   show against its truth: best at 200 ms, 170-230 ms within 1 %), less,
   for ArduPilot's own SITL (recognised by its ``SIM_SPEEDUP``, which every
   ArduPilot SITL has and our simulator does not send), the ~15 ms by
   which its fixes are stamped early (source 5);
   our simulator stamps its fixes as the parameter says. That is the true
   lag; the autopilot's GPS_DELAY_MS is only the autopilot's assumption
   about it.
3. The autopilot's setting: ArduPilot ``GPS_DELAY_MS`` (``GPS1_DELAY_MS``
   from 4.6) when > 0 (AP_GPS::get_lag: "the user is always right"); the
   EKF2 of ArduPilot 3.x had its own ``EK2_GPS_DELAY``; PX4's
   ``EKF2_GPS_DELAY`` (ms, what EKF2 uses as-is).
4. ArduPilot's per-driver lag from ``GPS_TYPE`` (``GPS1_TYPE``), the figure
   AP_GPS uses when GPS_DELAY_MS is 0: u-blox (2, and the RTK base/rover
   17/18) 0.12 s ("based on flight logs the 7 and 8 series seem to produce
   about 120ms lag", AP_GPS_UBLOX::get_lag; 0.22 s for the 5/6 series, which
   a parameter cannot tell apart), MSP 0.11 s (measured on a Matek M8Q),
   ExternalAHRS 0.11 s, Unicore NMEA (24/25) 0.14 s. ``GPS_TYPE`` 1 (auto)
   says nothing about the receiver found.
5. A log with simulator truth (SIMSTATE) but without its parameters:
   ArduPilot SITL, whose fixes are 85 ms old at their stamp: its default
   ``SIM_GPS1_LAG_MS`` = 100 ms less the ~15 ms by which ArduPilot stamps a
   simulated fix before the simulator wrote it. The GPS driver stamps a fix
   at the time its message *started* arriving on the serial port, the
   arrival of its last byte less its length's transfer time at the port's
   baud rate (AP_GPS_Backend::check_new_itow, ``receive_time_constraint_us``);
   a real receiver's bytes take that time, SITL's arrive at once. Measured
   on the shared ArduPlane SITL flight: the fixes match the truth (SIMSTATE
   position, SIM_STATE velocity) 85 ms before their stamp, both ways
   (``tools/sensor_timing.py``). Our own simulator stamps its fixes as
   ``SIM_GPS1_LAG_MS`` says and sends that parameter (source 2).
6. ``[input] default_gps_delay_s``.
"""

from __future__ import annotations

import math

SITL_DEFAULT_LAG_S = 0.100
"""ArduPilot SITL's SIM_GPS1_LAG_MS default (libraries/SITL/SIM_GPS.cpp)."""
SITL_STAMP_EARLY_S = 0.015
"""How far before the simulator wrote it ArduPilot SITL stamps a fix (module doc, source 5)."""

ARDUPILOT_DRIVER_LAG_S = {2: 0.12, 17: 0.12, 18: 0.12, 19: 0.11, 21: 0.11, 24: 0.14, 25: 0.14}
"""ArduPilot GPS_TYPE → the driver's get_lag() for the receivers it names (module doc)."""

ARDUPILOT_PARAMS = ("GPS_DELAY_MS", "GPS1_DELAY_MS", "GPS_TYPE", "GPS1_TYPE", "SIM_GPS1_LAG_MS", "SIM_SPEEDUP")
"""What the daemon asks an ArduPilot for (a firmware lacking one does not answer: only SITL
has SIM_GPS1_LAG_MS)."""
PX4_PARAMS = ("EKF2_GPS_DELAY",)

_SIM = ("SIM_GPS1_LAG_MS", "SIM_GPS_LAG_MS")
_SIM_SAMPLES = ("SIM_GPS_DELAY", "SIM_GPS_HZ")
"""Older ArduPilot SITL: the lag as a number of fixes at the simulated receiver's rate."""
_AUTOPILOT = ("GPS_DELAY_MS", "GPS1_DELAY_MS", "EK2_GPS_DELAY", "EKF2_GPS_DELAY")
_TYPE = ("GPS_TYPE", "GPS1_TYPE")
_RANK = {"config": 0, "simulator": 1, "autopilot": 2, "driver": 3, "simulator default": 4, "default": 5}
_MAX_S = 1.0
"""A lag above this is no receiver's (a wrong unit): ignored, said."""


class GpsDelay:
    """The GPS lag of one autopilot (shared by every decoder through
    :class:`~mavekf.decode.autopilot_params.AutopilotParams`)."""

    def __init__(self, config, events: list):
        from mavekf.config import ConfigError

        self.events = events
        forced = config.gps_delay_s
        default = config.default_gps_delay_s
        if not (math.isfinite(forced) and forced <= _MAX_S):
            raise ConfigError(f"input.gps_delay_s: must be <= {_MAX_S:g} s (< 0 = the autopilot's), got {forced!r}")
        if not (math.isfinite(default) and 0.0 <= default <= _MAX_S):
            raise ConfigError(f"input.default_gps_delay_s: must be in [0, {_MAX_S:g}] s, got {default!r}")
        self.delay_s: float = forced if forced >= 0.0 else default
        """The lag in force, s: what the decoders put on every fix."""
        self.source: str = "config" if forced >= 0.0 else "default"
        """Where :attr:`delay_s` comes from (a key of the ranking in the module doc)."""
        self.params: dict = {}
        self._said: set = set()
        self._sim_lag: tuple | None = None  # (s, why) of the simulator's parameter
        self._ardupilot_sitl = False

    def wanted_params(self, autopilot_type) -> tuple:
        names = PX4_PARAMS if autopilot_type == 12 else ARDUPILOT_PARAMS
        return tuple(n for n in names if n not in self.params)

    def simulator(self) -> None:
        """The log carries simulator truth (SIMSTATE): ArduPilot SITL."""
        self._offer(SITL_DEFAULT_LAG_S - SITL_STAMP_EARLY_S, "simulator default",
                    "simulator truth in the log (ArduPilot SITL), its SIM_GPS1_LAG_MS not: SITL's default 100 ms, "
                    "less the 15 ms its fixes are stamped early")

    def param(self, name: str, value) -> None:
        if not (isinstance(value, (int, float)) and math.isfinite(value)):
            return
        if name == "SIM_SPEEDUP" or name in _SIM_SAMPLES:
            self._sitl_param(name, value)
        elif name in _SIM or name in _AUTOPILOT:
            if self.params.get(name) == value:
                return
            self.params[name] = value
            s = float(value) * 1e-3
            if name in _AUTOPILOT and name != "EKF2_GPS_DELAY" and not s > 0.0:
                return  # ArduPilot's 0: "use the driver's lag"
            if not 0.0 <= s <= _MAX_S:
                self._say_once(name, f"{name}={value:g} ms is no receiver lag: ignored")
                return
            if name in _SIM:
                self._sim_lag = (s, f"{name}={value:g}")
                self._offer_sim(s, f"{name}={value:g}")
            else:
                self._offer(s, "autopilot", f"{name}={value:g}")
        elif name in _TYPE:
            if self.params.get(name) == value:
                return
            self.params[name] = value
            lag = ARDUPILOT_DRIVER_LAG_S.get(int(value))
            if lag is not None:
                self._offer(lag, "driver", f"{name}={int(value)}: ArduPilot's lag for that receiver")

    def _sitl_param(self, name: str, value) -> None:
        """ArduPilot SITL's SIM_SPEEDUP (it is that simulator) and its older
        lag in fixes (SIM_GPS_DELAY at SIM_GPS_HZ)."""
        if name == "SIM_SPEEDUP":
            if not self._ardupilot_sitl:
                self._ardupilot_sitl = True
                self.params[name] = value
                if self._sim_lag is not None:
                    self._offer_sim(*self._sim_lag)
            return
        if self.params.get(name) == value:
            return
        self.params[name] = value
        n, hz = self.params.get("SIM_GPS_DELAY"), self.params.get("SIM_GPS_HZ", 5.0)
        if n is None or any(k in self.params for k in _SIM) or not (hz > 0.0 and n >= 0.0):
            return  # the lag in ms, where the simulator has it, is the one
        s = float(n) / float(hz)
        if s <= _MAX_S:
            self._sim_lag = (s, f"SIM_GPS_DELAY={n:g} fixes at SIM_GPS_HZ={hz:g}")
            self._offer_sim(*self._sim_lag)

    def _offer_sim(self, s: float, why: str) -> None:
        if self._ardupilot_sitl and s > SITL_STAMP_EARLY_S:
            s, why = s - SITL_STAMP_EARLY_S, why + ", less the 15 ms ArduPilot SITL's fixes are stamped early"
        self._offer(s, "simulator", why)

    def _offer(self, s: float, source: str, why: str) -> None:
        if _RANK[source] > _RANK[self.source]:
            if self.source == "config" and abs(s - self.delay_s) > 0.005:
                self._say_once("config" + source, f"GPS lag {1e3 * s:.0f} ms from the log ({why}) disagrees with "
                               f"input.gps_delay_s = {1e3 * self.delay_s:.0f} ms: the config's is used")
            return
        was, was_src = self.delay_s, self.source
        self.delay_s, self.source = s, source
        if s != was or source != was_src:
            self.events.append(("gps_delay", f"GPS lag {1e3 * s:.0f} ms ({why}; was {1e3 * was:.0f} ms, {was_src})"))

    def _say_once(self, key: str, text: str) -> None:
        if key not in self._said:
            self._said.add(key)
            self.events.append(("gps_delay", text))
