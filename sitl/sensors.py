"""The sensors as ArduPilot delivers them: what remains after its calibration.

Models (paper eqs 2-10, [BM] ch. 7), each per axis, plain floats:

* accelerometer (MPU-6050): y = (1+s) f + b0 + k_T (T - T_cal) + η + vib,
  clipped at ±16 g. f is the true specific force in body axes.
* gyro (MPU-6050): y = (1+s) ω + b_boot + k_T (T - T_boot) + β_rw(t) + η,
  clipped at ±2000 °/s; β_rw a random walk (in-run drift), b_boot the error
  of the boot-time calibration, T_boot the die temperature at boot.
* magnetometer (LSM303D): y = (I + E) R_v^b B0 + h + η in body axes (the
  wingtip mount rotation is already undone by the autopilot's COMPASS_ORIENT;
  E, h the residual soft/hard iron after compass calibration), clipped at the
  range.
* static pressure (MS5611): y = p + b + k_T (T_baro - 25) + η; temperature
  reading = die temperature + offset + noise.
* differential pressure (MPXV7002): y = ½ ρ Va² + b + k_T (T - T_boot) + η,
  clipped at ±2 kPa.
* GPS (NEO-M8N): position error per axis a first-order Gauss-Markov
  ν[n+1] = e^{-Ts/τ} ν[n] + σ √(1 - e^{-2Ts/τ}) w[n] (stationary sd σ), plus
  white jitter; velocity N/E/D with white noise; ground speed and course
  computed from the noisy velocity (so eq 10 of the paper holds). The fix
  describes the vehicle ``gps_lag_s`` before it arrives (the simulation
  feeds it old truth). h_acc / v_acc / vel_acc are the receiver's own
  estimates (:class:`ReceiverAccuracy`), not the true σ.

Noise standard deviations per sample: density × √(noise bandwidth) for the
inertial sensors (independent of the output rate because ArduPilot sends
its filtered value), the datasheet RMS for the others.
"""

from __future__ import annotations

import math
import random
from dataclasses import dataclass
from typing import Optional

from .parameters import DEG, G0, SensorParams


def _clip(v: float, lim: float) -> float:
    return lim if v > lim else (-lim if v < -lim else v)


@dataclass
class SensorUnit:
    """The per-airframe residuals (drawn once per seed, or given by a test).
    All SI: m/s², rad/s, gauss, Pa, °C; scale errors dimensionless."""

    accel_offset: tuple = (0.0, 0.0, 0.0)
    accel_tempco: tuple = (0.0, 0.0, 0.0)
    """m/s² per °C."""
    accel_scale: tuple = (0.0, 0.0, 0.0)
    gyro_boot_error: tuple = (0.0, 0.0, 0.0)
    gyro_tempco: tuple = (0.0, 0.0, 0.0)
    """rad/s per °C."""
    gyro_scale: tuple = (0.0, 0.0, 0.0)
    mag_hard: tuple = (0.0, 0.0, 0.0)
    mag_soft: tuple = ((0.0, 0.0, 0.0), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0))
    baro_bias: float = 0.0
    baro_tempco: float = 0.0
    """Pa per °C."""
    baro_temp_offset: float = 0.0
    diff_offset: float = 0.0
    diff_tempco: float = 0.0
    """Pa per °C."""

    @classmethod
    def draw(cls, p: SensorParams, rng: random.Random) -> "SensorUnit":
        g = rng.gauss
        mg = G0 * 1e-3
        return cls(
            accel_offset=tuple(g(0, p.accel_residual_offset_mg * mg) for _ in range(3)),
            accel_tempco=tuple(g(0, s * mg) for s in p.accel_tempco_mg_per_c),
            accel_scale=tuple(g(0, p.accel_residual_scale) for _ in range(3)),
            gyro_boot_error=tuple(g(0, p.gyro_bootcal_residual_dps * DEG) for _ in range(3)),
            gyro_tempco=tuple(g(0, p.gyro_tempco_dps_per_c * DEG) for _ in range(3)),
            gyro_scale=tuple(g(0, p.gyro_scale_error) for _ in range(3)),
            mag_hard=tuple(g(0, p.mag_residual_hard_mgauss * 1e-3) for _ in range(3)),
            mag_soft=tuple(tuple(g(0, p.mag_residual_soft) for _ in range(3)) for _ in range(3)),
            baro_bias=max(-150.0, min(150.0, g(0, p.baro_bias_mbar * 100.0))),
            baro_tempco=g(0, p.baro_tempco_mbar_per_c * 100.0),
            baro_temp_offset=g(0, p.baro_temp_offset_c),
            diff_offset=g(0, p.diff_offset_pa),
            diff_tempco=g(0, p.diff_tempco_pa_per_c),
        )


