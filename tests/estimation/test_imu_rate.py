"""The IMU-gap guard follows a slow IMU (1-4 Hz ground-station streams) but
not dropouts of a fast one: the same rule live and in replay."""

import math

from mavekf.estimation.cascade import CascadedEKF
from mavekf.estimation.imu_rate import ImuRateGuard
from mavekf.estimation.settings import EstimatorConfig
from mavekf.estimation.vgo import VGO
from mavekf.samples import ImuSample

LEVEL = dict(p_rps=0.0, q_rps=0.0, r_rps=0.0, ax_mps2=0.0, ay_mps2=0.0, az_mps2=-9.81)


def _feed(est, times):
    for t in times:
        est.update_imu(ImuSample(t, **LEVEL))


def test_regular_slow_imu_widens_the_guard_and_is_integrated():
    for est in (CascadedEKF(EstimatorConfig()), VGO(EstimatorConfig())):
        _feed(est, [10.0 + 0.25 * k for k in range(40)])  # 4 Hz for 10 s
        events = [e.text for e in est.pop_events()]
        assert any(e.startswith("IMU at 4.0 Hz") for e in events), events
        gaps = est.estimate.health.rejected.get("imu_gap", 0) if isinstance(est, CascadedEKF) else est.rejected.get("imu_gap", 0)
        assert gaps == ImuRateGuard.SAMPLES  # only the samples it took to recognise the rate
        assert est.estimate is not None and math.isfinite(est.estimate.roll_rad)


def test_dropouts_of_a_fast_imu_do_not_widen_it():
    est = CascadedEKF(EstimatorConfig())
    t, times = 10.0, []
    for k in range(3000):  # 100 Hz with a 0.3-3 s dropout every second
        t += 0.01 if k % 100 else 0.3 + (k % 700) / 250.0
        times.append(t)
    _feed(est, times)
    assert not any(e.kind == "imu_rate" for e in est.pop_events())
    assert est.estimate.health.rejected["imu_gap"] == 29


def test_guard_needs_consecutive_regular_intervals():
    g = ImuRateGuard(0.2, 5.0)
    assert g.gap(0.0, 0.5) is None and g.max_dt == 0.2
    for k in range(1, 6):
        assert g.gap(0.5 * k, 0.5 * (k + 1)) is None
    assert g.gap(10.0, 10.5) is None  # a normal interval came between: the run restarts
    notes = [g.gap(10.0 + 0.5 * k, 10.5 + 0.5 * k) for k in range(1, 8)]
    assert notes[-1] and "2.0 Hz" in notes[-1] and math.isclose(g.max_dt, 1.25)
    assert ImuRateGuard(0.2, 5.0).gap(0.0, 6.0) is None  # a reset-size gap is never a rate
