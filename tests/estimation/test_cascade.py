"""The whole cascade (and VGO) on a synthetic flight: straight, coordinated
turn with wind, straight; two-stage mode; no airspeed sensor; bad inputs."""

import math

import numpy as np
import pytest

from mavekf.constants import wrap_pi
from mavekf.estimation.cascade import CascadedEKF
from mavekf.estimation.events import Severity
from mavekf.estimation.settings import EstimatorConfig
from mavekf.estimation.vgo import VGO
from mavekf.samples import GpsFix, ImuSample, PressureSample

from .synthetic import make_flight, run

B0 = (0.20, 0.01, 0.43)
DECL = math.degrees(math.atan2(B0[1], B0[0]))


def _cfg(**kw):
    c = EstimatorConfig(**kw)
    c.magnetics.declination_deg = DECL  # the synthetic field is not the WMM's
    c.magnetics.inclination_deg = math.degrees(math.atan2(B0[2], math.hypot(B0[0], B0[1])))
    return c


@pytest.fixture(scope="module")
def flight():
    return make_flight()


def _errors(res, t_from):
    rows = []
    for tr, e in res:
        if tr[0] < t_from:
            continue
        rows.append((
            math.degrees(e.roll_rad - tr[1]), math.degrees(e.pitch_rad - tr[2]),
            math.degrees(wrap_pi(e.yaw_rad - tr[3])), e.wind_north_mps - tr[7], e.wind_east_mps - tr[8],
            e.airspeed_mps - tr[9], e.alt_m - tr[6],
        ))
    return np.array(rows)


def test_estimate_is_none_before_alignment():
    ekf = CascadedEKF(_cfg())
    assert ekf.estimate is None and not ekf.initialised
    ekf.update_imu(ImuSample(1.0, 0, 0, 0, 0, 0, -9.81))
    assert ekf.estimate is None


def test_cascade_converges_on_turn_with_wind(flight):
    ekf = CascadedEKF(_cfg())
    yaws = []
    res = run(ekf, flight, on_step=lambda est, tr: yaws.append(est.hdg.psi) if est.hdg.initialised else None)
    err = _errors(res, 40.0)
    assert np.max(np.abs(err[:, 0])) < 1.0 and np.max(np.abs(err[:, 1])) < 1.0  # roll, pitch, deg
    assert np.max(np.abs(err[:, 2])) < 2.0  # yaw, deg, through the whole turn
    last = err[-50:]
    assert np.max(np.abs(last[:, 3])) < 0.5 and np.max(np.abs(last[:, 4])) < 0.5  # wind, m/s
    assert np.max(np.abs(last[:, 5])) < 0.5  # airspeed
    assert np.max(np.abs(last[:, 6])) < 3.0  # altitude: the 10 m baro bias was learnt from GPS
    e = res[-1][1]
    assert e.health.attitude_ok and e.health.heading_ok and e.health.navigation_ok and e.health.mag_used
    assert e.health.airspeed_measured
    assert all(math.isfinite(v) for v in e[:-1])  # every field filled
    # yaw wrapped through ±180° many times (the turn is 23 rad) without a jump
    y = np.array(yaws)
    assert np.max(np.abs(np.diff(np.unwrap(y)))) < 0.05
    assert np.sum(np.abs(np.diff(y)) > math.pi) >= 2
    # position relative to the origin fix
    tr0 = res[0][0]
    for tr, e in res[-20:]:
        assert math.hypot(e.north_m - (tr[4] - tr0[4]), e.east_m - (tr[5] - tr0[5])) < 5.0  # GPS noise 1 m + origin fix noise
    # standard deviations are plausible: errors within 4σ
    assert abs(math.degrees(e.roll_rad - res[-1][0][1])) < 4 * math.degrees(e.roll_sd) + 0.3


def test_two_stage_mode_estimates_heading_once_moving(flight):
    ekf = CascadedEKF(_cfg(mode="two_stage"))
    res = run(ekf, flight)
    err = _errors(res, 150.0)  # after the turn made the wind observable
    assert np.max(np.abs(err[:, 2])) < 5.0
    assert np.max(np.abs(err[-20:, 3:5])) < 1.0
    e = res[-1][1]
    assert e.health.heading_ok and not e.health.mag_used


def test_no_airspeed_sensor_airspeed_from_the_wind_triangle():
    fl = make_flight(with_airspeed=False, seed=2)
    ekf = CascadedEKF(_cfg())
    res = run(ekf, fl)
    e = res[-1][1]
    assert not e.health.airspeed_measured
    err = _errors(res, 160.0)
    assert np.max(np.abs(err[:, 5])) < 1.5  # airspeed
    assert np.max(np.abs(err[:, 3:5])) < 1.5  # wind
    assert np.max(np.abs(err[:, 2])) < 2.0


def test_vgo_runs_through_the_same_flight(flight):
    vgo = VGO(_cfg())
    res = run(vgo, flight)
    err = _errors(res, 40.0)
    assert np.max(np.abs(err[:, 0])) < 3.0 and np.max(np.abs(err[:, 1])) < 3.0
    assert np.max(np.abs(err[:, 2])) < 5.0
    assert np.all(np.isfinite(err[:, 3:5]))
    assert vgo.estimate.health.mag_used


