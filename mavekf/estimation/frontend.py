"""The input front-end shared by every estimator: raw SI samples in, cleaned
inputs out.

Every estimator (:class:`~mavekf.estimation.cascade.CascadedEKF`,
:class:`~mavekf.estimation.vgo.VGO`, the full-state INS) owns one
:class:`InputFrontEnd` and sees the same inputs through it:

* **Input checks.** Non-finite or implausible values are rejected and
  counted by name (the estimator's ``reject`` callback, which feeds
  ``health.rejected``): ``imu_nonfinite``, ``gyro_range``,
  ``accel_nonfinite``, ``accel_saturated``, ``mag_invalid``,
  ``pressure_invalid``, ``diff_pressure_invalid``, ``airspeed_range``,
  ``gps_invalid``, ``gps_nofix``, ``gps_accuracy``, ``gps_stale``.
* **Time.** A sample not newer than the last is dropped (``imu_dt``,
  ``pressure_dt``); a clock that went back by more than
  ``guards.reset_gap_s`` is a restart, as is a change of the autopilot's
  ``boot`` counter: the estimator's ``reset`` callback is called and the
  front-end starts again. An IMU interval longer than the gap guard
  (``imu_gap``) is reported in :attr:`ImuInput.gap_s` and not integrated; the
  guard itself widens to a regularly slow IMU (:mod:`.imu_rate`).
* **Calibration.** Temperature compensation of the IMU and pressure biases
  (:mod:`.temperature`); magnetometer mount rotation and hard/soft-iron
  calibration into body axes (:mod:`.magnetics`), decimated to
  ``heading.mag_max_rate_hz``, with its age (``ImuSample.mag_age_s``, at most
  :data:`MAX_MAG_AGE_S`).
* **Prefilters** (optional, off for an estimator that models the raw
  sensor): first-order low-pass of the gyro after removing the estimator's
  own gyro-bias estimate, of the static and of the differential pressure.
* **Air data.** Density from the static pressure and the ISA temperature at
  the pressure altitude (:mod:`.air_data`), true airspeed from the dynamic
  pressure and its σ, whether a measured airspeed is current
  (:meth:`InputFrontEnd.airspeed_fresh`) and whether the vehicle flies on a
  wing at a flying airspeed (:meth:`InputFrontEnd.triangle_valid`).

Outputs are NamedTuples of plain floats (one per IMU sample: a numpy array
would cost more than the arithmetic). Units are SI and radians throughout;
the field docstrings say which.
"""

from __future__ import annotations

import math
from typing import Callable, NamedTuple, Optional

from mavekf.samples import GpsFix, ImuSample, PressureSample

from . import air_data
from .events import EstimatorEvent, notice, warning
from .imu_rate import ImuRateGuard
from .magnetics import Magnetics
from .settings import EstimatorConfig
from .temperature import TemperatureModel

NAN = math.nan
_BIG = 1.0e12
_tuple_new = tuple.__new__

MAX_MAG_AGE_S = 0.1
"""The oldest magnetometer reading fused at its own instant (the cascade keeps
this much history); an older one is taken as this old."""

ACCEL_X, ACCEL_Y, ACCEL_Z = 1, 2, 4
ACCEL_ALL = 7


class ImuInput(NamedTuple):
    """One accepted IMU sample (see :meth:`InputFrontEnd.imu`)."""

    time_s: float
    """Autopilot clock, s."""
    dt_s: float
    """Interval to integrate over, s: since the previous accepted sample;
    0.0 on the first sample after a (re)start and on a gap sample."""
    gap_s: float
    """0.0 normally; > 0 when the interval before this sample (s) was longer
    than the gap guard and must NOT be integrated (widen, dead-reckon, or
    re-align when above ``guards.reset_gap_s``)."""
    p_rps: float
    """Body rates, rad/s: temperature-compensated, no bias removed, not filtered."""
    q_rps: float
    r_rps: float
    ax_mps2: float
    """Specific force, m/s², temperature-compensated; meaningful only where
    :attr:`accel_ok`."""
    ay_mps2: float
    az_mps2: float
    pf_rps: float
    """Prefiltered rates, rad/s: minus the estimator's gyro bias, low-passed
    (``prefilter.gyro_cutoff_hz``); equal to rate − bias without prefilter or
    while :attr:`InputFrontEnd.hold_prefilter`."""
    qf_rps: float
    rf_rps: float
    accel_ok: bool
    """All three accelerometer axes finite."""
    accel_axes: int
    """Bitmask of the axes inside the saturation limit (1 x, 2 y, 4 z; 7 all);
    0 when not :attr:`accel_ok`."""
    mag_body: Optional[tuple]
    """Calibrated body-axes magnetic field, gauss, of a new valid reading
    (after decimation); ``None`` otherwise."""
    mag_age_s: float
    """How long before ``time_s`` that reading describes the field, s (the
    decoder's ``ImuSample.mag_age_s``, at most :data:`MAX_MAG_AGE_S`; a
    negative or non-finite one is 0); 0.0 without a reading."""


