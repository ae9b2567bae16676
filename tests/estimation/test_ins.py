"""The full-state navigation filter (mavekf/estimation/ins/): covariance
health, delayed fusion, in-flight alignment, the pitot scale state, a
rotation through the full sphere, vehicle types, the low-rate fallback and
bad input. Synthetic flights come from tests/estimation/synthetic.py (exact
physics, not the filter's models)."""

import math

import numpy as np
import pytest

from mavekf.estimation import make_estimator
from mavekf.estimation.ins import model as m
from mavekf.estimation.ins.delay_buffer import OutputPredictor
from mavekf.estimation.ins.estimator import InsEstimator
from mavekf.estimation.settings import G0, EstimatorConfig, InsConfig
from mavekf.samples import GpsFix, ImuSample

from .synthetic import make_flight, run


def _cfg(**ins):
    c = EstimatorConfig()
    c.magnetics.declination_deg = 0.0  # synthetic field: b0 = (0.20, 0.01, 0.43)
    c.magnetics.inclination_deg = math.degrees(math.atan2(0.43, math.hypot(0.20, 0.01)))
    c.magnetics.intensity_gauss = math.sqrt(0.20 ** 2 + 0.01 ** 2 + 0.43 ** 2)
    for k, v in ins.items():
        setattr(c.ins, k, v)
    return c


def _wrap(a):
    return (a + math.pi) % (2 * math.pi) - math.pi


def _hpos(tr, e, lat0=47.0, lon0=8.0):
    """Horizontal distance, m, between the estimate's lat/lon and the truth
    (synthetic.py's flat-earth frame around lat0, lon0)."""
    rn = 6378137.0
    dn = math.radians(e.lat_deg - lat0) * rn - tr[4]
    de = math.radians(e.lon_deg - lon0) * rn * math.cos(math.radians(lat0)) - tr[5]
    return math.hypot(dn, de)


def _errors(pairs, t_from):
    rows = [(tr, e) for tr, e in pairs if tr[0] >= t_from]
    roll = np.array([_wrap(e.roll_rad - tr[1]) for tr, e in rows])
    pitch = np.array([_wrap(e.pitch_rad - tr[2]) for tr, e in rows])
    yaw = np.array([_wrap(e.yaw_rad - tr[3]) for tr, e in rows])
    wind = np.array([math.hypot(e.wind_north_mps - tr[7], e.wind_east_mps - tr[8]) for tr, e in rows])
    r = lambda x: float(np.degrees(np.sqrt(np.mean(x * x))))  # noqa: E731
    return r(roll), r(pitch), r(yaw), float(np.sqrt(np.mean(wind ** 2)))


def test_factory_builds_each_kind():
    from mavekf.estimation.cascade import CascadedEKF
    from mavekf.estimation.vgo import VGO

    assert isinstance(make_estimator("ins"), InsEstimator)
    assert isinstance(make_estimator("ekf"), CascadedEKF)
    assert isinstance(make_estimator(None, EstimatorConfig(kind="vgo")), VGO)
    with pytest.raises(ValueError):
        EstimatorConfig(kind="kalman")


@pytest.mark.slow
def test_synthetic_flight_accuracy_and_healthy_covariance():
    """A turn in wind: attitude to a fraction of a degree, wind to a few
    tenths, and P symmetric positive definite at every step."""
    fl = make_flight(duration_s=200.0)
    est = InsEstimator(_cfg(gps_delay_s=0.0))
    worst = {"asym": 0.0, "min_eig": np.inf}

    def check(e, _truth):
        f = e.f
        if f is not None and e._t_imu is not None and int(e._t_imu * 100) % 50 == 0:
            P = f.P
            worst["asym"] = max(worst["asym"], float(np.max(np.abs(P - P.T))))
            worst["min_eig"] = min(worst["min_eig"], float(np.min(np.linalg.eigvalsh(P))))

    pairs = run(est, fl, on_step=check)
    roll, pitch, yaw, wind = _errors(pairs, 60.0)
    assert roll < 0.3 and pitch < 0.3, (roll, pitch)
    assert yaw < 1.0, yaw
    assert wind < 0.5, wind
    assert worst["asym"] < 1e-9 and worst["min_eig"] > 0.0, worst
    h = pairs[-1][1].health
    assert h.attitude_ok and h.heading_ok and h.navigation_ok and h.gps_ok and h.mag_used and h.airspeed_measured
    e = pairs[-1][1]
    for v in e[:-1]:
        assert isinstance(v, float) and math.isfinite(v), e  # every field, sd's included


def _delay(fl, lag, carried=None):
    """The same flight with every GPS fix stamped ``lag`` late (the fix
    describes the vehicle ``lag`` before its time stamp); ``carried``: the
    lag the fix says it has (``GpsFix.delay_s``, as a decoder fills it)."""
    fl.gps = [g._replace(time_s=g.time_s + lag, delay_s=carried) for g in fl.gps]
    return fl