def _finite(e):
    return all(math.isfinite(v) for v in (e.roll_rad, e.pitch_rad, e.yaw_rad, e.north_m, e.east_m,
                                            e.wind_north_mps, e.wind_east_mps, e.alt_m, e.airspeed_mps))


@pytest.mark.parametrize("cls", [CascadedEKF, VGO])
def test_extreme_and_invalid_inputs_leave_the_filter_running(flight, cls):
    ekf = cls(_cfg())
    events = flight.events()
    nan, inf = math.nan, math.inf
    t_fault = 80.0
    done = False
    gap = 600.0
    for kind, s in events:
        if kind == "imu" and s.time_s >= t_fault and not done:
            done = True
            bad = [
                s._replace(p_rps=nan), s._replace(ax_mps2=inf), s._replace(az_mps2=-1e6),
                s._replace(ax_mps2=16 * 9.80665, ay_mps2=-16 * 9.80665), s._replace(time_s=inf),
                s._replace(mag_gauss=(nan, 0.1, 0.2)), s._replace(mag_gauss=(1e3, 0, 0)),
                s._replace(r_rps=1e3),
            ]
            for i, b in enumerate(bad):
                if b.time_s == s.time_s:
                    b = b._replace(time_s=s.time_s + 1e-4 * (i + 1))
                ekf.update_imu(b)
            ekf.update_imu(s)
            ekf.update_imu(s)  # dt = 0
            ekf.update_imu(s._replace(time_s=s.time_s - 0.05))  # dt < 0
            ekf.update_pressure(PressureSample(s.time_s, nan, 100.0))
            ekf.update_pressure(PressureSample(s.time_s, 5e6, inf))
            ekf.update_gps(GpsFix(s.time_s, 3, nan, 8.0, 500.0, 15.0, 1.0))
            ekf.update_gps(GpsFix(s.time_s, 3, 47.0, 8.0, 500.0, 1e4, 1.0))
            ekf.update_gps(GpsFix(s.time_s, 0, 47.0, 8.0, 500.0, 15.0, 1.0))
            est = ekf.estimate
            assert _finite(est)
            rej = est.health.rejected
            for key in ("imu_nonfinite", "accel_nonfinite", "accel_saturated", "imu_dt", "gyro_range",
                        "mag_invalid", "pressure_invalid", "gps_invalid", "gps_nofix"):
                assert rej.get(key, 0) >= 1, (key, rej)
            continue
        if done and s.time_s > 120.0:
            s = s._replace(time_s=s.time_s + gap)  # a 10-minute gap of every stream
        if kind == "imu":
            ekf.update_imu(s)
        elif kind == "pressure":
            ekf.update_pressure(s)
        else:
            ekf.update_gps(s)
        e = ekf.estimate
        if e is not None:
            assert math.isfinite(e.roll_rad) and math.isfinite(e.pitch_rad)
    e = ekf.estimate
    assert _finite(e)
    assert e.time_s > 180.0 + gap  # still running after the gap
    assert e.health.rejected.get("imu_gap", 0) >= 1
    tr = flight.truth[-1]
    assert abs(math.degrees(e.roll_rad - tr[1])) < 2.0 and abs(math.degrees(wrap_pi(e.yaw_rad - tr[3]))) < 5.0
    # a boot change resets, and the filter re-aligns and runs on
    ekf.pop_events()
    s = flight.imu[-1]
    for k in range(20):
        ekf.update_imu(s._replace(time_s=1.0 + 0.01 * k, boot=1))
    assert any(ev.kind == "estimator_reset" and "reboot" in ev.text for ev in ekf.pop_events())
    assert ekf.initialised and _finite_attitude(ekf.estimate)
    assert ekf.estimate.health.resets.get("all", 0) == 1


def _finite_attitude(e):
    return math.isfinite(e.roll_rad) and math.isfinite(e.pitch_rad)


def test_divergence_resets_the_stage_and_reports_it(flight):
    ekf = CascadedEKF(_cfg())
    for kind, s in flight.events()[:3000]:
        getattr(ekf, "update_" + kind)(s)
    ekf.pop_events()
    ekf.att.p11 = 10.0  # as if the covariance had blown up
    ekf.update_imu(flight.imu[3000])
    assert ekf.estimate.health.resets.get("attitude") == 1
    assert any(e.kind == "stage_reset" and e.stage == "attitude" and e.severity == Severity.WARNING
               for e in ekf.pop_events())
    assert ekf.att.p11 < 0.1


def test_reset_all_forgets_state_but_keeps_counts(flight):
    ekf = CascadedEKF(_cfg())
    for kind, s in flight.events()[:3000]:
        getattr(ekf, "update_" + kind)(s)
    ekf.update_imu(flight.imu[0]._replace(p_rps=math.nan))
    ekf.reset_all("test")
    assert not ekf.initialised and ekf.estimate is None
    assert ekf.rejected.get("imu_nonfinite") == 1 and ekf.resets["all"] == 1
    assert "estimator reset: test" in [e.text for e in ekf.pop_events()]


