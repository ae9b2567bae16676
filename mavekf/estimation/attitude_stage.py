"""Stage 1 of the cascade: roll and pitch.

Reference: Guo et al., Control and Decision 35(10) 2020, eqs 21-26 and
Algorithm 1 (as implemented: docs/estimator.md §3); Beard & McLain, *Small Unmanned
Aircraft*, §8.6 (the "attitude estimation" EKF this follows).

State ``x = [φ, θ]``, input ``u = [p, q, r, Va]`` (low-pass-filtered body
rates, airspeed), measurement ``z = [ax, ay, az]`` specific force (at rest,
level: az = −g).

Kinematics (Euler-angle rates)::

    f = [ p + q sinφ tanθ + r cosφ tanθ ,  q cosφ − r sinφ ]
    A = [[ q cosφ tanθ − r sinφ tanθ , (q sinφ + r cosφ)/cos²θ ],
         [ −q sinφ − r cosφ          , 0                       ]]

Accelerometer under the steady-flight assumption (u̇ = v̇ = ẇ = 0,
[u, v, w] ≈ Va [cosθ, 0, sinθ]) — specific force ``ω × v − R_v^b [0, 0, g]``::

    h = [ q Va sinθ + g sinθ ,
          r Va cosθ − p Va sinθ − g cosθ sinφ ,
          −q Va cosθ − g cosθ cosφ ]
    C = [[ 0             , q Va cosθ + g cosθ                   ],
         [ −g cosφ cosθ  , −r Va sinθ − p Va cosθ + g sinφ sinθ ],
         [ g sinφ cosθ   , (q Va + g cosφ) sinθ                 ]]

Measurement noise per sample of period dt: ``R = σ_a² + S_m / dt`` — white
sensor noise σ_a plus the steady-flight *model error* (gusts, turn entry,
accelerating flight), which is correlated over ~0.5 s and so enters as a PSD
``S_m = 2 σ_m² τ_m`` (the white-noise equivalent of a correlated error, and
rate independent). Eq 26 as a penalty on top: ``R_x = R + τ |q|`` (the
printed ``R_x0 − τ q`` can go negative).

Hot path: :class:`AttitudeStage` is the same filter in plain floats (a numpy
call costs more than the whole 2×2 algebra). The predict is one Euler step of
``x' = f``, ``P' = AP + PAᵀ + Q`` per IMU sample (Q a PSD, rad²/s). The three
accelerometer axes are scalar updates (eq 20) around one linearisation point:
the innovation of each axis is ``z_i − h_i(x₀) − C_i (x − x₀)``, which makes
the sequence exactly equal to the full-matrix update with diagonal R (a test
checks this against :func:`mavekf.estimation.ekf.matrix_update`). Each
covariance update is in Joseph form.
"""

from __future__ import annotations

import math

import numpy as np

from ..constants import G0 as G
from ..constants import wrap_pi
from .settings import AttitudeConfig

_THETA_LIMIT = math.radians(85.0)  # tanθ and 1/cos²θ stay finite


def f(x, u):
    phi, theta = x[0], x[1]
    p, q, r = u[0], u[1], u[2]
    sf, cf, tt = math.sin(phi), math.cos(phi), math.tan(theta)
    return np.array([p + q * sf * tt + r * cf * tt, q * cf - r * sf])


def A(x, u):
    phi, theta = x[0], x[1]
    q, r = u[1], u[2]
    sf, cf, tt, ct = math.sin(phi), math.cos(phi), math.tan(theta), math.cos(theta)
    return np.array(
        [
            [q * cf * tt - r * sf * tt, (q * sf + r * cf) / (ct * ct)],
            [-q * sf - r * cf, 0.0],
        ]
    )


