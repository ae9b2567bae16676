"""PX4 ULog topics → SI samples (the ULog twin of ``mavlink_to_si`` and ``dataflash_to_si``).

uORB topics are already in SI units (PX4 msg/*.msg), in PX4's body frame FRD
(x forward, y right, z down: ours) and NED; times are µs on the autopilot's
clock (``timestamp``). What is used:

=======================  ============================================  =====================
topic                    fields                                        to
=======================  ============================================  =====================
sensor_combined          gyro_rad[3] rad/s, accelerometer_m_s2[3]      ImuSample (at rest
                         m/s² (calibrated, body FRD)                   az ≈ -9.8)
vehicle_magnetometer     magnetometer_ga[3] gauss (calibrated, body)   on the next IMU sample
vehicle_air_data         baro_pressure_pa, baro_temp_celcius           PressureSample
differential_pressure    differential_pressure_pa (raw Δp; older:      PressureSample.diff_pa
                         differential_pressure_raw_pa), temperature    = q (see below)
vehicle_gps_position     latitude_deg / longitude_deg / altitude_msl_m GpsFix (older logs: lat,
(sensor_gps if absent)   (older: lat, lon 1e-7 deg, alt mm), vel_m_s,  lon, alt integers)
                         cog_rad, fix_type, eph, epv, s_variance_m_s,
                         satellites_used
vehicle_attitude         q[4] (w, x, y, z: body FRD → NED)             Reference "autopilot"
vehicle_global_position  lat, lon deg, alt m AMSL                      Reference "autopilot"
vehicle_local_position   vx, vy, vz m/s NED (when v_xy_valid)          Reference "autopilot"
wind (wind_estimate)     windspeed_north, windspeed_east m/s           Reference "autopilot"
airspeed_validated       true_airspeed_m_s                             Reference "autopilot"
vehicle_status           vehicle_type (2 = fixed wing), is_vtol        vehicle kind
parameters               MAV_TYPE (1, 19-25: fixed wing), ASPD_SCALE_1, vehicle kind, airspeed
                         SENS_DPRES_OFF                                calibration
=======================  ============================================  =====================

Instance 0 of each topic is used; others are counted in ``ignored``.
Airspeed: PX4's differential-pressure driver reports the raw Δp; the
dynamic pressure is ``q = ASPD_SCALE_1² · (Δp − SENS_DPRES_OFF)``
(:class:`~mavekf.decode.airspeed_calibration.AirspeedCalibration`), used
only on a fixed wing (or with ``[input] airspeed = "on"``).
"""

from __future__ import annotations

import math

from mavekf.constants import wrap_pi
from mavekf.decode.mavlink_to_si import FIXED_WING_TYPES
from mavekf.decode.timebase import NEW, LogDecoder
from mavekf.samples import GpsFix, ImuSample, PressureSample, Reference

_EMPTY = ()
_V3 = ("[0]", "[1]", "[2]")

ULOG_FIELDS = {
    "sensor_combined": ("timestamp", *(f"gyro_rad{i}" for i in _V3), *(f"accelerometer_m_s2{i}" for i in _V3)),
    "vehicle_magnetometer": ("timestamp", *(f"magnetometer_ga{i}" for i in _V3)),
    "vehicle_air_data": ("timestamp", "baro_pressure_pa", "baro_temp_celcius"),
    "differential_pressure": ("timestamp", "differential_pressure_pa", "differential_pressure_raw_pa", "temperature"),
    "vehicle_gps_position": ("timestamp", "latitude_deg", "longitude_deg", "altitude_msl_m", "lat", "lon", "alt",
                             "vel_m_s", "cog_rad", "fix_type", "eph", "epv", "s_variance_m_s", "satellites_used"),
    "vehicle_attitude": ("timestamp", "q[0]", "q[1]", "q[2]", "q[3]"),
    "vehicle_global_position": ("timestamp", "lat", "lon", "alt"),
    "vehicle_local_position": ("timestamp", "vx", "vy", "vz", "v_xy_valid"),
    "wind": ("timestamp", "windspeed_north", "windspeed_east"),
    "airspeed_validated": ("timestamp", "true_airspeed_m_s"),
    "vehicle_status": ("timestamp", "vehicle_type", "is_vtol"),
}
ULOG_FIELDS["sensor_gps"] = ULOG_FIELDS["vehicle_gps_position"]
ULOG_FIELDS["wind_estimate"] = ULOG_FIELDS["wind"]
ULOG_FALLBACKS = {"sensor_gps": "vehicle_gps_position", "wind_estimate": "wind"}
"""Older or alternative topics, read only when the preferred one is not in the log."""