def _estimates_after_fixes(ekf, events, truth) -> list:
    """(truth at the last IMU sample, estimate) after each non-IMU sample of
    ``events`` (the order they arrive in, lagged fixes included)."""
    ti, res = 0, []
    for kind, smp in events:
        getattr(ekf, "update_" + kind)(smp)
        if kind == "imu":
            ti += 1
        elif ekf.estimate is not None:
            res.append((truth[ti - 1], ekf.estimate))
    return res


def test_gps_latency_is_compensated():
    """Fixes that are 0.2 s old when they arrive: with compensation the
    course error in the turn is much smaller than without."""
    lag = 0.2
    errs = {}
    for comp in (False, True):
        fl = make_flight(seed=4, duration_s=135.0)
        # each fix is delivered 0.2 s after the time it describes
        keyed = [(s.time_s + (lag if k == "gps" else 0.0), i, k, s) for i, (k, s) in enumerate(fl.events())]
        events = [(k, s) for _, _, k, s in sorted(keyed)]
        c = _cfg()
        c.navigation.compensate_gps_lag = comp
        ekf = CascadedEKF(c)
        res = _estimates_after_fixes(ekf, events, fl.truth)
        crs = [abs(wrap_pi(e.course_rad - math.atan2(tr[9] * math.sin(tr[3]) + tr[8], tr[9] * math.cos(tr[3]) + tr[7])))
               for tr, e in res if 70 < tr[0] < 140]
        tr0 = next(tr for tr in fl.truth if tr[0] >= fl.gps[0].time_s - 1e-9)  # the origin fix's truth
        pos = [math.hypot(e.north_m - (tr[4] - tr0[4]), e.east_m - (tr[5] - tr0[5])) for tr, e in res if 70 < tr[0] < 140]
        errs[comp] = (np.degrees(np.mean(crs)), np.mean(pos))
    # in the turn a 0.2 s lag is ~3 m and ~3° of course; compensation removes most of it
    assert errs[True][0] < 0.5 * errs[False][0], errs
    assert errs[True][1] < errs[False][1], errs


def test_the_fix_own_receiver_lag_is_compensated():
    """Fixes stamped 0.2 s after the instant they describe (a receiver's lag, which the
    time stamp does not show): declared on the fix (GpsFix.delay_s) stage 3 carries
    position and course over it; declared 0 it cannot, and lags by ~Vg · 0.2 s."""
    lag = 0.2
    errs = {}
    for declared in (0.0, lag):
        fl = make_flight(seed=4, duration_s=135.0)
        keyed = [(s.time_s + (lag if k == "gps" else 0.0), i, k,
                  s._replace(time_s=s.time_s + lag, delay_s=declared) if k == "gps" else s)
                 for i, (k, s) in enumerate(fl.events())]
        events = [(k, s) for _, _, k, s in sorted(keyed, key=lambda x: x[:2])]
        ekf = CascadedEKF(_cfg())
        res = _estimates_after_fixes(ekf, events, fl.truth)
        tr0 = next(tr for tr in fl.truth if tr[0] >= fl.gps[0].time_s - 1e-9)
        pos = [math.hypot(e.north_m - (tr[4] - tr0[4]), e.east_m - (tr[5] - tr0[5])) for tr, e in res if 70 < tr[0] < 140]
        errs[declared] = np.mean(pos)
    assert errs[lag] < 0.7 * errs[0.0], errs


def test_gated_measurements_are_counted_in_health(flight):
    ekf = CascadedEKF(_cfg())
    for kind, s in flight.events()[:3000]:
        getattr(ekf, "update_" + kind)(s)
    t0 = ekf._t_imu
    # an accelerometer lie of 5 g on y over one fusion window (accel_fusion_period_s)
    # and a magnetometer pointing backwards
    for s in [x for x in flight.imu if t0 < x.time_s <= t0 + ekf.cfg.attitude.accel_fusion_period_s + 1e-9]:
        ekf.update_imu(s._replace(ay_mps2=s.ay_mps2 + 5 * 9.81, mag_gauss=(-0.2, 0.0, 0.43)))
    rej = ekf.estimate.health.rejected
    assert rej.get("accel_gated", 0) >= 1
    ekf.reset_all("test")
    assert ekf.rejected.get("accel_gated", 0) >= 1  # counts survive a reset


def test_in_flight_alignment_in_a_turn_removes_the_centripetal_term():
    fl = make_flight(turn=(0.0, 100.0), noise=False)  # starts in a 25° banked turn
    ekf = CascadedEKF(_cfg())
    for kind, s in fl.events()[:60]:  # pressure first gives the airspeed
        getattr(ekf, "update_" + kind)(s)
        if ekf.initialised:
            break
    tr = fl.truth[0]
    assert ekf.initialised
    # ramping into the bank over the first 5 s: compare with the truth at alignment
    t_al = ekf._t_imu
    tr = next(x for x in fl.truth if x[0] >= t_al - 1e-9)
    assert abs(math.degrees(ekf.att.phi - tr[1])) < 1.0