class AirData(NamedTuple):
    """One accepted pressure sample (see :meth:`InputFrontEnd.pressure`)."""

    time_s: float
    dt_s: float
    """s since the previous accepted pressure sample (0.0 first / after a restart)."""
    restarted: bool
    """The pressure clock went back by more than ``guards.reset_gap_s``:
    the filters restarted, re-reference anything built on the old series."""
    static_pa: float
    """Static pressure, Pa, temperature-compensated and low-passed."""
    baro_alt_m: float
    """ISA altitude of :attr:`static_pa`, m, above the level where p = ``air_data.qnh_pa``."""
    air_temperature_c: float
    """Air temperature used for the density, °C."""
    density_kgpm3: float
    dyn_pressure_pa: float
    """Dynamic pressure q = ½ρV², Pa: ``diff_scale`` × (low-passed,
    temperature-compensated ``diff_pa`` − ``diff_offset_pa``); nan without a
    valid reading."""
    tas_mps: float
    """True airspeed √(2q/ρ), m/s (0 for q ≤ 0); nan without a valid reading."""
    tas_sd_mps: float
    """Its 1σ, m/s: σ_Δp · diff_scale / (ρ · max(Va, min_airspeed_mps))."""


class GpsInput(NamedTuple):
    """One accepted GPS fix (see :meth:`InputFrontEnd.gps`)."""

    fix: GpsFix
    """The fix itself: time, fix type, latitude, longitude, altitude AMSL,
    ground speed and course, all checked finite and in range."""
    vn_mps: float
    """North velocity from speed and course, m/s."""
    ve_mps: float
    pos_sd_m: float
    """Horizontal position 1σ, m: max(h_acc, 0.3) or ``navigation.gps_position_noise_m``."""
    speed_sd_mps: float
    """Speed 1σ, m/s: max(vel_acc, 0.05) or ``navigation.gps_speed_noise_mps``."""
    alt_sd_m: float
    """Altitude 1σ, m: max(v_acc, 0.3) or ``altitude.gps_alt_noise_m``."""
    dt_s: float
    """s since the previous accepted fix (0.0 first / after a restart)."""
    restarted: bool
    """The GPS clock went back by more than ``guards.reset_gap_s`` without a
    boot change: timing relative to earlier fixes is void."""


class GyroBias:
    """A gyro-bias estimate the front-end subtracts before the low-pass,
    rad/s. The estimator that learns it owns it and writes ``p q r``."""

    __slots__ = ("p", "q", "r")

    def __init__(self) -> None:
        self.p = self.q = self.r = 0.0

    def clear(self) -> None:
        self.p = self.q = self.r = 0.0


def _reject_nothing(name: str) -> None:
    pass


def _ignore(*args) -> None:
    pass


