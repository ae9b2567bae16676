"""Typed SI samples: the only currency between the input side and the estimator.

Every input path (live link, tlog, DataFlash log, a test, a notebook) produces
these; the estimator consumes them and produces :class:`Estimate`. Nothing in
here knows MAVLink. All values are SI and radians:

* time: seconds on the *autopilot's* clock (``time_boot_ms`` / ``time_usec``
  converted), monotonic within one autopilot boot. The decoder detects reboots
  and tells the estimator (``boot`` counter); the estimator never sees arrival
  time.
* body axes: x forward, y right, z down. World frame: NED.
* specific force: what an accelerometer measures. Level and at rest it reads
  ``az = -g`` (about -9.81 m/s²), the same sign as MAVLink's RAW_IMU ``zacc``
  in milli-g (about -1000).

They are ``NamedTuple`` rather than frozen dataclasses on purpose: one is made
for every IMU message (100 Hz to 1 kHz live, ~10⁵/s in replay) and a
NamedTuple is built about five times faster while being just as immutable.
"""

from __future__ import annotations

from typing import NamedTuple, Optional


class ImuSample(NamedTuple):
    """One inertial sample, calibrated by the autopilot, in SI units."""

    time_s: float
    """Autopilot clock, s."""
    p_rps: float
    """Body roll rate, rad/s."""
    q_rps: float
    """Body pitch rate, rad/s."""
    r_rps: float
    """Body yaw rate, rad/s."""
    ax_mps2: float
    """Specific force along body x, m/s²."""
    ay_mps2: float
    """Specific force along body y, m/s²."""
    az_mps2: float
    """Specific force along body z, m/s² (about -9.81 level at rest)."""
    mag_gauss: Optional[tuple[float, float, float]] = None
    """Magnetic field in the *sensor's* axes, gauss, or ``None`` when this
    sample carries no new magnetometer reading. Mount rotation and
    hard/soft-iron calibration are applied by the estimator (config)."""
    temperature_c: Optional[float] = None
    """IMU die temperature, °C, where the autopilot reports it."""
    boot: int = 0
    """Autopilot boot counter from the decoder; a change means the autopilot
    rebooted and its clock restarted."""
    mag_age_s: float = 0.0
    """How long before ``time_s`` the magnetometer reading describes the
    field, s (the decoders: mavekf/decode/mag_age.py); the estimators fuse it
    against their state of then."""


class PressureSample(NamedTuple):
    """One air-data sample."""

    time_s: float
    """Autopilot clock, s."""
    static_pa: float
    """Absolute static pressure, Pa."""
    diff_pa: Optional[float]
    """Pitot-static differential pressure, Pa; ``None`` where the vehicle has
    no airspeed sensor (never a copter's baro delta)."""
    temperature_c: Optional[float] = None
    """Air (or sensor) temperature, °C."""
    boot: int = 0


class GpsFix(NamedTuple):
    """One *new* GPS solution (the decoder drops repeats of the same fix)."""

    time_s: float
    """Autopilot clock, s (the fix time where the message carries it)."""
    fix_type: int
    """0-1 no fix, 2 = 2D, 3 = 3D, 4+ = DGPS/RTK (MAVLink GPS_FIX_TYPE)."""
    lat_deg: float
    """WGS-84 latitude, degrees."""
    lon_deg: float
    """WGS-84 longitude, degrees."""
    alt_m: float
    """Altitude above mean sea level, m."""
    groundspeed_mps: float
    """Horizontal speed over ground, m/s."""
    course_rad: float
    """Course over ground, rad, clockwise from true north, in [0, 2π)."""
    h_acc_m: Optional[float] = None
    """Horizontal position accuracy (1σ), m, where known."""
    v_acc_m: Optional[float] = None
    """Vertical position accuracy (1σ), m, where known."""
    vel_acc_mps: Optional[float] = None
    """Speed accuracy (1σ), m/s, where known."""
    satellites: Optional[int] = None
    """Satellites used, where known."""
    boot: int = 0
    delay_s: Optional[float] = None
    """Receiver lag, s: the fix describes the vehicle at ``time_s - delay_s``
    (the decoders fill it from the log or the config: mavekf/decode/gps_delay.py);
    None = unknown, the estimator's own default."""
    antenna_m: Optional[tuple] = None
    """Where the antenna is from the IMU, body axes (x forward, y right, z
    down), m: the fix is that point's position and velocity (the decoders
    fill it from the autopilot or the config: mavekf/decode/gps_antenna.py);
    None = at the IMU."""


