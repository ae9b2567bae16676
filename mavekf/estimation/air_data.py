"""Air data: airspeed from differential pressure, barometric altitude from the
standard atmosphere, and the first-order low-pass prefilters.

Reference: Guo et al., Control and Decision 35(10) 2020, eqs 7-8 (pressure
sensor models) and §2 (prefilters); Beard & McLain, *Small Unmanned Aircraft*,
§7.3; ICAO standard atmosphere (Doc 7488) for the troposphere.

Pitot-static: the differential pressure is the dynamic pressure
``Δp = ρ Va² / 2``, so ``Va = sqrt(2 Δp / ρ)`` with the density from the
ideal-gas law ``ρ = p_static / (R T)``. The airspeed variance follows from the
differential-pressure noise by linearisation: ``σ_Va = σ_Δp / (ρ Va)``
(docs/estimator.md §7), floored at a minimum Va because the square root is infinitely
steep at zero.

Static pressure: troposphere of the standard atmosphere,
``h = T0/L · (1 − (p / p_ref)^(R L / g0))``, with ``p_ref`` the sea-level
reference (QNH; 101325 Pa gives pressure altitude).
"""

from __future__ import annotations

import math

from ..constants import G0

R_AIR = 287.05287
"""Specific gas constant of dry air, J/(kg·K)."""
T0_K = 288.15
"""Standard sea-level temperature, K."""
LAPSE_K_PER_M = 0.0065
"""Tropospheric temperature lapse rate, K/m."""
P0_PA = 101325.0
_BARO_EXP = R_AIR * LAPSE_K_PER_M / G0  # 0.190263


def density(static_pa: float, temperature_c: float) -> float:
    """Air density, kg/m³, from static pressure (Pa) and temperature (°C)."""
    return static_pa / (R_AIR * (temperature_c + 273.15))


def airspeed(diff_pa: float, rho: float) -> float:
    """True airspeed, m/s, from dynamic pressure (Pa) and density (kg/m³).

    A negative dynamic pressure (noise, offset at rest) gives 0, not a NaN."""
    if diff_pa <= 0.0:
        return 0.0
    return math.sqrt(2.0 * diff_pa / rho)


def airspeed_sd(diff_sd_pa: float, rho: float, va: float, va_min: float) -> float:
    """σ_Va = σ_Δp / (ρ Va), with Va floored at ``va_min`` (and never less
    than the value at Va = va_min of the exact inverse, so it stays finite)."""
    v = va if va > va_min else va_min
    return diff_sd_pa / (rho * v)


def baro_altitude(static_pa: float, p_ref_pa: float = P0_PA) -> float:
    """Standard-atmosphere altitude, m, above the level where p = p_ref."""
    return T0_K / LAPSE_K_PER_M * (1.0 - (static_pa / p_ref_pa) ** _BARO_EXP)


def baro_pressure(alt_m: float, p_ref_pa: float = P0_PA) -> float:
    """Inverse of :func:`baro_altitude`: static pressure, Pa, at ``alt_m``."""
    return p_ref_pa * (1.0 - LAPSE_K_PER_M * alt_m / T0_K) ** (1.0 / _BARO_EXP)


class LowPass:
    """First-order low-pass filter ``y' = (x − y) / τ`` with ``τ = 1/(2π fc)``,
    discretised exactly for a variable step: ``y += (1 − e^(−dt/τ)) (x − y)``.

    ``cutoff_hz = 0`` passes the input through. The first sample (or the first
    after :meth:`reset`) initialises the output, so there is no start-up ramp
    from zero."""

    __slots__ = ("tau", "y", "ready")

    def __init__(self, cutoff_hz: float):
        self.tau = 1.0 / (2.0 * math.pi * cutoff_hz) if cutoff_hz > 0.0 else 0.0
        self.y = 0.0
        self.ready = False

    def reset(self) -> None:
        self.ready = False

    def __call__(self, x: float, dt: float) -> float:
        if not self.ready or self.tau == 0.0:
            self.y = x
            self.ready = True
            return x
        if dt > 0.0:
            self.y += (1.0 - math.exp(-dt / self.tau)) * (x - self.y)
        return self.y
