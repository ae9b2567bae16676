"""Stage 3 of the cascade: position, ground speed, course and wind.

Reference: Guo et al., Control and Decision 35(10) 2020, eqs 30-38 and
Algorithm 3 (as implemented: docs/estimator.md §5); Beard & McLain, *Small Unmanned
Aircraft*, §8.7 ("GPS smoothing").

State ``x = [pn, pe, Vg, χ, wn, we]`` (m, m, m/s, rad, m/s, m/s), input
``u = [Va, q, r, φ, θ, ψ]`` with ``ψ' = (q sinφ + r cosφ)/cosθ``::

    f = [ Vg cosχ ,  Vg sinχ ,
          ((Va cψ + wn)(−Va ψ' sψ) + (Va sψ + we)(Va ψ' cψ)) / Vg ,
          (g / Vg) tanφ cos(χ − ψ) ,  0 ,  0 ]
    A = [[0, 0, cχ, −Vg sχ, 0, 0],
         [0, 0, sχ,  Vg cχ, 0, 0],
         [0, 0, −Vg'/Vg, 0, −ψ' Va sψ / Vg, ψ' Va cψ / Vg],
         [0, 0, −g tanφ cos(χ−ψ)/Vg², −g tanφ sin(χ−ψ)/Vg, 0, 0],
         [0]*6, [0]*6]

Vg is floored at ``min_groundspeed`` in every division.

Measurements at each new GPS fix: north, east (flat-earth about the origin
fix), ground speed, course (wrapped to within ±π of the prediction, and not
fused below ``min_course_speed``), and wind-triangle pseudo-measurements whose
measured value is 0 (eq 36)::

    y_wn = Va cψ + wn − Vg cχ       C = [0, 0, −cχ,  Vg sχ, 1, 0]
    y_we = Va sψ + we − Vg sχ       C = [0, 0, −sχ, −Vg cχ, 0, 1]

Their noise includes the inputs' uncertainty (docs/estimator.md §5). Departure: the two
rows are fused rotated into heading axes (along ``cψ y_wn + sψ y_we``, across
``−sψ y_wn + cψ y_we``), where the airspeed and heading errors separate and R
is exactly diagonal: ``R_along = σ_w² + σ_Va²``, ``R_cross = σ_w² + Va²
σ_ψ²``. Adding (Va σ_ψ)² to each north/east row double-counts the
heading error and ignores that it is correlated between the rows (a test
shows the correlation by Monte Carlo).

Two departures where an input is missing (the paper assumes both):

* no airspeed sensor: only the *cross-heading* combination
  ``−sψ y_wn + cψ y_we = −sψ (wn − Vg cχ) + cψ (we − Vg sχ)``, in which Va
  cancels, is fused (noise ``σ_w² + Va² σ_ψ²``); airspeed is then the
  along-heading component of ``Vg e_χ − w``.
* no heading (two-stage mode): the airspeed-magnitude constraint
  ``|Vg e_χ − w| = Va`` (noise ``σ_w² + σ_Va²``) replaces both rows; the
  heading is then ``atan2`` of ``Vg e_χ − w``.

GPS errors: the paper models the position error as Gauss-Markov; here it is
absorbed in R (σ from the fix's h_acc where present), and the course σ comes
from eq 10 as σ_v / Vg.

Speed: the state (floats) is predicted at ``predict_period_s`` and the
covariance (numpy, ``P ← Ad P Adᵀ + Q dt``) at ``covariance_period_s`` and
right before each fix; the GPS correction is one full-matrix Joseph update
(``sequential_updates = False``) or the paper's scalar sequence.
"""

from __future__ import annotations

import math

import numpy as np

from ..constants import G0 as G
from ..constants import wrap_deg, wrap_pi
from .settings import NavigationConfig

PN, PE, VG, CHI, WN, WE = range(6)


def psidot(u) -> float:
    va, q, r, phi, theta, psi = u
    return (q * math.sin(phi) + r * math.cos(phi)) / math.cos(theta)


