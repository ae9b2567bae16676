"""Every tuning value of the estimators, in one TOML-loadable dataclass tree.

Reference: Guo, Zhou, Zhu, Bai, "State estimation of low-cost flight controller
of solar-powered UAV based on EKF algorithms", Control and Decision 35(10),
2020 (the equations as implemented: ``docs/estimator.md``), and Beard & McLain, *Small
Unmanned Aircraft*, ch. 8.

Load with :func:`mavekf.config.from_dict` (or ``load_toml``); a TOML file only
needs the values it changes, e.g.::

    [attitude]
    accel_noise_mps2 = 0.8

Units are in the field names or docstrings. Defaults suit the paper's sensor
set (MPU-6050, LSM303D, MS5611, MPXV7002, NEO-M8N) on a 12-20 m/s flying wing.

**Process noise convention** (docs/estimator.md §2): every ``*_psd`` value
is the power spectral density of a *continuous* white noise driving the state
derivative, so the discrete covariance grows by ``Q·dt`` per step
(``P ← Ad P Adᵀ + Q dt``). Its unit is (state unit)²/s. This is independent of
the IMU rate: the same values work at 50 Hz and at 1 kHz.

**Measurement noise** values are one standard deviation of one sample (R =
σ²), in the measurement's unit.

**Gates** are chi-square thresholds on the normalised innovation squared of a
*scalar* update, ``y²/S`` (1 degree of freedom): 9 ≈ 3σ, 16 = 4σ, 25 = 5σ.
A rejected measurement is counted in ``EstimatorHealth.rejected``; rejection
at every update for a stage's ``divergence_time_s`` (or a covariance above the
stage's ``max_sd``) resets the stage and reports it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Optional

from ..constants import G0  # noqa: F401 (re-exported: settings.G0 is imported by the estimators)

ESTIMATOR_KINDS = ("cascade", "ins", "vgo")


@dataclass
class PrefilterConfig:
    """First-order low-pass prefilters applied before the filters (paper §2,
    Algorithm 1). A cutoff of 0 disables that filter."""

    gyro_cutoff_hz: float = 20.0
    """Body-rate low-pass cutoff, Hz. 20 Hz removes wing vibration but keeps
    the 1-3 Hz attitude dynamics of a 15 kg wing with little phase lag."""
    static_cutoff_hz: float = 2.0
    """Static-pressure low-pass cutoff, Hz (MS5611 noise ~1-3 Pa rms)."""
    diff_cutoff_hz: float = 2.0
    """Differential-pressure low-pass cutoff, Hz (MPXV7002 noise, gusts)."""


@dataclass
class AttitudeConfig:
    """Stage 1: roll and pitch from gyro prediction and accelerometer correction."""

    process_psd_rad2ps: float = 1.0e-5
    """PSD of the roll and pitch process noise, rad²/s (σ ≈ 0.18 °/√s): gyro
    noise (MPU-6050 ~0.005 °/s/√Hz, negligible) plus residual gyro bias and
    scale error, which dominate."""
    accel_noise_mps2: float = 0.5
    """White accelerometer noise per axis and sample, m/s² (1σ): airframe
    vibration after the sensor's filter (the MPU-6050's own ~400 µg/√Hz is
    negligible)."""
    accel_fusion_period_s: float = 0.02
    """The accelerometer is fused once per this much IMU data, as the mean of
    the samples in it (the white part of :attr:`accel_noise_mps2` shrinking
    with their number; the model-error PSD term ``psd / dt`` is already the
    mean's): a 100 Hz IMU is fused at 50 Hz, a 50 Hz one at every sample,
    the window closing at the sample nearest this duration. The roll/pitch
    and heading predictions, the magnetometer and stage 3's inputs still run
    at every sample. The tilt the accelerometer carries changes on the
    filter's ~15 s crossover, not in 10 ms, so the information is the same
    and the updates at a 100 Hz IMU cost a sixth less (24 → 20 µs per sample
    here); ArduPilot's EKF3 (``EKF_TARGET_DT``) and PX4's EKF2
    (``EKF2_PREDICT_US``) likewise run their filters below a fast IMU's rate.
    0 fuses every sample."""
    model_error_psd_m2ps3: float = 0.2
    """PSD of the steady-flight model error, (m/s²)²·s: unmodelled
    accelerations (gusts, turn entry, speed changes) of σ ≈ 0.5 m/s² for a
    15 kg wing in light turbulence, correlated over τ ≈ 0.4 s, as the
    white-noise equivalent ``2 σ² τ``. Per sample it adds ``psd / dt``
    (≈ 20 (m/s²)² at 100 Hz): a correlated error must not be weighted like
    independent samples, or the filter follows every gust (and its σ is
    too small). Gives a roll/pitch crossover of ~15 s against the gyro."""
    turn_model_error: float = 0.0
    """Extension (docs/estimator.md §14): the fraction of the
    modelled centripetal acceleration ``|ω × v_b|`` that is uncertain (the
    airspeed scale, α ≠ θ, sideslip, turn entry faster than the GPS residual
    follows), as a model-error σ that grows with the manoeuvre; it enters the
    measurement noise as a PSD over ``model_error_time_s``. 0 = the paper's
    fixed R. Off by default: with the GPS residual (below) it measured no
    better on the ArduPlane SITL flight nor on the simulated mission
    (docs/RESULTS.md, "Stage 1 in manoeuvres: each setting alone")."""
    velocity_direction_sd_rad: float = 0.12
    """Extension (docs/estimator.md §14.2): the steady model takes the air
    velocity along ``[cosθ, 0, sinθ]``; its true direction in body axes (α,
    β) is uncertain by about this much (α − θ of 5-9° in a steep bank,
    sideslip at roll entry). ``ω × δv`` with ``δv = Va [0, δβ, δα]`` is
    ``Va [q δα − r δβ, −p δα, p δβ]``: a model error that appears the instant
    the rates do, before the GPS residual (~0.5 s behind) can follow. Enters
    R per axis as a PSD over ``model_error_time_s``. 0 = off."""
    model_error_time_s: float = 0.4
    """Correlation time of the manoeuvre part of the model error, s (the
    ~0.4 s of ``model_error_psd_m2ps3``)."""
    manoeuvre_compensation: bool = True
    """Extension: the residual inertial acceleration from GPS velocity
    differences (``mavekf.estimation.manoeuvre``) is added to the
    accelerometer's expectation; False = the paper's steady-flight model."""
    gps_delay_s: float = 0.1
    """Receiver delay, s: a GPS velocity describes the vehicle this long
    before the fix's time stamp (u-blox M8 ~0.1 s; ArduPilot's GPS_DELAY_MS
    is the same idea). Used to line up the GPS velocity differences with the
    model's integrated acceleration."""
    manoeuvre_heading_sd_rad: float = 0.1
    """Least heading σ assumed when the GPS acceleration is turned into
    heading axes: in a steep bank the magnetometer heading is only as good
    as the tilt that compensates it, and stage 2's own σ does not know that
    (measured: 4° of yaw error in a synthetic 70° bank). The residual's
    error |a| σ_ψ then sends a 27 m/s² turn's residual to stage 1 shrunk and
    with its noise, not as a tilt."""
    gps_tilt_reference: bool = True
    """Extension (docs/estimator.md §14.2, ArduPilot's DCM does the same): at
    each GPS fix the *measured* specific force, turned into heading axes with
    the estimated roll and pitch and averaged over the fix interval, is
    compared with the GPS velocity change over the same interval (the
    horizontal specific force is the horizontal inertial acceleration). A
    tilt error turns g into the horizontal, so this is a tilt measurement
    whose error is GPS velocity noise, not the steady-flight model's: gusts,
    turns and speed changes are in both sides. False = the accelerometer
    against the steady-flight model (plus the residual) alone."""
    gps_tilt_heading_sd_rad: float = 0.02
    """Least heading σ in the tilt reference's noise: the GPS acceleration is
    turned into heading axes with stage 2's heading, so a heading error σ_ψ
    is an error |a_H| σ_ψ across the acceleration (0.4 m/s² in a 65° bank at
    0.02 rad)."""
    gps_tilt_bias_max_rate_rps: float = 0.2
    """The gyro-bias integral learns from the tilt reference's corrections only
    below this body rate: in a turn the reference is only as good as stage 2's
    heading (|a| σ_ψ), an error that stays for the whole turn and would be
    learnt as a bias (on the ArduPlane SITL flight, learning in its 65° loiters
    too: roll 0.57° / yaw 1.71° RMS instead of 0.49° / 1.28°)."""
    gps_lag_sd_s: float = 0.04
    """1σ of the GPS lag, s (the INS's ``gps_delay_sd_s``): a velocity
    misplaced in time by it makes a velocity difference wrong by the jerk
    times it; in the tilt reference's noise."""
    residual_time_constant_s: float = 0.5
    """Low-pass of the GPS residual acceleration, s: a velocity difference
    over 0.2 s carries 2σ_v²/Δt² of noise (σ_v 0.15 m/s: 1 m/s² per axis)."""
    bias_max_manoeuvre_ratio: float = 3.0
    """Gyro-bias learning pauses while the manoeuvre's share of the
    accelerometer noise exceeds this multiple of the steady share (the tilt
    reference is then not trusted), besides above ``gyro_bias_max_rate_rps``."""
    pitch_rate_penalty: float = 50.0
    """τ of eq 26 as ``R_x = R_x0 + τ |q|``; unit (m/s²)²·s/rad. At q = 0.2
    rad/s it adds 10 (m/s²)² to the x axis (+50 % at 100 Hz)."""
    gate_chi2: float = 25.0
    """Innovation gate per accelerometer axis (chi-square, 1 dof)."""
    motion_bandwidth_hz: float = 3.0
    """Highest frequency of the airframe's rotational motion, Hz (the
    paper's 15 kg wing: 1-3 Hz). Gyro samples further apart than the
    Nyquist interval 1/(2 f_b) do not resolve the motion: the integration
    of the sampled rates then carries the discretisation variance
    (|Δω| dt)²/12 per step, weighted by min(1, (2 f_b dt)²) (see
    ``CascadedEKF.update_imu``)."""
    initial_sd_rad: float = 0.1
    """Roll and pitch σ right after the accelerometer alignment, rad."""
    gyro_bias_time_constant_s: float = 30.0
    """Extension: the residual gyro bias is learnt as the integral of the
    stage 1 and 2 corrections mapped to body rates (the integral term of a
    Mahony-style complementary filter; a constant bias makes the
    accelerometer/magnetometer correct the same way every step), with this
    time constant; 0 disables it (the paper's filter). MEMS gyro bias drifts
    with temperature (0.03 °/s/°C: a descent warms the die by degrees) and
    the paper's filter keeps bias × crossover (~15 s) of roll/pitch error:
    0.3 °/s is 4.5°. 30 s follows that drift within a minute or two; it was
    100 s while the turn-entry model error leaked into the integral, which
    the manoeuvre reference and the pause below now keep out
    (docs/estimator.md §14)."""
    gyro_bias_relearn_max_gain: float = 4.0
    """Extension: the bias integral is a scalar Kalman filter's steady state; its
    gain grows while it does not learn (the bias drifts through a long turn:
    ArduPilot SITL's gyro by up to 0.1 °/s in a minute) to (1 + T/τ)/τ after a pause of
    T, at most this multiple of 1/τ (``gyro_bias.GyroBiasLearner.step``); stages 1
    and 2's process PSDs, mostly that residual bias, are scaled by the same variance
    ratio. 1 = the fixed gain 1/τ and the fixed PSDs."""
    gyro_bias_attribution: bool = True
    """Extension (docs/estimator.md §3, gyro bias): a correction is mapped to body rates with the
    geometry at which the error it removes built up, not the geometry at the
    correction. In a 65° bank a body-q bias turns the heading (ψ' = (q sφ + r cφ)/cθ)
    and a body-r bias the pitch (θ' = q cφ − r sφ); stages 1 and 2 remove those errors
    over ~10 s, much of it after the roll-out, where the instant's mapping sends the
    whole heading correction to r and the pitch correction to q. Each stage keeps the
    mean of its mapping over the past, each instant weighted by how much of the error it
    made is still uncorrected (the cross-covariance a Kalman filter with bias states
    would carry: decayed at each correction by the stage's variance ratio).
    ``GyroBiasLearner.accumulate``. False = the instant's mapping."""
    gyro_bias_heading_time_constant_s: float = 100.0
    """Time constant of the part of the bias integral that stage 2's
    corrections drive (the magnetometer, course): its errors (field anomaly,
    soft iron) vary slowly with heading, and a fast integral would turn them
    into a yaw-rate bias. 0 = ``gyro_bias_time_constant_s``."""
    gyro_bias_tempco_span_c: float = 5.0
    """Extension (docs/estimator.md §3, temperature): the bias integral also
    learns how the bias changes with the IMU's temperature (RAW_IMU /
    SCALED_IMU ``temperature``), a slope per axis that the integral's
    corrections teach in proportion to how far the temperature has moved from
    where they started: at this span (°C) from it, the slope learns at half
    the integral's gain. Without temperature coefficients in the
    configuration a MEMS gyro drifts 0.03 °/s per °C and a warming die (the
    sun on the wing, a climb) ramps the bias for minutes, which the integral
    alone trails by slope × warming rate × τ; with the slope the bias follows
    the temperature. A log without IMU temperature is unaffected. 0 = no
    slope (the integral alone)."""
    gyro_bias_tempco_limit_rps_per_c: float = 0.0017
    """Clamp of the learnt slope per axis, rad/s per °C (0.1 °/s/°C, three
    times a low-cost MEMS gyro's specified drift)."""
    gyro_bias_temperature_tau_s: float = 10.0
    """Low-pass of the IMU temperature the slope multiplies (the die's
    temperature moves over minutes; its sensor's noise is 0.05 °C)."""
    gyro_bias_max_rate_rps: float = 0.2
    """The bias is learnt only while |ω| is below this (straight flight and
    gentle turns): in manoeuvres the corrections are dominated by the
    steady-flight model error, not by the bias. Learning also pauses for
    2 × the time constant after a stage (re)initialises or an IMU gap."""
    gyro_bias_limit_rps: float = 0.05
    """Clamp of the learnt gyro bias per axis, rad/s (~3 °/s: MPU-6050
    zero-rate offset over temperature after the autopilot's calibration)."""
    align_samples: int = 10
    """Accelerometer samples averaged for the initial roll/pitch (a reset
    re-aligns from one sample, so the estimate never disappears)."""
    align_tolerance_g: float = 0.3
    """Alignment needs |f| within this of 1 g (a vehicle roughly at rest or
    in steady flight)."""
    align_steady_g: float = 0.1
    """An alignment window in which an axis of the accelerometer moved by
    more than this, peak to peak, is not averaged into a tilt: the vehicle
    accelerated (rocking on its wheels, carried by hand, a gust). A window
    shorter than 0.3 s must also be within half this of the one before.
    0 = off (:class:`~mavekf.estimation.supervision.Aligner`)."""
    align_max_wait_s: float = 3.0
    """Longest wait for a steady window (``align_steady_g``); after it the
    average is taken as it is (a motor's vibration, turbulence)."""
    max_sd_rad: float = 0.6
    """A roll or pitch σ above this (rad) means divergence: reset the stage."""
    beyond_reach_time_s: float = 1.0
    """Where the accelerometer is a tilt sensor (body rates below
    ``gyro_bias_max_rate_rps``, |f| within ``align_tolerance_g`` of g) and shows a
    tilt more than 20° from the state's, beyond what the linearised update bridges,
    at every check for this long, stage 1 is re-aligned from it (counted,
    reported; ``supervision.AttitudeSupervisor.beyond_reach_for``). 0 = off. The
    gate alone misses it: log171's copter lay inverted for 13 s under a state at
    the pitch limit whose accelerometer innovations passed it."""
    divergence_time_s: float = 5.0
    """An accelerometer axis gated at every update for this long re-opens
    the covariance (a soft reset, counted and reported: the state may be
    wrong); a covariance beyond ``max_sd_rad`` re-aligns from the
    accelerometer."""


