"""The cascade's in-flight hard-iron learner (an extension of the paper).

A magnetometer calibrated on the ground keeps a residual offset ``b``
fixed in body axes (hard iron: a screw, a battery lead, a calibration that
was not quite round). Stage 2 compares the reading with the model field
turned by the attitude, so a residual of ``|b_h|`` against a horizontal
field ``B_h`` turns the heading by up to ``asin(|b_h|/B_h)``, once round per
turn of heading: on the simulated mission, with the simulator's 5 mgauss per
axis, 1.5-2.9° of "deviation" that was most of the cascade's yaw error
(docs/estimator.md §14.4).

Whatever the attitude, the field the vehicle sits in has one magnitude, so
the readings lie on a sphere about ``b``: ``|m − b|² = r²``. Written as

    m·m = 2 b·m + k,        k = r² − |b|²,

the sphere is linear in ``x = (b_x, b_y, b_z, k)``, and each reading is a
scalar measurement ``y = m·m`` with ``H = (2m_x, 2m_y, 2m_z, 1)`` of a
four-state Kalman filter (random-walk offsets, a constant ``k``). No
heading, GPS or field model enters: the attitude's own rotation observes
the offset. Level turns observe ``b_x, b_y`` (a circle in the body x-y
plane), banks and pitch ``b_z``; straight flight adds nothing and costs
nothing but a slowly growing covariance.

The measurement noise is that of ``m·m`` for per-axis noise σ:
``(2|m|σ)²``. Readings whose innovation fails the gate are not learnt from
(a current switched on, a disturbed field: ``HeadingStage``'s gate decides
about the heading itself). The learnt offset is subtracted from each reading
before stage 2 uses it.

Off by default (``HeadingConfig.hard_iron_initial_sd_gauss``): a field that
changes with the motors' current is not a sphere, and a take-off's current
step, with the attitude hardly changing, is learnt as an offset (the real
ArduCopter log of the public set). Soft iron as large as the hard iron
(the simulator's 1 % against 5 mgauss) also biases the fit: the sphere
tells a residual of tens of mgauss, not of a few.
"""

from __future__ import annotations

import math
from typing import Optional

from .settings import HeadingConfig


class HardIronLearner:
    __slots__ = ("x", "P", "sd", "r_sd", "psd", "gate", "lim", "min_dt", "t", "n", "rejected")

    def __init__(self, cfg: HeadingConfig):
        self.sd = cfg.hard_iron_initial_sd_gauss
        self.r_sd = cfg.hard_iron_noise_gauss
        self.psd = cfg.hard_iron_psd_gauss2ps
        self.gate = cfg.hard_iron_gate_chi2
        self.lim = cfg.hard_iron_limit_gauss
        # 20 % slack: readings at the very rate, with jitter, are all learnt
        self.min_dt = 0.8 / cfg.hard_iron_max_rate_hz if cfg.hard_iron_max_rate_hz > 0.0 else 0.0
        self.rejected = 0
        self.x = [0.0, 0.0, 0.0, 0.0]
        self.P: Optional[list] = None  # set at the first reading (k's prior is its magnitude²)
        self.t: Optional[float] = None
        self.n = 0

    @property
    def offset(self) -> tuple:
        """The learnt hard iron ``(b_x, b_y, b_z)``, gauss."""
        return (self.x[0], self.x[1], self.x[2])

    def update(self, m: tuple, t: float) -> tuple:
        """Learn from the body-axes reading ``m`` (gauss) at ``t`` and return it
        with the learnt offset removed."""
        t0 = self.t
        if t0 is None or t - t0 >= self.min_dt or t < t0:
            self._learn(m, t, t0)
        x = self.x
        return (m[0] - x[0], m[1] - x[1], m[2] - x[2])

    def _learn(self, m: tuple, t: float, t0: Optional[float]) -> None:
        mx, my, mz = m
        mm = mx * mx + my * my + mz * mz
        P = self.P
        self.t = t
        if P is not None and t0 is not None and t < t0:
            return  # the clock went back (a reboot): what was learnt stays, the interval restarts
        if P is None or t0 is None:
            v = self.sd * self.sd
            # the first reading lies on the sphere: k = m·m − 2 b·m, so with b
            # from its prior (0, v I) k has variance 4 |m|² v, correlated −2 m_i v
            rs = 2.0 * math.sqrt(mm) * self.r_sd
            c = (-2.0 * mx * v, -2.0 * my * v, -2.0 * mz * v)
            self.x = [0.0, 0.0, 0.0, mm]
            self.P = [[v, 0.0, 0.0, c[0]], [0.0, v, 0.0, c[1]], [0.0, 0.0, v, c[2]], [c[0], c[1], c[2], 4.0 * mm * v + rs * rs]]
            return
        q = self.psd * (t - t0)
        P[0][0] += q
        P[1][1] += q
        P[2][2] += q
        x = self.x
        h = (2.0 * mx, 2.0 * my, 2.0 * mz, 1.0)
        y = mm - (h[0] * x[0] + h[1] * x[1] + h[2] * x[2] + x[3])
        ph = [P[i][0] * h[0] + P[i][1] * h[1] + P[i][2] * h[2] + P[i][3] for i in range(4)]
        rs = 2.0 * math.sqrt(mm) * self.r_sd
        s = h[0] * ph[0] + h[1] * ph[1] + h[2] * ph[2] + ph[3] + rs * rs
        if not (s > 0.0) or y * y > self.gate * s:
            self.rejected += 1
            return
        lim = self.lim
        for i in range(4):
            k = ph[i] / s
            v = x[i] + k * y
            x[i] = (lim if v > lim else (-lim if v < -lim else v)) if i < 3 else v
            row = P[i]
            for j in range(i, 4):
                row[j] -= k * ph[j]
                if j != i:
                    P[j][i] = row[j]
        self.n += 1