def f(x, u, vg_min: float = 1.0):
    pn, pe, vg, chi, wn, we = x
    va, q, r, phi, theta, psi = u
    pd = psidot(u)
    v = max(vg, vg_min)
    sp, cp = math.sin(psi), math.cos(psi)
    vgdot = ((va * cp + wn) * (-va * pd * sp) + (va * sp + we) * (va * pd * cp)) / v
    return np.array(
        [vg * math.cos(chi), vg * math.sin(chi), vgdot, G / v * math.tan(phi) * math.cos(chi - psi), 0.0, 0.0]
    )


def A(x, u, vg_min: float = 1.0):
    va, q, r, phi, theta, psi = u
    return jacobian(x, va, phi, psi, psidot(u), vg_min)


def jacobian(x, va, phi, psi, pd, vg_min: float = 1.0):
    """A = ∂f/∂x with the inputs given directly (ψ' = pd)."""
    pn, pe, vg, chi, wn, we = x
    v = max(vg, vg_min)
    sp, cp = math.sin(psi), math.cos(psi)
    sc, cc = math.sin(chi), math.cos(chi)
    vgdot = ((va * cp + wn) * (-va * pd * sp) + (va * sp + we) * (va * pd * cp)) / v
    tf = math.tan(phi)
    return np.array(
        [
            [0.0, 0.0, cc, -vg * sc, 0.0, 0.0],
            [0.0, 0.0, sc, vg * cc, 0.0, 0.0],
            [0.0, 0.0, -vgdot / v, 0.0, -pd * va * sp / v, pd * va * cp / v],
            [0.0, 0.0, -G * tf * math.cos(chi - psi) / (v * v), -G * tf * math.sin(chi - psi) / v, 0.0, 0.0],
            [0.0] * 6,
            [0.0] * 6,
        ]
    )


def h_wind(x, u):
    """Wind-triangle pseudo-measurements (eq 36), measured value 0."""
    pn, pe, vg, chi, wn, we = x
    va, psi = u[0], u[5]
    return np.array([va * math.cos(psi) + wn - vg * math.cos(chi), va * math.sin(psi) + we - vg * math.sin(chi)])


def C_wind(x, u):
    vg, chi = x[VG], x[CHI]
    sc, cc = math.sin(chi), math.cos(chi)
    return np.array([[0.0, 0.0, -cc, vg * sc, 1.0, 0.0], [0.0, 0.0, -sc, -vg * cc, 0.0, 1.0]])


def h_wind_cross(x, u):
    """Cross-heading wind-triangle row (no airspeed sensor): Va cancels."""
    psi = u[5]
    y = h_wind(x, (0.0,) + tuple(u[1:]))
    return np.array([-math.sin(psi) * y[0] + math.cos(psi) * y[1]])


def C_wind_cross(x, u):
    psi = u[5]
    c = C_wind(x, u)
    return (-math.sin(psi) * c[0] + math.cos(psi) * c[1])[None, :]


def h_wind_along(x, u):
    """Along-heading wind-triangle row: ``cψ y_wn + sψ y_we``."""
    psi = u[5]
    y = h_wind(x, u)
    return np.array([math.cos(psi) * y[0] + math.sin(psi) * y[1]])


def C_wind_along(x, u):
    psi = u[5]
    c = C_wind(x, u)
    return (math.cos(psi) * c[0] + math.sin(psi) * c[1])[None, :]


def h_airspeed(x):
    """|Vg e_χ − w| (two-stage mode: the airspeed the state implies)."""
    vg, chi, wn, we = x[VG], x[CHI], x[WN], x[WE]
    return np.array([math.hypot(vg * math.cos(chi) - wn, vg * math.sin(chi) - we)])


def C_airspeed(x):
    vg, chi, wn, we = x[VG], x[CHI], x[WN], x[WE]
    sc, cc = math.sin(chi), math.cos(chi)
    dn, de = vg * cc - wn, vg * sc - we
    n = max(math.hypot(dn, de), 1e-6)
    return np.array([[0.0, 0.0, (dn * cc + de * sc) / n, vg * (-dn * sc + de * cc) / n, -dn / n, -de / n]])