@dataclass
class HeadingConfig:
    """Stage 2: heading (yaw) from the magnetometer."""

    process_psd_rad2ps: float = 1.0e-5
    """PSD of the yaw process noise, rad²/s."""
    mag_noise_gauss: float = 0.02
    """Magnetometer noise per axis after calibration, gauss (1σ): LSM303D
    noise ~5 mgauss rms plus calibration residuals and wingtip flex."""
    normalise_field: bool = True
    """Scale each magnetometer vector to the intensity of B0 before the
    update, so a wrong intensity or gain error does not bias heading."""
    gate_chi2: float = 25.0
    """Innovation gate per magnetometer axis (chi-square, 1 dof)."""
    initial_sd_rad: float = 0.2
    """Yaw σ right after alignment from the magnetometer, rad."""
    course_initial_sd_rad: float = 0.5
    """Yaw σ when aligned from the GPS course instead (sideslip and wind), rad."""
    max_sd_rad: float = 1.5
    """A yaw σ above this (rad) means the heading is unknown: reset the stage."""
    divergence_time_s: float = 30.0
    """A magnetometer gated at every update for this long re-aligns the
    heading from it (reset, counted, reported), as does a σ beyond
    ``max_sd_rad``. Long, because the gyro
    holds heading to < 1° over 30 s while a local field disturbance (payload
    currents, hangar) can last that long; gaps are handled separately
    (``guards.gap_rate_rps``)."""
    vector_gate_chi2: float = 16.3
    """Joint gate on the three magnetometer axes (chi-square, 3 dof,
    p = 0.001): a disturbed field is rejected as a whole, so the axes it
    happens to leave plausible cannot pull the heading. With the default σ
    a 30° field rotation gives a NIS of ~27."""
    readmit_nis_mean: float = 3.0
    """After the joint gate has refused a sample, the magnetometer is fused
    again only once the running mean of its 3-axis NIS (at the prior) is back
    to at most this: 3 is the mean of a chi-square with 3 dof, i.e. the
    innovations are back to the size the noise model predicts. A field
    disturbance (currents, ferrous payload) is a persistent error: in a turn
    the bank tilts body z towards B, a rotation about body z becomes nearly
    invisible and single samples pass the gate (NIS 4-15 for 1-2 s at 30°
    bank with a 30° disturbance) while each still pulls the heading; their
    mean stays well above 3, that of a clean field (white noise) does not."""
    readmit_time_constant_s: float = 1.0
    """Time constant of that running mean, s: long against the 25 Hz fusion
    rate (it averages ~25 samples), short against a disturbance (seconds)
    so a clean field is back within ~3 s of the disturbance's end."""
    mag_max_rate_hz: float = 25.0
    """Magnetometer samples are fused at most at this rate (0 = every one).
    The heading error budget is dominated by slowly varying calibration
    residuals and airframe fields, not white noise: fusing 100 Hz samples of
    a correlated error with a white-noise R only makes the filter
    overconfident, and costs CPU."""
    mag_timeout_s: float = 2.0
    """No magnetometer sample for this long (three-stage mode): fall back to
    heading from the GPS course and wind triangle until it returns."""
    course_heading_noise_rad: float = 0.05
    """σ added to the course-derived heading measurement (sideslip), rad."""

    hard_iron_initial_sd_gauss: float = 0.0
    """Extension, off by default (:mod:`~mavekf.estimation.hard_iron`,
    docs/estimator.md §14.4): the magnetometer's residual hard iron, a
    body-axes offset, learnt in flight from the readings' sphere (one field
    magnitude at any attitude) and removed before stage 2; this is its prior
    σ per axis, gauss. 0.02 for a compass known to be poorly calibrated (a
    30-150 mgauss residual cost the cascade 4.9-29° of yaw on the ArduPlane
    flight, 0.83° with it). Off by default because a field that changes
    with the motors' current is not a sphere: on the real ArduCopter log
    the take-off's current was learnt as 24 mgauss of horizontal offset
    and the yaw went 4.0 → 7.4° from the autopilot's; the simulator's 1 %
    soft iron, as large as its 5 mgauss hard iron, also leaves the fit
    5-10 mgauss off (mission yaw mean absolute error 1.42 → 1.10° in
    cruise on average, seeds 1 and 3 worse). It learns what remains after
    the configured calibration (``magnetics.hard_iron_gauss``)."""
    hard_iron_noise_gauss: float = 0.02
    """σ per axis of a reading about the sphere, gauss: the sensor's noise
    (LSM303D/HMC5883: ~5 mgauss) and the soft iron a sphere does not model
    (1 % of a 0.5 gauss field)."""
    hard_iron_psd_gauss2ps: float = 2.0e-8
    """Random walk of the offset, gauss²/s (1 mgauss per √min: cables and
    payload currents move it slowly)."""
    hard_iron_gate_chi2: float = 9.0
    """A reading whose m·m is beyond this (3σ) of the sphere teaches nothing
    (a current switched on, a disturbed field)."""
    hard_iron_limit_gauss: float = 0.2
    """Clamp of the learnt offset per axis, gauss (a residual beyond it is no
    calibration's: the sensor is broken or beside a magnet)."""
    hard_iron_max_rate_hz: float = 10.0
    """Readings learnt from at most this often (ArduPilot reads its compass
    at 10 Hz; RAW_IMU repeats each reading)."""


