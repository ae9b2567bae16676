"""MAVLink out, as ArduPilot sends it: units, rates, stream requests, acks.

The simulator's own unit conversions (the estimator's decoder must be
written independently; sharing this code would share its mistakes):

=================  ============================================================
RAW_IMU            time_usec = boot µs; x/y/zacc = specific force / 9.80665 ×
                   1000 (mG, level at rest zacc ≈ -1000); x/y/zgyro = rad/s ×
                   1000 (mrad/s); x/y/zmag = gauss × 1000 (mgauss, body axes
                   after the autopilot's compass orientation/offsets); id 0;
                   temperature = IMU die °C × 100 (cdegC). Rounded to nearest.
SCALED_IMU2        the second IMU + compass (own residuals), same units,
                   time_boot_ms. Off by default (``--scaled-imu2``).
SCALED_PRESSURE    time_boot_ms; press_abs, press_diff in hPa (Pa / 100);
                   temperature = baro die cdegC; temperature_press_diff =
                   airspeed-sensor cdegC. press_diff is ArduPilot's Δp, the
                   pressure the probe delivers: EAS = √(ARSPD_RATIO·Δp), so
                   Δp = EAS²/ARSPD_RATIO = ½ρVa²·(2/1.225)/ARSPD_RATIO.
GPS_RAW_INT        time_usec = boot µs at which the fix reached the autopilot;
                   lat/lon degE7; alt mm MSL; eph/epv = HDOP/VDOP × 100; vel
                   cm/s ground speed; cog cdeg [0, 36000); h_acc/v_acc mm;
                   vel_acc mm/s; fix_type 3, or 1 (NO_FIX, zero position,
                   eph/epv/cog 65535) in an outage. A stream faster than the
                   5 Hz receiver repeats the same fix (same time_usec).
ATTITUDE           truth (ArduPilot SITL with AHRS_EKF_TYPE=10): roll, pitch,
                   yaw rad (yaw in (-π, π]), body rates rad/s.
SIMSTATE           truth: roll, pitch, yaw rad; xacc..zacc specific force m/s²;
                   xgyro..zgyro rad/s; lat, lng degE7.
SIM_STATE          truth: q1..q4 (body->NED, scalar first), roll, pitch, yaw,
                   accelerations (specific force m/s²), gyros rad/s, lat/lon
                   deg (float), alt m MSL, std_dev_horz/vert 0, vn/ve/vd m/s,
                   lat_int/lon_int degE7.
NAMED_VALUE_FLOAT  time_boot_ms; TRUE_WN/TRUE_WE/TRUE_WD: wind (air moving
                   TOWARDS) north/east/down m/s incl. turbulence; TRUE_VA m/s.
NAMED_VALUE_INT    PHASE: 0 climb, 1 cruise, 2 loiter, 3 descent; 1 Hz and on
                   every change.
HEARTBEAT          FIXED_WING, ARDUPILOTMEGA, AUTO (custom_mode 10), armed.
SYSTEM_TIME        time_unix_usec (fixed boot epoch + flight time), time_boot_ms.
=================  ============================================================

Commands: COMMAND_LONG MAV_CMD_SET_MESSAGE_INTERVAL (param2 µs; 0 default,
-1 stop; fastest 1 kHz), MAV_CMD_GET_MESSAGE_INTERVAL, MAV_CMD_REQUEST_MESSAGE
(AUTOPILOT_VERSION or any streamed message), REQUEST_DATA_STREAM (ArduPilot's
stream groups; no ack, as ArduPilot). COMMAND_ACK ACCEPTED, or UNSUPPORTED
for other commands and unknown message ids. PARAM_REQUEST_READ (by name or
index) and PARAM_REQUEST_LIST are answered with PARAM_VALUE from the small
table ``Emitter.params`` (the airspeed sensor's, the GPS lag, the INS
filter and the board's AHRS trim: the parameters an estimator needs,
ArduPilot's names; integers sent as float values, as ArduPilot does); an
unknown name gets no answer, as from ArduPilot.
"""

from __future__ import annotations

import math

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from .parameters import G0

SYSID, COMPID = 1, 1