def triangle_heading(x) -> tuple[float, np.ndarray]:
    """ψ = atan2(Vg sχ − we, Vg cχ − wn) and its gradient w.r.t. x."""
    vg, chi, wn, we = x[VG], x[CHI], x[WN], x[WE]
    sc, cc = math.sin(chi), math.cos(chi)
    dn, de = vg * cc - wn, vg * sc - we
    n2 = max(dn * dn + de * de, 1e-6)
    # ∂ψ/∂d = [−de, dn]/|d|²; ∂d/∂Vg = e_χ, ∂d/∂χ = Vg e_χ⊥, ∂d/∂w = −I
    g = np.array(
        [0.0, 0.0, (-de * cc + dn * sc) / n2, vg * (de * sc + dn * cc) / n2, de / n2, -dn / n2]
    )
    return math.atan2(de, dn), g


class LocalFrame:
    """Flat-earth north/east about an origin (WGS-84 radii at the origin):
    good to centimetres within the paper's ~10 km range."""

    A_WGS84 = 6378137.0
    E2_WGS84 = 6.69437999014e-3

    def __init__(self, lat0_deg: float, lon0_deg: float, alt0_m: float):
        self.lat0, self.lon0 = lat0_deg, lon0_deg
        s = math.sin(math.radians(lat0_deg))
        w = 1.0 - self.E2_WGS84 * s * s
        self.rn = self.A_WGS84 * (1.0 - self.E2_WGS84) / w**1.5 + alt0_m
        self.re = (self.A_WGS84 / math.sqrt(w) + alt0_m) * math.cos(math.radians(lat0_deg))

    def to_ne(self, lat_deg: float, lon_deg: float) -> tuple[float, float]:
        dlon = wrap_deg(lon_deg - self.lon0)
        return math.radians(lat_deg - self.lat0) * self.rn, math.radians(dlon) * self.re

    def to_latlon(self, n: float, e: float) -> tuple[float, float]:
        lon = self.lon0 + math.degrees(e / self.re) if self.re > 1.0 else self.lon0
        return self.lat0 + math.degrees(n / self.rn), wrap_deg(lon)


