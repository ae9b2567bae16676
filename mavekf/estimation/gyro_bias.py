"""The cascade's residual gyro-bias integral (an extension of the paper).

Stage 1 and stage 2 correct the Euler angles the gyro integrated; a steady
correction δφ, δθ, δψ per step means the gyro drifts the other way. With the
Euler-rate to body-rate mapping ``p = φ' − ψ' sinθ``,
``q = θ' cosφ + ψ' sinφ cosθ``, ``r = −θ' sinφ + ψ' cosφ cosθ`` the bias
integrates ``b -= k · M · δ`` with ``k = 1 / gyro_bias_time_constant_s``,
each axis clamped to ``gyro_bias_limit_rps`` (the ψ part with its own, slower
``gyro_bias_heading_time_constant_s``). It learns only while the body rates
are below ``gyro_bias_max_rate_rps`` and stage 1's manoeuvre share of the
accelerometer noise is below ``bias_max_manoeuvre_ratio`` × the steady share
(manoeuvres make the tilt reference wrong: docs/estimator.md §14), and not for
``2 τ`` after a stage (re)initialised (its convergence corrections are not a
bias). The front-end subtracts
:attr:`GyroBiasLearner.bias` from the rates before the low-pass.

The temperature slope (``gyro_bias_tempco_span_c``): the bias is
``b₀ + c ΔT``, ΔT the (low-passed) IMU temperature's change since the first
reading. The corrections ``Δ`` the integral made to the bias (per axis) since
the last temperature reading also teach the slope, ``c += Δ ΔT / (S² + ΔT²)``,
S the span: the normalised least-mean-squares step of the regression of the
bias on ΔT, which at ΔT = 0 leaves ``c`` alone and for |ΔT| ≫ S moves the
bias by at most twice the integral's own step. A temperature change moves
the bias by ``c × its change`` (:meth:`GyroBiasLearner.temperature`).
"""

from __future__ import annotations

import math

from .frontend import GyroBias
from .settings import AttitudeConfig


