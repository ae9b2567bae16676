"""ArduPilot DataFlash messages → SI samples (the DataFlash twin of ``mavlink_to_si``).

DFReader already scales each field by its format's multiplier, so the values
arrive in the log's documented units; this module is where they become the
SI samples of :mod:`mavekf.samples` (ArduPilot LogStructure.h):

=========  ==================================================  =================
message    fields used                                         to SI
=========  ==================================================  =================
IMU        TimeUS / TimeMS, GyrX..Z rad/s, AccX..Z m/s², Temp  ImuSample as is
           or T °C (body frame, calibrated; at rest AccZ ≈ -9.8)
MAG        MagX..Z milligauss (offsets applied, body frame)    ×1e-3 → gauss,
                                                               on the next IMU
BARO       Press Pa, Temp °C                                   PressureSample
ARSP       Airspeed m/s (EAS), DiffPress Pa, U (in use), H      PressureSample.diff_pa
           (healthy), Pri (primary); only on a plane           = q = ½ρ0·Airspeed²
PARM       Name, Value (ARSPD_RATIO ... : calibration)         AirspeedCalibration
GPS        Status (fix type), Lat/Lng deg, Alt m, Spd m/s,     GpsFix (course in
           GCrs deg, NSats, HDop; boot time T (old) / TimeUS   rad)
GPA        HAcc, VAcc, SAcc m (accuracies of the same fix)     GpsFix accuracies
ATT        Roll, Pitch, Yaw deg                                Reference "autopilot"
AHR2       Roll, Pitch, Yaw deg, Alt m, Lat/Lng deg            Reference "autopilot2"
POS        Lat/Lng deg, Alt m                                  Reference "autopilot"
NKF2/XKF2  VWN, VWE m/s (EKF wind; core 0)                     Reference "autopilot"
/EKF2
=========  ==================================================  =================

Instances: ArduPilot 4.x logs every IMU / BARO / MAG / ARSP / GPS as one
message name with an instance field ``I``; the first sensor (``I`` = 0) is
used, like the first of IMU/IMU2/IMU3 in older logs; the others are counted
in :attr:`DataflashDecoder.ignored`.

Time: ``TimeUS`` (µs since boot) or, in logs before ArduPilot 3.4, ``TimeMS``;
GPS messages of those old logs carry boot time in ``T`` and GPS time of week
in ``TimeMS``. Repeated or backwards stamps are dropped and counted.

Airspeed: as on the MAVLink side, differential pressure is used only when the
vehicle is a plane (the firmware banner in MSG says ArduPlane, or the log has
ARSPD_* parameters set to a sensor type) and the reading is plausible.
``diff_pa`` is the dynamic pressure q = ½·ρ0·EAS²
(:mod:`mavekf.decode.airspeed_calibration`): from ARSP's own ``Airspeed``
(the autopilot's conversion, with the ratio it had then, ARSPD_AUTOCAL
included), or ½·ρ0·ratio·DiffPress where the config forces a ratio or the
record has no airspeed. The sensor used is the autopilot's primary (``Pri``,
else ARSPD_PRIMARY); a record with ``U`` = 0 (the autopilot does not fly on
it, so its EKF does not fuse it) is not used, nor one with ``H`` = 0.
"""

from __future__ import annotations

import math
from typing import Optional

from mavekf.constants import wrap_pi
from mavekf.decode.timebase import NEW, LogDecoder
from mavekf.samples import GpsFix, ImuSample, PressureSample, Reference

DEG_RAD = math.pi / 180.0
_EMPTY = ()

WANTED_TYPES = frozenset({
    "IMU", "MAG", "BARO", "ARSP", "GPS", "GPA", "ATT", "AHR2", "POS", "NKF2", "XKF2", "EKF2",
    "MSG", "PARM", "VER",
})
"""What the decoder reads (DataflashSource passes this to DFReader to skip the rest)."""


def _time_s(m) -> Optional[float]:
    tu = getattr(m, "TimeUS", None)
    if tu is not None:
        return tu * 1e-6
    tm = getattr(m, "TimeMS", None)
    return tm * 1e-3 if tm is not None else None


