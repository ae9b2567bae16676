"""Sensor statistics match their configuration, within tolerances that a
wrong model (missing √bandwidth, wrong sign, wrong correlation time, no
temperature term) would fail. Expected values are recomputed here from the
datasheet figures, not taken from the model."""

import math
import random
import statistics as st

import pytest

from sitl.parameters import G0, SensorParams
from sitl.sensors import Barometer, GaussMarkov, Gps, Imu, Magnetometer, Pitot, SensorUnit

N = 20000
DEG = math.pi / 180


def _imu(unit=None, **kw):
    p = SensorParams(**kw)
    return p, Imu(p, unit or SensorUnit(), random.Random(7), t_boot_c=30.0)


def test_accel_and_gyro_noise_sd():
    p, imu = _imu(gyro_bias_walk_dps_per_rth=0.0)
    ax, gz = [], []
    for i in range(N):
        a, g = imu.sample(i * 0.01, (0.0, 0.0, -G0), (0.0, 0.0, 0.0), 30.0)
        ax.append(a[0]); gz.append(g[2])
    acc_sd = math.hypot(400e-6 * G0 * math.sqrt(22.0), 0.15)       # datasheet density * sqrt(ENBW), vibration
    gyro_sd = 0.005 * DEG * math.sqrt(22.0)
    assert st.pstdev(ax) == pytest.approx(acc_sd, rel=0.03)
    assert st.pstdev(gz) == pytest.approx(gyro_sd, rel=0.03)
    assert abs(st.fmean(ax)) < 4 * acc_sd / math.sqrt(N)


def test_accel_bias_tempco_and_gyro_scale():
    mg = G0 * 1e-3
    unit = SensorUnit(accel_offset=(5 * mg, -3 * mg, 8 * mg), accel_tempco=(0.2 * mg, 0.0, -0.3 * mg),
                      gyro_boot_error=(0.001, 0.0, 0.0), gyro_tempco=(0.0005, 0.0, 0.0), gyro_scale=(0.02, -0.01, 0.0))
    p, imu = _imu(unit, gyro_bias_walk_dps_per_rth=0.0, accel_vibration_mps2=0.0)
    def means(temp, w):
        s = [imu.sample(i * 0.01, (0.0, 0.0, -G0), w, temp) for i in range(5000)]
        return [st.fmean(x[0][k] for x in s) for k in range(3)], [st.fmean(x[1][k] for x in s) for k in range(3)]
    a25, _ = means(25.0, (0.0, 0.0, 0.0))   # calibration temperature: only the offsets remain
    assert a25[0] == pytest.approx(5 * mg, abs=0.4 * mg)
    assert a25[1] == pytest.approx(-3 * mg, abs=0.4 * mg)
    assert a25[2] == pytest.approx(-G0 + 8 * mg, abs=0.4 * mg)
    a45, g45 = means(45.0, (1.0, 1.0, 0.0))
    assert (a45[0] - a25[0]) / 20.0 == pytest.approx(0.2 * mg, abs=0.03 * mg)
    assert (a45[2] - a25[2]) / 20.0 == pytest.approx(-0.3 * mg, abs=0.03 * mg)
    # gyro: scale (1+s) plus boot error plus slope * (T - T_boot=30)
    assert g45[0] == pytest.approx(1.02 + 0.001 + 0.0005 * 15.0, abs=3e-4)
    assert g45[1] == pytest.approx(0.99, abs=3e-4)


def test_gyro_bias_random_walk_grows_like_sqrt_time():
    p = SensorParams()
    finals = []
    for seed in range(200):
        imu = Imu(p, SensorUnit(), random.Random(seed), 30.0)
        for i in range(101):
            imu.sample(i * 1.0, (0, 0, -G0), (0, 0, 0), 30.0)
        finals.append(imu.rw[0])
    expected = 0.002 * DEG * math.sqrt(100.0)
    assert st.pstdev(finals) == pytest.approx(expected, rel=0.15)


def test_range_saturation():
    p, imu = _imu()
    a, g = imu.sample(0.0, (0.0, 0.0, -30 * G0), (0.0, 50.0, 0.0), 25.0)
    assert a[2] == pytest.approx(-16 * G0)
    assert g[1] == pytest.approx(2000 * DEG)


