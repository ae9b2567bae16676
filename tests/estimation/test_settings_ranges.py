"""Settings of the estimator extensions outside their range are errors that name them, not quiet negative variances."""

from __future__ import annotations

import pytest

from mavekf.config import ConfigError, load_config


@pytest.mark.parametrize("table,key,value", [("attitude", "gyro_bias_relearn_max_gain", 0.5),
                                             ("ins", "scale_learning_weight", -0.1),
                                             ("ins", "scale_learning_weight", 1.5),
                                             ("ins", "gps_height_correlation_s", -300.0),
                                             ("ins", "max_gyro_scale", -0.1),
                                             ("ins", "baro_reset_time_s", -1.0),
                                             ("ins", "gps_reset_time_s", -5.0),
                                             ("ins", "rate_roughness_weight", -0.025),
                                             ("ins", "rate_roughness_time_constant_s", 0.0),
                                             ("ins", "min_imu_rate_hz", -1.0),
                                             ("ins", "min_wing_imu_rate_hz", "nan"),
                                             ("heading", "hard_iron_initial_sd_gauss", -0.02),
                                             ("heading", "hard_iron_noise_gauss", 0.0),
                                             ("heading", "hard_iron_psd_gauss2ps", -1e-8),
                                             ("heading", "hard_iron_gate_chi2", -9.0),
                                             ("heading", "hard_iron_limit_gauss", "nan"),
                                             ("heading", "hard_iron_max_rate_hz", -10.0),
                                             ("attitude", "accel_fusion_period_s", "nan"),
                                             ("attitude", "accel_fusion_period_s", 0.5)])
def test_out_of_range_extension_settings_are_named(tmp_path, table, key, value):
    path = tmp_path / "bad.toml"
    path.write_text(f"[estimator.{table}]\n{key} = {value}\n")
    with pytest.raises((ConfigError, ValueError), match=key):
        load_config(str(path))


def test_the_defaults_and_the_off_values_are_accepted(tmp_path):
    path = tmp_path / "off.toml"
    path.write_text("[estimator.attitude]\ngyro_bias_relearn_max_gain = 1.0\n"
                    "[estimator.ins]\nscale_learning_weight = 0.0\ngps_height_correlation_s = 0.0\n")
    cfg = load_config(str(path))
    assert cfg.estimator.attitude.gyro_bias_relearn_max_gain == 1.0
    assert load_config().estimator.ins.scale_learning_weight == pytest.approx(0.1)
