"""Temperature compensation of sensor biases, and its least-squares fit.

Reference: Guo et al., Control and Decision 35(10) 2020, eqs 2-8 (biases β(T)
of the accelerometer, gyro and pressure sensors) and their remark that long
solar missions see large temperature swings; the polynomial model is the
usual one for MEMS IMUs (e.g. ArduPilot's ``INS_TCAL``).

Model per channel: ``bias(T) = Σ_k c_k (T − T_ref)^k``, subtracted from the
reading before the filters. Coefficients live in
:class:`~mavekf.estimation.settings.TemperatureConfig`.

Fitting (:func:`fit_temperature_model`): with the vehicle at rest while its
temperature changes, the gyro should read 0 and the differential pressure 0,
so their whole reading is bias and all coefficients are fitted. The
accelerometer reads gravity plus bias, and a constant bias cannot be told
from a constant tilt in one orientation; so only the temperature-dependent
terms (k ≥ 1) are fitted and c₀ is left 0. Likewise the static pressure:
ambient pressure is unknown, so only k ≥ 1 (assuming the weather holds still
over the test; a ``reference`` series can be supplied instead).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Optional, Sequence

import numpy as np

from mavekf.samples import ImuSample, PressureSample

from .settings import TemperatureConfig


def poly(coeffs: Sequence[float], dT: float) -> float:
    """Σ c_k dT^k (Horner)."""
    acc = 0.0
    for c in reversed(coeffs):
        acc = acc * dT + c
    return acc


class TemperatureModel:
    """Applies a :class:`TemperatureConfig` to raw sample values."""

    def __init__(self, cfg: TemperatureConfig):
        self.cfg = cfg
        self.t_ref = cfg.reference_c
        self.gyro = tuple(tuple(a) for a in cfg.gyro_rps)
        self.accel = tuple(tuple(a) for a in cfg.accel_mps2)
        self.static = tuple(cfg.static_pa)
        self.diff = tuple(cfg.diff_pa)
        if len(self.gyro) != 3 or len(self.accel) != 3:
            raise ValueError("temperature.gyro_rps and accel_mps2 need three axes")
        nz = lambda cs: any(c != 0.0 for c in cs)  # noqa: E731
        self.imu_active = cfg.enabled and (any(nz(a) for a in self.gyro) or any(nz(a) for a in self.accel))
        self.pressure_active = cfg.enabled and (nz(self.static) or nz(self.diff))

    def imu_bias(self, temperature_c: float) -> tuple:
        """(bp, bq, br, bax, bay, baz) at this temperature."""
        dT = temperature_c - self.t_ref
        g, a = self.gyro, self.accel
        return (poly(g[0], dT), poly(g[1], dT), poly(g[2], dT), poly(a[0], dT), poly(a[1], dT), poly(a[2], dT))

    def static_bias(self, temperature_c: float) -> float:
        return poly(self.static, temperature_c - self.t_ref)

    def diff_bias(self, temperature_c: float) -> float:
        return poly(self.diff, temperature_c - self.t_ref)


@dataclass
class ChannelFit:
    """One channel's fit: coefficients, residual rms, R², samples."""

    name: str
    coeffs: tuple
    rms: float
    r2: float
    n: int


@dataclass
class TemperatureFit:
    """Result of :func:`fit_temperature_model`."""

    config: TemperatureConfig
    channels: list = field(default_factory=list)
    temperature_range_c: tuple = (math.nan, math.nan)
    warnings: list = field(default_factory=list)

    def summary(self) -> str:
        lo, hi = self.temperature_range_c
        lines = [f"temperature range {lo:.1f} .. {hi:.1f} °C, reference {self.config.reference_c:.1f} °C"]
        for ch in self.channels:
            cs = ", ".join(f"{c:+.4g}" for c in ch.coeffs)
            lines.append(f"  {ch.name:10s} n={ch.n:6d}  coeffs [{cs}]  rms {ch.rms:.3g}  R² {ch.r2:.3f}")
        lines.extend(f"  warning: {w}" for w in self.warnings)
        return "\n".join(lines)