class Estimate(NamedTuple):
    """What the estimator knows at ``time_s``; every ``*_sd`` is one standard
    deviation in the same unit. Unknown quantities are ``nan`` only here,
    inside the program; publishers never send a non-finite value.

    Build it by keyword (``Estimate(time_s=..., roll_rad=..., ...)``): 31
    fields by position are too easy to shift by one."""

    time_s: float
    """Autopilot clock of the last sample the estimate includes, s."""
    roll_rad: float
    """Roll φ of the body axes relative to NED (Z-Y-X Euler angles), rad."""
    pitch_rad: float
    """Pitch θ, rad, nose up positive."""
    yaw_rad: float
    """Heading ψ, rad, clockwise from true north, wrapped to (-π, π]."""
    roll_sd: float
    pitch_sd: float
    yaw_sd: float
    north_m: float
    """Position north of the navigation origin (first good GPS fix), m."""
    east_m: float
    """Position east of the navigation origin, m."""
    alt_m: float
    """Altitude above mean sea level, m."""
    north_sd: float
    east_sd: float
    alt_sd: float
    lat_deg: float
    """WGS-84 latitude of (north_m, east_m), degrees."""
    lon_deg: float
    """WGS-84 longitude, degrees, in [-180, 180)."""
    groundspeed_mps: float
    """Horizontal speed over ground, m/s."""
    course_rad: float
    """Course over ground, rad, clockwise from true north, in (-π, π]."""
    groundspeed_sd: float
    course_sd: float
    wind_north_mps: float
    """Velocity of the air mass towards north, m/s (NOT the direction it comes
    from); NaN where the estimator does not estimate the wind (the INS before
    its wind states start, and never on a multirotor), whatever
    ``health.navigation_ok`` says: WIND and WIND_COV are then not sent."""
    wind_east_mps: float
    """Velocity of the air mass towards east, m/s."""
    wind_north_sd: float
    wind_east_sd: float
    airspeed_mps: float
    """True airspeed, m/s: measured (pitot) where ``health.airspeed_measured``,
    else from the wind triangle."""
    airspeed_sd: float
    climb_rate_mps: float
    """Up positive, m/s."""
    climb_rate_sd: float
    p_rps: float
    """Filtered body rates used by the estimator (x, y, z body axes), rad/s."""
    q_rps: float
    r_rps: float
    health: "EstimatorHealth"
    """Flags and counters (:class:`EstimatorHealth`)."""


class EstimatorHealth(NamedTuple):
    """Flags and counters for status messages and logs."""

    attitude_ok: bool
    heading_ok: bool
    navigation_ok: bool
    """Position and velocity (and the wind, where it is estimated) are being corrected by GPS."""
    gps_ok: bool
    """A GPS fix was fused recently."""
    mag_used: bool
    """False in two-stage mode (no or distrusted magnetometer)."""
    airspeed_measured: bool
    """False when airspeed comes from the wind triangle instead of a sensor."""
    attitude_test_ratio: float
    """Largest normalised innovation of the last correction / gate (≤ 1 passes)."""
    heading_test_ratio: float
    navigation_test_ratio: float
    rejected: dict
    """Counts of gated or invalid inputs, by name."""
    resets: dict
    """Counts of stage resets, by stage name. State changes as text
    (initialised, GPS lost, stage reset, ...) come from the estimator's
    ``pop_events()``, for STATUSTEXT and logs."""


class Reference(NamedTuple):
    """Someone else's view of the state, for comparison only (never fused):
    the simulator's ground truth, or the autopilot's own estimate.

    ``source`` is ``"truth"`` (SIMSTATE / SIM_STATE / the simulator's
    NAMED_VALUE truth, HIL_STATE_QUATERNION), ``"autopilot"`` (ATTITUDE,
    GLOBAL_POSITION_INT, WIND, DataFlash ATT) or ``"autopilot2"`` (AHRS2,
    DataFlash AHR2). A message fills only the fields it carries; the rest stay
    ``None``. ``phase`` is the simulator's flight-phase label (climb, cruise,
    loiter, descent) where the log has one.
    """

    time_s: float
    source: str
    roll_rad: Optional[float] = None
    pitch_rad: Optional[float] = None
    yaw_rad: Optional[float] = None
    lat_deg: Optional[float] = None
    lon_deg: Optional[float] = None
    alt_m: Optional[float] = None
    vn_mps: Optional[float] = None
    ve_mps: Optional[float] = None
    vd_mps: Optional[float] = None
    wind_north_mps: Optional[float] = None
    wind_east_mps: Optional[float] = None
    airspeed_mps: Optional[float] = None
    phase: Optional[str] = None
    boot: int = 0
