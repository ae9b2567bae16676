"""The shared input front-end: checks, timing, calibration, prefilters and
air data, as every estimator sees them."""

import math

import pytest

from mavekf.estimation import air_data
from mavekf.estimation.events import EstimatorEvent, Severity
from mavekf.estimation.frontend import MAX_MAG_AGE_S, GyroBias, InputFrontEnd
from mavekf.estimation.settings import EstimatorConfig
from mavekf.samples import GpsFix, ImuSample, PressureSample

LEVEL = dict(p_rps=0.01, q_rps=-0.02, r_rps=0.03, ax_mps2=0.1, ay_mps2=-0.2, az_mps2=-9.8)


class Recorder:
    def __init__(self, cfg=None, **kw):
        self.rejected, self.events, self.resets = {}, [], []
        self.fe = InputFrontEnd(cfg or EstimatorConfig(), self.reject, self.events.append, self.reset, **kw)

    def reject(self, name):
        self.rejected[name] = self.rejected.get(name, 0) + 1

    def reset(self, reason):
        self.resets.append(reason)
        self.fe.restart()


def test_imu_outputs_raw_and_prefiltered_rates_with_dt():
    r = Recorder()
    fe = r.fe
    u0 = fe.imu(ImuSample(1.0, **LEVEL))
    assert u0.dt_s == 0.0 and u0.gap_s == 0.0 and u0.accel_ok and u0.accel_axes == 7
    fe.aligned()
    u = fe.imu(ImuSample(1.01, **dict(LEVEL, p_rps=1.01)))
    assert u.dt_s == pytest.approx(0.01)
    assert u.p_rps == 1.01  # raw: not filtered
    a = 1.0 - math.exp(-0.01 * 2.0 * math.pi * EstimatorConfig().prefilter.gyro_cutoff_hz)
    assert u.pf_rps == pytest.approx(0.01 + a * 1.0)  # first-order low-pass from the previous sample
    assert u.qf_rps == pytest.approx(-0.02) and u.rf_rps == pytest.approx(0.03)
    assert not r.rejected and not r.resets


def test_prefilter_off_and_gyro_bias():
    bias = GyroBias()
    bias.p, bias.q, bias.r = 0.01, 0.02, 0.03
    fe = Recorder(gyro_bias=bias).fe
    fe.imu(ImuSample(1.0, **LEVEL))
    fe.aligned()
    u = fe.imu(ImuSample(1.01, **dict(LEVEL, p_rps=0.51)))
    assert u.p_rps == 0.51  # the raw rates keep the bias
    assert 0.0 < u.pf_rps < 0.5 and u.qf_rps == pytest.approx(-0.04) and u.rf_rps == pytest.approx(0.0)
    raw = Recorder(prefilter=False, gyro_bias=None).fe
    raw.imu(ImuSample(1.0, **LEVEL))
    raw.aligned()
    u = raw.imu(ImuSample(1.01, **dict(LEVEL, p_rps=0.51)))
    assert (u.pf_rps, u.qf_rps, u.rf_rps) == (u.p_rps, u.q_rps, u.r_rps) == (0.51, -0.02, 0.03)


def test_bad_imu_samples_are_counted_not_passed():
    r = Recorder()
    fe = r.fe
    assert fe.imu(ImuSample(math.nan, **LEVEL)) is None
    assert fe.imu(ImuSample(1.0, **dict(LEVEL, q_rps=math.inf))) is None
    assert fe.imu(ImuSample(1.0, **dict(LEVEL, r_rps=40.0))) is None
    assert fe.imu(ImuSample(1.0, **LEVEL)) is not None
    assert fe.imu(ImuSample(1.0, **LEVEL)) is None  # not newer
    u = fe.imu(ImuSample(1.01, **dict(LEVEL, ax_mps2=math.nan)))
    assert u is not None and not u.accel_ok and u.accel_axes == 0  # the gyro still counts
    sat = EstimatorConfig().guards.max_accel_mps2
    u = fe.imu(ImuSample(1.02, **dict(LEVEL, ay_mps2=sat)))
    assert u.accel_ok and u.accel_axes == 1 | 4
    assert r.rejected == {"imu_nonfinite": 2, "gyro_range": 1, "imu_dt": 1, "accel_nonfinite": 1, "accel_saturated": 1}


