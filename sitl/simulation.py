"""The simulated flight: aircraft + atmosphere + wind + autopilot + sensors.

``Simulation(params, seed).step()`` advances one physics step (RK4 at
``physics_rate_hz``, default 100 Hz) and leaves the true state at the new
time in ``sim.truth``. Sensors are read on demand at any time inside the last
step (``imu_reading`` interpolates the truth linearly between the two step
ends, so a 1 kHz IMU does not need 1 kHz physics); the GPS receiver runs its
own 5 Hz clock inside ``step`` and delivers, at each tick, a fix of the
state ``gps_lag_s`` earlier (invisible in the message, as on a real link).
The Earth field is the WMM plus a seeded local anomaly
(:func:`draw_field_anomaly`), so no estimator's field model is exact.

Randomness: one ``random.Random`` per subsystem, seeded from
``"mavekf-sitl:<seed>:<name>"`` (Python's string seeding is SHA-512 based and
platform independent): same seed, same flight, same bytes.
"""

from __future__ import annotations

import math
import random
from collections import deque

from .aircraft import Aircraft, euler_from_quat, quat_from_euler, rot_body_to_ned
from .atmosphere import Atmosphere
from .autopilot import Autopilot
from .faults import FaultSet
from .mission import Guidance
from .parameters import G0, RHO0, MagneticFieldParams, SimParams
from .sensors import Barometer, CompassRead, Gps, Imu, Magnetometer, Pitot, SensorUnit, Thermal
from .wind import Wind

WGS84_A = 6378137.0
WGS84_E2 = 6.69437999014e-3


def earth_field_ned(lat_deg: float, lon_deg: float, alt_m: float, epoch_unix_s: float) -> tuple:
    """Local field (north, east, down) in gauss from the WMM (pygeomag).
    Falls back to the WMM2025 value at the default site if pygeomag is absent."""
    year = 1970.0 + epoch_unix_s / (365.2425 * 86400.0)
    try:
        from pygeomag import GeoMag

        r = GeoMag().calculate(glat=lat_deg, glon=lon_deg, alt=alt_m / 1000.0, time=year,
                               allow_date_outside_lifespan=True)
        return (r.x * 1e-5, r.y * 1e-5, r.z * 1e-5)
    except Exception:  # pragma: no cover - documented fixed values (34.03 N 108.76 E, 2025.5)
        return (0.317205, -0.022541, 0.421397)


def deviate_field(b_ned: tuple, d_decl_rad: float, d_incl_rad: float, d_intensity: float) -> tuple:
    """The field ``b_ned`` with its declination and inclination moved by the
    given angles and its intensity scaled by (1 + ``d_intensity``)."""
    bn, be, bd = b_ned
    h = math.hypot(bn, be)
    f = math.hypot(h, bd) * (1.0 + d_intensity)
    decl = math.atan2(be, bn) + d_decl_rad
    incl = math.atan2(bd, h) + d_incl_rad
    return (f * math.cos(incl) * math.cos(decl), f * math.cos(incl) * math.sin(decl), f * math.sin(incl))


def draw_field_anomaly(p: MagneticFieldParams, rng: random.Random) -> tuple:
    """(Δdeclination rad, Δinclination rad, Δintensity): each a random sign
    times a magnitude uniform in [0.5, 1.5] × its scale."""
    def one(scale: float) -> float:
        return rng.choice((-1.0, 1.0)) * rng.uniform(0.5, 1.5) * scale
    return (math.radians(one(p.declination_deg)), math.radians(one(p.inclination_deg)), one(p.intensity))


class Truth:
    """The true state at one instant (SI, radians, NED)."""

    __slots__ = ("t_us", "t", "pn", "pe", "h", "lat", "lon", "roll", "pitch", "yaw", "quat",
                 "vn", "ve", "vd", "p", "q", "r", "sf", "va", "alpha", "beta", "wind", "phase",
                 "mag_body", "air_c", "die_c", "pressure", "qbar", "rho", "ctrl", "course", "vg")

    def as_dict(self) -> dict:
        return {k: getattr(self, k) for k in self.__slots__}


