"""6-DOF rigid body with [BM] chapter 3-4 forces and moments, RK4, plain floats.

State (13 floats): pn, pe, pd (NED position, m, relative to home at MSL 0
down), u, v, w (body velocity over ground, m/s), e0..e3 (unit quaternion
body->NED, scalar first, [BM] appendix B), p, q, r (body rates, rad/s).

Forces [BM] eq 4.18 with the 2012 propeller model (eq 4.17), lift with the
eq 4.9 sigmoid stall blending and drag CD = CDp + (CL0 + CLα α)²/(π e A)
(the form of [BM] errata); moments eq 4.19. Rigid-body kinematics and
dynamics eq 3.14-3.17 in quaternion form (eq B.3), with the Γ constants of
eq 3.13. The accelerometer's truth is the specific force: the sum of the
non-gravitational forces divided by mass, in body axes (level flight
z ≈ -g).

Numerical choice: plain-float code, no numpy in the hot loop (a derivative
evaluation is ~10 µs; numpy's per-call overhead would triple it).
"""

from __future__ import annotations

import math

from .parameters import G0, AircraftParams


def quat_from_euler(phi: float, theta: float, psi: float) -> tuple:
    c1, s1 = math.cos(psi / 2), math.sin(psi / 2)
    c2, s2 = math.cos(theta / 2), math.sin(theta / 2)
    c3, s3 = math.cos(phi / 2), math.sin(phi / 2)
    return (c1 * c2 * c3 + s1 * s2 * s3,
            c1 * c2 * s3 - s1 * s2 * c3,
            c1 * s2 * c3 + s1 * c2 * s3,
            s1 * c2 * c3 - c1 * s2 * s3)


def euler_from_quat(e0: float, e1: float, e2: float, e3: float) -> tuple:
    phi = math.atan2(2.0 * (e0 * e1 + e2 * e3), e0 * e0 + e3 * e3 - e1 * e1 - e2 * e2)
    s = 2.0 * (e0 * e2 - e1 * e3)
    theta = math.asin(max(-1.0, min(1.0, s)))
    psi = math.atan2(2.0 * (e0 * e3 + e1 * e2), e0 * e0 + e1 * e1 - e2 * e2 - e3 * e3)
    return phi, theta, psi


def rot_body_to_ned(e0, e1, e2, e3):
    """Rotation matrix R (body->NED) rows, [BM] eq B.1."""
    return ((e1 * e1 + e0 * e0 - e2 * e2 - e3 * e3, 2 * (e1 * e2 - e3 * e0), 2 * (e1 * e3 + e2 * e0)),
            (2 * (e1 * e2 + e3 * e0), e2 * e2 + e0 * e0 - e1 * e1 - e3 * e3, 2 * (e2 * e3 - e1 * e0)),
            (2 * (e1 * e3 - e2 * e0), 2 * (e2 * e3 + e1 * e0), e3 * e3 + e0 * e0 - e1 * e1 - e2 * e2))


