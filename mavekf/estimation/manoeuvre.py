"""Stage 1's manoeuvre reference: the inertial acceleration that GPS velocity reveals.

Why (a departure from the paper, docs/estimator.md §14)
================================================================

Stage 1 reads the accelerometer as a tilt sensor under the steady-flight
model: the expected specific force is ``ω × v_b − R_n^b g`` with
``v_b = Va [cosθ, 0, sinθ]`` (Beard & McLain §8.6). Whatever else accelerates
the aircraft is read as tilt: the take-off run and any change of airspeed
(``V̇a`` along x), an angle of attack that differs from the pitch angle (in a
70° bank at 3 g, ``q Va (sin α − sin θ)`` is metres per second squared on x),
sideslip, a wrong airspeed scale in ``ω × v``. The GPS velocity sees the
true inertial acceleration, lagged and at 5-10 Hz: ArduPilot's DCM
(AP_AHRS_DCM::drift_correction) integrates the accelerometer in the earth
frame between two GPS fixes, delays that sum by one GPS interval to match the
receiver's lag, and compares it with the velocity change of the fixes plus
gravity; the cross product of the two vectors is its tilt error. Our stage 1
keeps its own instantaneous model and takes from the GPS only what the model
does not explain, so that the fast part (turn entry: the gyro times Va) stays
instantaneous and the slow part (take-off acceleration, α in a sustained
bank, the airspeed scale) comes from the GPS:

* at every navigation step the model's inertial acceleration in heading axes
  ``a_H = R_y(θ)ᵀ R_x(φ)ᵀ (ω × v_b)`` is integrated, together with stage 2's
  heading's cosine and sine (for the interval's mean heading);
* a fix at ``t_k`` (its ``time_s`` minus the receiver delay ``gps_delay_s``:
  the instant the velocity describes) and the previous one give
  ``Δv_gps − ∫ a_model dt`` over the same interval ``[t_{k−1}, t_k]``, read
  from the integrals at those instants: the residual inertial acceleration,
  mean over the interval, north and east;
* the GPS acceleration is rotated into *heading axes* (x forward-horizontal,
  y right-horizontal) with the interval's mean rotation ``[c̄, s̄]`` (the mean of
  cos ψ, sin ψ over the interval; ``(c̄ an + s̄ ae)/(c̄² + s̄²)``... is exact for an
  acceleration fixed in heading axes), not with the heading at the time the fix
  arrives: in a 0.95 rad/s turn the interval's middle is ~0.2 s (11°) older, and
  11° of a 27 m/s² turn is 5 m/s² along x. In a steady turn the residual is fixed to
  the airframe, so in heading axes it does not rotate with the turn and stays
  valid until the next fix although it is ~0.2-0.4 s old when used;
* it is low-passed (``residual_time_constant_s``: differentiated GPS velocity
  is noisy, 2 σ_v² / Δt² per axis), and stage 1 adds its body-axes form
  ``R_x(φ) R_y(θ) [hx, hy, 0]`` to the expected specific force (its
  Jacobian is in :mod:`~mavekf.estimation.attitude_stage`).

The tilt reference (``tilt_reference``; ArduPilot's DCM does this alone)
============================================================================

The residual corrects the steady model where it is off for seconds (take-off,
α in a held bank); what changes faster than the GPS differences (gusts, turn
entry) stays in stage 1's model-error noise, so in steady flight the
accelerometer is weighted as a tilt sensor with ~0.5 m/s² of model error. The
*measured* specific force does not have that error: over the same fix
interval its mean, turned into heading axes with stage 1's roll and pitch,

    f̄_H = (1/Δt) ∫ R_y(θ)ᵀ R_x(φ)ᵀ f_b dt     (x, y rows)

is the horizontal inertial acceleration the GPS velocity change measures,
whatever the aircraft did in between; a roll or pitch error turns g into it.
Each fix then gives stage 1 two scalar measurements ``z = a_gps,H``,
``h = f̄_H`` with ``C = (1/Δt) ∫ ∂f_H/∂(φ, θ) dt`` (both integrated here every
navigation step; the specific force as the mean of the step's IMU samples).
The interval ends the receiver lag before the fix arrives, and stage 1 has
been corrected since by ``Δc`` (its corrections are summed here, their
interval mean kept): the innovation is carried to the present state,
``y = z − f̄_H − C Δc`` (a test shows the same correction counted twice
without it). Noise per axis: the velocity difference ``2σ_v²/Δt²``; the
heading that turns the GPS acceleration (``|a| σ_ψ`` across it, σ_ψ at least
``gps_tilt_heading_sd_rad``); the lag's uncertainty times the jerk (north and
east, so that a steady turn's ``ω × a`` counts).

The vertical residual is not observed (GPS_RAW_INT carries no vertical
velocity) and taken as zero. The residual's uncertainty — GPS noise after the
low-pass, plus how much it changed from one fix to the next (what its lag can
be wrong by) — is returned as a PSD for stage 1's measurement noise.

Plain floats; one call per navigation step and one per GPS fix.
"""

