"""The cascaded EKF: roll/pitch → heading → navigation and wind, plus the
altitude stage, wired behind a small sample-in / estimate-out API.

Reference: Guo, Zhou, Zhu, Bai, "State estimation of low-cost flight
controller of solar-powered UAV based on EKF algorithms", Control and
Decision 35(10), 2020, Algorithms 1-3 (the equations as implemented, and
the departures from the paper: docs/estimator.md); Beard & McLain, *Small
Unmanned Aircraft*, ch. 8.

Usage::

    ekf = CascadedEKF(EstimatorConfig())
    ekf.update_imu(imu); ekf.update_pressure(baro); ekf.update_gps(fix)
    est = ekf.estimate            # mavekf.samples.Estimate, or None
    for ev in ekf.pop_events(): print(ev.severity.name, ev.text)

Like PX4's EKF2, "when to fuse" is kept apart from "the fusion". The stages
(:mod:`.attitude_stage`, :mod:`.heading_stage`, :mod:`.navigation_stage`,
:mod:`.altitude_stage`) own their states and every change to them; around
them:

* :mod:`.frontend` — input checks, timing, reboots, temperature
  compensation, prefilters, magnetometer calibration, air data (shared with
  VGO and the INS);
* :mod:`.supervision` — alignment, the attitude gate timer and its
  re-opening / re-alignment (any attitude), divergence, IMU gaps;
* :mod:`.gyro_bias` — the residual gyro-bias integral;
* :mod:`.heading_control` — magnetometer or course heading, magnetometer
  admission and heading resets;
* :mod:`.navigation_control` — stage 3's timing, GPS latency,
  initialisation, dead reckoning and resets, and the altitude stage's baro
  and GPS updates.

This module is the data flow, per sample:

* IMU: front-end → stage 1 predict on the interval's mean rates with the
  input-discretisation noise → once per ``accel_fusion_period_s`` of samples
  (50 Hz at a 100 Hz IMU), the accelerometer correction by the window's mean
  (eq 26 penalty, gate, saturated axes dropped), supervision and the
  gyro-bias integral → stage 2 predict (ψ' from the corrected φ, θ) → stage 2
  magnetometer correction when the sample carries one → per window, the
  manoeuvre reference → stage 3 inputs accumulated (stepped every
  ``predict_period_s`` with the averaged ψ').
* Pressure: front-end (density, airspeed and σ_Va = σ_Δp/(ρ Va),
  standard-atmosphere altitude) → altitude stage; the airspeed to the
  models.
* GPS fix: front-end checks → navigation control (origin and B0 from the
  WMM at the first fix, stage 3 correction with position, speed, course and
  the wind pseudo-measurements, the course heading where the magnetometer
  is silent or in two-stage mode) → altitude stage.

Rejections are counted by name in ``health.rejected`` (gated measurements
too: ``accel_gated``, ``mag_gated``, ``gps_north``, ...), resets by stage in
``health.resets``, and every state change is a typed event
(:mod:`.events`) from :meth:`pop_events`.

Extensions beyond the paper (each documented where it is implemented):
altitude stage with the baro offset measured by GPS; wind pseudo-measurements
in heading axes; two-stage and no-airspeed variants of the wind triangle;
GPS latency compensation; in-flight alignment without the centripetal term;
joint 3-axis magnetometer gate; accelerometer model-error PSD; residual
gyro-bias integral.
"""

from __future__ import annotations

import math
from typing import Optional

from mavekf.samples import Estimate, EstimatorHealth, GpsFix, ImuSample, PressureSample

from .airspeed_health import AirspeedHealth
from .altitude_stage import AltitudeStage
from .attitude_stage import AttitudeStage
from .bookkeeping import EstimatorBookkeeping
from .events import notice, warning
from .frontend import GyroBias, ImuInput, InputFrontEnd
from .gps_lever_arm import fix_at_imu
from .gyro_bias import GyroBiasLearner
from .hard_iron import HardIronLearner
from .heading_control import HeadingControl
from .heading_stage import HeadingStage
from .manoeuvre import ManoeuvreReference
from .navigation_control import AltitudeControl, NavigationControl
from .navigation_stage import NavigationStage
from .settings import G0, EstimatorConfig
from .supervision import REALIGN, REFUSED, REOPEN, Aligner, AttitudeSupervisor, tilt_from_accelerometer