def test_gap_is_reported_not_integrated_and_clock_restart_resets():
    r = Recorder()
    fe = r.fe
    fe.imu(ImuSample(10.0, **LEVEL))
    u = fe.imu(ImuSample(10.5, **LEVEL))
    assert u.gap_s == pytest.approx(0.5) and u.dt_s == 0.0 and r.rejected == {"imu_gap": 1}
    assert fe.imu(ImuSample(10.51, **LEVEL)).dt_s == pytest.approx(0.01)
    assert fe.imu(ImuSample(2.0, **LEVEL)) is None  # back by 8.5 s: a restart
    assert r.resets == ["IMU time went back 8.5 s"]
    assert fe.imu(ImuSample(2.01, **LEVEL)).dt_s == pytest.approx(0.01)
    fe.imu(ImuSample(2.02, **dict(LEVEL, boot=1)))
    assert r.resets[-1] == "autopilot reboot (boot 0 -> 1)"


def test_temperature_compensation_is_applied():
    cfg = EstimatorConfig()
    cfg.temperature.gyro_rps = ((0.0, 0.001), (0.0,), (0.0,))
    cfg.temperature.accel_mps2 = ((0.0,), (0.0,), (0.0, 0.01))
    fe = Recorder(cfg).fe
    u = fe.imu(ImuSample(1.0, **LEVEL, temperature_c=35.0))  # reference 25 °C
    assert u.p_rps == pytest.approx(0.01 - 0.01) and u.az_mps2 == pytest.approx(-9.8 - 0.1)


def test_magnetometer_is_checked_calibrated_and_decimated():
    cfg = EstimatorConfig()
    cfg.magnetics.mount_rpy_deg = (0.0, 0.0, 90.0)  # sensor x = body y
    cfg.magnetics.hard_iron_gauss = (0.1, 0.0, 0.0)
    r = Recorder(cfg)
    fe = r.fe
    u = fe.imu(ImuSample(1.0, **LEVEL, mag_gauss=(0.3, 0.0, 0.4)))
    assert u.mag_body == pytest.approx((0.0, 0.2, 0.4)) and u.mag_age_s == 0.0
    assert fe.imu(ImuSample(1.01, **LEVEL, mag_gauss=(0.3, 0.0, 0.4))).mag_body is None  # 25 Hz decimation
    u = fe.imu(ImuSample(1.05, **LEVEL, mag_gauss=(0.3, 0.0, 0.4)))
    assert u.mag_body is not None and u.mag_age_s == 0.0
    assert fe.imu(ImuSample(1.10, **LEVEL, mag_gauss=(math.nan, 0.0, 0.4))).mag_body is None
    assert fe.imu(ImuSample(1.15, **LEVEL, mag_gauss=(0.0, 0.0, 0.0))).mag_body is None
    assert fe.imu(ImuSample(1.20, **LEVEL, mag_gauss=("a", 0.0, 0.4))).mag_body is None
    assert r.rejected == {"mag_invalid": 3}
    # the decoder's age is passed on, at most MAX_MAG_AGE_S; an impossible one is 0
    for i, (age, passed) in enumerate(((0.05, 0.05), (0.5, MAX_MAG_AGE_S), (-1.0, 0.0), (math.nan, 0.0))):
        u = fe.imu(ImuSample(1.25 + 0.05 * i, **LEVEL, mag_gauss=(0.3, 0.0, 0.4), mag_age_s=age))
        assert u.mag_age_s == passed, age
    off = Recorder(cfg, use_mag=False)
    assert off.fe.imu(ImuSample(1.0, **LEVEL, mag_gauss=(math.nan, 0.0, 0.4))).mag_body is None
    assert not off.rejected


