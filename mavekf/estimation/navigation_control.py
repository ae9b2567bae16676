"""Navigation control: when stage 3 (position, ground speed, course, wind)
and the altitude stage are predicted, corrected, initialised and reset.

* **Timing.** Stage 3's state is stepped every ``navigation.predict_period_s``
  with the ψ' averaged over the IMU samples since the last step, its
  covariance every ``covariance_period_s`` (and before each correction).
  Over an IMU gap the step is carried by the last ψ'; with the IMU silent
  a fix first dead-reckons the state to its own time.
* **GPS latency** (extension): the fix describes its own time, the state
  the last IMU time; the measurement is carried forward with its own
  velocity and the filter's turn rate (first order), up to
  ``max_gps_lag_s``.
* **Initialisation** at the first good fix (and after a GPS gap longer than
  ``guards.reset_gap_s``, or a divergence): position and velocity from the
  fix, the wind from the triangle where airspeed and heading are trusted,
  else 0 ± ``initial_wind_sd_mps``.
* **GPS lost** (no fix for ``gps_timeout_s``): dead reckoning on the
  measured airspeed, the magnetometer heading and the last wind, the gust
  part of which decays towards the 60 s running mean over L/Va (a
  Gauss-Markov gust; the fixes no longer observe it).
* **Divergence**: the GPS position refused at every fix for
  ``navigation.divergence_time_s``, or a covariance that is no longer
  finite or bounded, re-initialises at the fix (counted, WARNING event).
* **Pitot health** (``airspeed_health``): at each fix the measured airspeed
  is compared with the GPS velocity and the wind; a probe that reads low
  against them is dropped through the front-end (no measured airspeed: the
  models use ``|v_g − w|``), the wind held at the monitor's reference wind
  (from before the fault) while it is, and the probe taken back when it
  agrees again. The monitor outlives resets; so does its verdict.
* **Altitude**: baro updates at each pressure sample, GPS altitude at each
  3-D fix; the first GPS altitude measures the baro offset instead of being
  gated against it, a GPS altitude refused 11 times running re-measures it.
"""

from __future__ import annotations

import math
from typing import Callable, Optional

import numpy as np

from mavekf.samples import GpsFix

from .airspeed_health import AirspeedHealth
from .altitude_stage import AltitudeStage
from .attitude_stage import AttitudeStage
from .events import EstimatorEvent, notice, warning
from .frontend import AirData, GpsInput, InputFrontEnd
from .heading_control import HeadingControl
from .navigation_stage import LocalFrame, NavigationStage
from .settings import G0, EstimatorConfig
from .supervision import GateTimer

NAN = math.nan


