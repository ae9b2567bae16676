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

Data flow per sample (the input checks, timing, temperature compensation,
prefilters, magnetometer calibration and air data are the shared input
front-end's, :mod:`.frontend`):

* IMU (every sample): temperature compensation → gyro low-pass → stage 1
  predict + accelerometer correction (eq 26 penalty, gate, saturation
  check) → stage 2 predict (ψ' from the corrected φ, θ) → stage 2
  magnetometer correction when the sample carries one → stage 3 inputs
  accumulated; stage 3's state is stepped every ``predict_period_s`` with
  the averaged ψ' and its covariance every ``covariance_period_s``.
* Pressure: temperature compensation → low-pass static and differential →
  density from static + temperature → airspeed (and σ_Va = σ_Δp/(ρ Va)) and
  standard-atmosphere altitude → altitude stage.
* GPS fix: B0 from the WMM at the first fix; navigation origin at the first
  good fix; stage 3 correction (position, speed, course when moving, wind
  pseudo-measurements with the handed-down σ_ψ, σ_Va); altitude stage GPS
  update; in two-stage mode (or when the magnetometer is silent) a heading
  pseudo-measurement from the wind triangle for stage 2.

Guards: non-finite or out-of-range inputs are rejected and counted by name
in ``health.rejected`` (gated measurements too: ``accel_gated``,
``mag_gated``, ``gps_north``, ...); dt ≤ 0 is skipped; a gap above
``max_imu_dt_s`` is not integrated but widens the attitude and heading
covariances by (``gap_rate_rps`` · gap)² while stage 3 dead-reckons across it;
a gap above ``reset_gap_s`` re-aligns; a change of ``boot`` resets everything.
A stage gated at every update for its ``divergence_time_s`` (attitude 5 s:
covariance re-opened; heading 30 s: re-aligned from the magnetometer;
navigation 10 s: re-initialised at the fix), or whose covariance exceeds its
limit, is reset, counted in ``health.resets`` and reported through
:meth:`pop_events`. Short GPS glitches and magnetic disturbances are thereby
held off rather than adopted.

Extensions beyond the paper (each documented where it is implemented):
altitude stage with the baro offset measured by GPS; wind pseudo-measurements
in heading axes; two-stage and no-airspeed variants of the wind triangle;
GPS latency compensation; in-flight alignment without the centripetal term;
joint 3-axis magnetometer gate; accelerometer model-error PSD.
"""

from __future__ import annotations

import math
from typing import Optional

import numpy as np

from mavekf.samples import Estimate, EstimatorHealth, GpsFix, ImuSample, PressureSample

from .altitude_stage import AltitudeStage
from .attitude_stage import AttitudeStage, accel_tilt
from .bookkeeping import EstimatorBookkeeping
from .events import notice, warning
from .frontend import GyroBias, ImuInput, InputFrontEnd
from .heading_stage import HeadingStage
from .magnetics import tilt_compensated_heading
from .navigation_stage import LocalFrame, NavigationStage, triangle_heading
from .settings import G0, EstimatorConfig

NAN = math.nan


class CascadedEKF(EstimatorBookkeeping):
    """The paper's three-stage cascade (or two-stage without magnetometer)."""

    def __init__(self, config: Optional[EstimatorConfig] = None):
        self.cfg = config if config is not None else EstimatorConfig()
        self._init_bookkeeping()
        self._n_rej = self._n_resets = 0
        self._wing = True  # the paper's platform; set_vehicle() says otherwise
        self._bias = GyroBias()  # learnt residual gyro bias, removed by the front-end
        # input checks, timing, calibration, prefilters, air data; kept across resets
        self.fe = InputFrontEnd(self.cfg, self._reject, self._event, self.reset_all,
                                gyro_bias=self._bias, use_mag=self.cfg.mode != "two_stage")
        self._setup()

    # ------------------------------------------------------------------ setup
    def _setup(self) -> None:
        c = self.cfg
        self.att = AttitudeStage(c.attitude)
        self.hdg = HeadingStage(c.heading)
        self.nav = NavigationStage(c.navigation)
        self.alt = AltitudeStage(c.altitude)
        fe = self.fe
        fe.restart()
        self.mag = fe.magnetics
        self._two_stage = c.mode == "two_stage"
        self._t_imu = None
        self._align = [0, 0.0, 0.0, 0.0, 0.0, 0.0]
        self._align_rot = 0.0  # gyro rotation during the alignment window, rad
        self._pf = self._qf = self._rf = 0.0
        self._t_press = None
        self._va_use = c.air_data.default_airspeed_mps
        self._baro_alt = NAN
        self._t_mag = None
        self._wind_mean = None  # running mean of the wind estimate while GPS is fused
        self._t_wind_mean = None
        self._heading_source = None
        self._t_gps = None
        self._gps_ok = False
        self._frame = None
        self._nav_dt = 0.0
        self._nav_pd = 0.0
        self._t_nav_dr = None
        self._t_dr_fuse = -math.inf
        self._alt_gps_ref = False
        self._att_gated_since = None
        self._att_reopened = False
        self._hdg_gated_since = None
        tb = c.attitude.gyro_bias_time_constant_s
        self._bias_k = 1.0 / tb if tb > 0.0 else 0.0
        self._bias_lim = c.attitude.gyro_bias_limit_rps
        self._bias_w2 = c.attitude.gyro_bias_max_rate_rps**2
        self._bias.clear()
        self._bias_from_t = math.inf  # set at alignment: no learning from the initial transient
        self._bias_hdg_from_t = math.inf
        self._nav_gated_since = None
        self._pd = 0.0
        self._est = None
        self._est_valid = False
        self._counts_key = None
        self._counts = ({}, {})
        self._att_maxvar = c.attitude.max_sd_rad**2
        self._vd_cap = min(math.radians(20.0), c.attitude.max_sd_rad) ** 2
        self._vd_bw = 2.0 * c.attitude.motion_bandwidth_hz
        self._att_maxrej = c.attitude.divergence_time_s
        self._nav_period = c.navigation.predict_period_s
        self._mag_timeout = c.heading.mag_timeout_s
        m = c.magnetics
        self._b0_configured = None not in (m.declination_deg, m.inclination_deg, m.intensity_gauss)
        self._hdg_maxvar = c.heading.max_sd_rad**2
        self._hdg_maxrej = c.heading.divergence_time_s
        self._cov_period = c.navigation.covariance_period_s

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

    # ------------------------------------------------------------- helpers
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
        t, dt, gap, p, q, r, ax, ay, az, pf, qf, rf, acc_ok, axes, mb, _ = u
        att = self.att
        self._t_imu = t
        if gap:
            if gap > self.cfg.guards.reset_gap_s and att.initialised:
                self._realign(u, f"IMU gap of {gap:.1f} s")
            else:
                # the aircraft kept flying: dead-reckon stage 3 over the gap
                # (last turn rate) or the next GPS fixes look like a jump;
                # fixes during the gap already carried it to _t_nav_dr
                dr = self._t_nav_dr
                span = t - dr if dr is not None and dr > t - gap else gap
                self._t_nav_dr = None
                if span > 0.0:
                    self._nav_dt += span
                    self._nav_pd += self._pd * span
                if att.initialised:
                    self._inflate_for_gap(gap)
            return
        p0, q0, r0 = self._pf, self._qf, self._rf  # the previous sample's rates
        self._pf, self._qf, self._rf = pf, qf, rf
        if not att.initialised:
            if acc_ok:
                self._align_step(ax, ay, az, pf, qf, rf, dt)
            return
        self._est_valid = False
        # Sampled body rates, integrated over dt: trapezoid (mean of this and
        # the previous sample) for the state, and the input-discretisation
        # error as process noise. The rate path between two samples is not
        # measured; its integral differs from the trapezoid by up to
        # ±½|Δω|dt (a change at one end of the interval); for a change at a
        # uniformly distributed instant the variance is (|Δω|dt)²/12, added
        # to roll, pitch and heading. At 100 Hz this is ~dt⁴ω̇²/12 (3e-10
        # rad² at ω̇ = 1 rad/s²: nothing); at a tlog's 1-4 Hz
        # it is degrees per step, so the accelerometer and magnetometer
        # dominate where gyro integration is that coarse. Weighted by
        # min(1, (2 f_b dt)²), f_b the airframe's rotational bandwidth: when
        # the sampling resolves the motion (Nyquist 1/(2dt) ≫ f_b, e.g. a
        # 50 Hz DataFlash log) what changes between samples is vibration
        # and noise, which aliases to a bounded error (and is in the process
        # PSD), not unresolved motion that accumulates.
        dp, dq, dr = pf - p0, qf - q0, rf - r0
        kb = self._vd_bw * dt
        kb = kb * kb if kb < 1.0 else 1.0
        vd = dt * dt * (dp * dp + dq * dq + dr * dr) * kb * (1.0 / 12.0)
        pm, qm, rm = pf - 0.5 * dp, qf - 0.5 * dq, rf - 0.5 * dr
        if vd:
            # ...up to (20°)², where the accelerometer model's small-angle
            # linearisation still holds (sin 20° = 0.342): a larger σ would let
            # one update jump to the wrong branch (roll through 180°) instead
            # of converging; beyond it the gate and resets handle real errors
            cap = self._vd_cap
            v = att.p11 + vd
            att.p11 = v if v < cap else (att.p11 if att.p11 > cap else cap)
            v = att.p22 + vd
            att.p22 = v if v < cap else (att.p22 if att.p22 > cap else cap)
        # predict on the interval's mean rates; the accelerometer model's
        # centripetal terms use the rates at the sample's own instant
        att.predict(pm, qm, rm, dt)
        if axes == 7:
            att.correct(ax, ay, az, pf, qf, rf, self._va_use if self._wing else 0.0, dt)
        elif axes:  # saturated axes are not fused, the others are
            att.correct(ax, ay, az, pf, qf, rf, self._va_use if self._wing else 0.0, dt,
                        axes & 1 != 0, axes & 2 != 0, axes & 4 != 0)
        if att.consecutive:
            since = self._att_gated_since
            if since is None:
                self._att_gated_since = t
            elif t - since > self._att_maxrej:
                self._att_gated_since = None
                if self._att_reopened:
                    # re-opening did not let the accelerometer back in: the
                    # state is off by more than a few σ (the vehicle tumbled,
                    # or lies upside down after a crash): re-align from it
                    self._att_reopened = False
                    self._realign(u, "accelerometer gated after re-opening: re-aligned from it")
                else:
                    att.reopen(self.cfg.attitude.initial_sd_rad)
                    self._att_reopened = True
                    self._count_reset("attitude", "accelerometer persistently gated: covariance re-opened")
        elif self._att_gated_since is not None:
            self._att_gated_since = None
            self._att_reopened = False
        if not (att.p11 < self._att_maxvar and att.p22 < self._att_maxvar):  # also catches NaN
            self._realign(u, "covariance diverged")
        # stage 2 predict with the corrected roll and pitch
        phi, theta = att.phi, att.theta
        sf, cf = math.sin(phi), math.cos(phi)
        pd = (qm * sf + rm * cf) / math.cos(theta)
        kb = self._bias_k
        if kb and t >= self._bias_from_t and pf * pf + qf * qf + rf * rf < self._bias_w2:
            # bias integral: a correction δφ, δθ per step means the gyro drifts the
            # other way; Euler-rate to body-rate mapping p = φ' − ψ' sθ,
            # q = θ' cφ + ψ' sφ cθ, r = −θ' sφ + ψ' cφ cθ (the ψ part at mag updates)
            dth = att.dtheta
            lim = self._bias_lim
            gb = self._bias
            b = gb.p - kb * att.dphi
            gb.p = lim if b > lim else (-lim if b < -lim else b)
            b = gb.q - kb * dth * cf
            gb.q = lim if b > lim else (-lim if b < -lim else b)
            b = gb.r + kb * dth * sf
            gb.r = lim if b > lim else (-lim if b < -lim else b)
        self._pd = pd
        hdg = self.hdg
        if hdg.initialised:  # stage 2 predict, inline: ψ += ψ' dt, P += Q dt
            psi = hdg.psi + pd * dt
            if psi > math.pi or psi <= -math.pi:
                psi = math.atan2(math.sin(psi), math.cos(psi))  # any size of step
            hdg.psi = psi
            hdg.pp += hdg.qpsd * dt + vd
        if mb is not None:
            self._mag_update(mb, t)
        # stage 3 input accumulation
        self._nav_dt += dt
        self._nav_pd += pd * dt
        if self._nav_dt >= self._nav_period:
            self._nav_step()

    def _align_step(self, ax, ay, az, p, q, r, dt=0.0) -> None:
        """Average the accelerometer and remove the centripetal term ω × v,
        v ≈ [Va, 0, 0], with the airspeed known at the end of the average (it
        is linear, so the mean of q and r suffices): a start in flight, e.g.
        in a turn, then aligns to gravity, not to the apparent vertical.

        The average is only a tilt if the vehicle did not rotate meanwhile:
        once the gyro says it turned by more than the alignment σ
        (``initial_sd_rad``) since the window began (a board turned by hand,
        ten samples at 4 Hz = 2.5 s), the window restarts at this sample and
        aligns from it alone (one sample's tilt, σ ≈ σ_a / g ≈ 3°, is within
        that σ)."""
        n = math.sqrt(ax * ax + ay * ay + az * az)
        if abs(n - G0) > self.cfg.attitude.align_tolerance_g * G0 * 2.0:
            self._reject("align_accel")
            return
        al = self._align
        need = max(1, self.cfg.attitude.align_samples)
        if al[0]:
            self._align_rot += math.sqrt(p * p + q * q + r * r) * dt
            if self._align_rot > self.cfg.attitude.initial_sd_rad:
                al[:] = [0, 0.0, 0.0, 0.0, 0.0, 0.0]
                need = 1
        else:
            self._align_rot = 0.0
        al[0] += 1
        al[1] += ax
        al[2] += ay
        al[3] += az
        al[4] += q
        al[5] += r
        if al[0] >= need:
            k = 1.0 / al[0]
            va = self._va_use if self._wing else 0.0
            gx, gy, gz = al[1] * k, al[2] * k - al[5] * k * va, al[3] * k + al[4] * k * va
            if abs(math.sqrt(gx * gx + gy * gy + gz * gz) - G0) > self.cfg.attitude.align_tolerance_g * G0:
                self._reject("align_accel")
                self._align = [0, 0.0, 0.0, 0.0, 0.0, 0.0]
                return
            phi, theta = accel_tilt(gx, gy, gz)
            self.att.initialise(phi, theta, self.cfg.attitude.initial_sd_rad)
            self.fe.aligned()  # the gyro low-pass runs from here
            self._bias_hold(self._t_imu)
            self._event(notice("aligned", f"attitude aligned: roll {math.degrees(phi):.1f} deg, pitch {math.degrees(theta):.1f} deg", "attitude"))

    def _bias_hold(self, t: float, heading: bool = False) -> None:
        """No bias learning for a while after a stage (re)initialises: its
        convergence corrections are not a gyro bias."""
        hold = 2.0 * self.cfg.attitude.gyro_bias_time_constant_s
        if heading:
            self._bias_hdg_from_t = t + hold
        else:
            self._bias_from_t = t + hold

    def _bias_steady(self) -> bool:
        return self._pf * self._pf + self._qf * self._qf + self._rf * self._rf < self._bias_w2

    def _bias_from_heading(self, dpsi: float) -> None:
        """The ψ part of the gyro-bias integral (see update_imu)."""
        phi, theta = self.att.phi, self.att.theta
        kb, lim = self._bias_k * dpsi, self._bias_lim
        st, ct = math.sin(theta), math.cos(theta)
        gb = self._bias
        gb.p = max(-lim, min(lim, gb.p + kb * st))
        gb.q = max(-lim, min(lim, gb.q - kb * math.sin(phi) * ct))
        gb.r = max(-lim, min(lim, gb.r - kb * math.cos(phi) * ct))

    @property
    def gyro_bias(self) -> tuple:
        """The learnt residual gyro bias (p, q, r), rad/s."""
        gb = self._bias
        return (gb.p, gb.q, gb.r)

    def _inflate_for_gap(self, dt: float) -> None:
        """A gap that was not integrated: the vehicle may have rotated by up
        to ``gap_rate_rps · dt`` meanwhile, so widen the covariances by that
        (roll/pitch capped at the alignment σ); a heading that became
        unknown (> 30°) is re-acquired from the next magnetometer or course."""
        g = self.cfg.guards.gap_rate_rps * dt
        cap = self.cfg.attitude.initial_sd_rad**2
        self._bias_hold(self._t_imu)  # the re-convergence corrections are not a bias
        att = self.att
        att.p11 = min(att.p11 + g * g, max(att.p11, cap))
        att.p22 = min(att.p22 + g * g, max(att.p22, cap))
        hdg = self.hdg
        if hdg.initialised:
            hdg.pp += g * g
            if hdg.pp > 0.5**2:
                hdg.initialised = False
                self._heading_source = None
                self._count_reset("heading", f"IMU gap of {dt:.1f} s: heading to be re-acquired")

    def _realign(self, u: ImuInput, reason: str) -> None:
        """Stage 1 (and the heading's trust) re-initialised from this sample."""
        ax, ay, az = u.ax_mps2, u.ay_mps2, u.az_mps2
        phi, theta = self.att.phi, self.att.theta  # kept if this sample is no tilt sensor
        if u.accel_ok:
            va = self._va_use if self._wing else 0.0
            gx, gy, gz = ax, ay - u.r_rps * va, az + u.q_rps * va
            if abs(math.sqrt(gx * gx + gy * gy + gz * gz) - G0) < self.cfg.attitude.align_tolerance_g * G0:
                phi, theta = accel_tilt(gx, gy, gz)
        self.att.initialise(phi, theta, self.cfg.attitude.initial_sd_rad)
        self._bias_hold(u.time_s)
        gb = self._bias
        self._pf, self._qf, self._rf = u.p_rps - gb.p, u.q_rps - gb.q, u.r_rps - gb.r
        self.fe.reseed_gyro(self._pf, self._qf, self._rf)
        self._count_reset("attitude", reason)
        if self.hdg.initialised and reason.startswith("IMU gap"):
            # heading propagated by nothing during the gap: re-acquire it
            self.hdg.initialised = False
            self._heading_source = None
            self._count_reset("heading", reason)
        self._nav_dt = self._nav_pd = 0.0

    # ------------------------------------------------------------ stage 2
    def _b0_measured(self, mb, b0) -> tuple:
        """Model field before B0 is known (no GPS fix yet, nothing
        configured): the default inclination (+60°) is wrong by ~130° in the
        southern hemisphere, and its vertical component alone makes the joint
        gate refuse every sample (heading then drifts on the gyro, or locks
        out). The vertical part and the intensity carry no heading
        information, so take them from this sample, levelled with the
        stage 1 roll/pitch, and keep only the declination of ``b0``: the
        update is then a tilt-compensated heading update."""
        phi, theta = self.att.phi, self.att.theta
        sf, cf = math.sin(phi), math.cos(phi)
        st, ct = math.sin(theta), math.cos(theta)
        u = sf * mb[1] + cf * mb[2]
        mhx = ct * mb[0] + st * u
        mhy = cf * mb[1] - sf * mb[2]
        md = -st * mb[0] + ct * u
        bh = math.hypot(mhx, mhy)
        d = math.atan2(b0[1], b0[0])
        return (bh * math.cos(d), bh * math.sin(d), md)

    def _mag_update(self, mb: tuple, t: float) -> None:
        """Stage 2 magnetometer update with a calibrated body-axes field
        (checked and decimated by the front-end)."""
        tm = self._t_mag
        dtm = t - tm if tm is not None and t > tm else 0.0
        att, hdg = self.att, self.hdg
        if self._heading_source != "mag" and (self._t_mag is None or t - self._t_mag > self._mag_timeout):
            self._event(notice("source", "magnetometer in use for heading", "heading"))
        self._t_mag = t
        b0 = self.mag.b0
        if self.mag.source == "default" and not self._b0_configured:
            b0 = self._b0_measured(mb, b0)
        if not hdg.initialised:
            psi = tilt_compensated_heading(mb, att.phi, att.theta, b0)
            hdg.initialise(psi, self.cfg.heading.initial_sd_rad)
            self._bias_hold(self._t_imu, heading=True)
            self._heading_source = "mag"
            self._event(notice("aligned", f"heading aligned from magnetometer: {math.degrees(psi):.1f} deg", "heading"))
            return
        self._heading_source = "mag"
        if hdg.correct_mag(mb, b0, att.phi, att.theta, att.p11, att.p12, att.p22, dtm) and self._bias_k \
                and t >= self._bias_from_t and t >= self._bias_hdg_from_t and self._bias_steady():
            self._bias_from_heading(hdg.dpsi)
        if not hdg.consecutive:
            self._hdg_gated_since = None
        elif self._hdg_gated_since is None:
            self._hdg_gated_since = t
        elif t - self._hdg_gated_since > self._hdg_maxrej:
            # gated for so long that the state, not the field, is the suspect
            psi = tilt_compensated_heading(mb, att.phi, att.theta, b0)
            hdg.initialise(psi, self.cfg.heading.initial_sd_rad)
            self._bias_hold(self._t_imu, heading=True)
            self._hdg_gated_since = None
            self._count_reset("heading", "magnetometer persistently gated: re-aligned from it")
        if not hdg.pp < self._hdg_maxvar or hdg.psi != hdg.psi:
            psi = tilt_compensated_heading(mb, att.phi, att.theta, b0)
            hdg.initialise(psi, self.cfg.heading.initial_sd_rad)
            self._bias_hold(self._t_imu, heading=True)
            self._count_reset("heading", "covariance diverged: re-aligned from the magnetometer")

    # ------------------------------------------------------------ stage 3
    def _airspeed_now(self) -> float:
        if self.fe.airspeed_measured:
            return self.fe.tas_mps
        nav = self.nav
        if nav.initialised:
            if self.hdg.initialised and self._heading_source == "mag":
                return nav.triangle_airspeed_along(self.hdg.psi)
            return nav.triangle_airspeed()
        return self.cfg.air_data.default_airspeed_mps

    def _nav_step(self) -> None:
        dt = self._nav_dt
        pd = self._nav_pd / dt if dt > 0.0 else 0.0
        self._nav_dt = self._nav_pd = 0.0
        t = self._t_imu
        self.fe.airspeed_fresh(t)  # reports a silent sensor
        if self._gps_ok and (t - self._t_gps) > self.cfg.navigation.gps_timeout_s:
            self._gps_ok = False
            self._event(warning("gps_lost", "GPS lost: navigation dead-reckoning", "navigation"))
        nav = self.nav
        if not nav.initialised:
            return
        self._va_use = va = self._airspeed_now()
        phi = self.att.phi
        psi = self.hdg.psi if self.hdg.initialised else nav.x[3]
        n = int(dt / self._nav_period + 0.5)
        if n <= 1:
            nav.predict_state(dt, va, phi, psi, pd)
        else:
            h = dt / n
            for _ in range(n):
                nav.predict_state(h, va, phi, psi, pd)
        if nav.cov_dt >= self._cov_period:
            nav.predict_covariance(va, phi, psi, pd)
        nc = self.cfg.navigation
        if (not self._gps_ok and nc.dead_reckon_period_s > 0.0 and self.fe.airspeed_measured
                and self.hdg.initialised and self._heading_source == "mag"
                and t - self._t_dr_fuse >= nc.dead_reckon_period_s and self.fe.triangle_valid()):
            # GPS lost: dead-reckon on the measured airspeed, the heading and
            # the last wind (eq 36 rows, as at a fix, without the GPS rows)
            self._t_dr_fuse = t
            wm = self._wind_mean
            if wm is not None and nc.gust_length_m > 0.0 and va > 0.0:
                # the gust part of the wind decays towards the mean over L/Va
                # (Gauss-Markov gust; the fixes no longer observe it)
                tw = self._t_wind_mean
                a = 1.0 - math.exp(-max(0.0, t - tw) * va / nc.gust_length_m) if tw is not None else 0.0
                self._t_wind_mean = t
                x = nav.x
                x[4] += a * (wm[0] - x[4])
                x[5] += a * (wm[1] - x[5])
            rows = nav.wind_rows(va, self._airspeed_sd(), psi, math.sqrt(self.hdg.pp), True, True)
            nav.predict_covariance(va, phi, psi, pd)
            before = dict(nav.rejected)
            nav.correct(rows, nc.sequential_updates)
            for k, v in nav.rejected.items():
                if v != before.get(k, 0):
                    self._reject(k)

    # ------------------------------------------------------------ pressure
    def update_pressure(self, s: PressureSample) -> None:
        d = self.fe.pressure(s)
        if d is None:
            return
        t, h = d.time_s, d.baro_alt_m
        alt = self.alt
        if d.restarted:
            alt.initialised = False
        self._t_press = t
        self._est_valid = False
        self._baro_first = not math.isfinite(self._baro_alt)
        self._baro_alt = h
        ac = self.cfg.altitude
        if not alt.initialised:
            alt.initialise(h, t, ac.baro_noise_m, ac.initial_bias_sd_m)
        elif self._baro_first:
            # GPS came first: this first baro sample measures the offset
            alt.predict_to(t)
            alt.reference(alt.h, math.sqrt(max(alt.P[0], 0.0)), h, ac.baro_noise_m, t)
        else:
            alt.predict_to(t)
            alt.update(h, ac.baro_noise_m**2, True)
            if not alt.healthy():
                alt.initialise(h, t, ac.baro_noise_m, ac.initial_bias_sd_m)
                self._count_reset("altitude", "covariance not finite")
        if d.tas_mps == d.tas_mps:  # a valid airspeed reading (not nan)
            self._va_use = d.tas_mps

    # ------------------------------------------------------------------ GPS
    def update_gps(self, fix: GpsFix) -> None:
        g = self.fe.gps(fix)
        if g is None:
            return
        nc = self.cfg.navigation
        t = fix.time_s
        if g.restarted:
            self._t_gps = None  # clock restarted without a boot change
        if not self.att.initialised:
            self._reject("gps_before_attitude")
            return
        self._est_valid = False
        if self._frame is None:
            self._frame = LocalFrame(fix.lat_deg, fix.lon_deg, fix.alt_m)
            b0_old = self.mag.b0
            self._event(notice("field", self.mag.set_location(fix.lat_deg, fix.lon_deg, fix.alt_m)))
            b0 = self.mag.b0
            dd = math.atan2(b0[1], b0[0]) - math.atan2(b0_old[1], b0_old[0])
            if dd and self.hdg.initialised and self._heading_source == "mag":
                # the heading was referenced to the old declination: move it by
                # the change instead of letting the gate refuse the new field
                hdg = self.hdg
                hdg.psi = math.atan2(math.sin(hdg.psi + dd), math.cos(hdg.psi + dd))
                self._hdg_gated_since = None
                self._event(notice("field", f"heading moved {math.degrees(dd):+.1f} deg to the local declination", "heading"))
            self._event(notice("origin", f"navigation origin {fix.lat_deg:.6f}, {fix.lon_deg:.6f}, {fix.alt_m:.1f} m", "navigation"))
        n, e = self._frame.to_ne(fix.lat_deg, fix.lon_deg)
        sd_pos, sd_v = g.pos_sd_m, g.speed_sd_mps
        gs, chi = fix.groundspeed_mps, fix.course_rad
        nav = self.nav
        # Latency (extension): the fix describes time_s, the state is at the
        # last IMU time. Carry the measurement forward with its own velocity
        # and the filter's turn rate (first order), up to max_gps_lag_s.
        lag = self._t_imu - t if self._t_imu is not None else 0.0
        if nc.compensate_gps_lag and 0.0 < lag <= nc.max_gps_lag_s:
            n += gs * math.cos(chi) * lag
            e += gs * math.sin(chi) * lag
            if nav.initialised and gs >= nc.min_course_speed_mps:
                x = nav.x
                v = x[2] if x[2] > nc.min_groundspeed_mps else nc.min_groundspeed_mps
                psi_l = self.hdg.psi if self.hdg.initialised else x[3]
                chi += G0 / v * math.tan(self.att.phi) * math.cos(x[3] - psi_l) * lag
        gap = self._t_gps is not None and t - self._t_gps > self.cfg.guards.reset_gap_s
        if not nav.initialised or gap:
            if gap and nav.initialised:
                self._count_reset("navigation", f"GPS gap of {t - self._t_gps:.1f} s")
            self._nav_init(n, e, gs, chi, sd_pos)
        else:
            if self._nav_dt > 0.0:
                self._nav_step()
            if self._t_imu is not None and t - self._t_imu > self.fe.imu_max_dt_s:
                self._nav_dead_reckon(t)  # no IMU lately: carry the state to the fix
            va = self._airspeed_now()
            psi = self.hdg.psi
            heading_known = self.hdg.initialised and self._heading_source == "mag"
            rows = nav.gps_rows(n, e, gs, chi, sd_pos, sd_v)
            sd_va = self._airspeed_sd() if self.fe.airspeed_measured else 0.0
            if self.fe.triangle_valid():
                rows += nav.wind_rows(va, sd_va, psi, math.sqrt(self.hdg.pp), self.fe.airspeed_measured, heading_known)
            nav.predict_covariance(self._va_use, self.att.phi, psi if self.hdg.initialised else nav.x[3], self._pd)
            before = dict(nav.rejected)
            nav.correct(rows, nc.sequential_updates)
            for k, v in nav.rejected.items():
                if v != before.get(k, 0):
                    self._reject(k)
            if (nav.rejected.get("gps_north", 0) != before.get("gps_north", 0)
                    or nav.rejected.get("gps_east", 0) != before.get("gps_east", 0)):
                if self._nav_gated_since is None:
                    self._nav_gated_since = t
            else:
                self._nav_gated_since = None
            # a glitch is held off for divergence_time_s; longer means the state is wrong
            nav.consecutive = (self._nav_gated_since is not None
                               and t - self._nav_gated_since > nc.divergence_time_s)
            if not nav.healthy():
                self._nav_gated_since = None
                self._count_reset("navigation", "covariance or innovations diverged")
                self._nav_init(n, e, gs, chi, sd_pos)
        if nav.initialised:  # the mean wind (for dead-reckoning, see _nav_step)
            tw = self._t_wind_mean
            wm = self._wind_mean
            if wm is None or tw is None or not t > tw:
                self._wind_mean = (nav.x[4], nav.x[5])
            else:
                a = (t - tw) / nc.wind_mean_time_constant_s
                a = a if a < 1.0 else 1.0
                self._wind_mean = (wm[0] + a * (nav.x[4] - wm[0]), wm[1] + a * (nav.x[5] - wm[1]))
            self._t_wind_mean = t
        self._t_gps = t
        if not self._gps_ok:
            self._event(notice("gps_fused", "GPS fused", "navigation"))
        self._gps_ok = True
        self._heading_from_course(t, gs)
        self._va_use = self._airspeed_now()
        # altitude stage
        ac = self.cfg.altitude
        if ac.enabled and fix.fix_type >= 3:
            sd = g.alt_sd_m * ac.gps_alt_weight
            alt = self.alt
            baro_ok = math.isfinite(self._baro_alt) and self._t_press is not None and t - self._t_press < 2.0
            if not self._alt_gps_ref:
                # first GPS altitude: measure the baro offset instead of gating against it
                if baro_ok:
                    alt.reference(fix.alt_m, sd, self._baro_alt, ac.baro_noise_m, t)
                    self._event(notice("info", f"baro offset from GPS altitude: {alt.b:+.1f} m", "altitude"))
                else:
                    alt.initialise(fix.alt_m, t, sd, ac.initial_bias_sd_m)
                self._alt_gps_ref = True
            else:
                alt.predict_to(t)
                alt.update(fix.alt_m, sd * sd, False)
                if alt.consecutive > 10:
                    if baro_ok:
                        alt.reference(fix.alt_m, sd, self._baro_alt, ac.baro_noise_m, t)
                    else:
                        alt.initialise(fix.alt_m, t, sd, ac.initial_bias_sd_m)
                    self._count_reset("altitude", "GPS altitude persistently rejected: baro offset re-measured")

    def _nav_dead_reckon(self, t: float) -> None:
        """Predict stage 3 to time ``t`` with the last inputs (IMU silent)."""
        t0 = self._t_nav_dr if self._t_nav_dr is not None and self._t_nav_dr > self._t_imu else self._t_imu
        dt = t - t0
        if not dt > 0.0:
            return
        self._t_nav_dr = t
        nav = self.nav
        psi = self.hdg.psi if self.hdg.initialised else nav.x[3]
        n = max(1, int(dt / self._nav_period))
        for _ in range(n):
            nav.predict_state(dt / n, self._va_use, self.att.phi, psi, self._pd)

    def _nav_init(self, n, e, gs, chi, sd_pos) -> None:
        nc = self.cfg.navigation
        wn = we = 0.0
        wsd = nc.initial_wind_sd_mps
        # wind from the triangle only with a trusted airspeed and heading;
        # otherwise 0 with initial_wind_sd_mps (the rows then learn it)
        if (self.fe.airspeed_measured and self.hdg.initialised and self._heading_source == "mag"
                and self.fe.triangle_valid()):
            psi = self.hdg.psi
            wn = gs * math.cos(chi) - self.fe.tas_mps * math.cos(psi)
            we = gs * math.sin(chi) - self.fe.tas_mps * math.sin(psi)
        chi_sd = nc.initial_course_sd_rad if gs >= nc.min_course_speed_mps else math.pi
        self.nav.initialise(n, e, gs, chi, wn, we, (sd_pos, sd_pos, nc.initial_speed_sd_mps, chi_sd, wsd, wsd))
        self._nav_dt = self._nav_pd = 0.0
        self._event(notice("aligned", f"navigation initialised: ground speed {gs:.1f} m/s, wind {wn:.1f}/{we:.1f} m/s", "navigation"))

    def _heading_from_course(self, t: float, gs: float) -> None:
        """Two-stage mode, or magnetometer silent: heading from the triangle."""
        hc = self.cfg.heading
        mag_fresh = self._t_mag is not None and (self._t_imu - self._t_mag) <= hc.mag_timeout_s
        if not self._two_stage and mag_fresh:
            return
        if gs < self.cfg.navigation.min_course_speed_mps or not self.nav.initialised:
            return
        psi, grad = triangle_heading(self.nav.x)
        var = float(grad @ self.nav.P @ grad) + hc.course_heading_noise_rad**2
        hdg = self.hdg
        if not hdg.initialised or self._heading_source != "course":
            hdg.initialise(psi, max(hc.course_initial_sd_rad, math.sqrt(var)))
            self._bias_hold(self._t_imu, heading=True)
            if self._heading_source != "course":
                self._event(notice("source", f"heading from GPS course and wind triangle: {math.degrees(psi):.1f} deg", "heading"))
            self._heading_source = "course"
            return
        if (hdg.correct_heading(psi, var) and self._bias_k and t >= self._bias_from_t
                and t >= self._bias_hdg_from_t and self._bias_steady()):
            self._bias_from_heading(hdg.dpsi)
        if hdg.consecutive > 5:
            hdg.initialise(psi, hc.course_initial_sd_rad)
            self._bias_hold(self._t_imu, heading=True)
            self._count_reset("heading", "course-derived heading persistently rejected")

    def _airspeed_sd(self) -> float:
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

    def _rejected_all(self) -> dict:
        """Input rejections plus the measurements the stages' gates refused."""
        out = dict(self.rejected)
        for name, n in (("accel_gated", self.att.rejected), ("mag_gated", self.hdg.rejected),
                        ("altitude_gated", self.alt.rejected)):
            if n:
                out[name] = out.get(name, 0) + n
        return out

    # ------------------------------------------------------------ estimate
    @property
    def estimate(self) -> Optional[Estimate]:
        if self._est_valid:
            return self._est
        att = self.att
        if not att.initialised:
            return None
        t = self._t_imu if self._t_imu is not None else NAN
        hdg, nav, alt = self.hdg, self.nav, self.alt
        if hdg.initialised:
            yaw, yaw_sd = hdg.psi, math.sqrt(hdg.pp)
        else:
            yaw = yaw_sd = NAN
        gps_ok = self._gps_ok and self._t_gps is not None and (t - self._t_gps) <= self.cfg.navigation.gps_timeout_s
        if nav.initialised:
            x = nav.x
            lat, lon = self._frame.to_latlon(x[0], x[1])
            north, east, vg, chi, wn, we = x
            n_sd, e_sd, vg_sd, chi_sd, wn_sd, we_sd = [math.sqrt(v) if v > 0.0 else 0.0 for v in nav.P.diagonal().tolist()]
        else:
            north = east = vg = chi = wn = we = lat = lon = NAN
            n_sd = e_sd = vg_sd = chi_sd = wn_sd = we_sd = NAN
        if alt.initialised:
            a, b, c, dd, ee, ff = alt.P
            h, h_sd, vz, vz_sd = alt.h, math.sqrt(max(a, 0.0)), alt.v, math.sqrt(max(dd, 0.0))
        else:
            h = h_sd = vz = vz_sd = NAN
        if self.fe.airspeed_measured or nav.initialised:
            va, va_sd = self._airspeed_now(), self._airspeed_sd()
        else:
            va = va_sd = NAN
        key = (self._n_rej, att.rejected, hdg.rejected, alt.rejected, self._n_resets)
        if key != self._counts_key:  # the dicts only change when something was counted
            self._counts_key = key
            self._counts = (self._rejected_all(), dict(self.resets))
        rejected, resets = self._counts
        health = EstimatorHealth(
            att.healthy(self._att_maxvar),
            hdg.initialised and hdg.pp < 0.1225,  # σ_ψ < 0.35 rad
            nav.initialised and gps_ok,
            gps_ok,
            self._heading_source == "mag",
            self.fe.airspeed_measured,
            att.test_ratio,
            hdg.test_ratio,
            nav.test_ratio,
            rejected,
            resets,
        )
        p11, p22 = att.p11, att.p22
        # positional (field order of mavekf.samples.Estimate): about twice as fast as keywords
        est = Estimate(
            t, att.phi, att.theta, yaw,
            math.sqrt(p11) if p11 > 0.0 else 0.0, math.sqrt(p22) if p22 > 0.0 else 0.0, yaw_sd,
            north, east, h, n_sd, e_sd, h_sd, lat, lon,
            vg, chi, vg_sd, chi_sd, wn, we, wn_sd, we_sd,
            va, va_sd, vz, vz_sd, self._pf, self._qf, self._rf, health,
        )
        self._est = est
        self._est_valid = True
        return est