class GyroBiasLearner:
    __slots__ = ("bias", "k", "kh", "lim", "w2", "man_psd", "hold_s", "from_t", "heading_from_t",
                 "p", "t_p", "p_max", "attribute", "tq", "tr", "tm", "hp", "hq", "hr", "hm",
                 "span2", "c_lim", "temp_tau", "temp_c", "temp_t", "temp_ref", "cp", "cq", "cr", "mp", "mq", "mr")

    def __init__(self, cfg: AttitudeConfig, bias: GyroBias):
        self.bias = bias
        tb = cfg.gyro_bias_time_constant_s
        self.k = 1.0 / tb if tb > 0.0 else 0.0
        th = cfg.gyro_bias_heading_time_constant_s
        self.kh = (1.0 / th if th > 0.0 else self.k) if self.k else 0.0
        # stage 1's manoeuvre share of R, as a PSD, above which the tilt reference is not trusted
        self.man_psd = cfg.bias_max_manoeuvre_ratio * cfg.model_error_psd_m2ps3
        self.lim = cfg.gyro_bias_limit_rps
        self.w2 = cfg.gyro_bias_max_rate_rps**2
        self.hold_s = 2.0 * tb
        self.p_max = cfg.gyro_bias_relearn_max_gain
        self.attribute = cfg.gyro_bias_attribution
        self.span2 = cfg.gyro_bias_tempco_span_c**2 if self.k else 0.0  # 0: no slope
        self.c_lim = cfg.gyro_bias_tempco_limit_rps_per_c
        self.temp_tau = cfg.gyro_bias_temperature_tau_s
        self.clear()

    def clear(self) -> None:
        self.bias.clear()
        self.cp = self.cq = self.cr = 0.0
        self.mp = self.mq = self.mr = 0.0  # the bias after the last temperature reading
        self.temp_c = self.temp_t = self.temp_ref = math.nan  # no temperature yet
        self.from_t = math.inf  # set at alignment: no learning from the initial transient
        self.heading_from_t = math.inf
        self.p = 1.0  # the bias variance in units of its steady state (see step)
        self.t_p = -math.inf
        self.forget_attitude()
        self.forget_heading()

    # ---------------------------------------------------------- attribution
    # Which body rates made the error a correction removes (gyro_bias_attribution). The
    # pitch error grows by −(b_q cφ − b_r sφ) dt, the heading error by the body bias
    # along (−sθ, sφ cθ, cφ cθ) (the inverse Euler mapping the correction uses), and a
    # correction removes the fraction 1 − P⁺/P⁻ of the error accumulated so far, of
    # every past instant's share alike. So each trace is Σ g dt decayed by P⁺/P⁻ at each
    # correction, and its mean (over the same weights, ``tm``/``hm``) is the mapping
    # to use: the instant's where the geometry has not changed, the bank's for the
    # part of a correction after the roll-out that the bank made.
    def forget_attitude(self) -> None:
        self.tq, self.tr, self.tm = 0.0, 0.0, 0.0

    def forget_heading(self) -> None:
        self.hp, self.hq, self.hr, self.hm = 0.0, 0.0, 0.0, 0.0

    def accumulate(self, dt: float, sf: float, cf: float, st: float, ct: float) -> None:
        """One IMU step of the traces at roll ``sf, cf`` and pitch ``st, ct`` (sin, cos)."""
        self.tq += cf * dt
        self.tr -= sf * dt
        self.tm += dt
        self.hp -= st * dt
        self.hq += sf * ct * dt
        self.hr += cf * ct * dt
        self.hm += dt

    def decay_attitude(self, p_before: float, p_after: float) -> None:
        """Stage 1's pitch variance went from ``p_before`` (P⁻) to ``p_after`` (P⁺) in a correction."""
        if self.attribute and p_before > 0.0 and 0.0 <= (ratio := p_after / p_before) < 1.0:
            self.tq *= ratio
            self.tr *= ratio
            self.tm *= ratio

    def decay_heading(self, p_before: float, p_after: float) -> None:
        """Stage 2's variance went from ``p_before`` (P⁻) to ``p_after`` (P⁺) in a correction."""
        if self.attribute and p_before > 0.0 and 0.0 <= (ratio := p_after / p_before) < 1.0:
            self.hp *= ratio
            self.hq *= ratio
            self.hr *= ratio
            self.hm *= ratio

    def hold(self, t: float, heading: bool = False) -> None:
        """No learning for 2τ from ``t``: a stage (re)initialised."""
        if heading:
            self.heading_from_t = t + self.hold_s
            self.forget_heading()
        else:
            self.forget_attitude()
            self.from_t = t + self.hold_s
            self.p, self.t_p = 1.0, self.from_t  # learning starts at the steady gain

    def learns(self, t: float, pf: float, qf: float, rf: float) -> bool:
        """Whether a stage 1 correction at ``t`` with these rates teaches the bias."""
        return bool(self.k) and t >= self.from_t and pf * pf + qf * qf + rf * rf < self.w2

    def step(self, t: float, dt: float) -> None:
        """The gain of one learning IMU step at ``t``. The integral is the steady
        state of a scalar Kalman filter for a random-walk bias, gain 1/τ. Its
        variance, in units of the steady state, grows by Δt/τ whether it learns or
        not (the bias drifts meanwhile) and shrinks by p² dt/τ while it learns:
        after a pause of T (a long turn) the gain is (1 + T/τ)/τ, back to 1/τ
        within about τ, up to ``gyro_bias_relearn_max_gain``/τ."""
        p = self.p
        if t > self.t_p:
            p += (t - self.t_p) * self.k
            self.t_p = t
        p = p / (1.0 + p * dt * self.k)
        self.p = p if p < self.p_max else self.p_max

    # ---------------------------------------------------------- temperature
    def temperature(self, t: float, temp_c: float) -> None:
        """An IMU temperature reading at ``t`` (the cascade passes one every 0.2 s):
        the slope learns from the integral's corrections since the last reading,
        the temperature is low-passed, and the bias moves by the slope × its change.
        Between readings the slope costs nothing."""
        old = self.temp_c
        b = self.bias
        if old != old:  # the first reading: the slope's reference
            self.temp_c = self.temp_ref = temp_c
            self.temp_t = t
            self.mp, self.mq, self.mr = b.p, b.q, b.r
            return
        dt = t - self.temp_t
        if not dt > 0.0:
            return
        self.temp_t = t
        lim, clim = self.lim, self.c_lim
        cp, cq, cr = self.cp, self.cq, self.cr
        dT = old - self.temp_ref
        if self.span2 and dT:
            # the integral's corrections since the last reading (the only other writer of
            # the bias), one normalised LMS step of the regression of the bias on ΔT
            w = dT / (self.span2 + dT * dT)
            v = cp + (b.p - self.mp) * w
            cp = clim if v > clim else (-clim if v < -clim else v)
            v = cq + (b.q - self.mq) * w
            cq = clim if v > clim else (-clim if v < -clim else v)
            v = cr + (b.r - self.mr) * w
            cr = clim if v > clim else (-clim if v < -clim else v)
        a = dt / self.temp_tau if self.temp_tau > 0.0 else 1.0
        new = old + (a if a < 1.0 else 1.0) * (temp_c - old)
        self.temp_c = new
        # the bias at the new slope and temperature: b₀ + c ΔT with b₀ unchanged
        d = new - self.temp_ref
        v = b.p + cp * d - self.cp * dT
        b.p = lim if v > lim else (-lim if v < -lim else v)
        v = b.q + cq * d - self.cq * dT
        b.q = lim if v > lim else (-lim if v < -lim else v)
        v = b.r + cr * d - self.cr * dT
        b.r = lim if v > lim else (-lim if v < -lim else v)
        self.cp, self.cq, self.cr = cp, cq, cr
        self.mp, self.mq, self.mr = b.p, b.q, b.r

    def variance_ratio(self, t: float) -> float:
        """The bias variance at ``t`` in units of its steady state, grown since it
        last learnt (:meth:`step`): the factor on stages 1 and 2's process noise,
        which is mostly the residual bias (1 before learning starts)."""
        if not self.k or t < self.from_t:
            return 1.0
        p = self.p + (t - self.t_p) * self.k if t > self.t_p else self.p
        return p if p < self.p_max else self.p_max

    def from_attitude(self, dphi: float, dtheta: float, sf: float, cf: float) -> None:
        """The φ, θ part (call where :meth:`learns`, after :meth:`step`); ``sf, cf`` = sin φ, cos φ."""
        kb, lim, b = self.k * self.p, self.lim, self.bias
        v = b.p - kb * dphi
        b.p = lim if v > lim else (-lim if v < -lim else v)
        gq, gr = cf, -sf
        if self.attribute and self.tm > 0.0:
            gq, gr = self.tq / self.tm, self.tr / self.tm
        v = b.q - kb * dtheta * gq
        b.q = lim if v > lim else (-lim if v < -lim else v)
        v = b.r - kb * dtheta * gr
        b.r = lim if v > lim else (-lim if v < -lim else v)

    def from_heading(self, t: float, dpsi: float, phi: float, theta: float, pf: float, qf: float, rf: float) -> None:
        """The ψ part, after an accepted stage 2 correction ``dpsi``."""
        if not (self.learns(t, pf, qf, rf) and t >= self.heading_from_t):
            return
        kb, lim, b = self.kh * dpsi, self.lim, self.bias
        if self.attribute and self.hm > 0.0:
            m = self.hm
            gp, gq, gr = self.hp / m, self.hq / m, self.hr / m
        else:
            st, ct = math.sin(theta), math.cos(theta)
            gp, gq, gr = -st, math.sin(phi) * ct, math.cos(phi) * ct
        b.p = max(-lim, min(lim, b.p - kb * gp))
        b.q = max(-lim, min(lim, b.q - kb * gq))
        b.r = max(-lim, min(lim, b.r - kb * gr))
