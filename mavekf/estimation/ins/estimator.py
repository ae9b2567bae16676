"""The full-state navigation filter behind the ``CascadedEKF`` interface.

:class:`InsEstimator` integrates every IMU sample (strapdown), and corrects
the 25-element error state of :mod:`.model` with GPS position, velocity and
height, barometric height, true airspeed, the sideslip constraint of a fixed
wing and the magnetometer heading, each at its time of validity
(:mod:`.delay_buffer`). Structure and sensor handling follow the published
descriptions of ArduPilot's EKF3 and PX4's EKF2; the derivation is in
:mod:`.model`, the machinery in :mod:`.filter`.

Life cycle
==========

1. **Rate check.** The first 8 IMU intervals decide whether the stream can
   be integrated: below ``ins.min_imu_rate_hz`` (3 Hz) for a multirotor,
   ``ins.min_wing_imu_rate_hz`` (1.8 Hz) for a wing, an aircraft turns by
   tens of degrees between samples and strapdown integration is fiction. The estimator then says so (an event) and hands
   everything, including the samples seen so far, to a
   :class:`~mavekf.estimation.cascade.CascadedEKF`, whose accelerometer and
   magnetometer model was made for such rates.
2. **Alignment, anywhere.** Roll and pitch from the averaged accelerometer
   (the centripetal term ``ω × v`` of a flying wing removed with the
   airspeed or GPS speed, as the cascade does: a start in a turn aligns to
   gravity). Heading from the magnetometer (tilt-compensated) as soon as a
   sample arrives; without one, from the GPS course once moving (reset
   later when a better source appears). Position and velocity from the
   first GPS fix (in flight: the fix's velocity), which also sets the
   navigation origin. A board rotated by hand is fine: the average restarts
   when the gyro says it turned.
3. **Navigation.** Filter step every ``ins.filter_period_s`` of IMU data;
   measurements fused at the delayed horizon; the estimate comes from the
   output predictor (the present).

Vehicle types
=============

A fixed wing (``set_vehicle(True)``, the default, as the cascade) fuses the
true airspeed and the sideslip pseudo-measurement once flying (measured
airspeed above ``min_flying_airspeed_mps``, or GPS ground speed above
``min_flying_groundspeed_mps`` without a pitot); this activates the wind
states (and the pitot scale with a pitot). A multirotor or VTOL in hover
fuses neither: its wind states stay inactive (no process noise, nothing
observes them) and position follows GPS.

Health
======

Every scalar passes a chi-square gate (``ins.gate_chi2``); rejections are
counted by name in ``health.rejected``. GPS positions or velocities
rejected for ``gps_reset_time_s`` (the state is the suspect, not a glitch)
reset position/velocity to GPS; a magnetometer whose field magnitude is off
the model by more than ``mag_field_tolerance`` is not used
(``mag_disturbed``), one rejected for ``mag_reset_time_s`` has its heading
offset re-learnt; covariance divergence or a NaN re-initialises the filter.
During a GPS outage a fixed wing dead-reckons on airspeed, sideslip and the
wind it learnt; without airspeed a constant-position pseudo-measurement
keeps the velocity bounded (non-aiding mode). Resets are counted in
``health.resets`` and reported as events, with the cascade's wording where
the cascade has the same event.
"""

from __future__ import annotations

import math
from heapq import heappop
from typing import Any, Optional

import numpy as np

from mavekf.constants import wrap_pi
from mavekf.samples import Estimate, EstimatorHealth, GpsFix, ImuSample, PressureSample

from ..airspeed_health import AirspeedHealth
from ..bookkeeping import EstimatorBookkeeping
from ..events import notice, warning
from ..frontend import InputFrontEnd
from ..navigation_stage import LocalFrame
from ..settings import G0, EstimatorConfig
from ..supervision import REFUSED, Aligner, GateTimer
from . import model as m
from .delay_buffer import ImuQueue, MeasurementQueue, OutputPredictor
from .filter import InsFilter

NAN = math.nan
_RATE_SAMPLES = 8
ROUGH_STEP = 1.25  # the gyro noise's levels for rough rates (_roughness)
ROUGH_TELL = 4.0  # ... and the one that is reported
_LOG_ROUGH_STEP = math.log(ROUGH_STEP)
_VA = (m.VEL, m.VEL + 1, m.VEL + 2, m.WIND, m.WIND + 1)
_SCALE_ONLY = (m.SCALE,)
_N = m.N_STATES
# flat indices into P of what an estimate reports: the 3×3 attitude block;
# position, wind and climb-rate variances; the horizontal velocity block;
# the velocity-and-wind block of the airspeed's σ
_EST_IDX = np.array([i * _N + j for i in range(3) for j in range(3)]
                    + [i * _N + i for i in (m.POS, m.POS + 1, m.POS + 2, m.WIND, m.WIND + 1, m.VEL + 2, m.VEL, m.VEL + 1)]
                    + [m.VEL * _N + m.VEL + 1]
                    + [i * _N + j for i in _VA for j in _VA])


_MAG_CAL = (m.MAGOFF, m.MAGDEV, m.MAGDEV + 1)


