"""The autopilot parameters the estimator needs, behind one entry point.

Every decoder owns one :class:`AutopilotParams`, hands it each parameter the
autopilot or its log reports (PARAM_VALUE on a link or in a tlog, PARM in a
DataFlash log, a ULog's parameters) and each text it sends (STATUSTEXT,
DataFlash MSG: ArduPilot announces its pitot's zero calibration there), and
turns raw readings into SI samples
with what it knows: the pitot calibration
(:mod:`~mavekf.decode.airspeed_calibration`, applied to ``diff_pa``) and the
GPS receiver's lag (:mod:`~mavekf.decode.gps_delay`, carried on every
``GpsFix.delay_s``) and the IMU's own low-pass delay
(:mod:`~mavekf.decode.imu_delay`, taken off every IMU sample's time) and
the AHRS trim (:mod:`~mavekf.decode.ahrs_trim`, turning every IMU sample
into the vehicle's axes) and the GPS antenna's place
(:mod:`~mavekf.decode.gps_antenna`, carried on every ``GpsFix.antenna_m``). The daemon asks the autopilot for
:meth:`AutopilotParams.wanted_params`. A new parameter an estimator needs is
one more member here, not another path through the decoders.
"""

from __future__ import annotations

from .ahrs_trim import AhrsTrim
from .airspeed_calibration import AirspeedCalibration
from .gps_antenna import GpsAntenna
from .gps_delay import GpsDelay
from .imu_delay import ImuFilterDelay


class AutopilotParams:
    """Pitot calibration (``airspeed``), GPS lag (``gps``), IMU filter delay (``imu``), AHRS trim (``trim``) and GPS antenna (``antenna``) of one autopilot."""

    def __init__(self, config, events: list):
        self.airspeed = AirspeedCalibration(config, events)
        self.gps = GpsDelay(config, events)
        self.imu = ImuFilterDelay(config, events)
        self.trim = AhrsTrim(config, events)
        self.antenna = GpsAntenna(config, events)

    def param(self, name: str, value) -> None:
        """A parameter reported by the autopilot or its log; unknown names are ignored."""
        self.airspeed.param(name, value)
        self.gps.param(name, value)
        self.imu.param(name, value)
        self.trim.param(name, value)
        self.antenna.param(name, value)

    def statustext(self, text: str, t) -> None:
        """A text the autopilot sent (STATUSTEXT, DataFlash MSG) at autopilot time ``t``
        (s, None when not known yet): some announce a calibration (the pitot's zero)."""
        self.airspeed.statustext(text, t)

    def wanted_params(self, autopilot_type, fixed_wing: bool = True) -> tuple:
        """Names not yet known, to ask the autopilot for (the airspeed ones only for a plane)."""
        air = self.airspeed.wanted_params(autopilot_type) if fixed_wing else ()
        return (air + self.gps.wanted_params(autopilot_type) + self.imu.wanted_params(autopilot_type)
                + self.trim.wanted_params(autopilot_type) + self.antenna.wanted_params(autopilot_type))

    @property
    def gps_delay_s(self) -> float:
        return self.gps.delay_s