class NavigationStage:
    """Stage 3: state as floats (``x`` list), covariance ``P`` (numpy 6×6)."""

    def __init__(self, cfg: NavigationConfig):
        self.cfg = cfg
        self.vg_min = cfg.min_groundspeed_mps
        self.Qd = np.diag(
            [cfg.position_psd_m2ps, cfg.position_psd_m2ps, cfg.groundspeed_psd_m2ps3,
             cfg.course_psd_rad2ps, cfg.wind_psd_m2ps3, cfg.wind_psd_m2ps3]
        )
        self.coordinated = True
        self.x = [0.0] * 6
        self.P = np.eye(6)
        self.initialised = False
        self.cov_dt = 0.0  # covariance propagation owed, s
        self.test_ratio = 0.0
        self.rejected: dict[str, int] = {}
        self.last_nis: dict[str, float] = {}

    def set_coordinated(self, coordinated: bool) -> None:
        """Coordinated-turn kinematics (a fixed wing: the paper's f) or, for any
        other vehicle, constant velocity with the ``free_*`` process noise; the
        caller then predicts with ``va = phi = pd = 0`` (f's turn and
        speed terms vanish, and so do their Jacobian entries)."""
        if coordinated == self.coordinated:
            return
        self.coordinated = coordinated
        cfg = self.cfg
        self.Qd[VG, VG] = cfg.groundspeed_psd_m2ps3 if coordinated else cfg.free_speed_psd_m2ps3
        self.Qd[CHI, CHI] = cfg.course_psd_rad2ps if coordinated else cfg.free_course_psd_rad2ps

    def initialise(self, n, e, vg, chi, wn, we, sds) -> None:
        self.x = [float(n), float(e), max(float(vg), 0.0), wrap_pi(float(chi)), float(wn), float(we)]
        self.P = np.diag(np.square(np.asarray(sds, dtype=float)))
        self.cov_dt = 0.0
        self.initialised = True

    def hold_wind(self, wn: float, we: float, sd: float) -> None:
        """Set the wind to (``wn``, ``we``) with σ ``sd`` and no correlation
        with the rest of the state: a wind frozen while nothing observes it
        (the pitot dropped), so the GPS rows move position and velocity only."""
        x, P = self.x, self.P
        x[4], x[5] = float(wn), float(we)
        P[4, :] = 0.0
        P[:, 4] = 0.0
        P[5, :] = 0.0
        P[:, 5] = 0.0
        P[4, 4] = P[5, 5] = sd * sd

    # -- prediction -------------------------------------------------------
    def predict_state(self, dt: float, va: float, phi: float, psi: float, pd: float) -> None:
        """One Euler step of x' = f(x, u) in floats."""
        x = self.x
        vg, chi, wn, we = x[2], x[3], x[4], x[5]
        v = vg if vg > self.vg_min else self.vg_min
        sp, cp = math.sin(psi), math.cos(psi)
        cc, sc = math.cos(chi), math.sin(chi)
        vgdot = ((va * cp + wn) * (-va * pd * sp) + (va * sp + we) * (va * pd * cp)) / v
        tf = math.tan(phi)
        if tf > 6.0 or tf < -6.0:  # |φ| > 80°: no coordinated turn, keep χ' bounded
            tf = 6.0 if tf > 0.0 else -6.0
        chidot = G / v * tf * math.cos(chi - psi)
        x[0] += vg * cc * dt
        x[1] += vg * sc * dt
        vg += vgdot * dt
        x[2] = vg if vg > 0.0 else 0.0
        chi += chidot * dt
        if chi > math.pi or chi <= -math.pi:
            chi = wrap_pi(chi)  # any size of step
        x[3] = chi
        self.cov_dt += dt

    def predict_covariance(self, va: float, phi: float, psi: float, pd: float) -> None:
        """``P ← Ad P Adᵀ + Q dt`` over the time owed since the last call."""
        dt = self.cov_dt
        if dt <= 0.0:
            return
        self.cov_dt = 0.0
        a = jacobian(self.x, va, phi, psi, pd, self.vg_min)
        adt = a * dt
        ad = _I6 + adt + 0.5 * (adt @ adt)
        self.P = ad @ self.P @ ad.T + self.Qd * dt  # symmetric up to rounding; symmetrised at updates

    # -- correction -------------------------------------------------------
    def correct(self, rows, sequential: bool) -> dict:
        """Fuse measurement rows ``(name, innovation, c(6,), r, is_angle)``.

        Per-row gate on ``y²/S_ii`` (chi-square, 1 dof) at the prior; the
        accepted rows are fused together (full matrix, Joseph) or one by one
        (eq 20; the innovations are at the prior, so the sequence uses
        ``y_i − c_i δx``, which equals the batch update). Returns {name: nis}."""
        gate = self.cfg.gate_chi2
        P = self.P
        Cm = np.array([row[2] for row in rows])
        y = np.array([row[1] for row in rows])
        r = np.array([row[3] for row in rows])
        PCt = P @ Cm.T
        S = Cm @ PCt
        S.flat[:: len(r) + 1] += r
        e = y * y / S.diagonal()
        nis = {row[0]: float(v) for row, v in zip(rows, e)}
        self.test_ratio = float(e.max()) / gate if len(e) else 0.0
        self.last_nis = nis
        ok = e <= gate
        if not ok.all():
            for row, good in zip(rows, ok):
                if not good:
                    self.rejected[row[0]] = self.rejected.get(row[0], 0) + 1
            if not ok.any():
                return nis
            Cm, y, r = Cm[ok], y[ok], r[ok]
            PCt = PCt[:, ok]
            S = S[np.ix_(ok, ok)]
        x0 = np.array(self.x)
        if sequential:
            x = x0.copy()
            I = np.eye(6)
            for c, yi, ri in zip(Cm, y, r):
                yy = yi - float(c @ (x - x0))
                Pc = P @ c
                s = float(c @ Pc) + ri
                k = Pc / s
                x = x + k * yy
                ikc = I - np.outer(k, c)
                P = ikc @ P @ ikc.T + ri * np.outer(k, k)
        else:
            L = np.linalg.solve(S, PCt.T).T
            x = x0 + L @ y
            ilc = _I6 - L @ Cm
            P = ilc @ P @ ilc.T + (L * r) @ L.T
        self.P = 0.5 * (P + P.T)
        x = x.tolist()
        x[3] = wrap_pi(x[3])
        if x[2] < 0.0:  # a negative ground speed is the same velocity reversed
            x[2] = -x[2]
            x[3] = wrap_pi(x[3] + math.pi)
        self.x = x
        return nis

    def gps_rows(self, n, e, vg_meas, chi_meas, sd_pos, sd_v):
        """Measurement rows for one fix (course only when moving)."""
        x = self.x
        rows = [
            ("gps_north", n - x[0], _unit(0), sd_pos * sd_pos, False),
            ("gps_east", e - x[1], _unit(1), sd_pos * sd_pos, False),
            ("gps_speed", vg_meas - x[2], _unit(2), sd_v * sd_v, False),
        ]
        if vg_meas >= self.cfg.min_course_speed_mps:
            sd_chi = sd_v / max(vg_meas, self.vg_min)
            rows.append(("gps_course", wrap_pi(chi_meas - x[3]), _unit(3), sd_chi * sd_chi, True))
        return rows

    def wind_rows(self, va, sd_va, psi, sd_psi, airspeed_measured: bool, heading_known: bool):
        """Wind-triangle rows for the inputs at hand (see module doc).

        The two eq 36 pseudo-measurements are fused rotated into heading
        axes, ``y_along = cψ y_wn + sψ y_we`` and ``y_cross = −sψ y_wn +
        cψ y_we``: an airspeed error moves the triangle only along e_ψ and a
        heading error only across it, so in these axes R is exactly diagonal,
        ``R_along = σ_w² + σ_Va²`` and ``R_cross = σ_w² + Va² σ_ψ²``. In the
        north/east axes of eq 36 the same errors are correlated between the
        two rows, which a diagonal R cannot express. Same expressions as
        :func:`h_wind_along` / :func:`h_wind_cross`, in floats."""
        pn, pe, vg, chi, wn, we = self.x
        sw2 = self.cfg.wind_pseudo_noise_mps**2
        sc, cc = math.sin(chi), math.cos(chi)
        if heading_known:
            sp, cp = math.sin(psi), math.cos(psi)
            dn, de = wn - vg * cc, we - vg * sc
            cdx, sdx = math.cos(chi - psi), math.sin(chi - psi)
            hx = -sp * dn + cp * de
            c_cross = np.array([0.0, 0.0, -sdx, -vg * cdx, -sp, cp])
            if airspeed_measured:
                ha = va + cp * dn + sp * de
                c_along = np.array([0.0, 0.0, -cdx, vg * sdx, cp, sp])
                return [
                    ("wind_along", -ha, c_along, sw2 + sd_va * sd_va, False),
                    ("wind_cross", -hx, c_cross, sw2 + va * va * sd_psi * sd_psi, False),
                ]
            va_est = self.triangle_airspeed_along(psi)
            return [("wind_cross", -hx, c_cross, sw2 + va_est * va_est * sd_psi * sd_psi, False)]
        if airspeed_measured:
            return [("airspeed_triangle", va - h_airspeed(self.x)[0], C_airspeed(self.x)[0], sw2 + sd_va * sd_va, False)]
        return []

    def triangle_airspeed_along(self, psi: float) -> float:
        """Airspeed as the along-heading component of Vg e_χ − w."""
        x = self.x
        return max(
            0.0,
            math.cos(psi) * (x[2] * math.cos(x[3]) - x[4]) + math.sin(psi) * (x[2] * math.sin(x[3]) - x[5]),
        )

    def triangle_airspeed(self) -> float:
        return float(h_airspeed(self.x)[0])

    def relax_wind(self, wn: float, we: float, a: float) -> None:
        """Move the wind a fraction ``a`` towards (wn, we), m/s (dead
        reckoning: the gust part decays towards the mean)."""
        x = self.x
        x[4] += a * (wn - x[4])
        x[5] += a * (we - x[5])

    def healthy(self, gated_too_long: bool = False) -> bool:
        """Covariance finite, positive and bounded, state finite, and (the
        supervisor's verdict) GPS not refused for longer than divergence_time_s."""
        P = self.P
        tot = float(P.sum())
        m = self.cfg.max_position_sd_m**2
        x = self.x
        return (
            tot == tot and abs(tot) < 1e30 and float(P.diagonal().min()) > 0.0
            and P[0, 0] < m and P[1, 1] < m and abs(sum(x)) < 1e30
            and not gated_too_long
        )


_I6 = np.eye(6)
_UNITS = [np.eye(6)[i] for i in range(6)]


def _unit(i):
    return _UNITS[i]