@pytest.mark.slow
def test_delayed_fusion_uses_the_fix_time_of_validity():
    """Fixes 0.15 s old: fused at their time of validity (the horizon), the
    turn costs no accuracy; fused as if current, position and attitude
    suffer. The lag a fix carries (the decoder's, from the log) wins over
    the configured default."""
    lag = 0.15
    res = {}
    for name, delay, carried in (("right", lag, None), ("ignored", 0.0, None), ("carried", 0.0, lag)):
        fl = _delay(make_flight(duration_s=200.0, va=25.0, bank_deg=35.0), lag, carried)
        est = InsEstimator(_cfg(gps_delay_s=delay))
        pairs = run(est, fl)
        assert est.gps_delay_s == (carried if carried is not None else delay)
        rows = [(tr, e) for tr, e in pairs if tr[0] > 60.0]
        hpos = [_hpos(tr, e) for tr, e in rows]
        res[name] = (float(np.sqrt(np.mean(np.square(hpos)))), _errors(pairs, 60.0))
    # 25 m/s × 0.15 s = 3.75 m behind when the lag is ignored
    assert res["right"][0] < 1.5, res
    assert res["ignored"][0] > 2.0 * res["right"][0], res
    assert res["right"][1][0] < res["ignored"][1][0], res  # roll in the turn
    assert res["carried"] == res["right"], res


def test_output_predictor_correction_equals_reintegration():
    """Correcting the output by the horizon's change is the same as
    integrating the corrected horizon state forward again (to first order)."""
    rng = np.random.default_rng(3)
    x0 = m.Nominal(q=m.quat_from_euler(0.3, 0.1, 1.0), v=(20.0, 3.0, -1.0))
    steps = [(tuple(rng.normal(0, 0.3, 3) * 0.01), tuple(rng.normal(0, 2, 3) * 0.01 + np.array([0, 0, -G0 * 0.01])), 0.01)
             for _ in range(20)]
    out = OutputPredictor(x0)
    out.reset(x0, 0.0)
    for i, (da, dv, dt) in enumerate(steps):
        out.step(da, dv, dt, x0.bg, x0.ba)
        out.snapshot((i + 1) * 0.01)
    # the horizon state at t = 0.05 (5 steps), then corrected
    xh = x0.copy()
    for da, dv, dt in steps[:5]:
        m.predict_nominal(xh, da, dv, dt)
    dx = np.zeros(m.N_STATES)
    dx[0:3] = (0.01, -0.02, 0.03)
    dx[3:6] = (0.5, -0.3, 0.2)
    dx[6:9] = (2.0, 1.0, -0.5)
    m.inject(xh, dx)
    out.correct(0.05, xh, True)
    ref = xh.copy()
    for da, dv, dt in steps[5:]:
        m.predict_nominal(ref, da, dv, dt)
    d = m.difference(out.x, ref)
    assert np.max(np.abs(d[0:3])) < 2e-4          # rad
    # the attitude correction also turns the specific force integrated since
    # the horizon (0.03 rad × g × 0.15 s ≈ 0.045 m/s): not carried over
    assert np.max(np.abs(d[3:6])) < 0.05          # m/s
    assert np.max(np.abs(d[6:9])) < 0.01          # m


def test_in_flight_alignment_in_a_turn():
    """Started in the middle of a 25° banked turn with GPS and a pitot:
    roll, pitch and heading are found within seconds."""
    fl = make_flight(duration_s=120.0, turn=(0.0, 110.0))
    start = 30.0
    fl.imu = [s for s in fl.imu if s.time_s >= start]
    fl.pressure = [s for s in fl.pressure if s.time_s >= start]
    fl.gps = [s for s in fl.gps if s.time_s >= start - 0.3]
    est = InsEstimator(_cfg(gps_delay_s=0.0))
    pairs = run(est, fl)
    roll, pitch, yaw, _ = _errors(pairs, start + 10.0)
    assert roll < 1.0 and pitch < 1.0 and yaw < 2.0, (roll, pitch, yaw)


def test_a_start_in_a_bank_before_the_first_compass_reading_keeps_the_tilt():
    """Started in a 45° banked turn, the magnetometer's first reading 0.5 s
    after the IMU and GPS: until then the specific force is turned into
    north/east on no heading, and the velocity integrated meanwhile pulled
    the roll 5° off (10° at worst) at the next fixes although the alignment
    was right. Once the heading is known that velocity is taken as unknown."""
    fl = make_flight(duration_s=60.0, turn=(0.0, 110.0), bank_deg=45.0)
    start, late = 30.0, 0.5
    fl.imu = [s if s.time_s >= start + late else s._replace(mag_gauss=None) for s in fl.imu if s.time_s >= start]
    fl.pressure = [s for s in fl.pressure if s.time_s >= start]
    fl.gps = [s for s in fl.gps if s.time_s >= start - 0.3]
    est = InsEstimator(_cfg(gps_delay_s=0.0))
    errs = []

    def on_step(e, tr):
        x = e.estimate
        if x is not None and start + late < tr[0] < start + late + 4.0:
            errs.append((math.degrees(x.roll_rad - tr[1]), math.degrees(x.pitch_rad - tr[2])))

    run(est, fl, on_step)
    a = np.abs(np.array(errs))
    assert len(a) > 300
    assert np.sqrt(np.mean(a ** 2, axis=0)).max() < 1.0 and a.max() < 2.0, (np.sqrt(np.mean(a ** 2, axis=0)), a.max(axis=0))