def test_magnetometer_noise_iron_and_disturbance():
    p = SensorParams()
    unit = SensorUnit(mag_hard=(0.01, -0.02, 0.005),
                      mag_soft=((0.02, 0.0, 0.0), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0)))
    mag = Magnetometer(p, unit, random.Random(2))
    b = (0.3, 0.0, 0.4)
    s = [mag.sample(b) for _ in range(N)]
    mx = st.fmean(x[0] for x in s)
    assert mx == pytest.approx(0.3 * 1.02 + 0.01, abs=1e-4)
    assert st.fmean(x[1] for x in s) == pytest.approx(-0.02, abs=1e-4)
    assert st.pstdev(x[2] for x in s) == pytest.approx(5e-3, rel=0.03)
    ideal = Magnetometer(p, SensorUnit(), random.Random(2), ideal=True)
    ideal.disturb_rad = math.radians(30)
    # level, heading 0 (field north): the apparent heading atan2(-By, Bx) becomes +30°
    y = ideal.sample((0.3, 0.0, 0.4))
    assert math.degrees(math.atan2(-y[1], y[0])) == pytest.approx(30.0, abs=1e-6)


def test_baro_and_pitot():
    p = SensorParams()
    unit = SensorUnit(baro_bias=120.0, baro_tempco=2.0, baro_temp_offset=0.5, diff_offset=3.0, diff_tempco=0.4)
    baro = Barometer(p, unit, random.Random(3))
    s = [baro.sample(95000.0, 35.0) for _ in range(N)]
    assert st.fmean(x[0] for x in s) == pytest.approx(95000.0 + 120.0 + 2.0 * 10.0, abs=0.1)
    assert st.pstdev(x[0] for x in s) == pytest.approx(2.7, rel=0.03)   # 0.027 mbar RMS at OSR 1024
    assert st.fmean(x[1] for x in s) == pytest.approx(35.5, abs=0.01)
    pit = Pitot(p, unit, random.Random(4), t_boot_c=30.0)
    s = [pit.sample(150.0, 40.0) for _ in range(N)]
    assert st.fmean(s) == pytest.approx(150.0 + 3.0 + 0.4 * 10.0, abs=0.05)
    assert st.pstdev(s) == pytest.approx(1.5, rel=0.03)
    assert pit.sample(5000.0, 30.0) == 2000.0   # ±2 kPa range


def test_gauss_markov_sd_and_correlation_time():
    sigma, tau, ts = 2.0, 5.0, 0.2
    gm = GaussMarkov(sigma, tau, ts, random.Random(5))
    x = [gm.step() for _ in range(200000)]
    assert st.pstdev(x) == pytest.approx(sigma, rel=0.05)
    lag = int(tau / ts)
    m = st.fmean(x)
    num = sum((x[i] - m) * (x[i + lag] - m) for i in range(len(x) - lag))
    den = sum((v - m) ** 2 for v in x)
    assert num / den == pytest.approx(math.exp(-1.0), abs=0.04)   # e^-1 at one tau (2τ: 0.135, τ/2: 0.61)


def test_gps_errors_and_accuracy_fields():
    p = SensorParams(gps_tau_s=2.0)
    gps = Gps(p, random.Random(6))
    fixes = [gps.fix(i * 200000, 0.0, 0.0, 600.0, 10.0, 5.0, 0.0) for i in range(20000)]
    sh = 2.5 / 1.1774
    assert st.pstdev(f.north for f in fixes) == pytest.approx(math.hypot(sh, 0.3), rel=0.06)
    assert st.pstdev(f.alt for f in fixes) == pytest.approx(math.hypot(sh * 1.7, 0.3 * 1.7), rel=0.06)
    assert st.pstdev(f.vn for f in fixes) == pytest.approx(0.1, rel=0.05)
    assert st.fmean(f.course for f in fixes) == pytest.approx(math.atan2(5.0, 10.0), abs=0.002)
    assert all(f.fix_type == 3 for f in fixes)
    gps.outage = True
    assert gps.fix(0, 0, 0, 0, 0, 0, 0).fix_type == 1


