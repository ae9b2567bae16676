"""Stage 2 of the cascade: heading (yaw).

Reference: Guo et al., Control and Decision 35(10) 2020, eqs 27-29 and
Algorithm 2 (as implemented: docs/estimator.md §4); Beard & McLain, *Small Unmanned
Aircraft*, §8.6-8.7.

State ``x = ψ``, input ``u = [φ, θ, q, r]`` (φ, θ from stage 1), measurement
the calibrated body-axes magnetometer vector ``z = [Bx, By, Bz]``::

    f = (q sinφ + r cosφ) / cosθ        A = 0  (P grows by Q dt only)
    h = R_v^b(φ, θ, ψ) B0

With ``H = cosψ B0n + sinψ B0e`` (field along the heading) and
``E = −sinψ B0n + cosψ B0e`` (across it)::

    h = [ cθ H − sθ B0d ,
          sφ (sθ H + cθ B0d) + cφ E ,
          cφ (sθ H + cθ B0d) − sφ E ]
    C = ∂h/∂ψ = [ cθ E ,  sφ sθ E − cφ H ,  cφ sθ E + sφ H ]

which is the expanded C of :func:`C` written compactly (a test checks both against a numerical
derivative).

Uncertainty handed down (docs/estimator.md §4): φ and θ are inputs, so each axis' noise
is ``R_i = σ_m² + J_i P_φθ J_iᵀ`` with ``J = ∂h/∂(φ, θ)``::

    ∂h/∂φ = [ 0 , h₃ , −h₂ ]
    ∂h/∂θ = [ −sθ H − cθ B0d , sφ (cθ H − sθ B0d) , cφ (cθ H − sθ B0d) ]

The three axes are sequential scalar updates (eq 20) around one linearisation
point (equal to the batch update with diagonal R); the correlation the shared
φ, θ error induces between axes is neglected, as the paper's eq 20 does.

Two-stage mode (no magnetometer): the same state is corrected by a heading
pseudo-measurement from GPS course and the wind triangle (``correct_heading``),
and initialised from the course once moving.
"""

from __future__ import annotations

import math

import numpy as np

from ..constants import wrap_pi
from .settings import HeadingConfig


def f(x, u):
    phi, theta, q, r = u
    return np.array([(q * math.sin(phi) + r * math.cos(phi)) / math.cos(theta)])


def A(x, u):
    return np.zeros((1, 1))


def h(x, u, b0):
    psi = x[0]
    phi, theta = u[0], u[1]
    sf, cf, st, ct = math.sin(phi), math.cos(phi), math.sin(theta), math.cos(theta)
    sp, cp = math.sin(psi), math.cos(psi)
    return np.array(
        [
            [ct * cp, ct * sp, -st],
            [sf * st * cp - cf * sp, sf * st * sp + cf * cp, sf * ct],
            [cf * st * cp + sf * sp, cf * st * sp - sf * cp, cf * ct],
        ]
    ) @ np.asarray(b0, dtype=float)


def C(x, u, b0):
    """∂h/∂ψ in the expanded form of docs/estimator.md §4 (column vector as a 3×1 array)."""
    psi = x[0]
    phi, theta = u[0], u[1]
    sf, cf, st, ct = math.sin(phi), math.cos(phi), math.sin(theta), math.cos(theta)
    sp, cp = math.sin(psi), math.cos(psi)
    bx, by = b0[0], b0[1]
    return np.array(
        [
            [-ct * sp * bx + ct * cp * by],
            [(-sf * st * sp - cf * cp) * bx + (sf * st * cp - cf * sp) * by],
            [(-cf * st * sp + sf * cp) * bx + (cf * st * cp + sf * sp) * by],
        ]
    )


def input_jacobian(x, u, b0):
    """∂h/∂(φ, θ), 3×2: how stage-1 errors enter the magnetometer model."""
    psi = x[0]
    phi, theta = u[0], u[1]
    sf, cf, st, ct = math.sin(phi), math.cos(phi), math.sin(theta), math.cos(theta)
    H = math.cos(psi) * b0[0] + math.sin(psi) * b0[1]
    E = -math.sin(psi) * b0[0] + math.cos(psi) * b0[1]
    a = st * H + ct * b0[2]
    b = ct * H - st * b0[2]
    h2 = sf * a + cf * E
    h3 = cf * a - sf * E
    return np.array([[0.0, -st * H - ct * b0[2]], [h3, sf * b], [-h2, cf * b]])


