"""Magnetometer handling: mounting rotation, hard/soft-iron calibration and
the local Earth field B0.

Reference: Guo et al., Control and Decision 35(10) 2020, §1 (magnetometer at
the wingtip) and eq 4 (``y_mag = R_v^b B0 + β + η``); NOAA/BGS World Magnetic
Model (WMM) through ``pygeomag``.

Correction chain (config :class:`~mavekf.estimation.settings.MagneticsConfig`)::

    m_body = R_mount · S · (m_sensor − b)

``b`` the hard-iron offset and ``S`` the soft-iron matrix, both in sensor
axes; ``R_mount`` rotates sensor axes into body axes. ``mount_rpy_deg`` gives
the sensor's orientation relative to the body as Z-Y-X Euler angles, exactly
like an attitude: ``R_s_b = R(roll, pitch, yaw)`` maps a body vector into
sensor axes, so ``R_mount = R_s_bᵀ``.

B0 in NED from declination D, inclination I and intensity F:
``B0 = F [cos I cos D, cos I sin D, sin I]``. pygeomag returns nT
(1 gauss = 10⁵ nT) and takes altitude in km.
"""

from __future__ import annotations

import datetime as _dt
import math
from typing import Optional

from ..constants import wrap_pi
from .settings import MagneticsConfig

NT_PER_GAUSS = 1.0e5


def dcm_ned_to_body(phi: float, theta: float, psi: float) -> tuple:
    """R_v^b(φ, θ, ψ) of docs/estimator.md §1, as a 3×3 tuple of rows."""
    sf, cf = math.sin(phi), math.cos(phi)
    st, ct = math.sin(theta), math.cos(theta)
    sp, cp = math.sin(psi), math.cos(psi)
    return (
        (ct * cp, ct * sp, -st),
        (sf * st * cp - cf * sp, sf * st * sp + cf * cp, sf * ct),
        (cf * st * cp + sf * sp, cf * st * sp - sf * cp, cf * ct),
    )


def _matmul(a, b):
    return tuple(tuple(sum(a[i][k] * b[k][j] for k in range(3)) for j in range(3)) for i in range(3))


def _transpose(a):
    return tuple(tuple(a[j][i] for j in range(3)) for i in range(3))


def field_from_elements(declination_rad: float, inclination_rad: float, intensity: float) -> tuple:
    """B0 (north, east, down) in the unit of ``intensity``."""
    ci = math.cos(inclination_rad)
    return (
        intensity * ci * math.cos(declination_rad),
        intensity * ci * math.sin(declination_rad),
        intensity * math.sin(inclination_rad),
    )


def decimal_year(when: Optional[_dt.datetime] = None) -> float:
    """A date as a decimal year (the WMM's time argument). Without one, the
    start of today (UTC): the field moves ~0.1° a year, and a replay of a log
    without a date then gives the same figures each time it runs that day,
    not ones that move with the clock between two runs."""
    if when is None:
        now = _dt.datetime.now(_dt.timezone.utc)
        when = _dt.datetime(now.year, now.month, now.day, tzinfo=_dt.timezone.utc)
    start = _dt.datetime(when.year, 1, 1, tzinfo=when.tzinfo)
    end = _dt.datetime(when.year + 1, 1, 1, tzinfo=when.tzinfo)
    return when.year + (when - start).total_seconds() / (end - start).total_seconds()


_GEOMAG = None


def wmm_elements(lat_deg: float, lon_deg: float, alt_m: float, year: float) -> tuple:
    """(declination rad, inclination rad, intensity gauss) from the WMM."""
    global _GEOMAG
    from pygeomag import GeoMag  # the one allowed non-numpy dependency

    if _GEOMAG is None:
        _GEOMAG = GeoMag()
    res = _GEOMAG.calculate(
        glat=lat_deg, glon=lon_deg, alt=alt_m / 1000.0, time=year, allow_date_outside_lifespan=True
    )
    return math.radians(res.d), math.radians(res.i), res.f / NT_PER_GAUSS


