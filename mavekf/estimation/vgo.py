"""The variable-gain-observer (VGO) baseline, behind the CascadedEKF API.

Reference: Guo et al., Control and Decision 35(10) 2020, §4 (the VGO they
compare against); docs/estimator.md §10; the complementary-filter form follows
Mahony, Hamel & Pflimlin, "Nonlinear complementary filters on the special
orthogonal group", IEEE TAC 53(5), 2008, reduced to Euler angles, and
Euston et al., "A complementary filter for attitude estimation of a
fixed-wing UAV", IROS 2008 (the centripetal correction).

Roll/pitch: Euler-angle kinematics driven by the gyro, corrected towards the
accelerometer tilt. The accelerometer reads ``ω × v − R g`` in steady flight,
so the centripetal term ``ω × v_b`` with ``v_b = Va [cosθ, 0, sinθ]`` is
removed first (Euston et al.); the tilt is then
``φ_a = atan2(−g_y, −g_z)``, ``θ_a = atan2(g_x, √(g_y² + g_z²))``. The gain is
scheduled on the body rates, ``k = k₀ / (1 + (|ω| / ω₀)²)``: manoeuvres,
where the steady-flight assumption fails, lower the trust in the
accelerometer.

Heading: gyro-propagated ψ corrected towards the tilt-compensated
magnetometer heading (or, without magnetometer, towards the heading the GPS
course and the wind estimate imply). Navigation: dead reckoning
``p' = Va e_ψ + w`` between fixes, blended towards each GPS position; the
wind low-passes ``V_gps − Va e_ψ``; altitude is the low-passed barometric
altitude (as in the paper, no bias correction).

It has no covariance: the ``*_sd`` fields of its estimate are ``nan``.
"""

from __future__ import annotations

import math
from typing import Optional

from mavekf.constants import wrap_pi
from mavekf.samples import Estimate, EstimatorHealth, GpsFix, ImuSample, PressureSample

from .attitude_stage import accel_tilt
from .bookkeeping import EstimatorBookkeeping
from .events import notice, warning
from .frontend import InputFrontEnd
from .magnetics import tilt_compensated_heading
from .navigation_stage import LocalFrame
from .settings import G0, EstimatorConfig

NAN = math.nan


