"""Altitude stage (an extension beyond the paper): altitude, climb rate and
barometric bias, with GPS altitude teaching the baro bias.

Reference: the paper (Guo et al., Control and Decision 35(10) 2020, §4)
reports a ~12 m static altitude error: the absolute bias of the MS5611
(±1.5 mbar) and of the airspeed-dependent static-port error. GPS altitude is
unbiased but noisy; combining the two in a small Kalman filter gives the
barometer's smoothness with GPS's absolute level (a standard
complementary/bias-estimating arrangement, e.g. Beard & McLain §8.7's "GPS
smoothing" idea applied vertically).

State ``x = [h, ḣ, b]`` (altitude above MSL m, climb rate m/s up, baro bias
m); kinematics driven by the accelerometer's vertical acceleration ``a``
(the IMU stage accumulates ``∫a dt`` between two predictions, see
:meth:`AltitudeStage.predict_to`), with random-walk climb rate and bias::

    h' = ḣ,  ḣ' = a + w_v,  b' = w_b        A = [[0,1,0],[0,0,0],[0,0,0]]

A² = 0, so ``Ad = I + A dt`` is exact and ``P ← Ad P Adᵀ + Q dt``.
Without the acceleration (``du`` never accumulated: a low-rate IMU, or the
input switched off) this is the constant-velocity model, whose climb random
walk (``climb_psd_m2ps3`` 0.5 (m/s)²/s: ±0.7 m/s in a second) cannot follow a
fixed wing's pull-up: ArduPlane's FBWA doublet turns −6 m/s of descent into
+11 m/s of climb in 0.6 s (~3 g), the prediction falls metres behind
barometer and GPS alike, both are gated, and nothing re-opens the gate until
the GPS-rejection reset.
Measurements: barometric altitude ``z_baro = h + b`` (C = [1, 0, 1]) at each
pressure sample, GPS altitude ``z_gps = h`` (C = [1, 0, 0]) at each fix.
Scalar Joseph-form updates in plain floats (``P`` as its six upper
entries). Without GPS the bias never moves from 0 and the altitude is the
baro altitude, as in the paper.
"""

from __future__ import annotations

from .settings import AltitudeConfig


def F(dt: float):
    return ((1.0, dt, 0.0), (0.0, 1.0, 0.0), (0.0, 0.0, 1.0))


C_BARO = (1.0, 0.0, 1.0)
C_GPS = (1.0, 0.0, 0.0)