@pytest.mark.slow
def test_pitot_scale_is_learnt_in_turns():
    """A pitot reading 10 % low (scale 0.9): the state finds it in turns and
    the wind is right; without the state's learning the wind is off."""
    def flight():
        fl = make_flight(duration_s=400.0, turn=(40.0, 380.0), bank_deg=30.0)
        # Δp ∝ Va²: a 10 % low airspeed is 0.81 of the pressure
        fl.pressure = [p._replace(diff_pa=p.diff_pa * 0.81) for p in fl.pressure]
        return fl

    est = InsEstimator(_cfg(gps_delay_s=0.0, initial_pitot_scale_sd=0.1))
    pairs = run(est, flight())
    assert est.f.x.s == pytest.approx(0.9, abs=0.02)
    _, _, _, wind = _errors(pairs, 300.0)
    assert wind < 0.5
    est2 = InsEstimator(_cfg(gps_delay_s=0.0, initial_pitot_scale_sd=1e-6))
    _, _, _, wind2 = _errors(run(est2, flight()), 300.0)
    assert wind2 > 2.0 * wind


def test_board_rotated_through_the_full_sphere():
    """A board at rest turned by hand about all three axes at 100 Hz (roll
    through 360°, pitch through ±90° and over, yaw): the quaternion
    attitude follows without a singularity."""
    cfg = _cfg()
    est = InsEstimator(cfg)
    b0 = np.array([0.20, 0.01, 0.43])
    dt = 0.01
    q = m.quat_from_euler(0.0, 0.0, 0.3)
    worst = 0.0
    t = 0.0
    for k in range(6000):  # 60 s
        t = k * dt
        # rates: roll for 20 s, pitch for 20 s, all three for 20 s; 0.6 rad/s
        w = (0.6, 0, 0) if t < 20 else ((0, 0.6, 0) if t < 40 else (0.35, 0.35, 0.35))
        if t < 1.0:
            w = (0.0, 0.0, 0.0)
        R = m.rotation_matrix(q)
        f = R.T @ np.array([0.0, 0.0, -G0])
        mb = R.T @ b0
        est.update_imu(ImuSample(t, *w, *f, tuple(mb) if k % 5 == 0 else None, 25.0))
        q = m.quat_normalise(m.quat_mult(q, m.quat_exp(*(np.array(w) * dt))))
        e = est.estimate
        if e is not None and t > 2.0:
            ro, pi, ya = m.euler(q)
            # compare rotations, not Euler angles (they jump at ±90° pitch)
            qe = m.quat_from_euler(e.roll_rad, e.pitch_rad, e.yaw_rad)
            ang = np.linalg.norm(m.quat_log(m.quat_mult(qe, m.quat_conj(q))))
            worst = max(worst, float(ang))
    assert worst < math.radians(3.0), math.degrees(worst)


@pytest.mark.parametrize("imu_hz,wing,handed", [(1.0, True, True), (2.0, False, True), (2.0, True, False)])
def test_low_rate_stream_goes_to_the_cascade(imu_hz, wing, handed):
    """Below 1.8 Hz for a wing and 3 Hz for a multirotor (ins.min_wing_imu_rate_hz,
    ins.min_imu_rate_hz) the stream goes to the cascade, and the INS says so."""
    from mavekf.estimation.cascade import CascadedEKF

    fl = make_flight(duration_s=60.0, imu_hz=imu_hz, mag_every=1, pressure_every=1, gps_every=1)
    est = InsEstimator(_cfg())
    est.set_vehicle(wing)
    ev = []
    for kind, s in fl.events():
        getattr(est, {"imu": "update_imu", "pressure": "update_pressure", "gps": "update_gps"}[kind])(s)
        ev += est.pop_events()
    assert isinstance(est.delegate, CascadedEKF) == handed
    assert any("too slow to integrate" in getattr(x, "text", x) for x in ev) == handed
    assert est.estimate is not None and est.initialised


@pytest.mark.slow
def test_a_ground_stations_4_hz_stream_is_integrated_with_each_fix_at_its_instant():
    """4 Hz IMU (a MAVProxy tlog's rate), a fix every 0.25 s valid halfway
    between two IMU samples: the filter step after it is 0.125 s later, and
    a fix fused there as if it were valid then put the position 2.9 m RMS
    off (25 m/s × 0.125 s = 3.1 m along-track); carried back to its instant
    with the filter's velocity and acceleration (``_fuse_gps``) 1.00 m, as
    good as the same flight at 8 Hz with every fix on an IMU sample (0.95 m:
    the fixes' own 1 m noise). Roll / pitch / yaw 0.30 / 0.28 / 1.34°."""
    fl = make_flight(duration_s=200.0, imu_hz=8.0, va=25.0, bank_deg=35.0, mag_every=1, pressure_every=2, gps_every=2)
    fl.imu = fl.imu[1::2]  # 4 Hz, the fixes (even samples) between them
    est = InsEstimator(_cfg(gps_delay_s=0.0))
    pairs = run(est, fl)
    assert est.delegate is None  # integrated, not handed to the cascade
    rows = [(tr, e) for tr, e in pairs if tr[0] > 60.0]
    hpos = float(np.sqrt(np.mean([_hpos(tr, e) ** 2 for tr, e in rows])))
    roll, pitch, yaw, wind = _errors(pairs, 60.0)
    assert hpos < 1.3, hpos
    assert roll < 0.4 and pitch < 0.4 and yaw < 1.6, (roll, pitch, yaw)