def test_gps_accuracy_figures_are_the_receivers_estimate_not_the_true_sd():
    """h_acc is optimistic (0.5-0.9 x the true σ per seed), wanders slowly,
    comes in 0.1 m steps, and after a lost fix starts ~3x high and decays
    with the receiver's lag; vel_acc is 0.7-1.5 x the true speed σ."""
    p = SensorParams()
    true_h = math.hypot(2.5 / 1.1774, 0.3)
    ratios, vratios = [], []
    for seed in range(40):
        gps = Gps(p, random.Random(seed))
        fixes = [gps.fix(i * 200000, 0.0, 0.0, 600.0, 10.0, 5.0, 0.0) for i in range(1500)]   # 5 min
        h = [f.h_acc for f in fixes]
        assert all(abs(v / 0.1 - round(v / 0.1)) < 1e-6 for v in h)            # quantised
        assert all(abs(f.vel_acc / 0.05 - round(f.vel_acc / 0.05)) < 1e-6 for f in fixes)
        ratios.append(st.fmean(h) / true_h)
        vratios.append(st.fmean(f.vel_acc for f in fixes) / (0.1 * math.sqrt(2)))
        if seed == 0:
            assert len(set(h)) > 3                                                 # it moves, slowly
            assert max(abs(a - b) for a, b in zip(h, h[1:])) <= 0.1 + 1e-9
            steady = st.fmean(h[-200:])
            gps.outage = True
            for _ in range(25):
                gps.fix(0, 0, 0, 0, 0, 0, 0)
            gps.outage = False
            after = [gps.fix(0, 0.0, 0.0, 600.0, 10.0, 5.0, 0.0).h_acc for _ in range(60)]
            assert after[0] > 2.2 * steady                                         # reacquired: uncertain
            assert after[15] < after[0] * math.exp(-1.0) + steady                  # 3 s lag at 5 Hz
            assert after[-1] < 1.3 * steady
    assert 0.45 < min(ratios) and max(ratios) < 0.95 and max(ratios) - min(ratios) > 0.2
    assert all(r < 1.0 for r in ratios)                                            # optimistic, every seed
    assert 0.6 < min(vratios) < 1.0 < max(vratios) < 1.6


def test_earth_field_deviates_from_the_wmm_by_a_seeded_anomaly():
    """Declination and inclination move by 0.5-1.5° (either sign), the
    intensity by 1.5-4.5 %; --no-field-anomaly gives the WMM."""
    from sitl.parameters import MagneticFieldParams, SimParams
    from sitl.simulation import Simulation

    def angles(b):
        n, e, d = b
        return (math.degrees(math.atan2(e, n)), math.degrees(math.atan2(d, math.hypot(n, e))),
                math.sqrt(n * n + e * e + d * d))
    decl, incl, ints = [], [], []
    for seed in range(1, 13):
        sim = Simulation(SimParams(), seed=seed, duration=0.1)
        d0, i0, f0 = angles(sim.b_wmm)
        d1, i1, f1 = angles(sim.b_ned)
        decl.append(d1 - d0); incl.append(i1 - i0); ints.append(f1 / f0 - 1.0)
        # the truth the magnetometer sees is the deviated field
        t = sim.truth
        assert math.sqrt(sum(v * v for v in t.mag_body)) == pytest.approx(f1, rel=1e-9)
    for dev, lo, hi in ((decl, 0.5, 1.5), (incl, 0.5, 1.5), (ints, 0.015, 0.045)):
        assert all(lo - 1e-9 <= abs(v) <= hi + 1e-9 for v in dev), dev
        assert min(dev) < 0 < max(dev)
    assert Simulation(SimParams(), seed=3, duration=0.1).b_ned == Simulation(SimParams(), seed=3, duration=0.1).b_ned
    flat = Simulation(SimParams(geomag=MagneticFieldParams(0.0, 0.0, 0.0)), seed=3, duration=0.1)
    assert flat.b_ned == pytest.approx(flat.b_wmm, abs=1e-12)


