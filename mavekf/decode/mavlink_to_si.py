"""MAVLink messages → SI samples: the one place MAVLink units become SI.

Used unchanged by the live daemon (``mavekf run``) and by replay: a
:class:`MavlinkDecoder` takes pymavlink message objects, one at a time, and returns
the :mod:`mavekf.samples` they carry (``ImuSample``, ``PressureSample``,
``GpsFix``, ``Reference``). Everything MAVLink-specific is settled here:

* **which sender**: the autopilot's sysid/compid from its HEARTBEAT (or the first
  MAV_COMP_ID_AUTOPILOT1 sender before one is seen, or the configured ids); our
  own compid-191 output, ground stations and other components are ignored
  (simulator truth is accepted from any component of the vehicle's system).
* **which sensor**: one IMU, one barometer and one GPS stream are fused
  (automatic choice by preference, with fall-back when the chosen one goes
  silent, or forced by config).
* **units** (MAVLink common/ardupilotmega definitions):

  ============================  ===============================================
  RAW_IMU (ArduPilot)           acc mG, gyro mrad/s, mag mgauss, temp cdegC
  SCALED_IMU / 2 / 3            same units, time_boot_ms
  HIGHRES_IMU (PX4)             SI already (m/s², rad/s, gauss, hPa, °C),
                                ``fields_updated`` bits say what is new
  SCALED_PRESSURE / 2           hPa, cdegC
  GPS_RAW_INT / GPS2_RAW        degE7, mm, cm/s, cdeg, HDOP×100, mm, mm/s
  ATTITUDE / AHRS2 / SIMSTATE   rad (lat/lng degE7)
  WIND (ardupilotmega)          direction the wind comes FROM, deg; speed m/s
  GLOBAL_POSITION_INT           degE7, mm, cm/s (NED)
  HIL_STATE_QUATERNION          quaternion, degE7, mm, cm/s
  ============================  ===============================================

  mG → m/s² is ×9.80665e-3. The accelerometer sign is kept: level and at rest
  RAW_IMU reads zacc ≈ -1000 mG and ImuSample reads az ≈ -9.81 m/s².
* **time** (:mod:`mavekf.decode.timebase`): the messages' own time fields,
  duplicates and repeats dropped, reordering dropped, reboots and time jumps
  detected (``boot`` counter in every sample, events in :attr:`events`).
* **airspeed**: ``diff_pa`` is passed on only when the HEARTBEAT says the vehicle
  is a fixed wing (or VTOL plane) AND the differential pressure is plausible. A
  copter's SCALED_PRESSURE.press_diff is a barometer delta, never airspeed; a
  plane without a sensor reports exactly 0. ``diff_pa`` is the dynamic pressure
  q = ½·ρ0·EAS² as the autopilot's calibration means it (ArduPilot:
  ½·ρ0·ARSPD_RATIO·Δp; PX4: ASPD_SCALE_1²·(Δp − SENS_DPRES_OFF)), with the
  parameters from PARAM_VALUE where the autopilot (or the tlog) gives them:
  :mod:`mavekf.decode.airspeed_calibration`. PX4 fills HIGHRES_IMU's pressures
  in Pa although the message says hPa; the unit is recognised by the static
  pressure's size.
* **magnetometer**: a reading only when the field changed since the last IMU
  message (an ArduPilot repeats its latest 10 Hz compass reading in every
  one; all zero: no compass), or when it stayed the same for
  ``STEADY_MAG_REPEAT_S`` while the gyro shows the vehicle at rest (a compass
  without noise, as ArduPilot SITL's, on the ground: the heading is not left
  to wait for the take-off).
* **the autopilot's own estimator**: EKF_STATUS_REPORT / ESTIMATOR_STATUS say
  when its attitude became good after it was not (:attr:`MavlinkDecoder.autopilot_ready`):
  the references are passed on throughout, and a comparison with them starts there.
* **bad values**: NaN/inf and physically absurd fields are rejected, counted by
  reason (:attr:`rejected`) and logged at most once per 10 s per reason.

Speed: replay decodes ~10⁵ messages/s, so :meth:`MavlinkDecoder.feed` is a dict
dispatch on the message type, chained comparisons for range checks (a NaN fails
every comparison, so one test catches NaN, inf and absurd), and nothing is built
but the NamedTuple samples. Nothing is logged on the good path.
"""

from __future__ import annotations

import logging
import math
import time as _time
from typing import Optional

from mavekf.config import InputConfig
from mavekf.constants import G0
from mavekf.decode.autopilot_params import AutopilotParams
from mavekf.decode.mag_age import MAX_INTERVAL_S, MagAge, checked_setting
from mavekf.decode.timebase import DUPLICATE, REORDERED, DecoderBookkeeping, TimeBase
from mavekf.samples import GpsFix, ImuSample, PressureSample, Reference

log = logging.getLogger("mavekf.decode")

G_MG = G0 / 1000.0
"""m/s² per milli-g."""
DEG7 = 1e-7
CDEG_RAD = math.pi / 18000.0
DEG_RAD = math.pi / 180.0
_EMPTY = ()
# The references of the messages a simulator sends at 50-100 Hz (ATTITUDE,
# SIMSTATE, SIM_STATE, its NAMED_VALUE_FLOAT truth: half of a replay's messages)
# are built positionally, all 16 fields in Reference's order: by keyword,
# NamedTuple's __new__ costs ~0.5 µs more (tests/decode/test_units.py checks the order).
_new_ref = tuple.__new__
assert len(Reference._fields) == 16 and Reference._fields[-1] == "boot"