def test_multirotor_fuses_no_airspeed_or_sideslip():
    fl = make_flight(duration_s=120.0, with_airspeed=False)
    est = InsEstimator(_cfg(gps_delay_s=0.0))
    est.set_vehicle(False)
    pairs = run(est, fl)
    e = pairs[-1][1]
    assert not est._wind_active
    # unobserved: no wind in the estimate (and so none published), not a calm
    assert math.isnan(e.wind_north_mps) and math.isnan(e.wind_east_mps) and math.isnan(e.wind_north_sd)
    assert "sideslip_gated" not in e.health.rejected
    # position follows GPS
    tr = pairs[-1][0]
    assert _hpos(tr, e) < 3.0


@pytest.mark.slow
def test_gps_glitch_is_gated_then_reset():
    """A 100 m jump for 2 s is refused (counted); a permanent one is
    accepted after gps_reset_time_s (a reset, reported)."""
    fl = make_flight(duration_s=160.0)
    dlat = 100.0 / 6378137.0 * 180.0 / math.pi
    fl.gps = [g._replace(lat_deg=g.lat_deg + dlat) if 80.0 <= g.time_s < 82.0 or g.time_s >= 120.0 else g for g in fl.gps]
    est = InsEstimator(_cfg(gps_delay_s=0.0))
    pairs = run(est, fl)
    at = {round(tr[0]): (tr, e) for tr, e in pairs}
    tr, e = at[82]
    assert _hpos(tr, e) < 5.0  # the glitch was held off
    assert e.health.rejected.get("gps_position_gated", 0) >= 5
    tr, e = pairs[-1]
    assert abs(_hpos(tr, e) - 100.0) < 5.0  # the new position was adopted
    assert e.health.resets.get("navigation", 0) >= 1


@pytest.mark.slow
def test_dead_reckoning_on_airspeed_during_a_gps_outage():
    fl = make_flight(duration_s=200.0, turn=(60.0, 140.0))
    fl.gps = [g for g in fl.gps if not 150.0 <= g.time_s < 180.0]
    est = InsEstimator(_cfg(gps_delay_s=0.0))
    worst = [0.0]

    def track(e, truth):
        x = e.estimate
        if x is not None and 150.0 <= truth[0] < 180.0:
            worst[0] = max(worst[0], _hpos(truth, x))

    run(est, fl, on_step=track)
    assert worst[0] < 30.0, worst  # 30 s at 19 m/s ground speed: ~570 m flown


def test_bad_input_is_counted_not_fatal():
    est = InsEstimator(_cfg())
    fl = make_flight(duration_s=30.0)
    bad = [ImuSample(11.0, math.nan, 0, 0, 0, 0, -9.8), ImuSample(11.01, 0, 0, 0, math.inf, 0, -9.8),
           GpsFix(11.0, 3, math.nan, 8.0, 500.0, 10.0, 0.0)]
    for kind, s in fl.events():
        getattr(est, {"imu": "update_imu", "pressure": "update_pressure", "gps": "update_gps"}[kind])(s)
        if s.time_s > 20.0 and bad:
            x = bad.pop()
            (est.update_gps if isinstance(x, GpsFix) else est.update_imu)(x)
    e = est.estimate
    assert all(math.isfinite(v) for v in e[:-1])
    assert e.health.rejected.get("gps_invalid") == 1 and e.health.rejected.get("imu_nonfinite") == 1


def test_divergence_reinitialises_without_an_internal_error():
    """A covariance driven out of its bounds (here by hand) re-initialises the
    filter from the next samples, counted and reported, and the estimator
    carries on."""
    fl = make_flight(duration_s=40.0)
    est = InsEstimator(_cfg(gps_delay_s=0.0))
    broke = False
    for kind, s in fl.events():
        getattr(est, {"imu": "update_imu", "pressure": "update_pressure", "gps": "update_gps"}[kind])(s)
        if not broke and s.time_s > 20.0 and est.f is not None:
            est.f.P[0, 0] = 1e6  # beyond max_var: the next fusion's supervision resets
            broke = True
    assert est.resets.get("navigation", 0) >= 1
    e = est.estimate
    assert e is not None and all(math.isfinite(v) for v in (e.roll_rad, e.pitch_rad))