@dataclass
class NavigationConfig:
    """Stage 3: position, ground speed, course and wind, corrected by GPS."""

    position_psd_m2ps: float = 0.25
    """PSD of the north/east process noise, m²/s."""
    groundspeed_psd_m2ps3: float = 1.0
    """PSD of the ground-speed process noise, (m/s)²/s (gusts, throttle)."""
    course_psd_rad2ps: float = 0.01
    """PSD of the course process noise, rad²/s."""
    wind_psd_m2ps3: float = 0.01
    """PSD of the wind random walk, (m/s)²/s (σ ≈ 0.1 m/s per √s)."""
    free_speed_psd_m2ps3: float = 4.0
    """Extension (docs/estimator.md §14): ground-speed PSD,
    (m/s)²/s, where the vehicle is not a fixed wing. Stage 3's course and
    speed dynamics are a coordinated turn (χ' = g tanφ / Vg, V̇g from the
    airspeed turning with ψ'), which a multirotor does not fly (it tilts to
    translate, in any direction of its nose): its stage 3 then predicts at
    constant velocity with this PSD (2 m/s² accelerations, stop-and-go) and
    ``free_course_psd_rad2ps``, so that the position follows the GPS."""
    free_course_psd_rad2ps: float = 0.5
    """Course PSD, rad²/s, where the vehicle is not a fixed wing (a 2 m/s²
    sideways acceleration at 3 m/s turns the course at ~0.7 rad/s)."""
    gps_position_noise_m: float = 2.5
    """GPS horizontal position σ, m, where the fix carries no accuracy
    (NEO-M8N: 2.5 m CEP; the Gauss-Markov error is absorbed here)."""
    gps_speed_noise_mps: float = 0.15
    """GPS velocity σ per axis, m/s, where the fix carries none; eq 10 turns
    it into σ_Vg = σ_v and σ_χ = σ_v / Vg."""
    wind_pseudo_noise_mps: float = 0.5
    """σ of the wind-triangle pseudo-measurements (eq 36), m/s, before the
    airspeed variance and (Va σ_ψ)² are added (docs/estimator.md §5)."""
    min_course_speed_mps: float = 3.0
    """No course fusion, and no heading from course, below this ground speed."""
    min_groundspeed_mps: float = 1.0
    """Floor for Vg in every division."""
    min_triangle_airspeed_mps: float = 7.0
    """The wind-triangle rows (eq 36: air velocity along the heading, no
    sideslip) are fused only at a measured airspeed of at least this, m/s:
    below the stall speed of small fixed wings (the paper's 15 kg wing
    cruises at 12-20 m/s) the vehicle is not flying on its wing (ground,
    VTOL hover), and prop wash or pitot noise of a few m/s would become
    wind. Never for a vehicle that is not a fixed wing (``set_vehicle``)."""
    gate_chi2: float = 25.0
    """Innovation gate per GPS axis (chi-square, 1 dof)."""
    predict_period_s: float = 0.02
    """Stage 3's state is predicted at this period with averaged inputs (and
    always just before a GPS fix); its dynamics are slow and smooth."""
    covariance_period_s: float = 0.2
    """Stage 3's covariance is propagated (second-order Ad form over the
    owed time) at this period and right before each GPS fix."""
    sequential_updates: bool = False
    """True: the paper's scalar-by-scalar GPS updates (eq 20); False: one
    full-matrix update (the same result for a linear model, faster in numpy;
    the paper's remark that enough compute may skip eq 20)."""
    initial_speed_sd_mps: float = 1.0
    initial_course_sd_rad: float = 0.3
    gust_length_m: float = 200.0
    """Longitudinal turbulence length scale, m (Dryden, low altitude: 200 m,
    Beard & McLain table 4.1). The wind the filter tracks is the mean wind
    plus gusts that decorrelate over L/Va (~13 s at 15 m/s); dead-reckoning
    without GPS relaxes the wind towards the mean with that time constant
    (first-order Gauss-Markov gust) instead of freezing the gust of the
    moment the fixes stopped, whose error would grow the position error
    linearly for the whole outage."""
    wind_mean_time_constant_s: float = 60.0
    """Time constant of the mean wind (running mean of the estimated wind
    while GPS is fused), s: several gust correlation times (L/Va ~13 s), so
    the mean's gust residual is ~σ_g √(2 L/Va / τ) ≈ 0.65 σ_g, and short
    against weather changes (minutes)."""
    initial_wind_sd_mps: float = 4.0
    """σ of the wind at initialisation (the wind starts at 0), m/s."""
    compensate_gps_lag: bool = True
    """Carry each fix forward from its own time to the IMU time (position by
    the fix's velocity, course by the estimated turn rate); an extension: a
    NEO-M8N solution is ~0.1-0.2 s old when it arrives."""
    max_gps_lag_s: float = 1.0
    """Larger lags are not compensated (a clock problem, not latency)."""
    min_fix_type: int = 3
    """Minimum GPS fix type fused (3 = 3D)."""
    max_h_acc_m: float = 30.0
    """Fixes with a worse reported horizontal accuracy are rejected."""
    max_groundspeed_mps: float = 120.0
    """Absurd-value guard on the GPS ground speed."""
    gps_timeout_s: float = 3.0
    """``gps_ok`` drops this long after the last fused fix."""
    dead_reckon_period_s: float = 0.2
    """While GPS is lost (and airspeed is measured, heading from the
    magnetometer) the wind-triangle pseudo-measurements are fused at this
    period, so ground speed and course follow the airspeed, the heading and
    the last wind instead of drifting on their own dynamics (issue 6's dead
    reckoning). 0 turns it off."""
    max_position_sd_m: float = 500.0
    """Position σ above this means divergence: re-initialise at the next fix."""
    divergence_time_s: float = 10.0
    """GPS positions gated for this long re-initialise the stage at the
    fix; a shorter glitch (multipath, a receiver jump) is held off."""


