"""Low-rate IMU streams (ground-station tlogs carry RAW_IMU at 1-4 Hz)."""

from __future__ import annotations

import math

from mavekf.estimation.cascade import CascadedEKF
from mavekf.estimation.settings import G0, EstimatorConfig
from mavekf.samples import ImuSample


def _cfg(dt):
    cfg = EstimatorConfig()
    cfg.guards.max_imu_dt_s = 2.5 * dt  # as the IMU-rate guard widens it for a low-rate stream
    return cfg


def _rolling(t, rate):
    phi = rate * t
    return ImuSample(t, rate, 0.0, 0.0, 0.0, -G0 * math.sin(phi), -G0 * math.cos(phi), None, None, 0), phi


def test_alignment_while_rotating_is_not_a_smeared_average():
    """A board turned by hand at 0.5 rad/s, 4 Hz: ten samples are 2.5 s and
    70° of roll; their mean is no tilt. The gyro says it turned, so the
    alignment comes from one sample (the average of ten was ~35° off)."""
    ekf = CascadedEKF(_cfg(0.25))
    t = 0.0
    while not ekf.initialised and t < 10.0:
        s, phi = _rolling(t, 0.5)
        ekf.update_imu(s)
        t += 0.25
    assert abs(math.degrees(ekf.att.phi - phi)) < 3.0


def test_low_rate_rotation_tracked_by_the_accelerometer():
    """Steady rolling at 1 rad/s sampled at 2 Hz (0.5 rad per sample) with the
    rate changing sign every 3 s: the rectangle rule with no discretisation
    noise lags and trusts the gyro; with the trapezoid and (|Δω|dt)²/12 the
    accelerometer keeps the roll within a few degrees."""
    ekf = CascadedEKF(_cfg(0.5))
    phi = 0.0
    t = 0.0
    errs = []
    for k in range(240):
        rate = 1.0 if (k // 6) % 2 == 0 else -1.0
        s = ImuSample(t, rate, 0.0, 0.0, 0.0, -G0 * math.sin(phi), -G0 * math.cos(phi), None, None, 0)
        ekf.update_imu(s)
        if k > 20:
            errs.append(math.degrees(ekf.att.phi - phi))
        phi += rate * 0.5
        t += 0.5
    rms = math.sqrt(sum(e * e for e in errs) / len(errs))
    assert rms < 6.0, rms