def test_magnetometer_offset_survives_a_realignment():
    """The field is 8° off the model (a local anomaly): the filter learns
    the magnetometer's heading offset in the turn. A 2 s IMU gap then
    re-aligns it (counted, reported); the learnt offset is the sensor's and
    the place's, not the attitude's, so the heading comes back from the
    magnetometer minus that offset at once (dropping it left the heading
    off by the anomaly, or by the GPS course's crab angle, for minutes)."""
    a = math.radians(8.0)
    b0 = (0.20 * math.cos(a) - 0.01 * math.sin(a), 0.20 * math.sin(a) + 0.01 * math.cos(a), 0.43)
    fl = make_flight(duration_s=200.0, turn=(40.0, 130.0), b0=b0)
    fl.imu = [s for s in fl.imu if not 160.0 <= s.time_s < 162.0]
    est = InsEstimator(_cfg(gps_delay_s=0.0))
    pairs = run(est, fl)
    assert est.resets.get("attitude", 0) == 1
    before = [abs(_wrap(e.yaw_rad - tr[3])) for tr, e in pairs if 150.0 <= tr[0] < 160.0]
    after = [abs(_wrap(e.yaw_rad - tr[3])) for tr, e in pairs if 163.0 <= tr[0] < 200.0]
    assert math.degrees(max(before)) < 2.0, math.degrees(max(before))
    assert math.degrees(max(after)) < 2.5, math.degrees(max(after))


def test_realignment_forgets_the_old_filters_baro_and_gps_height_times():
    """A re-alignment (a 6 s IMU gap) starts a filter that has fused no baro
    and no GPS height: the GPS height's down-weighting, which counts from
    the last of each, must not count from the old filter's (they were
    kept across _realign, as only a full reset cleared them)."""
    fl = make_flight(duration_s=120.0)
    fl.imu = [s for s in fl.imu if not 80.0 <= s.time_s < 86.0]
    est = InsEstimator(_cfg(gps_delay_s=0.0))
    seen = []
    realign = est._realign

    def spy():
        realign()
        seen.append((est._t_baro, est._t_gps_h))
    est._realign = spy
    run(est, fl)
    assert est.resets.get("attitude", 0) == 1 and seen == [(None, None)]
    assert est._t_baro is not None and est._t_baro > 86.0 and est._t_gps_h > 86.0


@pytest.mark.slow
def test_gyro_scale_state_learns_a_scale_error_in_turns():
    """Gyros 3 % fast (within MEMS sensitivity tolerance; no autopilot
    calibrates it): straight flight teaches the bias, the 30° banked turn
    the scale. With the scale states the yaw-axis scale is learnt and the
    heading after the turn is better than with them pinned at 0."""
    k = 0.03
    res = {}
    for name, sd in (("states", None), ("pinned", 1e-9)):
        fl = make_flight(duration_s=300.0, turn=(60.0, 240.0), bank_deg=30.0)
        fl.imu = [s._replace(p_rps=s.p_rps * (1 + k), q_rps=s.q_rps * (1 + k), r_rps=s.r_rps * (1 + k)) for s in fl.imu]
        est = InsEstimator(_cfg(gps_delay_s=0.0) if sd is None else _cfg(gps_delay_s=0.0, initial_gyro_scale_sd=sd))
        pairs = run(est, fl)
        res[name] = (_errors(pairs, 150.0), est.f.x.kg[2])
    # true rate = (1 − kg)(ω_m − bg): kg = k / (1 + k)
    assert abs(res["states"][1] - k / (1 + k)) < 0.01, res
    assert res["states"][0][2] < 0.7 * res["pinned"][0][2], res  # yaw
    assert res["states"][0][0] < res["pinned"][0][0], res  # roll


def test_rough_rate_samples_raise_the_gyro_noise():
    """Rate samples with errors the path between them does not explain
    (vibration through a 20 Hz INS filter sampled at 50 Hz, the roll axis
    roughest, as on the ArduCopter DataFlash log): the trapezoid's error is
    then far above the configured gyro noise, and the filter that measures
    it from the third differences keeps roll and heading where the one
    with the fixed noise lets the bias, scale and magnetometer states take
    the error. A smooth flight keeps the configured noise exactly."""
    rng = np.random.default_rng(7)
    res = {}
    for sigma in (0.0, 0.1):
        fl = make_flight(duration_s=240.0, imu_hz=50.0, mag_every=5, pressure_every=2, gps_every=10,
                         turn=(60.0, 160.0), bank_deg=30.0)
        w = rng.normal(0.0, 1.0, (len(fl.imu), 3)) * np.array([sigma, sigma / 3, sigma / 6])
        fl.imu = [s._replace(p_rps=s.p_rps + a, q_rps=s.q_rps + b, r_rps=s.r_rps + c) for s, (a, b, c) in zip(fl.imu, w)]
        for name, weight in (("measured", InsConfig().rate_roughness_weight), ("fixed", 0.0)):
            est = InsEstimator(_cfg(gps_delay_s=0.0, rate_roughness_weight=weight))
            texts: list = []
            top = [0]

            def step(e, _truth):
                texts.extend(ev.text for ev in e.pop_events())
                top[0] = max(top[0], e._rough_level)

            pairs = run(est, fl, on_step=step)
            res[sigma, name] = (_errors(pairs, 60.0), top[0], any("rates rough" in t for t in texts))
    # smooth rates (and white noise within the configured density's): the same filter
    assert res[0.0, "measured"][1] == 0 and not res[0.0, "measured"][2], res
    assert res[0.0, "measured"][0] == res[0.0, "fixed"][0], res
    (roll, _, yaw, _), level, told = res[0.1, "measured"]  # level: the highest reached
    (roll0, _, yaw0, _), _, _ = res[0.1, "fixed"]
    assert level >= 7 and told, res  # 0.1 rad/s on roll at 50 Hz: ~6e-3 rad/s/√Hz beside 7e-4 (level 10)
    assert roll < 0.65 * roll0 and yaw < 0.5 * yaw0, res  # measured 1.1 against 2.0°, 1.1 against 2.9°


