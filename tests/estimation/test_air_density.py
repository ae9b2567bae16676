"""Air density for the airspeed: ISA at the pressure altitude, not the
barometer's die temperature (settings.AirDataConfig.density_temperature)."""

from __future__ import annotations

import pytest

from mavekf.estimation import air_data
from mavekf.estimation.cascade import CascadedEKF
from mavekf.estimation.settings import EstimatorConfig
from mavekf.samples import ImuSample, PressureSample


def _airspeed(cfg, die_c, ps, qdyn):
    ekf = CascadedEKF(cfg)
    for k in range(300):
        t = k * 0.01
        ekf.update_imu(ImuSample(t, 0.0, 0.0, 0.0, 0.0, 0.0, -air_data.G0, None, None, 0))
        if k % 10 == 0:
            ekf.update_pressure(PressureSample(t, ps, qdyn, die_c, 0))
    return ekf.estimate.airspeed_mps


def test_density_from_isa_not_from_the_die_temperature():
    h = 1000.0
    ps = air_data.baro_pressure(h)
    t_isa = 15.0 - 0.0065 * h
    rho = air_data.density(ps, t_isa)
    qdyn = 0.5 * rho * 20.0**2  # 20 m/s true airspeed in the ISA air
    die = t_isa + 12.0  # a heated board (SCALED_PRESSURE.temperature)
    assert _airspeed(EstimatorConfig(), die, ps, qdyn) == pytest.approx(20.0, abs=0.05)
    # the die temperature as air temperature: ρ 4 % low, Va ~2 % (0.4 m/s) high
    cfg = EstimatorConfig()
    cfg.air_data.density_temperature = "sample"
    assert _airspeed(cfg, die, ps, qdyn) == pytest.approx(20.0 * ((die + 273.15) / (t_isa + 273.15)) ** 0.5, abs=0.05)
    # a warm day: the configured ISA offset is the air temperature's
    cfg = EstimatorConfig()
    cfg.air_data.isa_offset_c = 20.0
    rho_hot = air_data.density(ps, t_isa + 20.0)
    assert _airspeed(cfg, die, ps, 0.5 * rho_hot * 20.0**2) == pytest.approx(20.0, abs=0.05)


def test_density_temperature_is_validated():
    from mavekf.config import from_dict

    with pytest.raises(ValueError, match="density_temperature"):
        from_dict(EstimatorConfig, {"air_data": {"density_temperature": "die"}})