@dataclass
class AltitudeConfig:
    """Altitude stage (extension beyond the paper): altitude, climb rate and
    barometric bias; GPS altitude teaches the baro bias."""

    enabled: bool = True
    """False: altitude is the bare barometric altitude, as in the paper."""
    climb_psd_m2ps3: float = 0.5
    """PSD of the climb-rate random walk, (m/s)²/s."""
    bias_psd_m2ps: float = 1.0e-4
    """PSD of the baro-bias random walk, m²/s (weather, temperature drift)."""
    baro_noise_m: float = 0.5
    """Barometric-altitude σ after the prefilter, m (MS5611 ~1 Pa ≈ 0.1 m,
    plus dynamic-pressure error at the static port)."""
    gps_alt_noise_m: float = 4.0
    """GPS altitude σ, m, where the fix carries no vertical accuracy."""
    gps_alt_weight: float = 1.0
    """Multiplier on the GPS altitude σ (GPS altitude has slow correlated
    errors; >1 trusts it less)."""
    initial_bias_sd_m: float = 30.0
    """σ of the baro bias at start (MS5611 ±1.5 mbar ≈ ±12 m), m."""
    gate_chi2: float = 25.0
    max_climb_mps: float = 50.0
    """Absurd-value guard for the climb rate, m/s (state clamp)."""
    accel_input: bool = True
    """Drive the climb rate with the accelerometer's vertical acceleration
    (specific force rotated by stage 1's roll and pitch, plus gravity), as
    every autopilot's vertical channel does; False: the constant-velocity
    model. The climb random walk then stands for that input's error
    (accelerometer bias, tilt error times the horizontal acceleration)."""
    accel_input_max_dt_s: float = 0.05
    """Longest IMU interval whose sample is integrated as the vertical
    acceleration, s (≥ 20 Hz). A tlog's 1-4 Hz RAW_IMU samples one instant
    of a vibrating airframe per interval: its mean is not the interval's
    acceleration, so those intervals add nothing."""


@dataclass
class PitotHealthConfig:
    """The pitot against the wind triangle (mavekf.estimation.airspeed_health):
    when to drop a probe that disagrees with GPS ground velocity and wind, and
    when to take it back."""

    enabled: bool = True
    threshold_mps: float = 3.5
    """Disagreement that counts, m/s (at least; see ``threshold_fraction``)."""
    threshold_fraction: float = 0.25
    """... or this fraction of the airspeed, if larger (25 %: a probe reading
    40 % low is dropped before it gets there; on six 600 s simulator flights
    in light turbulence, σ 1.5 m/s, a healthy probe stayed below 83 % of the
    limit; moderate turbulence, σ 3, can cross it for a few seconds)."""
    low_only: bool = True
    """Drop only a probe that reads low: a blocked port or a leak lose
    pressure; nothing makes a pitot read much high, while a gust along the
    flight path does, for tens of seconds (the simulator's Dryden gusts)."""
    gate_sigma: float = 2.5
    """... and more than this many σ of the expected scatter (sensor noise and gusts)."""
    gust_sd_mps: float = 1.5
    """Gusts the estimator's wind follows but the slow reference does not, 1σ,
    m/s (light turbulence, Beard & McLain table 4.1)."""
    drop_after_s: float = 5.0
    """The disagreement must last this long without a break."""
    readmit_after_s: float = 20.0
    """Agreement needed this long to use the probe again, s."""
    readmit_fraction: float = 0.25
    """Agreement means a disagreement below this fraction of the limit."""
    error_time_constant_s: float = 2.0
    """Low-pass of the disagreement, s (averages gusts and GPS noise)."""
    reference_time_constant_s: float = 30.0
    """Low-pass of the reference wind, s: about as slow as a blockage builds
    up; the reference does not learn while the disagreement exceeds half the
    limit (for up to ``max_suspect_s``), so it does not learn the fault."""
    suspect_fraction: float = 0.5
    """Above this fraction of the limit the disagreement is suspect: the
    reference wind stops learning (for up to ``max_suspect_s``)."""
    max_suspect_s: float = 20.0
    """A disagreement above half the limit that has not grown past the limit
    within this time is a change of the wind (a shear in a climb or descent),
    not a blockage: the reference learns it again."""
    warmup_s: float = 120.0
    """After the first comparison (or a reset) the reference follows the
    estimator's wind closely for this long and nothing is judged: the wind is
    still converging from a first heading that can be tens of degrees off."""
    warmup_time_constant_s: float = 5.0
    min_airspeed_mps: float = 7.0
    """Below this (on the ground, hovering) no judgement."""
    max_gap_s: float = 5.0
    """A longer gap between comparisons restarts the reference."""