@pytest.mark.parametrize("pressure_every", [1, 5])
def test_sideslip_fused_at_its_own_rate(pressure_every):
    """β = 0 at ``sideslip_max_rate_hz`` whatever the pitot's rate (100 or
    20 Hz here): its error is the manoeuvre's slip, correlated over
    seconds, so the pitot's rate must not set its weight."""
    fl = make_flight(duration_s=60.0, pressure_every=pressure_every, turn=(100.0, 110.0))
    est = InsEstimator(_cfg(gps_delay_s=0.0))
    seen = set()

    def on_step(e, tr):
        if 30.0 <= tr[0] < 50.0 and e._t_beta is not None:
            seen.add(e._t_beta)

    run(est, fl, on_step=on_step)
    assert abs(len(seen) - 20.0 * est.ic.sideslip_max_rate_hz) <= 2, len(seen)


@pytest.mark.slow
def test_gps_height_drift_does_not_drag_the_baro_altitude():
    """A GPS height that drifts 8 m over 4 minutes (its errors follow the
    satellite geometry) while the baro holds: the altitude stays with the
    baro, as GPS heights closer than their correlation time are one fix's
    information, not hundreds."""
    res = {}
    for name, tau in (("correlated", None), ("independent", 0.0)):
        fl = make_flight(duration_s=300.0)
        fl.gps = [g._replace(alt_m=g.alt_m + 8.0 * min(1.0, max(0.0, (g.time_s - 60.0) / 240.0))) for g in fl.gps]
        est = InsEstimator(_cfg(gps_delay_s=0.0) if tau is None else _cfg(gps_delay_s=0.0, gps_height_correlation_s=tau))
        pairs = run(est, fl)
        res[name] = max(abs(e.alt_m - tr[6]) for tr, e in pairs if tr[0] > 250.0)
    assert res["correlated"] < 3.0, res
    assert res["independent"] > 2.0 * res["correlated"], res


def test_output_predictor_lazy_corrections_equal_rewriting_every_snapshot():
    """Several corrections in a row at successive horizons (the running
    totals of OutputPredictor) give the output that rewriting every newer
    snapshot at each correction gives, on a clock far from zero."""
    rng = np.random.default_rng(5)
    t0 = 1.7e6
    x0 = m.Nominal(q=m.quat_from_euler(0.5, -0.2, 2.0), v=(25.0, -4.0, 1.0))
    steps = [(tuple(rng.normal(0, 0.5, 3) * 0.01), tuple(rng.normal(0, 2, 3) * 0.01 + np.array([0, 0, -G0 * 0.01])), 0.01)
             for _ in range(60)]
    out = OutputPredictor(x0)
    out.reset(x0, t0)
    eager = []  # (t, q, v, p) rewritten at every correction
    xo = x0.copy()
    for i, (da, dv, dt) in enumerate(steps[:30]):
        out.step(da, dv, dt, x0.bg, x0.ba)
        m.predict_nominal(xo, da, dv, dt)
        t = t0 + (i + 1) * 0.01
        out.snapshot(t)
        eager.append([t, xo.q, list(xo.v), list(xo.p)])
    xh = x0.copy()
    k = 0
    for j, n in enumerate((4, 7, 5)):  # three fusions, each a few steps on
        for da, dv, dt in steps[k:k + n]:
            m.predict_nominal(xh, da, dv, dt)
        k += n
        th = t0 + k * 0.01
        dx = np.zeros(m.N_STATES)
        dx[0:9] = rng.normal(0, 1, 9) * [0.01, 0.01, 0.02, 0.3, 0.3, 0.2, 1.0, 1.0, 0.5]
        m.inject(xh, dx)
        out.correct(th, xh, True)
        # the eager reference: the snapshot at th, its difference, applied to everything newer
        while eager and eager[0][0] < th - 1e-9:
            eager.pop(0)
        _, qs, vs, ps = eager.pop(0)
        dq = m.quat_normalise(m.quat_mult(xh.q, m.quat_conj(qs)))
        dvv = np.subtract(xh.v, vs)
        dpp = np.subtract(xh.p, ps)
        for e in eager:
            e[1] = m.quat_normalise(m.quat_mult(dq, e[1]))
            e[2] = list(np.add(e[2], dvv))
            e[3] = list(np.add(e[3], dpp) + dvv * (e[0] - th))
        lag = eager[-1][0] - th
        xo.q = m.quat_normalise(m.quat_mult(dq, xo.q))
        xo.v = list(np.add(xo.v, dvv))
        xo.p = list(np.add(xo.p, dpp) + dvv * lag)
        d = m.difference(out.x, xo)
        assert np.max(np.abs(d[0:9])) < 1e-9, (j, d[0:9])
    assert out.depth == len(eager)