STEADY_MAG_REPEAT_S = MAX_INTERVAL_S
"""An IMU message's magnetometer field unchanged this long, on a vehicle at
rest, is passed again as a reading (``_new_mag``). No shorter than
mag_age's longest tracked interval: a repeat passed again must not be taken
for the compass's rate, which sets every reading's age."""
STILL_RATE_SQ = 0.05 ** 2
"""At rest for that: |ω| below 0.05 rad/s (3°/s: 1.5° of heading in
``STEADY_MAG_REPEAT_S``, several counts of a real compass)."""

# MAV_TYPE values of aircraft that fly on a wing (and may carry a pitot tube).
FIXED_WING_TYPES = frozenset({1, 16, 19, 20, 21, 22, 23, 24, 25})
_NOT_AUTOPILOT_TYPES = frozenset({6, 18, 26, 27, 30, 31})  # GCS, onboard controller, gimbal, ADSB, camera, charging station
MAV_AUTOPILOT_INVALID = 8
MAV_AUTOPILOT_ARDUPILOTMEGA = 3
_ARDUPILOT_OR_UNKNOWN = (None, MAV_AUTOPILOT_ARDUPILOTMEGA)  # RAW_IMU before the first HEARTBEAT: ArduPilot's message
MAV_COMP_ID_AUTOPILOT1 = 1

IMU_PRIORITY = ("HIGHRES_IMU", "RAW_IMU", "SCALED_IMU", "SCALED_IMU2", "SCALED_IMU3")
_IMU_INSTANCE = {"SCALED_IMU2": 1, "SCALED_IMU3": 2}
"""The autopilot's IMU behind each message, from 0 (the others: the first; for the GPS antenna's lever arm)."""
PRESSURE_PRIORITY = ("SCALED_PRESSURE", "HIGHRES_IMU", "SCALED_PRESSURE2")
GPS_PRIORITY = ("GPS_RAW_INT", "GPS2_RAW")
PHASES = {0: "climb", 1: "cruise", 2: "loiter", 3: "descent"}
TRUTH_TYPES = frozenset({"SIMSTATE", "SIM_STATE", "HIL_STATE_QUATERNION", "NAMED_VALUE_FLOAT", "NAMED_VALUE_INT"})


class _Selector:
    """Chooses one stream of a kind (IMU, pressure, GPS): the configured one, or
    in ``auto`` the most preferred seen, falling back to another when the chosen
    one has been silent for ``silence_s`` of autopilot time *and the other kept
    sending meanwhile*: a gap common to every stream (the telemetry link lost
    packets: a 4 Hz tlog has 2-4 s holes in all its IMU messages at once) is
    no reason to switch, and switching to another IMU with its own biases and
    calibration residuals, then back when the first resumes, is worse for the
    estimator than waiting."""

    __slots__ = ("kind", "priority", "auto", "selected", "last_t", "silence_s", "events", "seen")

    def __init__(self, kind: str, priority: tuple, choice: str, silence_s: float, events: list):
        self.kind = kind
        self.priority = {name: i for i, name in enumerate(priority)}
        self.auto = choice == "auto"
        if not self.auto and choice not in self.priority:
            from mavekf.config import ConfigError

            raise ConfigError(f"input.{kind}_source: {choice!r} is not one of auto, {', '.join(priority)}")
        self.selected = None if self.auto else choice
        self.last_t: float | None = None
        self.silence_s = silence_s
        self.events = events
        self.seen: dict = {}  # last time of each stream not selected

    def take(self, name: str, t: float) -> bool:
        """Slow path, called when ``name`` is not the selected stream."""
        if not self.auto:
            return False
        sel = self.selected
        if sel is not None and self.priority[name] > self.priority[sel]:
            prev = self.seen.get(name)
            self.seen[name] = t
            last = self.last_t
            if last is None or not (t - last > self.silence_s):
                return False
            if prev is None or not (prev > last) or t - prev > self.silence_s:
                # this stream was silent too (a common gap), or is only now
                # appearing after a silence of its own: wait for a second sample
                return False
        self.selected = name
        self.last_t = t
        text = f"{self.kind} source: {name}" + (f" (was {sel})" if sel else "")
        self.events.append(("source", text))
        return True