def test_temperature_compensation_in_the_cascade_removes_a_drifting_gyro_bias():
    """A gyro x bias of 3e-4 rad/s/°C over a 10→50 °C ramp (±0.34 °/s):
    with the coefficients in the config the roll error stays small."""
    fl = make_flight(seed=6, duration_s=150.0)
    n = len(fl.imu)
    slope = 3e-4
    imu = []
    for k, s in enumerate(fl.imu):
        T = 10.0 + 40.0 * k / n
        imu.append(s._replace(p_rps=s.p_rps + slope * (T - 25.0), temperature_c=T))
    fl.imu = imu
    worst = {}
    for comp in (False, True):
        c = _cfg()
        if comp:
            c.temperature.reference_c = 25.0
            c.temperature.gyro_rps = ((0.0, slope), (0.0,), (0.0,))
        res = run(CascadedEKF(c), fl)
        err = _errors(res, 40.0)
        worst[comp] = float(np.max(np.abs(err[:, 0])))
    assert worst[True] < 1.0 and worst[True] < 0.6 * worst[False], worst


def test_heading_recovers_after_an_imu_gap_in_a_turn():
    """1.5 s without IMU in a 0.29 rad/s turn (25° of heading change, less
    than the magnetometer timeout): the gap is not integrated, so the
    covariances must grow with it; otherwise the magnetometer samples after
    the gap are gated until the divergence test re-opens the stage."""
    fl = make_flight(seed=7, duration_s=120.0)
    fl.imu = [s for s in fl.imu if not 75.0 < s.time_s < 76.5]
    ekf = CascadedEKF(_cfg())
    res = run(ekf, fl)
    err = _errors(res, 77.0)
    assert np.max(np.abs(err[:, 2])) < 3.0, np.max(np.abs(err[:, 2]))
    assert np.max(np.abs(err[:, 0])) < 3.0
    assert ekf.estimate.health.rejected.get("imu_gap") == 1


def test_persistent_magnetometer_rejection_reopens_the_heading(flight):
    ekf = CascadedEKF(_cfg())
    evs = flight.events()
    k = 0
    for k, (kind, s) in enumerate(evs):  # noqa: B007 (k is where the second loop starts)
        getattr(ekf, "update_" + kind)(s)
        if s.time_s > 30.0:
            break
    ekf.pop_events()
    ekf.hdg.psi = wrap_pi(ekf.hdg.psi + 1.5)  # a heading 86° wrong and confident
    t_bad = ekf._t_imu
    for kind, s in evs[k + 1:]:
        getattr(ekf, "update_" + kind)(s)
        if s.time_s > t_bad + 35.0:  # re-opened after divergence_time_s = 30 s
            break
    assert any(e.kind == "stage_reset" and e.stage == "heading" for e in ekf.pop_events())
    tr = next(x for x in flight.truth if x[0] >= ekf._t_imu - 1e-9)
    assert abs(math.degrees(wrap_pi(ekf.hdg.psi - tr[3]))) < 3.0


@pytest.mark.parametrize("offset_m", [10.0, 180.0])
def test_altitude_stage_learns_the_baro_offset_from_gps(offset_m):
    """Pressure altitude differs from MSL by weather (±30 hPa ≈ ±250 m): the
    first GPS altitude measures the offset; afterwards the altitude is GPS-
    accurate with baro smoothness. The paper's baro-only altitude keeps the
    full offset (our altitude stage disabled reproduces that)."""
    fl = make_flight(seed=8, duration_s=100.0, baro_bias_m=offset_m)
    ekf = CascadedEKF(_cfg())
    res = run(ekf, fl)
    err = _errors(res, 40.0)
    assert np.max(np.abs(err[:, 6])) < 3.0, np.max(np.abs(err[:, 6]))
    assert ekf.estimate.health.rejected.get("altitude_gated", 0) == 0
    c = _cfg()
    c.altitude.enabled = False
    err_off = _errors(run(CascadedEKF(c), fl), 40.0)
    assert abs(np.mean(err_off[:, 6]) - offset_m) < 3.0


def test_magnetic_disturbance_is_rejected_as_a_whole(flight):
    """The field rotated by 30° for 20 s (a local disturbance): the joint
    3-axis gate rejects it, the gyro holds heading, and afterwards the true
    field is accepted again."""
    from .synthetic import dcm

    rot = np.array([[math.cos(0.52), -math.sin(0.52), 0], [math.sin(0.52), math.cos(0.52), 0], [0, 0, 1]])
    b0 = np.array(B0)
    by_time = {round(tr[0], 4): tr for tr in flight.truth}
    imu = []
    for smp in flight.imu:
        if smp.mag_gauss is not None and 50.0 < smp.time_s < 70.0:
            tr = by_time[round(smp.time_s, 4)]
            smp = smp._replace(mag_gauss=tuple(dcm(tr[1], tr[2], tr[3]) @ rot @ b0))
        imu.append(smp)
    import copy

    fl = copy.copy(flight)
    fl.imu = imu
    ekf = CascadedEKF(_cfg())
    res = run(ekf, fl)
    assert np.max(np.abs(_errors(res, 50.0)[:, 2][: 100])) < 3.0  # held during the disturbance
    err = _errors(res, 75.0)
    assert np.max(np.abs(err[:, 2])) < 2.0  # and back on the true field afterwards
    assert ekf.estimate.health.rejected.get("mag_gated", 0) > 100