def residual_body(x, res):
    """The residual inertial acceleration ``res = [hx, hy, hz]`` (heading axes:
    x forward-horizontal, y right-horizontal, z down) in body axes,
    ``R_x(φ) R_y(θ) res``."""
    phi, theta = x[0], x[1]
    hx, hy, hz = res
    sf, cf, st, ct = math.sin(phi), math.cos(phi), math.sin(theta), math.cos(theta)
    w = st * hx + ct * hz
    return np.array([ct * hx - st * hz, cf * hy + sf * w, -sf * hy + cf * w])


def h(x, u, res=(0.0, 0.0, 0.0)):
    phi, theta = x[0], x[1]
    p, q, r, va = u
    sf, cf, st, ct = math.sin(phi), math.cos(phi), math.sin(theta), math.cos(theta)
    return np.array(
        [
            q * va * st + G * st,
            r * va * ct - p * va * st - G * ct * sf,
            -q * va * ct - G * ct * cf,
        ]
    ) + residual_body(x, res)


def C(x, u, res=(0.0, 0.0, 0.0)):
    phi, theta = x[0], x[1]
    p, q, r, va = u
    sf, cf, st, ct = math.sin(phi), math.cos(phi), math.sin(theta), math.cos(theta)
    r1, r2, r3 = residual_body(x, res)
    w = st * res[0] + ct * res[2]
    return np.array(
        [
            [0.0, q * va * ct + G * ct - w],
            [-G * cf * ct + r3, -r * va * st - p * va * ct + G * sf * st + sf * r1],
            [G * sf * ct - r2, (q * va + G * cf) * st + cf * r1],
        ]
    )


def R(u, cfg: AttitudeConfig, dt: float, extra_psd: float = 0.0, u_theta: float = 0.0):
    """Measurement noise (diagonal) per IMU sample of period ``dt``: white
    sensor noise plus the correlated model error as a PSD over dt — the
    steady part, the part that grows with the manoeuvre (a fraction of the
    modelled centripetal acceleration ``|ω × v|``, at pitch ``u_theta``) and
    ``extra_psd`` (the GPS residual's uncertainty) — and the eq 26 penalty on
    the x axis."""
    p, q, r, va = u
    st, ct = math.sin(u_theta), math.cos(u_theta)
    turn2 = va * va * (q * q + (r * ct - p * st) ** 2)  # |ω × v_b|², v_b = Va [cosθ, 0, sinθ]
    k = cfg.turn_model_error
    s2 = cfg.accel_noise_mps2**2 + (cfg.model_error_psd_m2ps3 + 2.0 * cfg.model_error_time_s * k * k * turn2 + extra_psd) / dt
    # the air velocity's direction in body axes (α, β) known to ±δ: ω × δv_b, δv_b = Va [0, δβ, δα]
    kd = 2.0 * cfg.model_error_time_s * cfg.velocity_direction_sd_rad**2 / dt
    dx = kd * va * va * (q * q + r * r)
    dyz = kd * va * va * p * p
    return np.diag([s2 + dx + cfg.pitch_rate_penalty * abs(q), s2 + dyz, s2 + dyz])


def force_heading_axes(x, f):
    """The specific force ``f`` (body axes) in heading axes, ``R_y(θ)ᵀ R_x(φ)ᵀ f``
    (x forward-horizontal, y right-horizontal, z down): the GPS tilt reference's h."""
    phi, theta = x[0], x[1]
    sf, cf, st, ct = math.sin(phi), math.cos(phi), math.sin(theta), math.cos(theta)
    u = sf * f[1] + cf * f[2]
    return np.array([ct * f[0] + st * u, cf * f[1] - sf * f[2], -st * f[0] + ct * u])


def force_heading_axes_jacobian(x, f):
    """∂/∂(φ, θ) of the horizontal rows of :func:`force_heading_axes` (the tilt reference's C)."""
    phi, theta = x[0], x[1]
    sf, cf, st, ct = math.sin(phi), math.cos(phi), math.sin(theta), math.cos(theta)
    u = sf * f[1] + cf * f[2]
    fy = cf * f[1] - sf * f[2]
    return np.array([[st * fy, ct * u - st * f[0]], [-u, 0.0]])