class InsEstimator(EstimatorBookkeeping):
    """Full-state error-state EKF (module doc); same API as ``CascadedEKF``."""

    def __init__(self, config: Optional[EstimatorConfig] = None):
        self.cfg = config if config is not None else EstimatorConfig()
        self._init_bookkeeping()
        self._wing = True
        self._n_counted = 0  # bumped by every rejection or reset (the estimate copies the dicts then)
        self._counts_key = -1
        self._counts: tuple = ({}, {})
        self._fallback: Optional[Any] = None  # a CascadedEKF once the IMU rate is too low
        self._rate_dts: list = []
        self._early: Optional[list] = []  # samples before the rate decision, for a fallback
        self._rate_t: Optional[float] = None
        ic = self.cfg.ins
        # raw rates (no low-pass: the strapdown integrates them), the INS's own magnetometer rate
        self.fe = InputFrontEnd(self.cfg, self._reject, self._event, self.reset_all, prefilter=False,
                                use_mag=self.cfg.mode != "two_stage",
                                mag_min_interval_s=1.0 / ic.mag_max_rate_hz if ic.mag_max_rate_hz > 0 else 0.0)
        self._gps_delay = ic.gps_delay_s  # until a fix says its own (GpsFix.delay_s); kept across resets
        # the pitot against GPS and wind (the cascade's monitor); it and its verdict outlive resets
        self.pitot = AirspeedHealth(self.cfg.air_data.pitot_health)
        self._mag_offset: Optional[tuple] = None  # (offset, σ) learnt before a re-alignment or reset
        self._calibration: dict = {}  # state index → (value, σ) of the sensors' learnt calibration, kept likewise
        self._rough_told = False  # the rough rates' notice, once a flight
        self._setup()

    # ------------------------------------------------------------------ setup
    def _setup(self) -> None:
        c = self.cfg
        ic = c.ins
        self.ic = ic
        self.mag = self.fe.magnetics
        self.f: Optional[InsFilter] = None
        self.out: Optional[OutputPredictor] = None
        self._imuq = ImuQueue()
        self._measq = MeasurementQueue()
        self._t_imu: Optional[float] = None
        self._last: Optional[tuple] = None  # (p, q, r, ax, ay, az) of the previous sample (trapezoid)
        self._acc: Optional[tuple] = None  # (Δθ, Δv) of the filter step so far, when it spans several samples
        self._acc_dt = 0.0
        self._step_dt = ic.filter_period_s - 1e-9
        self._horizon_lag = ic.max_gps_delay_s
        self._gps_timeout = c.navigation.gps_timeout_s
        self._timeouts = (self._gps_timeout + self._horizon_lag, c.air_data.airspeed_timeout_s, c.heading.mag_timeout_s)
        self._t_health = -math.inf
        self._aligner = Aligner(c)
        self._t_h: float = -math.inf  # horizon time
        self._frame: Optional[LocalFrame] = None
        self._alt_ref: Optional[float] = None  # altitude (MSL, or baro) of p_D = 0
        self._baro_alt = NAN
        self._t_baro: Optional[float] = None  # horizon time of the last baro fused
        self._t_gps_h: Optional[float] = None  # horizon time of the last GPS height
        # measurements refused for this long: the state, not the sensor, is the suspect
        self._baro_timer = GateTimer(ic.baro_reset_time_s)
        self._va = NAN
        self._t_va: Optional[float] = None
        self._va_event = False
        self._t_gps: Optional[float] = None  # time stamp of the last fix received
        self._t_gps_fused: Optional[float] = None
        self._gps_ok = False
        self._last_fix: Optional[tuple] = None  # (t, n, e, alt, vn, ve, gs, course) before alignment
        self._nav = False
        self._pos_timer = GateTimer(ic.gps_reset_time_s)
        self._vel_timer = GateTimer(ic.gps_reset_time_s)
        self._t_mag: Optional[float] = None
        self._t_mag_seen: Optional[float] = None  # validity of the last magnetometer reading
        self._mag_timer = GateTimer(ic.mag_reset_time_s)
        self._mag_gated_last = -math.inf
        self._heading: Optional[str] = None  # None, "mag", "course"
        self._wind_active = False
        self._scale_active = False
        self._t_fake: Optional[float] = None
        self._t_beta: Optional[float] = None  # the last β = 0 fused
        self._beta_min_dt = 1.0 / ic.sideslip_max_rate_hz if ic.sideslip_max_rate_hz > 0 else 0.0
        self._t_hold: Optional[float] = None
        self._fake_pos: Optional[tuple] = None
        self._rates = (0.0, 0.0, 0.0)
        self._ratios = [0.0, 0.0, 0.0]  # attitude (airspeed/sideslip), heading, navigation
        self._est: Optional[Estimate] = None
        self._est_valid = False
        self._acc_h = (0.0, 0.0)  # horizontal acceleration at the horizon, m/s²
        self._step_h: tuple = (0.0, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0), 1.0)  # the horizon's IMU step (t, Δθ, Δv, dt)
        self._late = 0.0  # how long before the horizon state the measurement being fused is valid, s
        self._q_key: Optional[tuple] = None
        self._rough = 0.0  # E[(Δ³ω)²] averaged over the axes, (rad/s)² (ic.rate_roughness_weight)
        self._rough_prev: Optional[tuple] = None  # (the rates of the sample before _last, of the one before that)
        self._rough_level = 0  # gyro noise × ROUGH_STEP ** level
        self._cov_dt = ic.covariance_period_s - 1e-9
        self._cov_a2 = ic.covariance_max_angle_rad ** 2
        self._max_var = ([0.6 ** 2] * 2 + [4.0 ** 2] + [1e4] * 3 + [1e8] * 3 + [1.0] * 3 + [100.0] * 3
                         + [1e4] * 2 + [1e6, 1.0, 10.0] + [1.0] * 3 + [1.0] * 2)
        g = c.guards
        self._max_dt = g.max_imu_dt_s
        self._sat = g.max_accel_mps2 * g.accel_saturation_fraction
        self._mag_min_dt = 1.0 / ic.mag_max_rate_hz if ic.mag_max_rate_hz > 0 else 0.0

    @property
    def _filt(self) -> InsFilter:
        """The filter, where the code runs only once it exists."""
        f = self.f
        assert f is not None
        return f

    @property
    def _outp(self) -> OutputPredictor:
        o = self.out
        assert o is not None
        return o

    # ------------------------------------------------------------ public API
    @property
    def initialised(self) -> bool:
        if self._fallback is not None:
            return self._fallback.initialised
        return self.f is not None

    @property
    def delegate(self):
        """The cascade this estimator handed a low-rate stream to, or None."""
        return self._fallback

    @property
    def gps_delay_s(self) -> float:
        """The GPS delay in use, s."""
        return self._gps_delay

    def reset_all(self, reason: str) -> None:
        if self._fallback is not None:
            self._fallback.reset_all(reason)
            return
        self.resets["all"] = self.resets.get("all", 0) + 1
        self._n_counted += 1
        self._keep_learnt()
        self.fe.restart()
        self.pitot.reset()  # a new wind is to be learnt
        if not self.pitot.usable:
            self.fe.set_airspeed_usable(False, self.pitot.reason)  # the front-end's restart forgot the verdict
        self._setup()
        self._event(warning("estimator_reset", f"estimator reset: {reason}", "all"))

    def set_vehicle(self, fixed_wing: bool) -> None:
        self.fe.set_vehicle(fixed_wing)
        if self._fallback is not None:
            self._fallback.set_vehicle(fixed_wing)
        if fixed_wing != self._wing:
            self._wing = fixed_wing
            self._event(notice("vehicle", "INS: " + ("fixed wing: airspeed and sideslip fused in flight"
                                                     if fixed_wing else "not a fixed wing: no airspeed or sideslip fusion")))
            if not fixed_wing and self._wind_active and self.f is not None:
                self._wind_active = self._scale_active = False
                self.f.set_state_variance((m.WIND, m.WIND + 1), self.ic.initial_wind_sd_mps)
                self.f.set_state_variance((m.SCALE,), self.ic.initial_pitot_scale_sd)
                self.f.x.w = [0.0, 0.0]

    def pop_events(self) -> list:
        ev = super().pop_events()
        if self._fallback is not None:
            ev += self._fallback.pop_events()
        return ev

    # ------------------------------------------------------------ rate check
    def _decide_rate(self, s) -> bool:
        """Collect the first intervals; True once handed to the cascade."""
        early = self._early
        assert early is not None
        early.append(s)
        if type(s) is not ImuSample:
            return False
        t = s.time_s
        if self._rate_t is not None and math.isfinite(t) and t > self._rate_t:
            self._rate_dts.append(t - self._rate_t)
        if math.isfinite(t):
            self._rate_t = t
        if len(self._rate_dts) < _RATE_SAMPLES:
            return False
        dt = sorted(self._rate_dts)[len(self._rate_dts) // 2]
        self._early = None
        limit = self.ic.min_wing_imu_rate_hz if self._wing else self.ic.min_imu_rate_hz
        if dt * limit > 1.0:
            from ..cascade import CascadedEKF

            cas = CascadedEKF(self.cfg)
            cas.set_vehicle(self._wing)
            self._event(warning("imu_rate", f"INS: IMU at {1.0 / dt:.1f} Hz is too slow to integrate (needs "
                                f"{limit:g} Hz): the cascaded EKF estimates this stream"))
            cas.pop_events()  # its own "accelerometer model" line says nothing new here
            self._fallback = cas
            for x in early:
                self._feed_cascade(cas, x)
            return True
        self._event(notice("imu_rate", f"INS: IMU at {1.0 / dt:.0f} Hz, strapdown integration"))
        for x in early[:-1]:  # the last one is being processed by the caller
            self._dispatch(x)
        return False

    @staticmethod
    def _feed_cascade(cas, s) -> None:
        k = type(s)
        if k is ImuSample:
            cas.update_imu(s)
        elif k is PressureSample:
            cas.update_pressure(s)
        elif k is GpsFix:
            cas.update_gps(s)

    def _dispatch(self, s) -> None:
        k = type(s)
        if k is ImuSample:
            self._imu(s)
        elif k is PressureSample:
            self._pressure(s)
        elif k is GpsFix:
            self._gps(s)

    # ------------------------------------------------------------------ IMU
    def update_imu(self, s: ImuSample) -> None:
        if not self._taken_elsewhere(s, "update_imu"):
            self._imu(s)

    def _taken_elsewhere(self, s, method: str) -> bool:
        """True when this filter does not process ``s`` now: the cascade
        estimates a too-slow stream, or ``s`` waits in the buffer while the
        first IMU intervals decide (``_decide_rate`` replays it if the
        strapdown filter is chosen)."""
        if self._fallback is not None:
            getattr(self._fallback, method)(s)
            return True
        if self._early is not None:
            return self._decide_rate(s) or self._early is not None
        return False

    def _imu(self, s: ImuSample) -> None:
        u = self.fe.imu(s)  # checked, timed, temperature-compensated, magnetometer calibrated
        if u is None:
            return
        t, dt, gap = u.time_s, u.dt_s, u.gap_s
        p, q, r, ax, ay, az = u.p_rps, u.q_rps, u.r_rps, u.ax_mps2, u.ay_mps2, u.az_mps2
        mg = u.mag_body
        g = self.cfg.guards
        self._t_imu = t
        if not (u.accel_ok and u.accel_axes == 7):
            # gyro only: hold the last specific force (a saturated or broken
            # axis for a sample or two), as the cascade keeps integrating the gyro
            if self._last is None:
                return
            ax, ay, az = self._last[3:6]
        self._est_valid = False
        self._rates = (p, q, r)
        last, self._last = self._last, (p, q, r, ax, ay, az)
        if self.f is None:
            self._align_step(ax, ay, az, p, q, r, dt, t)
            if self.f is None:
                self._mag_sample(mg, t - u.mag_age_s)
                return
            last = None
        if gap:
            dt = gap
        if last is None or dt == 0.0:
            self._mag_sample(mg, t - u.mag_age_s)
            return
        if gap:  # counted by the front-end (imu_gap)
            if dt > g.reset_gap_s:
                self._count_reset("attitude", f"IMU gap of {dt:.1f} s: re-aligned")
                self._realign()
                return
            # not integrated sample by sample: hold the rates across it and
            # widen the covariance by what the vehicle may have done meanwhile
            gr = g.gap_rate_rps * dt
            P = self.f.P
            if P[0, 0] + gr * gr >= self._max_var[0]:
                # the tilt it may have taken is beyond what the filter can
                # carry (it would be reset as diverged at the next step)
                self._count_reset("attitude", f"IMU gap of {dt:.1f} s: re-aligned")
                self._realign()
                return
            for i in range(3):
                P[i, i] += gr * gr
                P[m.VEL + i, m.VEL + i] += (G0 * gr) ** 2
            last = self._last
        self._roughness(p, q, r, last, dt, gap)
        # trapezoid of the two samples: the rate path in between is not known
        h = 0.5 * dt
        da = (h * (p + last[0]), h * (q + last[1]), h * (r + last[2]))
        dv = (h * (ax + last[3]), h * (ay + last[4]), h * (az + last[5]))
        x = self.f.x
        out = self.out
        assert out is not None
        out.step(da, dv, dt, x.bg, x.ba, x.kg)
        if mg is not None:
            self._mag_sample(mg, t - u.mag_age_s)
        acc = self._acc
        if acc is None:  # the usual case, a filter step per sample
            acc_dt = dt
        else:
            da = (acc[0] + da[0], acc[1] + da[1], acc[2] + da[2])
            dv = (acc[3] + dv[0], acc[4] + dv[1], acc[5] + dv[2])
            acc_dt = self._acc_dt + dt
        if acc_dt >= self._step_dt:
            self._imuq.push(t, da, dv, acc_dt)
            out.snapshot(t)
            self._acc = None
        else:
            self._acc = da + dv
            self._acc_dt = acc_dt
        self._advance(t - self._horizon_lag)

    def _roughness(self, p: float, q: float, r: float, last: tuple, dt: float, gap: float) -> None:
        """Average the rates' third differences (this sample's ``p q r``,
        ``last`` and the two before it; none across a gap) and set the gyro
        noise's level from them (``InsConfig.rate_roughness_weight``):
        quantised in steps of ``ROUGH_STEP`` so that Q is rebuilt only when
        the level moves, and told once when it first reaches ×``ROUGH_TELL``."""
        ic = self.ic
        prev = self._rough_prev
        self._rough_prev = None if gap else (last, prev[0] if prev is not None else None)
        if prev is None or prev[1] is None or gap or ic.rate_roughness_weight <= 0.0:
            return
        a, b = prev
        k = dt / ic.rate_roughness_time_constant_s
        d3p = p - 3.0 * (last[0] - a[0]) - b[0]
        d3q = q - 3.0 * (last[1] - a[1]) - b[1]
        d3r = r - 3.0 * (last[2] - a[2]) - b[2]
        d3 = (d3p * d3p + d3q * d3q + d3r * d3r) * (1.0 / 3.0)
        self._rough += (d3 - self._rough) * (k if k < 1.0 else 1.0)
        # the configured density is the floor: it already covers white sample
        # noise of its own size, so the measured one replaces it only above it
        n0 = ic.gyro_noise_rps_rthz
        ratio2 = ic.rate_roughness_weight * dt * self._rough / (n0 * n0)
        level = int(round(0.5 * math.log(ratio2) / _LOG_ROUGH_STEP)) if ratio2 > 1.0 else 0
        if level != self._rough_level:
            self._rough_level = level
            if not self._rough_told and ROUGH_STEP ** level >= ROUGH_TELL:
                self._rough_told = True
                self._event(notice("rough_rates", f"IMU rates rough (vibration, or motion faster than the "
                                                  f"{1.0 / dt:.0f} Hz samples resolve): gyro noise x"
                                                  f"{ROUGH_STEP ** level:.0f}", "attitude"))

    def _count_reset(self, stage: str, reason: str) -> None:
        self.resets[stage] = self.resets.get(stage, 0) + 1
        self._n_counted += 1
        self._event(warning("stage_reset", f"{stage} stage reset: {reason}", stage))

    def _reject(self, name: str) -> None:
        self.rejected[name] = self.rejected.get(name, 0) + 1
        self._n_counted += 1

    # ------------------------------------------------------------ alignment
    def _align_step(self, ax, ay, az, p, q, r, dt, t) -> None:
        """The cascade's alignment (:class:`~mavekf.estimation.supervision.Aligner`:
        the accelerometer averaged while the vehicle neither turns nor
        accelerates, the centripetal term of a wing in flight removed), and
        the filter started from it."""
        va = self._flight_speed() if self._wing else 0.0
        tilt = self._aligner.step(ax, ay, az, p, q, r, dt, va)
        if tilt == REFUSED:
            self._reject("align_accel")
        elif tilt:
            self._start(tilt[0], tilt[1], t, in_flight=va > 0.0)

    def _flight_speed(self) -> float:
        """Speed along the nose for the alignment's centripetal term."""
        if self._t_va is not None and self._t_imu is not None and self._t_imu - self._t_va < 1.0 and self._va > 0.0:
            return self._va
        lf = self._last_fix
        if lf is not None and self._t_imu is not None and self._t_imu - lf[0] < 2.0:
            return lf[6]
        return 0.0

    def _start(self, roll: float, pitch: float, t: float, in_flight: bool) -> None:
        ic = self.ic
        x = m.Nominal(q=m.quat_from_euler(roll, pitch, 0.0))
        tilt_sd = ic.initial_tilt_sd_rad * (2.0 if in_flight else 1.0)
        sd = [tilt_sd, tilt_sd, math.pi, *([ic.initial_velocity_sd_mps] * 3), *([1e3] * 3),
              *([ic.initial_gyro_bias_sd_rps] * 3), *([ic.initial_accel_bias_sd_mps2] * 3),
              ic.initial_wind_sd_mps, ic.initial_wind_sd_mps, ic.initial_baro_offset_sd_m,
              ic.initial_pitot_scale_sd, ic.initial_mag_offset_sd_rad, *([ic.initial_gyro_scale_sd] * 3),
              ic.initial_mag_deviation_sd_rad, ic.initial_mag_deviation_sd_rad]
        if math.isfinite(self._baro_alt):
            self._alt_ref = self._baro_alt
            sd[8] = self.ic.baro_noise_m
        # the pitot scale, the gyro scales and the magnetometer deviation
        # learnt before a re-alignment or reset (_keep_learnt)
        for i, (v, s) in self._calibration.items():
            m.set_component(x, i, v)
            sd[i] = s
        self.f = InsFilter(x, sd)
        self._q_key = None  # its process noise is set at the first step
        self.f.frozen = _SCALE_ONLY  # the pitot scale moves only with the airspeed in turns (_fuse_air)
        self._t_h = t
        self._heading = None
        self._imuq.clear()
        self._measq.clear()
        self._event(notice("aligned", f"attitude aligned: roll {math.degrees(roll):.1f} deg, pitch {math.degrees(pitch):.1f} deg", "attitude"))
        lf = self._last_fix
        if lf is not None and t - lf[0] < 2.0:
            self._nav_from_fix(*lf[1:8])
        self.out = OutputPredictor(x)
        self.out.reset(x, t)

    def _realign(self, keep_calibration: bool = True) -> None:
        """Start over from the accelerometer (an IMU gap longer than
        ``reset_gap_s``, a divergence); the navigation origin is kept."""
        frame, alt_ref = self._frame, self._alt_ref
        self._keep_learnt()
        if not keep_calibration:
            self._calibration.clear()
        self.f = None
        self.out = None
        self._imuq.clear()
        self._measq.clear()
        self._nav = False
        self._heading = None
        self._wind_active = self._scale_active = False
        # the new filter has fused no baro and no GPS height yet: the GPS
        # height's weighting (_fuse_gps) must not count from the old one's
        self._t_baro = self._t_gps_h = None
        self._baro_timer.clear()
        self._frame, self._alt_ref = frame, alt_ref

    def _keep_learnt(self) -> None:
        """Before the filter is dropped (a re-alignment, a reset): remember
        what it learnt of the sensors. First the magnetometer's heading
        offset: it belongs to the sensor and the place (a field anomaly off the model, a residual soft-iron
        error), not to the attitude, and re-learning it takes minutes of
        manoeuvring, during which a heading from the raw magnetometer (or
        the GPS course, off by the crab angle) is that far off."""
        f = self.f
        if f is None:
            return
        ic = self.ic
        if self._heading == "mag" and f.sd(m.MAGOFF) < ic.initial_mag_offset_sd_rad:
            self._mag_offset = (f.x.dm, f.sd(m.MAGOFF))
        # Likewise the calibration of the sensors that only turns teach (the
        # pitot scale against the wind, the gyro scales, the magnetometer's
        # deviation round the compass): a state is kept where it has
        # learnt something (its σ below the initial one). A divergence
        # forgets them (_supervise): they may be part of what went wrong.
        learnt = [(m.SCALE, ic.initial_pitot_scale_sd)] + [(m.GS + i, ic.initial_gyro_scale_sd) for i in range(3)]
        if self._heading == "mag":
            learnt += [(m.MAGDEV + i, ic.initial_mag_deviation_sd_rad) for i in range(2)]
        for i, sd0 in learnt:
            v, s = m.component(f.x, i), f.sd(i)
            if math.isfinite(v) and 0.0 < s < sd0:
                self._calibration[i] = (v, s)

    def _set_yaw(self, psi: float, sd: float, source: str) -> None:
        """Turn the attitude about NED down to heading ``psi`` (filter and
        output), forget the heading's correlations; the tilt is kept."""
        f = self._filt
        # a new alignment to the magnetometer (not a move of it) after a re-alignment or reset
        kept = self._mag_offset if source == "mag" and self._heading != "mag" else None
        if kept is not None:
            # the offset learnt before: heading ψ_m − offset, its σ² that of
            # one reading plus the offset's, correlated with the offset
            psi -= kept[0]
            sd = math.sqrt(self.ic.mag_heading_noise_rad ** 2 + kept[1] ** 2)
        _, _, yaw = m.euler(f.x.q)
        d = wrap_pi(psi - yaw)
        rz = m.quat_exp(0.0, 0.0, d)
        f.x.q = m.quat_normalise(m.quat_mult(rz, f.x.q))  # the output follows at this step's correction
        f.set_state_variance((m.ATT + 2,), sd)
        first = self._heading is None
        if first and self._nav and math.hypot(f.x.v[0], f.x.v[1]) >= self.ic.min_flying_groundspeed_mps:
            # moving before a heading was known (a start in flight): the specific force was
            # turned into north/east on a heading σ π (in a 48° bank 11 m/s² sideways), so the
            # velocity integrated since the fix is unknown, not a reason for the next fix to
            # tilt (started in a 48° bank and aligned within 0.4°, the roll was 12° off for 2 s)
            f.set_state_variance((m.VEL, m.VEL + 1), max(5.0, self.ic.initial_velocity_sd_mps))
        if kept is not None:
            f.x.dm = kept[0]
            f.set_state_variance((m.MAGOFF,), kept[1])
            f.P[m.ATT + 2, m.MAGOFF] = f.P[m.MAGOFF, m.ATT + 2] = -kept[1] ** 2
        elif source == "mag":
            f.x.dm = 0.0
            f.set_state_variance((m.MAGOFF,), self.ic.initial_mag_offset_sd_rad)
        was = self._heading
        self._heading = source
        if first or source == "course":
            what = "magnetometer" if source == "mag" else "GPS course"
            self._event(notice("aligned", f"heading aligned from {what}: {math.degrees(psi):.1f} deg", "heading"))
        elif was != source:
            # the GPS course's heading (off by the crab angle) handing over to
            # the magnetometer as it arrives: initialisation, not a failure
            self._event(notice("aligned", f"heading aligned from magnetometer: {math.degrees(psi):.1f} deg "
                                          f"({math.degrees(d):+.1f} deg from the GPS course's)", "heading"))
        else:
            self._count_reset("heading", f"heading reset to the {source}: {math.degrees(d):+.1f} deg")

    # ------------------------------------------------------------ horizon
    def _advance(self, horizon_t: float) -> None:
        """Move the filter to ``horizon_t``: predict over the due IMU steps,
        fuse the measurements valid by then, correct the output."""
        f = self._filt
        out = self._outp
        ic = self.ic
        # the queues' containers directly: this runs at every IMU sample
        steps, meas = self._imuq.items, self._measq.heap
        while steps and steps[0][0] <= horizon_t:
            step = steps.popleft()
            self._step_h = step  # (its rate for a GPS antenna's lever arm: _rate_h)
            ts, da, dv, dt = step
            key = (self._wind_active, self._scale_active, self._rough_level)
            if key != self._q_key:  # Q = Q1·dt + Q3·dt³ (only the position term is cubic)
                # (the key changes in a fusion, which predicted the covariance
                # first: the interval before it keeps the old noise)
                self._q_key = key
                gyro_noise = ic.gyro_noise_rps_rthz * ROUGH_STEP ** self._rough_level  # (_roughness)
                q1 = m.process_noise(1.0, gyro_noise, ic.accel_noise_mps2_rthz, ic.gyro_bias_psd,
                                     ic.accel_bias_psd, ic.wind_psd, ic.baro_offset_psd, ic.pitot_scale_psd,
                                     ic.mag_offset_psd, self._wind_active, self._scale_active, ic.gyro_scale_psd,
                                     ic.mag_deviation_psd if ic.mag_fusion == "heading" else 0.0)
                q3 = np.zeros(m.N_STATES)
                q3[m.POS:m.POS + 3] = q1[m.POS:m.POS + 3]
                q1[m.POS:m.POS + 3] = 0.0
                f.set_noise(q1, q3)
            vn0, ve0 = f.x.v[0], f.x.v[1]
            if f.predict(da, dv, dt, self._cov_dt, self._cov_a2):
                f.predict_covariance()
            v = f.x.v
            self._acc_h = ((v[0] - vn0) / dt, (v[1] - ve0) / dt)
            self._t_h = ts
            fused = False
            while meas and meas[0][0] <= ts:  # (t_valid, n, kind, data)
                t, _, kind, data = heappop(meas)
                # valid up to one filter step before the state (ts): the magnetometer's
                # heading is carried to it (_fuse_mag); GPS and baro are not (RESULTS.md)
                self._late = ts - t
                self._fuse(t, kind, data)
                fused = True
            if f.is_open:  # a baro nothing joined (_fuse_baro)
                f.commit()
            tg = self._t_gps_fused
            if tg is not None and ts - tg < self._gps_timeout:
                self._fake_pos = None  # GPS fresh: no constant-position pseudo-measurement (_nonaiding)
            elif self._nonaiding(ts):
                fused = True
            if fused:
                self._supervise(ts)
                if self.f is None:  # diverged: re-aligning from the next samples
                    return
                f = self.f
                out = self._outp
            out.correct(ts, f.x, fused)

    def _supervise(self, t: float) -> None:
        f = self._filt
        x = f.x
        ic = self.ic
        # (in place: the output predictor shares these lists)
        for v, lim in ((x.bg, ic.max_gyro_bias_rps), (x.ba, ic.max_accel_bias_mps2), (x.kg, ic.max_gyro_scale)):
            for i in range(3):
                b = v[i]
                if not -lim <= b <= lim:
                    v[i] = lim if b > lim else -lim  # (a NaN too, as min(max()) did)
        if t - self._t_health < 0.1:
            return  # the covariance is checked at most every 0.1 s (a NaN spreads through it in one prediction)
        self._t_health = t
        if not f.healthy(self._max_var):
            self._count_reset("navigation", "covariance diverged: filter re-initialised from the next samples")
            frame, alt_ref = self._frame, self._alt_ref
            self._realign(keep_calibration=False)
            self._frame, self._alt_ref = frame, alt_ref

    def _nonaiding(self, t: float) -> bool:
        """No GPS (and no airspeed to dead-reckon on): hold the position
        with a wide σ, so velocity stays bounded and the accelerometer keeps
        levelling the attitude."""
        gps_fresh = self._t_gps_fused is not None and t - self._t_gps_fused < self.cfg.navigation.gps_timeout_s
        if gps_fresh:
            self._fake_pos = None
            return False
        if self._dead_reckoning(t):
            return False
        if self._t_fake is not None and t - self._t_fake < 0.2:
            return False
        self._t_fake = t
        f = self._filt
        if self._fake_pos is None:
            self._fake_pos = (f.x.p[0], f.x.p[1])
        r = self.ic.fake_position_noise_m ** 2
        f.begin()
        for i in range(2):
            val, h = m.h_gps_position(f.x, i)
            f.scalar(self._fake_pos[i] - val, h, r, 1e9)
        # and zero velocity when the vehicle does not move (on the ground)
        f.commit()
        return True

    def _dead_reckoning(self, t: float) -> bool:
        """A flying wing with a pitot: airspeed, sideslip and wind carry
        the velocity (no constant-position pseudo-measurement then)."""
        return (self._wing and self._t_va is not None and t - self._t_va < self.cfg.air_data.airspeed_timeout_s
                and self._va >= self.ic.min_flying_airspeed_mps)

    # ------------------------------------------------------------ fusion
    def _fuse(self, t: float, kind: str, data) -> None:
        if kind == "tas":
            self._fuse_air(t, data)  # continues the baro's group, if open (_fuse_baro)
            return
        f = self._filt
        if f.is_open:
            f.commit()
        if kind == "baro":
            self._t_baro = t
            self._fuse_baro(t, data)
        elif kind == "mag":
            self._fuse_mag(t, data)
        elif kind == "gps":
            self._fuse_gps(t, data)

    def _fuse_baro(self, t: float, h_rel: float) -> None:
        f = self._filt
        ic = self.ic
        x = f.x
        val, h = m.h_baro(x)
        f.begin()
        # carried back to the sample's instant like a GPS fix (_fuse_gps)
        ok, _ = f.scalar(h_rel - val - x.v[2] * self._late, h, ic.baro_noise_m ** 2, ic.gate_chi2)
        # left open: the airspeed and sideslip of the same pressure sample,
        # queued next, join this group (one linearisation point, one
        # injection); _advance commits what nothing joined
        if not ok:
            self._reject("baro_gated")
        if self._baro_timer.expired(t, not ok):
            self._baro_reset(h_rel)

    def _baro_reset(self, h_rel: float) -> None:
        """The baro rejected for ``baro_reset_time_s``: the filter's height,
        not the barometer, is the suspect (nothing else resets the vertical:
        GPS resets are horizontal). Height reset to the baro's (its offset
        kept), the vertical velocity and accelerometer bias re-opened, the
        likely cause (a crash, clipping or vibration read as acceleration)."""
        f = self._filt
        ic = self.ic
        f.commit()  # the rejected group: nothing in it; the sample's airspeed starts its own
        x = f.x
        x.p[2] = x.bb - h_rel
        f.set_state_variance((m.POS + 2,), ic.baro_noise_m)
        # the climb rate that took the height away is as suspect: from 0,
        # with the old one as its σ
        sd_vd = max(ic.initial_velocity_sd_mps, abs(x.v[2]))
        x.v[2] = 0.0
        f.set_state_variance((m.VEL + 2,), sd_vd)
        f.set_state_variance((m.BA + 2,), ic.initial_accel_bias_sd_mps2)
        self._count_reset("navigation", f"baro height persistently rejected: height reset to the baro ({h_rel:.1f} m)")

    def _fuse_air(self, t: float, va: Optional[float]) -> None:
        """True airspeed (``va``, None without a pitot) and β = 0; with the
        pitot dropped, the wind held loosely at the monitor's reference."""
        if not self._wing:
            return
        f = self._filt
        ic = self.ic
        x = f.x
        if va is not None and not self.pitot.usable:
            va = None  # queued before the probe was dropped: β = 0 alone
        if va is not None and va < ic.min_flying_airspeed_mps:
            return
        if va is None and not (self._nav and math.hypot(x.v[0], x.v[1]) >= ic.min_flying_groundspeed_mps):
            return
        if not self._wind_active:
            if not self._nav or self._heading is None:
                return
            # wind from the triangle: air velocity along the nose at the measured speed
            R = m.rotation(x.q)
            if va is not None:
                x.w = [x.v[0] - va / x.s * R[0], x.v[1] - va / x.s * R[3]]
            f.set_state_variance((m.WIND, m.WIND + 1), ic.initial_wind_sd_mps)
            self._wind_active = True
            self._scale_active = va is not None
            f.frozen = _SCALE_ONLY  # moved only by the airspeed in turns (below)
            self._event(notice("source", f"wind states active: {x.w[0]:.1f}/{x.w[1]:.1f} m/s", "navigation"))
        if va is not None and not self._scale_active:
            self._scale_active = True
        if not f.is_open:  # (open: the baro of this pressure sample, _fuse_baro)
            f.begin()
        ratio = 0.0
        if va is not None:
            val, h = m.h_airspeed(x)
            # The pitot scale is observable only while the heading changes
            # against the wind (GPS ground speed separates the two in turns);
            # in straight flight it trades with the along-track wind, and
            # the turbulence bias of E|v − w| (gusts make the mean airspeed
            # exceed the airspeed of the mean wind) would walk it away.
            turning = self._acc_h[0] ** 2 + self._acc_h[1] ** 2 > ic.scale_learning_accel_mps2 ** 2
            ok, rt = f.scalar(va - val, h, ic.airspeed_noise_mps ** 2, ic.gate_chi2, None, ic.scale_learning_weight if turning else 0.0)
            ratio = rt
            if not ok:
                self._reject("airspeed_gated")
        rt = 0.0
        # (1 ms short: a 20 Hz pitot's 4th sample is 0.2 s on, to a rounding error)
        if self._t_beta is None or not 0.0 <= t - self._t_beta < self._beta_min_dt - 1e-3:
            self._t_beta = t
            val, h = m.h_sideslip(x)
            ok, rt = f.scalar(-val, h, ic.sideslip_noise_rad ** 2, ic.gate_chi2)
            if not ok:
                self._reject("sideslip_gated")
        self._ratios[0] = max(ratio, rt)
        if va is None and not self.pitot.usable:
            self._hold_wind(t)
        f.commit()

    def _hold_wind(self, t: float) -> None:
        """The pitot dropped: nothing measures the wind along the nose any
        more (β = 0 sees only its cross component, and that with a gain of
        1/Va that grows as the airspeed estimate shrinks: on a 320 s flight
        the wind walked 9 m/s along the nose in the descent). The mean wind
        persists for minutes, so the wind from before the fault (the
        monitor's reference) is fused at ``wind_hold_period_s`` with σ² =
        its own variance + ``pitot_health.gust_sd_mps``²: a leash, not a
        clamp (a steady-state σ of ~0.8 m/s with the default wind noise),
        which β = 0 in turns can still pull."""
        ic = self.ic
        if self._t_hold is not None and 0.0 <= t - self._t_hold < ic.wind_hold_period_s:
            return
        wn, we, sd = self.pitot.reference_wind
        if wn != wn:
            return
        self._t_hold = t
        f = self._filt
        gust = self.cfg.air_data.pitot_health.gust_sd_mps
        r = sd * sd + gust * gust
        for i, z in ((0, wn), (1, we)):
            val, h = m.h_wind(f.x, i)
            ok, _ = f.scalar(z - val, h, r, ic.gate_chi2)
            if not ok:
                self._reject("wind_hold_gated")

    def _fuse_mag(self, t: float, mb) -> None:
        f = self._filt
        ic = self.ic
        x = f.x
        b0 = self.mag.b0
        nb = math.sqrt(b0[0] ** 2 + b0[1] ** 2 + b0[2] ** 2)
        nm = math.sqrt(mb[0] ** 2 + mb[1] ** 2 + mb[2] ** 2)
        if self.mag.field_known and abs(nm - nb) > ic.mag_field_tolerance * nb:
            self._reject("mag_disturbed")
            return
        roll, pitch, yaw = m.euler(x.q)
        if abs(pitch) > math.radians(70.0):
            return  # heading undefined near vertical; the gyro carries it
        decl = math.atan2(b0[1], b0[0])
        psi_m = m.tilt_compensated_heading(x.q, mb, decl)
        if self._late > 0.0:
            # valid up to a filter step (20 ms at 50 Hz) before the state: carried to it
            # with the heading's rate (0.7° at 36°/s, a 60° bank)
            _, q_, r_ = self._rates
            cr, ct = math.cos(roll), math.cos(pitch)
            psi_m += (q_ * math.sin(roll) + r_ * cr) / ct * self._late
        self._t_mag = t
        if self._heading != "mag":
            if self._heading is None or not self._nav or f.sd(m.ATT + 2) > 2.0 * ic.mag_heading_noise_rad \
                    or self._mag_offset is not None:
                # no heading yet, or only the GPS course's (off by the wind's
                # crab angle), or the offset is known from before a re-alignment
                self._set_yaw(psi_m, ic.initial_yaw_sd_rad, "mag")
                return
            # heading known from GPS course: the magnetometer brings its offset
            self._heading = "mag"
            x.dm = wrap_pi(psi_m - yaw)
            f.set_state_variance((m.MAGOFF,), ic.initial_yaw_sd_rad)
            self._event(notice("source", f"magnetometer in use for heading (offset {math.degrees(x.dm):+.1f} deg)", "heading"))
            return
        f.begin()
        # the 3-D field only against a field that is known: before the first fix (nothing
        # configured) the default's +60° inclination is ~130° off in the southern
        # hemisphere, and its vertical part would pull roll and pitch (8° of pitch on a
        # synthetic flight); the heading needs only the declination
        if ic.mag_fusion == "heading" or not self.mag.field_known:
            # ψ_m was levelled with the state's own roll and pitch, so its
            # tilt sensitivity is not the model's: fuse it as a rotation about
            # the vertical only, and keep the magnetometer out of roll/pitch
            val, h = m.h_mag_yaw(x)
            # within mag_reset_time_s of a gated sample the field may still be
            # disturbed: it may correct the heading (within the gate) but not
            # teach the calibration states, which would keep the disturbance after it
            frozen = f.frozen + _MAG_CAL if t - self._mag_gated_last < ic.mag_reset_time_s else None
            ok, rt = f.scalar(wrap_pi(psi_m - val), h, ic.mag_heading_noise_rad ** 2, ic.mag_gate_chi2, frozen)
        else:
            scale = nb / nm if nm > 0 else 1.0  # compare directions, not intensities
            vals, H = m.h_mag_field(x, b0)
            ok, rt = True, 0.0
            for i in range(3):
                o, r_ = f.scalar(mb[i] * scale - vals[i], H[i], ic.mag_field_noise_gauss ** 2, ic.mag_gate_chi2)
                ok, rt = ok and o, max(rt, r_)
        f.commit()
        self._ratios[1] = rt
        if ok:
            self._mag_timer.clear()
            return
        self._reject("mag_gated")
        self._mag_gated_last = t
        if self._mag_timer.expired(t, True):
            if self._nav and self._gps_ok:
                yaw = m.euler(x.q)[2]
                x.dm = wrap_pi(psi_m - yaw - m.mag_deviation(x, yaw)[0])
                f.set_state_variance((m.MAGOFF,), ic.initial_yaw_sd_rad)
                self._count_reset("heading", "magnetometer persistently gated: its heading offset re-learnt")
            else:
                self._set_yaw(psi_m, ic.initial_yaw_sd_rad, "mag")

    def _fuse_gps(self, t: float, d) -> None:
        n, e, alt, vn, ve, sd_p, sd_v, sd_h, gs, course, antenna = d
        f = self._filt
        ic = self.ic
        if not self._nav:
            if antenna is not None:  # (with a heading not known yet, within |r|)
                n, e, vn, ve, alt = self._under_antenna(m.h_gps_antenna(f.x, antenna, self._rate_h)[0],
                                                        (n, e, vn, ve, alt))
            self._nav_from_fix(n, e, alt, vn, ve, gs, course, sd_p, sd_v, sd_h)
            return
        x = f.x
        gate = ic.gate_chi2
        if (self._heading is None or (self._heading == "course" and f.sd(m.ATT + 2) > 0.3)) \
                and gs >= self.cfg.navigation.min_course_speed_mps and not self._mag_coming(t):
            self._set_yaw(course, 0.5, "course")
            x = f.x
        r_p, r_v = self._gps_variances(sd_p, sd_v)
        r_h = sd_h * sd_h
        tb, tg = self._t_baro, self._t_gps_h
        self._t_gps_h = t
        if tb is not None and t - tb < 1.0 and tg is not None and 0.0 < t - tg < ic.gps_height_correlation_s:
            # GPS height errors persist for minutes (satellite geometry,
            # atmosphere): fixes closer than that are not independent, and
            # fused as if they were they pulled the baro offset along a GPS
            # drifting 7 m in 10 min. One fix's worth of information per
            # correlation time; the baro carries the altitude in between.
            r_h *= ic.gps_height_correlation_s / (t - tg)
        f.begin()
        # north, east, velocity north, east, height: together when all pass
        # their gates (the usual case: one update instead of five, the same
        # result), else one by one, each gated on its own
        z = (n, e, vn, ve, alt - self._alt_ref)
        r = (r_p, r_p, r_v, r_v, r_h)
        # an antenna off the IMU: its lever arm at the horizon's rate (model.h_gps_antenna)
        lever = None if antenna is None else m.h_gps_antenna(x, antenna, self._rate_h)
        y = [zj - vj for zj, vj in zip(z, m.h_gps(x) if lever is None else lever[0])]
        late = self._late
        if late > 0.0:
            # the fix describes the vehicle ``late`` before the state (up to one
            # IMU interval): the state is carried back to it with its velocity
            # and acceleration (at a 4 Hz stream 27 m/s × 0.12 s on average
            # is 3 m; docs/estimator.md §14.3, "Time of validity")
            v, a = x.v, self._acc_h
            y[0] += v[0] * late
            y[1] += v[1] * late
            y[2] += a[0] * late
            y[3] += a[1] * late
            y[4] -= v[2] * late
        # an antenna off the IMU: its rows have attitude (and gyro) columns, fused one by one
        ratios = f.linear_group(y, m.GPS_INDEX, m.GPS_SIGN, r, gate) if lever is None else None
        if ratios is not None:
            okp = okv = okh = True
            rp = max(ratios[0:4])
        else:
            okp, okv, okh, rp = self._fuse_gps_rows(y, m.GPS_ROWS if lever is None else lever[1], r, gate)
        f.commit()
        self._ratios[2] = rp
        if not okp:
            self._reject("gps_position_gated")
        if not okv:
            self._reject("gps_velocity_gated")
        if not okh:
            self._reject("gps_height_gated")
        if okv:
            self._pitot_check(t)
        if okp or okv:
            self._t_gps_fused = t
            if not self._gps_ok:
                self._event(notice("gps_fused", "GPS fused", "navigation"))
            self._gps_ok = True
        if lever is not None:  # a reset puts the IMU, not the antenna, at the fix
            n, e, vn, ve, alt = self._under_antenna(lever[0], (n, e, vn, ve, alt))
        self._gps_resets(t, okp, okv, (n, e), (vn, ve), sd_p, sd_v)

    def _fuse_gps_rows(self, y, rows, r, gate: float) -> tuple:
        """A fix's five measurements one by one, each gated on its own:
        (position, velocity, height accepted, the largest horizontal test ratio)."""
        f = self._filt
        oks = []
        rp = 0.0
        for j, h in enumerate(rows):
            ok, rt = f.scalar(y[j], h, r[j], gate)
            oks.append(ok)
            if j < 4:
                rp = max(rp, rt)
        return oks[0] and oks[1], oks[2] and oks[3], oks[4], rp

    def _under_antenna(self, predicted: tuple, fix: tuple) -> tuple:
        """The IMU's north, east, velocity north, east and altitude under an
        antenna that measured ``fix`` (in that order), from the lever arm
        :func:`~mavekf.estimation.ins.model.h_gps_antenna` ``predicted``."""
        x = self._filt.x
        p, v = x.p, x.v
        return (fix[0] - predicted[0] + p[0], fix[1] - predicted[1] + p[1], fix[2] - predicted[2] + v[0],
                fix[3] - predicted[3] + v[1], fix[4] - predicted[4] - p[2])

    @property
    def _rate_h(self) -> tuple:
        """The measured body rate of the horizon's step, rad/s."""
        _, da, _, dt = self._step_h
        return (da[0] / dt, da[1] / dt, da[2] / dt) if dt > 0.0 else (0.0, 0.0, 0.0)

    def _gps_resets(self, t: float, okp: bool, okv: bool, ne: tuple, v: tuple, sd_p: float, sd_v: float) -> None:
        """A glitch is held off; rejected for ``gps_reset_time_s``, the state
        is wrong: position (velocity) reset to the fix."""
        f = self._filt
        x = f.x
        ic = self.ic
        for ok, timer, tgt, idx, vals, sd, what in (
                (okp, self._pos_timer, x.p, (m.POS, m.POS + 1), ne, sd_p, "position"),
                (okv, self._vel_timer, x.v, (m.VEL, m.VEL + 1), v, sd_v, "velocity")):
            if timer.expired(t, not ok):
                for i in range(len(idx)):
                    tgt[i] = vals[i]
                f.set_state_variance(idx, sd)
                if what == "velocity":
                    # the velocity ran away from the GPS for seconds: the tilt
                    # that turned gravity into it is as suspect (a crash, an
                    # attitude the gates locked in); re-opened, the next fixes
                    # correct it as at alignment
                    sd_t = max(ic.initial_tilt_sd_rad, f.sd(m.ATT), f.sd(m.ATT + 1))
                    f.set_state_variance((m.ATT, m.ATT + 1), sd_t)
                self._count_reset("navigation", f"GPS {what} persistently rejected: reset to GPS")
                self._t_gps_fused = t

    def _gps_variances(self, sd_p: float, sd_v: float) -> tuple:
        """Horizontal position and velocity variances of a fix: the
        receiver's, plus what a lag known only to ±``gps_delay_sd_s`` adds,
        the speed (position) and the acceleration (velocity) times it, the
        more the harder the vehicle manoeuvres."""
        tau2 = self.ic.gps_delay_sd_s ** 2
        v = self._filt.x.v
        a = self._acc_h
        return (sd_p * sd_p + tau2 * (v[0] * v[0] + v[1] * v[1]),
                sd_v * sd_v + tau2 * (a[0] * a[0] + a[1] * a[1]))

    def _pitot_check(self, t: float) -> None:
        """The probe against the filter's velocity and wind at this fix
        (mavekf/estimation/airspeed_health.py); a dropped probe leaves the
        wind held at the monitor's reference, as in the cascade."""
        fe, pitot, f = self.fe, self.pitot, self._filt
        tv = fe.t_tas
        if not (self._wing and self._wind_active) or tv is None or self._t_imu is None \
                or self._t_imu - tv > self.cfg.air_data.airspeed_timeout_s:
            return
        x, P = f.x, f.P
        wsd = math.sqrt(max(0.5 * (P[m.WIND, m.WIND] + P[m.WIND + 1, m.WIND + 1]), 0.0))
        # the probe as measured, not divided by the filter's own pitot scale:
        # a scale learnt wrong (it has walked to 1.23 on a simulated mission)
        # must not make a healthy probe look blocked (it did, twice, there)
        verdict = pitot.update(t, fe.tas_mps, fe.tas_sd_mps, x.v[0], x.v[1], x.v[2], x.w[0], x.w[1], wsd)
        if verdict is None:
            return
        fe.set_airspeed_usable(pitot.usable, pitot.reason)
        if verdict == "readmitted":
            f.set_state_variance((m.WIND, m.WIND + 1), self.ic.initial_wind_sd_mps)  # room to move again
            return
        # dropped: the wind the probe taught while it drifted is not to be
        # trusted; restart it from the monitor's reference (the wind from
        # before the fault), and let β = 0 in turns observe it from now on
        wn, we, sd = pitot.reference_wind
        if wn == wn:
            x.w = [wn, we]
            f.set_state_variance((m.WIND, m.WIND + 1), max(sd, 1.0))

    def _nav_from_fix(self, n, e, alt, vn, ve, gs, course, sd_p=None, sd_v=None, sd_h=None) -> None:
        """First fix: position and velocity from GPS (and heading from the
        course when there is none yet, moving)."""
        f = self._filt
        ic = self.ic
        sd_p = sd_p if sd_p is not None else ic.gps_position_default_m
        sd_v = sd_v if sd_v is not None else ic.gps_velocity_noise_mps
        sd_h = sd_h if sd_h is not None else max(ic.gps_height_noise_m, 3.0)
        x = f.x
        x.p[0], x.p[1] = n, e
        x.v[0], x.v[1] = vn, ve
        if self._alt_ref is None:
            self._alt_ref = alt
            x.p[2] = 0.0
            f.set_state_variance((m.POS + 2,), sd_h)
        else:
            # altitude from GPS, the baro offset takes the difference
            baro_rel = -x.p[2] + x.bb
            x.p[2] = -(alt - self._alt_ref)
            x.bb = baro_rel + x.p[2]
            f.set_state_variance((m.POS + 2,), sd_h)
            f.set_state_variance((m.BARO,), math.hypot(sd_h, ic.baro_noise_m))
        f.set_state_variance((m.POS, m.POS + 1), sd_p)
        f.set_state_variance((m.VEL, m.VEL + 1), sd_v)
        self._nav = True  # the output predictor follows at this step's correction
        self._t_gps_fused = self._t_h
        if self._heading is None and gs >= self.cfg.navigation.min_course_speed_mps and not self._mag_coming(self._t_h):
            self._set_yaw(course, 0.5, "course")
        self._event(notice("aligned", f"navigation initialised: ground speed {gs:.1f} m/s", "navigation"))

    # ------------------------------------------------------------ inputs
    def _mag_sample(self, mb, t: float) -> None:
        """A calibrated body-axes reading (the front-end checked, calibrated
        and decimated it to ``ins.mag_max_rate_hz``), fused at the horizon."""
        if mb is None:
            return
        self._t_mag_seen = t
        if self.f is not None:
            self._measq.push(t, "mag", mb)

    def _mag_coming(self, t: float) -> bool:
        """Magnetometer readings are arriving: the heading starts from the
        next one fused, not from the GPS course (off by the wind's crab
        angle) that a fix fused first would give for the fraction of a
        second before it."""
        tm = self._t_mag_seen
        return tm is not None and t - tm < self._timeouts[2]

    def update_pressure(self, s: PressureSample) -> None:
        if not self._taken_elsewhere(s, "update_pressure"):
            self._pressure(s)

    def _pressure(self, s: PressureSample) -> None:
        d = self.fe.pressure(s)  # checked, compensated, low-passed; ISA density and TAS
        if d is None:
            return
        t, h = d.time_s, d.baro_alt_m
        self._baro_alt = h
        has_pitot = s.diff_pa is not None
        va = d.tas_mps if math.isfinite(d.tas_mps) and self.fe.airspeed_measured else None
        if va is not None:
            self._va, self._t_va = va, t
        if self.f is None:
            return
        if self._alt_ref is None:
            self._alt_ref = h
        self._est_valid = False
        self._measq.push(t, "baro", h - self._alt_ref)
        if self._wing and (va is not None or not has_pitot or not self.pitot.usable):
            self._measq.push(t, "tas", va)  # None: β = 0 alone (no pitot, or a dropped one)

    # ------------------------------------------------------------------ GPS
    def update_gps(self, fix: GpsFix) -> None:
        if not self._taken_elsewhere(fix, "update_gps"):
            self._gps(fix)

    def _gps(self, fix: GpsFix) -> None:
        gi = self.fe.gps(fix)  # checked (validity, fix type, accuracy, staleness)
        if gi is None:
            return
        ic = self.ic
        t = fix.time_s
        self._t_gps = t
        if self._frame is None:
            self._frame = LocalFrame(fix.lat_deg, fix.lon_deg, fix.alt_m)
            b0_old = self.mag.b0
            self._event(notice("field", self.mag.set_location(fix.lat_deg, fix.lon_deg, fix.alt_m)))
            b0 = self.mag.b0
            dd = math.atan2(b0[1], b0[0]) - math.atan2(b0_old[1], b0_old[0])
            if dd and self.f is not None and self._heading == "mag":
                # the reference moved, not the estimate: a turn about the
                # vertical, its variances and the magnetometer's offset kept
                f = self.f
                f.x.q = m.quat_normalise(m.quat_mult(m.quat_exp(0.0, 0.0, dd), f.x.q))
                self._event(notice("field", f"heading moved {math.degrees(dd):+.1f} deg to the local declination", "heading"))
            self._event(notice("origin", f"navigation origin {fix.lat_deg:.6f}, {fix.lon_deg:.6f}, {fix.alt_m:.1f} m", "navigation"))
        n, e = self._frame.to_ne(fix.lat_deg, fix.lon_deg)
        gs, chi = fix.groundspeed_mps, fix.course_rad
        vn, ve = gi.vn_mps, gi.ve_mps
        h_acc = fix.h_acc_m
        sd_p = max(h_acc, ic.gps_position_noise_m) if h_acc is not None else ic.gps_position_default_m
        va_ = fix.vel_acc_mps
        sd_v = max(va_, ic.gps_velocity_noise_mps) if va_ is not None and math.isfinite(va_) else ic.gps_velocity_noise_mps
        v_acc = fix.v_acc_m
        sd_h = max(v_acc, ic.gps_height_noise_m) if v_acc is not None and math.isfinite(v_acc) else 2.0 * ic.gps_height_noise_m
        if self.f is None:
            self._last_fix = (t, n, e, fix.alt_m, vn, ve, gs, chi)
            self._reject("gps_before_attitude")
            return
        self._est_valid = False
        d = fix.delay_s
        if d is not None and d != self._gps_delay and 0.0 <= d:
            self._event(notice("gps_delay", f"INS: GPS fixes fused {1e3 * d:.0f} ms before their time stamp (was {1e3 * self._gps_delay:.0f} ms)", "navigation"))
            self._gps_delay = d
        t_valid = t - self._gps_delay
        data = (n, e, fix.alt_m, vn, ve, sd_p, sd_v, sd_h, gs, chi, fix.antenna_m)
        self._measq.push(max(t_valid, self._t_h), "gps", data)
        if self._wing and self._t_va is None:
            self._measq.push(max(t_valid, self._t_h), "tas", None)  # sideslip without a pitot

    # ------------------------------------------------------------ estimate
    @property
    def estimate(self) -> Optional[Estimate]:
        if self._fallback is not None:
            return self._fallback.estimate
        if self._est_valid:
            return self._est
        f = self.f
        if f is None:
            return None
        o = self._outp.x
        x = f.x
        tmo = self._timeouts  # (GPS + horizon lag, airspeed, magnetometer)
        # every covariance entry the estimate needs, in one numpy call (the
        # estimate is built at the output rate: numpy per-call overhead, not
        # arithmetic, was its cost)
        pv = f.P.take(_EST_IDX).tolist()
        t = self._t_imu if self._t_imu is not None else self._t_h
        roll, pitch, yaw, sd_roll, sd_pitch, sd_yaw = m.attitude_and_sd(o.q, (pv[0:3], pv[3:6], pv[6:9]))
        heading_ok = self._heading is not None and sd_yaw < 0.35
        gps_ok = self._gps_ok and self._t_gps_fused is not None and (t - self._t_gps_fused) <= tmo[0]
        if self._gps_ok and not gps_ok:
            self._gps_ok = False
            self._event(warning("gps_lost", "GPS lost: navigation dead-reckoning", "navigation"))
        vn, ve, vd = o.v
        pn, pe, pd, pwn, pwe, pvd, pnn, pee, pne = pv[9:18]
        sqrt = math.sqrt
        if self._nav and self._frame is not None:
            north, east = o.p[0], o.p[1]
            lat, lon = self._frame.to_latlon(north, east)
            n_sd = sqrt(pn) if pn > 0.0 else 0.0
            e_sd = sqrt(pe) if pe > 0.0 else 0.0
            gs = math.hypot(vn, ve)
            chi = math.atan2(ve, vn)
            if gs > 0.1:
                a, b = vn / gs, ve / gs
                gs_sd = sqrt(max(a * a * pnn + 2.0 * a * b * pne + b * b * pee, 0.0))
                chi_sd = sqrt(max(b * b * pnn - 2.0 * a * b * pne + a * a * pee, 0.0)) / gs
            else:
                gs_sd, chi_sd = sqrt(max(pnn, 0.0)), math.pi
            chi = chi if chi >= 0.0 else chi + 2.0 * math.pi
        else:
            north = east = lat = lon = gs = chi = NAN
            n_sd = e_sd = gs_sd = chi_sd = NAN
        alt = alt_sd = NAN
        if self._alt_ref is not None:
            alt = self._alt_ref - o.p[2]
            alt_sd = sqrt(pd) if pd > 0.0 else 0.0
        # inactive wind states (nothing observes them yet, or not a wing): no
        # wind (NaN, as the yaw before a heading): their 0 would be published
        # as a calm (WIND, WIND_COV) and its step to the first estimate read
        # as the wind's variability
        wn, we = x.w
        wn_sd = sqrt(pwn) if pwn > 0.0 else 0.0
        we_sd = sqrt(pwe) if pwe > 0.0 else 0.0
        if not self._wind_active:
            wn_out = we_out = wn_sd_out = we_sd_out = NAN
        else:
            wn_out, we_out, wn_sd_out, we_sd_out = wn, we, wn_sd, we_sd
        va_meas = self._t_va is not None and t - self._t_va <= tmo[1]
        if self._wind_active or va_meas:
            a0, a1, a2 = vn - wn, ve - we, vd
            va = sqrt(a0 * a0 + a1 * a1 + a2 * a2)
            if va_meas:
                va = self._va / x.s if x.s > 0.1 else self._va
            # σ of |v − w| from the velocity and wind covariance: g S gᵀ with
            # g = (c0, c1, c2, −c0, −c1) over (vn, ve, vd, wn, we), written out
            k = 1.0 / va if va > 0.1 else 0.0
            c0, c1, c2 = a0 * k, a1 * k, a2 * k
            S = pv[18:43]
            v2 = (c0 * c0 * (S[0] - 2.0 * S[3] + S[18]) + c1 * c1 * (S[6] - 2.0 * S[9] + S[24]) + c2 * c2 * S[12]
                  + 2.0 * (c0 * c1 * (S[1] - S[4] - S[8] + S[19]) + c0 * c2 * (S[2] - S[17]) + c1 * c2 * (S[7] - S[14])))
            va_sd = sqrt(v2) if v2 > 0.0 else 0.0
        else:
            va = va_sd = NAN
        vd_sd = sqrt(pvd) if pvd > 0.0 else 0.0
        p_, q_, r_ = self._rates
        bg, kg = x.bg, x.kg
        if self._n_counted != self._counts_key:
            self._counts_key = self._n_counted
            self._counts = (dict(self.rejected), dict(self.resets))
        health = EstimatorHealth(
            sd_roll < 0.6 and sd_pitch < 0.6, heading_ok, self._nav and gps_ok, gps_ok,
            self._heading == "mag" and self._t_mag is not None and t - self._t_mag <= tmo[2],
            va_meas, self._ratios[0], self._ratios[1], self._ratios[2], self._counts[0], self._counts[1],
        )
        est = Estimate(
            t, roll, pitch, yaw if self._heading is not None else NAN, sd_roll, sd_pitch, sd_yaw,
            north, east, alt, n_sd, e_sd, alt_sd, lat, lon,
            gs, chi, gs_sd, chi_sd, wn_out, we_out, wn_sd_out, we_sd_out,
            va, va_sd, -vd, vd_sd, (p_ - bg[0]) * (1.0 - kg[0]), (q_ - bg[1]) * (1.0 - kg[1]), (r_ - bg[2]) * (1.0 - kg[2]), health,
        )
        self._est = est
        self._est_valid = True
        return est
