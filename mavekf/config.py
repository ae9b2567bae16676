"""One configuration object, loadable from TOML, with documented defaults.

The configuration is a tree of dataclasses. Each leaf field carries its unit in
its name or its docstring; the defaults suit the paper's sensor set. A TOML
file only needs the values it changes::

    [estimator.attitude]
    accel_noise_mps2 = 0.5

Unknown keys and wrongly typed values are errors that name the key, never a
silent default: a typo in a tuning file must not fly.
"""

from __future__ import annotations

import dataclasses
import math
import sys
import typing
from pathlib import Path
from typing import Any, Optional

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib


class ConfigError(ValueError):
    """A configuration file or value that cannot be used, with the key path."""


def from_dict(cls: type, data: dict, path: str = "") -> Any:
    """Build dataclass ``cls`` from a (TOML) mapping, checking keys and types."""
    if not isinstance(data, dict):
        raise ConfigError(f"{path or 'config'}: expected a table, got {type(data).__name__}")
    hints = typing.get_type_hints(cls)
    fields = {f.name: f for f in dataclasses.fields(cls)}
    kwargs = {}
    for key, value in data.items():
        where = f"{path}.{key}" if path else key
        if key not in fields:
            known = ", ".join(sorted(fields))
            raise ConfigError(f"{where}: unknown key (known here: {known})")
        kwargs[key] = v = _coerce(hints[key], value, where)
        if key.endswith("_rate_hz") and v is not None and v < 0:
            raise ConfigError(f"{where}: a rate cannot be negative, got {v!r} (0 turns the message off)")
    return cls(**kwargs)


def _coerce(hint: Any, value: Any, where: str) -> Any:
    origin = typing.get_origin(hint)
    args = typing.get_args(hint)
    if dataclasses.is_dataclass(hint):
        return from_dict(hint, value, where)
    if origin is typing.Union or (origin is not None and str(origin) == "<class 'types.UnionType'>"):
        if value is None and type(None) in args:
            return None
        inner = [a for a in args if a is not type(None)]
        return _coerce(inner[0], value, where)
    if hint is float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ConfigError(f"{where}: expected a number, got {value!r}")
        if not math.isfinite(value):
            raise ConfigError(f"{where}: must be finite, got {value!r}")
        return float(value)
    if hint is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise ConfigError(f"{where}: expected an integer, got {value!r}")
        return value
    if hint is bool:
        if not isinstance(value, bool):
            raise ConfigError(f"{where}: expected true or false, got {value!r}")
        return value
    if hint is str:
        if not isinstance(value, str):
            raise ConfigError(f"{where}: expected a string, got {value!r}")
        return value
    if origin in (tuple, list):
        if not isinstance(value, (list, tuple)):
            raise ConfigError(f"{where}: expected an array, got {value!r}")
        if origin is tuple and args and args[-1] is not Ellipsis:
            if len(value) != len(args):
                raise ConfigError(f"{where}: expected {len(args)} values, got {len(value)}")
            return tuple(_coerce(a, v, f"{where}[{i}]") for i, (a, v) in enumerate(zip(args, value)))
        item = args[0] if args else Any
        out = [_coerce(item, v, f"{where}[{i}]") for i, v in enumerate(value)]
        return tuple(out) if origin is tuple else out
    return value


def to_dict(obj: Any) -> dict:
    """A dataclass tree as plain TOML-writable data (``None`` fields left out)."""
    out = {}
    for f in dataclasses.fields(obj):
        value = getattr(obj, f.name)
        if value is None:
            continue
        if dataclasses.is_dataclass(value):
            value = to_dict(value)
        elif isinstance(value, tuple):
            value = [list(v) if isinstance(v, tuple) else v for v in value]
        out[f.name] = value
    return out


def load_toml(cls: type, path: str | Path) -> Any:
    """Load dataclass ``cls`` from a TOML file, with errors that name the file."""
    path = Path(path)
    try:
        data = tomllib.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise ConfigError(f"{path}: no such config file") from None
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{path}: not valid TOML: {exc}") from None
    try:
        return from_dict(cls, data)
    except ConfigError as exc:
        raise ConfigError(f"{path}: {exc}") from None