def test_joint_magnetometer_gate_equals_the_explicit_nis():
    from mavekf.estimation import heading_stage as s2
    from mavekf.estimation.settings import HeadingConfig

    rng = np.random.default_rng(12)
    b0 = np.array([0.2, 0.03, 0.42])
    for _ in range(30):
        st = s2.HeadingStage(HeadingConfig(normalise_field=False, vector_gate_chi2=1e12))
        psi, phi, theta = rng.uniform(-3, 3), rng.uniform(-1, 1), rng.uniform(-0.5, 0.5)
        st.initialise(psi, 0.1)
        Patt = np.array([[0.003, 0.0005], [0.0005, 0.002]])
        z = s2.h([psi + 0.2], [phi, theta, 0, 0], b0) + rng.normal(0, 0.02, 3)
        x, u = np.array([psi]), np.array([phi, theta, 0, 0])
        C = s2.C(x, u, b0)
        J = s2.input_jacobian(x, u, b0)
        D = np.diag(st.r0 + np.einsum("ij,jk,ik->i", J, Patt, J))
        S = 0.01 * C @ C.T + D
        y = z - s2.h(x, u, b0)
        st.correct_mag(z, b0, phi, theta, Patt[0, 0], Patt[0, 1], Patt[1, 1])
        assert st.nis_vector == pytest.approx(float(y @ np.linalg.solve(S, y)), rel=1e-9)


def _fly_with(fl, t_from, **attitude):
    """The cascade with these ``[estimator.attitude]`` settings through ``fl``: (ekf, errors from ``t_from``)."""
    c = _cfg()
    for k, v in attitude.items():
        setattr(c.attitude, k, v)
    ekf = CascadedEKF(c)
    return ekf, _errors(run(ekf, fl), t_from)


def test_gyro_bias_integral_removes_a_constant_gyro_bias():
    """A residual gyro bias of ~1 °/s per axis: with the bias integral the
    attitude and heading errors shrink to the unbiased level; with it
    disabled (the paper's filter) roll/pitch sit at bias × crossover."""
    fl = make_flight(seed=9, duration_s=300.0)
    bias = (0.02, -0.015, 0.012)
    fl.imu = [s._replace(p_rps=s.p_rps + bias[0], q_rps=s.q_rps + bias[1], r_rps=s.r_rps + bias[2]) for s in fl.imu]
    out = {}
    for tb in (0.0, 20.0):
        ekf, err = _fly_with(fl, 250.0, gyro_bias_time_constant_s=tb)
        out[tb] = (np.max(np.abs(err[:, 0])), np.max(np.abs(err[:, 1])), np.max(np.abs(err[:, 2])), ekf.gyro_bias)
    assert out[20.0][0] < 1.0 and out[20.0][1] < 1.0 and out[20.0][2] < 3.0, out  # yaw: mag tilt coupling
    assert out[0.0][0] > 5.0 * out[20.0][0] and out[0.0][2] > 5.0 * out[20.0][2], out
    assert np.allclose(out[20.0][3], bias, atol=0.004), out


def _temperature_ramp_flight(slope_dps_per_c, duration_s=300.0):
    """make_flight(seed 9) with the IMU die warming 20 -> 50 °C over 200 s and the
    gyro bias following it by ``slope_dps_per_c`` (°/s per °C) per axis."""
    fl = make_flight(seed=9, duration_s=duration_s)
    k = np.radians(slope_dps_per_c)

    def temp(t):
        return 20.0 + 30.0 * min(t / 200.0, 1.0)

    fl.imu = [s._replace(p_rps=s.p_rps + k[0] * (temp(s.time_s) - 20.0), q_rps=s.q_rps + k[1] * (temp(s.time_s) - 20.0),
                         r_rps=s.r_rps + k[2] * (temp(s.time_s) - 20.0), temperature_c=round(temp(s.time_s), 2))
              for s in fl.imu]
    return fl


def test_a_bias_that_follows_the_temperature_is_learnt_as_a_slope():
    """No temperature coefficients configured, a die warming by 30 °C in 200 s and a
    gyro drifting 0.02-0.03 °/s per °C (0.27 °/s a minute at most): the integral alone
    trails the ramp (roll / yaw RMS after 100 s 2.25 / 7.0°); with the slope learnt
    from its corrections 1.24 / 3.5°, the slopes 60 % of the truth by the end."""
    slope = (0.03, -0.02, 0.025)
    fl = _temperature_ramp_flight(slope)
    out = {}
    for span in (0.0, 5.0):
        ekf, err = _fly_with(fl, 100.0, gyro_bias_tempco_span_c=span)
        out[span] = (np.sqrt(np.mean(err[:, 0] ** 2)), np.sqrt(np.mean(err[:, 2] ** 2)),
                     np.degrees(ekf.gyro_bias_temperature_slope))
    assert out[5.0][0] < 1.45 and out[5.0][1] < 4.1, out
    assert out[0.0][0] > 1.5 * out[5.0][0] and out[0.0][1] > 1.5 * out[5.0][1], out
    assert np.all(out[0.0][2] == 0.0), out
    ratio = out[5.0][2] / np.array(slope)
    assert np.all((ratio > 0.4) & (ratio < 1.0)), out