class Imu:
    """MPU-6050 accelerometer + gyro; call :meth:`sample` at each output time."""

    def __init__(self, p: SensorParams, unit: SensorUnit, rng: random.Random, t_boot_c: float, ideal: bool = False):
        self.p, self.u, self.rng, self.ideal = p, unit, rng, ideal
        bw = math.sqrt(p.imu_noise_bandwidth_hz)
        self.acc_sd = math.hypot(p.accel_noise_ug_rthz * 1e-6 * G0 * bw, p.accel_vibration_mps2)
        self.gyro_sd = p.gyro_noise_dps_rthz * DEG * bw
        self.walk = p.gyro_bias_walk_dps_per_rth * DEG
        self.acc_lim = p.accel_range_g * G0
        self.gyro_lim = p.gyro_range_dps * DEG
        self.t_boot_c = t_boot_c
        self.rw = [0.0, 0.0, 0.0]
        self.last_t = None
        self.shock = (0.0, 0.0, 0.0)
        """Added by the accel_saturation fault (m/s²) before clipping."""

    def sample(self, t: float, sf, w, temp_c: float):
        """sf: true specific force (3), w: true rates (3), temp_c: die temperature."""
        if self.ideal:
            a = [_clip(sf[i] + self.shock[i], self.acc_lim) for i in range(3)]
            return a, [_clip(w[i], self.gyro_lim) for i in range(3)]
        u, g = self.u, self.rng.gauss
        dt = 0.0 if self.last_t is None else max(0.0, t - self.last_t)
        self.last_t = t
        if dt > 0:
            s = self.walk * math.sqrt(dt)
            rw = self.rw
            rw[0] += g(0, s); rw[1] += g(0, s); rw[2] += g(0, s)
        dta = temp_c - self.p.accel_cal_temp_c
        dtg = temp_c - self.t_boot_c
        acc = []
        gyr = []
        for i in range(3):
            a = (1.0 + u.accel_scale[i]) * sf[i] + u.accel_offset[i] + u.accel_tempco[i] * dta + g(0, self.acc_sd) + self.shock[i]
            acc.append(_clip(a, self.acc_lim))
            r = (1.0 + u.gyro_scale[i]) * w[i] + u.gyro_boot_error[i] + u.gyro_tempco[i] * dtg + self.rw[i] + g(0, self.gyro_sd)
            gyr.append(_clip(r, self.gyro_lim))
        return acc, gyr

    def bias(self, temp_c: float):
        """The current additive biases (accel m/s², gyro rad/s) for tests/truth."""
        u = self.u
        dta = temp_c - self.p.accel_cal_temp_c
        dtg = temp_c - self.t_boot_c
        return ([u.accel_offset[i] + u.accel_tempco[i] * dta for i in range(3)],
                [u.gyro_boot_error[i] + u.gyro_tempco[i] * dtg + self.rw[i] for i in range(3)])


class Magnetometer:
    def __init__(self, p: SensorParams, unit: SensorUnit, rng: random.Random, ideal: bool = False):
        self.p, self.u, self.rng, self.ideal = p, unit, rng, ideal
        self.sd = p.mag_noise_mgauss * 1e-3
        self.lim = p.mag_range_gauss
        self.disturb_rad = 0.0
        """mag_disturbance fault: the field seen is rotated about body z by this."""

    def sample(self, b):
        """b: true field in body axes, gauss. Returns gauss."""
        x, y, z = b
        if self.disturb_rad:
            c, s = math.cos(self.disturb_rad), math.sin(self.disturb_rad)
            # a heading error of +δ: the field appears rotated by -δ about z
            x, y = c * x + s * y, -s * x + c * y
        if self.ideal:
            return [_clip(x, self.lim), _clip(y, self.lim), _clip(z, self.lim)]
        u, g = self.u, self.rng.gauss
        E = u.mag_soft
        out = []
        tb = (x, y, z)
        for i in range(3):
            Ei = E[i]
            v = tb[i] + Ei[0] * x + Ei[1] * y + Ei[2] * z
            out.append(_clip(v + u.mag_hard[i] + g(0, self.sd), self.lim))
        return out