def dumps_toml(obj: Any, comments: bool = False) -> str:
    """``obj`` as TOML; with ``comments`` every key is preceded by its field's
    docstring as ``#`` lines (what ``mavekf run --print-config`` shows)."""
    import tomli_w

    text = tomli_w.dumps(to_dict(obj))
    if not comments:
        return text
    classes = _section_classes(obj)
    out, section = [], ""
    for line in text.splitlines():
        stripped = line.strip()
        if stripped.startswith("[") and stripped.endswith("]"):
            section = stripped.strip("[]")
        elif "=" in line and not line.startswith((" ", "\t")):
            doc = _field_docs(classes.get(section)).get(line.split("=", 1)[0].strip())
            if doc:
                out.extend("# " + d if d else "#" for d in doc.splitlines())
        out.append(line)
    return "\n".join(out) + "\n"


def _section_classes(obj: Any, path: str = "") -> dict:
    """{TOML table name: dataclass type} of a dataclass tree."""
    out = {path: type(obj)}
    for f in dataclasses.fields(obj):
        v = getattr(obj, f.name)
        if dataclasses.is_dataclass(v):
            out.update(_section_classes(v, f"{path}.{f.name}" if path else f.name))
    return out


def _field_docs(cls) -> dict:
    """{field: docstring} from the string literal under each annotated field
    of ``cls`` (and its bases), dedented."""
    import ast
    import inspect
    import textwrap

    if cls is None:
        return {}
    docs: dict = {}
    for klass in reversed(cls.__mro__[:-1]):
        try:
            tree = ast.parse(textwrap.dedent(inspect.getsource(klass)))
        except (OSError, TypeError, SyntaxError):
            continue
        body = tree.body[0].body if tree.body and isinstance(tree.body[0], ast.ClassDef) else []
        for a, b in zip(body, body[1:]):
            if (isinstance(a, ast.AnnAssign) and isinstance(a.target, ast.Name) and isinstance(b, ast.Expr)
                    and isinstance(b.value, ast.Constant) and isinstance(b.value.value, str)):
                docs[a.target.id] = inspect.cleandoc(b.value.value)
    return docs


# --------------------------------------------------------------------------
# The daemon's configuration file: [estimator] plus input, link, output,
# crosscheck and logging sections. `mavekf run --print-config` dumps it.
# --------------------------------------------------------------------------

from dataclasses import dataclass, field  # noqa: E402

from mavekf.estimation.settings import EstimatorConfig  # noqa: E402  (numpy-free dataclasses)