class Aircraft:
    def __init__(self, p: AircraftParams):
        self.p = p
        jx, jy, jz, jxz = p.jx, p.jy, p.jz, p.jxz
        g = jx * jz - jxz * jxz
        self.g1 = jxz * (jx - jy + jz) / g
        self.g2 = (jz * (jz - jy) + jxz * jxz) / g
        self.g3 = jz / g
        self.g4 = jxz / g
        self.g5 = (jz - jx) / jy
        self.g6 = jxz / jy
        self.g7 = ((jx - jy) * jx + jxz * jxz) / g
        self.g8 = jx / g
        self.S = p.wing_area
        self.ar = p.aspect_ratio
        self.inv_pi_e_ar = 1.0 / (math.pi * p.oswald * self.ar)

    # -- aerodynamic coefficients ---------------------------------------
    def cl_cd(self, alpha: float) -> tuple:
        p = self.p
        m, a0 = p.stall_m, p.stall_alpha0
        # guard exp overflow far beyond stall
        x1 = min(50.0, -m * (alpha - a0))
        x2 = min(50.0, m * (alpha + a0))
        e1, e2 = math.exp(x1), math.exp(x2)
        sigma = (1.0 + e1 + e2) / ((1.0 + e1) * (1.0 + e2))
        lin = p.cl0 + p.cl_alpha * alpha
        sa = math.sin(alpha)
        flat = 2.0 * math.copysign(1.0, alpha) * sa * sa * math.cos(alpha)
        cl = (1.0 - sigma) * lin + sigma * flat
        cd = p.cd_p + lin * lin * self.inv_pi_e_ar
        # beyond stall a flat plate: drag grows to ~2 sin²α
        cd = (1.0 - sigma) * cd + sigma * (p.cd_p + 2.0 * sa * sa)
        return cl, cd

    def deriv(self, x, de, da, dt_thr, wn, we, wd, rho, want_extra=False):
        """dx/dt; with want_extra also (fx/m, fy/m, fz/m specific force, Va, alpha, beta)."""
        p = self.p
        pn, pe, pd, u, v, w, e0, e1, e2, e3, pr, qr, rr = x
        # rotation body->NED
        r11 = e1 * e1 + e0 * e0 - e2 * e2 - e3 * e3
        r12 = 2.0 * (e1 * e2 - e3 * e0)
        r13 = 2.0 * (e1 * e3 + e2 * e0)
        r21 = 2.0 * (e1 * e2 + e3 * e0)
        r22 = e2 * e2 + e0 * e0 - e1 * e1 - e3 * e3
        r23 = 2.0 * (e2 * e3 - e1 * e0)
        r31 = 2.0 * (e1 * e3 - e2 * e0)
        r32 = 2.0 * (e2 * e3 + e1 * e0)
        r33 = e3 * e3 + e0 * e0 - e1 * e1 - e2 * e2
        # wind in body axes (R^T w)
        wbx = r11 * wn + r21 * we + r31 * wd
        wby = r12 * wn + r22 * we + r32 * wd
        wbz = r13 * wn + r23 * we + r33 * wd
        ur, vr, wr = u - wbx, v - wby, w - wbz
        va = math.sqrt(ur * ur + vr * vr + wr * wr)
        if va < 0.1:
            va = 0.1
        alpha = math.atan2(wr, ur)
        beta = math.asin(max(-1.0, min(1.0, vr / va)))
        qbar = 0.5 * rho * va * va
        S, b, c = self.S, p.span, p.chord
        cl, cd = self.cl_cd(alpha)
        ca, sa = math.cos(alpha), math.sin(alpha)
        cx = -cd * ca + cl * sa
        cxq = -p.cd_q * ca + p.cl_q * sa
        cxde = -p.cd_de * ca + p.cl_de * sa
        cz = -cd * sa - cl * ca
        czq = -p.cd_q * sa - p.cl_q * ca
        czde = -p.cd_de * sa - p.cl_de * ca
        c2v = c / (2.0 * va)
        b2v = b / (2.0 * va)
        vt = p.k_motor * dt_thr
        thrust = 0.5 * rho * p.s_prop * p.c_prop * (vt * vt - va * va)
        fax = qbar * S * (cx + cxq * c2v * qr + cxde * de) + thrust
        fay = qbar * S * (p.cy0 + p.cy_beta * beta + p.cy_p * b2v * pr + p.cy_r * b2v * rr + p.cy_da * da)
        faz = qbar * S * (cz + czq * c2v * qr + czde * de)
        mass = p.mass
        l_m = qbar * S * b * (p.cl_beta * beta + p.cl_p * b2v * pr + p.cl_r * b2v * rr + p.cl_da * da)
        m_m = qbar * S * c * (p.cm0 + p.cm_alpha * alpha + p.cm_q * c2v * qr + p.cm_de * de)
        n_m = qbar * S * b * (p.cn0 + p.cn_beta * beta + p.cn_p * b2v * pr + p.cn_r * b2v * rr + p.cn_da * da)
        # gravity in body axes: R^T [0,0,g]
        sfx, sfy, sfz = fax / mass, fay / mass, faz / mass
        gx, gy, gz = r31 * G0, r32 * G0, r33 * G0
        du = rr * v - qr * w + sfx + gx
        dv = pr * w - rr * u + sfy + gy
        dw = qr * u - pr * v + sfz + gz
        dpn = r11 * u + r12 * v + r13 * w
        dpe = r21 * u + r22 * v + r23 * w
        dpd = r31 * u + r32 * v + r33 * w
        # quaternion kinematics with a norm-keeping term
        lam = 100.0 * (1.0 - (e0 * e0 + e1 * e1 + e2 * e2 + e3 * e3))
        de0 = 0.5 * (lam * e0 - pr * e1 - qr * e2 - rr * e3)
        de1 = 0.5 * (pr * e0 + lam * e1 + rr * e2 - qr * e3)
        de2 = 0.5 * (qr * e0 - rr * e1 + lam * e2 + pr * e3)
        de3 = 0.5 * (rr * e0 + qr * e1 - pr * e2 + lam * e3)
        dp = self.g1 * pr * qr - self.g2 * qr * rr + self.g3 * l_m + self.g4 * n_m
        dq = self.g5 * pr * rr - self.g6 * (pr * pr - rr * rr) + m_m / p.jy
        dr = self.g7 * pr * qr - self.g1 * qr * rr + self.g4 * l_m + self.g8 * n_m
        d = (dpn, dpe, dpd, du, dv, dw, de0, de1, de2, de3, dp, dq, dr)
        if want_extra:
            return d, (sfx, sfy, sfz, va, alpha, beta)
        return d

    def rk4(self, x, k1, h, ctrl, wind, rho):
        de, da, thr = ctrl
        wn, we, wd = wind
        f = self.deriv
        h2 = 0.5 * h
        x2 = [a + h2 * b for a, b in zip(x, k1)]
        k2 = f(x2, de, da, thr, wn, we, wd, rho)
        x3 = [a + h2 * b for a, b in zip(x, k2)]
        k3 = f(x3, de, da, thr, wn, we, wd, rho)
        x4 = [a + h * b for a, b in zip(x, k3)]
        k4 = f(x4, de, da, thr, wn, we, wd, rho)
        h6 = h / 6.0
        xn = [a + h6 * (b1 + 2.0 * b2 + 2.0 * b3 + b4) for a, b1, b2, b3, b4 in zip(x, k1, k2, k3, k4)]
        # renormalise the quaternion
        n = math.sqrt(xn[6] ** 2 + xn[7] ** 2 + xn[8] ** 2 + xn[9] ** 2)
        xn[6] /= n; xn[7] /= n; xn[8] /= n; xn[9] /= n
        return xn

    def trim(self, va: float, rho: float, gamma: float = 0.0):
        """Wings-level trim at airspeed va, flight-path angle gamma (still air):
        Newton on (alpha, de, throttle) so that u', w', q' vanish."""
        alpha, de, thr = 0.05, 0.0, 0.6

        def resid(a, d, t):
            th = a + gamma
            x = [0, 0, 0, va * math.cos(a), 0.0, va * math.sin(a), *quat_from_euler(0.0, th, 0.0), 0, 0, 0]
            dx = self.deriv(x, d, 0.0, t, 0.0, 0.0, 0.0, rho)
            return dx[3], dx[5], dx[11]

        for _ in range(30):
            r0 = resid(alpha, de, thr)
            if max(abs(v) for v in r0) < 1e-9:
                break
            J = []
            for i, hstep in enumerate((1e-6, 1e-6, 1e-6)):
                args = [alpha, de, thr]
                args[i] += hstep
                ri = resid(*args)
                J.append([(ri[k] - r0[k]) / hstep for k in range(3)])
            # J[i][k] = d r_k / d arg_i ; solve J^T dx = -r
            A = [[J[i][k] for i in range(3)] for k in range(3)]
            dxv = _solve3(A, [-v for v in r0])
            alpha += dxv[0]; de += dxv[1]; thr += dxv[2]
        return alpha, de, thr


def _solve3(A, b):
    """Gaussian elimination, 3x3 (no numpy needed for one trim)."""
    M = [row[:] + [bb] for row, bb in zip(A, b)]
    for i in range(3):
        piv = max(range(i, 3), key=lambda r: abs(M[r][i]))
        M[i], M[piv] = M[piv], M[i]
        for r in range(3):
            if r != i:
                f = M[r][i] / M[i][i]
                for c in range(i, 4):
                    M[r][c] -= f * M[i][c]
    return [M[i][3] / M[i][i] for i in range(3)]
