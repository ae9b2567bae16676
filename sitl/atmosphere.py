"""Standard atmosphere (ICAO troposphere) on a day that may be warmer than ISA.

Pressure is the hydrostatic integral through the *day's* temperature profile
T(h) = T0 + ΔT - L h, so p(h) = p0 (T(h)/T(0))^(g/(R L)); density from the gas
law. A barometer converted with the standard ISA therefore shows the usual
temperature error on a non-standard day.
"""

from __future__ import annotations

from .parameters import G0, AtmosphereParams

T0_ISA = 288.15


class Atmosphere:
    def __init__(self, p: AtmosphereParams):
        self.p = p
        self.expo = G0 / (p.gas_constant * p.lapse_rate)
        self.extra_offset_c = 0.0
        """Set by faults or tests: additional air temperature offset, °C."""

    def day_offset(self, t: float) -> float:
        return self.p.isa_offset_c + self.p.diurnal_rate_c_per_h * t / 3600.0 + self.extra_offset_c

    def temperature_k(self, h: float, t: float) -> float:
        return T0_ISA + self.day_offset(t) - self.p.lapse_rate * h

    def pressure(self, h: float, t: float) -> float:
        ts = T0_ISA + self.day_offset(t)
        return self.p.sea_level_pressure * ((ts - self.p.lapse_rate * h) / ts) ** self.expo

    def density(self, h: float, t: float) -> float:
        return self.pressure(h, t) / (self.p.gas_constant * self.temperature_k(h, t))