class MavlinkDecoder(DecoderBookkeeping):
    """Turns pymavlink messages from one autopilot into SI samples.

    ``feed(msg)`` returns a sequence of samples (an empty tuple when the message
    carries none). After each call, :attr:`events` may hold ``(kind, text)`` tuples
    (``"reboot"``, ``"jump"``, ``"source"``, ``"vehicle"``): the pipeline pops them
    and resets the estimator on ``reboot`` and ``jump``.

    Counters (plain dicts, for status lines and replay summaries):
    :attr:`received` per MAVLink type from the autopilot, :attr:`accepted` per
    sample kind, :attr:`rejected` per ``"TYPE.reason"``, :attr:`ignored` per
    reason (other senders, not the selected sensor).
    """

    def __init__(self, config: Optional[InputConfig] = None, own_compid: int = 191):
        cfg = config or InputConfig()
        self.config = cfg
        self.own_compid = own_compid
        self.events: list = []
        self.tb = TimeBase(cfg.reboot_back_s, cfg.max_time_jump_s, cfg.time_confirm)
        self.tb.events = self.events  # one list for both
        self.sysid: Optional[int] = None
        self.compid: Optional[int] = None
        self._sys = -1  # fast-path copies (an int compare is cheaper than None checks)
        self._comp = -1
        self.vehicle_type: Optional[int] = None
        self.autopilot_type: Optional[int] = None
        """MAV_AUTOPILOT of the source (3 ArduPilot, 12 PX4), from its HEARTBEAT."""
        self.fixed_wing = False
        self.received: dict = {}
        self.accepted = {"imu": 0, "pressure": 0, "gps": 0, "reference": 0}
        self.rejected: dict = {}
        self.ignored: dict = {}
        self._log_t: dict = {}
        self.imu = _Selector("imu", IMU_PRIORITY, cfg.imu_source, cfg.source_silence_s, self.events)
        self.pressure = _Selector("pressure", PRESSURE_PRIORITY, cfg.pressure_source, cfg.source_silence_s, self.events)
        self.gps = _Selector("gps", GPS_PRIORITY, cfg.gps_source, 2.0 * cfg.source_silence_s + 1.0, self.events)
        # Range limits in each message's own units (precomputed: no conversion on the hot path).
        self._acc_mg = cfg.max_accel_mps2 / G_MG
        self._gyro_mrad = cfg.max_rate_rps * 1000.0
        self._mag_mg = cfg.max_mag_gauss * 1000.0
        self._acc = cfg.max_accel_mps2
        self._gyro = cfg.max_rate_rps
        self._mag = cfg.max_mag_gauss
        self._pmin_hpa = cfg.min_static_pa / 100.0
        self._pmax_hpa = cfg.max_static_pa / 100.0
        self._last_mag: dict = {}
        checked_setting(cfg.mag_delay_s)
        self._mag_age: dict = {}  # message name -> MagAge
        self._last_press: dict = {}
        self._last_gps: dict = {}
        self._last_gps_tu: dict = {}  # name -> (boot, time_usec) of the last accepted fix
        self._diff_seen = cfg.airspeed == "on"
        self.autopilot_params = AutopilotParams(cfg, self.events)
        self.airspeed_cal = self.autopilot_params.airspeed
        self._imu_delay = self.autopilot_params.imu
        self._trim = self.autopilot_params.trim
        self.imu_delay_s = 0.0
        """What the last IMU sample's time was moved back by, s (imu_delay.py): the pipeline
        carries each estimate that far forward again (mavekf.estimation.estimate_lead)."""
        self._other_diff: Optional[tuple] = None  # (time, hPa) of the primary airspeed sensor when it rides in a stream not selected
        self._highres_pa = None  # HIGHRES_IMU pressures in Pa (PX4) rather than hPa: decided on the first one
        self.autopilot_ready: dict = {}
        """{boot: autopilot time, s} where the autopilot's own estimator first said its
        attitude is good after saying it was not (EKF_STATUS_REPORT, ESTIMATOR_STATUS):
        before it, its ATTITUDE is an estimate still converging (ArduPlane SITL's DCM
        reads 15-20° of pitch on a level aircraft in its first 10 s), so a comparison
        with it starts there (mavekf replay's summary). A boot whose first report
        already says "good", or that never says so (an autopilot whose EKF is off, its
        attitude DCM's), has no entry: nothing shows when its estimate became usable."""
        self._not_ready_boots: set = set()
        self._dispatch = {
            "HEARTBEAT": self._heartbeat,
            "RAW_IMU": self._raw_imu,
            "SCALED_IMU": self._scaled_imu,
            "SCALED_IMU2": self._scaled_imu,
            "SCALED_IMU3": self._scaled_imu,
            "HIGHRES_IMU": self._highres_imu,
            "SCALED_PRESSURE": self._scaled_pressure,
            "SCALED_PRESSURE2": self._scaled_pressure,
            "GPS_RAW_INT": self._gps_raw,
            "GPS2_RAW": self._gps_raw,
            "ATTITUDE": self._attitude,
            "AHRS2": self._ahrs2,
            "WIND": self._wind,
            "GLOBAL_POSITION_INT": self._global_position,
            "SIMSTATE": self._simstate,
            "SIM_STATE": self._sim_state,
            "HIL_STATE_QUATERNION": self._hil_state_q,
            "NAMED_VALUE_FLOAT": self._named_float,
            "NAMED_VALUE_INT": self._named_int,
            "PARAM_VALUE": self._param_value,
            "STATUSTEXT": self._statustext,
            "EKF_STATUS_REPORT": self._estimator_status,
            "ESTIMATOR_STATUS": self._estimator_status,
        }
        self.message_types = frozenset(self._dispatch)
        """The message types this decoder reads (a source need decode no others)."""
        if cfg.sysid and cfg.compid:
            self._lock(cfg.sysid, cfg.compid, "configured")

    # ----------------------------------------------------------------- public

    def feed(self, msg):
        """Decode one pymavlink message; returns a (possibly empty) sequence of samples."""
        t = msg._type
        handler = self._dispatch.get(t)
        if handler is None:
            return _EMPTY
        hdr = msg._header
        if hdr.srcComponent != self._comp or hdr.srcSystem != self._sys:
            return self._other_sender(msg, hdr, handler)
        received = self.received
        try:
            received[t] += 1
        except KeyError:
            received[t] = 1
        return handler(msg)

    # --------------------------------------------------------- sender choice

    def _lock(self, sysid: int, compid: int, why: str) -> None:
        self.sysid, self.compid = sysid, compid
        self._sys, self._comp = sysid, compid
        self.events.append(("vehicle", f"autopilot is sysid {sysid} compid {compid} ({why})"))

    def _other_sender(self, msg, hdr, handler):
        sysid, compid = hdr.srcSystem, hdr.srcComponent
        t = msg._type
        if compid == self.own_compid:
            self._ignore("own_output")
            return _EMPTY
        if self.sysid is None:
            cfg = self.config
            if cfg.sysid and sysid != cfg.sysid or cfg.compid and compid != cfg.compid:
                self._ignore("other_sender")
                return _EMPTY
            if t == "HEARTBEAT":
                if msg.autopilot == MAV_AUTOPILOT_INVALID or msg.type in _NOT_AUTOPILOT_TYPES:
                    self._ignore("not_an_autopilot")
                    return _EMPTY
                self._lock(sysid, compid, "HEARTBEAT")
            elif compid == MAV_COMP_ID_AUTOPILOT1 and sysid not in (0, 255) and t not in TRUTH_TYPES:
                # a log that starts (or lives) without the autopilot's HEARTBEAT
                self._lock(sysid, compid, f"first {t}, no HEARTBEAT yet")
            else:
                self._ignore("before_autopilot")
                return _EMPTY
            self.received[t] = self.received.get(t, 0) + 1
            return handler(msg)
        if sysid == self.sysid and t in TRUTH_TYPES:
            # the simulator may send its truth from another component of the vehicle
            self.received[t] = self.received.get(t, 0) + 1
            return handler(msg)
        self._ignore("other_sender")
        return _EMPTY

    def _ignore(self, reason: str) -> None:
        self.ignored[reason] = self.ignored.get(reason, 0) + 1

    # --------------------------------------------------------- rejections

    def _reject(self, key: str, detail: str = "", level: int = logging.WARNING):
        self.rejected[key] = n = self.rejected.get(key, 0) + 1
        now = _time.monotonic()
        if now - self._log_t.get(key, -1e9) >= self.config.reject_log_interval_s:
            self._log_t[key] = now
            log.log(level, "rejected %s%s (%d so far)", key, f": {detail}" if detail else "", n)
        return _EMPTY

    def _reject_time(self, code: int, t: str):
        if code == DUPLICATE:
            return self._reject(t + ".duplicate", level=logging.DEBUG)
        if code == REORDERED:
            return self._reject(t + ".reordered", level=logging.INFO)
        return self._reject(t + ".time_suspect", "stamp far from the autopilot clock")

    def _bad_values(self, t: str, values) -> tuple:
        if all(math.isfinite(v) for v in values):
            return self._reject(t + ".absurd", "value outside the physical range")
        return self._reject(t + ".nonfinite", "NaN or infinite field")

    # ------------------------------------------------------------ handlers

    def _heartbeat(self, m):
        self.autopilot_type = m.autopilot
        vt = m.type
        if vt != self.vehicle_type:
            self.vehicle_type = vt
            self.fixed_wing = vt in FIXED_WING_TYPES
            self.events.append(("vehicle", f"vehicle type {vt} ({'fixed wing: airspeed sensor may be used' if self.fixed_wing else 'not a fixed wing: press_diff ignored'})"))
        return _EMPTY

    def _new_mag(self, key, t, mx, my, mz, scale, rate_sq):
        """A new reading in IMU message ``key`` (None: none, or the last one
        again). ``rate_sq``: the message's |ω|², (rad/s)²."""
        if mx == 0 and my == 0 and mz == 0:
            return None
        last = self._last_mag.get(key)
        cur = (mx, my, mz)
        if last is not None and last[0] == cur:
            # the compass did not update since the last IMU message (ArduPilot
            # repeats its latest 10 Hz reading in every one). But a compass
            # without noise (ArduPilot SITL's) on a vehicle at rest never
            # changes: a field unchanged for STEADY_MAG_REPEAT_S while the gyro
            # shows no rotation is the field now, passed again (else the
            # heading waits for the take-off). Time back: a reboot, a new reading.
            dt = t - last[1]
            if dt >= 0.0 and (dt < STEADY_MAG_REPEAT_S or rate_sq >= STILL_RATE_SQ):
                return None
        self._last_mag[key] = (cur, t)
        return (mx * scale, my * scale, mz * scale)

    def _age_of_mag(self, key: str, t: float) -> float:
        """The age of a new reading of stream ``key`` at ``t`` (mag_age.py):
        an ArduPilot's IMU messages (RAW_IMU, SCALED_IMU, and HIGHRES_IMU
        where it sends one) carry its 10 Hz compass mean, anything else a
        reading as it was taken (HIGHRES_IMU before a HEARTBEAT: PX4's)."""
        ma = self._mag_age.get(key)
        if ma is None:
            ma = self._mag_age[key] = MagAge(self.config.mag_delay_s)
        if self._ardupilot_imu(key):
            return ma.averaged(t)
        return ma.sampled()

    def _ardupilot_imu(self, key: str) -> bool:
        """Whether IMU message ``key`` is an ArduPilot's: its filtered IMU
        (imu_delay.py) and 10 Hz compass mean (mag_age.py)."""
        if key == "HIGHRES_IMU":
            return self.autopilot_type == MAV_AUTOPILOT_ARDUPILOTMEGA
        return self.autopilot_type in _ARDUPILOT_OR_UNKNOWN

    def _raw_imu(self, m):
        t = m.time_usec * 1e-6
        sel = self.imu
        if sel.selected != "RAW_IMU" and not sel.take("RAW_IMU", t):
            self._ignore("imu_not_selected")
            return _EMPTY
        sel.last_t = t
        return self._imu_mg(m, "RAW_IMU", t)

    def _scaled_imu(self, m):
        name = m._type
        t = m.time_boot_ms * 1e-3
        sel = self.imu
        if sel.selected != name and not sel.take(name, t):
            self._ignore("imu_not_selected")
            return _EMPTY
        sel.last_t = t
        return self._imu_mg(m, name, t)

    def _imu_mg(self, m, name, t):
        ax, ay, az, gx, gy, gz = m.xacc, m.yacc, m.zacc, m.xgyro, m.ygyro, m.zgyro
        a, g = self._acc_mg, self._gyro_mrad
        if not (-a < ax < a and -a < ay < a and -a < az < a and -g < gx < g and -g < gy < g and -g < gz < g):
            return self._bad_values(name, (ax, ay, az, gx, gy, gz))
        code = self.tb.stamp(name, t)
        if code:
            return self._reject_time(code, name)
        mx, my, mz = m.xmag, m.ymag, m.zmag
        k = self._mag_mg
        if -k < mx < k and -k < my < k and -k < mz < k:
            mag = self._new_mag(name, t, mx, my, mz, 1e-3, (gx * gx + gy * gy + gz * gz) * 1e-6)
        else:
            mag = None
            self._reject(name + ".absurd_mag", "magnetometer field out of range")
        temp = getattr(m, "temperature", 0)  # a MAVLink 2 extension field
        self.accepted["imu"] += 1
        age = self._age_of_mag(name, t) if mag is not None else 0.0
        # stamped at its time of validity, behind the autopilot's own low-pass (imu_delay.py)
        t, age, self.imu_delay_s = self._imu_delay.stamp(t, age, self.autopilot_type in _ARDUPILOT_OR_UNKNOWN)
        s = ImuSample(t, gx * 1e-3, gy * 1e-3, gz * 1e-3, ax * G_MG, ay * G_MG, az * G_MG, mag, temp * 0.01 if temp else None,
                      self.tb.boot, age)
        # board axes -> the vehicle's, as the autopilot reports its attitude (ahrs_trim.py)
        return [self._trim.sample(s) if self._trim.active else s]

    def _highres_imu(self, m):
        t = m.time_usec * 1e-6
        fu = m.fields_updated or 0x1FFF  # 0: the sender does not say; take all as new
        out = []
        imu = self.imu
        want_imu = fu & 0x3F and (imu.selected == "HIGHRES_IMU" or imu.take("HIGHRES_IMU", t))
        psel = self.pressure
        want_p = fu & 0x200 and (psel.selected == "HIGHRES_IMU" or psel.take("HIGHRES_IMU", t))
        if not (want_imu or want_p):
            self._ignore("imu_not_selected")
            return _EMPTY
        code = self.tb.stamp("HIGHRES_IMU", t)
        if code:
            return self._reject_time(code, "HIGHRES_IMU")
        temp = m.temperature
        temp = temp if -80.0 < temp < 150.0 else None
        if want_imu:
            imu.last_t = t
            ax, ay, az, gx, gy, gz = m.xacc, m.yacc, m.zacc, m.xgyro, m.ygyro, m.zgyro
            a, g = self._acc, self._gyro
            if not (-a < ax < a and -a < ay < a and -a < az < a and -g < gx < g and -g < gy < g and -g < gz < g):
                self._bad_values("HIGHRES_IMU", (ax, ay, az, gx, gy, gz))
            else:
                mag = None
                if fu & 0x1C0:
                    mx, my, mz = m.xmag, m.ymag, m.zmag
                    k = self._mag
                    if -k < mx < k and -k < my < k and -k < mz < k:
                        mag = self._new_mag("HIGHRES_IMU", t, mx, my, mz, 1.0, gx * gx + gy * gy + gz * gz)
                    else:
                        self._bad_values("HIGHRES_IMU.mag", (mx, my, mz))
                self.accepted["imu"] += 1
                age = self._age_of_mag("HIGHRES_IMU", t) if mag is not None else 0.0
                # PX4's samples are unfiltered (unless configured); an ArduPilot's are its filtered ones
                ti, age, self.imu_delay_s = self._imu_delay.stamp(t, age, self._ardupilot_imu("HIGHRES_IMU"))
                sample = ImuSample(ti, gx, gy, gz, ax, ay, az, mag, temp, self.tb.boot, age)
                # an ArduPilot that sends HIGHRES_IMU sends its board's axes there too (ahrs_trim.py; PX4 has no AHRS_TRIM)
                out.append(self._trim.sample(sample) if self._trim.active else sample)
        if want_p:
            psel.last_t = t
            pa, dp = m.abs_pressure, m.diff_pressure
            if self._highres_pa is None and 10.0 < pa < 120000.0:
                # no atmosphere has 1200 hPa, and 1200 Pa is 29 km up: the size says the unit
                self._highres_pa = pa > 1200.0
                if self._highres_pa:
                    self.events.append(("source", "HIGHRES_IMU pressures are in Pa (PX4's convention), not hPa"))
            if self._highres_pa:
                pa, dp = pa * 0.01, dp * 0.01
            p = self._pressure_sample("HIGHRES_IMU", t, pa, dp if fu & 0x400 else None, temp)
            if p is not None:
                out.append(p)
        return out

    def _scaled_pressure(self, m):
        name = m._type
        t = m.time_boot_ms * 1e-3
        sel = self.pressure
        if sel.selected != name and not sel.take(name, t):
            if name == "SCALED_PRESSURE2" and self.airspeed_cal.primary == 1:
                # ARSPD_PRIMARY=1: the autopilot's airspeed sensor 2 travels here
                self._other_diff = (t, m.press_diff)
            self._ignore("pressure_not_selected")
            return _EMPTY
        sel.last_t = t
        pa = m.press_abs
        if not (self._pmin_hpa < pa < self._pmax_hpa and -1e4 < m.press_diff < 1e4):
            return self._bad_values(name + ".pressure", (pa, m.press_diff))
        code = self.tb.stamp(name, t)
        if code:
            return self._reject_time(code, name)
        p = self._pressure_sample(name, t, pa, m.press_diff, m.temperature * 0.01)
        return _EMPTY if p is None else [p]

    def _pressure_sample(self, name, t, press_abs, press_diff, temp):
        """Shared by SCALED_PRESSURE* and HIGHRES_IMU (both in hPa); ``temp`` is the
        barometer's temperature, °C (PressureSample carries one temperature)."""
        if not (self._pmin_hpa < press_abs < self._pmax_hpa):
            self._bad_values(name + ".pressure", (press_abs,))
            return None
        cur = (press_abs, press_diff, temp)
        if self._last_press.get(name) == cur:
            # ArduPilot sends SCALED_PRESSURE at the stream rate and repeats the
            # last barometer reading in between: fusing it again would double-count it.
            self._reject(name + ".repeat", level=logging.DEBUG)
            return None
        self._last_press[name] = cur
        if temp is not None and not (-80.0 < temp < 150.0):
            temp = None
        diff = None
        cal = self.airspeed_cal
        px4 = self.autopilot_type == 12
        sensor = 1 if name == "SCALED_PRESSURE2" else 0
        if not px4 and cal.primary == 1 and name == "SCALED_PRESSURE":
            # the autopilot flies on sensor 2, whose Δp rides in SCALED_PRESSURE2
            od = self._other_diff
            press_diff = od[1] if od is not None and abs(t - od[0]) < 0.5 else None
            sensor = 1
        if press_diff is not None and (self.fixed_wing or self.config.airspeed == "on") and self.config.airspeed != "off" and (px4 or cal.usable(sensor)):
            dp = press_diff * 100.0
            d = cal.q_px4(dp) if px4 else cal.q_ardupilot(sensor, dp)
            if not px4 and cal.calibrating(sensor, t):
                self._reject(name + ".pitot_calibrating", "the autopilot is measuring the pitot's zero", level=logging.INFO)
            elif not (self.config.min_diff_pa < d < self.config.max_diff_pa):
                self._reject(name + ".diff_implausible", f"{d!r} Pa is no pitot reading", level=logging.INFO)
            elif dp != 0.0 or self._diff_seen:
                # exactly 0 before any non-zero reading: a plane without a sensor
                self._diff_seen = True
                diff = d
        self.accepted["pressure"] += 1
        return PressureSample(t, press_abs * 100.0, diff, temp, self.tb.boot)

    def _gps_raw(self, m):
        name = m._type
        tb = self.tb
        tu = m.time_usec
        key = (tu, m.fix_type, m.lat, m.lon, m.alt, m.vel, m.cog)
        if self._last_gps.get(name) == key:
            # same fix again (ArduPilot sends GPS_RAW_INT at the stream rate, not the receiver's)
            return self._reject(name + ".duplicate", level=logging.DEBUG)
        now = tb.now
        if now is None:
            return self._reject(name + ".no_clock", "GPS before any timed message", level=logging.INFO)
        sel = self.gps
        if sel.selected != name and not sel.take(name, now):
            self._ignore("gps_not_selected")
            return _EMPTY
        sel.last_t = now
        last_tu = self._last_gps_tu.get(name)
        if tu and last_tu is not None and last_tu[0] == tb.boot and 0 < last_tu[1] - tu < 10_000_000:
            # an older fix arriving late (reordered link, a duplicate of an
            # earlier packet): fusing it would move the filter back in time
            return self._reject(name + ".reordered", level=logging.INFO)
        fix = m.fix_type
        lat, lon, alt, vel, cog = m.lat * DEG7, m.lon * DEG7, m.alt * 1e-3, m.vel, m.cog
        if vel == 65535:
            if fix >= 2:
                return self._reject(name + ".no_velocity", "fix without ground speed")
            vel = 0
        if cog == 65535:
            cog = 0
        if fix >= 2 and not (-90.0 <= lat <= 90.0 and -180.0 <= lon <= 180.0 and -1000.0 < alt < 50000.0 and vel < 30000 and cog <= 36000):
            return self._bad_values(name, (lat, lon, alt))
        t = tb.aux(tu * 1e-6) if tu else now
        if t is None:
            t = now
        # MAVLink 2 extensions (absent when decoded with a MAVLink 1 dialect module)
        h_acc = getattr(m, "h_acc", 0)
        v_acc = getattr(m, "v_acc", 0)
        vel_acc = getattr(m, "vel_acc", 0)
        eph, epv = m.eph, m.epv
        k = self.config.hdop_sigma_m
        h = h_acc * 1e-3 if h_acc else (eph * 0.01 * k if k and 0 < eph < 65535 else None)
        v = v_acc * 1e-3 if v_acc else (epv * 0.01 * k if k and 0 < epv < 65535 else None)
        sats = m.satellites_visible
        # remembered only once accepted: a bad packet in between must not let
        # a repeat of the last good fix through
        self._last_gps[name] = key
        if tu:
            self._last_gps_tu[name] = (tb.boot, tu)
        self.accepted["gps"] += 1
        if fix >= 3:
            self.gps_alt_m = alt
        course = cog * CDEG_RAD
        if course >= 2.0 * math.pi:
            course -= 2.0 * math.pi
        return [GpsFix(t, fix, lat, lon, alt, vel * 0.01, course, h, v, vel_acc * 1e-3 if vel_acc else None, None if sats == 255 else sats, tb.boot,
                       self.autopilot_params.gps.delay_s,
                       self.autopilot_params.antenna.fix_offset(1 if name == "GPS2_RAW" else 0, _IMU_INSTANCE.get(self.imu.selected or "", 0)))]

    def _param_value(self, m):
        pid = m.param_id
        if isinstance(pid, bytes):
            pid = pid.decode("ascii", "replace")
        self.autopilot_params.param(pid.rstrip("\x00"), m.param_value)
        return _EMPTY

    def _statustext(self, m):
        text = m.text
        if isinstance(text, bytes):
            text = text.decode("ascii", "replace")
        self.autopilot_params.statustext(text.rstrip("\x00"), self.tb.now)
        return _EMPTY

    def _estimator_status(self, m):
        """ArduPilot's EKF_STATUS_REPORT / PX4's ESTIMATOR_STATUS: bit 0 (EKF_ATTITUDE /
        ESTIMATOR_ATTITUDE) the attitude is good; ArduPilot's bit 10 EKF_UNINITIALIZED
        (PX4's bit 10 is a GPS glitch) that its EKF was never healthy."""
        flags = m.flags
        good = flags & 1 and not (flags & 1024 and m._type == "EKF_STATUS_REPORT")
        boot = self.tb.boot
        if not good:
            self._not_ready_boots.add(boot)
        elif boot in self._not_ready_boots and boot not in self.autopilot_ready and (t := self.tb.now) is not None:
            self.autopilot_ready[boot] = t
            self.events.append(("autopilot_estimator", f"the autopilot's estimator reports its attitude good "
                                f"({m._type} flags 0x{flags:x}), after it did not"))
        return _EMPTY

    # ----------------------------------------------------------- references

    def _ref(self, r):
        self.accepted["reference"] += 1
        return [r]

    def _attitude(self, m):
        t = m.time_boot_ms * 1e-3
        r, p, y = m.roll, m.pitch, m.yaw
        if not (-7.0 < r < 7.0 and -7.0 < p < 7.0 and -7.0 < y < 7.0):
            return self._bad_values("ATTITUDE", (r, p, y))
        code = self.tb.stamp("ATTITUDE", t)
        if code:
            return self._reject_time(code, "ATTITUDE")
        return self._ref(_new_ref(Reference, (t, "autopilot", r, p, y, None, None, None, None, None, None, None, None, None, None, self.tb.boot)))

    def _ahrs2(self, m):
        t = self.tb.now
        r, p, y = m.roll, m.pitch, m.yaw
        if t is None or not (-7.0 < r < 7.0 and -7.0 < p < 7.0 and -7.0 < y < 7.0 and -1000 < m.altitude < 50000):
            return self._bad_values("AHRS2", (r, p, y, m.altitude)) if t is not None else _EMPTY
        lat, lon = m.lat, m.lng
        # 0 is how ArduPilot says "not known yet" (before the EKF origin is set): no value, counted
        has_pos = not self.no_position(lat * DEG7, lon * DEG7)
        has_alt = has_pos and m.altitude != 0.0
        if not has_pos:
            self._ignore("AHRS2.no_position")
        elif not has_alt:
            self._ignore("AHRS2.no_altitude")
        return self._ref(Reference(t, "autopilot2", r, p, y, lat * DEG7 if has_pos else None, lon * DEG7 if has_pos else None,
                                   self.msl_or_none("AHRS2", m.altitude) if has_alt else None, boot=self.tb.boot))

    def _wind(self, m):
        t = self.tb.now
        d, s = m.direction, m.speed
        if t is None or not (-720.0 < d < 720.0 and 0.0 <= s < 200.0):
            return self._bad_values("WIND", (d, s)) if t is not None else _EMPTY
        a = d * DEG_RAD  # direction the wind comes FROM: the air moves the opposite way
        return self._ref(Reference(t, "autopilot", wind_north_mps=-s * math.cos(a), wind_east_mps=-s * math.sin(a), boot=self.tb.boot))

    def _global_position(self, m):
        t = m.time_boot_ms * 1e-3
        code = self.tb.stamp("GLOBAL_POSITION_INT", t)
        if code:
            return self._reject_time(code, "GLOBAL_POSITION_INT")
        lat, lon = m.lat * DEG7, m.lon * DEG7
        if not (-90.0 <= lat <= 90.0 and -180.0 <= lon <= 180.0):
            return self._bad_values("GLOBAL_POSITION_INT", (lat, lon))
        if self.no_position(lat, lon):  # "no position yet" (before the EKF origin): no value, counted
            self._ignore("GLOBAL_POSITION_INT.no_position")
            return _EMPTY
        alt = m.alt * 1e-3
        if m.alt == 0:
            self._ignore("GLOBAL_POSITION_INT.no_altitude")
        return self._ref(Reference(t, "autopilot", lat_deg=lat, lon_deg=lon,
                                   alt_m=self.msl_or_none("GLOBAL_POSITION_INT", alt) if m.alt != 0 else None,
                                   vn_mps=m.vx * 0.01, ve_mps=m.vy * 0.01, vd_mps=m.vz * 0.01, boot=self.tb.boot))

    def _simstate(self, m):
        if self.autopilot_params.gps.source == "default":
            self.autopilot_params.gps.simulator()  # ArduPilot SITL's own truth message
        t = self.tb.now
        r, p, y = m.roll, m.pitch, m.yaw
        if t is None or not (-7.0 < r < 7.0 and -7.0 < p < 7.0 and -7.0 < y < 7.0):
            return self._bad_values("SIMSTATE", (r, p, y)) if t is not None else _EMPTY
        return self._ref(_new_ref(Reference, (t, "truth", r, p, y, m.lat * DEG7, m.lng * DEG7, None, None, None, None, None, None, None, None, self.tb.boot)))

    def _sim_state(self, m):
        t = self.tb.now
        r, p, y = m.roll, m.pitch, m.yaw
        if t is None or not (-7.0 < r < 7.0 and -7.0 < p < 7.0 and -7.0 < y < 7.0 and -1000.0 < m.alt < 50000.0):
            return self._bad_values("SIM_STATE", (r, p, y, m.alt)) if t is not None else _EMPTY
        lat_i = getattr(m, "lat_int", 0)
        lon_i = getattr(m, "lon_int", 0)
        lat = lat_i * DEG7 if lat_i else m.lat
        lon = lon_i * DEG7 if lon_i else m.lon
        vn, ve, vd = m.vn, m.ve, m.vd
        if not (-300.0 < vn < 300.0 and -300.0 < ve < 300.0 and -300.0 < vd < 300.0):
            vn = ve = vd = None
        return self._ref(_new_ref(Reference, (t, "truth", r, p, y, lat, lon, m.alt, vn, ve, vd, None, None, None, None, self.tb.boot)))

    def _hil_state_q(self, m):
        t = self.tb.aux(m.time_usec * 1e-6)
        if t is None:
            return _EMPTY
        w, x, y, z = m.attitude_quaternion
        n = w * w + x * x + y * y + z * z
        if not (0.5 < n < 1.5):
            return self._bad_values("HIL_STATE_QUATERNION", (w, x, y, z))
        roll = math.atan2(2.0 * (w * x + y * z), 1.0 - 2.0 * (x * x + y * y))
        pitch = math.asin(max(-1.0, min(1.0, 2.0 * (w * y - z * x))))
        yaw = math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))
        return self._ref(Reference(t, "truth", roll, pitch, yaw, m.lat * DEG7, m.lon * DEG7, m.alt * 1e-3, m.vx * 0.01, m.vy * 0.01, m.vz * 0.01, airspeed_mps=m.true_airspeed * 0.01, boot=self.tb.boot))

    def _named_float(self, m):
        name = m.name
        if name not in ("TRUE_WN", "TRUE_WE", "TRUE_VA"):
            return _EMPTY
        t = self.tb.aux(m.time_boot_ms * 1e-3)
        v = m.value
        if t is None:
            return _EMPTY
        if not (-300.0 < v < 300.0):
            return self._bad_values("NAMED_VALUE_FLOAT", (v,))
        if name == "TRUE_WN":
            return self._ref(_new_ref(Reference, (t, "truth", None, None, None, None, None, None, None, None, None, v, None, None, None, self.tb.boot)))
        if name == "TRUE_WE":
            return self._ref(_new_ref(Reference, (t, "truth", None, None, None, None, None, None, None, None, None, None, v, None, None, self.tb.boot)))
        return self._ref(_new_ref(Reference, (t, "truth", None, None, None, None, None, None, None, None, None, None, None, v, None, self.tb.boot)))

    def _named_int(self, m):
        if m.name != "PHASE":
            return _EMPTY
        t = self.tb.aux(m.time_boot_ms * 1e-3)
        phase = PHASES.get(m.value)
        if t is None or phase is None:
            return _EMPTY
        return self._ref(Reference(t, "truth", phase=phase, boot=self.tb.boot))