class DataflashDecoder(LogDecoder):
    """DFReader messages → samples; the same duck type as ``MavlinkDecoder``
    (``feed``, ``events``, ``pop_events``, ``now``, counters), so the pipeline,
    the estimator and every sink run unchanged on DataFlash logs."""

    def __init__(self, config=None):
        self._start(config)
        self._arsp_last: dict = {}  # instance -> (time, q Pa or None when not to be used) of its latest ARSP
        self._arsp_pri = None  # the autopilot's primary airspeed sensor from ARSP.Pri
        self._last_gps = None
        self._gpa = None
        self._dispatch = {
            "IMU": self._imu, "MAG": self._mag_msg, "BARO": self._baro, "ARSP": self._arsp,
            "GPS": self._gps, "GPA": self._gpa_msg, "ATT": self._att, "AHR2": self._ahr2,
            "POS": self._pos, "NKF2": self._wind, "XKF2": self._wind, "EKF2": self._wind,
            "MSG": self._msg, "PARM": self._parm,
        }
        self.message_types = frozenset(self._dispatch)
        """The message types this decoder reads (a source need decode no others)."""

    def feed(self, m):
        t = m.get_type()
        h = self._dispatch.get(t)
        if h is None:
            return _EMPTY
        self.received[t] = self.received.get(t, 0) + 1
        return h(m)

    # ------------------------------------------------------------ vehicle

    def _msg(self, m):
        text = str(getattr(m, "Message", ""))
        self.autopilot_params.statustext(text, _time_s(m))
        if self.vehicle is None:
            for name in ("ArduPlane", "APM:Plane", "ArduCopter", "APM:Copter", "ArduRover", "APM:Rover", "ArduSub", "PX4"):
                if name in text:
                    self.vehicle = name
                    self.fixed_wing = "Plane" in name
                    self.events.append(("vehicle", f"vehicle: {text.strip()} ({'fixed wing: airspeed sensor may be used' if self.fixed_wing else 'not a fixed wing: no airspeed'})"))
                    break
        return _EMPTY

    def _parm(self, m):
        name = getattr(m, "Name", "")
        self.autopilot_params.param(name, getattr(m, "Value", None))
        if name in ("ARSPD_TYPE", "ARSPD_ENABLE") and bool(getattr(m, "Value", 0)):
            # An airspeed sensor configured: only planes have these parameters
            if not self.fixed_wing:
                self.fixed_wing = True
                self.events.append(("vehicle", f"{name}={m.Value:g}: fixed wing with an airspeed sensor"))
        elif name == "SYSID_THISMAV":
            self.sysid = int(m.Value)
        return _EMPTY

    # ------------------------------------------------------------ sensors

    def _imu(self, m):
        if getattr(m, "I", 0):
            return self._ignore("IMU.other_instance")
        t = _time_s(m)
        if t is None:
            return self._reject("IMU.no_time")
        gx, gy, gz, ax, ay, az = m.GyrX, m.GyrY, m.GyrZ, m.AccX, m.AccY, m.AccZ
        c = self.config
        a, g = c.max_accel_mps2, c.max_rate_rps
        if not (-a < ax < a and -a < ay < a and -a < az < a and -g < gx < g and -g < gy < g and -g < gz < g):
            return self._reject("IMU.nonfinite" if not all(math.isfinite(v) for v in (gx, gy, gz, ax, ay, az)) else "IMU.absurd")
        code = self.tb.stamp("IMU", t)
        if code != NEW:
            return self._reject("IMU.duplicate" if code == 1 else ("IMU.reordered" if code == 2 else "IMU.time_suspect"))
        temp = getattr(m, "Temp", None)  # ArduPilot < 4.0; "T" since
        if temp is None:
            temp = getattr(m, "T", None)
        if temp is not None and not (-80.0 < temp < 150.0):
            temp = None
        mag, self._mag = self._mag, None
        age = 0.0
        if mag is not None:
            # ArduPilot logs the mean of the compass's samples since its previous read (mag_age.py)
            age = self._mag_age.averaged(self._t_mag, t - self._t_mag)
        self.accepted["imu"] += 1
        # logged after ArduPilot's INS low-pass: stamped at its time of validity (imu_delay.py)
        t, age, self.imu_delay_s = self._imu_delay.stamp(t, age, True)
        s = ImuSample(t, gx, gy, gz, ax, ay, az, mag, temp, self.tb.boot, age)
        return [self._trim.sample(s) if self._trim.active else s]  # board axes -> the vehicle's (ahrs_trim.py)

    def _mag_msg(self, m):
        if getattr(m, "I", 0):
            return self._ignore("MAG.other_instance")
        if getattr(m, "Health", 1) == 0:
            return self._reject("MAG.unhealthy")
        mx, my, mz = m.MagX * 1e-3, m.MagY * 1e-3, m.MagZ * 1e-3
        k = self.config.max_mag_gauss
        if not (-k < mx < k and -k < my < k and -k < mz < k) or (mx == 0 and my == 0 and mz == 0):
            return self._reject("MAG.absurd")
        self._mag = (mx, my, mz)  # rides on the next IMU sample, as RAW_IMU's field does
        t = _time_s(m)
        self._t_mag = t if t is not None else math.nan
        return _EMPTY

    def _arsp(self, m):
        i = getattr(m, "I", 0)
        if i not in (0, 1):
            return self._ignore("ARSP.other_instance")
        t = _time_s(m)
        d = getattr(m, "DiffPress", None)
        if t is None or d is None:
            return _EMPTY
        pri = getattr(m, "Pri", None)
        if pri in (0, 1):
            self._arsp_pri = pri
        cal = self.airspeed_cal
        q = None
        if getattr(m, "H", 1) == 0:
            self._reject("ARSP.unhealthy")
        elif getattr(m, "U", 1) == 0 and self.config.airspeed != "on":
            self._ignore("ARSP.not_in_use")  # ARSPD_USE=0 (or 2 with throttle): the autopilot's EKF does not fuse it either
        elif cal.calibrating(i, t):
            self._reject("ARSP.pitot_calibrating")
        elif cal.usable(i):
            eas = getattr(m, "Airspeed", None)
            q = cal.q_ardupilot(i, d) if eas is None else cal.q_from_eas(i, eas, d)
        self._arsp_last[i] = (t, q, d)
        return _EMPTY

    def _baro(self, m):
        if getattr(m, "I", 0):
            return self._ignore("BARO.other_instance")
        t = _time_s(m)
        p = getattr(m, "Press", None)
        if t is None or p is None:
            return self._reject("BARO.no_field")
        c = self.config
        if not (c.min_static_pa < p < c.max_static_pa):
            return self._reject("BARO.absurd")
        code = self.tb.stamp("BARO", t)
        if code != NEW:
            return self._reject("BARO.duplicate" if code == 1 else "BARO.reordered")
        temp = getattr(m, "Temp", None)
        if temp is not None and not (-80.0 < temp < 150.0):
            temp = None
        diff = None
        pri = self._arsp_pri if self._arsp_pri is not None else self.airspeed_cal.primary
        rec = self._arsp_last.get(pri)
        if rec is not None and c.airspeed != "off" and (self.fixed_wing or c.airspeed == "on"):
            td, d, raw = rec
            if d is not None and abs(t - td) < 0.5:
                if not (c.min_diff_pa < d < c.max_diff_pa):
                    self._reject("ARSP.diff_implausible")
                elif raw != 0.0 or self._diff_seen:
                    self._diff_seen = True
                    diff = d
        self.accepted["pressure"] += 1
        return [PressureSample(t, p, diff, temp, self.tb.boot)]

    def _gpa_msg(self, m):
        if getattr(m, "I", 0):
            return _EMPTY
        self._gpa = (getattr(m, "HAcc", None), getattr(m, "VAcc", None), getattr(m, "SAcc", None))
        return _EMPTY

    def _gps(self, m):
        if getattr(m, "I", 0):
            return _EMPTY  # a second receiver (newer logs: instance field)
        tu = getattr(m, "TimeUS", None)
        t = tu * 1e-6 if tu is not None else (m.T * 1e-3 if getattr(m, "T", None) is not None else None)
        if t is None:
            return self._reject("GPS.no_time")
        key = (getattr(m, "GWk", getattr(m, "Week", 0)), getattr(m, "GMS", getattr(m, "TimeMS", 0)), m.Lat, m.Lng, m.Alt)
        if key == self._last_gps:
            return self._reject("GPS.duplicate")
        self._last_gps = key
        fix = int(m.Status)
        lat, lon, alt = m.Lat, m.Lng, m.Alt
        spd, crs = m.Spd, m.GCrs
        if fix >= 2 and not (-90.0 <= lat <= 90.0 and -180.0 <= lon <= 180.0 and -1000.0 < alt < 50000.0 and 0.0 <= spd < 300.0 and -360.0 <= crs <= 720.0):
            return self._reject("GPS.absurd")
        tt = self.tb.aux(t)
        if tt is None:
            return self._reject("GPS.no_clock")
        h = v = s = None
        if self._gpa is not None:
            h, v, s = self._gpa
            h = h if h and h > 0 else None
            v = v if v and v > 0 else None
            s = s if s and s > 0 else None
            self._gpa = None
        course = (crs % 360.0) * DEG_RAD
        sats = getattr(m, "NSats", None)
        self.accepted["gps"] += 1
        if fix >= 3:
            self.gps_alt_m = alt
        return [GpsFix(tt, fix, lat, lon, alt, spd, course, h, v, s, sats, self.tb.boot, self.autopilot_params.gps.delay_s,
                       self.autopilot_params.antenna.fix_offset())]

    # --------------------------------------------------------- references

    def _ref_time(self, m):
        t = _time_s(m)
        return self.tb.aux(t) if t is not None else self.tb.now

    def _att(self, m):
        t = self._ref_time(m)
        if t is None:
            return _EMPTY
        self.accepted["reference"] += 1
        return [Reference(t, "autopilot", m.Roll * DEG_RAD, m.Pitch * DEG_RAD, wrap_pi(m.Yaw * DEG_RAD), boot=self.tb.boot)]

    def _ahr2(self, m):
        t = self._ref_time(m)
        if t is None:
            return _EMPTY
        lat, lon = getattr(m, "Lat", 0.0), getattr(m, "Lng", 0.0)
        # 0 is how ArduPilot says "not known yet" (before the EKF origin is set): no value, counted
        has = not self.no_position(lat, lon)
        has_alt = has and m.Alt != 0.0
        if not has:
            self._ignore("AHR2.no_position")
        elif not has_alt:
            self._ignore("AHR2.no_altitude")
        self.accepted["reference"] += 1
        return [Reference(t, "autopilot2", m.Roll * DEG_RAD, m.Pitch * DEG_RAD, wrap_pi(m.Yaw * DEG_RAD),
                          lat if has else None, lon if has else None, self.msl_or_none("AHR2", m.Alt) if has_alt else None,
                          boot=self.tb.boot)]

    def _pos(self, m):
        t = self._ref_time(m)
        if t is None:
            return _EMPTY
        if self.no_position(m.Lat, m.Lng):
            return self._ignore("POS.no_position")
        if m.Alt == 0.0:
            self._ignore("POS.no_altitude")
        self.accepted["reference"] += 1
        return [Reference(t, "autopilot", lat_deg=m.Lat, lon_deg=m.Lng,
                          alt_m=self.msl_or_none("POS", m.Alt) if m.Alt != 0.0 else None,
                          boot=self.tb.boot)]

    def _wind(self, m):
        if getattr(m, "C", 0):
            return _EMPTY  # EKF core 0 only
        t = self._ref_time(m)
        wn, we = getattr(m, "VWN", None), getattr(m, "VWE", None)
        if t is None or wn is None or we is None:
            return _EMPTY
        self.accepted["reference"] += 1
        return [Reference(t, "autopilot", wind_north_mps=wn, wind_east_mps=we, boot=self.tb.boot)]
