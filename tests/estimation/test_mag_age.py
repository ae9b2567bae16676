"""A magnetometer reading older than the IMU sample that carries it
(``ImuSample.mag_age_s``: ArduPilot's 10 Hz compass mean, 50-60 ms): both
filters fuse it against their state of its own instant. Fused at arrival, a
reading ``a`` old puts the heading ``a·ψ'`` behind in a turn."""

from __future__ import annotations

import math

import numpy as np
import pytest

from mavekf.constants import wrap_pi
from mavekf.estimation.cascade import CascadedEKF
from mavekf.estimation.ins.estimator import InsEstimator
from mavekf.estimation.settings import EstimatorConfig

from .synthetic import make_flight, run

B0 = (0.20, 0.01, 0.43)
LAG_STEPS = 6  # 60 ms at 100 Hz
TURN = (40.0, 160.0)


def _cfg():
    c = EstimatorConfig()
    c.magnetics.declination_deg = math.degrees(math.atan2(B0[1], B0[0]))  # the synthetic field is not the WMM's
    c.magnetics.inclination_deg = math.degrees(math.atan2(B0[2], math.hypot(B0[0], B0[1])))
    c.magnetics.intensity_gauss = math.sqrt(sum(b * b for b in B0))
    c.ins.gps_delay_s = c.attitude.gps_delay_s = 0.0  # the synthetic fixes are of their time stamp
    return c


@pytest.fixture(scope="module")
def delayed_flight():
    """A 45° turn for 120 s at 16 m/s (ψ' = 35°/s), the field read at 10 Hz and
    carried 60 ms late, the GPS lost 20 s into the turn (the INS's heading is
    then the magnetometer's, not the wind triangle's); the same flight once
    with its age said and once not."""
    fl = make_flight(duration_s=200.0, mag_every=1, bank_deg=45.0, turn=TURN)
    imu = fl.imu
    said, unsaid = [], []
    for k, s in enumerate(imu):
        mag = imu[k - LAG_STEPS].mag_gauss if k >= LAG_STEPS and k % 10 == 0 else None
        said.append(s._replace(mag_gauss=mag, mag_age_s=0.06 if mag is not None else 0.0))
        unsaid.append(s._replace(mag_gauss=mag))
    out = []
    for samples in (said, unsaid):
        f = make_flight(duration_s=0.1)
        f.imu, f.pressure, f.truth = samples, fl.pressure, fl.truth
        f.gps = [g for g in fl.gps if g.time_s < TURN[0] + 20.0]
        out.append(f)
    return out


def _yaw_in_turn_deg(est, flight):
    """(mean, RMS) of the yaw error at every IMU step of the turn after its first 30 s, degrees."""
    err = []

    def step(est, tr):
        e = est.estimate
        if e is not None and TURN[0] + 30.0 <= tr[0] <= TURN[1]:
            err.append(wrap_pi(e.yaw_rad - tr[3]))

    run(est, flight, step)
    return math.degrees(float(np.mean(err))), math.degrees(float(np.sqrt(np.mean(np.square(err)))))


@pytest.mark.parametrize("kind", [CascadedEKF, InsEstimator])
def test_an_old_reading_is_fused_at_its_own_instant(delayed_flight, kind):
    """Measured: cascade −0.10 / 0.16° said, −2.17 / 2.18° not; INS −0.05 / 0.15°
    said, −0.47 / 0.49° not (mean / RMS)."""
    said, unsaid = delayed_flight
    mean_said, rms_said = _yaw_in_turn_deg(kind(_cfg()), said)
    _, rms_unsaid = _yaw_in_turn_deg(kind(_cfg()), unsaid)
    lag_deg = math.degrees(0.06 * 9.80665 / 16.0)  # a·ψ' = 2.1°
    assert abs(mean_said) < 0.1 * lag_deg
    assert rms_said < 0.4 * rms_unsaid and rms_said < 0.25


def test_the_ins_carries_a_reading_valid_between_two_filter_steps():
    """At 50 Hz a reading's instant falls between filter steps: the INS fuses it
    at the next one (up to 20 ms later) with its heading carried by the heading's
    rate. The field here is the mean of those 40 and 60 ms before (valid 50 ms
    before, between two samples), said 50 ms old; GPS lost in the turn as above.
    Measured: yaw −0.04 / 0.19° (mean / RMS); fused without the carry −0.13 / 0.23°."""
    fl = make_flight(duration_s=200.0, imu_hz=50.0, mag_every=1, pressure_every=2, gps_every=10,
                     bank_deg=45.0, turn=TURN)
    imu, out = fl.imu, []
    for k, s in enumerate(imu):
        mag = None
        if k >= 3 and k % 5 == 0:
            a, b = imu[k - 2].mag_gauss, imu[k - 3].mag_gauss
            mag = tuple(0.5 * (x + y) for x, y in zip(a, b))
        out.append(s._replace(mag_gauss=mag, mag_age_s=0.05 if mag is not None else 0.0))
    fl.imu = out
    fl.gps = [g for g in fl.gps if g.time_s < TURN[0] + 20.0]
    mean, rms = _yaw_in_turn_deg(InsEstimator(_cfg()), fl)
    assert abs(mean) < 0.08 and rms < 0.25