@pytest.mark.slow
def test_magnetometer_deviation_of_a_residual_hard_iron_is_learnt():
    """A residual hard iron (a body-fixed field error left by the compass
    calibration) makes a heading error that goes round once per turn: the
    deviation states B sin ψ + C cos ψ learn it from GPS in the turns, and
    the heading after the turns is right; with them held at zero the single
    offset state follows the error round and the heading is off by degrees."""
    fl = make_flight(duration_s=300.0, turn=(60.0, 200.0), seed=3)
    hard = np.array([0.012, -0.008, 0.004])  # gauss, body axes: ~4° of deviation on a 0.2 G horizontal field
    fl.imu = [s._replace(mag_gauss=tuple(float(v) for v in np.add(s.mag_gauss, hard))) if s.mag_gauss else s
              for s in fl.imu]
    res = {}
    for name, kw in (("learnt", {}), ("held", {"initial_mag_deviation_sd_rad": 1e-9, "mag_deviation_psd": 0.0})):
        est = InsEstimator(_cfg(gps_delay_s=0.0, **kw))
        pairs = run(est, fl)
        res[name] = _errors(pairs, 150.0)[2]  # yaw, deg: the second half of the turns and the straight after
        if name == "learnt":
            b, c = est.f.x.md
            assert math.hypot(b, c) > math.radians(2.0), (b, c)
    assert res["learnt"] < 1.0, res
    assert res["held"] > 2.0 * res["learnt"], res


def test_pitot_scale_and_gyro_scales_survive_a_realignment():
    """A pitot 10 % low and gyros 3 % fast, learnt in a turn; a 2 s IMU gap
    re-aligns the filter in the straight flight after it. The scales belong
    to the sensors: the new filter starts from them (re-learning needs
    another turn, and meanwhile the wind was off by the pitot's error along
    the track)."""
    k = 0.03
    fl = make_flight(duration_s=320.0, turn=(40.0, 220.0), bank_deg=30.0)
    fl.pressure = [p._replace(diff_pa=p.diff_pa * 0.81) for p in fl.pressure]
    fl.imu = [s._replace(p_rps=s.p_rps * (1 + k), q_rps=s.q_rps * (1 + k), r_rps=s.r_rps * (1 + k))
              for s in fl.imu if not 240.0 <= s.time_s < 242.0]
    est = InsEstimator(_cfg(gps_delay_s=0.0, initial_pitot_scale_sd=0.1))
    seen = []
    realign = est._realign

    def spy(**kw):
        seen.append((est.f.x.s, est.f.x.kg[2]))
        realign(**kw)
    est._realign = spy
    pairs = run(est, fl)
    assert est.resets.get("attitude", 0) == 1 and len(seen) == 1
    assert seen[0][0] == pytest.approx(0.9, abs=0.02) and seen[0][1] == pytest.approx(k / (1 + k), abs=0.01)
    assert est.f.x.s == pytest.approx(seen[0][0], abs=0.01)
    assert est.f.x.kg[2] == pytest.approx(seen[0][1], abs=0.005)
    _, _, _, wind = _errors([(tr, e) for tr, e in pairs if tr[0] >= 260.0], 260.0)
    assert wind < 0.5, wind


def test_the_field_models_declination_at_the_first_fix_turns_the_heading_without_a_reset():
    """Before the first fix the field is the configured default (declination
    0); at the fix the WMM's declination (3.5° at the synthetic flight's
    47° N, 8° E; its own field 2.9°) moves the magnetometer heading. That is
    the reference moving, reported as such, not a heading reset (it was
    counted as one and shown as a warning at every start-up), and the heading
    is right after it."""
    cfg = EstimatorConfig()
    cfg.magnetics.default_inclination_deg = math.degrees(math.atan2(0.43, math.hypot(0.20, 0.01)))
    est = InsEstimator(cfg)
    pairs = run(est, make_flight(duration_s=60.0))
    texts = [ev.text for ev in est.pop_events()]
    assert any("to the local declination" in t for t in texts), texts
    assert est.resets.get("heading", 0) == 0, est.resets
    # (the WMM's 3.5° is 0.7° off the synthetic field's 2.9°)
    _, _, yaw, _ = _errors(pairs, 30.0)
    assert yaw < 1.5, yaw