# name: (msg id, default Hz)
MESSAGES = {
    "HEARTBEAT": (0, 1.0),
    "SYSTEM_TIME": (2, 1.0),
    "RAW_IMU": (27, 100.0),
    "SCALED_IMU2": (116, 0.0),
    "SCALED_PRESSURE": (29, 20.0),
    "GPS_RAW_INT": (24, 5.0),
    "ATTITUDE": (30, 10.0),
    "SIMSTATE": (164, 50.0),
    "SIM_STATE": (108, 50.0),
    "NAMED_VALUE_FLOAT": (251, 10.0),
    "NAMED_VALUE_INT": (252, 1.0),
}
ID_TO_NAME = {mid: n for n, (mid, _) in MESSAGES.items()}
IMU_MESSAGES = ("RAW_IMU", "SCALED_IMU2")
# ArduPilot GCS_MAVLink stream groups (those of our messages in them)
STREAMS = {
    mavlink.MAV_DATA_STREAM_RAW_SENSORS: ("RAW_IMU", "SCALED_IMU2", "SCALED_PRESSURE"),
    mavlink.MAV_DATA_STREAM_EXTENDED_STATUS: ("GPS_RAW_INT",),
    mavlink.MAV_DATA_STREAM_EXTRA1: ("ATTITUDE", "SIMSTATE"),
    mavlink.MAV_DATA_STREAM_EXTRA3: ("SYSTEM_TIME",),
}
MIN_INTERVAL_US = 1000  # 1 kHz

BASE_MODE = (mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | mavlink.MAV_MODE_FLAG_AUTO_ENABLED
             | mavlink.MAV_MODE_FLAG_GUIDED_ENABLED | mavlink.MAV_MODE_FLAG_STABILIZE_ENABLED
             | mavlink.MAV_MODE_FLAG_SAFETY_ARMED)
PLANE_MODE_AUTO = 10


def _i16(v: float) -> int:
    v = int(round(v))
    return 32767 if v > 32767 else (-32768 if v < -32768 else v)


def _u16(v: float) -> int:
    v = int(round(v))
    return 65535 if v > 65535 else (0 if v < 0 else v)


def _u32(v: float) -> int:
    v = int(round(v))
    return 4294967295 if v > 4294967295 else (0 if v < 0 else v)


