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

from mavekf.samples import GpsFix, ImuSample, PressureSample

G = 9.80665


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
        fl.truth.append((t, phi, theta, math.atan2(math.sin(psi), math.cos(psi)), n, e, alt_m, wn, we, va))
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