class InputFrontEnd:
    """Cleans raw samples for one estimator; kept across the estimator's
    resets (it holds the IMU-rate guard and the boot counter).

    ``reject(name)`` counts a rejected input, ``event(EstimatorEvent)``
    reports a change, ``reset(reason)`` asks the estimator to forget its
    state (a reboot or a clock restart; the estimator's ``reset_all``, which
    should call :meth:`restart`). ``prefilter=False`` passes the rates
    through unfiltered and without bias; ``gyro_bias`` is subtracted before
    the low-pass. ``use_mag=False`` ignores magnetometer readings.
    ``mag_min_interval_s`` (default ``1 / heading.mag_max_rate_hz``) drops
    readings closer than that to the last accepted one, uncounted.
    """

    __slots__ = (
        "cfg", "_reject", "_event", "_reset", "prefilter", "gyro_bias", "use_mag", "fixed_wing",
        "hold_prefilter", "_imu_rate", "_boot", "_temp", "_mag", "_temp_imu", "_temp_press",
        "_tau_g", "_alpha_dt", "_alpha", "_pf", "_qf", "_rf", "_t_imu", "_max_rate", "_max_dt",
        "_reset_gap", "_sat", "_mag_lim", "_mag_min_dt", "t_mag",
        "_lp_static", "_lp_diff", "_t_press", "airspeed_measured", "tas_mps", "tas_sd_mps", "t_tas",
        "_t_gps", "_pitot_veto",
    )

    def __init__(
        self,
        cfg: EstimatorConfig,
        reject: Callable[[str], None] = _reject_nothing,
        event: Callable[[EstimatorEvent], None] = _ignore,
        reset: Callable[[str], None] = _ignore,
        *,
        prefilter: bool = True,
        gyro_bias: Optional[GyroBias] = None,
        use_mag: bool = True,
        mag_min_interval_s: Optional[float] = None,
    ):
        self.cfg = cfg
        self._reject = reject
        self._event = event
        self._reset = reset
        self.prefilter = prefilter
        self.gyro_bias = gyro_bias if gyro_bias is not None else GyroBias()  # zeros: nothing removed
        self.use_mag = use_mag
        self.fixed_wing = True
        g = cfg.guards
        self._imu_rate = ImuRateGuard(g.max_imu_dt_s, g.reset_gap_s)
        self._boot: Optional[int] = None
        self._temp = TemperatureModel(cfg.temperature)
        self._mag = Magnetics(cfg.magnetics)
        self._temp_imu = self._temp.imu_active
        self._temp_press = self._temp.pressure_active
        fc = cfg.prefilter.gyro_cutoff_hz
        self._tau_g = 1.0 / (2.0 * math.pi * fc) if (fc > 0 and prefilter) else 0.0
        self._max_rate = g.max_rate_rps
        self._reset_gap = g.reset_gap_s
        self._sat = g.max_accel_mps2 * g.accel_saturation_fraction
        self._mag_lim = cfg.magnetics.max_field_gauss
        if mag_min_interval_s is None:
            hz = cfg.heading.mag_max_rate_hz
            mag_min_interval_s = 1.0 / hz if hz > 0 else 0.0
        self._mag_min_dt = mag_min_interval_s
        self.restart()

    # ------------------------------------------------------------ state
    def restart(self) -> None:
        """Forget clocks, filters and the airspeed sensor state (not the
        IMU-rate guard, the boot counter or the vehicle type)."""
        self.hold_prefilter = True
        self._alpha_dt = -1.0
        self._alpha = 1.0
        self._pf = self._qf = self._rf = 0.0
        self._t_imu: Optional[float] = None
        self._max_dt = self._imu_rate.max_dt
        self.t_mag: Optional[float] = None
        pf = self.cfg.prefilter
        self._lp_static = air_data.LowPass(pf.static_cutoff_hz if self.prefilter else 0.0)
        self._lp_diff = air_data.LowPass(pf.diff_cutoff_hz if self.prefilter else 0.0)
        self._t_press: Optional[float] = None
        self.airspeed_measured = False
        self.tas_mps = NAN
        self.tas_sd_mps = NAN
        self.t_tas: Optional[float] = None
        self._pitot_veto = ""
        self._t_gps: Optional[float] = None

    def set_vehicle(self, fixed_wing: bool) -> None:
        self.fixed_wing = fixed_wing

    @property
    def magnetics(self) -> Magnetics:
        """The magnetometer calibration and the Earth-field model B0."""
        return self._mag

    @property
    def temperature(self) -> TemperatureModel:
        return self._temp

    @property
    def imu_max_dt_s(self) -> float:
        """Longest IMU interval integrated (the gap guard, widened to a slow IMU)."""
        return self._max_dt

    def aligned(self) -> None:
        """The estimator has aligned: the gyro low-pass runs from the next
        sample on (until now it followed its input, :attr:`hold_prefilter`)
        and the next magnetometer reading is passed whatever the decimation
        (the ones before were not used)."""
        self.hold_prefilter = False
        self.t_mag = None

    def reseed_gyro(self, p: float, q: float, r: float) -> None:
        """Set the gyro low-pass state (after a re-alignment)."""
        self._pf, self._qf, self._rf = p, q, r

    def _check_boot(self, boot: int) -> None:
        if self._boot is None:
            self._boot = boot
        elif boot != self._boot:
            old, self._boot = self._boot, boot
            self._reset(f"autopilot reboot (boot {old} -> {boot})")

    # -------------------------------------------------------------- IMU
    def imu(self, s: ImuSample) -> Optional[ImuInput]:
        """Check, time and calibrate one IMU sample; ``None`` when it was
        rejected (counted) or consumed by a restart.

        The common case (finite, in range, a regular interval) runs inline;
        the rare ones are methods of their own."""
        t, p, q, r, ax, ay, az, m, tc, boot, mage = s
        if boot != self._boot:
            self._check_boot(boot)
        acc_ok = True
        if not -_BIG < t + p + q + r + ax + ay + az < _BIG:  # one test for the common case
            if not self._gyro_finite(t, p, q, r):
                return None
            acc_ok = False
        mr = self._max_rate
        if p > mr or p < -mr or q > mr or q < -mr or r > mr or r < -mr:
            self._reject("gyro_range")
            return None
        tp = self._t_imu
        if tp is not None and 0.0 < t - tp <= self._max_dt:
            dt, gap = t - tp, 0.0
            self._t_imu = t
        else:
            iv = self._irregular_interval(tp, t)
            if iv is None:
                return None
            dt, gap = iv
        if self._temp_imu and tc is not None:
            p, q, r, ax, ay, az = self._compensate(tc, p, q, r, ax, ay, az)
        bias = self.gyro_bias
        pb, qb, rb = p - bias.p, q - bias.q, r - bias.r
        if gap:
            pf, qf, rf = self._pf, self._qf, self._rf  # the low-pass is not stepped across a gap
        elif self.hold_prefilter or not self._tau_g:
            self._pf, self._qf, self._rf = pf, qf, rf = pb, qb, rb
        else:
            if dt != self._alpha_dt:  # one alpha for the three axes, cached while dt repeats
                self._alpha_dt = dt
                self._alpha = 1.0 - math.exp(-dt / self._tau_g)
            a = self._alpha
            self._pf = pf = self._pf + a * (pb - self._pf)
            self._qf = qf = self._qf + a * (qb - self._qf)
            self._rf = rf = self._rf + a * (rb - self._rf)
        axes = 0
        if acc_ok:
            sat = self._sat
            if -sat < ax < sat and -sat < ay < sat and -sat < az < sat:
                axes = 7
            elif not gap:
                axes = self._saturated_axes(ax, ay, az)
        if m is not None and self.use_mag and not gap:
            mb, age = self._mag_reading(m, t, mage)
        else:
            mb, age = None, 0.0
        return _tuple_new(ImuInput, (t, dt, gap, p, q, r, ax, ay, az, pf, qf, rf, acc_ok, axes, mb, age))

    def _gyro_finite(self, t: float, p: float, q: float, r: float) -> bool:
        """A sample with a non-finite value: unusable if the clock or the
        gyro is (``imu_nonfinite``), else only its accelerometer is."""
        if math.isfinite(t) and math.isfinite(p) and math.isfinite(q) and math.isfinite(r):
            self._reject("accel_nonfinite")
            return True
        self._reject("imu_nonfinite")
        return False

    def _irregular_interval(self, tp: Optional[float], t: float) -> Optional[tuple]:
        """(dt, gap) for the first sample, or a gap; None for a sample that
        is not newer (counted) or that restarted the clock."""
        if tp is None:
            self._t_imu = t
            return 0.0, 0.0
        dt = t - tp
        if not dt > 0.0:
            if dt < -self._reset_gap:
                self._reset(f"IMU time went back {-dt:.1f} s")
                self._t_imu = t
            else:
                self._reject("imu_dt")
            return None
        self._t_imu = t
        self._reject("imu_gap")
        note = self._imu_rate.gap(tp, t)
        if note:
            self._max_dt = self._imu_rate.max_dt
            self._event(notice("imu_rate", note))
        return 0.0, dt

    def _compensate(self, tc: float, p, q, r, ax, ay, az) -> tuple:
        """Temperature compensation of the six IMU channels (a non-finite
        temperature leaves them as they are)."""
        if not math.isfinite(tc):
            return p, q, r, ax, ay, az
        b = self._temp.imu_bias(tc)
        return p - b[0], q - b[1], r - b[2], ax - b[3], ay - b[4], az - b[5]

    def _saturated_axes(self, ax: float, ay: float, az: float) -> int:
        self._reject("accel_saturated")
        sat = self._sat
        return (1 if -sat < ax < sat else 0) | (2 if -sat < ay < sat else 0) | (4 if -sat < az < sat else 0)

    def _mag_reading(self, m, t: float, age: float) -> tuple:
        """(calibrated body-axes field, its age checked), or (None, 0.0) for
        an invalid (counted) or decimated reading. Every reading is checked,
        decimated or not: a bad sensor is counted at its own rate."""
        try:
            mx, my, mz = m
            mx + my + mz  # noqa: B018  (numbers only)
        except (TypeError, ValueError):
            mx = my = mz = NAN
        lim = self._mag_lim
        if not (-lim < mx < lim and -lim < my < lim and -lim < mz < lim) or not (mx or my or mz):
            self._reject("mag_invalid")  # also NaN: its comparisons are False
            return None, 0.0
        tm = self.t_mag
        if tm is not None and 0.0 <= t - tm < self._mag_min_dt:
            return None, 0.0  # decimated: not an error, not counted
        self.t_mag = t
        if not 0.0 <= age <= MAX_MAG_AGE_S:  # (NaN too)
            age = MAX_MAG_AGE_S if age > MAX_MAG_AGE_S else 0.0
        return self._mag.correct((mx, my, mz)), age

    # --------------------------------------------------------- pressure
    def pressure(self, s: PressureSample) -> Optional[AirData]:
        """Check, time, calibrate and filter one air-data sample; ``None``
        when it was rejected (counted)."""
        if s.boot != self._boot:
            self._check_boot(s.boot)
        ad = self.cfg.air_data
        t, ps, dp = s.time_s, s.static_pa, s.diff_pa
        if not (math.isfinite(t) and math.isfinite(ps) and ad.min_static_pa <= ps <= ad.max_static_pa):
            self._reject("pressure_invalid")
            return None
        if dp is not None and not (math.isfinite(dp) and abs(dp) <= ad.max_abs_diff_pa):
            self._reject("diff_pressure_invalid")
            dp = None
        restarted = False
        if self._t_press is None:
            dt = 0.0
        else:
            dt = t - self._t_press
            if not dt > 0.0:
                if dt < -self._reset_gap:
                    self._lp_static.reset()
                    self._lp_diff.reset()
                    restarted = True
                    dt = 0.0
                else:
                    self._reject("pressure_dt")
                    return None
            elif dt > self._reset_gap:
                self._lp_static.reset()
                self._lp_diff.reset()
        self._t_press = t
        tc = s.temperature_c
        if tc is not None and not math.isfinite(tc):
            tc = None
        if self._temp_press and tc is not None:
            ps -= self._temp.static_bias(tc)
            if dp is not None:
                dp -= self._temp.diff_bias(tc)
        ps_f = self._lp_static(ps, dt)
        h = air_data.baro_altitude(ps_f, ad.qnh_pa)
        if ad.density_temperature == "sample":
            temp_c = tc if tc is not None and -80.0 < tc < 80.0 else ad.default_temperature_c
        else:
            # ISA at the pressure altitude (+ the day's offset): the sample's
            # temperature is the baro die on a heated board, not the air
            hp = h if ad.qnh_pa == air_data.P0_PA else air_data.baro_altitude(ps_f)
            temp_c = air_data.T0_K - 273.15 - air_data.LAPSE_K_PER_M * hp + ad.isa_offset_c
        rho = air_data.density(ps_f, temp_c)
        qd = va = va_sd = NAN
        if dp is not None:
            qd = ad.diff_scale * (self._lp_diff(dp, dt) - ad.diff_offset_pa)
            va = air_data.airspeed(qd, rho)
            if va > ad.max_airspeed_mps:
                self._reject("airspeed_range")
                va = NAN
            else:
                va_sd = air_data.airspeed_sd(ad.diff_noise_pa * ad.diff_scale, rho, va, ad.min_airspeed_mps)
                self.tas_mps, self.tas_sd_mps, self.t_tas = va, va_sd, t
                if not self.airspeed_measured and not self._pitot_veto:
                    self._event(notice("source", "airspeed from the differential-pressure sensor"))
                    self.airspeed_measured = True
        return _tuple_new(AirData, (t, dt, restarted, ps_f, h, temp_c, rho, qd, va, va_sd))

    def airspeed_fresh(self, t: float) -> bool:
        """Whether a measured airspeed is current at ``t`` (a valid reading
        within ``air_data.airspeed_timeout_s``); reports the sensor going
        silent once. Updates :attr:`airspeed_measured`."""
        tv = self.t_tas
        if self.airspeed_measured and tv is not None and t - tv > self.cfg.air_data.airspeed_timeout_s:
            self.airspeed_measured = False
            self._event(warning("source", "airspeed sensor silent: airspeed from the wind triangle"))
        return self.airspeed_measured

    def set_airspeed_usable(self, usable: bool, reason: str = "") -> None:
        """A pitot-health monitor's verdict: while not usable the readings
        still arrive in :class:`AirData` (to watch the sensor recover) but
        :attr:`airspeed_measured` stays False, so no estimator fuses them."""
        if not usable and not self._pitot_veto:
            self._pitot_veto = reason or "airspeed sensor not usable"
            self.airspeed_measured = False
            self._event(warning("source", f"airspeed sensor dropped: {self._pitot_veto}"))
        elif usable and self._pitot_veto:
            self._pitot_veto = ""
            self._event(notice("source", "airspeed sensor usable again"))

    def triangle_valid(self) -> bool:
        """Whether the no-sideslip wind triangle describes the vehicle now:
        the air-relative velocity along the nose holds for a wing in flight,
        not for a multirotor, nor for a wing below a flying airspeed (on the
        ground, taxiing, a quadplane hovering: prop wash and pitot noise read
        a few m/s in any direction, and the triangle then makes a wind of
        several m/s out of nothing). Without an airspeed sensor a wing is
        taken to fly."""
        if not self.fixed_wing:
            return False
        if self.airspeed_measured:
            return self.tas_mps >= self.cfg.navigation.min_triangle_airspeed_mps
        return True

    # -------------------------------------------------------------- GPS
    def gps(self, fix: GpsFix) -> Optional[GpsInput]:
        """Check one GPS fix and attach its accuracies; ``None`` when it was
        rejected (counted)."""
        if fix.boot != self._boot:
            self._check_boot(fix.boot)
        nc = self.cfg.navigation
        t = fix.time_s
        vals = (t, fix.lat_deg, fix.lon_deg, fix.alt_m, fix.groundspeed_mps, fix.course_rad)
        if not all(isinstance(v, (int, float)) and math.isfinite(v) for v in vals):
            self._reject("gps_invalid")
            return None
        if fix.fix_type < nc.min_fix_type:
            self._reject("gps_nofix")
            return None
        if abs(fix.lat_deg) > 90.0 or abs(fix.lon_deg) > 180.0 or not (0.0 <= fix.groundspeed_mps <= nc.max_groundspeed_mps):
            self._reject("gps_invalid")
            return None
        h_acc = fix.h_acc_m
        if h_acc is not None and (not math.isfinite(h_acc) or h_acc > nc.max_h_acc_m):
            self._reject("gps_accuracy")
            return None
        restarted = False
        tp = self._t_gps
        if tp is not None and t <= tp:
            if t < tp - self._reset_gap:
                restarted = True  # clock restarted without a boot change
                tp = None
            else:
                self._reject("gps_stale")
                return None
        self._t_gps = t
        sd_pos = max(h_acc, 0.3) if h_acc is not None else nc.gps_position_noise_m
        va = fix.vel_acc_mps
        sd_v = max(va, 0.05) if va is not None and math.isfinite(va) else nc.gps_speed_noise_mps
        vacc = fix.v_acc_m
        sd_alt = max(vacc if vacc is not None and math.isfinite(vacc) else self.cfg.altitude.gps_alt_noise_m, 0.3)
        gs, chi = fix.groundspeed_mps, fix.course_rad
        return GpsInput(fix, gs * math.cos(chi), gs * math.sin(chi), sd_pos, sd_v, sd_alt,
                        t - tp if tp is not None else 0.0, restarted)