class HeadingStage:
    """Stage 2 in plain floats: ``psi`` rad in (−π, π], ``pp`` its variance."""

    __slots__ = (
        "psi", "pp", "qpsd", "r0", "gate", "test_ratio", "rejected", "consecutive",
        "initialised", "normalise", "vector_gate", "nis_vector", "dpsi",
        "nis_mean", "held", "readmit", "readmit_tau", "shift",
    )

    def __init__(self, cfg: HeadingConfig):
        self.qpsd = cfg.process_psd_rad2ps
        self.r0 = cfg.mag_noise_gauss**2
        self.gate = cfg.gate_chi2
        self.normalise = cfg.normalise_field
        self.vector_gate = cfg.vector_gate_chi2
        self.nis_vector = 0.0
        self.readmit = cfg.readmit_nis_mean
        self.readmit_tau = cfg.readmit_time_constant_s
        self.nis_mean = 0.0  # running mean of nis_vector (time constant readmit_tau)
        self.held = False  # gated: refused until nis_mean <= readmit
        self.dpsi = 0.0  # the last correction (for the gyro-bias integral)
        self.shift = 0.0  # every change of ψ but the gyro's, summed: ψ − shift is a history corrections do not invalidate
        self.initialised = False
        self.psi = 0.0
        self.pp = math.pi**2
        self.test_ratio = 0.0
        self.rejected = 0
        self.consecutive = 0

    def initialise(self, psi: float, sd: float) -> None:
        self.shift += wrap_pi(psi - self.psi)
        self.psi = wrap_pi(psi)
        self.pp = sd * sd
        self.consecutive = 0
        self.test_ratio = 0.0
        self.nis_mean = 0.0
        self.held = False
        self.initialised = True

    def predict(self, psidot: float, dt: float, extra_var: float = 0.0, q_scale: float = 1.0) -> None:
        """ψ += ψ' dt, P += q_scale Q dt (+ ``extra_var``, rad²: the input
        discretisation error the caller estimated)."""
        psi = self.psi + psidot * dt
        if psi > math.pi or psi <= -math.pi:
            psi = wrap_pi(psi)  # any size of step
        self.psi = psi
        self.pp += self.qpsd * dt * q_scale + extra_var

    def rotate(self, dpsi: float) -> None:
        """Move the heading by ``dpsi`` (a change of reference, e.g. declination)."""
        self.psi = wrap_pi(self.psi + dpsi)
        self.shift += dpsi

    def widen(self, var: float) -> None:
        """Add ``var`` (rad²) to the covariance (an unintegrated IMU gap)."""
        self.pp += var

    def forget(self) -> None:
        """Heading unknown: the next source re-initialises it."""
        self.initialised = False

    def correct_mag(self, mb, b0, phi, theta, p11, p12, p22, dt=0.0, psi_then=None) -> int:
        """Scalar updates of the three magnetometer axes (body axes, gauss).
        ``p11 p12 p22`` is stage 1's covariance (handed down); ``dt`` the
        time since the previous magnetometer sample, s (for the running NIS
        mean; 0 = unknown: the mean is not updated). ``psi_then``: the
        heading at the reading's own instant (``phi``, ``theta`` are those of
        then too) where it is older than the state: the innovation is formed
        there and the correction added to the current heading, which the
        gyro alone moved since (``A = 0``, so the error is the same then and now).

        Once the joint gate has refused a sample the magnetometer stays
        refused (``held``) until the running mean of the joint NIS is back
        to ``readmit_nis_mean``: a field disturbance is persistent, and the
        single samples that its geometry lets through the gate (in a turn)
        are still wrong."""
        bx, by, bz = mb
        b0n, b0e, b0d = b0
        if self.normalise:
            nm = math.sqrt(bx * bx + by * by + bz * bz)
            if not nm > 0.0:
                return 0
            k = math.sqrt(b0n * b0n + b0e * b0e + b0d * b0d) / nm
            bx *= k
            by *= k
            bz *= k
        psi0 = self.psi if psi_then is None else psi_then
        sf, cf = math.sin(phi), math.cos(phi)
        st, ct = math.sin(theta), math.cos(theta)
        sp, cp = math.sin(psi0), math.cos(psi0)
        H = cp * b0n + sp * b0e
        E = -sp * b0n + cp * b0e
        a = st * H + ct * b0d
        b = ct * H - st * b0d
        h1 = b
        h2 = sf * a + cf * E
        h3 = cf * a - sf * E
        pp = self.pp
        r0 = self.r0
        # joint gate on the 3-vector (chi-square, 3 dof) at the prior:
        # S = D + pp c cᵀ (D diagonal), so by Sherman-Morrison
        # yᵀS⁻¹y = Σ y²/d − pp (Σ c y/d)² / (1 + pp Σ c²/d)
        c1, c2, c3 = ct * E, sf * st * E - cf * H, cf * st * E + sf * H
        f2, f3 = h3, -h2
        t1, t2, t3 = -st * H - ct * b0d, sf * b, cf * b
        d1 = r0 + t1 * t1 * p22
        d2 = r0 + f2 * f2 * p11 + 2.0 * f2 * t2 * p12 + t2 * t2 * p22
        d3 = r0 + f3 * f3 * p11 + 2.0 * f3 * t3 * p12 + t3 * t3 * p22
        y1, y2, y3 = bx - h1, by - h2, bz - h3
        a = y1 * c1 / d1 + y2 * c2 / d2 + y3 * c3 / d3
        nis3 = (y1 * y1 / d1 + y2 * y2 / d2 + y3 * y3 / d3
                - pp * a * a / (1.0 + pp * (c1 * c1 / d1 + c2 * c2 / d2 + c3 * c3 / d3)))
        self.nis_vector = nis3
        if dt > 0.0:
            w = dt / self.readmit_tau
            self.nis_mean += (w if w < 1.0 else 1.0) * (nis3 - self.nis_mean)
        if nis3 > self.vector_gate or (self.held and self.nis_mean > self.readmit):
            self.held = self.readmit > 0.0
            self.rejected += 3
            self.consecutive += 1
            self.test_ratio = nis3 / self.vector_gate
            return 0
        self.held = False
        dpsi = 0.0
        ratio = 0.0
        accepted = 0
        rej = 0
        gate = self.gate
        # three axes, unrolled; C = (ct E, sf st E − cf H, cf st E + sf H),
        # ∂h/∂φ = (0, h3, −h2), ∂h/∂θ = (−st H − ct B0d, sf b, cf b)
        ci, fi, ti = ct * E, 0.0, -st * H - ct * b0d
        rr = r0 + fi * fi * p11 + 2.0 * fi * ti * p12 + ti * ti * p22
        y = bx - h1 - ci * dpsi
        s = ci * ci * pp + rr
        e = y * y / (s * gate)
        if e > ratio:
            ratio = e
        if e > 1.0:
            rej += 1
        else:
            k = pp * ci / s
            dpsi += k * y
            m = 1.0 - k * ci
            pp = m * m * pp + k * k * rr  # Joseph form, scalar
            accepted += 1
        ci, fi, ti = sf * st * E - cf * H, h3, sf * b
        rr = r0 + fi * fi * p11 + 2.0 * fi * ti * p12 + ti * ti * p22
        y = by - h2 - ci * dpsi
        s = ci * ci * pp + rr
        e = y * y / (s * gate)
        if e > ratio:
            ratio = e
        if e > 1.0:
            rej += 1
        else:
            k = pp * ci / s
            dpsi += k * y
            m = 1.0 - k * ci
            pp = m * m * pp + k * k * rr  # Joseph form, scalar
            accepted += 1
        ci, fi, ti = cf * st * E + sf * H, -h2, cf * b
        rr = r0 + fi * fi * p11 + 2.0 * fi * ti * p12 + ti * ti * p22
        y = bz - h3 - ci * dpsi
        s = ci * ci * pp + rr
        e = y * y / (s * gate)
        if e > ratio:
            ratio = e
        if e > 1.0:
            rej += 1
        else:
            k = pp * ci / s
            dpsi += k * y
            m = 1.0 - k * ci
            pp = m * m * pp + k * k * rr  # Joseph form, scalar
            accepted += 1
        if rej:  # consecutive *updates* with a gated axis (divergence test)
            self.rejected += rej
            self.consecutive += 1
        else:
            self.consecutive = 0
        self.test_ratio = ratio
        self.pp = pp
        self.dpsi = dpsi
        self.shift += dpsi
        self.psi = wrap_pi(self.psi + dpsi)
        return accepted

    def correct_heading(self, psi_meas: float, r: float) -> bool:
        """A direct heading measurement (two-stage mode: from the course and
        the wind triangle), innovation wrapped."""
        y = psi_meas - self.psi
        y = wrap_pi(y)
        s = self.pp + r
        nis = y * y / s
        self.test_ratio = nis / self.gate
        if nis > self.gate:
            self.rejected += 1
            self.consecutive += 1
            return False
        k = self.pp / s
        self.dpsi = k * y
        self.shift += k * y
        psi = self.psi + k * y
        self.psi = wrap_pi(psi)
        self.pp = (1.0 - k) ** 2 * self.pp + k * k * r
        self.consecutive = 0
        return True
