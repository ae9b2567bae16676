"""A simple synthetic flight for the estimator tests (no simulator import).

Kinematic flying wing at constant airspeed and altitude in a constant wind:
straight, then a coordinated turn (ψ' = g tanφ / Va), then straight again.
The sensors are generated from exact physics, *not* from the filter's own
models: specific force is ``R_v^b (a_ned − g)`` with the true inertial
acceleration of the trajectory, the magnetometer is ``R_v^b B0``, static
pressure from the standard atmosphere, differential pressure ``ρ Va² / 2``,
GPS position/speed/course of the true ground velocity.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from mavekf.constants import G0 as G
from mavekf.constants import wrap_pi
from mavekf.samples import GpsFix, ImuSample, PressureSample


def dcm(phi, theta, psi):
    sf, cf, st, ct, sp, cp = (math.sin(phi), math.cos(phi), math.sin(theta), math.cos(theta),
                              math.sin(psi), math.cos(psi))
    return np.array([
        [ct * cp, ct * sp, -st],
        [sf * st * cp - cf * sp, sf * st * sp + cf * cp, sf * ct],
        [cf * st * cp + sf * sp, cf * st * sp - sf * cp, cf * ct],
    ])


@dataclass
class Flight:
    imu: list = field(default_factory=list)
    pressure: list = field(default_factory=list)
    gps: list = field(default_factory=list)
    truth: list = field(default_factory=list)  # (t, phi, theta, psi, n, e, h, wn, we, va)

    def events(self):
        """All samples merged in time order as (kind, sample)."""
        ev = [(s.time_s, 0, "imu", s) for s in self.imu]
        ev += [(s.time_s, 1, "pressure", s) for s in self.pressure]
        ev += [(s.time_s, 2, "gps", s) for s in self.gps]
        ev.sort(key=lambda e: (e[0], e[1]))
        return [(k, s) for _, _, k, s in ev]


def make_flight(
    duration_s=180.0,
    imu_hz=100.0,
    mag_every=2,
    pressure_every=5,
    gps_every=20,
    va=16.0,
    wind=(3.0, -2.0),
    psi0=math.radians(170.0),
    theta=math.radians(2.0),
    bank_deg=25.0,
    turn=(60.0, 140.0),
    alt_m=500.0,
    b0=(0.20, 0.01, 0.43),
    noise=True,
    seed=1,
    lat0=47.0,
    lon0=8.0,
    baro_bias_m=10.0,
    with_mag=True,
    with_airspeed=True,
) -> Flight:
    rng = np.random.default_rng(seed)
    nz = (lambda s, n=1: rng.normal(0.0, s, n) if noise else np.zeros(n))
    dt = 1.0 / imu_hz
    n_steps = int(duration_s * imu_hz)
    fl = Flight()
    psi, n, e = psi0, 0.0, 0.0
    b0 = np.array(b0)
    wn, we = wind
    ramp = 5.0  # s to roll in/out
    rn = 6378137.0
    re = rn * math.cos(math.radians(lat0))
    p0 = 101325.0 * (1 - 0.0065 * alt_m / 288.15) ** 5.25588
    p_bias = 101325.0 * (1 - 0.0065 * (alt_m + baro_bias_m) / 288.15) ** 5.25588 - p0
    rho = p0 / (287.05287 * (288.15 - 0.0065 * alt_m))

    def bank(t):
        t1, t2 = turn
        if t < t1 or t > t2 + ramp:
            return 0.0, 0.0
        b = math.radians(bank_deg)
        if t < t1 + ramp:
            return b * (t - t1) / ramp, b / ramp
        if t > t2:
            return b * (1 - (t - t2) / ramp), -b / ramp
        return b, 0.0

    for k in range(n_steps):
        t = 10.0 + k * dt
        phi, phidot = bank(t)
        psidot = G * math.tan(phi) / va
        # body rates from Euler rates (θ' = 0)
        st, ct, sf, cf = math.sin(theta), math.cos(theta), math.sin(phi), math.cos(phi)
        p = phidot - psidot * st
        q = phidot * 0.0 + psidot * sf * ct
        r = psidot * cf * ct
        R = dcm(phi, theta, psi)
        a_ned = np.array([-va * psidot * math.sin(psi), va * psidot * math.cos(psi), 0.0])
        f_b = R @ (a_ned - np.array([0.0, 0.0, G]))
        gy = np.array([p, q, r]) + nz(0.003, 3)
        ac = f_b + nz(0.15, 3)
        mag = None
        if with_mag and k % mag_every == 0:
            mag = tuple(float(v) for v in (R @ b0 + nz(0.005, 3)))
        fl.imu.append(ImuSample(t, float(gy[0]), float(gy[1]), float(gy[2]),
                                float(ac[0]), float(ac[1]), float(ac[2]), mag, 30.0))
        vn, ve = va * math.cos(psi) + wn, va * math.sin(psi) + we
        if k % pressure_every == 0:
            ps = p0 + p_bias + float(nz(2.0)[0])
            dp = 0.5 * rho * va * va + float(nz(2.0)[0]) if with_airspeed else None
            fl.pressure.append(PressureSample(t, ps, dp, 15.0 - 0.0065 * alt_m))
        if k % gps_every == 0 and t > 12.0:
            pn_m, pe_m = n + float(nz(1.0)[0]), e + float(nz(1.0)[0])
            gvn, gve = vn + float(nz(0.1)[0]), ve + float(nz(0.1)[0])
            gs = math.hypot(gvn, gve)
            crs = math.atan2(gve, gvn) % (2 * math.pi)
            lat = lat0 + math.degrees(pn_m / rn)
            lon = lon0 + math.degrees(pe_m / re)
            fl.gps.append(GpsFix(t, 3, lat, lon, alt_m + float(nz(2.0)[0]), gs, crs, 1.5, 3.0, 0.2, 12))
        fl.truth.append((t, phi, theta, wrap_pi(psi), n, e, alt_m, wn, we, va))
        psi += psidot * dt
        n += vn * dt
        e += ve * dt
    return fl


def run(est, flight, on_step=None):
    """Feed a flight through an estimator; returns the list of
    (truth, estimate) pairs at each GPS fix time after initialisation."""
    out = []
    ti = 0
    truth = flight.truth
    for kind, s in flight.events():
        if kind == "imu":
            est.update_imu(s)
            while ti < len(truth) - 1 and truth[ti][0] < s.time_s - 1e-9:  # samples may be missing
                ti += 1
            if on_step is not None:
                on_step(est, truth[ti])
            ti += 1
        elif kind == "pressure":
            est.update_pressure(s)
        else:
            est.update_gps(s)
            e = est.estimate
            if e is not None:
                out.append((flight.truth[max(ti - 1, 0)], e))
    return out


# --------------------------------------------------------------------------- manoeuvres

def _rot_x(a):
    c, s = math.cos(a), math.sin(a)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


def _rot_y(a):
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


def _rot_z(a):
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def _smooth(t, t0, t1):
    """0 before t0, 1 after t1, a cosine ramp between."""
    if t <= t0:
        return 0.0
    if t >= t1:
        return 1.0
    return 0.5 - 0.5 * math.cos(math.pi * (t - t0) / (t1 - t0))


def takeoff_profile(t):
    """(Va, γ, μ, α) of a take-off: 8 s on the runway accelerating at ~3 m/s² to
    rotation at 18 m/s, then a climb at γ = 8° and α = 6°, levelling at 25 m/s."""
    va = 1.0 + 24.0 * _smooth(t, 2.0, 16.0)
    rot = _smooth(t, 9.0, 11.0)
    level = _smooth(t, 40.0, 44.0)
    gamma = math.radians(8.0) * rot * (1.0 - level)
    alpha = math.radians(6.0) * rot * (1.0 - level) + math.radians(3.0) * level
    return va, gamma, 0.0, alpha


def bank70_profile(t):
    """(Va, γ, μ, α) of a level 70° bank at 25 m/s: straight until 30 s, rolled in over
    1.5 s (~50°/s), held 40 s (≈ 7 orbits' worth of heading), rolled out, straight.
    α follows the load factor n = 1/cos μ (α = 3° n): 8.8° in the bank."""
    mu = math.radians(70.0) * (_smooth(t, 30.0, 31.5) - _smooth(t, 70.0, 71.5))
    alpha = math.radians(3.0) / math.cos(mu)
    return 25.0, 0.0, mu, alpha


def make_manoeuvre_flight(profile, duration_s=100.0, imu_hz=100.0, wind=(3.0, -2.0), chi0=math.radians(40.0),
                          alt_m=300.0, b0=(0.20, 0.01, 0.43), gps_hz=5.0, gps_delay_s=0.1, noise=True, seed=1,
                          lat0=47.0, lon0=8.0, on_ground_until=None) -> Flight:
    """A flight along ``profile(t) -> (Va, γ, μ, α)`` in wind axes (coordinated: no
    sideslip, χ' = g tan μ / Va), with the sensors from exact physics: the body
    frame is the wind frame rotated by α about its y axis, R_b^n = R_z(χ) R_y(γ)
    R_x(μ) R_y(α); the gyro reads the body rates of that rotation, the
    accelerometer R_n^b (a − g) with the trajectory's inertial acceleration, the
    GPS the ground velocity of ``gps_delay_s`` before its time stamp."""
    rng = np.random.default_rng(seed)
    nz = (lambda s, n=1: rng.normal(0.0, s, n) if noise else np.zeros(n))
    dt = 1.0 / imu_hz
    fl = Flight()
    b0 = np.array(b0)
    wn, we = wind
    rn = 6378137.0
    re = rn * math.cos(math.radians(lat0))
    h = 1e-4

    def rates_of(t, chi):
        va, gamma, mu, alpha = profile(t)
        return va, gamma, mu, alpha, (G * math.tan(mu) / va if va > 5.0 else 0.0)

    def rot(chi, t):
        va, gamma, mu, alpha = profile(t)
        return _rot_z(chi) @ _rot_y(gamma) @ _rot_x(mu) @ _rot_y(alpha)

    def vel(chi, t):
        va, gamma, mu, alpha = profile(t)
        return np.array([va * math.cos(gamma) * math.cos(chi) + wn, va * math.cos(gamma) * math.sin(chi) + we,
                         -va * math.sin(gamma)])

    chi, n, e, d = chi0, 0.0, 0.0, -alt_m
    gps_hist = []
    p0 = 101325.0
    k_gps = max(1, int(round(imu_hz / gps_hz)))
    for k in range(int(duration_s * imu_hz)):
        t = 10.0 + k * dt
        tt = t - 10.0
        va, gamma, mu, alpha, chid = rates_of(tt, chi)
        Rn = rot(chi, tt)
        Rm, Rp = rot(chi - chid * h, tt - h), rot(chi + chid * h, tt + h)
        W = Rn.T @ (Rp - Rm) / (2 * h)  # [ω×] = R^T Ṙ
        omega = np.array([W[2, 1] - W[1, 2], W[0, 2] - W[2, 0], W[1, 0] - W[0, 1]]) * 0.5
        a_n = (vel(chi + chid * h, tt + h) - vel(chi - chid * h, tt - h)) / (2 * h)
        if on_ground_until is not None and tt < on_ground_until:
            a_n[2] = 0.0  # the runway holds it
        f_b = Rn.T @ (a_n - np.array([0.0, 0.0, G]))
        gy = omega + nz(0.003, 3)
        ac = f_b + nz(0.15, 3)
        mag = tuple(float(v) for v in (Rn.T @ b0 + nz(0.005, 3))) if k % 2 == 0 else None
        fl.imu.append(ImuSample(t, *map(float, gy), *map(float, ac), mag, 30.0))
        alt = -d
        if k % 5 == 0:
            ps = p0 * (1 - 0.0065 * alt / 288.15) ** 5.25588
            rho = ps / (287.05287 * (288.15 - 0.0065 * alt))
            fl.pressure.append(PressureSample(t, ps + float(nz(2.0)[0]), 0.5 * rho * va * va + float(nz(2.0)[0]),
                                              15.0 - 0.0065 * alt))
        v = vel(chi, tt)
        gps_hist.append((t, n, e, alt, v[0], v[1]))
        if k % k_gps == 0 and t > 12.0:
            # the receiver's solution describes gps_delay_s before its stamp
            j = max(0, len(gps_hist) - 1 - int(round(gps_delay_s / dt)))
            _, gn, ge, galt, gvn, gve = gps_hist[j]
            gvn, gve = gvn + float(nz(0.1)[0]), gve + float(nz(0.1)[0])
            lat = lat0 + math.degrees((gn + float(nz(0.5)[0])) / rn)
            lon = lon0 + math.degrees((ge + float(nz(0.5)[0])) / re)
            fl.gps.append(GpsFix(t, 3, lat, lon, galt + float(nz(1.0)[0]), math.hypot(gvn, gve),
                                 math.atan2(gve, gvn) % (2 * math.pi), 1.0, 2.0, 0.2, 12))
        # Euler angles of R_b^n (ZYX)
        phi = math.atan2(Rn[2, 1], Rn[2, 2])
        theta = -math.asin(max(-1.0, min(1.0, Rn[2, 0])))
        psi = math.atan2(Rn[1, 0], Rn[0, 0])
        fl.truth.append((t, phi, theta, psi, n, e, alt, wn, we, va))
        chi += chid * dt
        n += v[0] * dt
        e += v[1] * dt
        d += v[2] * dt
    return fl