@dataclass
class InputConfig:
    """What the decoder accepts from the autopilot (mavekf.decode.mavlink_to_si)."""

    sysid: int = 0
    """Autopilot system id; 0 = take it from the first autopilot HEARTBEAT."""
    compid: int = 0
    """Autopilot component id; 0 = from its HEARTBEAT (normally 1)."""
    imu_source: str = "auto"
    """auto (HIGHRES_IMU > RAW_IMU > SCALED_IMU > SCALED_IMU2 > SCALED_IMU3) or one of them."""
    pressure_source: str = "auto"
    """auto (SCALED_PRESSURE > HIGHRES_IMU > SCALED_PRESSURE2) or one of them."""
    gps_source: str = "auto"
    """auto (GPS_RAW_INT > GPS2_RAW) or one of them."""
    airspeed: str = "auto"
    """auto: use press_diff only on a fixed wing (HEARTBEAT type) with a plausible
    reading; on: always (if plausible); off: never (two-stage air data)."""
    source_silence_s: float = 2.0
    """In auto mode, switch to another sensor stream when the chosen one has been
    silent this long (autopilot time, s)."""
    reboot_back_s: float = 5.0
    """A clock going back more than this (s) is a reboot candidate (a reboot restarts
    it near 0; real tlogs hold groups of packets delayed by over a second)."""
    max_time_jump_s: float = 10.0
    """A clock going forward more than this (s) is a time-jump candidate."""
    time_confirm: int = 3
    """Consecutive consistent stamps needed to believe a reboot or a jump."""
    max_accel_mps2: float = 320.0
    """Specific force beyond this (about 32 g) is absurd: rejected."""
    max_rate_rps: float = 40.0
    """Body rate beyond this (2300 °/s; the MPU-6050 saturates at 2000 °/s) is absurd."""
    max_mag_gauss: float = 20.0
    """Magnetic field beyond this is absurd (Earth's is ~0.25-0.65 gauss)."""
    min_static_pa: float = 1000.0
    max_static_pa: float = 120000.0
    min_diff_pa: float = -300.0
    """Differential pressure outside [min_diff_pa, max_diff_pa] is no pitot reading."""
    max_diff_pa: float = 8000.0
    """(Both limits apply to the dynamic pressure q after the calibration below.)"""
    airspeed_ratio: float = 0.0
    """ArduPilot ARSPD_RATIO of airspeed sensor 1 (SCALED_PRESSURE.press_diff,
    DataFlash ARSP I=0): EAS = sqrt(ratio * dp). 0 = the autopilot's (PARAM_VALUE
    on the link or in the tlog, PARM in a DataFlash log); > 0 = this value, which
    wins over the autopilot's (a disagreement is logged once)."""
    airspeed2_ratio: float = 0.0
    """The same for sensor 2 (ARSPD2_RATIO: SCALED_PRESSURE2, ARSP I=1)."""
    default_airspeed_ratio: float = 1.9936
    """ARSPD_RATIO used while neither the config nor the autopilot gives one
    (ArduPilot's default; an ideal probe would be 2/1.225 = 1.633)."""
    px4_airspeed_scale: float = 0.0
    """PX4 ASPD_SCALE_1 (CAS = scale * IAS); 0 = the autopilot's, 1 where unknown."""
    gps_delay_s: float = -1.0
    """GPS receiver lag, s: a fix describes the vehicle this long before its
    time stamp. < 0 = from the log or the autopilot (the simulator's
    SIM_GPS1_LAG_MS, GPS_DELAY_MS, ArduPilot's lag for the GPS_TYPE, PX4's
    EKF2_GPS_DELAY: mavekf/decode/gps_delay.py); >= 0 = this value, which
    wins (a disagreement is logged once). Every estimator uses it."""
    mag_delay_s: float = -1.0
    """Magnetometer age, s: how long before the IMU message that carries it a
    reading describes the field. < 0 = by the autopilot's way of reading its
    compass (ArduPilot: half the interval between new readings, 50 ms at its
    10 Hz; PX4: the time since the reading's stamp; mavekf/decode/mag_age.py);
    >= 0 = this value for every reading."""
    imu_filter_delay_s: float = -1.0
    """How far the IMU data lag their time stamps, s: the autopilot's own
    low-pass (ArduPilot: INS_GYRO_FILTER, a 2nd-order Butterworth, 11.3 ms at
    its default 20 Hz; PX4: 0; mavekf/decode/imu_delay.py). Each IMU sample
    is stamped that much before its message. < 0 = from the autopilot; >= 0
    = this value (a disagreement is logged once)."""
    ahrs_trim: str = "autopilot"
    """autopilot: turn the IMU data into the vehicle's body axes by the
    autopilot's AHRS trim (ArduPilot AHRS_TRIM_X/Y/Z, from PARAM_VALUE or
    DataFlash PARM; mavekf/decode/ahrs_trim.py), so the attitude is the one
    the autopilot's own means; off: keep the IMU board's axes."""
    default_gps_delay_s: float = 0.12
    """GPS lag while neither the config nor the log gives one: ArduPilot's
    figure for the u-blox 7/8 series (AP_GPS_UBLOX::get_lag), the most
    common receiver on both autopilots (PX4's EKF2_GPS_DELAY default is
    0.11 s)."""
    gps_antenna_m: tuple[float, ...] = ()
    """Where the GPS antenna is from the IMU, m, body axes [x forward, y
    right, z down]: each fix is that point's position and velocity (the
    full-state filter fuses the lever arm, the cascade moves the fix to the
    IMU first; VGO ignores it). [] = from the autopilot (ArduPilot GPS_POS1_X/Y/Z
    or GPS1_POS_* less INS_POS1_*, PX4 EKF2_GPS_POS_* less EKF2_IMU_POS_*;
    mavekf/decode/gps_antenna.py), at the IMU where it says nothing; a value
    wins (a disagreement is logged once)."""
    hdop_sigma_m: float = 0.0
    """If > 0 and the receiver gives no h_acc/v_acc: 1σ = HDOP (VDOP) × this, m."""
    reject_log_interval_s: float = 10.0
    """Log each rejection reason at most once per this many seconds."""

    def __post_init__(self) -> None:
        # the decoders' own checks of the timing and airspeed settings, run
        # when the file is read: a bad value is then one line naming the
        # file, not a traceback from inside the replay or the daemon
        from mavekf.decode.ahrs_trim import AhrsTrim
        from mavekf.decode.airspeed_calibration import AirspeedCalibration
        from mavekf.decode.gps_antenna import checked_setting as checked_antenna
        from mavekf.decode.gps_delay import GpsDelay
        from mavekf.decode.imu_delay import ImuFilterDelay
        from mavekf.decode.mag_age import checked_setting

        GpsDelay(self, [])
        ImuFilterDelay(self, [])
        checked_setting(self.mag_delay_s)
        AirspeedCalibration(self, [])
        AhrsTrim(self, [])
        checked_antenna(self.gps_antenna_m)