def test_a_constant_temperature_teaches_no_slope():
    """The slope learns only from a temperature that moved: at a constant die
    temperature (a heated IMU) the estimates are those of the integral alone."""
    fl = make_flight(seed=9, duration_s=120.0)
    fl.imu = [s._replace(p_rps=s.p_rps + 0.01, temperature_c=45.0) for s in fl.imu]
    res = {}
    for span in (0.0, 5.0):
        c = _cfg()
        c.attitude.gyro_bias_tempco_span_c = span
        ekf = CascadedEKF(c)
        res[span] = [(e.roll_rad, e.pitch_rad, e.yaw_rad) for _, e in run(ekf, fl)]
        assert ekf.gyro_bias_temperature_slope == (0.0, 0.0, 0.0)
    assert res[0.0] == res[5.0]


def test_a_learnt_slope_moves_the_bias_with_the_temperature():
    """Where the integral does not learn, a temperature change still moves the bias
    by the learnt slope × the (low-passed) change, and the slope stays."""
    from mavekf.estimation.frontend import GyroBias
    from mavekf.estimation.gyro_bias import GyroBiasLearner

    c = EstimatorConfig().attitude
    gb = GyroBiasLearner(c, GyroBias())
    gb.temperature(0.0, 30.0)
    gb.cp, gb.cq, gb.cr = 1e-3, -1.5e-3, 0.0  # within the clamp (0.0017)
    for k in range(1, 1001):  # +10 °C, held for 200 s: the low-pass has settled
        gb.temperature(0.2 * k, 40.0)
    assert gb.bias.p == pytest.approx(1e-2, rel=1e-6) and gb.bias.q == pytest.approx(-1.5e-2, rel=1e-6)
    assert gb.bias.r == 0.0 and (gb.cp, gb.cq) == (1e-3, -1.5e-3)


def test_bias_gain_grows_while_learning_is_paused():
    """The integral's gain is a scalar Kalman filter's: 1/τ when it learns at every
    step, (1 + T/τ)/τ after a pause of T (the bias random-walked meanwhile), capped."""
    from mavekf.estimation.frontend import GyroBias
    from mavekf.estimation.gyro_bias import GyroBiasLearner

    c = EstimatorConfig().attitude
    tau, dt = c.gyro_bias_time_constant_s, 0.01
    gb = GyroBiasLearner(c, GyroBias())
    gb.hold(0.0)
    t = gb.from_t
    for _ in range(20000):  # 200 s of learning at 100 Hz
        t += dt
        gb.step(t, dt)
    assert gb.p == pytest.approx(1.0, abs=0.01)
    gb.step(t + 30.0, dt)  # a 30 s turn without learning
    assert gb.p == pytest.approx(1.0 + 30.0 / tau, rel=0.02)
    for k in range(1, int(2 * tau / dt)):  # back towards 1/τ within ~2τ
        gb.step(t + 30.0 + k * dt, dt)
    assert 1.0 < gb.p < 1.1
    gb.step(t + 1000.0, dt)
    assert gb.p == c.gyro_bias_relearn_max_gain


def test_bias_drift_during_a_long_turn_is_relearnt_faster_after_it():
    """A gyro that drifts by 0.34 °/s during a 2-minute 35° turn, where the bias
    integral does not learn (|ω| 0.43 rad/s): the bias's variance grows meanwhile, and
    with it stages 1 and 2's process noise (the residual bias is most of it) and,
    after the turn, the integral's gain. In the turn the heading follows the
    magnetometer closer and says it is less sure; after it the grown gain takes the
    roll and pitch errors out faster than the fixed gain 1/τ."""
    fl = make_flight(seed=9, duration_s=330.0, bank_deg=35.0, turn=(100.0, 220.0))

    def drift(t):
        return min(1.0, max(0.0, t - 110.0) / 100.0) * 0.006

    fl.imu = [s._replace(p_rps=s.p_rps + drift(s.time_s), q_rps=s.q_rps + drift(s.time_s),
                         r_rps=s.r_rps + drift(s.time_s)) for s in fl.imu]
    after, turn = {}, {}
    for gain in (1.0, 4.0):
        c = _cfg()
        c.attitude.gyro_bias_relearn_max_gain = gain
        res = run(CascadedEKF(c), fl)
        after[gain] = np.sqrt(np.mean(_errors(res, 230.0)[:, :3] ** 2, axis=0))
        yaw = [(abs(math.degrees(wrap_pi(e.yaw_rad - tr[3]))), math.degrees(e.yaw_sd)) for tr, e in res
               if 180.0 < tr[0] < 218.0]
        turn[gain] = np.mean(yaw, axis=0)
    assert after[4.0][0] < 0.7 * after[1.0][0] and after[4.0][1] < 0.8 * after[1.0][1], after
    assert after[4.0][2] < after[1.0][2], after
    assert turn[4.0][0] < 0.8 * turn[1.0][0] and turn[4.0][1] > 1.2 * turn[1.0][1], turn