@dataclass
class AirDataConfig:
    """Airspeed from differential pressure, altitude from static pressure."""

    diff_offset_pa: float = 0.0
    """Differential-pressure zero offset subtracted first, Pa."""
    diff_scale: float = 1.0
    """Pitot calibration: q_dyn = diff_scale × (Δp − offset)."""
    diff_noise_pa: float = 3.0
    """Differential-pressure noise σ, Pa (MPXV7002 after filtering); σ_Va =
    σ_Δp / (ρ Va) (docs/estimator.md §7)."""
    min_airspeed_mps: float = 3.0
    """Below this, measured airspeed is floored here for divisions."""
    max_airspeed_mps: float = 80.0
    """Absurd-value guard, m/s."""
    default_airspeed_mps: float = 0.0
    """Airspeed assumed before any is known (no sensor, no GPS yet): 0, as
    the estimator normally starts on the ground."""
    default_temperature_c: float = 15.0
    """Air temperature when no sample carries one, °C (``density_temperature
    = "sample"``)."""
    density_temperature: str = "isa"
    """Temperature for the air density ρ = p / (R T) of the airspeed:
    ``"isa"`` — the standard atmosphere at the pressure altitude plus
    ``isa_offset_c``, because the temperature an autopilot reports with the
    pressure (MAVLink SCALED_PRESSURE.temperature, DataFlash BARO.Temp) is
    the barometer's die on a heated board, typically 5-15 °C above the air
    (12 °C: ρ 4 % low, Va 2 % high, 0.3 m/s at 15 m/s); ``"sample"`` — the
    pressure sample's temperature is the outside air (an OAT probe)."""
    isa_offset_c: float = 0.0
    """The day's temperature minus ISA, °C (e.g. +15 on a hot summer day at
    sea level), for ``density_temperature = "isa"``."""
    airspeed_timeout_s: float = 1.0
    """A measured airspeed older than this is stale: fall back to the wind
    triangle."""
    qnh_pa: float = 101325.0
    """Sea-level reference pressure for the standard-atmosphere altitude, Pa."""
    min_static_pa: float = 1000.0
    max_static_pa: float = 120000.0
    max_abs_diff_pa: float = 6000.0
    pitot_health: PitotHealthConfig = field(default_factory=PitotHealthConfig)
    """Dropping a pitot that disagrees with GPS and wind ([estimator.air_data.pitot_health])."""


@dataclass
class MagneticsConfig:
    """Magnetometer mount, calibration and local field.

    Correction chain: ``m_body = R_mount · S · (m_sensor − b)`` with ``b`` the
    hard-iron offset and ``S`` the soft-iron matrix, both in sensor axes.
    """

    mount_rpy_deg: tuple[float, float, float] = (0.0, 0.0, 0.0)
    """Sensor-to-body mounting rotation as roll, pitch, yaw (Z-Y-X Euler), deg:
    the sensor's axes are the body axes rotated by these angles."""
    hard_iron_gauss: tuple[float, float, float] = (0.0, 0.0, 0.0)
    soft_iron: tuple[tuple[float, float, float], ...] = (
        (1.0, 0.0, 0.0),
        (0.0, 1.0, 0.0),
        (0.0, 0.0, 1.0),
    )
    declination_deg: Optional[float] = None
    """Override of the WMM declination, deg east positive."""
    inclination_deg: Optional[float] = None
    """Override of the WMM inclination (dip), deg down positive."""
    intensity_gauss: Optional[float] = None
    """Override of the WMM total intensity, gauss."""
    wmm_decimal_year: Optional[float] = None
    """Date for the WMM (e.g. 2026.5); None = today's date."""
    default_declination_deg: float = 0.0
    default_inclination_deg: float = 60.0
    default_intensity_gauss: float = 0.5
    """Field used before the first GPS fix when nothing is configured (only
    the heading's absolute reference is affected; it is replaced at the
    first fix)."""
    max_field_gauss: float = 12.0
    """LSM303D range; larger readings are rejected."""


@dataclass
class TemperatureConfig:
    """Bias versus temperature: ``bias(T) = Σ c_k (T − reference_c)^k`` for
    k = 0, 1, ... per axis, subtracted from the sample before the filters.
    Coefficients come from ``mavekf calibrate`` (``fit_temperature_model``)."""

    enabled: bool = True
    reference_c: float = 25.0
    gyro_rps: tuple[tuple[float, ...], ...] = ((0.0,), (0.0,), (0.0,))
    """Per axis x, y, z: coefficients in rad/s, rad/s/°C, rad/s/°C², ..."""
    accel_mps2: tuple[tuple[float, ...], ...] = ((0.0,), (0.0,), (0.0,))
    """Per axis x, y, z: coefficients in m/s², m/s²/°C, ..."""
    static_pa: tuple[float, ...] = (0.0,)
    """Static-pressure bias coefficients, Pa, Pa/°C, ..."""
    diff_pa: tuple[float, ...] = (0.0,)
    """Differential-pressure bias coefficients, Pa, Pa/°C, ..."""


@dataclass
class GuardConfig:
    """Input sanity and time-step guards, and reset thresholds."""

    max_imu_dt_s: float = 0.2
    """A larger IMU gap is not integrated: the sample is skipped (counted)
    and the prediction restarts from it."""
    reset_gap_s: float = 5.0
    """A gap larger than this (IMU, or GPS for stage 3) re-initialises the
    affected stages instead of trusting the old state."""
    max_rate_rps: float = 34.9
    """Body rates beyond ±2000 °/s (the MPU-6050 range) are rejected."""
    max_accel_mps2: float = 156.0
    """Specific force beyond ±16 g (saturation) is rejected."""
    gap_rate_rps: float = 0.3
    """Rotation rate assumed during an IMU gap that was not integrated
    (between ``max_imu_dt_s`` and ``reset_gap_s``): the attitude and heading
    covariances grow by (rate · gap)² (a 15 kg wing turns and rolls at up
    to ~0.3 rad/s)."""
    accel_saturation_fraction: float = 0.98
    """An axis at or beyond this fraction of ``max_accel_mps2`` counts as
    saturated: the accelerometer update is skipped, the gyro still used."""


@dataclass
class VgoConfig:
    """The variable-gain-observer baseline (docs/estimator.md §10)."""

    tilt_gain_rps: float = 0.5
    """Complementary-filter tilt correction gain at rest, 1/s."""
    gain_rate_scale_rps: float = 0.3
    """Gain schedule: k = tilt_gain / (1 + (|ω| / gain_rate_scale)²)."""
    heading_gain_rps: float = 0.2
    """Magnetometer heading correction gain, 1/s."""
    course_heading_gain_rps: float = 0.1
    """Heading from course correction gain (no magnetometer), 1/s."""
    wind_gain_rps: float = 0.02
    """Wind estimate low-pass gain, 1/s."""
    position_gain: float = 0.5
    """Blend of GPS position into the dead-reckoned position per fix (0-1)."""