NAN = math.nan
INF = math.inf
_tuple_new = tuple.__new__


class CascadedEKF(EstimatorBookkeeping):
    """The paper's three-stage cascade (or two-stage without magnetometer)."""

    def __init__(self, config: Optional[EstimatorConfig] = None):
        self.cfg = config if config is not None else EstimatorConfig()
        self._init_bookkeeping()
        self._n_rej = self._n_resets = 0
        self._wing = True  # the paper's platform; set_vehicle() says otherwise
        bias = GyroBias()  # learnt residual gyro bias, removed by the front-end
        # input checks, timing, calibration, prefilters, air data; kept across resets
        self.fe = InputFrontEnd(self.cfg, self._reject, self._event, self.reset_all,
                                gyro_bias=bias, use_mag=self.cfg.mode != "two_stage")
        self.bias = GyroBiasLearner(self.cfg.attitude, bias)
        # the pitot against GPS and wind; it and its verdict outlive resets
        self.pitot = AirspeedHealth(self.cfg.air_data.pitot_health)
        # the magnetometer's hard iron, likewise (off by default: heading.hard_iron_initial_sd_gauss)
        self.hard_iron = HardIronLearner(self.cfg.heading) if self.cfg.heading.hard_iron_initial_sd_gauss > 0.0 else None
        self._setup()

    def _setup(self) -> None:
        c = self.cfg
        fe = self.fe
        fe.restart()
        self.bias.clear()
        self.att = AttitudeStage(c.attitude)
        self.hdg = HeadingStage(c.heading)
        self.nav = NavigationStage(c.navigation)
        self.alt = AltitudeStage(c.altitude)
        self.mag = fe.magnetics
        self.sup = AttitudeSupervisor(c)
        self.aligner = Aligner(c)
        self.headc = HeadingControl(c, self.hdg, self.att, self.mag, self.bias, self._event, self._count_reset,
                                    self.hard_iron)
        alt = self.alt
        self.navc = NavigationControl(c, self.nav, self.att, self.headc, fe, self._event, self._reject,
                                      self._count_reset, self.pitot, lambda: alt.v if alt.initialised else 0.0)
        self.altc = AltitudeControl(c, self.alt, self._event, self._count_reset)
        ac = c.attitude
        self.man = ManoeuvreReference(ac.gps_delay_s, ac.residual_time_constant_s, period_s=c.navigation.predict_period_s,
                                      heading_sd_rad=ac.manoeuvre_heading_sd_rad, tilt_reference=ac.gps_tilt_reference,
                                      tilt_heading_sd_rad=ac.gps_tilt_heading_sd_rad, lag_sd_s=ac.gps_lag_sd_s)
        self._man_on = ac.manoeuvre_compensation
        self._tilt_w2 = ac.gps_tilt_bias_max_rate_rps**2
        self._t_imu: Optional[float] = None
        self._t_temp = -INF  # when the bias slope last saw the IMU temperature
        self._pf = self._qf = self._rf = 0.0
        self._est: Optional[Estimate] = None
        self._est_valid = False
        self._counts_key: Optional[tuple] = None
        self._counts: tuple = ({}, {})
        self._vd_cap = min(math.radians(20.0), c.attitude.max_sd_rad) ** 2
        self._vd_bw = 2.0 * c.attitude.motion_bandwidth_hz
        self._w_period = c.attitude.accel_fusion_period_s
        self._w_n = 0  # samples in the open accelerometer window (update_imu)
        self._w_dt = self._w_ax = self._w_ay = self._w_az = self._w_pf = self._w_qf = self._w_rf = 0.0
        self._w_axes = 7

    # ------------------------------------------------------------ public API
    @property
    def initialised(self) -> bool:
        return self.att.initialised

    def reset_all(self, reason: str) -> None:
        """Forget every state (counters survive): the decoder saw a reboot or
        a huge gap."""
        self.resets["all"] = self.resets.get("all", 0) + 1
        self._n_resets += 1
        self.rejected = self._rejected_all()  # keep the stages' gate counts
        self._setup()
        self._event(warning("estimator_reset", f"estimator reset: {reason}", "all"))

    def set_vehicle(self, fixed_wing: bool) -> None:
        """Tell the estimator whether the vehicle flies on a wing (the
        decoder knows it from HEARTBEAT or the firmware banner). Stage 1's
        accelerometer model takes the body velocity as ``Va`` along the x
        axis, so a yaw rate means a centripetal acceleration ``r Va``: true
        for a wing, false for a multirotor, which flies in any direction
        relative to its nose and whose "airspeed" from the wind triangle
        (no pitot) can read 25 m/s at take-off. For a non-wing vehicle the
        model uses ``Va = 0`` (the accelerometer as a tilt sensor)."""
        if fixed_wing != self._wing:
            self._wing = fixed_wing
            self.fe.set_vehicle(fixed_wing)
            self._event(notice("vehicle", "accelerometer model: " + ("fixed wing (centripetal term on the airspeed)"
                                                                     if fixed_wing else "not a fixed wing (no centripetal term)")))

    @property
    def gyro_bias(self) -> tuple:
        """The learnt residual gyro bias (p, q, r), rad/s."""
        b = self.bias.bias
        return (b.p, b.q, b.r)

    @property
    def gyro_bias_temperature_slope(self) -> tuple:
        """The learnt change of the gyro bias with the IMU temperature (p, q, r), rad/s per °C."""
        b = self.bias
        return (b.cp, b.cq, b.cr)

    def _reject(self, name: str) -> None:
        self.rejected[name] = self.rejected.get(name, 0) + 1
        self._n_rej += 1

    def _count_reset(self, stage: str, reason: str) -> None:
        self.resets[stage] = self.resets.get(stage, 0) + 1
        self._n_resets += 1
        self._event(warning("stage_reset", f"{stage} stage reset: {reason}", stage))

    # ------------------------------------------------------------------ IMU
    def update_imu(self, s: ImuSample) -> None:
        u = self.fe.imu(s)
        if u is None:
            return
        t, dt, gap, p, q, r, ax, ay, az, pf, qf, rf, acc_ok, axes, mb, mage = u
        self._t_imu = t
        if t >= self._t_temp and (tc := s.temperature_c) is not None and -60.0 < tc < 125.0:
            self._t_temp = t + 0.2  # the die's temperature, for the bias slope: it moves over minutes
            self.bias.temperature(t, tc)
        att = self.att
        if gap:
            self._w_n = 0  # the open accelerometer window is not fused: ≤ 20 ms of it lost
            self._w_dt = 0.0
            self._imu_gap(u)
            return
        p0, q0, r0 = self._pf, self._qf, self._rf  # the previous sample's rates
        self._pf, self._qf, self._rf = pf, qf, rf
        if not att.initialised:
            if acc_ok:
                self._align_step(u)
            return
        self._est_valid = False
        # Sampled body rates, integrated over dt: trapezoid (mean of this and
        # the previous sample) for the state, and the input-discretisation
        # error as process noise. The rate path between two samples is not
        # measured; its integral differs from the trapezoid by up to
        # ±½|Δω|dt (a change at one end of the interval); for a change at a
        # uniformly distributed instant the variance is (|Δω|dt)²/12, added
        # to roll, pitch and heading. At 100 Hz this is ~dt⁴ω̇²/12 (3e-10
        # rad² at ω̇ = 1 rad/s²: nothing); at a tlog's 1-4 Hz it is degrees
        # per step, so the accelerometer and magnetometer dominate where gyro
        # integration is that coarse. Weighted by min(1, (2 f_b dt)²), f_b
        # the airframe's rotational bandwidth: when the sampling resolves the
        # motion (Nyquist 1/(2dt) ≫ f_b, e.g. a 50 Hz DataFlash log) what
        # changes between samples is vibration and noise, which aliases to a
        # bounded error (and is in the process PSD), not unresolved motion
        # that accumulates. Capped at (20°)², where the accelerometer model's
        # small-angle linearisation still holds: a larger σ would let one
        # update jump to the wrong branch instead of converging.
        dp, dq, dr = pf - p0, qf - q0, rf - r0
        kb = self._vd_bw * dt
        kb = kb * kb if kb < 1.0 else 1.0
        vd = dt * dt * (dp * dp + dq * dq + dr * dr) * kb * (1.0 / 12.0)
        pm, qm, rm = pf - 0.5 * dp, qf - 0.5 * dq, rf - 0.5 * dr
        # predict on the interval's mean rates; the accelerometer model's
        # centripetal terms use the rates at the sample's own instant. The
        # process noise is mostly the residual gyro bias: it grows with the bias
        # integral's variance while that does not learn (gyro_bias.py)
        gb = self.bias
        qs = gb.variance_ratio(t)
        att.predict(pm, qm, rm, dt, vd, self._vd_cap, qs)
        # the accelerometer window (attitude.accel_fusion_period_s): closed at the
        # sample nearest the period, fused as the mean of its samples
        wdt = self._w_dt + dt
        closes = wdt + 0.5 * dt >= self._w_period
        if closes:
            va, axm, aym, azm = self._fuse_window(u, wdt)
        phi, theta = att.phi, att.theta
        sf, cf = math.sin(phi), math.cos(phi)
        st, ct = math.sin(theta), math.cos(theta)
        pd = (qm * sf + rm * cf) / ct  # ψ' from the corrected roll and pitch
        # vertical acceleration (up) = −(specific force, down) − g: the altitude stage's
        # input, where no accelerometer axis is saturated
        self.alt.accelerate(st * ax - ct * (sf * ay + cf * az) - G0, dt if axes == 7 else INF)
        if closes:  # the gyro-bias integral over the window (before stage 2, whose correction teaches it too)
            self._learn_bias(t, wdt, sf, cf, st, ct, pf, qf, rf)
        hdg = self.hdg
        if hdg.initialised:
            self.headc.predict(t, pd, dt, vd, qs, phi, theta)
        if mb is not None:
            self.headc.mag_update(mb, t, pf, qf, rf, mage)
        if closes:
            if self._man_on:
                self.man.step(t, wdt, phi, theta, pf, qf, rf, va, hdg.psi, axm, aym, azm, att.dphi, att.dtheta)
        elif self._w_n:
            self._w_n += 1
            self._w_ax += ax * dt
            self._w_ay += ay * dt
            self._w_az += az * dt
            self._w_pf += pf * dt
            self._w_qf += qf * dt
            self._w_rf += rf * dt
            self._w_axes &= axes
            self._w_dt = wdt
        else:
            self._w_n = 1
            self._w_ax, self._w_ay, self._w_az = ax * dt, ay * dt, az * dt
            self._w_pf, self._w_qf, self._w_rf = pf * dt, qf * dt, rf * dt
            self._w_axes = axes
            self._w_dt = wdt
        # stage 3 at every sample: a fix then finds its state at the newest IMU time
        self.navc.advance(t, dt, pd)

    def _fuse_window(self, u: ImuInput, wdt: float) -> tuple:
        """Close the accelerometer window at sample ``u`` (``wdt`` of IMU data):
        stage 1 corrected by the window's mean specific force, then supervised.
        Returns (va, mean ax, ay, az)."""
        att, dt = self.att, u.dt_s
        t, ax, ay, az, pf, qf, rf, axes = u.time_s, u.ax_mps2, u.ay_mps2, u.az_mps2, u.pf_rps, u.qf_rps, u.rf_rps, u.accel_axes
        n = self._w_n
        if n:
            k = 1.0 / wdt
            axm, aym, azm = (self._w_ax + ax * dt) * k, (self._w_ay + ay * dt) * k, (self._w_az + az * dt) * k
            pfm, qfm, rfm = (self._w_pf + pf * dt) * k, (self._w_qf + qf * dt) * k, (self._w_rf + rf * dt) * k
            axes &= self._w_axes
            self._w_n = 0
            self._w_dt = 0.0
        else:
            axm, aym, azm, pfm, qfm, rfm = ax, ay, az, pf, qf, rf
        va = self.navc.va_use if self._wing else 0.0
        man = self.man
        if self._man_on and t - man.t_fix <= man.timeout:  # the GPS manoeuvre reference (manoeuvre.py)
            mhx, mhy, mpsd = man.hx, man.hy, man.psd
        else:
            mhx = mhy = mpsd = 0.0
        p22 = att.p22
        if axes == 7:
            att.correct(axm, aym, azm, pfm, qfm, rfm, va, wdt, True, True, True, mhx, mhy, mpsd, n + 1)
        elif axes:  # saturated axes are not fused, the others are
            att.correct(axm, aym, azm, pfm, qfm, rfm, va, wdt, axes & 1 != 0, axes & 2 != 0, axes & 4 != 0,
                        mhx, mhy, mpsd, n + 1)
        self.bias.decay_attitude(p22, att.p22)
        sup = self.sup
        # the supervisor only when it has something to decide (a call per window costs)
        busy = att.consecutive != 0 or not sup.idle or not (att.p11 < sup.max_var and att.p22 < sup.max_var)
        if busy or t >= sup.t_reach:
            self._supervise(u, va, axes == 7, busy)
        return va, axm, aym, azm

    def _learn_bias(self, t, wdt, sf, cf, st, ct, pf, qf, rf) -> None:
        """The gyro-bias integral after a window's correction (gyro_bias.py)."""
        att, gb = self.att, self.bias
        if gb.attribute:
            gb.accumulate(wdt, sf, cf, st, ct)
        if (gb.k and t >= gb.from_t and pf * pf + qf * qf + rf * rf < gb.w2
                and att.manoeuvre_var * wdt <= gb.man_psd):  # not where the tilt reference is not trusted
            gb.step(t, wdt)
            gb.from_attitude(att.dphi, att.dtheta, sf, cf)

    def _supervise(self, u: ImuInput, va: float, all_axes: bool, busy: bool) -> None:
        """Stage 1's gate timer and covariance (supervision.py) where ``busy``
        (gated, a timer running or a variance beyond its bound), and every
        ``REACH_PERIOD_S`` whether the accelerometer shows it beyond reach."""
        att, sup, t = self.att, self.sup, u.time_s
        ax, ay, az, pf, qf, rf = u.ax_mps2, u.ay_mps2, u.az_mps2, u.pf_rps, u.qf_rps, u.rf_rps
        if busy:
            act = sup.check(t, att, ax, ay, az, qf, rf, va)
            if act == REOPEN:
                self._count_reset("attitude", "accelerometer persistently gated: covariance re-opened")
            elif act:
                self._realign(u, "accelerometer persistently gated: re-aligned from it"
                              if act == REALIGN else "covariance diverged")
                return
        if t >= sup.t_reach and sup.beyond_reach_for(t, att, ax, ay, az, pf, qf, rf, va, all_axes):
            self._realign(u, "accelerometer tilt beyond the state's reach: re-aligned from it")

    def _align_step(self, u: ImuInput) -> None:
        va = self.navc.va_use if self._wing else 0.0
        tilt = self.aligner.step(u.ax_mps2, u.ay_mps2, u.az_mps2, u.pf_rps, u.qf_rps, u.rf_rps, u.dt_s, va)
        if tilt == REFUSED:
            self._reject("align_accel")
        elif tilt:
            phi, theta = tilt
            self.att.initialise(phi, theta, self.cfg.attitude.initial_sd_rad)
            self.fe.aligned()  # the gyro low-pass runs from here
            self.bias.hold(u.time_s)
            self._event(notice("aligned", f"attitude aligned: roll {math.degrees(phi):.1f} deg, "
                               f"pitch {math.degrees(theta):.1f} deg", "attitude"))

    def _imu_gap(self, u: ImuInput) -> None:
        """An interval that was not integrated: re-align after a long one;
        otherwise dead-reckon stage 3 over it and widen the covariances by
        what the vehicle may have rotated meanwhile (roll/pitch capped at the
        alignment σ; a heading that became unknown is re-acquired)."""
        gap, t = u.gap_s, u.time_s
        if not self.att.initialised:
            return
        if gap > self.cfg.guards.reset_gap_s:
            self._realign(u, f"IMU gap of {gap:.1f} s")
            return
        self.navc.gap(t, gap)
        var = self.sup.gap_variance(gap)
        self.bias.hold(t)  # the re-convergence corrections are not a bias
        self.att.inflate(var, self.cfg.attitude.initial_sd_rad**2)
        self.headc.widen_for_gap(var, gap)

    def _realign(self, u: ImuInput, reason: str) -> None:
        """Stage 1 (and the heading's trust) re-initialised from this sample:
        any attitude the accelerometer shows (upside down too); the old one
        where this sample is no tilt sensor."""
        att = self.att
        phi, theta = att.phi, att.theta
        if u.accel_ok:
            va = self.navc.va_use if self._wing else 0.0
            tilt = tilt_from_accelerometer(u.ax_mps2, u.ay_mps2, u.az_mps2, u.q_rps, u.r_rps, va,
                                           self.cfg.attitude.align_tolerance_g)
            if tilt is not None:
                phi, theta = tilt
        att.initialise(phi, theta, self.cfg.attitude.initial_sd_rad)
        self.man.restart()  # its record of stage 1's corrections no longer joins the state
        self.bias.hold(u.time_s)
        b = self.bias.bias
        self._pf, self._qf, self._rf = u.p_rps - b.p, u.q_rps - b.q, u.r_rps - b.r
        self.fe.reseed_gyro(self._pf, self._qf, self._rf)
        self._count_reset("attitude", reason)
        if self.hdg.initialised and u.gap_s:
            self.headc.forget(reason)  # propagated by nothing during the gap: re-acquire it
        self.navc.drop_accumulated(u.time_s)

    # ------------------------------------------------------------ pressure
    def update_pressure(self, s: PressureSample) -> None:
        d = self.fe.pressure(s)
        if d is None:
            return
        self._est_valid = False
        self.altc.baro(d)
        self.navc.air_data(d)

    # ------------------------------------------------------------------ GPS
    def update_gps(self, fix: GpsFix) -> None:
        g = self.fe.gps(fix)
        if g is None:
            return
        if not self.att.initialised:
            self._reject("gps_before_attitude")
            return
        self._est_valid = False
        if g.fix.antenna_m is not None and self.hdg.initialised:  # the IMU's, not the antenna's (gps_lever_arm.py)
            g = fix_at_imu(g, self.att.phi, self.att.theta, self.hdg.psi, self._pf, self._qf, self._rf)
        if self._man_on:
            man = self.man
            man.fix(g.fix.time_s, g.vn_mps, g.ve_mps, g.speed_sd_mps, self._manoeuvre_heading, g.fix.delay_s)
            if man.tilt is not None:
                self._gps_tilt(man)
        self.navc.gps(g, (self._pf, self._qf, self._rf))
        self.altc.gps(g)

    def _manoeuvre_heading(self) -> Optional[tuple]:
        """Stage 2's heading and its σ for the manoeuvre reference (which floors σ at
        ``manoeuvre_heading_sd_rad`` for the residual, ``gps_tilt_heading_sd_rad`` for
        the tilt reference): the residual's heading axes must be the body's, which
        stage 1 turns into body axes with roll and pitch alone (the air velocity's
        direction is not: in a 70° bank at α 9° the nose points 8° into the turn)."""
        hdg = self.hdg
        if not hdg.initialised:
            return None
        return hdg.psi, math.sqrt(hdg.pp) if hdg.pp > 0.0 else 0.0

    def _gps_tilt(self, man: ManoeuvreReference) -> None:
        """Stage 1 corrected by the fix's tilt reference (manoeuvre.py); the correction is
        the manoeuvre reference's to account for and, like the accelerometer's, the
        gyro-bias integral's to learn from. The GPS acceleration is no steady-flight
        model, but in a turn it is only as good as stage 2's heading, whose error is slow:
        learning from it only below ``gps_tilt_bias_max_rate_rps``."""
        att, tilt, gb = self.att, man.tilt, self.bias
        assert tilt is not None
        p22 = att.p22
        att.correct_tilt(*tilt)
        gb.decay_attitude(p22, att.p22)
        man.tilt = None
        man.cphi += att.dphi
        man.ctheta += att.dtheta
        t = self._t_imu
        pf, qf, rf = self._pf, self._qf, self._rf
        if gb.k and t is not None and t >= gb.from_t and pf * pf + qf * qf + rf * rf < self._tilt_w2:
            gb.from_attitude(att.dphi, att.dtheta, math.sin(att.phi), math.cos(att.phi))
        att.dphi = att.dtheta = 0.0

    # ------------------------------------------------------------ estimate
    def _rejected_all(self) -> dict:
        """Input rejections plus the measurements the stages' gates refused."""
        out = dict(self.rejected)
        for name, n in (("accel_gated", self.att.rejected), ("mag_gated", self.hdg.rejected),
                        ("altitude_gated", self.alt.rejected)):
            if n:
                out[name] = out.get(name, 0) + n
        return out

    @property
    def estimate(self) -> Optional[Estimate]:
        if self._est_valid:
            return self._est
        att = self.att
        if not att.initialised:
            return None
        t = self._t_imu if self._t_imu is not None else NAN
        hdg, nav, alt, navc = self.hdg, self.nav, self.alt, self.navc
        if hdg.initialised:
            yaw, yaw_sd = hdg.psi, math.sqrt(hdg.pp)
        else:
            yaw = yaw_sd = NAN
        gps_ok = navc.gps_current(t)
        if nav.initialised and navc.frame is not None:
            x = nav.x
            lat, lon = navc.frame.to_latlon(x[0], x[1])
            north, east, vg, chi, wn, we = x
            n_sd, e_sd, vg_sd, chi_sd, wn_sd, we_sd = [math.sqrt(v) if v > 0.0 else 0.0 for v in nav.P.diagonal().tolist()]
        else:
            north = east = vg = chi = wn = we = lat = lon = NAN
            n_sd = e_sd = vg_sd = chi_sd = wn_sd = we_sd = NAN
        if alt.initialised:
            h, a, vz, dd = alt.at(t)  # at the IMU time, which may be seconds past the last pressure sample
            h_sd, vz_sd = math.sqrt(max(a, 0.0)), math.sqrt(max(dd, 0.0))
        else:
            h = h_sd = vz = vz_sd = NAN
        if self.fe.airspeed_measured or nav.initialised:
            va, va_sd = navc.airspeed(), navc.airspeed_sd()
        else:
            va = va_sd = NAN
        key = (self._n_rej, att.rejected, hdg.rejected, alt.rejected, self._n_resets)
        if key != self._counts_key:  # the dicts only change when something was counted
            self._counts_key = key
            self._counts = (self._rejected_all(), dict(self.resets))
        rejected, resets = self._counts
        # positional, through tuple.__new__ as the front-end builds its inputs: by
        # keyword, NamedTuple's __new__ cost ~2 µs of the ~7 µs an estimate took and
        # _make another 0.5 µs, at every 50 Hz output; the order and count are the
        # fields of mavekf.samples (tests/estimation/test_estimate_build.py)
        health = _tuple_new(EstimatorHealth, (
            att.healthy(self.sup.max_var),  # attitude_ok
            hdg.initialised and hdg.pp < 0.1225,  # heading_ok: σ_ψ < 0.35 rad
            nav.initialised and gps_ok,  # navigation_ok
            gps_ok,
            self.headc.source == "mag",  # mag_used
            self.fe.airspeed_measured,
            att.test_ratio, hdg.test_ratio, nav.test_ratio,
            rejected, resets,
        ))
        p11, p22 = att.p11, att.p22
        est = _tuple_new(Estimate, (
            t, att.phi, att.theta, yaw,
            math.sqrt(p11) if p11 > 0.0 else 0.0, math.sqrt(p22) if p22 > 0.0 else 0.0, yaw_sd,
            north, east, h, n_sd, e_sd, h_sd,
            lat, lon,
            vg, chi, vg_sd, chi_sd,
            wn, we, wn_sd, we_sd,
            va, va_sd, vz, vz_sd,
            self._pf, self._qf, self._rf, health,
        ))
        self._est = est
        self._est_valid = True
        return est