def test_a_state_beyond_the_accelerometer_reach_is_realigned_without_waiting_for_the_gate():
    """Level flight, stage 1's pitch thrown to its 85° limit (where a tumble can leave it):
    the accelerometer's innovations (≤ 10 m/s² per axis) pass the gate, whose noise allows
    a model error, and at the pitch limit the update barely moves the state (36 s to come
    back with the check off). Beyond the linearised update's reach (20°) of a tilt sensor
    (|f| ≈ g, low rates) for ``beyond_reach_time_s``, it is re-aligned (counted)."""
    fl = make_flight(seed=3, duration_s=90.0, turn=(200.0, 210.0))
    back, resets = {}, {}
    for reach_s in (0.0, 1.0):
        c = _cfg()
        c.attitude.beyond_reach_time_s = reach_s
        ekf = CascadedEKF(c)
        thrown = False
        for kind, s in fl.events():
            getattr(ekf, "update_" + kind)(s)
            if kind == "imu":
                if not thrown and s.time_s >= 50.0:
                    ekf.att.theta = math.radians(85.0)
                    thrown = True
                if thrown and reach_s not in back and abs(ekf.att.theta) < math.radians(5.0):
                    back[reach_s] = s.time_s - 50.0
        resets[reach_s] = ekf.resets.get("attitude", 0)
    assert back[1.0] < 1.5 and resets[1.0] == 1, (back, resets)
    assert back.get(0.0, math.inf) > 10.0 and resets[0.0] == 0, (back, resets)


def test_altitude_published_at_the_estimate_time_after_an_input_gap():
    """A busy link drops seconds of data; the IMU resumes before the next
    pressure sample. The estimate (time = the IMU's) must carry the altitude
    at that time, not the last pressure sample's: climbing at 2.5 m/s, the
    stale value was 25 m low after a 10 s gap (the e2e test's 'flake' on a
    loaded machine at 10x speed-up)."""
    fl = make_flight(seed=8, duration_s=80.0)
    climb, t_climb = 2.5, 20.0
    gap_imu, gap_air = (50.0, 60.0), (50.0, 60.3)  # pressure and GPS resume 0.3 s after the IMU

    def h(t):
        return 500.0 + climb * max(0.0, t - t_climb)

    def pa(alt):
        return 101325.0 * (1 - 0.0065 * alt / 288.15) ** 5.25588

    ekf = CascadedEKF(_cfg())
    errs = []
    for kind, s in fl.events():
        t = s.time_s
        if gap_air[0] <= t < (gap_imu if kind == "imu" else gap_air)[1]:
            continue
        if t >= gap_air[1]:
            break
        if kind == "pressure":
            s = s._replace(static_pa=s.static_pa + pa(h(t)) - pa(500.0))
        elif kind == "gps":
            s = s._replace(alt_m=s.alt_m + h(t) - 500.0)
        getattr(ekf, "update_" + kind)(s)
        e = ekf.estimate
        if kind == "imu" and e is not None and e.time_s > 40.0:
            errs.append((e.time_s, abs(e.alt_m - h(e.time_s))))
    after = [x for t, x in errs if t >= gap_imu[1]]
    assert len(after) > 20
    assert max(after) < 1.0, max(after)
    assert max(x for _, x in errs) < 1.0


def test_bias_correction_is_mapped_with_the_geometry_that_made_the_error():
    """The learner alone: 20 s in a 65° bank with no correction (the error builds with
    the bank's mapping), then 1 s level: a heading correction then goes mostly to body q
    (sin 65° of it), a pitch correction mostly to body r; with the traces decayed by
    corrections since (the bank's share corrected away) the instant's level mapping
    returns; off, it is the instant's from the start (all to r, all to q)."""
    from mavekf.estimation.frontend import GyroBias
    from mavekf.estimation.gyro_bias import GyroBiasLearner

    def learner(attribute):
        c = EstimatorConfig().attitude
        c.gyro_bias_attribution = attribute
        gb = GyroBiasLearner(c, GyroBias())
        gb.hold(0.0)
        gb.heading_from_t = 0.0
        dt, bank = 0.01, math.radians(65.0)
        for _ in range(2000):
            gb.accumulate(dt, math.sin(bank), math.cos(bank), 0.0, 1.0)
        for _ in range(100):
            gb.accumulate(dt, 0.0, 1.0, 0.0, 1.0)
        return gb

    t = 1e3  # past the hold
    for attribute in (True, False):
        gb = learner(attribute)
        gb.from_heading(t, 1e-3, 0.0, 0.0, 0.0, 0.0, 0.0)
        b = gb.bias
        if attribute:
            bank = math.radians(65.0)
            assert b.q / b.r == pytest.approx(20.0 * math.sin(bank) / (20.0 * math.cos(bank) + 1.0), rel=0.02)
            assert b.q < 0.0 and b.r < 0.0
        else:
            assert b.q == 0.0 and b.r < 0.0
        gb = learner(attribute)
        gb.from_attitude(0.0, 1e-3, 0.0, 1.0)
        b = gb.bias
        if attribute:
            assert b.r > 0.0 and b.r > 1.5 * abs(b.q)
        else:
            assert b.r == 0.0 and b.q < 0.0
    gb = learner(True)
    for _ in range(20):  # corrections since: the bank's error is corrected away
        gb.decay_heading(1.0, 0.5)
        gb.decay_attitude(1.0, 0.5)
    for _ in range(100):
        gb.accumulate(0.01, 0.0, 1.0, 0.0, 1.0)
    gb.from_heading(t, 1e-3, 0.0, 0.0, 0.0, 0.0, 0.0)
    assert abs(gb.bias.q) < 1e-3 * abs(gb.bias.r)