class Emitter:
    """Turns the simulation into MAVLink packets; ``tick()`` after each step.

    ``sink(packet_bytes, t_us)`` receives each packet with its flight time."""

    def __init__(self, sim, sink, default_rates: dict | None = None, send_attitude: bool = True,
                 send_truth: bool = True):
        self.sim = sim
        self.sink = sink
        self.mav = mavlink.MAVLink(None, srcSystem=SYSID, srcComponent=COMPID)
        self.mav.robust_parsing = True
        rates = {n: hz for n, (_, hz) in MESSAGES.items()}
        if not send_attitude:
            rates["ATTITUDE"] = 0.0
        if not send_truth:
            for n in ("SIMSTATE", "SIM_STATE", "NAMED_VALUE_FLOAT", "NAMED_VALUE_INT"):
                rates[n] = 0.0
        rates.update(default_rates or {})
        self.default_interval = {n: (int(round(1e6 / hz)) if hz > 0 else 0) for n, hz in rates.items()}
        self.interval = dict(self.default_interval)
        self.next_due = {n: 0 for n in MESSAGES}
        self.boot_offset_us = 0
        self.offline_until_us = -1
        self.last_phase = None
        self.counts = {n: 0 for n in MESSAGES}
        self.counts["COMMAND_ACK"] = 0
        self.epoch_us = int(round(sim.p.mission.epoch_unix_s * 1e6))
        self.reboots_done = set()
        self.commands_seen = 0
        ratio = sim.p.sensors.arspd_ratio
        i8, i16, r32 = mavlink.MAV_PARAM_TYPE_INT8, mavlink.MAV_PARAM_TYPE_INT16, mavlink.MAV_PARAM_TYPE_REAL32
        self.params = {  # name: (value, MAV_PARAM_TYPE), in the order PARAM_REQUEST_LIST sends them
            "SYSID_THISMAV": (float(SYSID), i8),
            "ARSPD_TYPE": (100.0, i8),  # 100 = SITL
            "ARSPD_USE": (1.0, i8),
            "ARSPD_OFFSET": (0.0, r32),
            "ARSPD_RATIO": (ratio, r32),
            "ARSPD_PRIMARY": (0.0, i8),
            "ARSPD2_TYPE": (0.0, i8),
            "ARSPD2_RATIO": (2.0, r32),
            # ArduPilot SITL's name for the age of a fix (libraries/SITL/SIM_GPS.cpp)
            "SIM_GPS1_LAG_MS": (float(round(sim.p.sensors.gps_lag_s * 1e3)), i16),
            # the INS low-pass whose delay the IMU messages carry (SensorParams.ins_filter_hz)
            "INS_GYRO_FILTER": (float(sim.p.sensors.ins_filter_hz), i16),
            "INS_ACCEL_FILTER": (float(sim.p.sensors.ins_filter_hz), i16),
            # the board's tilt on the airframe from the level calibration (SensorParams.board_trim_deg)
            "AHRS_TRIM_X": (math.radians(sim.p.sensors.board_trim_deg[0]), r32),
            "AHRS_TRIM_Y": (math.radians(sim.p.sensors.board_trim_deg[1]), r32),
            # where the GPS antenna is (SensorParams.gps_antenna_m; the IMU at the origin: INS_POS1_* 0)
            "GPS_POS1_X": (float(sim.p.sensors.gps_antenna_m[0]), r32),
            "GPS_POS1_Y": (float(sim.p.sensors.gps_antenna_m[1]), r32),
            "GPS_POS1_Z": (float(sim.p.sensors.gps_antenna_m[2]), r32),
        }
        self.counts["PARAM_VALUE"] = 0

    # ------------------------------------------------------------- helpers
    def _pack(self, msg) -> bytes:
        buf = msg.pack(self.mav)
        self.mav.seq = (self.mav.seq + 1) % 256
        return buf

    def _send(self, msg, t_us):
        self.sink(self._pack(msg), t_us)

    def boot_us(self, t_us: int) -> int:
        return max(0, t_us - self.boot_offset_us)

    def set_interval(self, name: str, interval_us: int, now_us: int):
        self.interval[name] = interval_us
        if interval_us > 0:
            self.next_due[name] = now_us

    # ---------------------------------------------------------- encoders
    def _encode(self, name, t_us):
        sim, T, mv = self.sim, self.sim.truth, self.mav
        bu = self.boot_us(t_us)
        bms = (bu // 1000) & 0xFFFFFFFF
        if name == "RAW_IMU" or name == "SCALED_IMU2":
            acc, gyr, mag, die = sim.imu_reading(t_us, second=(name == "SCALED_IMU2"))
            k = 1000.0 / G0
            args = (_i16(acc[0] * k), _i16(acc[1] * k), _i16(acc[2] * k),
                    _i16(gyr[0] * 1000.0), _i16(gyr[1] * 1000.0), _i16(gyr[2] * 1000.0),
                    _i16(mag[0] * 1000.0), _i16(mag[1] * 1000.0), _i16(mag[2] * 1000.0))
            if name == "RAW_IMU":
                return [mv.raw_imu_encode(bu, *args, 0, _i16(die * 100.0))]
            return [mv.scaled_imu2_encode(bms, *args, _i16(die * 100.0))]
        if name == "ATTITUDE":
            return [mv.attitude_encode(bms, T.roll, T.pitch, T.yaw, T.p, T.q, T.r)]
        if name == "SIMSTATE":
            return [mv.simstate_encode(T.roll, T.pitch, T.yaw, T.sf[0], T.sf[1], T.sf[2], T.p, T.q, T.r,
                                       int(round(T.lat * 1e7)), int(round(T.lon * 1e7)))]
        if name == "SIM_STATE":
            q = T.quat
            return [mv.sim_state_encode(q[0], q[1], q[2], q[3], T.roll, T.pitch, T.yaw, T.sf[0], T.sf[1], T.sf[2],
                                        T.p, T.q, T.r, T.lat, T.lon, T.h, 0.0, 0.0, T.vn, T.ve, T.vd,
                                        int(round(T.lat * 1e7)), int(round(T.lon * 1e7)))]
        if name == "SCALED_PRESSURE":
            ps, tb, dp, tp = sim.baro_reading()
            return [mv.scaled_pressure_encode(bms, ps / 100.0, dp / 100.0, _i16(tb * 100.0), _i16(tp * 100.0))]
        if name == "GPS_RAW_INT":
            f = sim.gps_fix
            fu = self.boot_us(f.time_us)
            if f.fix_type < 2:
                return [mv.gps_raw_int_encode(fu, f.fix_type, 0, 0, 0, 65535, 65535, 0, 65535, f.satellites,
                                              0, 0, 0, 0, 0, 0)]
            lat = math.degrees(sim.lat0 + f.north / sim.r_merid)
            lon = math.degrees(sim.lon0 + f.east / (sim.r_prime * math.cos(sim.lat0)))
            cog = _u16(math.degrees(f.course) * 100.0) % 36000
            return [mv.gps_raw_int_encode(fu, f.fix_type, int(round(lat * 1e7)), int(round(lon * 1e7)),
                                          int(round(f.alt * 1000.0)), _u16(f.hdop * 100), _u16(f.vdop * 100),
                                          _u16(f.groundspeed * 100.0), cog, f.satellites, 0,
                                          _u32(f.h_acc * 1000.0), _u32(f.v_acc * 1000.0),
                                          _u32(f.vel_acc * 1000.0), 0, 0)]
        if name == "NAMED_VALUE_FLOAT":
            w = T.wind
            return [mv.named_value_float_encode(bms, b"TRUE_WN", w[0]),
                    mv.named_value_float_encode(bms, b"TRUE_WE", w[1]),
                    mv.named_value_float_encode(bms, b"TRUE_WD", w[2]),
                    mv.named_value_float_encode(bms, b"TRUE_VA", T.va)]
        if name == "NAMED_VALUE_INT":
            return [mv.named_value_int_encode(bms, b"PHASE", T.phase)]
        if name == "HEARTBEAT":
            return [mv.heartbeat_encode(mavlink.MAV_TYPE_FIXED_WING, mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA,
                                        BASE_MODE, PLANE_MODE_AUTO, mavlink.MAV_STATE_ACTIVE)]
        if name == "SYSTEM_TIME":
            return [mv.system_time_encode(self.epoch_us + t_us, bms)]
        raise KeyError(name)

    # ---------------------------------------------------------------- tick
    def _reboot_check(self, t_us: int) -> bool:
        """True while the autopilot is offline (rebooting)."""
        for f in self.sim.faults.of("reboot"):
            s_us, e_us = int(round(f.start * 1e6)), int(round(f.end * 1e6))
            if s_us <= t_us < e_us:
                return True
            if t_us >= e_us and f not in self.reboots_done:
                self.reboots_done.add(f)
                self.boot_offset_us = e_us
                self.mav.seq = 0
                self.interval = dict(self.default_interval)
                for n in self.next_due:
                    self.next_due[n] = t_us
                self.last_phase = None
        return False

    def tick(self):
        sim = self.sim
        now = sim.t_us
        if self.sim.faults and self._reboot_check(now):
            for n in self.next_due:  # nothing goes out; do not build a backlog
                self.next_due[n] = now + self.interval[n] if self.interval[n] else now
            return
        dt = sim.dt_us
        imu_out = not (sim.faults and sim.faults.active("imu_dropout", sim.t))
        # IMU first: samples inside the last step come before the step's end
        for name in IMU_MESSAGES:
            iv = self.interval[name]
            if iv <= 0:
                continue
            nd = self.next_due[name]
            if nd < now - dt:
                nd = now - dt + iv if iv < dt else now
            while nd <= now:
                if imu_out:
                    for m in self._encode(name, nd):
                        self._send(m, nd)
                    self.counts[name] += 1
                nd += iv
            self.next_due[name] = nd
        T = sim.truth
        phase_changed = T.phase != self.last_phase
        for name in MESSAGES:
            if name in IMU_MESSAGES:
                continue
            iv = self.interval[name]
            if iv <= 0:
                continue
            nd = self.next_due[name]
            due = nd <= now or (name == "NAMED_VALUE_INT" and phase_changed)
            if not due:
                continue
            for m in self._encode(name, now):
                self._send(m, now)
            self.counts[name] += 1
            nd += iv
            self.next_due[name] = nd if nd > now else now + iv
        self.last_phase = T.phase

    # ------------------------------------------------------------ commands
    def handle(self, msg) -> None:
        """React to an incoming message (from any link)."""
        now = self.sim.t_us
        if self.sim.faults and self._reboot_check(now):
            return
        mtype = msg.get_type()
        if mtype == "COMMAND_LONG":
            if msg.target_system not in (0, SYSID):
                return
            self.commands_seen += 1
            res = self._command(msg, now)
            self.counts["COMMAND_ACK"] += 1
            self._send(self.mav.command_ack_encode(msg.command, res, 0, 0, msg.get_srcSystem(),
                                                   msg.get_srcComponent()), now)
        elif mtype == "COMMAND_INT":
            if msg.target_system not in (0, SYSID):
                return
            self.commands_seen += 1
            self.counts["COMMAND_ACK"] += 1
            self._send(self.mav.command_ack_encode(msg.command, mavlink.MAV_RESULT_UNSUPPORTED, 0, 0,
                                                   msg.get_srcSystem(), msg.get_srcComponent()), now)
        elif mtype in ("PARAM_REQUEST_READ", "PARAM_REQUEST_LIST"):
            if msg.target_system in (0, SYSID):
                self._param_request(msg, now)
        elif mtype == "REQUEST_DATA_STREAM":
            if msg.target_system not in (0, SYSID):
                return
            self.commands_seen += 1
            sid, hz, on = msg.req_stream_id, msg.req_message_rate, msg.start_stop
            groups = STREAMS.values() if sid == mavlink.MAV_DATA_STREAM_ALL else [STREAMS.get(sid, ())]
            for g in groups:
                for n in g:
                    self.set_interval(n, int(round(1e6 / hz)) if (on and hz > 0) else 0, now)

    def _param_request(self, msg, now: int) -> None:
        if msg.get_type() == "PARAM_REQUEST_LIST":
            for name in self.params:
                self._param_value(name, now)
            return
        names = list(self.params)
        pid = msg.param_id
        pid = (pid.decode("ascii", "replace") if isinstance(pid, bytes) else pid).rstrip("\x00")
        i = msg.param_index
        if 0 <= i < len(names):
            self._param_value(names[i], now)
        elif i < 0 and pid in self.params:
            self._param_value(pid, now)

    def log_parameters(self, write, now: int) -> None:
        """The parameter table, once, as a ground station's tlog holds it after fetching the
        list at connect (MAVProxy does): a log made without a client still says the
        airspeed calibration and the simulator's GPS lag. ``write(frame, t_us)`` is the tlog's
        alone: the live outputs see what ArduPilot sends unasked, which is no parameter."""
        for name in self.params:
            write(self._pack(self._param_message(name)), now)

    def _param_message(self, name: str):
        value, ptype = self.params[name]
        names = list(self.params)
        return self.mav.param_value_encode(name.encode(), value, ptype, len(names), names.index(name))

    def _param_value(self, name: str, now: int) -> None:
        self.counts["PARAM_VALUE"] += 1
        self._send(self._param_message(name), now)

    def _command(self, msg, now) -> int:
        c = msg.command
        if c == mavlink.MAV_CMD_SET_MESSAGE_INTERVAL:
            name = ID_TO_NAME.get(int(msg.param1))
            if name is None:
                return mavlink.MAV_RESULT_UNSUPPORTED
            iv = msg.param2
            if iv == 0:
                self.set_interval(name, self.default_interval[name], now)
            elif iv < 0:
                self.set_interval(name, 0, now)
            else:
                self.set_interval(name, max(MIN_INTERVAL_US, int(round(iv))), now)
            return mavlink.MAV_RESULT_ACCEPTED
        if c == mavlink.MAV_CMD_GET_MESSAGE_INTERVAL:
            name = ID_TO_NAME.get(int(msg.param1))
            if name is None:
                return mavlink.MAV_RESULT_UNSUPPORTED
            iv = self.interval[name]
            self._send(self.mav.message_interval_encode(int(msg.param1), iv if iv > 0 else -1), now)
            return mavlink.MAV_RESULT_ACCEPTED
        if c == mavlink.MAV_CMD_REQUEST_MESSAGE:
            mid = int(msg.param1)
            if mid == mavlink.MAVLINK_MSG_ID_AUTOPILOT_VERSION:
                caps = (mavlink.MAV_PROTOCOL_CAPABILITY_MAVLINK2 | mavlink.MAV_PROTOCOL_CAPABILITY_COMMAND_INT)
                self._send(self.mav.autopilot_version_encode(caps, 0x04050600, 0, 0, 0, [0] * 8, [0] * 8, [0] * 8,
                                                             0, 0, 0, [0] * 18), now)
                return mavlink.MAV_RESULT_ACCEPTED
            name = ID_TO_NAME.get(mid)
            if name is None:
                return mavlink.MAV_RESULT_UNSUPPORTED
            for m in self._encode(name, now):
                self._send(m, now)
            return mavlink.MAV_RESULT_ACCEPTED
        return mavlink.MAV_RESULT_UNSUPPORTED