class Magnetics:
    """Applies the calibration and holds B0 (gauss, NED)."""

    def __init__(self, cfg: MagneticsConfig):
        self.cfg = cfg
        r, p, y = (math.radians(a) for a in cfg.mount_rpy_deg)
        mount = _transpose(dcm_ned_to_body(r, p, y))
        soft = tuple(tuple(float(v) for v in row) for row in cfg.soft_iron)
        if len(soft) != 3 or any(len(row) != 3 for row in soft):
            raise ValueError("magnetics.soft_iron must be a 3x3 matrix")
        self.matrix = _matmul(mount, soft)
        self.offset = tuple(float(v) for v in cfg.hard_iron_gauss)
        self.configured = None not in (cfg.declination_deg, cfg.inclination_deg, cfg.intensity_gauss)
        """All three field elements come from the configuration (no WMM needed)."""
        self.source = "default"
        self.b0 = self._elements_to_field(None)

    @property
    def field_known(self) -> bool:
        """B0 is more than the default field (before the first fix): the WMM's or the
        configuration's (not the default after a failed WMM). The default's inclination
        (+60°) and intensity are ~130° and tens of per cent off in the southern
        hemisphere; only its declination is used then."""
        return self.source in ("wmm", "config") or self.configured

    def _elements_to_field(self, wmm: Optional[tuple]) -> tuple:
        c = self.cfg
        d = math.radians(c.default_declination_deg)
        i = math.radians(c.default_inclination_deg)
        f = c.default_intensity_gauss
        if wmm is not None:
            d, i, f = wmm
        if c.declination_deg is not None:
            d = math.radians(c.declination_deg)
        if c.inclination_deg is not None:
            i = math.radians(c.inclination_deg)
        if c.intensity_gauss is not None:
            f = c.intensity_gauss
        return field_from_elements(d, i, f)

    def set_location(self, lat_deg: float, lon_deg: float, alt_m: float) -> str:
        """Compute B0 at the first GPS fix; returns a line for the event log."""
        c = self.cfg
        wmm = None
        if not self.configured:
            year = c.wmm_decimal_year if c.wmm_decimal_year is not None else decimal_year()
            try:
                wmm = wmm_elements(lat_deg, lon_deg, alt_m, year)
                self.source = "wmm"
            except Exception as exc:  # a broken coefficient file must not stop the filter
                self.source = f"default (WMM failed: {exc})"
        else:
            self.source = "config"
        self.b0 = self._elements_to_field(wmm)
        d = math.degrees(math.atan2(self.b0[1], self.b0[0]))
        i = math.degrees(math.atan2(self.b0[2], math.hypot(self.b0[0], self.b0[1])))
        f = math.sqrt(sum(v * v for v in self.b0))
        return f"magnetic field from {self.source}: declination {d:.2f} deg, inclination {i:.2f} deg, {f:.3f} gauss"

    def correct(self, m: tuple) -> tuple:
        """Sensor-axes reading (gauss) → calibrated body-axes vector (gauss)."""
        x = m[0] - self.offset[0]
        y = m[1] - self.offset[1]
        z = m[2] - self.offset[2]
        a = self.matrix
        return (
            a[0][0] * x + a[0][1] * y + a[0][2] * z,
            a[1][0] * x + a[1][1] * y + a[1][2] * z,
            a[2][0] * x + a[2][1] * y + a[2][2] * z,
        )


def tilt_compensated_heading(mb: tuple, phi: float, theta: float, b0: tuple) -> float:
    """Heading (rad, true) from a body-axes field, roll, pitch and B0.

    Levelling the body vector gives ``R_z(ψ) B0``, whose horizontal part is
    ``Bh [cos(ψ − D), sin(D − ψ)]``; so ``ψ = D + atan2(−m_hy, m_hx)``."""
    sf, cf = math.sin(phi), math.cos(phi)
    st, ct = math.sin(theta), math.cos(theta)
    mhx = ct * mb[0] + st * (sf * mb[1] + cf * mb[2])
    mhy = cf * mb[1] - sf * mb[2]
    psi = math.atan2(b0[1], b0[0]) + math.atan2(-mhy, mhx)
    return wrap_pi(psi)