class NavigationControl:
    """Owns stage 3's timing, GPS handling, dead reckoning and resets."""

    def __init__(self, cfg: EstimatorConfig, nav: NavigationStage, att: AttitudeStage, heading: HeadingControl,
                 fe: InputFrontEnd, event: Callable[[EstimatorEvent], None], reject: Callable[[str], None],
                 count_reset: Callable[[str, str], None], pitot: Optional[AirspeedHealth] = None,
                 climb_rate: Optional[Callable[[], float]] = None):
        self.nav, self.att, self.heading, self.hdg, self.fe = nav, att, heading, heading.hdg, fe
        self.pitot = pitot
        self.climb_rate = climb_rate
        self.airspeed_timeout = cfg.air_data.airspeed_timeout_s
        if pitot is not None:
            pitot.reset()  # a new stage 3: its wind is to be re-learnt
            if not pitot.usable:
                fe.set_airspeed_usable(False, pitot.reason)  # the front-end's restart forgot the verdict
        self._event, self._reject, self._count_reset = event, reject, count_reset
        nc = cfg.navigation
        self.nc = nc
        self.reset_gap = cfg.guards.reset_gap_s
        self.gps_delay = cfg.attitude.gps_delay_s  # receiver lag of a fix that does not carry its own
        self.dir_sd = cfg.attitude.velocity_direction_sd_rad
        self.period = nc.predict_period_s
        self.cov_period = nc.covariance_period_s
        self.default_va = cfg.air_data.default_airspeed_mps
        self.timer = GateTimer(nc.divergence_time_s)
        self.frame: Optional[LocalFrame] = None
        self.t_gps: Optional[float] = None
        self.gps_ok = False
        self.acc_dt = 0.0  # IMU time since the last step, s
        self.acc_pd = 0.0  # ∫ψ' dt over it, rad
        self.pd = 0.0  # the last sample's ψ', rad/s
        self.va_use = self.default_va  # the airspeed the models use now, m/s
        self.t_imu: float = -math.inf
        self.t_dr: Optional[float] = None  # dead-reckoned to (IMU silent), s
        self.t_dr_fuse = -math.inf
        self.wind_mean: Optional[tuple[float, float]] = None  # running mean while GPS is fused
        self.t_wind_mean: Optional[float] = None

    # ---------------------------------------------------------- IMU side
    def advance(self, t: float, dt: float, pd: float) -> None:
        """One IMU sample: accumulate ψ' and step when a period is full."""
        self.t_imu = t
        self.pd = pd
        self.acc_dt += dt
        self.acc_pd += pd * dt
        if self.acc_dt >= self.period:
            self.step()

    def gap(self, t: float, gap_s: float) -> None:
        """An IMU gap that was not integrated: the aircraft kept flying, so
        carry stage 3 over it on the last turn rate (or the next fixes look
        like a jump); fixes during the gap already carried it to ``t_dr``."""
        self.t_imu = t
        dr = self.t_dr
        span = t - dr if dr is not None and dr > t - gap_s else gap_s
        self.t_dr = None
        if span > 0.0:
            self.acc_dt += span
            self.acc_pd += self.pd * span

    def drop_accumulated(self, t: float) -> None:
        """Stage 1 was re-aligned at ``t``: the ψ' accumulated before is void."""
        self.t_imu = t
        self.acc_dt = self.acc_pd = 0.0

    def _psi(self) -> float:
        return self.hdg.psi if self.hdg.initialised else self.nav.x[3]

    def step(self) -> None:
        dt = self.acc_dt
        pd = self.acc_pd / dt if dt > 0.0 else 0.0
        self.acc_dt = self.acc_pd = 0.0
        t = self.t_imu
        self.fe.airspeed_fresh(t)  # reports a silent sensor
        if self.gps_ok and self.t_gps is not None and (t - self.t_gps) > self.nc.gps_timeout_s:
            self.gps_ok = False
            self._event(warning("gps_lost", "GPS lost: navigation dead-reckoning", "navigation"))
        nav = self.nav
        if not nav.initialised:
            return
        self.va_use = va = self.airspeed()
        phi = self.att.phi
        psi = self._psi()
        wing = self.fe.fixed_wing
        nav.set_coordinated(wing)
        vk, phk, pdk = (va, phi, pd) if wing else (0.0, 0.0, 0.0)  # not a wing: constant velocity
        n = int(dt / self.period + 0.5)
        if n <= 1:
            nav.predict_state(dt, vk, phk, psi, pdk)
        else:
            h = dt / n
            for _ in range(n):
                nav.predict_state(h, vk, phk, psi, pdk)
        if nav.cov_dt >= self.cov_period:
            nav.predict_covariance(vk, phk, psi, pdk)
        nc = self.nc
        if (not self.gps_ok and nc.dead_reckon_period_s > 0.0 and self.fe.airspeed_measured
                and self.heading.known and t - self.t_dr_fuse >= nc.dead_reckon_period_s
                and self.fe.triangle_valid()):
            self._dead_reckon_on_airspeed(t, va, phi, psi, pd)

    def _dead_reckon_on_airspeed(self, t: float, va: float, phi: float, psi: float, pd: float) -> None:
        """GPS lost: the eq 36 rows (as at a fix, without the GPS rows) on
        the measured airspeed, the heading and the last wind."""
        nc, nav = self.nc, self.nav
        self.t_dr_fuse = t
        wm = self.wind_mean
        if wm is not None and nc.gust_length_m > 0.0 and va > 0.0:
            tw = self.t_wind_mean
            a = 1.0 - math.exp(-max(0.0, t - tw) * va / nc.gust_length_m) if tw is not None else 0.0
            self.t_wind_mean = t
            nav.relax_wind(wm[0], wm[1], a)
        rows = nav.wind_rows(va, self.airspeed_sd(), psi, math.sqrt(self.hdg.pp), True, True)
        nav.predict_covariance(va, phi, psi, pd)
        self._correct(rows)

    def _correct(self, rows) -> dict:
        nav = self.nav
        before = dict(nav.rejected)
        nav.correct(rows, self.nc.sequential_updates)
        for k, v in nav.rejected.items():
            if v != before.get(k, 0):
                self._reject(k)
        return before

    def _dead_reckon_to(self, t: float) -> None:
        """Predict stage 3 to time ``t`` with the last inputs (IMU silent)."""
        t0 = self.t_dr if self.t_dr is not None and self.t_dr > self.t_imu else self.t_imu
        dt = t - t0
        if not dt > 0.0:
            return
        self.t_dr = t
        psi = self._psi()
        n = max(1, int(dt / self.period))
        for _ in range(n):
            if self.fe.fixed_wing:
                self.nav.predict_state(dt / n, self.va_use, self.att.phi, psi, self.pd)
            else:
                self.nav.predict_state(dt / n, 0.0, 0.0, psi, 0.0)

    # --------------------------------------------------------- air data
    def airspeed(self) -> float:
        """Measured, else from the wind triangle (along the heading where it
        is known), else the configured default, m/s."""
        fe = self.fe
        if fe.airspeed_measured:
            return fe.tas_mps
        nav = self.nav
        if nav.initialised:
            if self.heading.known:
                return nav.triangle_airspeed_along(self.hdg.psi)
            return nav.triangle_airspeed()
        return self.default_va

    def airspeed_sd(self) -> float:
        if self.fe.airspeed_measured:
            return self.fe.tas_sd_mps
        nav = self.nav
        if not nav.initialised:
            return NAN
        x = nav.x
        # gradient of |Vg e_χ − w| (or its along-heading part) w.r.t. the state
        vg, chi, wn, we = x[2], x[3], x[4], x[5]
        sc, cc = math.sin(chi), math.cos(chi)
        dn, de = vg * cc - wn, vg * sc - we
        nrm = max(math.hypot(dn, de), 1e-6)
        g = np.array([0.0, 0.0, (dn * cc + de * sc) / nrm, vg * (-dn * sc + de * cc) / nrm, -dn / nrm, -de / nrm])
        return float(math.sqrt(max(g @ nav.P @ g, 0.0)))

    def air_data(self, d: AirData) -> None:
        if d.tas_mps == d.tas_mps:  # a valid airspeed reading (not nan)
            self.va_use = d.tas_mps

    # -------------------------------------------------------------- GPS
    def gps(self, g: GpsInput, rates: tuple) -> None:
        """One checked fix (the attitude is aligned); ``rates`` the current
        prefiltered body rates (for the heading's gyro-bias learning)."""
        fix = g.fix
        t = fix.time_s
        if g.restarted:
            self.t_gps = None  # clock restarted without a boot change
        if self.frame is None:
            self._set_origin(fix)
        assert self.frame is not None
        n, e = self.frame.to_ne(fix.lat_deg, fix.lon_deg)
        gs, chi = fix.groundspeed_mps, fix.course_rad
        # the fix describes the vehicle its receiver lag before its time stamp
        delay = fix.delay_s if fix.delay_s is not None else self.gps_delay
        n, e, chi = self._carry_forward(t - delay, n, e, gs, chi)
        nav = self.nav
        gap = self.t_gps is not None and t - self.t_gps > self.reset_gap
        if not nav.initialised or gap:
            if gap and nav.initialised and self.t_gps is not None:
                self._count_reset("navigation", f"GPS gap of {t - self.t_gps:.1f} s")
            self._initialise(n, e, gs, chi, g.pos_sd_m)
        else:
            self._fuse(t, n, e, gs, chi, g)
        if nav.initialised:
            self._pitot_check(t, gs, chi)
            self._update_wind_mean(t)
        self.t_gps = t
        if not self.gps_ok:
            self._event(notice("gps_fused", "GPS fused", "navigation"))
        self.gps_ok = True
        self.heading.from_course(t, self.t_imu, gs, nav, *rates)
        self.va_use = self.airspeed()

    def _pitot_check(self, t: float, gs: float, chi: float) -> None:
        """The probe against this fix's velocity and the wind (airspeed_health)."""
        pitot, fe, nav = self.pitot, self.fe, self.nav
        tv = fe.t_tas
        if pitot is None or not fe.fixed_wing or tv is None or t - tv > self.airspeed_timeout:
            return
        x, P = nav.x, nav.P
        wsd = math.sqrt(max(0.5 * (P[4, 4] + P[5, 5]), 0.0))
        vd = -self.climb_rate() if self.climb_rate is not None else 0.0
        verdict = pitot.update(t, fe.tas_mps, fe.tas_sd_mps, gs * math.cos(chi), gs * math.sin(chi), vd,
                               x[4], x[5], wsd)
        if verdict is not None:
            fe.set_airspeed_usable(pitot.usable, pitot.reason)
            if verdict == "readmitted":
                wn, we, _ = pitot.reference_wind
                nav.hold_wind(wn, we, self.nc.initial_wind_sd_mps)  # room to move again
        if not pitot.usable:
            # the wind the probe taught the filter is not to be trusted and
            # nothing observes it now (the no-airspeed rows let it drift by
            # metres per second in a loiter): hold the one from before
            wn, we, sd = pitot.reference_wind
            if wn == wn:
                nav.hold_wind(wn, we, max(sd, 0.5))

    def _set_origin(self, fix: GpsFix) -> None:
        self.frame = LocalFrame(fix.lat_deg, fix.lon_deg, fix.alt_m)
        mag = self.heading.mag
        b0_old = mag.b0
        text = mag.set_location(fix.lat_deg, fix.lon_deg, fix.alt_m)
        # the WMM failing (a broken coefficient file) leaves the default field: say so loudly
        self._event((notice if mag.source in ("wmm", "config") else warning)("field", text))
        self.heading.field_changed(b0_old)
        self._event(notice("origin", f"navigation origin {fix.lat_deg:.6f}, {fix.lon_deg:.6f}, {fix.alt_m:.1f} m",
                           "navigation"))

    def _carry_forward(self, t: float, n: float, e: float, gs: float, chi: float) -> tuple:
        """Position and course of a fix that describes the vehicle at ``t`` carried to the state's time."""
        nc = self.nc
        lag = self.t_imu - t if self.t_imu > -math.inf else 0.0
        if nc.compensate_gps_lag and 0.0 < lag <= nc.max_gps_lag_s:
            n += gs * math.cos(chi) * lag
            e += gs * math.sin(chi) * lag
            nav = self.nav
            if nav.initialised and gs >= nc.min_course_speed_mps:
                x = nav.x
                v = x[2] if x[2] > nc.min_groundspeed_mps else nc.min_groundspeed_mps
                chi += G0 / v * math.tan(self.att.phi) * math.cos(x[3] - self._psi()) * lag
        return n, e, chi

    def _fuse(self, t: float, n: float, e: float, gs: float, chi: float, g: GpsInput) -> None:
        nav, fe = self.nav, self.fe
        if self.acc_dt > 0.0:
            self.step()
        if self.t_imu > -math.inf and t - self.t_imu > fe.imu_max_dt_s:
            self._dead_reckon_to(t)  # no IMU lately: carry the state to the fix
        va = self.airspeed()
        psi = self.hdg.psi
        rows = nav.gps_rows(n, e, gs, chi, g.pos_sd_m, g.speed_sd_mps)
        if fe.triangle_valid():
            sd_va = self.airspeed_sd() if fe.airspeed_measured else 0.0
            # the air velocity's direction is the nose's only to ±δ in α, and α grows with the
            # load factor n = 1/cosφ of a level turn: banked, α − α_level ≈ α_level (n − 1)
            # turns the air velocity horizontally; δ (n − 1) (stage 1's velocity_direction_sd_rad)
            cf = math.cos(self.att.phi)
            sd_dir = self.dir_sd * (1.0 / cf - 1.0) if cf > 0.2 else 4.0 * self.dir_sd
            rows += nav.wind_rows(va, sd_va, psi, math.sqrt(self.hdg.pp + sd_dir * sd_dir), fe.airspeed_measured,
                                  self.heading.known)
        if fe.fixed_wing:
            nav.predict_covariance(self.va_use, self.att.phi, self._psi(), self.pd)
        else:
            nav.predict_covariance(0.0, 0.0, self._psi(), 0.0)
        before = self._correct(rows)
        r = nav.rejected
        self.timer.note(t, r.get("gps_north", 0) != before.get("gps_north", 0)
                        or r.get("gps_east", 0) != before.get("gps_east", 0))
        # a glitch is held off for divergence_time_s; longer means the state is wrong
        if not nav.healthy(self.timer.longer_than_limit(t)):
            self.timer.clear()
            self._count_reset("navigation", "covariance or innovations diverged")
            self._initialise(n, e, gs, chi, g.pos_sd_m)

    def _initialise(self, n: float, e: float, gs: float, chi: float, sd_pos: float) -> None:
        nc, fe = self.nc, self.fe
        wn = we = 0.0
        wsd = nc.initial_wind_sd_mps
        # wind from the triangle only with a trusted airspeed and heading;
        # otherwise 0 with initial_wind_sd_mps (the rows then learn it)
        if fe.airspeed_measured and self.heading.known and fe.triangle_valid():
            psi = self.hdg.psi
            wn = gs * math.cos(chi) - fe.tas_mps * math.cos(psi)
            we = gs * math.sin(chi) - fe.tas_mps * math.sin(psi)
        chi_sd = nc.initial_course_sd_rad if gs >= nc.min_course_speed_mps else math.pi
        self.nav.initialise(n, e, gs, chi, wn, we, (sd_pos, sd_pos, nc.initial_speed_sd_mps, chi_sd, wsd, wsd))
        self.acc_dt = self.acc_pd = 0.0
        self._event(notice("aligned", f"navigation initialised: ground speed {gs:.1f} m/s, wind {wn:.1f}/{we:.1f} m/s",
                           "navigation"))

    def _update_wind_mean(self, t: float) -> None:
        """The running mean of the wind while GPS is fused (for dead reckoning)."""
        x = self.nav.x
        tw, wm = self.t_wind_mean, self.wind_mean
        if wm is None or tw is None or not t > tw:
            self.wind_mean = (x[4], x[5])
        else:
            a = min(1.0, (t - tw) / self.nc.wind_mean_time_constant_s)
            self.wind_mean = (wm[0] + a * (x[4] - wm[0]), wm[1] + a * (x[5] - wm[1]))
        self.t_wind_mean = t

    def gps_current(self, t: float) -> bool:
        """A fix fused within ``gps_timeout_s`` of ``t``."""
        return self.gps_ok and self.t_gps is not None and (t - self.t_gps) <= self.nc.gps_timeout_s