@dataclass
class InsConfig:
    """The full-state navigation filter (``kind = "ins"``,
    :mod:`mavekf.estimation.ins`). Noise values are sensor figures, as
    densities where the quantity is white (so they hold at any IMU rate),
    not fits to one flight; see ``docs/estimator.md`` and
    ``mavekf/estimation/ins/model.py`` for the model they enter."""

    gyro_noise_rps_rthz: float = 7.0e-4
    """Gyro white noise density in flight, rad/s/√Hz (angle random walk):
    the MEMS sensor's own ~1.5e-4 (0.01 °/s/√Hz, ICM-20602 / MPU-6000) ×5
    for vibration and sampling. PX4 EKF2's and EKF3's 0.015 rad/s per
    100 Hz step (1.5e-3) also covers the gyro scale errors they do not model;
    with the scale states here that part is in the model (1.5e-3 → 7e-4:
    ArduPlane SITL flight roll/pitch/yaw 0.203/0.212/0.659 →
    0.197/0.192/0.597°, mission yaw 0.87/1.03 → 0.82/0.98° cruise/loiter,
    cruise roll 0.159 → 0.167°)."""
    rate_roughness_weight: float = 1.0 / 40.0
    """The gyro noise grows with how rough the sampled rates are
    (``InsEstimator._roughness``): the trapezoid of two rate samples is the
    attitude increment only if the rate between them is smooth. Samples that
    carry an error ``w`` the path between them does not explain (frame
    vibration through the INS filter, a copter's control loop at 10-20 Hz,
    aliasing) make the steps err by ``dt (w₁ + w₂)/2``; over many steps the
    sum telescopes to ``dt Σ w``, a random walk of density² ``dt σ_w²`` for
    white ``w``, whose third difference ``ω₃ − 3ω₂ + 3ω₁ − ω₀`` has the
    variance ``20 σ_w²``. The filter takes ``weight × dt E[(Δ³ω)²]``
    (averaged over the three axes) as the gyro density² where it exceeds
    ``gyro_noise_rps_rthz``² (that already covers white sample noise of its
    own size, 7-10 mrad/s at 50 Hz). White noise alone would give the weight
    1/20; half of it is used because part of a real Δ³ is motion the
    samples resolve (by (2π f dt)²) and the measured cases say so: the real
    ArduCopter log's roll / pitch / yaw in flight 1.68 / 1.52 / 3.89° at
    1/40 against 1.94 / 1.65 / 4.15° at 1/20 (2.26 / 1.49 / 6.99° without),
    the ArduPlane flight thinned to 16.7 Hz yaw 0.516 against 0.529° (0.496°
    without). The third difference rather than the second for the same
    reason: at 16.7 Hz σ_w reads 0.0106 rad/s from Δ², 0.0067 from Δ³.
    Smooth rates stay on the configured noise (ArduPlane SITL at 50 Hz, σ_w
    0.002 rad/s; the simulated mission at 100 Hz, 0.0005: every figure as
    without it); the real ArduCopter DataFlash log of the public set, a
    rough roll axis at 50 Hz (σ_w 0.20 rad/s), gets 1.2e-2 rad/s/√Hz, and
    its scale, bias and magnetometer-offset states no longer absorb the
    integration's error (docs/estimator.md §14.3). 0 turns it off."""
    rate_roughness_time_constant_s: float = 1.0
    """Averaging time of ``E[(Δ³ω)²]``: vibration starts with the motors
    and changes with throttle over seconds."""
    accel_noise_mps2_rthz: float = 0.035
    """Accelerometer white noise density in flight, m/s²/√Hz (velocity
    random walk): ~10× the datasheet's 100-400 µg/√Hz for vibration (PX4
    EKF2's 0.35 m/s² per 100 Hz step)."""
    gyro_bias_psd: float = 1.0e-8
    """Gyro-bias random walk, (rad/s)²/s: σ grows 0.006 °/s per √min,
    the temperature drift of a MEMS gyro after calibration."""
    accel_bias_psd: float = 1.0e-6
    """Accelerometer-bias random walk, (m/s²)²/s (σ 0.008 m/s² per √min:
    temperature drift of ~0.15 mg/°C)."""
    wind_psd: float = 0.1
    """Wind random walk, (m/s)²/s: low-altitude turbulence (Dryden, σ_g ≈
    1-1.5 m/s over L/Va ≈ 13 s) is ``2 σ_g² Va / L`` ≈ 0.2-0.3; 0.1 follows
    the gusts a wing feels over tens of seconds without chasing the pitot's
    noise. A slower wind model makes the gusts appear as heading and
    pitot-scale errors (measured on the simulator: yaw 1.6° → 0.5°)."""
    baro_offset_psd: float = 1.0e-3
    """Baro-offset random walk, m²/s (weather, warm-up: 0.25 m per √min)."""
    pitot_scale_psd: float = 1.0e-7
    """Pitot-scale random walk, 1/s (a fixed calibration, slowly)."""
    scale_learning_accel_mps2: float = 3.0
    """The pitot scale is learnt only while the horizontal acceleration
    exceeds this (a turn of ~17° bank): only then does GPS separate it from
    the along-track wind."""
    scale_learning_weight: float = 0.1
    """While turning, the pitot scale takes this fraction of its Kalman gain
    (a partial-update Schmidt-Kalman state). The airspeed residuals a turn
    teaches it from are gusts correlated over L/Va ≈ 10-15 s, i.e. over the
    whole turn, but are fused as 25 independent samples a second: at the
    full gain every 35° waypoint turn of the simulated mission moved the
    scale by 5 % (1.00 → 1.11 in two turns; the wind followed, 1.15 m/s RMS
    in the loiter). A wrong ratio persists for the flight and is still
    learnt over minutes of turning (10 % in 340 s to 1 %)."""
    mag_offset_psd: float = 1.0e-6
    """Magnetic-heading-offset random walk, rad²/s (0.45° per √min)."""
    mag_deviation_psd: float = 1.0e-8
    """Random walk of the magnetometer deviation coefficients, rad²/s (a
    residual hard iron moves with payload currents and temperature: 0.05°
    per √min)."""
    gyro_scale_psd: float = 1.0e-9
    """Gyro-scale-error random walk, 1/s: a sensitivity that moves with
    temperature by ~0.01 %/°C (σ 0.025 % per √min)."""

    gps_position_noise_m: float = 0.5
    """Floor of the GPS horizontal position σ, m (the receiver's h_acc is
    used when larger; absent h_acc: ``gps_position_default_m``)."""
    gps_position_default_m: float = 2.5
    gps_velocity_noise_mps: float = 0.3
    """GPS horizontal velocity σ per axis where the fix carries no speed
    accuracy, m/s (u-blox M8 sAcc 0.1-0.5 m/s in flight); the floor too."""
    gps_height_noise_m: float = 2.0
    """Floor of the GPS altitude σ, m (GPS height errors are slow; the baro
    carries the altitude, GPS teaches its offset)."""
    gps_height_correlation_s: float = 300.0
    """Correlation time of GPS height errors, s: they follow the satellite
    geometry and the atmosphere, which change over minutes to tens of
    minutes (the simulator's receiver: 1100 s). With a baro, a fix's
    height variance is inflated by this over the fix interval, one fix's
    information per correlation time: fused as independent at 5 Hz the GPS
    pulled the baro offset along a height error that drifted 7 m in 10 min
    (mission seed 2: loiter altitude 9.3 m RMS; 4.6 m with it)."""
    baro_noise_m: float = 1.0
    """Barometric altitude σ per sample, m (MS5611 ~0.1 m plus static-port
    pressure error in manoeuvres)."""
    airspeed_noise_mps: float = 1.0
    """True-airspeed σ per sample, m/s (probe noise σ_Δp/(ρV) of ~0.1 m/s
    plus turbulence and probe position error)."""
    sideslip_noise_rad: float = 0.3
    """σ of the β ≈ 0 pseudo-measurement for a fixed wing, rad (PX4 EKF2's
    EKF2_BETA_NOISE; EKF3 assumes ~10°). A wing without a rudder, or with
    no yaw damper, slips in every turn: the simulated flying wing holds
    β ≈ 7° in a 35° banked turn and 13° at the roll-in (adverse yaw), for
    the whole turn. With 0.1 rad fused at the pitot's 25 Hz the filter put
    that slip into the wind (2.7 m/s across the track) and the pitot scale
    (1.00 → 1.16 in one turn)."""
    sideslip_max_rate_hz: float = 5.0
    """β = 0 is fused at most this often: its error is the slip of the
    manoeuvre, correlated over seconds, so more samples are not more
    information (EKF3 fuses it at 5-10 Hz too), and the weight it gets no
    longer depends on the pitot's or GPS's rate."""
    mag_heading_noise_rad: float = 0.1
    """σ of the magnetometer heading per sample, rad (calibration residuals
    and currents of tens of mgauss on a ~0.25 gauss horizontal field)."""
    mag_fusion: str = "heading"
    """``"heading"``: fuse the tilt-compensated heading (roll/pitch untouched
    by field errors); ``"field"``: the 3-D field (σ ``mag_field_noise_gauss``
    per axis) against the WMM, turned by the heading offset, once the field
    is known (the first fix, or ``[magnetics]`` with all three elements): the
    heading alone before."""
    mag_field_noise_gauss: float = 0.05
    mag_max_rate_hz: float = 10.0
    """Magnetometer samples fused at most this often (its errors are
    correlated; more samples would not be more information)."""
    mag_field_tolerance: float = 0.3
    """A magnetometer vector whose magnitude differs from the model field by
    more than this fraction is disturbed (motor current, steel): not fused,
    counted as ``mag_disturbed``."""

    gps_delay_s: float = 0.12
    """Age of a GPS fix at its time stamp, s, for fixes that do not carry
    their own (``GpsFix.delay_s``: every decoder fills it from the log, the
    autopilot or ``[input] gps_delay_s``, mavekf/decode/gps_delay.py).
    Measured on the shared ArduPlane SITL log at 85 ms (position and velocity
    against the simulator truth, tools/sensor_timing.py; SITL applies
    SIM_GPS1_LAG_MS = 100 ms, and the decoder now assumes the 85); u-blox
    receivers on real autopilots are 100-200 ms (ArduPilot assumes 120 ms
    for the u-blox 7/8). An online estimate from the velocity innovations in
    manoeuvres was tried and dropped: in a steady turn the filter absorbs a
    delay as a heading offset, and the estimate came out biased (0.08 s
    learnt on a log without delay)."""
    gps_delay_sd_s: float = 0.04
    """1σ of the GPS lag, s: a fix misplaced in time by it is off by the
    horizontal acceleration (velocity) and speed (position) times it, added
    to the fix's variance (EKF3 scales its GPS noise with the acceleration
    the same way). 40 ms is the spread between the lags assumed for one
    receiver family (u-blox M8: ArduPilot 120 ms, PX4 110 ms; the shared
    SITL flight measured at 85 ms against SITL's 100 ms). Without it a
    wrong lag is explained as attitude: on the shared flight, 0.12 s
    instead of 0.08 s cost roll/pitch/yaw 0.27/0.41/1.09° against
    0.23/0.31/0.98° with it (docs/results-history.md, "Full-state navigation filter")."""
    max_gps_delay_s: float = 0.25
    """Fusion horizon: the filter runs this far behind the newest IMU sample
    (an output predictor brings the estimate to the present); a
    ``gps_delay_s`` beyond it is fused at the horizon."""
    filter_period_s: float = 0.01
    """The filter's step: IMU samples are accumulated into delta angles and
    delta velocities of at least this duration (at 50-100 Hz every sample;
    a 400 Hz IMU is integrated 4 samples at a time; the output predictor
    runs at the full rate)."""
    covariance_period_s: float = 0.05
    """The covariance is predicted over accumulated filter steps, at most
    this long (and before every fusion, so at 20 Hz air data it is most
    often the fusions that set the interval); the nominal state is still
    integrated at every step. Its cost, the two 25×25 products, was half
    the filter's. ArduPilot's first EKF accumulated up to 70 ms or 0.05 rad
    (covTimeStepMax, covDelAngMax); 0 predicts it at every step."""
    covariance_max_angle_rad: float = 0.05
    """... or until the accumulated delta angle exceeds this (the transition
    is first order in the rotation over the interval)."""

    gate_chi2: float = 25.0
    """Innovation gate of every scalar update (chi-square, 1 dof: 5σ)."""
    wind_hold_period_s: float = 1.0
    """With the pitot dropped, the wind from before the fault is fused this
    often as a pseudo-measurement (``InsEstimator._hold_wind``)."""
    mag_gate_chi2: float = 9.0
    """The magnetometer's gate (3σ; EKF3's MAG_I_GATE and PX4 EKF2's
    EKF2_MAG_GATE/EKF2_HDG_GATE are 3σ and 2.6σ): a field disturbed by a
    current or steel rotates the heading it gives by tens of degrees while
    keeping its magnitude, and the heading offset state's own σ widens the
    innovation's, so a 5σ gate let a 30° disturbance through."""
    gps_reset_time_s: float = 5.0
    """GPS position (or velocity) rejected for this long: the filter's
    state, not the receiver, is the suspect; reset position/velocity to GPS."""
    baro_reset_time_s: float = 5.0
    """Baro height rejected for this long: the filter's height is the
    suspect; reset it to the baro (vertical velocity and accelerometer bias
    re-opened)."""
    mag_reset_time_s: float = 30.0
    """Magnetometer heading rejected this long: re-learn the heading offset
    (or, without GPS, re-align the heading to the magnetometer)."""
    min_flying_airspeed_mps: float = 7.0
    """Airspeed and sideslip are fused for a fixed wing only above this
    measured airspeed (below, on the ground or hovering, a pitot reads
    noise and prop wash)."""
    min_flying_groundspeed_mps: float = 5.0
    """Without an airspeed sensor the sideslip constraint applies above this
    GPS ground speed (a fixed wing in flight)."""
    min_imu_rate_hz: float = 3.0
    """Below this IMU rate the strapdown integration of a multirotor's
    stream (a vehicle the decoder says is no fixed wing) is handed to the
    cascade, which says so; a wing's limit is ``min_wing_imu_rate_hz``. On
    the 1.3-1.9 Hz copter tlog the INS's position ran 44 m from the
    autopilot's where the cascade's is 2.9 m. It was 15 Hz for every
    vehicle while GPS fixes were fused up to an IMU interval late (c. f.
    ``_fuse_gps``)."""
    min_wing_imu_rate_hz: float = 1.8
    """The same for a fixed wing (the default while the vehicle is not yet
    known). Measured (docs/RESULTS.md, "The default at lower IMU rates"):
    the shared ArduPlane SITL flight thinned to 4.2 / 2.5 / 2 Hz gives the
    INS 0.52 / 1.55 / 3.5° of roll and 0.2-0.8 m against the cascade's 7 /
    24 / 40° and 0.5-87 m; the simulated mission at Mission Planner's 2 Hz
    "sensor" rate 0.40 / 0.63 / 0.77° against 10.6 / 7.1 / 16.3°. At 1.4 Hz
    the INS's altitude breaks (28 m). The one wing log where the INS is worse
    is the VTOL tlog, whose hover the cascade follows ~1° better in roll and
    pitch."""
    fake_position_noise_m: float = 10.0
    """Without GPS and airspeed, a constant-position pseudo-measurement with
    this σ keeps the velocity bounded so the accelerometer still levels the
    attitude (EKF3/EKF2's non-aiding mode)."""

    initial_tilt_sd_rad: float = 0.05
    initial_yaw_sd_rad: float = 0.2
    initial_velocity_sd_mps: float = 1.0
    initial_gyro_bias_sd_rps: float = 0.005
    initial_accel_bias_sd_mps2: float = 0.05
    """An autopilot calibrates its accelerometer to a few mg (the residual
    plus temperature drift): a wide prior lets the bias absorb the initial
    tilt error, which it cannot be told apart from in straight flight."""
    initial_wind_sd_mps: float = 3.0
    initial_baro_offset_sd_m: float = 5.0
    initial_pitot_scale_sd: float = 0.05
    """σ of the pitot scale at start (a 10 % ratio error is 2σ)."""
    initial_mag_offset_sd_rad: float = 0.1
    initial_mag_deviation_sd_rad: float = 0.03
    """σ of each coefficient of the heading deviation ``B sin ψ + C cos ψ``
    at start: a compass calibration leaves a few mgauss of hard iron
    (ArduPilot's fit residual; the simulator's 5 mgauss per axis) on a
    0.2-0.25 gauss horizontal field, 1-2° of heading error that goes round
    once per turn."""
    initial_gyro_scale_sd: float = 0.02
    """σ of each gyro axis's scale error at start: MEMS sensitivity
    tolerances are ±1-3 % (ICM-20602, MPU-6000) and ArduPilot calibrates
    only the gyro's offsets."""
    max_gyro_bias_rps: float = 0.1
    max_gyro_scale: float = 0.1
    """Gyro scale errors are clamped to ±this (no sensor is 10 % off)."""
    max_accel_bias_mps2: float = 2.0