PX4_VEHICLE_TYPE_FIXED_WING = 2


def quaternion_to_euler(w: float, x: float, y: float, z: float) -> tuple:
    """Roll, pitch, yaw (rad, ZYX) of the body-to-NED rotation ``q = (w, x, y, z)``."""
    roll = math.atan2(2.0 * (w * x + y * z), 1.0 - 2.0 * (x * x + y * y))
    s = 2.0 * (w * y - z * x)
    pitch = math.asin(max(-1.0, min(1.0, s)))
    yaw = math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))
    return roll, pitch, yaw


class UlogDecoder(LogDecoder):
    """ULog records (:class:`~mavekf.link.ulog_source.UlogRecord`) → samples; the same
    duck type as ``MavlinkDecoder`` and ``DataflashDecoder``."""

    def __init__(self, config=None):
        self._start(config)
        self._diff = None  # (time, q Pa, raw Δp Pa) of the latest differential pressure
        self._last_gps = None
        self._dispatch = {
            "sensor_combined": self._imu, "vehicle_magnetometer": self._mag_msg, "vehicle_air_data": self._baro,
            "differential_pressure": self._diff_msg, "vehicle_gps_position": self._gps, "sensor_gps": self._gps,
            "vehicle_attitude": self._attitude, "vehicle_global_position": self._global_position,
            "vehicle_local_position": self._local_position, "wind": self._wind, "wind_estimate": self._wind,
            "airspeed_validated": self._airspeed, "vehicle_status": self._status, "parameter": self._parameter,
        }
        self.message_types = frozenset(self._dispatch)
        """The topics this decoder reads (plus ``parameter`` records)."""

    def feed(self, rec):
        h = self._dispatch.get(rec.topic)
        if h is None:
            return _EMPTY
        if rec.instance:
            return self._ignore(f"{rec.topic}.other_instance")
        self.received[rec.topic] = self.received.get(rec.topic, 0) + 1
        return h(rec.fields, rec.timestamp_us * 1e-6)

    # ------------------------------------------------------------ vehicle

    def _set_vehicle(self, fixed_wing: bool, why: str) -> None:
        if self.vehicle is None or fixed_wing != self.fixed_wing:
            self.vehicle = "PX4 fixed wing" if fixed_wing else "PX4"
            self.fixed_wing = fixed_wing
            self.events.append(("vehicle", f"vehicle: {why} ({'fixed wing: airspeed sensor may be used' if fixed_wing else 'not a fixed wing: no airspeed'})"))

    def _parameter(self, f, t):
        name, value = f["name"], f["value"]
        if name == "MAV_TYPE":
            self._set_vehicle(int(value) in FIXED_WING_TYPES, f"MAV_TYPE={int(value)}")
        elif name == "MAV_SYS_ID":
            self.sysid = int(value)
        else:
            self.autopilot_params.param(name, value)
        return _EMPTY

    def _status(self, f, t):
        vt = f.get("vehicle_type")
        if vt is not None and (self.vehicle is None or bool(f.get("is_vtol"))):
            # a VTOL reports rotary wing while hovering: MAV_TYPE (a parameter) says what it is
            if not f.get("is_vtol"):
                self._set_vehicle(int(vt) == PX4_VEHICLE_TYPE_FIXED_WING, f"vehicle_type {int(vt)}")
            elif not self.fixed_wing:
                self._set_vehicle(True, "VTOL")
        return _EMPTY

    # ------------------------------------------------------------ sensors

    def _imu(self, f, t):
        try:
            gx, gy, gz = f["gyro_rad[0]"], f["gyro_rad[1]"], f["gyro_rad[2]"]
            ax, ay, az = f["accelerometer_m_s2[0]"], f["accelerometer_m_s2[1]"], f["accelerometer_m_s2[2]"]
        except KeyError:
            return self._reject("sensor_combined.no_field")
        c = self.config
        a, g = c.max_accel_mps2, c.max_rate_rps
        if not (-a < ax < a and -a < ay < a and -a < az < a and -g < gx < g and -g < gy < g and -g < gz < g):
            bad = not all(math.isfinite(v) for v in (gx, gy, gz, ax, ay, az))
            return self._reject("sensor_combined.nonfinite" if bad else "sensor_combined.absurd")
        code = self.tb.stamp("IMU", t)
        if code != NEW:
            return self._reject("sensor_combined.duplicate" if code == 1 else
                                ("sensor_combined.reordered" if code == 2 else "sensor_combined.time_suspect"))
        mag, self._mag = self._mag, None
        age = self._mag_age.sampled(t - self._t_mag) if mag is not None else 0.0  # PX4 publishes each sample as read
        t, age, self.imu_delay_s = self._imu_delay.stamp(t, age, False)  # unfiltered unless configured (imu_delay.py)
        self.accepted["imu"] += 1
        return [ImuSample(t, gx, gy, gz, ax, ay, az, mag, None, self.tb.boot, age)]

    def _mag_msg(self, f, t):
        try:
            m = (f["magnetometer_ga[0]"], f["magnetometer_ga[1]"], f["magnetometer_ga[2]"])
        except KeyError:
            return self._reject("vehicle_magnetometer.no_field")
        k = self.config.max_mag_gauss
        if not all(-k < v < k for v in m) or m == (0.0, 0.0, 0.0):
            return self._reject("vehicle_magnetometer.absurd")
        self._mag = m  # rides on the next IMU sample, as RAW_IMU's field does
        self._t_mag = t
        return _EMPTY

    def _diff_msg(self, f, t):
        dp = f.get("differential_pressure_pa", f.get("differential_pressure_raw_pa"))
        if dp is None or not math.isfinite(dp):
            return self._reject("differential_pressure.no_field")
        self._diff = (t, self.airspeed_cal.q_px4(dp), dp)
        return _EMPTY

    def _baro(self, f, t):
        p = f.get("baro_pressure_pa")
        c = self.config
        if p is None or not (c.min_static_pa < p < c.max_static_pa):
            return self._reject("vehicle_air_data.absurd")
        code = self.tb.stamp("BARO", t)
        if code != NEW:
            return self._reject("vehicle_air_data.duplicate" if code == 1 else "vehicle_air_data.reordered")
        temp = f.get("baro_temp_celcius")
        if temp is not None and not (-80.0 < temp < 150.0):
            temp = None
        diff = None
        if self._diff is not None and c.airspeed != "off" and (self.fixed_wing or c.airspeed == "on"):
            td, q, raw = self._diff
            if abs(t - td) < 0.5:
                if not (c.min_diff_pa < q < c.max_diff_pa):
                    self._reject("differential_pressure.implausible")
                elif raw != 0.0 or self._diff_seen:
                    self._diff_seen = True
                    diff = q
        self.accepted["pressure"] += 1
        return [PressureSample(t, p, diff, temp, self.tb.boot)]

    def _gps(self, f, t):
        if "latitude_deg" in f:
            lat, lon, alt = f["latitude_deg"], f["longitude_deg"], f["altitude_msl_m"]
        elif "lat" in f:
            lat, lon, alt = f["lat"] * 1e-7, f["lon"] * 1e-7, f["alt"] * 1e-3
        else:
            return self._reject("vehicle_gps_position.no_field")
        fix = int(f.get("fix_type", 0))
        spd, crs = f.get("vel_m_s", math.nan), f.get("cog_rad", math.nan)
        key = (fix, lat, lon, alt, spd, crs)
        if key == self._last_gps:
            return self._reject("vehicle_gps_position.duplicate")
        self._last_gps = key
        if fix >= 2 and not (-90.0 <= lat <= 90.0 and -180.0 <= lon <= 180.0 and -1000.0 < alt < 50000.0
                             and 0.0 <= spd < 300.0 and -7.0 <= crs <= 7.0):
            return self._reject("vehicle_gps_position.absurd")
        tt = self.tb.aux(t)
        if tt is None:
            return self._reject("vehicle_gps_position.no_clock")

        def positive(name):
            v = f.get(name)
            return v if v is not None and math.isfinite(v) and v > 0 else None

        sats = f.get("satellites_used")
        self.accepted["gps"] += 1
        if fix >= 3:
            self.gps_alt_m = alt
        return [GpsFix(tt, fix, lat, lon, alt, spd, crs % (2.0 * math.pi) if math.isfinite(crs) else crs,
                       positive("eph"), positive("epv"), positive("s_variance_m_s"),
                       int(sats) if sats is not None else None, self.tb.boot, self.autopilot_params.gps.delay_s,
                       self.autopilot_params.antenna.fix_offset())]

    # --------------------------------------------------------- references

    def _ref(self, ref):
        self.accepted["reference"] += 1
        return [ref]

    def _attitude(self, f, t):
        tt = self.tb.aux(t)
        q = (f.get("q[0]"), f.get("q[1]"), f.get("q[2]"), f.get("q[3]"))
        if tt is None or None in q or not all(math.isfinite(v) for v in q):
            return _EMPTY
        n = math.sqrt(sum(v * v for v in q))
        if not 0.9 < n < 1.1:
            return self._reject("vehicle_attitude.not_unit")
        r, p, y = quaternion_to_euler(*(v / n for v in q))
        return self._ref(Reference(tt, "autopilot", r, p, wrap_pi(y), boot=self.tb.boot))

    def _global_position(self, f, t):
        tt = self.tb.aux(t)
        lat, lon, alt = f.get("lat"), f.get("lon"), f.get("alt")
        if tt is None or lat is None or lon is None:
            return _EMPTY
        if self.no_position(lat, lon):
            return self._ignore("vehicle_global_position.no_position")
        return self._ref(Reference(tt, "autopilot", lat_deg=lat, lon_deg=lon,
                                   alt_m=self.msl_or_none("vehicle_global_position", alt), boot=self.tb.boot))

    def _local_position(self, f, t):
        tt = self.tb.aux(t)
        if tt is None or not f.get("v_xy_valid", True):
            return _EMPTY
        vn, ve, vd = f.get("vx"), f.get("vy"), f.get("vz")
        if vn is None or ve is None or not (math.isfinite(vn) and math.isfinite(ve)):
            return _EMPTY
        return self._ref(Reference(tt, "autopilot", vn_mps=vn, ve_mps=ve, vd_mps=vd, boot=self.tb.boot))

    def _wind(self, f, t):
        tt = self.tb.aux(t)
        wn, we = f.get("windspeed_north"), f.get("windspeed_east")
        if tt is None or wn is None or we is None or not (math.isfinite(wn) and math.isfinite(we)):
            return _EMPTY
        return self._ref(Reference(tt, "autopilot", wind_north_mps=wn, wind_east_mps=we, boot=self.tb.boot))

    def _airspeed(self, f, t):
        tt = self.tb.aux(t)
        v = f.get("true_airspeed_m_s")
        if tt is None or v is None or not math.isfinite(v):
            return _EMPTY
        return self._ref(Reference(tt, "autopilot", airspeed_mps=v, boot=self.tb.boot))