class AltitudeControl:
    """Baro and GPS altitude into the altitude stage, with its resets."""

    def __init__(self, cfg: EstimatorConfig, alt: AltitudeStage, event: Callable[[EstimatorEvent], None],
                 count_reset: Callable[[str, str], None]):
        self.alt, self.ac = alt, cfg.altitude
        self._event, self._count_reset = event, count_reset
        self.baro_alt = NAN
        self.t_press: Optional[float] = None
        self.gps_ref = False

    def baro(self, d: AirData) -> None:
        t, h = d.time_s, d.baro_alt_m
        alt, ac = self.alt, self.ac
        if d.restarted:
            alt.forget()
        self.t_press = t
        first = not math.isfinite(self.baro_alt)
        self.baro_alt = h
        if not alt.initialised:
            alt.initialise(h, t, ac.baro_noise_m, ac.initial_bias_sd_m)
        elif first:
            # GPS came first: this first baro sample measures the offset
            alt.predict_to(t)
            alt.reference(alt.h, math.sqrt(max(alt.P[0], 0.0)), h, ac.baro_noise_m, t)
        else:
            alt.predict_to(t)
            alt.update(h, ac.baro_noise_m**2, True)
            if not alt.healthy():
                alt.initialise(h, t, ac.baro_noise_m, ac.initial_bias_sd_m)
                self._count_reset("altitude", "covariance not finite")

    def gps(self, g: GpsInput) -> None:
        ac, fix = self.ac, g.fix
        if not (ac.enabled and fix.fix_type >= 3):
            return
        t = fix.time_s
        sd = g.alt_sd_m * ac.gps_alt_weight
        alt = self.alt
        baro_ok = math.isfinite(self.baro_alt) and self.t_press is not None and t - self.t_press < 2.0
        if not self.gps_ref:
            # first GPS altitude: measure the baro offset instead of gating against it
            if baro_ok:
                alt.reference(fix.alt_m, sd, self.baro_alt, ac.baro_noise_m, t)
                self._event(notice("info", f"baro offset from GPS altitude: {alt.b:+.1f} m", "altitude"))
            else:
                alt.initialise(fix.alt_m, t, sd, ac.initial_bias_sd_m)
            self.gps_ref = True
            return
        alt.predict_to(t)
        alt.update(fix.alt_m, sd * sd, False)
        if alt.consecutive > 10:
            if baro_ok:
                alt.reference(fix.alt_m, sd, self.baro_alt, ac.baro_noise_m, t)
            else:
                alt.initialise(fix.alt_m, t, sd, ac.initial_bias_sd_m)
            self._count_reset("altitude", "GPS altitude persistently rejected: baro offset re-measured")