@pytest.mark.parametrize("reset_s", [5.0, 1e9])
def test_a_height_the_baro_persistently_rejects_is_reset_to_it(reset_s):
    """The filter's height and climb rate thrown 60 m and 8 m/s off with a
    confident covariance (what log171's crash did to them: they left the
    baro by 240 m, every baro and GPS height gated from then on). After
    ``baro_reset_time_s`` of rejections the height is reset to the baro and
    the altitude is right again; without the reset it is not."""
    done = []

    def corrupt(est, tr):
        if tr[0] >= 60.0 and not done and est.f is not None:
            done.append(tr[0])
            est.f.x.p[2] -= 60.0
            est.f.x.v[2] = -8.0
    est = InsEstimator(_cfg(gps_delay_s=0.0, baro_reset_time_s=reset_s))
    pairs = run(est, make_flight(duration_s=100.0), on_step=corrupt)
    late = max(abs(e.alt_m - tr[6]) for tr, e in pairs if tr[0] > 75.0)
    if reset_s < 100.0:
        assert est.resets.get("navigation", 0) == 1, est.resets
        assert late < 2.0, late
    else:
        assert late > 20.0, late


@pytest.mark.parametrize("reopen", [True, False])
def test_a_tilt_the_gps_velocity_persistently_rejects_is_reopened_at_the_reset(reopen, monkeypatch):
    """The attitude thrown 15° off in roll with a confident covariance (what
    a crash leaves: log171's INS ended with its GPS velocity reset every few
    seconds). Gravity through the wrong tilt runs the velocity away, the
    fixes are gated, and after ``gps_reset_time_s`` the velocity is reset to
    GPS; the tilt is re-opened with it, so the next fixes correct it as at
    alignment. Without re-opening it the roll takes twice as long to come back."""
    from mavekf.estimation.ins import estimator as ins_estimator

    if not reopen:
        real = ins_estimator.InsFilter.set_state_variance

        def keep_tilt(self, idx, sd):
            if tuple(idx) != (m.ATT, m.ATT + 1):
                real(self, idx, sd)
        monkeypatch.setattr(ins_estimator.InsFilter, "set_state_variance", keep_tilt)
    done = []

    def corrupt(est, tr):
        if tr[0] >= 60.0 and not done and est.f is not None:
            done.append(tr[0])
            f = est.f
            f.x.q = m.quat_normalise(m.quat_mult(m.quat_exp(math.radians(15.0), 0.0, 0.0), f.x.q))
            est.out.reset(f.x, tr[0])
    est = InsEstimator(_cfg(gps_delay_s=0.0))
    pairs = run(est, make_flight(duration_s=120.0), on_step=corrupt)
    assert any("GPS velocity persistently rejected" in ev.text for ev in est.pop_events())
    # the reset comes at ~66 s; re-opened, the roll is within 1.3° from 72 s,
    # held, it is still 2-3° off until 80 s
    roll = max(abs(_wrap(e.roll_rad - tr[1])) for tr, e in pairs if 72.0 < tr[0] < 85.0)
    if reopen:
        assert math.degrees(roll) < 1.6, math.degrees(roll)
    else:
        assert math.degrees(roll) > 2.5, math.degrees(roll)


def test_3d_field_fusion_waits_for_a_known_field():
    """``ins.mag_fusion = "field"`` before any fix (nothing configured): the default
    field's +60° inclination is ~130° off a southern-hemisphere field (here −65°),
    and fused in 3-D it pulled the pitch 8° off (every sample gated after that).
    Until the field is known the heading alone is fused, as in "heading" mode:
    the same attitude, nothing gated."""
    flight = make_flight(duration_s=80.0, b0=(0.20, 0.05, -0.45))
    flight.gps = []  # no fix: no WMM field
    att = {}
    for fusion in ("heading", "field"):
        cfg = EstimatorConfig()
        cfg.ins.mag_fusion = fusion
        est = InsEstimator(cfg)
        errs = []

        def on_step(e, tr, errs=errs):
            x = e.estimate
            if x is not None and tr[0] > 15.0:
                errs.append((math.degrees(x.roll_rad - tr[1]), math.degrees(x.pitch_rad - tr[2])))

        run(est, flight, on_step)
        att[fusion] = np.sqrt(np.mean(np.square(errs), axis=0))
        assert est.rejected.get("mag_gated", 0) == 0, (fusion, est.rejected)
    assert att["field"] == pytest.approx(att["heading"], abs=0.05)
    assert max(att["field"]) < 1.0, att


def test_a_failed_wmm_leaves_the_field_unknown(monkeypatch):
    """A broken World Magnetic Model (its coefficient file unreadable) leaves the
    default field: that is no known field, so the magnitude test that tells a
    disturbance (the default's 0.5 gauss against a 0.49 gauss site here, and
    far more in the southern hemisphere) must not refuse every reading."""
    import mavekf.estimation.magnetics as mg

    def broken(*a, **k):
        raise OSError("WMM.COF unreadable")

    monkeypatch.setattr(mg, "wmm_elements", broken)
    flight = make_flight(duration_s=60.0, b0=(0.10, 0.02, -0.20))  # a weak field: 0.23 gauss
    cfg = EstimatorConfig()
    est = InsEstimator(cfg)
    run(est, flight)
    assert est.mag.source.startswith("default (WMM failed") and not est.mag.field_known
    assert est.rejected.get("mag_disturbed", 0) == 0, est.rejected
    assert est.estimate.health.mag_used