class VGO(EstimatorBookkeeping):
    """Complementary attitude/heading observer with GPS dead reckoning."""

    def __init__(self, config: Optional[EstimatorConfig] = None):
        self.cfg = config if config is not None else EstimatorConfig()
        self._init_bookkeeping()
        # the cascade's input front-end (checks, timing, calibration, prefilter,
        # air data); every magnetometer reading used (the gain is per second)
        self.fe = InputFrontEnd(self.cfg, self._reject, self._event, self.reset_all,
                                use_mag=self.cfg.mode != "two_stage", mag_min_interval_s=0.0)
        self._setup()

    def set_vehicle(self, fixed_wing: bool) -> None:
        """A wing or not (see CascadedEKF.set_vehicle); VGO's model keeps
        the centripetal term, only the air-data validity follows."""
        self.fe.set_vehicle(fixed_wing)

    def _setup(self) -> None:
        c = self.cfg
        self.fe.restart()
        self.mag = self.fe.magnetics
        self._two_stage = c.mode == "two_stage"
        self._init = False
        self.phi = self.theta = self.psi = 0.0
        self._heading: Optional[str] = None  # None, "mag", "course"
        self._t: Optional[float] = None
        self._t_mag: Optional[float] = None
        self._p = self._q = self._r = 0.0
        self._alt = NAN
        self._climb = 0.0
        self._frame: Optional[LocalFrame] = None
        self._nav = False
        self._n = self._e = 0.0
        self._wn = self._we = 0.0
        self._vg = self._chi = NAN
        self._t_gps: Optional[float] = None
        self._gps_vn = self._gps_ve = 0.0

    @property
    def initialised(self) -> bool:
        return self._init

    def reset_all(self, reason: str) -> None:
        self.resets["all"] = self.resets.get("all", 0) + 1
        self._setup()
        self._event(warning("estimator_reset", f"VGO reset: {reason}", "all"))

    def _airspeed(self) -> float:
        if self._t is not None and self.fe.airspeed_fresh(self._t):
            return self.fe.tas_mps
        if self._nav and self._heading is not None:
            # along-heading component of V_gps − w
            return max(0.0, math.cos(self.psi) * (self._gps_vn - self._wn) + math.sin(self.psi) * (self._gps_ve - self._we))
        return self.cfg.air_data.default_airspeed_mps

    # ------------------------------------------------------------------ IMU
    def update_imu(self, s: ImuSample) -> None:
        u = self.fe.imu(s)
        if u is None:
            return
        t, dt, gap, _, _, _, ax, ay, az, p, q, r, acc_ok, axes, mb, _ = u
        acc_ok = axes == 7  # saturated: no tilt from this sample
        if not self._init:
            self._t = t
            if acc_ok and abs(math.sqrt(ax * ax + ay * ay + az * az) - G0) < self.cfg.attitude.align_tolerance_g * G0:
                self.phi, self.theta = accel_tilt(ax, ay, az)
                self._p, self._q, self._r = p, q, r
                self.fe.aligned()  # the gyro low-pass starts from this sample
                self._init = True
                self._event(notice("aligned", "VGO attitude aligned", "attitude"))
            return
        self._t = t
        if gap:
            if gap > self.cfg.guards.reset_gap_s and acc_ok:
                self.phi, self.theta = accel_tilt(ax, ay, az)
                self._heading = None
                self.resets["attitude"] = self.resets.get("attitude", 0) + 1
                self._event(warning("stage_reset", f"VGO attitude reset: IMU gap of {gap:.1f} s", "attitude"))
            return
        self._p, self._q, self._r = p, q, r  # low-passed by the front-end
        phi, theta = self.phi, self.theta
        sf, cf, ct = math.sin(phi), math.cos(phi), math.cos(theta)
        tt = math.tan(theta)
        phid = p + (q * sf + r * cf) * tt
        thed = q * cf - r * sf
        psid = (q * sf + r * cf) / ct
        phi += phid * dt
        theta += thed * dt
        vc = self.cfg.vgo
        if acc_ok:
            va = self._airspeed()
            ub, wb = va * math.cos(theta), va * math.sin(theta)
            gx = ax - q * wb
            gy = ay - (r * ub - p * wb)
            gz = az + q * ub
            phi_a, theta_a = accel_tilt(gx, gy, gz)
            wmag = math.sqrt(p * p + q * q + r * r)
            k = vc.tilt_gain_rps / (1.0 + (wmag / vc.gain_rate_scale_rps) ** 2)
            phi += k * dt * wrap_pi(phi_a - phi)
            theta += k * dt * (theta_a - theta)
        self.phi = wrap_pi(phi)
        self.theta = max(-1.48, min(1.48, theta))
        if self._heading is not None:
            self.psi = wrap_pi(self.psi + psid * dt)
        if mb is not None:
            psi_m = tilt_compensated_heading(mb, self.phi, self.theta, self.mag.b0)
            if self._heading != "mag":
                self.psi = psi_m
                self._heading = "mag"
                self._event(notice("source", "VGO heading from magnetometer", "heading"))
            else:
                self.psi = wrap_pi(self.psi + vc.heading_gain_rps * (t - (self._t_mag or t)) * wrap_pi(psi_m - self.psi))
            self._t_mag = t
        if self._nav:
            va = self._airspeed()
            self._n += (va * math.cos(self.psi) + self._wn) * dt
            self._e += (va * math.sin(self.psi) + self._we) * dt

    # ------------------------------------------------------------ pressure
    def update_pressure(self, s: PressureSample) -> None:
        d = self.fe.pressure(s)
        if d is None:
            return
        h, dt = d.baro_alt_m, d.dt_s
        if math.isfinite(self._alt) and dt > 0.0:
            self._climb += min(1.0, dt / 1.0) * ((h - self._alt) / dt - self._climb)
        self._alt = h

    # ------------------------------------------------------------------ GPS
    def update_gps(self, fix: GpsFix) -> None:
        g = self.fe.gps(fix)
        if g is None:
            return
        nc = self.cfg.navigation
        if g.restarted:
            self._t_gps = None
        if not self._init:
            self._reject("gps_before_attitude")
            return
        if self._frame is None:
            self._frame = LocalFrame(fix.lat_deg, fix.lon_deg, fix.alt_m)
            self._event(notice("field", self.mag.set_location(fix.lat_deg, fix.lon_deg, fix.alt_m)))
        n, e = self._frame.to_ne(fix.lat_deg, fix.lon_deg)
        gs, chi = fix.groundspeed_mps, fix.course_rad
        vn, ve = gs * math.cos(chi), gs * math.sin(chi)
        dtf = 0.0 if self._t_gps is None else fix.time_s - self._t_gps
        self._gps_vn, self._gps_ve = vn, ve
        self._vg, self._chi = gs, wrap_pi(chi)
        vc = self.cfg.vgo
        if not self._nav or dtf > self.cfg.guards.reset_gap_s:
            self._n, self._e = n, e
            self._nav = True
            self._event(notice("aligned", "VGO navigation initialised", "navigation"))
        else:
            k = vc.position_gain
            self._n += k * (n - self._n)
            self._e += k * (e - self._e)
        self._t_gps = fix.time_s
        moving = gs >= nc.min_course_speed_mps
        va_meas = self._t is not None and self.fe.airspeed_fresh(self._t)
        mag_fresh = (self._t is not None and self._t_mag is not None
                     and self._t - self._t_mag <= self.cfg.heading.mag_timeout_s)
        if moving and (self._two_stage or not mag_fresh):
            psi_c = math.atan2(ve - self._we, vn - self._wn)
            if self._heading != "course":
                self.psi = psi_c
                self._heading = "course"
                self._event(notice("source", "VGO heading from GPS course", "heading"))
            else:
                self.psi = wrap_pi(self.psi + min(1.0, vc.course_heading_gain_rps * dtf) * wrap_pi(psi_c - self.psi))
        if moving and va_meas and self._heading == "mag":
            k = min(1.0, vc.wind_gain_rps * dtf)
            va = self.fe.tas_mps
            self._wn += k * (vn - va * math.cos(self.psi) - self._wn)
            self._we += k * (ve - va * math.sin(self.psi) - self._we)

    # ------------------------------------------------------------ estimate
    @property
    def estimate(self) -> Optional[Estimate]:
        t = self._t
        if not self._init or t is None:
            return None
        gps_ok = self._t_gps is not None and t - self._t_gps <= self.cfg.navigation.gps_timeout_s
        if self._nav and self._frame is not None:
            lat, lon = self._frame.to_latlon(self._n, self._e)
            n, e, wn, we, vg, chi = self._n, self._e, self._wn, self._we, self._vg, self._chi
        else:
            lat = lon = n = e = wn = we = vg = chi = NAN
        va_meas = self.fe.airspeed_fresh(t)
        va = self._airspeed() if (va_meas or self._nav) else NAN
        health = EstimatorHealth(
            attitude_ok=True, heading_ok=self._heading is not None, navigation_ok=self._nav and gps_ok,
            gps_ok=gps_ok, mag_used=self._heading == "mag", airspeed_measured=va_meas,
            attitude_test_ratio=0.0, heading_test_ratio=0.0, navigation_test_ratio=0.0,
            rejected=dict(self.rejected), resets=dict(self.resets),
        )
        return Estimate(
            time_s=t, roll_rad=self.phi, pitch_rad=self.theta,
            yaw_rad=self.psi if self._heading is not None else NAN,
            roll_sd=NAN, pitch_sd=NAN, yaw_sd=NAN,
            north_m=n, east_m=e, alt_m=self._alt, north_sd=NAN, east_sd=NAN, alt_sd=NAN,
            lat_deg=lat, lon_deg=lon, groundspeed_mps=vg, course_rad=chi,
            groundspeed_sd=NAN, course_sd=NAN, wind_north_mps=wn, wind_east_mps=we,
            wind_north_sd=NAN, wind_east_sd=NAN, airspeed_mps=va, airspeed_sd=NAN,
            climb_rate_mps=self._climb if math.isfinite(self._alt) else NAN, climb_rate_sd=NAN,
            p_rps=self._p, q_rps=self._q, r_rps=self._r, health=health,
        )