from __future__ import annotations

import math
from bisect import bisect_left
from collections import deque
from typing import Optional


class ManoeuvreReference:
    """Residual inertial acceleration in heading axes from GPS velocity differences.

    ``hx``, ``hy`` (m/s²) are the residual (zero until two fixes are in and
    whenever the last one is older than ``timeout_s``); ``psd`` its
    uncertainty as a PSD, (m/s²)²·s."""

    __slots__ = ("delay", "tau", "timeout", "max_interval", "corr_time", "period", "pending", "hist", "sn", "se",
                 "sc", "ss", "t_last", "prev", "fx", "fy", "hx", "hy", "psd", "t_fix", "n_fixes",
                 "heading_sd", "tilt_on", "tilt_heading_sd", "lag_sd", "fa1", "fa2", "fa3", "cphi", "ctheta",
                 "sfx", "sfy", "sjxp", "sjxt", "sjyp", "scp", "sct", "a_prev", "tilt")

    def __init__(self, gps_delay_s: float, residual_time_constant_s: float, timeout_s: float = 1.5,
                 max_interval_s: float = 1.1, history_s: float = 3.0, period_s: float = 0.02,
                 heading_sd_rad: float = 0.0, tilt_reference: bool = False, tilt_heading_sd_rad: float = 0.02,
                 lag_sd_s: float = 0.04):
        self.heading_sd = heading_sd_rad  # least σ_ψ for the residual (manoeuvre_heading_sd_rad)
        self.tilt_on = tilt_reference
        self.tilt_heading_sd = tilt_heading_sd_rad
        self.lag_sd = lag_sd_s
        self.delay = gps_delay_s
        self.tau = residual_time_constant_s
        self.timeout = timeout_s
        self.max_interval = max_interval_s
        self.corr_time = max(residual_time_constant_s, 0.2)
        self.period = period_s
        self.pending = 0.0
        self.hist: deque = deque(maxlen=max(8, int(history_s / max(period_s, 1e-3)) + 2))
        self.restart()

    def restart(self) -> None:
        self.hist.clear()
        self.sn = self.se = 0.0
        self.sc = self.ss = 0.0  # ∫cos ψ dt, ∫sin ψ dt
        # the tilt reference: the measured specific force in heading axes (x, y) and its
        # Jacobian ∂/∂(φ, θ) integrated, and the integral of stage 1's cumulative corrections
        self.fa1 = self.fa2 = self.fa3 = 0.0  # ∫f_b dt over the pending step
        self.cphi = self.ctheta = 0.0  # stage 1's corrections summed (its state = gyro path + these)
        self.sfx = self.sfy = self.sjxp = self.sjxt = self.sjyp = 0.0
        self.scp = self.sct = 0.0
        self.a_prev: Optional[tuple] = None  # the last interval's GPS acceleration (heading axes)
        self.tilt: Optional[tuple] = None  # (yx, yy, jxp, jxt, jyp, rx, ry) of the last fix, until taken
        self.t_last: Optional[float] = None
        self.prev: Optional[tuple] = None  # (t, vn, ve, sums at t)
        self.fx = self.fy = 0.0  # low-passed residual
        self.hx = self.hy = 0.0  # ... shrunk: what stage 1 uses
        self.psd = 0.0
        self.t_fix = -math.inf
        self.n_fixes = 0

    def step(self, t: float, dt: float, phi: float, theta: float, p: float, q: float, r: float, va: float,
             psi: float, ax: float = 0.0, ay: float = 0.0, az: float = 0.0,
             dphi: float = 0.0, dtheta: float = 0.0) -> None:
        """One IMU sample (``psi`` stage 2's heading, ``ax ay az`` the specific
        force, ``dphi dtheta`` stage 1's correction at this sample): integrate
        once every ``period_s`` (the model's acceleration is smooth on that
        scale; every sample would cost more), the specific force as its mean
        over the step."""
        pend = self.pending + dt
        self.cphi += dphi
        self.ctheta += dtheta
        if self.tilt_on:
            self.fa1 += ax * dt
            self.fa2 += ay * dt
            self.fa3 += az * dt
        if pend >= self.period:
            self.accumulate(t, pend, phi, theta, p, q, r, va, psi)
            pend = 0.0
        self.pending = pend

    def accumulate(self, t: float, dt: float, phi: float, theta: float,
                   p: float, q: float, r: float, va: float, psi: float) -> None:
        """Integrate the model's inertial acceleration ``ω × Va[cosθ, 0, sinθ]`` in
        heading axes, and the heading's cosine and sine, over the step ``dt`` ending at ``t``;
        with the tilt reference also the measured specific force (the mean of the step's
        samples, :meth:`step`) in heading axes and its Jacobian."""
        if self.t_last is not None and t - self.t_last > self.max_interval:
            self.restart()  # a gap: the integrals no longer join up
        sf, cf, st, ct = math.sin(phi), math.cos(phi), math.sin(theta), math.cos(theta)
        a1 = q * va * st
        a2 = (r * ct - p * st) * va
        a3 = -q * va * ct
        self.sn += (ct * a1 + st * (sf * a2 + cf * a3)) * dt  # heading axes: R_y(θ)ᵀ R_x(φ)ᵀ a_b
        self.se += (cf * a2 - sf * a3) * dt
        self.sc += math.cos(psi) * dt
        self.ss += math.sin(psi) * dt
        if self.tilt_on:
            # f_H = R_y(θ)ᵀ R_x(φ)ᵀ f_b (x, y) and ∂f_H/∂(φ, θ) (∂fy/∂θ = 0), times dt:
            # the step's ∫f_b dt stands for f_b dt
            f1, f2, f3 = self.fa1, self.fa2, self.fa3
            self.fa1 = self.fa2 = self.fa3 = 0.0
            u = sf * f2 + cf * f3
            fy = cf * f2 - sf * f3
            self.sfx += ct * f1 + st * u
            self.sfy += fy
            self.sjxp += st * fy
            self.sjxt += ct * u - st * f1
            self.sjyp -= u
            self.scp += self.cphi * dt
            self.sct += self.ctheta * dt
        self.t_last = t
        self.hist.append((t, self.sn, self.se, self.sc, self.ss, self.sfx, self.sfy, self.sjxp, self.sjxt, self.sjyp,
                          self.scp, self.sct))

    def _sums_at(self, t: float):
        """The integrals at ``t`` (linear between the two steps around it); None outside the history."""
        h = self.hist
        if not h or t < h[0][0] or t > h[-1][0] + self.max_interval:
            return None
        if t >= h[-1][0]:
            return h[-1][1:]
        i = bisect_left(h, (t,))
        if i == 0:
            return h[0][1:]
        a, b = h[i - 1], h[i]
        w = (t - a[0]) / (b[0] - a[0]) if b[0] > a[0] else 1.0
        return tuple(a[k] + w * (b[k] - a[k]) for k in range(1, 12))

    def fix(self, t_fix: float, vn: float, ve: float, sd_v: float, heading, delay_s: Optional[float] = None) -> bool:
        """A new GPS velocity (north, east, m/s, σ per axis ``sd_v``) stamped ``t_fix``;
        ``heading()`` gives stage 2's heading (rad) and its σ, or None (the
        heading itself is taken from the integrals, at the interval's instants).
        ``delay_s``: the fix's own receiver lag (else ``gps_delay_s``).
        Returns whether the residual was updated."""
        t = t_fix - (self.delay if delay_s is None else delay_s)
        s = self._sums_at(t)
        prev = self.prev
        self.prev = (t, vn, ve, s) if s is not None else None
        if s is None or prev is None or prev[3] is None:
            return False
        dt = t - prev[0]
        if not 0.02 < dt <= self.max_interval:
            return False
        hd = heading()
        if hd is None:
            return False
        sd_psi = hd[1] if hd[1] > self.heading_sd else self.heading_sd
        s0 = prev[3]
        c, sn_ = (s[2] - s0[2]) / dt, (s[3] - s0[3]) / dt  # the interval's mean rotation
        n2 = c * c + sn_ * sn_
        if not n2 > 0.25:  # turned by more than ~120° within the interval (or no heading): no mean
            return False
        c, sn_ = c / n2, sn_ / n2
        an, ae = (vn - prev[1]) / dt, (ve - prev[2]) / dt
        # a heading error σ_ψ turns the GPS acceleration by σ_ψ: in a 70° bank
        # (27 m/s²) 2° of heading is ~1 m/s² of residual
        var_psi = (an * an + ae * ae) * sd_psi * sd_psi
        gx = c * an + sn_ * ae  # the GPS acceleration in heading axes
        gy = -sn_ * an + c * ae
        if self.tilt_on:
            self._tilt(gx, gy, an, ae, s, s0, dt, sd_v, hd[1])
        hx = gx - (s[0] - s0[0]) / dt
        hy = gy - (s[1] - s0[1]) / dt
        stale = t_fix - self.t_fix > self.timeout
        a = 1.0 if stale or self.tau <= 0.0 else dt / (self.tau + dt)
        fx, fy = self.fx, self.fy
        dx, dy = hx - fx, hy - fy
        fx += a * dx
        fy += a * dy
        self.fx, self.fy = fx, fy
        # GPS noise of a velocity difference, 2σ_v²/Δt² per axis, after the
        # low-pass (variance × a/(2−a)), both axes
        noise = 4.0 * sd_v * sd_v / (dt * dt) * (a / (2.0 - a)) + var_psi
        # Shrunk towards zero by m²/(m² + noise) (the least-squares weight of a
        # noisy estimate of a residual of size m): in steady flight, where
        # the residual is GPS noise, the steady model is left alone; in a
        # manoeuvre the residual is used whole. The error that remains,
        # m²·noise/(m² + noise), plus the step the residual took (what its lag
        # can be wrong by), enters stage 1 as a PSD over its correlation time.
        m2 = fx * fx + fy * fy
        w = m2 / (m2 + noise) if m2 + noise > 0.0 else 0.0
        ux, uy = w * fx - self.hx, w * fy - self.hy  # the step of what stage 1 uses
        self.hx, self.hy = w * fx, w * fy
        var = w * noise + ux * ux + uy * uy
        self.psd = 2.0 * var * self.corr_time
        self.t_fix = t_fix
        self.n_fixes += 1
        return True

    def _tilt(self, gx: float, gy: float, an: float, ae: float, s: tuple, s0: tuple, dt: float, sd_v: float,
              sd_psi: float) -> None:
        """The tilt reference of one fix interval: the GPS acceleration ``gx, gy``
        (heading axes) against the mean measured specific force there, as a
        measurement of stage 1's roll and pitch (:attr:`tilt`, taken by
        :meth:`AttitudeStage.correct_tilt`). The state has been corrected by
        ``Δc`` since the interval (its mean); the innovation is carried to the
        present state with the interval's Jacobian: ``y − J Δc``."""
        fx, fy = (s[4] - s0[4]) / dt, (s[5] - s0[5]) / dt
        jxp, jxt, jyp = (s[6] - s0[6]) / dt, (s[7] - s0[7]) / dt, (s[8] - s0[8]) / dt
        ox, oy = self.cphi - (s[9] - s0[9]) / dt, self.ctheta - (s[10] - s0[10]) / dt
        yx = gx - fx - (jxp * ox + jxt * oy)
        yy = gy - fy - jyp * ox
        # noise: the velocity difference (2σ_v²/Δt² per axis); the heading that turns the
        # GPS acceleration into heading axes (|a| σ_ψ across it); the lag's uncertainty
        # (jerk × σ_τ: the acceleration's change since the last interval over Δt, north and
        # east: in a steady turn it is ω × a, the GPS acceleration turned by ω σ_τ)
        v = 2.0 * sd_v * sd_v / (dt * dt)
        h = self.tilt_heading_sd if sd_psi < self.tilt_heading_sd else sd_psi
        h *= h
        ap = self.a_prev
        self.a_prev = (an, ae)
        if ap is not None:
            jx, jy = (an - ap[0]) / dt, (ae - ap[1]) / dt
            v += (jx * jx + jy * jy) * self.lag_sd * self.lag_sd
        self.tilt = (yx, yy, jxp, jxt, jyp, v + gy * gy * h, v + gx * gx * h)

    def active(self, t: float) -> bool:
        """A residual from a recent fix (else stage 1 runs on its steady-flight model alone)."""
        return t - self.t_fix <= self.timeout
