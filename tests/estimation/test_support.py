"""Settings round trip, air data, magnetics (WMM, mount, calibration) and the
temperature model fit."""

import math

import numpy as np
import pytest
import tomllib

from mavekf.config import ConfigError, dumps_toml, from_dict
from mavekf.estimation import air_data
from mavekf.estimation.magnetics import Magnetics, dcm_ned_to_body, tilt_compensated_heading, wmm_elements
from mavekf.estimation.settings import EstimatorConfig, MagneticsConfig, TemperatureConfig
from mavekf.estimation.temperature import TemperatureModel, fit_temperature_model
from mavekf.samples import ImuSample, PressureSample


def test_config_round_trips_through_toml():
    c = EstimatorConfig()
    c.attitude.accel_noise_mps2 = 0.8
    c.magnetics.declination_deg = -3.5
    c.magnetics.soft_iron = ((1.1, 0.0, 0.01), (0.0, 0.9, 0.0), (0.01, 0.0, 1.0))
    c.temperature.gyro_rps = ((0.01, 1e-4), (0.0, -2e-4), (0.0, 0.0))
    c.mode = "two_stage"
    back = from_dict(EstimatorConfig, tomllib.loads(dumps_toml(c)))
    assert back == c
    assert from_dict(EstimatorConfig, tomllib.loads(dumps_toml(EstimatorConfig()))) == EstimatorConfig()


def test_config_errors_name_the_key():
    with pytest.raises(ConfigError, match="attitude.accel_nois"):
        from_dict(EstimatorConfig, {"attitude": {"accel_nois": 1.0}})
    with pytest.raises(ValueError, match="mode"):
        from_dict(EstimatorConfig, {"mode": "one_stage"})


def test_air_data_standard_atmosphere_and_airspeed():
    # ISA: 1000 m ↔ 89874.6 Pa, sea level density 1.225 kg/m³
    assert air_data.baro_pressure(1000.0) == pytest.approx(89874.6, abs=1.0)
    assert air_data.baro_altitude(89874.6) == pytest.approx(1000.0, abs=0.1)
    rho = air_data.density(101325.0, 15.0)
    assert rho == pytest.approx(1.225, abs=1e-3)
    assert air_data.airspeed(0.5 * rho * 15.0**2, rho) == pytest.approx(15.0)
    assert air_data.airspeed(-3.0, rho) == 0.0
    # σ_Va = σ_Δp / (ρ Va): numerically
    dva = air_data.airspeed(0.5 * rho * 15.0**2 + 1.0, rho) - 15.0
    assert air_data.airspeed_sd(1.0, rho, 15.0, 3.0) == pytest.approx(dva, rel=1e-2)
    lp = air_data.LowPass(1.0)
    y = [lp(1.0 if k else 0.0, 0.01) for k in range(200)]
    tau = 1 / (2 * math.pi)
    assert y[0] == 0.0 and y[100] == pytest.approx(1 - math.exp(-1.0 / tau), rel=1e-6)


def test_wmm_declination_matches_published_values():
    # NOAA magnetic-field calculator (WMM2025), mid-2025: Boulder CO ≈ 7.8° E,
    # Greenwich ≈ 1.0° E; total intensity ≈ 51.3 µT and 49.1 µT.
    d, i, f = wmm_elements(40.015, -105.27, 1600.0, 2025.5)
    assert math.degrees(d) == pytest.approx(7.8, abs=0.5)
    assert math.degrees(i) == pytest.approx(66.0, abs=0.7)
    assert f == pytest.approx(0.51, abs=0.02)  # gauss, not nT
    d, i, f = wmm_elements(51.48, 0.0, 0.0, 2025.5)
    assert math.degrees(d) == pytest.approx(1.0, abs=0.5)


