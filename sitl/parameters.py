"""Every number of the simulator, in one place, with where it comes from.

Units are SI and radians unless a name says otherwise (``_mg`` milli-g,
``_dps`` degrees per second, ``_mbar``, ``_mgauss``...). Datasheet-quoted
numbers keep the datasheet's unit in the name and are converted where used,
so the trace back to the datasheet stays visible.

Sources cited below:

* [BM] R. Beard, T. McLain, *Small Unmanned Aircraft: Theory and Practice*,
  Princeton 2012: ch. 3 (equations of motion), ch. 4 (forces, moments,
  Dryden turbulence table 4.1), ch. 6 (successive loop closure), ch. 7
  (sensor models, GPS Gauss-Markov), ch. 10 (path following), appendix E
  (Zagi flying-wing coefficients).
* [PAPER] Guo et al., Control and Decision 35(10) 2020 (docs/estimator.md §13): 15 kg
  high-aspect-ratio flying wing, 12-20 m/s, the sensor set, the mission.
* [MPU6050] InvenSense MPU-6000/MPU-6050 Product Specification rev. 3.4,
  tables 6.1 (gyro) and 6.2 (accelerometer).
* [LSM303D] ST LSM303D datasheet DocID023312 rev. 3, table 3.
* [MS5611] TE/MEAS MS5611-01BA03 datasheet, "Performance specifications".
* [MPXV7002] NXP MPXV7002 datasheet rev. 3, operating characteristics.
* [M8N] u-blox NEO-M8 data sheet UBX-15031086, table "GNSS performance".
* [AP] ArduPilot behaviour (libraries/AP_InertialSensor, AP_Compass,
  AP_Airspeed, AP_GPS, GCS_MAVLink), i.e. what the autopilot has already
  removed before RAW_IMU leaves it.
* [ISA] ICAO standard atmosphere (Doc 7488), troposphere.
* [WMM] World Magnetic Model 2025 via the pygeomag package; its stated
  uncertainty (NOAA/BGS WMM2025 report, table of error budgets): declination
  ~0.4°, inclination ~0.2°, total intensity ~150 nT (0.3 %) globally, with
  crustal anomalies of several degrees and several per cent locally.
* [UBX] u-blox 8 / M8 receiver description UBX-13003221 (NAV-PVT hAcc, vAcc,
  sAcc: the receiver's own "accuracy estimates").

"Residual" means what is left after ArduPilot's own calibration (6-point
accelerometer calibration on the bench, gyro bias at boot, compass
calibration, airspeed zero at boot). The per-unit residuals are *drawn* from
the seed (``SensorUnit.draw``) with the spreads given here, so different
seeds are different airframes, while a test can build a unit by hand.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

G0 = 9.80665
"""Standard gravity, m/s² (also ArduPilot's GRAVITY_MSS, used for mG)."""

DEG = math.pi / 180.0
RHO0 = 1.225
"""ISA sea-level density, kg/m³: where equivalent and true airspeed agree [ISA]."""


# ---------------------------------------------------------------------------
# aircraft
# ---------------------------------------------------------------------------
@dataclass(frozen=True)
class AircraftParams:
    """A 15 kg, 5 m span flying wing [PAPER], coefficients from the Zagi flying
    wing of [BM] appendix E.2 where they are non-dimensional and transfer to
    the bigger wing, re-derived where the aspect ratio changes them."""

    mass: float = 15.0
    """kg [PAPER]."""
    span: float = 5.0
    """m; chosen: aspect ratio 10 is typical of 5-6 m solar wings (e.g.
    AtlantikSolar 5.65 m, AR 18; Sky-Sailor 3.2 m, AR 13) while keeping the
    flying-wing chord needed for pitch stability."""
    chord: float = 0.5
    """Mean aerodynamic chord, m (S = b c)."""
    oswald: float = 0.9
    """Oswald efficiency [BM] Zagi value."""
    jx: float = 25.0
    """Roll inertia kg m²: m b²/12 = 31 for mass spread uniformly along the
    span (solar cells, spar, batteries in the wing), reduced to 80 % for a
    central pod."""
    jy: float = 1.5
    """Pitch inertia kg m²: chordwise distribution m c²/12 = 0.3 plus pod and
    battery fore and aft of the CG (estimate)."""
    jz: float = 26.5
    """Yaw inertia kg m² ≈ jx + jy (thin plate)."""
    jxz: float = 0.0
    """Product of inertia; symmetric, principal axes ≈ body axes."""
    # longitudinal
    cl0: float = 0.20
    """Lift at zero alpha: a reflexed cambered section (Zagi 0.09 is a thin
    flat wing; solar-wing sections like SD7037/MH45 have ~0.2-0.3)."""
    cl_alpha: float = 5.15
    """1/rad: Helmbold/Polhamus finite wing 2πA/(2+√(A²+4)) for A = 10."""
    cl_q: float = 2.8932
    """[BM] Zagi."""
    cl_de: float = 0.2724
    """[BM] Zagi (elevon deflection)."""
    cd_p: float = 0.020
    """Parasitic drag: [BM] Zagi 0.0254 lowered for a clean glider-class
    wing; gives L/D ≈ 15 at cruise, the class of published solar UAVs."""
    cd_q: float = 0.0
    cd_de: float = 0.030
    """[BM] Zagi 0.3045 is per rad of a crude elevon; 0.03 keeps trim drag small."""
    cm0: float = 0.010
    """Reflex: small positive zero-lift moment so the tailless wing trims at
    cruise lift with near-zero elevon (flying-wing design practice)."""
    cm_alpha: float = -0.50
    """1/rad: static margin Cmα/CLα ≈ 10 % MAC (Zagi: -0.5675)."""
    cm_q: float = -1.399
    """[BM] Zagi."""
    cm_de: float = -0.3254
    """[BM] Zagi."""
    stall_alpha0: float = 0.24
    """rad, 14°: blending point of the [BM] eq 4.9 stall model."""
    stall_m: float = 50.0
    """[BM] Zagi transition rate."""
    # lateral
    cy0: float = 0.0
    cy_beta: float = -0.10
    """Winglet fins: a little more side force than the bare Zagi (-0.07)."""
    cy_p: float = 0.0
    cy_r: float = 0.0
    cy_da: float = 0.0
    cl_beta: float = -0.05
    """Dihedral effect (Zagi -0.029); some polyhedral is usual on solar wings."""
    cl_p: float = -0.50
    """Roll damping: strip theory with elliptic loading gives -CLα/8 = -0.64;
    the Zagi's ratio Clp/CLα = -0.09 gives -0.47; -0.5 between them."""
    cl_r: float = 0.10
    """≈ CL/4 at cruise CL 0.4 (strip theory)."""
    cl_da: float = 0.17
    """[BM] Zagi 0.1682."""
    cn0: float = 0.0
    cn_beta: float = 0.06
    """Weathercock stability from the wingtip fins solar flying wings carry
    (bare Zagi 0.0004 is near neutral; 0.06 keeps turn-entry sideslip < 10°)."""
    cn_p: float = -0.05
    """≈ -CL/8 (strip theory)."""
    cn_r: float = -0.04
    """Yaw damping from profile drag and fins (estimate)."""
    cn_da: float = -0.004
    """Adverse yaw of elevons (Zagi -0.0033)."""
    # propeller, [BM] 2012 eq 4.17: T = ½ ρ S_prop C_prop ((k_motor δt)² − Va²)
    s_prop: float = 0.2
    """m², a 0.5 m propeller disc."""
    c_prop: float = 1.0
    k_motor: float = 26.0
    """m/s: sized so full throttle gives ~48 N at 16 m/s, i.e. a 2.5 m/s
    climb with margin; cruise (≈10 N) at ~70 % throttle."""
    k_tp: float = 0.0
    k_omega: float = 0.0
    """Propeller torque neglected ([BM] Zagi values are 0)."""
    elevon_max: float = 25 * DEG
    """Elevon travel, rad (both pitch and roll use)."""

    @property
    def wing_area(self) -> float:
        return self.span * self.chord

    @property
    def aspect_ratio(self) -> float:
        return self.span ** 2 / self.wing_area


# ---------------------------------------------------------------------------
# atmosphere and wind
# ---------------------------------------------------------------------------
@dataclass(frozen=True)
class AtmosphereParams:
    """[ISA] troposphere; the day can be warmer than standard and warm up."""

    sea_level_pressure: float = 101325.0
    """Pa [ISA]. The barometric formula below uses the *day's* temperature,
    so a non-zero ``isa_offset_c`` makes true and ISA-pressure altitude differ
    as on a real day."""
    isa_offset_c: float = 0.0
    """Day temperature minus ISA, °C."""
    lapse_rate: float = 0.0065
    """K/m [ISA]."""
    diurnal_rate_c_per_h: float = 2.0
    """Morning warming of the air mass, °C per hour (typical clear-sky
    forenoon figure); makes the air temperature change with time."""
    gas_constant: float = 287.05287
    """J/(kg K), dry air [ISA]."""


TURBULENCE = {
    # [BM] table 4.1 (MIL-F-8785C Dryden), medium altitude (600 m):
    # name: (Lu=Lv, Lw, sigma_u=sigma_v, sigma_w)
    "none": (533.0, 533.0, 0.0, 0.0),
    "light": (533.0, 533.0, 1.5, 1.5),
    "moderate": (533.0, 533.0, 3.0, 3.0),
}


@dataclass(frozen=True)
class WindParams:
    wind_n: float = -2.83
    """Steady wind, m/s, the direction the air moves TOWARDS (north). The
    default is 4 m/s *from* the north-east (045°)."""
    wind_e: float = -2.83
    wind_d: float = 0.0
    turbulence: str = "light"
    """Key of :data:`TURBULENCE`."""
    gust_filter_length: float = 2.5
    """m: gust-penetration lag length, half the span (time constant = this/Va)."""


# ---------------------------------------------------------------------------
# mission and autopilot
# ---------------------------------------------------------------------------
@dataclass(frozen=True)
class MissionParams:
    """The paper's mission [PAPER §3]: start at 500 m, climb to 600 m, cruise
    legs, a loiter orbit, descend. Fixed schedule so faults can be placed in
    a phase: climb lasts max(``climb_min_s``, ``climb_fraction`` D); the rest
    is split ``cruise_share`` / ``loiter_share`` / the remainder (descent)."""

    duration_s: float = 1200.0
    home_lat_deg: float = 34.03
    """Default site: near Xi'an (Guanzhong plain), where the paper's group
    flies; any site works, the WMM field follows it."""
    home_lon_deg: float = 108.76
    start_alt_m: float = 500.0
    """MSL [PAPER]."""
    cruise_alt_m: float = 600.0
    """MSL [PAPER]."""
    end_alt_m: float = 500.0
    airspeed: float = 16.0
    """Commanded airspeed m/s, middle of the paper's 12-20 m/s."""
    start_course_deg: float = 0.0
    climb_min_s: float = 50.0
    climb_fraction: float = 0.10
    cruise_share: float = 0.4
    loiter_share: float = 0.4
    max_climb_rate: float = 2.5
    max_sink_rate: float = 2.5
    loiter_radius: float = 200.0
    """m [PAPER] (orbit)."""
    loiter_clockwise: bool = True
    epoch_unix_s: float = 1750000000.0
    """Boot time as UNIX time (2025-06-15 15:06:40 UTC): fixed, so the same
    seed gives the same tlog bytes; also the WMM date."""


@dataclass(frozen=True)
class MagneticFieldParams:
    """The Earth field at the site is the WMM plus a local deviation drawn
    once per seed: crustal anomalies (and the model's own error) that no
    estimator using the WMM can know [WMM]. Each deviation has a random
    sign and a magnitude uniform in [0.5, 1.5] × its scale, so every seed
    deviates noticeably and none absurdly. Zero scales give the WMM exactly
    (``mavekf-sitl --no-field-anomaly``)."""

    declination_deg: float = 1.0
    """Scale of the declination deviation, deg (WMM 1σ ~0.4° globally,
    more near anomalies; 1° is a modest local anomaly)."""
    inclination_deg: float = 1.0
    """Scale of the inclination deviation, deg."""
    intensity: float = 0.03
    """Scale of the relative total-intensity deviation (3 %: ~1500 nT at
    50000 nT, a moderate crustal anomaly)."""


@dataclass(frozen=True)
class AutopilotGains:
    """Successive loop closure [BM] ch. 6, gains from its design rules for
    this airframe at 16 m/s (a_φ1 ≈ 5.8, a_φ2 ≈ 12.6, a_θ2 ≈ 62, a_θ3 ≈ -41)."""

    kp_roll: float = 0.8
    kd_roll: float = 0.15
    kp_course: float = 1.0
    ki_course: float = 0.05
    max_bank: float = 30 * DEG
    kp_pitch: float = 1.0
    kd_pitch: float = 0.28
    ki_pitch: float = 0.5
    max_pitch: float = 15 * DEG
    kp_alt: float = 0.2
    """1/s: altitude error -> climb-rate command."""
    kp_climb: float = 0.05
    """rad per m/s: climb-rate error -> pitch command."""
    ki_climb: float = 0.02
    kp_speed: float = 0.08
    ki_speed: float = 0.03
    path_k: float = 0.01
    """1/m straight-line path gain [BM] ch. 10."""
    path_chi_inf: float = 60 * DEG
    orbit_k: float = 2.0
    """Orbit gain [BM] eq. 10.13."""
    roll_slew: float = 15 * DEG
    """rad/s: roll-command rate limit (comfort, like ArduPilot's roll rate limits)."""
    pitch_slew: float = 4 * DEG
    """rad/s: pitch-command rate limit."""
    min_airspeed: float = 12.5
    """m/s: below it the pitch command is lowered (stall protection)."""
    k_underspeed: float = 0.1
    """rad of nose-down per m/s below ``min_airspeed``."""
    climb_accel: float = 0.5
    """m/s²: rate limit of the climb-rate command."""


# ---------------------------------------------------------------------------
# sensors
# ---------------------------------------------------------------------------
@dataclass(frozen=True)
class SensorParams:
    # --- MPU-6050 accelerometer ---
    accel_range_g: float = 16.0
    """±16 g full scale, the range ArduPilot configures [MPU6050] [AP]."""
    accel_noise_ug_rthz: float = 400.0
    """Noise power spectral density 400 µg/√Hz [MPU6050 table 6.2]."""
    imu_noise_bandwidth_hz: float = 22.0
    """Noise-equivalent bandwidth of ArduPilot's 20 Hz INS filters
    (2-pole, ENBW ≈ 1.11 fc) [AP INS_GYRO_FILTER/INS_ACCEL_FILTER defaults]."""
    ins_filter_hz: float = 20.0
    """Cut-off of those filters, Hz, whose delay the motion in the IMU messages
    also has: a 2-pole Butterworth passes the 0-5 Hz of flight √2/(2π fc) late
    (11.3 ms), so RAW_IMU describes the motion of that long before its
    time_usec [AP AP_InertialSensor::get_gyro is the filtered rate]. 0: none."""
    board_trim_deg: tuple = (0.0, 0.0)
    """Roll, pitch of the IMU board on the airframe, deg: what ArduPilot's
    level calibration measures and keeps as AHRS_TRIM_X/Y (rad, answered to
    PARAM_REQUEST_READ). The IMU and compass readings are in the board's axes
    (the body's vectors turned by the transpose of that Z-Y-X rotation); the
    truth and the attitude an ArduPilot reports stay the body's [AP AP_AHRS
    update_trig, _rotation_autopilot_body_to_vehicle_body]."""
    compass_read_hz: float = 10.0
    """ArduPilot reads its compass at 10 Hz (update_compass in the Plane and
    Copter schedulers): each read is the mean of the driver's samples since
    the previous one, and every IMU message carries the newest [AP]."""
    accel_vibration_mps2: float = 0.15
    """1σ airframe/propeller vibration left after the 20 Hz filter, m/s²
    (assumption: a quiet electric pusher; ArduPilot calls <3 m/s² VIBE good)."""
    accel_residual_offset_mg: float = 3.0
    """1σ per-axis offset left after the 6-point calibration (fit residual
    of ArduPilot's accel calibration, a few mG) [AP]. The turn-on bias of
    ±50/±50/±80 mg [MPU6050] is what the calibration removed."""
    accel_tempco_mg_per_c: tuple = (0.14, 0.14, 0.24)
    """1σ per-axis bias slope: zero-g change ±35 mg (x, y) and ±60 mg (z)
    over -40..85 °C [MPU6050] = 0.28/0.48 mg/°C worst case; 1σ = half."""
    accel_residual_scale: float = 0.002
    """1σ scale error after calibration [AP] (datasheet ±3 % before)."""
    accel_cal_temp_c: float = 25.0
    """Bench temperature at accelerometer calibration."""
    # --- MPU-6050 gyro ---
    gyro_range_dps: float = 2000.0
    """±2000 °/s full scale [MPU6050] [AP]."""
    gyro_noise_dps_rthz: float = 0.005
    """Rate noise spectral density 0.005 °/s/√Hz [MPU6050 table 6.1]."""
    gyro_bootcal_residual_dps: float = 0.01
    """1σ error of ArduPilot's boot-time gyro calibration (its convergence
    threshold) [AP]."""
    gyro_tempco_dps_per_c: float = 0.03
    """1σ per-axis zero-rate-output slope. Worst case ±20 °/s over
    -40..85 °C = 0.16 °/s/°C [MPU6050]; typical units are ~5× better."""
    gyro_bias_walk_dps_per_rth: float = 0.002
    """Bias random walk, °/s per √s: the in-run drift with time (typical
    MEMS of this class, not in the datasheet; ~0.1 °/s per hour√)."""
    gyro_scale_error: float = 0.01
    """1σ per-axis scale error; ±3 % tolerance [MPU6050], ArduPilot does not
    calibrate gyro scale."""
    # --- IMU die temperature ---
    imu_self_heating_c: float = 12.0
    """Die above ambient in an enclosed autopilot (typical Pixhawk-class)."""
    imu_thermal_tau_s: float = 300.0
    """Thermal time constant of board + enclosure (estimate)."""
    temp_sensor_noise_c: float = 0.05
    # --- LSM303D magnetometer (wingtip, after ArduPilot's orientation and offsets) ---
    mag_range_gauss: float = 12.0
    """±12 gauss full scale [LSM303D]; ArduPilot uses ±2 gauss (0.080 mgauss/LSB)."""
    mag_noise_mgauss: float = 5.0
    """RMS noise, mgauss [LSM303D] (high-resolution mode, ±2 gauss)."""
    mag_residual_hard_mgauss: float = 5.0
    """1σ per-axis offset left after compass calibration (fit residual) [AP]."""
    mag_residual_soft: float = 0.01
    """1σ of the residual soft-iron matrix entries (I + E) [AP]."""
    # --- MS5611 static pressure ---
    baro_noise_mbar: float = 0.027
    """RMS resolution at OSR 1024 [MS5611], the OSR ArduPilot uses [AP]."""
    baro_bias_mbar: float = 0.75
    """1σ absolute offset; ±1.5 mbar absolute accuracy [MS5611] taken as 2σ."""
    baro_tempco_mbar_per_c: float = 0.01
    """1σ residual slope after the chip's own 2nd-order compensation
    (≈ ±0.5 mbar over 50 °C [MS5611 error band])."""
    baro_temp_offset_c: float = 0.8
    """1σ MS5611 temperature-reading error ±0.8 °C [MS5611]."""
    baro_self_heating_c: float = 8.0
    """The baro sits on the same board: its die reads above ambient."""
    # --- MPXV7002 differential pressure ---
    diff_noise_pa: float = 1.5
    """1σ: 1 V/kPa [MPXV7002] read by a 12-bit 3.3 V ADC is 0.8 Pa/LSB;
    ≈2 LSB noise."""
    diff_offset_pa: float = 1.0
    """1σ residual after ArduPilot's zero-airspeed calibration at boot [AP]."""
    diff_tempco_pa_per_c: float = 0.5
    """1σ offset drift: ±2.5 % VFSS (±100 Pa) over 0-85 °C [MPXV7002] is
    1.2 Pa/°C worst case."""
    diff_range_pa: float = 2000.0
    """±2 kPa [MPXV7002]."""
    arspd_ratio: float = 1.9936
    """ArduPilot's ARSPD_RATIO, its default [AP]: the probe and its tubing
    deliver Δp = EAS² / ratio (EAS = Va·√(ρ/ρ0), ρ0 = 1.225 kg/m³), the
    autopilot reports that Δp in SCALED_PRESSURE.press_diff and flies on
    EAS = √(ratio·Δp). A lossless probe would be 2/ρ0 = 1.633; real probes
    lose some of the dynamic pressure, which the larger ratio gives back."""
    # --- NEO-M8N GPS ---
    gps_rate_hz: float = 5.0
    """Navigation update rate, ArduPilot's default for u-blox [AP] [M8N]."""
    gps_cep_m: float = 2.5
    """Horizontal CEP [M8N]; per-axis 1σ = CEP/1.1774."""
    gps_vert_factor: float = 1.7
    """Vertical/horizontal error ratio (geometry; no datasheet figure)."""
    gps_tau_s: float = 1100.0
    """Gauss-Markov correlation time, 1/k_GPS [BM] §7.5."""
    gps_white_m: float = 0.3
    """Fix-to-fix jitter on top of the slow error (receiver noise)."""
    gps_vel_noise: float = 0.1
    """1σ per-axis velocity noise m/s; 0.05 m/s (50 %) [M8N] in open sky,
    doubled for an aircraft."""
    gps_vel_noise_d: float = 0.15
    gps_antenna_m: tuple = (0.0, 0.0, 0.0)
    """The GPS antenna from the IMU, m, body axes (x forward, y right, z
    down): a fix is that point's position and velocity, ``p + R r`` and
    ``v + R (ω × r)``; ArduPilot keeps it as GPS_POS1_X/Y/Z (answered to
    PARAM_REQUEST_READ) [AP AP_GPS antenna offset]. 0: at the IMU."""
    gps_lag_s: float = 0.12
    """Age of the solution when GPS_RAW_INT leaves the autopilot: the fix
    describes the vehicle this long before its ``time_usec`` (the arrival
    time), and nothing in the message says so, as in ArduPilot. 0.12 s is
    what ArduPilot itself budgets for u-blox 7/M8 receivers
    (AP_GPS_UBLOX::get_lag, "based on flight logs ... about 120ms lag");
    real u-blox receivers lag 0.1-0.2 s, ArduPilot's own SITL ~0.08 s.
    ``mavekf-sitl --gps-lag S`` (0 = none). A whole number of physics steps."""
    # --- the receiver's accuracy figures (h_acc, v_acc, vel_acc) ---
    # Not the true error σ: the receiver's own estimate [UBX], which is
    # optimistic for position (multipath and the slow error are not in its
    # model), follows its internal filter with a lag, and is reported in
    # coarse steps. The estimator must not be able to read the simulator's σ.
    gps_acc_pos_ratio: tuple = (0.5, 0.9)
    """Reported/true position accuracy, drawn uniformly per seed: optimistic."""
    gps_acc_vel_ratio: tuple = (0.7, 1.5)
    """Reported/true speed accuracy, drawn uniformly per seed (either side:
    receivers' sAcc is often pessimistic in open sky)."""
    gps_acc_wander: float = 0.15
    """Relative 1σ of the slow wander of the estimates (satellite geometry
    changes the receiver's figure, not our true error)."""
    gps_acc_wander_tau_s: float = 60.0
    gps_acc_lag_s: float = 3.0
    """First-order lag of the reported figures behind their target."""
    gps_acc_reacquire: float = 3.0
    """Right after reacquiring a lost fix the receiver reports this many
    times its steady figure, decaying with ``gps_acc_lag_s``."""
    gps_acc_step_m: float = 0.1
    """Reporting step of h_acc / v_acc, m."""
    gps_vel_acc_step_mps: float = 0.05
    """Reporting step of vel_acc, m/s."""
    gps_hdop: float = 0.9
    gps_vdop: float = 1.3
    gps_satellites: int = 15


@dataclass(frozen=True)
class SimParams:
    aircraft: AircraftParams = field(default_factory=AircraftParams)
    atmosphere: AtmosphereParams = field(default_factory=AtmosphereParams)
    wind: WindParams = field(default_factory=WindParams)
    mission: MissionParams = field(default_factory=MissionParams)
    gains: AutopilotGains = field(default_factory=AutopilotGains)
    sensors: SensorParams = field(default_factory=SensorParams)
    geomag: MagneticFieldParams = field(default_factory=MagneticFieldParams)
    physics_rate_hz: float = 100.0
    """RK4 rate; IMU samples between steps are interpolated."""
    ideal_sensors: bool = False
    """Tests only: no noise, no bias, no scale error (quantisation stays)."""

    def with_(self, **kw) -> "SimParams":
        return replace(self, **kw)