@dataclass
class EstimatorConfig:
    """Root of the estimator configuration (the ``[estimator]`` section of
    the daemon's file)."""

    kind: str = "ins"
    """Which estimator: ``"ins"`` (the full-state navigation filter, the
    default: the best on real-firmware data, docs/RESULTS.md; it hands
    1-4 Hz IMU streams to the cascade itself), ``"cascade"`` (the paper's
    three-stage EKF) or ``"vgo"`` (the complementary-filter baseline). ``mavekf.estimation.make_estimator`` builds it; ``--estimator``
    on the command line overrides it."""
    mode: str = "three_stage"
    """``three_stage`` (paper) or ``two_stage``: no magnetometer, heading
    from the GPS course and the wind triangle."""
    prefilter: PrefilterConfig = field(default_factory=PrefilterConfig)
    attitude: AttitudeConfig = field(default_factory=AttitudeConfig)
    heading: HeadingConfig = field(default_factory=HeadingConfig)
    navigation: NavigationConfig = field(default_factory=NavigationConfig)
    altitude: AltitudeConfig = field(default_factory=AltitudeConfig)
    air_data: AirDataConfig = field(default_factory=AirDataConfig)
    magnetics: MagneticsConfig = field(default_factory=MagneticsConfig)
    temperature: TemperatureConfig = field(default_factory=TemperatureConfig)
    guards: GuardConfig = field(default_factory=GuardConfig)
    vgo: VgoConfig = field(default_factory=VgoConfig)
    ins: InsConfig = field(default_factory=InsConfig)

    def __post_init__(self) -> None:
        if self.kind not in ESTIMATOR_KINDS:
            raise ValueError(f"kind: expected one of {', '.join(ESTIMATOR_KINDS)}, got {self.kind!r}")
        if self.ins.mag_fusion not in ("heading", "field"):
            raise ValueError(f"ins.mag_fusion: expected 'heading' or 'field', got {self.ins.mag_fusion!r}")
        if self.mode not in ("three_stage", "two_stage"):
            raise ValueError(f"mode: expected 'three_stage' or 'two_stage', got {self.mode!r}")
        # the issue-9/10 extensions' settings, where a value outside its range would
        # not fail but quietly give negative variances or gains (1 / 0 turn them off)
        for where, v, lo, hi in (
                ("attitude.gyro_bias_relearn_max_gain", self.attitude.gyro_bias_relearn_max_gain, 1.0, math.inf),
                ("attitude.gyro_bias_tempco_span_c", self.attitude.gyro_bias_tempco_span_c, 0.0, math.inf),
                ("attitude.gyro_bias_tempco_limit_rps_per_c", self.attitude.gyro_bias_tempco_limit_rps_per_c, 0.0, math.inf),
                ("attitude.gyro_bias_temperature_tau_s", self.attitude.gyro_bias_temperature_tau_s, 0.0, math.inf),
                ("ins.scale_learning_weight", self.ins.scale_learning_weight, 0.0, 1.0),
                ("ins.gps_height_correlation_s", self.ins.gps_height_correlation_s, 0.0, math.inf),
                ("ins.max_gyro_scale", self.ins.max_gyro_scale, 0.0, 1.0),
                ("ins.rate_roughness_weight", self.ins.rate_roughness_weight, 0.0, 1.0),
                ("heading.hard_iron_initial_sd_gauss", self.heading.hard_iron_initial_sd_gauss, 0.0, 1.0),
                ("heading.hard_iron_noise_gauss", self.heading.hard_iron_noise_gauss, 1e-6, 1.0),
                ("heading.hard_iron_psd_gauss2ps", self.heading.hard_iron_psd_gauss2ps, 0.0, 1.0),
                ("heading.hard_iron_gate_chi2", self.heading.hard_iron_gate_chi2, 0.0, math.inf),
                ("heading.hard_iron_limit_gauss", self.heading.hard_iron_limit_gauss, 0.0, 20.0),
                ("heading.hard_iron_max_rate_hz", self.heading.hard_iron_max_rate_hz, 0.0, math.inf),
                ("ins.rate_roughness_time_constant_s", self.ins.rate_roughness_time_constant_s, 1e-3, math.inf),
                # (a negative time would act as 0: a reset at the second rejection)
                ("ins.gps_reset_time_s", self.ins.gps_reset_time_s, 0.0, math.inf),
                ("ins.baro_reset_time_s", self.ins.baro_reset_time_s, 0.0, math.inf),
                ("ins.mag_reset_time_s", self.ins.mag_reset_time_s, 0.0, math.inf),
                # (0 = integrate any stream; a negative rate would do the same, said wrongly)
                ("ins.min_imu_rate_hz", self.ins.min_imu_rate_hz, 0.0, 1000.0),
                ("ins.min_wing_imu_rate_hz", self.ins.min_wing_imu_rate_hz, 0.0, 1000.0),
                # (a negative range would refuse every window until the wait ran out)
                ("attitude.align_steady_g", self.attitude.align_steady_g, 0.0, math.inf),
                ("attitude.align_max_wait_s", self.attitude.align_max_wait_s, 0.0, 60.0),
                # (NaN would never close a window: no accelerometer at all; 0 = every sample)
                ("attitude.accel_fusion_period_s", self.attitude.accel_fusion_period_s, 0.0, 0.1)):
            if not lo <= v <= hi:
                raise ValueError(f"{where}: expected {lo:g} to {hi:g}, got {v!r}")
        if self.air_data.density_temperature not in ("isa", "sample"):
            raise ValueError(f"air_data.density_temperature: expected 'isa' or 'sample', got {self.air_data.density_temperature!r}")