def accel_tilt(ax: float, ay: float, az: float) -> tuple[float, float]:
    """Roll and pitch of a body at rest from its specific force."""
    return math.atan2(-ay, -az), math.atan2(ax, math.sqrt(ay * ay + az * az))


class AttitudeStage:
    """Stage 1 in plain floats. ``phi``, ``theta`` rad; ``p11 p12 p22`` the
    covariance, rad²."""

    __slots__ = (
        "phi", "theta", "p11", "p12", "p22", "qpsd", "r0", "tau", "gate", "rpsd",
        "test_ratio", "rejected", "consecutive", "initialised", "dphi", "dtheta", "turn_psd", "dir_psd", "manoeuvre_var",
    )

    def __init__(self, cfg: AttitudeConfig):
        self.qpsd = cfg.process_psd_rad2ps
        self.r0 = cfg.accel_noise_mps2**2
        self.rpsd = cfg.model_error_psd_m2ps3
        self.tau = cfg.pitch_rate_penalty
        self.turn_psd = 2.0 * cfg.model_error_time_s * cfg.turn_model_error**2
        self.dir_psd = 2.0 * cfg.model_error_time_s * cfg.velocity_direction_sd_rad**2
        self.manoeuvre_var = 0.0  # the manoeuvre's share of the last R, (m/s²)² per sample
        self.gate = cfg.gate_chi2
        self.initialised = False
        self.phi = self.theta = 0.0
        self.p11 = self.p22 = cfg.initial_sd_rad**2
        self.p12 = 0.0
        self.test_ratio = 0.0
        self.rejected = 0
        self.consecutive = 0
        self.dphi = self.dtheta = 0.0  # the last correction (for the gyro-bias integral)

    def initialise(self, phi: float, theta: float, sd: float) -> None:
        phi = wrap_pi(phi)
        theta = max(-_THETA_LIMIT, min(_THETA_LIMIT, theta))
        self.phi, self.theta = phi, theta
        self.p11 = self.p22 = sd * sd
        self.p12 = 0.0
        self.consecutive = 0
        self.test_ratio = 0.0
        self.initialised = True

    def inflate(self, var: float, cap: float) -> None:
        """Widen the roll and pitch variances by ``var`` (rad²) but not
        beyond ``cap`` (nor shrink one that is already beyond it)."""
        v = self.p11 + var
        self.p11 = v if v < cap else (self.p11 if self.p11 > cap else cap)
        v = self.p22 + var
        self.p22 = v if v < cap else (self.p22 if self.p22 > cap else cap)

    def predict(self, p: float, q: float, r: float, dt: float, extra_var: float = 0.0, cap: float = 0.0,
                q_scale: float = 1.0) -> None:
        """One step on the rates ``p q r`` over ``dt``; ``extra_var`` (rad²,
        e.g. the input-discretisation error) is added to roll and pitch
        first, as :meth:`inflate` with ``cap`` (one call on the hot path);
        the process noise is ``q_scale`` × the configured PSD."""
        self.dphi = self.dtheta = 0.0
        phi, theta = self.phi, self.theta
        sf, cf = math.sin(phi), math.cos(phi)
        ct = math.cos(theta)
        tt = math.sin(theta) / ct
        qs_rc = q * sf + r * cf
        a11 = (q * cf - r * sf) * tt
        a12 = qs_rc / (ct * ct)
        a21 = -q * sf - r * cf
        p11, p12, p22 = self.p11, self.p12, self.p22
        if extra_var:
            v = p11 + extra_var
            p11 = v if v < cap else (p11 if p11 > cap else cap)
            v = p22 + extra_var
            p22 = v if v < cap else (p22 if p22 > cap else cap)
        qd = self.qpsd * dt * q_scale
        # P = Φ P Φᵀ + Q dt with Φ = I + A dt: the first-order form
        # P + (AP + PAᵀ) dt drops A P Aᵀ dt², and without it a long dt (1 Hz
        # tlog IMU) at high rates leaves P indefinite (then σ² < 0 downstream)
        f11, f12, f21 = 1.0 + a11 * dt, a12 * dt, a21 * dt
        n11 = f11 * p11 + f12 * p12
        n12 = f11 * p12 + f12 * p22
        self.p11 = n11 * f11 + n12 * f12 + qd
        self.p12 = n11 * f21 + n12
        self.p22 = (f21 * p11 + p12) * f21 + f21 * p12 + p22 + qd
        phi += (p + qs_rc * tt) * dt
        theta += (q * cf - r * sf) * dt
        if phi > math.pi or phi <= -math.pi:
            phi = wrap_pi(phi)  # the range test inline: the call only on the rare wrap
        if theta > _THETA_LIMIT:
            theta = _THETA_LIMIT
        elif theta < -_THETA_LIMIT:
            theta = -_THETA_LIMIT
        self.phi, self.theta = phi, theta

    def correct(self, ax, ay, az, p, q, r, va, dt, use_x=True, use_y=True, use_z=True,
                hx=0.0, hy=0.0, extra_psd=0.0, n_mean=1) -> int:
        """Sequential scalar updates of the three accelerometer axes; returns
        how many were accepted (the rest were gated and are counted).

        ``hx, hy``: the residual inertial acceleration in heading axes
        (:mod:`~mavekf.estimation.manoeuvre`), added to the expected specific
        force as :func:`residual_body` (with its Jacobian); ``extra_psd`` its
        uncertainty, (m/s²)²·s. The measurement noise also grows with the
        modelled centripetal acceleration (:func:`R`). ``ax ay az`` and
        ``p q r`` may be the means of ``n_mean`` samples over ``dt``
        (``accel_fusion_period_s``): the white noise is then that of a mean.

        Unrolled by hand for speed: each axis is the same block with its own
        (z, h, c1, c2, R)."""
        phi0, theta0 = self.phi, self.theta
        sf, cf = math.sin(phi0), math.cos(phi0)
        st, ct = math.sin(theta0), math.cos(theta0)
        gct = G * ct
        pva, qva, rva = p * va, q * va, r * va
        a2 = rva * ct - pva * st
        mv = (self.turn_psd * (qva * qva + a2 * a2) + extra_psd) / dt
        # the air velocity's direction in body axes known to ±δ (α, β): ω × Va[0, δβ, δα]
        # is Va[q δα − r δβ, −p δα, p δβ] (docs/estimator.md §14.2)
        kd = self.dir_psd / dt
        mx = kd * (qva * qva + rva * rva)
        myz = kd * pva * pva
        self.manoeuvre_var = mv + (mx if mx > myz else myz)
        r0 = (self.r0 if n_mean == 1 else self.r0 / n_mean) + self.rpsd / dt + mv
        # residual in body axes (hz = 0): r1 = cθ hx, r2 = cφ hy + sφ w, r3 = −sφ hy + cφ w, w = sθ hx
        w = st * hx
        r1 = ct * hx
        r2 = cf * hy + sf * w
        r3 = cf * w - sf * hy
        gate = self.gate
        dphi = dtheta = 0.0
        p11, p12, p22 = self.p11, self.p12, self.p22
        ratio = 0.0
        accepted = 0
        rej = 0
        # the three axes, unrolled (x with the eq 26 penalty, then y, z)
        if use_x:
            c1 = 0.0
            c2 = (qva + G) * ct - w
            rr = r0 + mx + self.tau * abs(q)
            y = (ax - (qva + G) * st - r1) - c1 * dphi - c2 * dtheta
            pc1 = p11 * c1 + p12 * c2
            pc2 = p12 * c1 + p22 * c2
            s = c1 * pc1 + c2 * pc2 + rr
            e = y * y / (s * gate)
            if e > ratio:
                ratio = e
            if e > 1.0:
                rej += 1
            else:
                k1 = pc1 / s
                k2 = pc2 / s
                dphi += k1 * y
                dtheta += k2 * y
                # Joseph form: M = I - k c; P = M P Mᵀ + r k kᵀ
                m11 = 1.0 - k1 * c1
                m12 = -k1 * c2
                m21 = -k2 * c1
                m22 = 1.0 - k2 * c2
                n11 = m11 * p11 + m12 * p12
                n12 = m11 * p12 + m12 * p22
                n21 = m21 * p11 + m22 * p12
                n22 = m21 * p12 + m22 * p22
                p11 = n11 * m11 + n12 * m12 + rr * k1 * k1
                p12 = n11 * m21 + n12 * m22 + rr * k1 * k2
                p22 = n21 * m21 + n22 * m22 + rr * k2 * k2
                accepted += 1
        if use_y:
            c1 = -gct * cf + r3
            c2 = -rva * st - pva * ct + G * sf * st + sf * r1
            rr = r0 + myz
            y = (ay - (a2 - gct * sf) - r2) - c1 * dphi - c2 * dtheta
            pc1 = p11 * c1 + p12 * c2
            pc2 = p12 * c1 + p22 * c2
            s = c1 * pc1 + c2 * pc2 + rr
            e = y * y / (s * gate)
            if e > ratio:
                ratio = e
            if e > 1.0:
                rej += 1
            else:
                k1 = pc1 / s
                k2 = pc2 / s
                dphi += k1 * y
                dtheta += k2 * y
                # Joseph form: M = I - k c; P = M P Mᵀ + r k kᵀ
                m11 = 1.0 - k1 * c1
                m12 = -k1 * c2
                m21 = -k2 * c1
                m22 = 1.0 - k2 * c2
                n11 = m11 * p11 + m12 * p12
                n12 = m11 * p12 + m12 * p22
                n21 = m21 * p11 + m22 * p12
                n22 = m21 * p12 + m22 * p22
                p11 = n11 * m11 + n12 * m12 + rr * k1 * k1
                p12 = n11 * m21 + n12 * m22 + rr * k1 * k2
                p22 = n21 * m21 + n22 * m22 + rr * k2 * k2
                accepted += 1
        if use_z:
            c1 = gct * sf - r2
            c2 = (qva + G * cf) * st + cf * r1
            rr = r0 + myz
            y = (az + qva * ct + gct * cf - r3) - c1 * dphi - c2 * dtheta
            pc1 = p11 * c1 + p12 * c2
            pc2 = p12 * c1 + p22 * c2
            s = c1 * pc1 + c2 * pc2 + rr
            e = y * y / (s * gate)
            if e > ratio:
                ratio = e
            if e > 1.0:
                rej += 1
            else:
                k1 = pc1 / s
                k2 = pc2 / s
                dphi += k1 * y
                dtheta += k2 * y
                # Joseph form: M = I - k c; P = M P Mᵀ + r k kᵀ
                m11 = 1.0 - k1 * c1
                m12 = -k1 * c2
                m21 = -k2 * c1
                m22 = 1.0 - k2 * c2
                n11 = m11 * p11 + m12 * p12
                n12 = m11 * p12 + m12 * p22
                n21 = m21 * p11 + m22 * p12
                n22 = m21 * p12 + m22 * p22
                p11 = n11 * m11 + n12 * m12 + rr * k1 * k1
                p12 = n11 * m21 + n12 * m22 + rr * k1 * k2
                p22 = n21 * m21 + n22 * m22 + rr * k2 * k2
                accepted += 1
        if rej:  # consecutive *updates* with a gated axis (divergence test)
            self.rejected += rej
            self.consecutive += 1
        else:
            self.consecutive = 0
        self.p11, self.p12, self.p22 = p11, p12, p22
        self.test_ratio = ratio
        self.dphi, self.dtheta = dphi, dtheta
        phi = phi0 + dphi
        if phi > math.pi or phi <= -math.pi:
            phi = wrap_pi(phi)  # the range test inline: the call only on the rare wrap
        theta = theta0 + dtheta
        if theta > _THETA_LIMIT:
            theta = _THETA_LIMIT
        elif theta < -_THETA_LIMIT:
            theta = -_THETA_LIMIT
        self.phi, self.theta = phi, theta
        return accepted

    def correct_tilt(self, yx: float, yy: float, jxp: float, jxt: float, jyp: float, rx: float, ry: float) -> int:
        """The GPS tilt reference (:meth:`ManoeuvreReference._tilt
        <mavekf.estimation.manoeuvre.ManoeuvreReference._tilt>`): two scalar
        updates, heading-axes x and y, of innovations ``yx, yy`` (m/s²) with
        ``C = [[jxp, jxt], [jyp, 0]]`` and noise ``rx, ry`` ((m/s²)²), both
        linearised at the prior like :meth:`correct`, each gated. Sets
        :attr:`dphi`, :attr:`dtheta` to the correction; returns how many
        were accepted (gated ones are counted in :attr:`rejected`)."""
        # A fix's rate, not the IMU's, but numpy's per-call overhead made these two
        # 2-state updates cost ~65 µs a fix, 3 µs per IMU sample at 5 Hz GPS: in
        # floats, the same algebra as ekf.scalar_update (Joseph form, gate on the
        # prior's NIS), which tests/estimation/test_stages.py compares
        p11, p12, p22 = self.p11, self.p12, self.p22
        gate = self.gate
        dphi = dtheta = 0.0
        accepted = 0
        for c1, c2, y, rr in ((jxp, jxt, yx, rx), (jyp, 0.0, yy, ry)):
            y -= c1 * dphi + c2 * dtheta
            pc1 = p11 * c1 + p12 * c2
            pc2 = p12 * c1 + p22 * c2
            s = c1 * pc1 + c2 * pc2 + rr
            if not s > 0.0 or y * y > gate * s:
                self.rejected += 1
                continue
            k1, k2 = pc1 / s, pc2 / s
            dphi += k1 * y
            dtheta += k2 * y
            m11, m12, m21, m22 = 1.0 - k1 * c1, -k1 * c2, -k2 * c1, 1.0 - k2 * c2
            n11 = m11 * p11 + m12 * p12
            n12 = m11 * p12 + m12 * p22
            n21 = m21 * p11 + m22 * p12
            n22 = m21 * p12 + m22 * p22
            p11 = n11 * m11 + n12 * m12 + rr * k1 * k1
            p12 = 0.5 * (n11 * m21 + n12 * m22 + n21 * m11 + n22 * m12) + rr * k1 * k2
            p22 = n21 * m21 + n22 * m22 + rr * k2 * k2
            accepted += 1
        self.p11, self.p12, self.p22 = p11, p12, p22
        self.dphi, self.dtheta = dphi, dtheta
        self.phi = wrap_pi(self.phi + dphi)
        self.theta = max(-_THETA_LIMIT, min(_THETA_LIMIT, self.theta + dtheta))
        return accepted

    def reopen(self, sd: float) -> None:
        """Soft reset: widen the covariance by ``sd²`` (the gate re-opens and
        the accelerometer can pull a wrong state back) without throwing the
        state away."""
        self.p11 += sd * sd
        self.p22 += sd * sd
        self.consecutive = 0

    def healthy(self, max_var: float, max_consecutive: float = math.inf) -> bool:
        return (
            self.p11 < max_var and self.p22 < max_var and self.p11 > 0.0 and self.p22 > 0.0
            and self.p11 * self.p22 >= self.p12 * self.p12 * (1.0 - 1e-9)
            and self.consecutive < max_consecutive
            and self.phi == self.phi and self.theta == self.theta
        )