def test_air_data_true_airspeed_density_and_sigma():
    cfg = EstimatorConfig()
    r = Recorder(cfg)
    fe = r.fe
    ps = air_data.baro_pressure(1000.0)
    d = fe.pressure(PressureSample(1.0, ps, 300.0, temperature_c=45.0))  # a heated baro die: not the air
    t_isa = 15.0 - 6.5
    assert d.baro_alt_m == pytest.approx(1000.0, abs=0.01)
    assert d.air_temperature_c == pytest.approx(t_isa, abs=0.01)
    rho = ps / (air_data.R_AIR * (t_isa + 273.15))
    assert d.density_kgpm3 == pytest.approx(rho)
    assert d.dyn_pressure_pa == 300.0 and d.tas_mps == pytest.approx(math.sqrt(600.0 / rho))
    assert d.tas_sd_mps == pytest.approx(cfg.air_data.diff_noise_pa / (rho * d.tas_mps))
    assert fe.airspeed_measured and fe.tas_mps == d.tas_mps
    assert [e.text for e in r.events] == ["airspeed from the differential-pressure sensor"]
    assert isinstance(r.events[0], EstimatorEvent) and r.events[0].severity == Severity.NOTICE
    d = fe.pressure(PressureSample(1.05, ps, math.nan))
    assert d is not None and math.isnan(d.tas_mps) and r.rejected == {"diff_pressure_invalid": 1}
    assert fe.pressure(PressureSample(1.05, ps, 300.0)) is None  # not newer
    assert fe.pressure(PressureSample(1.1, 10.0, 300.0)) is None
    assert r.rejected == {"diff_pressure_invalid": 1, "pressure_dt": 1, "pressure_invalid": 1}
    assert fe.airspeed_fresh(1.5) and not fe.airspeed_fresh(2.5)
    assert r.events[-1].text.startswith("airspeed sensor silent") and r.events[-1].severity == Severity.WARNING
    d = fe.pressure(PressureSample(-10.0, ps, 300.0))  # clock went back: the filters restart
    assert d.restarted and d.dt_s == 0.0


def test_airspeed_validity_follows_vehicle_speed_and_pitot_health():
    fe = Recorder().fe
    assert fe.triangle_valid()  # a wing without sensor is taken to fly
    ps = air_data.baro_pressure(0.0)
    fe.pressure(PressureSample(1.0, ps, 5.0))  # ~2.9 m/s: taxiing
    assert fe.airspeed_measured and not fe.triangle_valid()
    fe.pressure(PressureSample(1.1, ps, 300.0))
    fe.pressure(PressureSample(5.0, ps, 300.0))  # the low-pass has settled
    assert fe.triangle_valid()
    fe.set_airspeed_usable(False, "disagrees with GPS and wind")
    fe.pressure(PressureSample(5.1, ps, 300.0))
    assert not fe.airspeed_measured and fe.tas_mps > 20.0  # still read, not used
    fe.set_airspeed_usable(True)
    fe.pressure(PressureSample(5.2, ps, 300.0))
    assert fe.airspeed_measured
    fe.set_vehicle(False)
    assert not fe.triangle_valid()


def _fix(t, **kw):
    d = dict(fix_type=3, lat_deg=47.0, lon_deg=8.0, alt_m=500.0, groundspeed_mps=20.0, course_rad=math.pi / 2)
    d.update(kw)
    return GpsFix(t, **d)


def test_gps_checks_and_accuracies():
    cfg = EstimatorConfig()
    r = Recorder(cfg)
    fe = r.fe
    g = fe.gps(_fix(1.0))
    assert g.vn_mps == pytest.approx(0.0, abs=1e-12) and g.ve_mps == pytest.approx(20.0)
    assert g.pos_sd_m == cfg.navigation.gps_position_noise_m and g.speed_sd_mps == cfg.navigation.gps_speed_noise_mps
    assert g.alt_sd_m == cfg.altitude.gps_alt_noise_m and g.dt_s == 0.0 and not g.restarted
    g = fe.gps(_fix(1.2, h_acc_m=0.1, v_acc_m=2.0, vel_acc_mps=0.3))
    assert (g.pos_sd_m, g.alt_sd_m, g.speed_sd_mps) == (0.3, 2.0, 0.3) and g.dt_s == pytest.approx(0.2)
    assert fe.gps(_fix(1.2)) is None
    assert fe.gps(_fix(1.4, fix_type=1)) is None
    assert fe.gps(_fix(1.4, lat_deg=91.0)) is None
    assert fe.gps(_fix(1.4, lon_deg=math.nan)) is None
    assert fe.gps(_fix(1.4, h_acc_m=50.0)) is None
    assert r.rejected == {"gps_stale": 1, "gps_nofix": 1, "gps_invalid": 2, "gps_accuracy": 1}
    g = fe.gps(_fix(-20.0))
    assert g.restarted and g.dt_s == 0.0