class CompassRead:
    """The autopilot's compass path: the driver's samples (one per IMU
    message here) accumulated, their mean taken at each read
    (``compass_read_hz``) and reported until the next, as ArduPilot's
    AP_Compass drains its backends' accumulated samples."""

    def __init__(self, read_hz: float):
        self.period_us = int(round(1e6 / read_hz)) if read_hz > 0 else 0
        self.next_us: Optional[int] = None
        self.acc = [0.0, 0.0, 0.0]
        self.n = 0
        self.reported: Optional[list] = None

    def sample(self, t_us: int, field) -> list:
        """One driver sample (gauss) at t_us; returns what the autopilot reports now."""
        if not self.period_us:
            return list(field)
        a = self.acc
        a[0] += field[0]
        a[1] += field[1]
        a[2] += field[2]
        self.n += 1
        if self.next_us is None or t_us >= self.next_us:
            n = self.n
            self.reported = [a[0] / n, a[1] / n, a[2] / n]
            self.acc, self.n = [0.0, 0.0, 0.0], 0
            nxt = t_us + self.period_us if self.next_us is None else self.next_us + self.period_us
            self.next_us = nxt if nxt > t_us else t_us + self.period_us  # (after a gap: from now)
        assert self.reported is not None
        return self.reported


class Barometer:
    def __init__(self, p: SensorParams, unit: SensorUnit, rng: random.Random, ideal: bool = False):
        self.p, self.u, self.rng, self.ideal = p, unit, rng, ideal
        self.sd = p.baro_noise_mbar * 100.0

    def sample(self, pressure: float, die_c: float):
        """Returns (static pressure Pa, temperature reading °C)."""
        if self.ideal:
            return pressure, die_c
        u, g = self.u, self.rng.gauss
        return (pressure + u.baro_bias + u.baro_tempco * (die_c - 25.0) + g(0, self.sd),
                die_c + u.baro_temp_offset + g(0, self.p.temp_sensor_noise_c))


class Pitot:
    def __init__(self, p: SensorParams, unit: SensorUnit, rng: random.Random, t_boot_c: float, ideal: bool = False):
        self.p, self.u, self.rng, self.ideal = p, unit, rng, ideal
        self.t_boot_c = t_boot_c

    def sample(self, qbar: float, temp_c: float):
        if self.ideal:
            return _clip(qbar, self.p.diff_range_pa)
        u = self.u
        v = qbar + u.diff_offset + u.diff_tempco * (temp_c - self.t_boot_c) + self.rng.gauss(0, self.p.diff_noise_pa)
        return _clip(v, self.p.diff_range_pa)


class GaussMarkov:
    """First-order Gauss-Markov process with stationary sd ``sigma`` and
    correlation time ``tau``, sampled every ``ts``; starts stationary."""

    def __init__(self, sigma: float, tau: float, ts: float, rng: random.Random):
        self.phi = math.exp(-ts / tau)
        self.q = sigma * math.sqrt(1.0 - self.phi * self.phi)
        self.rng = rng
        self.x = rng.gauss(0.0, sigma)

    def step(self) -> float:
        self.x = self.phi * self.x + self.q * self.rng.gauss(0.0, 1.0)
        return self.x


@dataclass
class GpsFix:
    time_us: int
    """Boot-clock time the fix reached the autopilot, µs."""
    fix_type: int
    north: float
    east: float
    alt: float
    vn: float
    ve: float
    vd: float
    h_acc: float
    v_acc: float
    vel_acc: float
    hdop: float
    vdop: float
    satellites: int

    @property
    def groundspeed(self) -> float:
        return math.hypot(self.vn, self.ve)

    @property
    def course(self) -> float:
        c = math.atan2(self.ve, self.vn)
        return c + 2 * math.pi if c < 0 else c