class Simulation:
    def __init__(self, params: SimParams | None = None, seed: int = 1, faults: FaultSet | None = None,
                 duration: float | None = None):
        p = params or SimParams()
        self.p = p
        self.seed = seed
        self.faults = faults or FaultSet()
        m = p.mission
        self.duration = m.duration_s if duration is None else float(duration)
        rng = lambda name: random.Random(f"mavekf-sitl:{seed}:{name}")  # noqa: E731
        self.atm = Atmosphere(p.atmosphere)
        self.wind = Wind(p.wind, rng("wind"))
        self.ac = Aircraft(p.aircraft)
        self.dt_us = int(round(1e6 / p.physics_rate_hz))
        self.dt = self.dt_us * 1e-6
        self.t_us = 0
        # geodesy: flat earth about home with WGS84 radii
        self.lat0, self.lon0 = math.radians(m.home_lat_deg), math.radians(m.home_lon_deg)
        s = math.sin(self.lat0)
        den = 1.0 - WGS84_E2 * s * s
        self.r_merid = WGS84_A * (1.0 - WGS84_E2) / den ** 1.5
        self.r_prime = WGS84_A / math.sqrt(den)
        self.b_wmm = earth_field_ned(m.home_lat_deg, m.home_lon_deg, m.start_alt_m, m.epoch_unix_s)
        self.field_anomaly = draw_field_anomaly(p.geomag, rng("field"))
        """(Δdeclination rad, Δinclination rad, Δintensity) of the true field from the WMM."""
        self.b_ned = deviate_field(self.b_wmm, *self.field_anomaly)
        # trim and initial state
        h0 = m.start_alt_m
        rho0 = self.atm.density(h0, 0.0)
        alpha, de, thr = self.ac.trim(m.airspeed, rho0)
        chi0 = math.radians(m.start_course_deg)
        quat = quat_from_euler(0.0, alpha, chi0)
        R = rot_body_to_ned(*quat)
        wn, we, wd = self.wind.steady
        # trimmed against the air it is in, gust included: the wind starts in
        # its stationary state, and leaving the gust out would hit the aircraft
        # with a sharp-edged gust at t = 0 (±1 g or more on some seeds)
        gb = self.wind.gust_b
        wb = [R[0][i] * wn + R[1][i] * we + R[2][i] * wd + gb[i] for i in range(3)]
        u = m.airspeed * math.cos(alpha) + wb[0]
        v = wb[1]
        w = m.airspeed * math.sin(alpha) + wb[2]
        self.x = [0.0, 0.0, -h0, u, v, w, *quat, 0.0, 0.0, 0.0]
        self.ctrl = (de, 0.0, thr)
        pa = p.aircraft
        # throttle per m/s of climb: extra thrust m g / Va over dT/dδt = ρ S_prop C_prop k² δt
        climb_ff = pa.mass * G0 / m.airspeed / (rho0 * pa.s_prop * pa.c_prop * pa.k_motor ** 2 * thr)
        self.autopilot = Autopilot(p.gains, de, thr, alpha, pa.elevon_max, climb_ff)
        self.guidance = Guidance(m, p.gains, self.duration)
        self.va_meas = m.airspeed
        # temperatures, sensors
        sp = p.sensors
        air0 = self.atm.temperature_k(h0, 0.0) - 273.15
        self.thermal = Thermal(air0, sp.imu_self_heating_c, sp.imu_thermal_tau_s)
        self.thermal_baro = Thermal(air0, sp.baro_self_heating_c, sp.imu_thermal_tau_s)
        die0 = self.thermal.t_c
        ideal = p.ideal_sensors
        self.unit = SensorUnit() if ideal else SensorUnit.draw(sp, rng("unit"))
        self.unit2 = SensorUnit() if ideal else SensorUnit.draw(sp, rng("unit2"))
        self.imu = Imu(sp, self.unit, rng("imu"), die0, ideal)
        self.imu2 = Imu(sp, self.unit2, rng("imu2"), die0, ideal)
        self.mag = Magnetometer(sp, self.unit, rng("mag"), ideal)
        self.mag2 = Magnetometer(sp, self.unit2, rng("mag2"), ideal)
        self.compass = CompassRead(sp.compass_read_hz)
        self.compass2 = CompassRead(sp.compass_read_hz)
        # the motion in the IMU messages is that of the INS filters' delay ago (SensorParams.ins_filter_hz)
        fc = sp.ins_filter_hz
        self.ins_delay_us = int(round(math.sqrt(2.0) / (2.0 * math.pi * fc) * 1e6)) if fc > 0 else 0
        tr, tp = (math.radians(a) for a in sp.board_trim_deg)
        # body -> board: the transpose of the board's attitude (roll tr, pitch tp) on the airframe
        self.to_board = tuple(zip(*rot_body_to_ned(*quat_from_euler(tr, tp, 0.0)))) if (tr or tp) else None
        self.truths: deque = deque(maxlen=self.ins_delay_us // self.dt_us + 3)
        self.baro = Barometer(sp, self.unit, rng("baro"), ideal)
        self.pitot = Pitot(sp, self.unit, rng("pitot"), self.thermal_baro.t_c, ideal)
        self.pitot_gain = (2.0 / RHO0) / sp.arspd_ratio
        self.pitot_blockage = 1.0
        """Set by the pitot_blockage fault: the fraction of the pressure still reaching the sensor."""
        self.gps = Gps(sp, rng("gps"), ideal, acc_rng=rng("gps_accuracy"))
        self.fault_rng = rng("faults")
        self.gps_period_us = int(round(1e6 / sp.gps_rate_hz))
        self.next_gps_us = 0
        self.gps_fix = None
        lat_steps = int(round(sp.gps_lag_s / self.dt))
        self.history = deque(maxlen=lat_steps + 1)
        self.shock_t0 = None
        self.truth = None
        self._evaluate()
        self.truths.append(self.truth)
        self._gps_tick()

    # ------------------------------------------------------------------
    @property
    def t(self) -> float:
        return self.t_us * 1e-6

    @property
    def done(self) -> bool:
        return self.t_us >= int(round(self.duration * 1e6))

    def _apply_faults(self, t: float):
        fs = self.faults
        if not fs:
            return
        self.gps.outage = fs.active("gps_outage", t) is not None
        f = fs.active("gps_jump", t)
        self.gps.jump = (f.value * math.sqrt(0.5), f.value * math.sqrt(0.5)) if f else (0.0, 0.0)
        f = fs.active("mag_disturbance", t)
        self.mag.disturb_rad = self.mag2.disturb_rad = math.radians(f.value) if f else 0.0
        extra = 0.0
        for f in fs.of("temperature_swing"):
            if t >= f.start:
                extra += f.value * f.fraction(t)
        self.thermal.extra_c = self.thermal_baro.extra_c = extra
        low = 0.0
        for f in fs.of("pitot_blockage"):
            if t >= f.start:
                low += f.value * f.fraction(t)
        # the airspeed the probe indicates is `low` too low: its pressure by (1 - low)²
        self.pitot_blockage = max(0.0, 1.0 - low) ** 2
        f = fs.active("accel_saturation", t)
        if f:
            fr = f.fraction(t)
            self.wind.extra_ned = (0.0, 0.0, -0.5 * f.value * (1.0 - math.cos(2.0 * math.pi * fr)))
            tau = t - f.start
            if tau < 0.2:
                a = 25.0 * G0 * math.exp(-tau / 0.08) * math.cos(2.0 * math.pi * 30.0 * tau)
                self.imu.shock = self.imu2.shock = (0.4 * a, 0.2 * a, -a)
            else:
                self.imu.shock = self.imu2.shock = (0.0, 0.0, 0.0)
        else:
            self.wind.extra_ned = (0.0, 0.0, 0.0)
            self.imu.shock = self.imu2.shock = (0.0, 0.0, 0.0)

    def _evaluate(self):
        """Controls, forces and the truth snapshot at the current time."""
        x = self.x
        t = self.t
        self._apply_faults(t)
        e0, e1, e2, e3 = x[6], x[7], x[8], x[9]
        R = rot_body_to_ned(e0, e1, e2, e3)
        gu, gv, gw = self.wind.gust_b
        sn, se, sd = self.wind.steady
        xn, xe, xd = self.wind.extra_ned
        wn = sn + R[0][0] * gu + R[0][1] * gv + R[0][2] * gw + xn
        we = se + R[1][0] * gu + R[1][1] * gv + R[1][2] * gw + xe
        wd = sd + R[2][0] * gu + R[2][1] * gv + R[2][2] * gw + xd
        u, v, w = x[3], x[4], x[5]
        vn = R[0][0] * u + R[0][1] * v + R[0][2] * w
        ve = R[1][0] * u + R[1][1] * v + R[1][2] * w
        vd = R[2][0] * u + R[2][1] * v + R[2][2] * w
        h = -x[2]
        phi, theta, psi = euler_from_quat(e0, e1, e2, e3)
        chi = math.atan2(ve, vn)
        vg = math.hypot(vn, ve)
        ph, chi_c, ff, h_c, mc, ms, va_c = self.guidance.command(t, x[0], x[1], h, chi, vg, self.va_meas)
        de, da, thr, _, _ = self.autopilot.control(self.dt, phi, theta, x[10], x[11], x[12], chi, chi_c, ff,
                                                   h, -vd, h_c, mc, ms, self.va_meas, va_c)
        self.ctrl = (de, da, thr)
        rho = self.atm.density(h, t)
        self.wind_ned = (wn, we, wd)
        self.rho = rho
        k1, extra = self.ac.deriv(x, de, da, thr, wn, we, wd, rho, want_extra=True)
        self.k1 = k1
        sfx, sfy, sfz, va, alpha, beta = extra
        self.va_meas = va
        T = Truth()
        T.t_us, T.t = self.t_us, t
        T.pn, T.pe, T.h = x[0], x[1], h
        T.lat = math.degrees(self.lat0 + x[0] / self.r_merid)
        T.lon = math.degrees(self.lon0 + x[1] / (self.r_prime * math.cos(self.lat0)))
        T.roll, T.pitch, T.yaw = phi, theta, psi
        T.quat = (e0, e1, e2, e3)
        T.vn, T.ve, T.vd = vn, ve, vd
        T.p, T.q, T.r = x[10], x[11], x[12]
        T.sf = (sfx, sfy, sfz)
        T.va, T.alpha, T.beta = va, alpha, beta
        T.wind = (wn, we, wd)
        T.phase = ph
        bn, be, bd = self.b_ned
        T.mag_body = (R[0][0] * bn + R[1][0] * be + R[2][0] * bd,
                      R[0][1] * bn + R[1][1] * be + R[2][1] * bd,
                      R[0][2] * bn + R[1][2] * be + R[2][2] * bd)
        T.air_c = self.atm.temperature_k(h, t) - 273.15
        T.die_c = self.thermal.t_c + self.thermal.extra_c
        T.pressure = self.atm.pressure(h, t)
        T.qbar = 0.5 * rho * va * va
        T.rho = rho
        T.ctrl = self.ctrl
        T.course = chi
        T.vg = vg
        self.truth = T
        ar = self.p.sensors.gps_antenna_m
        if ar[0] or ar[1] or ar[2]:
            # the antenna's place and motion (SensorParams.gps_antenna_m): p + R r, v + R (ω × r)
            r0, r1, r2 = ar
            wp, wq, wr = x[10], x[11], x[12]
            c = (wq * r2 - wr * r1, wr * r0 - wp * r2, wp * r1 - wq * r0)
            a = [R[i][0] * r0 + R[i][1] * r1 + R[i][2] * r2 for i in range(3)]
            b = [R[i][0] * c[0] + R[i][1] * c[1] + R[i][2] * c[2] for i in range(3)]
            self.history.append((self.t_us, x[0] + a[0], x[1] + a[1], h - a[2], vn + b[0], ve + b[1], vd + b[2]))
        else:
            self.history.append((self.t_us, x[0], x[1], h, vn, ve, vd))

    def _gps_tick(self):
        while self.t_us >= self.next_gps_us:
            old = self.history[0]
            self.gps_fix = self.gps.fix(self.t_us, *old[1:])
            self.next_gps_us += self.gps_period_us

    def step(self):
        """Advance one physics step."""
        self.x = self.ac.rk4(self.x, self.k1, self.dt, self.ctrl, self.wind_ned, self.rho)
        self.t_us += self.dt_us
        self.wind.step(self.va_meas, self.dt)
        air = self.atm.temperature_k(-self.x[2], self.t) - 273.15
        self.thermal.step(air, self.dt)
        self.thermal_baro.step(air, self.dt)
        self._evaluate()
        self.truths.append(self.truth)
        self._gps_tick()

    # ------------------------------------------------------------------ sensors
    def _interp(self, t_us: int):
        """(specific force, body rates, body field, die temperature) at t_us:
        linear between the two remembered steps around it (the newest at or
        after the last, the oldest before the first)."""
        h = self.truths
        i = len(h) - 1
        while i > 0 and h[i - 1].t_us > t_us:
            i -= 1
        b = h[i]
        if i == 0 or t_us >= b.t_us or b.t_us == h[i - 1].t_us:
            return b.sf, (b.p, b.q, b.r), b.mag_body, b.die_c
        a = h[i - 1]
        f = (t_us - a.t_us) / (b.t_us - a.t_us)
        g = 1.0 - f
        sf = tuple(g * x + f * y for x, y in zip(a.sf, b.sf))
        w = (g * a.p + f * b.p, g * a.q + f * b.q, g * a.r + f * b.r)
        mb = tuple(g * x + f * y for x, y in zip(a.mag_body, b.mag_body))
        return sf, w, mb, g * a.die_c + f * b.die_c

    def imu_reading(self, t_us: int, second: bool = False):
        """(accel m/s², gyro rad/s, mag gauss, die temperature °C) at t_us in the last step:
        the motion of the INS filters' delay before t_us, the compass's last read."""
        sf, w, mb, die = self._interp(t_us)
        if self.ins_delay_us:
            sf, w, _, _ = self._interp(t_us - self.ins_delay_us)
        m = self.to_board
        if m is not None:  # the sensors sit on the board, tilted on the airframe by its trim
            sf, w, mb = (tuple(r[0] * v[0] + r[1] * v[1] + r[2] * v[2] for r in m) for v in (sf, w, mb))
        imu, mag, compass = (self.imu2, self.mag2, self.compass2) if second else (self.imu, self.mag, self.compass)
        acc, gyr = imu.sample(t_us * 1e-6, sf, w, die)
        noise = 0.0 if self.p.ideal_sensors else self.fault_rng.gauss(0.0, self.p.sensors.temp_sensor_noise_c)
        return acc, gyr, compass.sample(t_us, mag.sample(mb)), die + noise

    def baro_reading(self):
        """(static Pa, baro temperature °C, differential Pa, pitot temperature °C)."""
        T = self.truth
        die = self.thermal_baro.t_c + self.thermal_baro.extra_c
        ps, tb = self.baro.sample(T.pressure, die)
        # ArduPilot's convention (parameters.SensorParams.arspd_ratio): the reported
        # Δp is EAS²/ARSPD_RATIO = ½ρVa² · (2/ρ0) / ARSPD_RATIO
        dp = self.pitot.sample(T.qbar * self.pitot_gain * self.pitot_blockage, die)
        return ps, tb, dp, die