@dataclass
class LinkConfig:
    """Connections (mavekf.link.connections). URLs in pymavlink's forms."""

    master: str = ""
    """The autopilot link, e.g. /dev/serial0:921600, udpin:0.0.0.0:14550, tcp:HOST:PORT
    (the command line's --master wins)."""
    outs: tuple[str, ...] = ()
    """Further outputs for our estimates, e.g. udpout:192.168.1.10:14550 (added to --out)."""
    baud: int = 921600
    """Baud rate for a serial master given without ':BAUD'."""
    heartbeat_timeout_s: float = 0.0
    """Give up if no autopilot HEARTBEAT arrives within this time; 0 = wait forever."""
    silence_warning_s: float = 5.0
    """Warn when nothing at all has arrived from the master for this long (and say
    when data comes back); 0 = never."""
    request_streams: bool = True
    """Ask the autopilot for the sensor streams (SET_MESSAGE_INTERVAL, falling back to REQUEST_DATA_STREAM)."""
    imu_rate_hz: float = 100.0
    pressure_rate_hz: float = 20.0
    gps_rate_hz: float = 5.0
    attitude_rate_hz: float = 10.0
    """The autopilot's own ATTITUDE/AHRS2, for the cross-check."""
    stream_request_period_s: float = 15.0
    """Repeat the stream requests this often while a stream is missing."""
    reconnect_delay_s: float = 1.0
    """Wait between attempts to reopen a vanished serial device / link."""
    signing_key_file: str = ""
    """Sign our outgoing MAVLink 2 packets with this key (32 bytes raw, or 64 hex
    characters, or any passphrase, hashed with SHA-256); empty = no signing."""
    dialect: str = "ardupilotmega"


@dataclass
class OutputProfile:
    """The rates one kind of link gets, Hz (0 = not sent; unset = the ``[output]``
    rate of that message, which is also the most a profile can get: the
    pipeline schedules estimates at the ``[output]`` rates and a profile thins
    them out). HEARTBEAT (1 Hz) and answers to requests go on every link."""

    attitude_rate_hz: Optional[float] = None
    attitude_quaternion_rate_hz: Optional[float] = None
    wind_rate_hz: Optional[float] = None
    """WIND (ardupilotmega)."""
    wind_cov_rate_hz: Optional[float] = None
    """WIND_COV (what MAVSDK's Telemetry reads)."""
    position_rate_hz: Optional[float] = None
    """GLOBAL_POSITION_INT."""
    status_rate_hz: Optional[float] = None
    """ESTIMATOR_STATUS."""
    statustext: bool = True


def _light_profile() -> "OutputProfile":
    # ~0.6 kB/s: what the autopilot routes on to every other link, telemetry radio included
    return OutputProfile(attitude_rate_hz=10.0, attitude_quaternion_rate_hz=0.0, wind_rate_hz=1.0, wind_cov_rate_hz=1.0,
                         position_rate_hz=1.0, status_rate_hz=1.0)


PROFILE_NAMES = ("full", "light", "none")
"""Output profiles: ``full`` and ``light`` are tables in ``[output]``; ``none`` is
HEARTBEAT and answers only."""