def test_default_unit_draws_follow_the_spreads():
    p = SensorParams()
    units = [SensorUnit.draw(p, random.Random(i)) for i in range(400)]
    mg = G0 * 1e-3
    assert st.pstdev(u.accel_offset[0] for u in units) == pytest.approx(3.0 * mg, rel=0.15)
    assert st.pstdev(u.gyro_tempco[1] for u in units) == pytest.approx(0.03 * DEG, rel=0.15)
    assert st.pstdev(u.baro_bias for u in units) == pytest.approx(75.0, rel=0.15)
    assert max(abs(u.baro_bias) for u in units) <= 150.0   # ±1.5 mbar absolute accuracy


def test_dryden_turbulence_sd_and_scale():
    """[BM] table 4.1 light at 600 m: σ = 1.5 m/s, L = 533 m; u is first order
    (autocorrelation e^-1 at L/Va), v/w second order (e^-1/2 there)."""
    from sitl.parameters import WindParams
    from sitl.wind import Wind
    w = Wind(WindParams(turbulence="light"), random.Random(11))
    va, dt = 100.0, 0.05   # a fast "airspeed" packs ~1500 correlation times into the sample
    u, wv = [], []
    for _ in range(160000):
        g = w.step(va, dt)
        u.append(g[0]); wv.append(g[2])
    assert st.pstdev(u) == pytest.approx(1.5, rel=0.12)
    assert st.pstdev(wv) == pytest.approx(1.5, rel=0.12)
    lag = int(533.0 / va / dt)
    def rho(x):
        m = st.fmean(x)
        return sum((x[i] - m) * (x[i + lag] - m) for i in range(0, len(x) - lag, 4)) / \
            sum((x[i] - m) ** 2 for i in range(0, len(x) - lag, 4))
    assert rho(u) == pytest.approx(math.exp(-1.0), abs=0.05)
    # Dryden v/w: R(τ) = σ² (1 - τ/(2L/Va)) e^{-τ Va/L} -> e^-1/2 at τ = L/Va
    assert rho(wv) == pytest.approx(0.5 * math.exp(-1.0), abs=0.05)
    none = Wind(WindParams(turbulence="none"), random.Random(1))
    assert none.step(16.0, 0.01) == (0.0, 0.0, 0.0)


def test_compass_is_read_as_the_mean_since_the_previous_read():
    """ArduPilot's 10 Hz compass read: the driver's samples since the last
    read, averaged, and reported until the next."""
    from sitl.sensors import CompassRead

    c = CompassRead(10.0)
    out = [c.sample(10_000 * k, (float(k), 0.0, 1.0)) for k in range(31)]  # 100 Hz driver samples
    assert out[0] == [0.0, 0.0, 1.0]  # the first read: the first sample
    assert out[1] == out[9] == [0.0, 0.0, 1.0]  # held until the next read
    assert out[10] == pytest.approx([5.5, 0.0, 1.0])  # mean of samples 1..10
    assert out[20] == pytest.approx([15.5, 0.0, 1.0])
    assert CompassRead(0.0).sample(0, (1.0, 2.0, 3.0)) == [1.0, 2.0, 3.0]  # 0: every sample


def test_imu_messages_carry_the_motion_of_the_ins_filters_delay_ago():
    """RAW_IMU's rates are the truth of √2/(2π·20 Hz) = 11.3 ms before its time
    (ArduPilot's INS low-pass), and none with ``ins_filter_hz = 0``."""
    import numpy as np

    from sitl.parameters import SimParams
    from sitl.simulation import Simulation

    for fc, want_ms in ((20.0, 11.25), (0.0, 0.0)):
        sim = Simulation(SimParams(ideal_sensors=True, sensors=SensorParams(ins_filter_hz=fc)), seed=3, duration=40.0)
        t, q_meas, q_true = [], [], []
        for _ in range(3000):  # 30 s: the climb-out's pitch changes
            sim.step()
            t_us = sim.truth.t_us
            q_meas.append(sim.imu_reading(t_us)[1][1])
            q_true.append(sim.truth.q)
            t.append(t_us * 1e-6)
        t, q_meas, q_true = np.asarray(t), np.asarray(q_meas), np.asarray(q_true)
        best = min(np.arange(0.0, 0.03, 0.00125),
                   key=lambda d: float(np.mean((q_meas - np.interp(t - d, t, q_true)) ** 2)))
        assert best * 1e3 == pytest.approx(want_ms, abs=1.3), fc