def test_a_bias_that_drifts_in_s_turns_is_learnt_on_the_axes_that_made_the_errors():
    """S-turns (±50° banks, 12 s each, rolled through level in 3 s) for 150 s while the
    gyro drifts by 0.25 °/s on every axis (a temperature drift; ArduPilot SITL's drifts
    alike): the integral learns only in the low-rate moments between banks, and there
    the errors it is shown were made in the banks (a body-r bias pitches the nose in a
    bank, r sφ). Mapped with the geometry that made them, the r bias after the turns is
    nearer the truth and the heading after them better. (With a bias on body q alone
    the same mapping sends part of the banks' pitch corrections to r: the heading's
    slower gain does not cancel it; docs/estimator.md §3.)"""
    from .synthetic import _smooth, make_manoeuvre_flight

    bank = math.radians(50.0)

    def profile(t):
        mu = 0.0
        if 30.0 < t < 180.0:
            k, u = int((t - 30.0) // 15.0), (t - 30.0) % 15.0
            mu = (1.0 if k % 2 == 0 else -1.0) * bank * (_smooth(u, 0.0, 1.5) - _smooth(u, 13.5, 15.0))
        return 25.0, 0.0, mu, math.radians(3.0) / math.cos(mu)

    b = math.radians(0.25)
    fl = make_manoeuvre_flight(profile, duration_s=260.0, seed=5)
    fl.imu = [s._replace(**{a: getattr(s, a) + min(1.0, max(0.0, s.time_s - 60.0) / 120.0) * b
                            for a in ("p_rps", "q_rps", "r_rps")}) for s in fl.imu]
    out = {}
    for attribute in (False, True):
        c = _cfg()
        c.attitude.gyro_bias_attribution = attribute
        seen: dict = {}

        def on_step(est, tr, seen=seen):
            if tr[0] <= 210.0:
                seen["bias"] = est.gyro_bias

        res = run(CascadedEKF(c), fl, on_step)
        yaw = [math.degrees(wrap_pi(e.yaw_rad - tr[3])) for tr, e in res if 190.0 <= tr[0] <= 250.0]
        out[attribute] = (seen["bias"][2] - b, math.sqrt(np.mean(np.square(yaw))))
    assert abs(out[True][0]) < 0.9 * abs(out[False][0]), out
    assert out[True][1] < 0.9 * out[False][1], out


@pytest.mark.parametrize("imu_hz, every", [(50.0, 1), (66.7, 1), (100.0, 2), (200.0, 4)])
def test_the_accelerometer_is_fused_once_per_window(imu_hz, every, monkeypatch):
    """attitude.accel_fusion_period_s (20 ms): the window closes at the sample
    nearest the period, whatever the IMU rate and however its intervals jitter."""
    import mavekf.estimation.cascade as cascade_module

    fused = []

    class Counting(cascade_module.AttitudeStage):
        """Records how many samples each accelerometer fusion averaged."""

        __slots__ = ()

        def correct(self, *a):
            fused.append(a[14] if len(a) > 14 else 1)
            return super().correct(*a)

    monkeypatch.setattr(cascade_module, "AttitudeStage", Counting)
    fl = make_flight(duration_s=30.0, imu_hz=imu_hz, pressure_every=max(1, round(imu_hz / 20)),
                     gps_every=max(1, round(imu_hz / 5)))
    rng = np.random.default_rng(5)
    jitter = 0.05 / imu_hz  # intervals ±10 %
    ekf = CascadedEKF(_cfg())
    n_imu = 0
    for kind, s in fl.events():
        if kind == "imu":
            s = s._replace(time_s=s.time_s + rng.uniform(-jitter, jitter))
            n_imu += ekf.initialised
        getattr(ekf, "update_" + kind)(s)
    assert n_imu > 20 * imu_hz
    assert abs(len(fused) - n_imu / every) <= 2, (len(fused), n_imu)
    assert all(n == every for n in fused[5:-5]), sorted(set(fused))


def test_fusing_window_means_costs_no_accuracy(flight):
    """The same flight fused at every 100 Hz sample and as 20 ms means: roll,
    pitch and heading RMS within 3 % of each other (measured on seeds 1-3:
    ≤ 1.6 %, ≤ 0.002°)."""
    out = {}
    for period in (0.0, 0.02):
        cfg = _cfg()
        cfg.attitude.accel_fusion_period_s = period
        err = _errors(run(CascadedEKF(cfg), flight), 40.0)
        out[period] = np.sqrt(np.mean(err[:, :3] ** 2, axis=0))
    assert np.all(np.abs(out[0.02] / out[0.0] - 1.0) < 0.03), out