def fit_polynomial(temps, values, degree: int, reference_c: float, fit_offset: bool = True):
    """Least squares ``values ≈ Σ c_k (T − T_ref)^k``; returns (coeffs, rms, R²).

    With ``fit_offset=False`` the k = 0 term is fitted as a nuisance
    (a free mean) but returned as 0."""
    T = np.asarray(temps, dtype=float)
    y = np.asarray(values, dtype=float)
    ok = np.isfinite(T) & np.isfinite(y)
    T, y = T[ok], y[ok]
    if T.size < degree + 2:
        raise ValueError(f"need at least {degree + 2} samples, got {T.size}")
    dT = T - reference_c
    X = np.vander(dT, degree + 1, increasing=True)
    coef, *_ = np.linalg.lstsq(X, y, rcond=None)
    res = y - X @ coef
    rms = float(np.sqrt(np.mean(res**2)))
    var = float(np.var(y))
    r2 = 1.0 - float(np.mean(res**2)) / var if var > 0 else 1.0
    coef = [float(c) for c in coef]
    if not fit_offset:
        coef[0] = 0.0
    return tuple(coef), rms, r2


def fit_temperature_model(
    imu: Sequence[ImuSample] = (),
    pressure: Sequence[PressureSample] = (),
    degree: int = 1,
    reference_c: Optional[float] = None,
    static_reference_pa: Optional[Sequence[float]] = None,
    min_span_c: float = 5.0,
) -> TemperatureFit:
    """Fit the bias-versus-temperature model from samples of a vehicle at rest.

    ``imu``/``pressure``: samples carrying ``temperature_c`` (others are
    skipped). ``reference_c`` defaults to the mean temperature. Returns the
    :class:`TemperatureFit` whose ``config`` is a ready
    :class:`TemperatureConfig` (channels without data keep 0 coefficients)
    and whose ``channels`` carry the residual rms and R² per channel.
    A temperature span below ``min_span_c`` gives a warning: the slope is
    then poorly determined."""
    imu = [s for s in imu if s.temperature_c is not None and math.isfinite(s.temperature_c)]
    pressure = [s for s in pressure if s.temperature_c is not None and math.isfinite(s.temperature_c)]
    temps_all = [s.temperature_c for s in imu if s.temperature_c is not None]
    temps_all += [s.temperature_c for s in pressure if s.temperature_c is not None]
    if not temps_all:
        raise ValueError("no samples with a temperature to fit")
    t_ref = float(np.mean(temps_all)) if reference_c is None else float(reference_c)
    zero = (0.0,) * (degree + 1)
    gyro, accel = [zero] * 3, [zero] * 3
    static, diff = zero, zero
    fit = TemperatureFit(config=TemperatureConfig())
    fit.temperature_range_c = (float(min(temps_all)), float(max(temps_all)))
    if fit.temperature_range_c[1] - fit.temperature_range_c[0] < min_span_c:
        fit.warnings.append(
            f"temperature span {fit.temperature_range_c[1] - fit.temperature_range_c[0]:.1f} °C "
            f"< {min_span_c} °C: slopes poorly determined"
        )
    if imu:
        T = [s.temperature_c for s in imu]
        arr = np.array([[s.p_rps, s.q_rps, s.r_rps, s.ax_mps2, s.ay_mps2, s.az_mps2] for s in imu])
        for i, name in enumerate(("gyro_x", "gyro_y", "gyro_z")):
            c, rms, r2 = fit_polynomial(T, arr[:, i], degree, t_ref, True)
            gyro[i] = c
            fit.channels.append(ChannelFit(name, c, rms, r2, len(T)))
        for i, name in enumerate(("accel_x", "accel_y", "accel_z")):
            c, rms, r2 = fit_polynomial(T, arr[:, 3 + i], degree, t_ref, False)
            accel[i] = c
            fit.channels.append(ChannelFit(name, c, rms, r2, len(T)))
    if pressure:
        T = [s.temperature_c for s in pressure]
        ps = np.array([s.static_pa for s in pressure], dtype=float)
        if static_reference_pa is not None:
            c, rms, r2 = fit_polynomial(T, ps - np.asarray(static_reference_pa, dtype=float), degree, t_ref, True)
        else:
            c, rms, r2 = fit_polynomial(T, ps, degree, t_ref, False)
        static = c
        fit.channels.append(ChannelFit("static", c, rms, r2, len(T)))
        dd = [(s.temperature_c, s.diff_pa) for s in pressure if s.diff_pa is not None]
        if len(dd) > degree + 1:
            c, rms, r2 = fit_polynomial([a for a, _ in dd], [b for _, b in dd], degree, t_ref, True)
            diff = c
            fit.channels.append(ChannelFit("diff", c, rms, r2, len(dd)))
    fit.config = TemperatureConfig(
        enabled=True, reference_c=t_ref, gyro_rps=tuple(gyro), accel_mps2=tuple(accel),
        static_pa=tuple(static), diff_pa=tuple(diff),
    )
    return fit