class ReceiverAccuracy:
    """The accuracy figures a receiver reports (h_acc, v_acc, vel_acc): its
    own estimate, not the simulator's true σ [UBX]. Reported = a per-seed
    ratio (position optimistic) × a slow relative wander × the true σ, run
    through a first-order lag (the receiver's filter), raised after a
    reacquisition, and rounded to the reporting step."""

    def __init__(self, p: SensorParams, true_sd: tuple, rng: random.Random, ts: float):
        self.p = p
        lo, hi = p.gps_acc_pos_ratio
        vlo, vhi = p.gps_acc_vel_ratio
        pos_ratio = rng.uniform(lo, hi)
        self.target = (true_sd[0] * pos_ratio, true_sd[1] * pos_ratio, true_sd[2] * rng.uniform(vlo, vhi))
        self.wander = GaussMarkov(p.gps_acc_wander, p.gps_acc_wander_tau_s, ts, rng)
        self.alpha = 1.0 - math.exp(-ts / p.gps_acc_lag_s)
        self.state = list(self.target)
        self.lost = False

    def report(self, have_fix: bool) -> tuple:
        """(h_acc m, v_acc m, vel_acc m/s) for this fix; call once per fix."""
        w = max(0.3, 1.0 + self.wander.step())
        if not have_fix:
            self.lost = True
            return (99.99, 99.99, 99.99)
        if self.lost:  # a fresh solution: the receiver's filter starts uncertain
            self.lost = False
            self.state = [v * self.p.gps_acc_reacquire for v in self.target]
        a = self.alpha
        for i in range(3):
            self.state[i] += a * (self.target[i] * w - self.state[i])
        step_p, step_v = self.p.gps_acc_step_m, self.p.gps_vel_acc_step_mps
        q = lambda v, s: max(s, round(v / s) * s)  # noqa: E731 - reported in steps, never 0
        return (q(self.state[0], step_p), q(self.state[1], step_p), q(self.state[2], step_v))


class Gps:
    def __init__(self, p: SensorParams, rng: random.Random, ideal: bool = False, acc_rng: random.Random | None = None):
        self.p, self.rng, self.ideal = p, rng, ideal
        ts = 1.0 / p.gps_rate_hz
        sh = p.gps_cep_m / 1.1774
        self.sigma_h = sh
        self.sigma_v = sh * p.gps_vert_factor
        self.gm = [GaussMarkov(sh, p.gps_tau_s, ts, rng), GaussMarkov(sh, p.gps_tau_s, ts, rng),
                   GaussMarkov(self.sigma_v, p.gps_tau_s, ts, rng)]
        true_sd = (math.hypot(sh, p.gps_white_m), math.hypot(self.sigma_v, p.gps_white_m * p.gps_vert_factor),
                   p.gps_vel_noise * math.sqrt(2))
        self.true_sd = true_sd
        """The true per-axis error σ (horizontal, vertical) and horizontal speed σ: for tests only."""
        if acc_rng is None:
            acc_rng = random.Random(rng.getrandbits(64))
        self.accuracy = ReceiverAccuracy(p, true_sd, acc_rng, ts)
        self.jump = (0.0, 0.0)
        self.outage = False

    def fix(self, time_us: int, north, east, alt, vn, ve, vd) -> GpsFix:
        p, g = self.p, self.rng.gauss
        en, ee, ed = (m.step() for m in self.gm)  # the error process runs during outages too
        hacc, vacc, sacc = self.accuracy.report(not self.outage)
        if self.outage:
            return GpsFix(time_us, 1, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 99.99, 99.99, 99.99, 99.99, 99.99, 3)
        if self.ideal:
            en = ee = ed = 0.0
            wn = we = wd = vnn = ven = vdn = 0.0
            hacc = vacc = sacc = 0.01
        else:
            wn, we, wd = g(0, p.gps_white_m), g(0, p.gps_white_m), g(0, p.gps_white_m * p.gps_vert_factor)
            vnn, ven, vdn = g(0, p.gps_vel_noise), g(0, p.gps_vel_noise), g(0, p.gps_vel_noise_d)
        return GpsFix(time_us, 3, north + en + wn + self.jump[0], east + ee + we + self.jump[1],
                      alt - ed - wd, vn + vnn, ve + ven, vd + vdn, hacc, vacc, sacc,
                      p.gps_hdop, p.gps_vdop, p.gps_satellites)


class Thermal:
    """Die temperature: first-order lag towards ambient + self-heating."""

    def __init__(self, ambient_c: float, rise_c: float, tau_s: float):
        self.rise, self.tau = rise_c, tau_s
        self.t_c = ambient_c + rise_c
        self.extra_c = 0.0
        """temperature_swing fault: added to the die (avionics bay) temperature."""

    def step(self, ambient_c: float, dt: float) -> float:
        a = dt / self.tau
        self.t_c += a * (ambient_c + self.rise - self.t_c)
        return self.t_c + self.extra_c
