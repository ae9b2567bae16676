"""Random, hostile sample streams: the estimators never raise, never return
a non-finite roll/pitch or standard deviation, and keep running."""

import math

from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from mavekf.estimation.cascade import CascadedEKF
from mavekf.estimation.ins.estimator import InsEstimator
from mavekf.estimation.settings import EstimatorConfig
from mavekf.estimation.vgo import VGO
from mavekf.samples import GpsFix, ImuSample, PressureSample

wild = st.one_of(
    st.floats(-20.0, 20.0), st.floats(allow_nan=True, allow_infinity=True),
    st.sampled_from([0.0, -9.81, 1e9, -1e9, math.nan, math.inf]),
)
dts = st.one_of(st.floats(0.001, 0.05), st.sampled_from([0.0, -0.01, 0.3, 7.0, 700.0, math.nan]))

imu = st.builds(
    lambda dt, p, q, r, ax, ay, az, mag, boot: ("imu", dt, (p, q, r, ax, ay, az, mag, boot)),
    dts, wild, wild, wild, wild, wild, wild,
    st.one_of(st.none(), st.tuples(wild, wild, wild), st.just((0.2, 0.0, 0.43))),
    st.sampled_from([0, 0, 0, 0, 1]),
)
press = st.builds(lambda dt, ps, dp: ("pressure", dt, (ps, dp)), dts,
                  st.one_of(st.floats(90000, 102000), wild), st.one_of(st.none(), st.floats(-50, 400), wild))
gps = st.builds(lambda dt, ft, lat, lon, gs, crs, hacc, ant: ("gps", dt, (ft, lat, lon, gs, crs, hacc, ant)), dts,
                st.sampled_from([0, 2, 3, 3, 6]), st.one_of(st.floats(46.9, 47.1), wild),
                st.one_of(st.floats(7.9, 8.1), wild), st.one_of(st.floats(0, 30), wild),
                st.one_of(st.floats(0, 6.28), wild), st.one_of(st.none(), st.floats(0.5, 50)),
                # the antenna's place as the decoders give it (checked finite, within ±5 m)
                st.one_of(st.none(), st.tuples(st.floats(-5, 5), st.floats(-5, 5), st.floats(-5, 5))))


def _feed(est, ops, n_level=300):
    t = 100.0
    level = ImuSample(t, 0.0, 0.0, 0.0, 0.0, 0.0, -9.80665, (0.2, 0.0, 0.43))
    for k in range(n_level):  # aligned first (on a steady window), so the hostile part hits a running filter
        est.update_imu(level._replace(time_s=t + 0.01 * k))
    assert est.estimate is not None
    t += 0.01 * n_level
    for kind, dt, v in ops:
        if math.isfinite(dt):
            t += dt
        ts = t if math.isfinite(dt) else dt
        if kind == "imu":
            p, q, r, ax, ay, az, mag, boot = v
            est.update_imu(ImuSample(ts, p, q, r, ax, ay, az, mag, 25.0, boot))
        elif kind == "pressure":
            est.update_pressure(PressureSample(ts, v[0], v[1], 20.0))
        else:
            ft, lat, lon, gs, crs, hacc, ant = v
            est.update_gps(GpsFix(ts, ft, lat, lon, 500.0, gs, crs, hacc, antenna_m=ant))
        e = est.estimate
        if e is not None:
            assert math.isfinite(e.roll_rad) and math.isfinite(e.pitch_rad)
            assert -math.pi <= e.roll_rad <= math.pi and abs(e.pitch_rad) < 1.6
            for sd in (e.roll_sd, e.pitch_sd, e.yaw_sd, e.north_sd, e.groundspeed_sd, e.wind_north_sd, e.alt_sd):
                assert math.isnan(sd) or (math.isfinite(sd) and sd >= 0.0)
            for v2 in (e.yaw_rad, e.north_m, e.wind_north_mps, e.alt_m, e.airspeed_mps, e.lat_deg):
                assert math.isnan(v2) or math.isfinite(v2)
    est.pop_events()


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.lists(st.one_of(imu, imu, imu, press, gps), min_size=1, max_size=120))
def test_cascade_survives_hostile_streams(ops):
    _feed(CascadedEKF(EstimatorConfig()), ops)


@settings(max_examples=30, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.lists(st.one_of(imu, imu, imu, press, gps), min_size=1, max_size=120))
def test_two_stage_and_vgo_survive_hostile_streams(ops):
    _feed(CascadedEKF(EstimatorConfig(mode="two_stage")), ops)
    _feed(VGO(EstimatorConfig()), ops)


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.lists(st.one_of(imu, imu, imu, press, gps), min_size=1, max_size=120))
def test_full_state_filter_survives_hostile_streams(ops):
    _feed(InsEstimator(EstimatorConfig()), ops)


def test_regression_gap_then_absurd_accel_realign():
    """Found by the fuzz test: a 7 s gap re-aligned from a 94 g sample to
    θ = 89.9°, beyond the θ limit, and the next predict stepped φ by ~30 rad
    (one ±2π wrap left it outside (−π, π])."""
    ops = [("imu", 7.0, (0.0, 0.0, 0.0, 924.0, 1.0, 0.0, None, 0)),
           ("imu", 0.03125, (0.0, 1.0, 0.0, 0.0, 0.0, 0.0, None, 0))]
    _feed(CascadedEKF(EstimatorConfig(mode="two_stage")), ops)
    _feed(CascadedEKF(EstimatorConfig()), ops)
