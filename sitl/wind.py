"""Steady wind plus Dryden turbulence ([BM] §4.4, MIL-F-8785C).

Gusts are generated in body axes by the [BM] eq 4.10 shaping filters driven
by unit white noise, with the speed-dependent bandwidth Va/L:

    H_u(s) = σ_u √(2Va/L_u) / (s + Va/L_u)
    H_v(s) = σ_v √(3Va/L_v) (s + Va/(√3 L_v)) / (s + Va/L_v)²     (same for w)

H_u is integrated exactly (first-order Gauss-Markov with variance σ_u²); the
second-order filters are stepped in controllable canonical form with the
exact discrete input covariance approximated by forward Euler, which is
accurate because Va Ts / L ≈ 3e-4 at 100 Hz. The gusts the airframe feels
are then lagged by (b/2)/Va (≈0.16 s, gust penetration along the span), which
leaves the Dryden variance unchanged (its power is below 0.01 Hz-1 Hz) but
removes the unphysical white-noise force of an unfiltered w gust. Plain
floats: this runs at the physics rate.
"""

from __future__ import annotations

import math
import random

from .parameters import TURBULENCE, WindParams


class Wind:
    def __init__(self, p: WindParams, rng: random.Random):
        if p.turbulence not in TURBULENCE:
            raise ValueError(f"unknown turbulence level {p.turbulence!r} (choose {', '.join(TURBULENCE)})")
        self.p = p
        self.rng = rng
        self.l_uv, self.l_w, self.s_uv, self.s_w = TURBULENCE[p.turbulence]
        self.gu = 0.0
        # second-order filter states for v and w
        self.v1 = self.v2 = 0.0
        self.w1 = self.w2 = 0.0
        self.gust_b = (0.0, 0.0, 0.0)
        self.extra_ned = (0.0, 0.0, 0.0)
        """Set by faults: a discrete gust added in NED, m/s."""
        self.steady = (p.wind_n, p.wind_e, p.wind_d)
        if self.s_uv > 0 or self.s_w > 0:
            # start in the filters' stationary distribution: run them 5 L/Va (~170 s) at cruise speed
            for _ in range(int(5 * self.l_uv / 16.0 / 0.02)):
                self.step(16.0, 0.02)

    def _second(self, x1, x2, a, b, k, dt):
        # H = k (s + b)/(s + a)^2 ; x1' = x2, x2' = -a² x1 - 2a x2 + n (unit PSD white noise)
        n = self.rng.gauss(0.0, 1.0) / math.sqrt(dt)
        x1n = x1 + dt * x2
        x2n = x2 + dt * (-a * a * x1 - 2.0 * a * x2 + n)
        return x1n, x2n, k * (b * x1n + x2n)

    def step(self, va: float, dt: float) -> tuple:
        """Advance the gust filters by dt at airspeed va; returns body gusts."""
        if self.s_uv <= 0 and self.s_w <= 0:
            self.gust_b = (0.0, 0.0, 0.0)
            return self.gust_b
        va = max(va, 5.0)
        a = va / self.l_uv
        phi = math.exp(-a * dt)
        self.gu = phi * self.gu + self.s_uv * math.sqrt(1.0 - phi * phi) * self.rng.gauss(0.0, 1.0)
        self.v1, self.v2, gv = self._second(self.v1, self.v2, a, a / math.sqrt(3.0),
                                             self.s_uv * math.sqrt(3.0 * a), dt)
        aw = va / self.l_w
        self.w1, self.w2, gw = self._second(self.w1, self.w2, aw, aw / math.sqrt(3.0),
                                             self.s_w * math.sqrt(3.0 * aw), dt)
        # gust penetration: the wing averages gusts shorter than its span; without
        # this lag Dryden's w (relative degree 1) would kick the accelerometer
        # with a white-noise force every step
        k = dt / (self.p.gust_filter_length / va + dt)
        fu, fv, fw = self.gust_b
        self.gust_b = (fu + k * (self.gu - fu), fv + k * (gv - fv), fw + k * (gw - fw))
        return self.gust_b