class AltitudeStage:
    """P entries: a = P_hh, b = P_hv, c = P_hb, d = P_vv, e = P_vb, f = P_bb."""

    __slots__ = ("h", "v", "b", "P", "t", "qv", "qb", "gate", "initialised", "rejected",
                 "consecutive", "test_ratio", "max_climb", "cfg", "du", "dtu", "acc_dt")

    def __init__(self, cfg: AltitudeConfig):
        self.cfg = cfg
        self.qv = cfg.climb_psd_m2ps3
        self.qb = cfg.bias_psd_m2ps
        self.gate = cfg.gate_chi2
        self.max_climb = cfg.max_climb_mps
        self.h = self.v = self.b = 0.0
        self.P = [1.0, 0.0, 0.0, 1.0, 0.0, 1.0]
        self.t: float | None = None
        self.initialised = False
        self.rejected = 0
        self.consecutive = 0
        self.test_ratio = 0.0
        self.du = 0.0
        """∫a dt, m/s: vertical acceleration (up) accumulated since the last prediction."""
        self.dtu = 0.0
        """The time ``du`` covers, s."""
        self.acc_dt = cfg.accel_input_max_dt_s if cfg.accel_input else -1.0
        """Longest IMU interval integrated, s (−1: none)."""

    def accelerate(self, a_up: float, dt: float) -> None:
        """One IMU interval's vertical acceleration (up, m/s², gravity removed);
        an interval longer than ``accel_input_max_dt_s`` adds nothing."""
        if dt <= self.acc_dt:
            self.du += a_up * dt
            self.dtu += dt

    def initialise(self, h: float, t: float, h_sd: float, bias_sd: float) -> None:
        self.h, self.v, self.b = h, 0.0, 0.0
        self.P = [h_sd * h_sd, 0.0, 0.0, 1.0, 0.0, bias_sd * bias_sd]
        self.t = t
        self.initialised = True
        self.consecutive = 0
        self.du = self.dtu = 0.0

    def reference(self, h: float, h_sd: float, baro: float, baro_sd: float, t: float) -> None:
        """Set the state from an absolute altitude ``h`` (GPS) and a baro
        altitude taken at the same time: ``b = baro − h``, with
        Var(h) = h_sd², Var(b) = h_sd² + baro_sd², Cov(h, b) = −h_sd².
        The offset between pressure altitude and MSL is weather (±30 hPa is
        ±250 m): it must be measured, not assumed small."""
        self.h, self.b = h, baro - h
        v = self.v if self.initialised else 0.0
        self.v = v
        hv = h_sd * h_sd
        self.P = [hv, 0.0, -hv, self.P[3] if self.initialised else 1.0, 0.0, hv + baro_sd * baro_sd]
        self.t = t
        self.initialised = True
        self.consecutive = 0

    def forget(self) -> None:
        """Not initialised: the next baro sample starts it again."""
        self.initialised = False

    def predict_to(self, t: float) -> bool:
        """Propagate to time ``t``; False (and nothing done) if t is not later
        or the stage is not initialised."""
        if self.t is None:
            return False
        dt = t - self.t
        if not dt > 0.0:
            return dt == 0.0
        self.t = t
        if self.dtu > 0.0:
            # the mean acceleration over the IMU intervals since the last prediction
            dv = self.du * (dt / self.dtu)
            self.du = self.dtu = 0.0
            self.h += (self.v + 0.5 * dv) * dt
            v = self.v + dv
            self.v = -self.max_climb if v < -self.max_climb else (self.max_climb if v > self.max_climb else v)
        else:
            self.h += self.v * dt
        a, b, c, d, e, f = self.P
        self.P = [
            a + 2.0 * dt * b + dt * dt * d,
            b + dt * d,
            c + dt * e,
            d + self.qv * dt,
            e,
            f + self.qb * dt,
        ]
        return True

    def at(self, t: float) -> tuple:
        """(h, Var h, ḣ, Var ḣ) propagated to ``t`` without changing the state:
        what the stage says at an estimate's time. Between pressure samples
        that is a few ms, but after an input gap (a busy link drops seconds of
        data) the last sample can be seconds old while the IMU has resumed: the
        stale ``h`` would be off by the climb over the gap (25 m after 10 s at
        2.5 m/s)."""
        a, b, _, d, _, _ = self.P
        dt = t - self.t if self.t is not None else 0.0
        if not dt > 0.0:
            return self.h, a, self.v, d
        dv = self.du  # the climb the accelerometer added since the last prediction
        return self.h + (self.v + 0.5 * dv) * dt, a + 2.0 * dt * b + dt * dt * d, self.v + dv, d + self.qv * dt

    def update(self, z: float, r: float, baro: bool) -> bool:
        """Scalar update with z = h + b (baro) or z = h (GPS), Joseph form."""
        a, b, c, d, e, f = self.P
        if baro:
            y = z - self.h - self.b
            # P cᵀ for c = [1, 0, 1]
            p0, p1, p2 = a + c, b + e, c + f
            s = p0 + p2 + r
        else:
            y = z - self.h
            p0, p1, p2 = a, b, c
            s = a + r
        nis = y * y / s
        self.test_ratio = nis / self.gate
        if nis > self.gate:
            self.rejected += 1
            self.consecutive += 1
            return False
        k0, k1, k2 = p0 / s, p1 / s, p2 / s
        self.h += k0 * y
        v = self.v + k1 * y
        self.v = -self.max_climb if v < -self.max_climb else (self.max_climb if v > self.max_climb else v)
        self.b += k2 * y
        # Joseph form P = M P Mᵀ + r k kᵀ with M = I − k c, unrolled:
        # N = M P (rows i: P_i − k_i (c·P)_j), then N Mᵀ.
        c2 = 1.0 if baro else 0.0
        # row vector cᵀP (c = [1, 0, c2]) equals (P c)ᵀ = (p0, p1, p2)
        n00, n01, n02 = a - k0 * p0, b - k0 * p1, c - k0 * p2
        n10, n11, n12 = b - k1 * p0, d - k1 * p1, e - k1 * p2
        n20, n22 = c - k2 * p0, f - k2 * p2  # N21 is not needed: the result is symmetric
        # (N Mᵀ)_ij = N_ij − (N c)_i k_j
        nc0 = n00 + c2 * n02
        nc1 = n10 + c2 * n12
        nc2 = n20 + c2 * n22
        self.P = [
            n00 - nc0 * k0 + r * k0 * k0,
            n01 - nc0 * k1 + r * k0 * k1,
            n02 - nc0 * k2 + r * k0 * k2,
            n11 - nc1 * k1 + r * k1 * k1,
            n12 - nc1 * k2 + r * k1 * k2,
            n22 - nc2 * k2 + r * k2 * k2,
        ]
        self.consecutive = 0
        return True

    def matrix(self):
        a, b, c, d, e, f = self.P
        return ((a, b, c), (b, d, e), (c, e, f))

    def healthy(self) -> bool:
        a, b, c, d, e, f = self.P
        t = self.h + self.v + self.b + a + d + f
        return t == t and abs(t) < 1e30 and a > 0 and d > 0 and f > 0