@dataclass
class OutputConfig:
    """What we publish (mavekf.publish)."""

    sysid: int = 0
    """Our system id; 0 = the vehicle's."""
    compid: int = 191
    """Our component id (MAV_COMP_ID_ONBOARD_COMPUTER)."""
    attitude_rate_hz: float = 50.0
    """ATTITUDE and ATTITUDE_QUATERNION rate, Hz (at most one per IMU sample)."""
    attitude_every_sample: bool = False
    """Send ATTITUDE after every IMU sample (overrides attitude_rate_hz)."""
    wind_rate_hz: float = 5.0
    """WIND and WIND_COV, Hz."""
    position_rate_hz: float = 5.0
    """GLOBAL_POSITION_INT, Hz."""
    status_rate_hz: float = 1.0
    """ESTIMATOR_STATUS, Hz."""
    heartbeat_rate_hz: float = 1.0
    attitude: bool = True
    attitude_quaternion: bool = True
    wind: bool = True
    wind_cov: bool = True
    global_position: bool = True
    estimator_status: bool = True
    statustext: bool = True
    """STATUSTEXT on estimator state changes and cross-check warnings."""
    external_wind_estimate: bool = False
    """Hand our wind to the autopilot with MAV_CMD_EXTERNAL_WIND_ESTIMATE (ArduPilot 4.6+)."""
    external_wind_period_s: float = 60.0
    master_profile: str = "light"
    """Profile of what goes back on the autopilot's link (full, light or none). An
    autopilot routes what we send it on to its other links, telemetry radio
    included: keep this light."""
    out_profile: str = "full"
    """Profile of each --out / [link] outs; a URL's ``?profile=NAME`` wins
    (``udpout:10.0.0.2:14550?profile=light``)."""
    full: OutputProfile = field(default_factory=OutputProfile)
    """Every message at its [output] rate (~4.9 kB/s with the defaults)."""
    light: OutputProfile = field(default_factory=_light_profile)
    """ATTITUDE 10 Hz, no ATTITUDE_QUATERNION, WIND/WIND_COV/GLOBAL_POSITION_INT/ESTIMATOR_STATUS 1 Hz (~0.6 kB/s);
    rates an [output.light] table leaves out keep these values."""

    def profile(self, name: str) -> OutputProfile:
        """The profile called ``name`` (ValueError for an unknown name)."""
        if name == "none":
            return OutputProfile(0.0, 0.0, 0.0, 0.0, 0.0, 0.0, statustext=False)
        if name == "full":
            return self.full
        if name == "light":
            # a [output.light] table that sets some rates keeps the light defaults for the others
            given, light = self.light, _light_profile()
            return dataclasses.replace(light, **{f.name: getattr(given, f.name) for f in dataclasses.fields(given)
                                                 if getattr(given, f.name) is not None})
        raise ValueError(f"unknown output profile {name!r} (known: {', '.join(PROFILE_NAMES)})")


@dataclass
class CrosscheckConfig:
    """Our attitude against the autopilot's own ATTITUDE / AHRS2."""

    enabled: bool = True
    tilt_threshold_deg: float = 5.0
    """Roll or pitch difference that counts as disagreement, degrees."""
    yaw_threshold_deg: float = 20.0
    """Heading difference that counts as disagreement, degrees."""
    duration_s: float = 5.0
    """Warn when the disagreement lasts this long (autopilot time, s)."""
    repeat_s: float = 60.0
    """While it lasts, repeat the warning this often."""


@dataclass
class LoggingConfig:
    level: str = "INFO"
    """DEBUG, INFO, WARNING or ERROR (--log-level wins)."""
    status_interval_s: float = 10.0
    """One status line this often (wall clock, s); 0 = none."""
    file: str = ""
    """Also log to this file; empty = stderr only."""


@dataclass
class MavekfConfig:
    """Root of ``mavekf run --config FILE``."""

    estimator: EstimatorConfig = field(default_factory=EstimatorConfig)
    input: InputConfig = field(default_factory=InputConfig)
    link: LinkConfig = field(default_factory=LinkConfig)
    output: OutputConfig = field(default_factory=OutputConfig)
    crosscheck: CrosscheckConfig = field(default_factory=CrosscheckConfig)
    logging: LoggingConfig = field(default_factory=LoggingConfig)


def load_config(path: "str | Path | None" = None) -> MavekfConfig:
    """The daemon's configuration: defaults, or a TOML file (only changed keys needed)."""
    if path is None:
        return MavekfConfig()
    try:
        return load_toml(MavekfConfig, path)
    except (TypeError, ValueError) as exc:
        if isinstance(exc, ConfigError):
            raise
        raise ConfigError(f"{path}: {exc}") from None