def test_magnetics_override_mount_and_calibration():
    cfg = MagneticsConfig(declination_deg=10.0, wmm_decimal_year=2025.5)
    m = Magnetics(cfg)
    m.set_location(40.0, -105.0, 1600.0)
    assert math.degrees(math.atan2(m.b0[1], m.b0[0])) == pytest.approx(10.0)
    assert math.sqrt(sum(v * v for v in m.b0)) == pytest.approx(0.51, abs=0.02)  # rest from WMM
    # a sensor mounted yawed 90° with hard iron and a gain error is undone
    cfg = MagneticsConfig(mount_rpy_deg=(0.0, 0.0, 90.0), hard_iron_gauss=(0.05, -0.02, 0.1),
                          soft_iron=((1 / 1.2, 0, 0), (0, 1.0, 0), (0, 0, 1.0)))
    m = Magnetics(cfg)
    body = np.array([0.2, 0.1, 0.4])
    sensor = np.array(dcm_ned_to_body(0, 0, math.radians(90))) @ body
    raw = sensor * np.array([1.2, 1.0, 1.0]) + np.array(cfg.hard_iron_gauss)
    assert np.allclose(m.correct(tuple(raw)), body)


def test_tilt_compensated_heading():
    b0 = (0.2, 0.02, 0.43)
    for psi in np.linspace(-3.1, 3.1, 13):
        for phi, theta in ((0.0, 0.0), (0.6, -0.3), (-1.0, 0.5)):
            mb = np.array(dcm_ned_to_body(phi, theta, psi)) @ np.array(b0)
            assert tilt_compensated_heading(mb, phi, theta, b0) == pytest.approx(psi, abs=1e-9)


def test_temperature_fit_recovers_known_coefficients():
    rng = np.random.default_rng(11)
    T = np.linspace(10.0, 45.0, 3000)
    gyro = [(0.002, 1.5e-4, -2e-6), (-0.001, -8e-5, 0.0), (0.0005, 5e-5, 1e-6)]
    accel_slope = (0.004, -0.003, 0.006)
    g_body = (0.3, -0.2, -9.79)  # tilted, at rest
    imu = []
    for k, t in enumerate(T):
        d = t - 25.0
        rates = [c[0] + c[1] * d + c[2] * d * d + rng.normal(0, 2e-4) for c in gyro]
        acc = [g_body[i] + accel_slope[i] * d + rng.normal(0, 0.01) for i in range(3)]
        imu.append(ImuSample(float(k), *rates, *acc, None, float(t)))
    pres = [PressureSample(float(k), 95000.0 + 2.0 * (t - 25.0) + rng.normal(0, 1.0),
                           1.5 - 0.05 * (t - 25.0) + rng.normal(0, 0.3), float(t)) for k, t in enumerate(T)]
    fit = fit_temperature_model(imu, pres, degree=2, reference_c=25.0)
    cfg = fit.config
    for i in range(3):
        assert np.allclose(cfg.gyro_rps[i], gyro[i], atol=[3e-5, 2e-6, 3e-7])
        assert cfg.accel_mps2[i][0] == 0.0  # not observable at rest in one orientation
        assert cfg.accel_mps2[i][1] == pytest.approx(accel_slope[i], abs=5e-4)
    assert cfg.static_pa[1] == pytest.approx(2.0, abs=0.05) and cfg.static_pa[0] == 0.0
    assert cfg.diff_pa[0] == pytest.approx(1.5, abs=0.05) and cfg.diff_pa[1] == pytest.approx(-0.05, abs=0.005)
    gx = next(c for c in fit.channels if c.name == "gyro_x")
    assert gx.rms == pytest.approx(2e-4, rel=0.1) and gx.r2 > 0.9
    assert "gyro_x" in fit.summary() and not fit.warnings
    # applying the model removes the bias
    model = TemperatureModel(cfg)
    assert model.imu_active and model.pressure_active
    b = model.imu_bias(40.0)
    assert b[0] == pytest.approx(gyro[0][0] + gyro[0][1] * 15 + gyro[0][2] * 225, abs=1e-4)
    # and it is loadable config
    assert isinstance(cfg, TemperatureConfig)


def test_temperature_fit_warns_on_a_small_span_and_needs_temperatures():
    imu = [ImuSample(float(k), 0.001, 0, 0, 0, 0, -9.8, None, 25.0 + 0.001 * k) for k in range(100)]
    assert fit_temperature_model(imu).warnings
    with pytest.raises(ValueError):
        fit_temperature_model([ImuSample(0.0, 0, 0, 0, 0, 0, -9.8)])
