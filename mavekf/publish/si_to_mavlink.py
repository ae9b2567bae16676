"""SI estimate → MAVLink messages: the one place our output gets MAVLink units.

:class:`MavlinkEncoder` builds pymavlink message objects (ardupilotmega dialect,
MAVLink 2) from an :class:`~mavekf.samples.Estimate`; a :class:`MavlinkStream`
per link packs them into bytes with our own system/component ids (the
vehicle's sysid, compid 191 = MAV_COMP_ID_ONBOARD_COMPUTER by default), that
link's sequence number and, optionally, MAVLink 2 signing.

Conventions at this boundary:

* ``time_boot_ms`` / ``time_usec`` are on the *autopilot's* clock (the time of
  the IMU sample the estimate belongs to), so a ground station can line our
  ATTITUDE up with the autopilot's.
* ATTITUDE: rad, yaw in (-π, π]; ATTITUDE_QUATERNION: Hamilton, w first, NED→body.
* WIND (ardupilotmega): ``direction`` is where the wind comes FROM, degrees
  0..360 clockwise from true north (our state is the air's velocity *towards*
  north/east: direction = atan2(-we, -wn)), ``speed`` m/s, ``speed_z`` 0
  (not estimated).
* WIND_COV (common; what MAVSDK's Telemetry reads), as the message definition
  says: ``wind_x/y`` = towards north/east, m/s; ``horiz_accuracy`` = 1σ of our
  horizontal wind estimate, m/s; ``var_horiz`` = the wind's *variability*: 1σ
  of the 1 Hz low-passed wind estimate about its mean over the last minute
  (:class:`WindVariability`; despite the names, both are standard deviations),
  NaN for its first 10 s; vertical wind is not estimated: ``wind_z`` and
  ``var_vert`` NaN ("NaN if unknown"), ``vert_accuracy`` 0 ("0 if unknown");
  ``wind_alt`` our altitude (MSL), NaN without one.
* GLOBAL_POSITION_INT: degE7, mm above MSL, ``relative_alt`` above the first
  estimated altitude, velocity cm/s NED from ground speed and course, ``hdg``
  our heading in cdeg.
* ESTIMATOR_STATUS: flags from :class:`~mavekf.samples.EstimatorHealth`;
  ``mag_ratio`` = heading-stage test ratio, ``vel_ratio`` and
  ``pos_horiz_ratio`` = navigation-stage test ratio, ``tas_ratio`` =
  attitude-stage (accelerometer) test ratio; accuracies 1σ in m.

Nothing non-finite from the estimate is ever sent: a message whose values are
not all finite is skipped and counted in :attr:`MavlinkEncoder.skipped` (e.g.
WIND before the navigation stage has started). NaN goes out only where a
message's definition says "NaN if unknown" (the WIND_COV fields above).
"""

from __future__ import annotations

import hashlib
import math
import struct
from pathlib import Path
from typing import Optional

from pymavlink.dialects.v20 import ardupilotmega as mavlink

MAV_TYPE_ONBOARD_CONTROLLER = mavlink.MAV_TYPE_ONBOARD_CONTROLLER
MAV_AUTOPILOT_INVALID = mavlink.MAV_AUTOPILOT_INVALID
MAV_CMD_EXTERNAL_WIND_ESTIMATE = 43004
"""development.xml; not in the ardupilotmega dialect of pymavlink 2.4."""
TWO_PI = 2.0 * math.pi
_R2D = 180.0 / math.pi


def _finite(*values) -> bool:
    for v in values:
        if not (-1e300 < v < 1e300):
            return False
    return True


NAN_IF_UNKNOWN = {"WIND_COV": frozenset({"wind_z", "var_horiz", "var_vert", "wind_alt"})}
"""Fields whose MAVLink definition says "NaN if unknown" (and that we may not know)."""


def nonfinite_fields(msg) -> list:
    """Names of ``msg``'s float fields that are NaN or infinite where its
    definition does not allow it (what must never go on the wire)."""
    allowed = NAN_IF_UNKNOWN.get(msg._type, ())
    out = []
    for f in msg.fieldnames:
        v = getattr(msg, f)
        if isinstance(v, float) and not (-1e300 < v < 1e300) and not (f in allowed and v != v):
            out.append(f)
    return out


def euler_to_quaternion(roll: float, pitch: float, yaw: float) -> tuple:
    """ZYX Euler angles → unit quaternion (w, x, y, z) rotating NED into body."""
    cr, sr = math.cos(0.5 * roll), math.sin(0.5 * roll)
    cp, sp = math.cos(0.5 * pitch), math.sin(0.5 * pitch)
    cy, sy = math.cos(0.5 * yaw), math.sin(0.5 * yaw)
    return (
        cr * cp * cy + sr * sp * sy,
        sr * cp * cy - cr * sp * sy,
        cr * sp * cy + sr * cp * sy,
        cr * cp * sy - sr * sp * cy,
    )


def wind_from(wind_north_mps: float, wind_east_mps: float) -> tuple:
    """Air velocity towards N/E → (direction it comes FROM in degrees 0..360, speed m/s)."""
    speed = math.hypot(wind_north_mps, wind_east_mps)
    direction = math.degrees(math.atan2(-wind_east_mps, -wind_north_mps)) % 360.0
    return direction, speed


def load_signing_key(path: str | Path) -> bytes:
    """A MAVLink 2 signing key: 32 raw bytes, 64 hex characters, or a passphrase
    (hashed with SHA-256, as MAVProxy's ``signing setup`` does)."""
    data = Path(path).read_bytes()
    if len(data) == 32:
        return data
    text = data.decode("utf-8", "replace").strip()
    try:
        raw = bytes.fromhex(text)
        if len(raw) == 32:
            return raw
    except ValueError:
        pass
    if not text:
        raise ValueError(f"{path}: empty signing key file")
    return hashlib.sha256(text.encode("utf-8")).digest()


class WindVariability:
    """WIND_COV ``var_horiz``: how much the wind varies, not how well we know it.

    The MAVLink definition: "variability of wind in XY, 1-STD estimated from a
    1 Hz lowpassed wind estimate". The wind estimate (north, east) goes through
    a first-order low-pass with a 1 Hz cut-off; the variability is the standard
    deviation of that about its exponentially weighted mean (time constant
    ``window_s``), both components together: σ = √(σ_N² + σ_E²). It is unknown
    (NaN) until ``min_s`` of wind have been seen, and restarts after a gap or
    when the clock goes back (a reboot).
    """

    def __init__(self, cutoff_hz: float = 1.0, window_s: float = 60.0, min_s: float = 10.0, max_gap_s: float = 5.0):
        self.tau = 1.0 / (TWO_PI * cutoff_hz)
        self.window_s = window_s
        self.min_s = min_s
        self.max_gap_s = max_gap_s
        self._t = None

    def update(self, t: float, wind_n: float, wind_e: float) -> None:
        if not _finite(t, wind_n, wind_e):
            return
        last = self._t
        if last is not None and t <= last:
            if t == last:
                return
            last = None  # clock went back
        if last is None or t - last > self.max_gap_s:
            self._t, self._t0 = t, t
            self._lp = [wind_n, wind_e]
            self._mean = [wind_n, wind_e]
            self._var = [0.0, 0.0]
            return
        dt = t - last
        self._t = t
        b = dt / (self.tau + dt)
        a = min(1.0, dt / self.window_s)
        for i, x in enumerate((wind_n, wind_e)):
            lp = self._lp[i] = self._lp[i] + b * (x - self._lp[i])
            d = lp - self._mean[i]
            self._mean[i] += a * d
            self._var[i] = (1.0 - a) * (self._var[i] + a * d * d)

    @property
    def sd_mps(self) -> float:
        """The variability, m/s (NaN while unknown)."""
        if self._t is None or self._t - self._t0 < self.min_s:
            return math.nan
        return math.sqrt(self._var[0] + self._var[1])


try:
    import fastcrc

    _crc16 = fastcrc.crc16.mcrf4xx
except Exception:  # pymavlink's own packing then
    _crc16 = None

_HEADER = struct.Struct("<BBBBBBBHB")
_CRC = struct.Struct("<H")
_TYPE_INFO: dict = {}
"""``(crc_extra as one byte, message id)`` by message class."""
_LAYOUT: dict = {}
"""``(struct pack, wire order)`` by message class: positions in the constructor's
argument order, ``(position, n)`` for an array of n numbers."""


def _take_payload(_mav, _crc_extra, payload, force_mavlink1=False):
    return payload


class Wire:
    """One of our messages without its pymavlink object: the pymavlink class
    and the values of its constructor's arguments, packed by that class's own
    struct in its wire order (:func:`wire_payload`) when first framed. What the
    periodic estimate messages are built as (``wire=True``): they are framed
    and sent, never read. :meth:`message` is the pymavlink message (signed
    streams pack that)."""

    __slots__ = ("cls", "values", "_type", "_wire_payload")

    def __init__(self, cls, values: tuple):
        self.cls = cls
        self.values = values
        self._type = cls.msgname
        self._wire_payload: Optional[bytes] = None

    def message(self):
        return self.cls(*self.values)

    def get_type(self) -> str:
        return self._type


def _layout(cls) -> tuple:
    lay = _LAYOUT.get(cls)
    if lay is None:
        pos = {name: i for i, name in enumerate(cls.fieldnames)}
        order = []
        for name, n, ftype in zip(cls.ordered_fieldnames, cls.array_lengths, [dict(zip(cls.fieldnames, cls.fieldtypes))[f] for f in cls.ordered_fieldnames]):
            order.append((pos[name], n) if n and ftype != "char" else pos[name])
        flat = all(isinstance(o, int) for o in order)
        lay = _LAYOUT[cls] = (cls.unpacker.pack, tuple(order), flat)
    return lay


def _trim(p: bytes) -> bytes:
    return p.rstrip(b"\x00") or p[:1]  # MAVLink 2 drops a payload's trailing zeros (one byte kept)


def wire_payload(msg) -> bytes:
    """``msg``'s MAVLink 2 payload as pymavlink packs it, trailing zeros
    trimmed; packed once per message (a message sent on several links), as
    our messages are never changed after they are built.

    A :class:`Wire`: its class's struct over the values in the class's wire
    order (arrays spread). A pymavlink message: the class's own ``pack`` puts
    the fields in wire order and hands them to ``_pack``, which it looks up on
    the message, so a ``_pack`` set on the message for the moment returns them."""
    if type(msg) is Wire:
        p = msg._wire_payload
        if p is None:
            pack, order, flat = _layout(msg.cls)
            v = msg.values
            if flat:
                p = pack(*[v[i] for i in order])
            else:
                args: list = []
                for o in order:
                    if type(o) is int:
                        args.append(v[o])
                    else:
                        args.extend(v[o[0]][:o[1]])
                p = pack(*args)
            p = msg._wire_payload = _trim(p)
        return p
    p = msg.__dict__.get("_wire_payload")
    if p is None:
        msg._pack = _take_payload
        try:
            p = msg.pack(None)
        finally:
            del msg._pack
        p = msg._wire_payload = _trim(p)
    return p


def frame(msg, seq: int, sysid: int, compid: int) -> bytes:
    """The unsigned MAVLink 2 frame pymavlink's ``msg.pack(mav)`` writes for a
    ``mav`` with these ``seq``, ``srcSystem`` and ``srcComponent`` (the same
    bytes, ``tests/daemon/test_output_encoding.py``: header, payload trimmed,
    X.25 CRC over header and payload with the type's CRC_EXTRA), without
    pymavlink's header object, byte-array copies and Python-level CRC wrapper,
    and with the payload packed once per message (:func:`wire_payload`).
    ``msg``: a pymavlink message or a :class:`Wire`."""
    cls = msg.cls if type(msg) is Wire else type(msg)
    info = _TYPE_INFO.get(cls)
    if info is None:
        info = _TYPE_INFO[cls] = (bytes((cls.crc_extra,)), cls.id)
    extra, msg_id = info
    payload = wire_payload(msg)
    head = _HEADER.pack(0xFD, len(payload), 0, 0, seq, sysid, compid, msg_id & 0xFFFF, msg_id >> 16)
    crc = _crc16(extra, _crc16(payload, _crc16(head[1:], 0xFFFF)))  # type: ignore[misc]
    return head + payload + _CRC.pack(crc)


class MavlinkStream:
    """One link's outgoing MAVLink stream: our ids, and its own sequence number.

    MAVLink receivers (pymavlink's ``mavutil``, MAVProxy's ``link``, ``mavloss``,
    QGroundControl) count lost packets from the gaps in each sender's sequence
    numbers *on the link they read*, so every link we send on needs a sequence
    that advances by one per packet on that link: one stream per link, and a
    message sent on three links is framed three times (its payload once, see
    :func:`frame`; pymavlink's own packing when signing).

    With signing, each stream signs with its own ``link_id`` (its index), so a
    receiver's per-(link id, system, component) timestamp check holds per link.
    """

    def __init__(self, encoder: "MavlinkEncoder", link_id: int):
        self.encoder = encoder
        self.mav = mavlink.MAVLink(None, srcSystem=encoder.sysid, srcComponent=encoder.compid)
        self.mav.robust_parsing = True
        key = encoder.signing_key
        if key is not None:
            self.mav.signing.secret_key = key
            self.mav.signing.sign_outgoing = True
            self.mav.signing.link_id = link_id & 0xFF
            self.mav.signing.timestamp = _signing_now()
        self.packets = 0
        self.bytes = 0
        self.sent: dict = {}
        """Packets sent on this stream, by message name."""

    @property
    def seq(self) -> int:
        """Sequence number of the next packet."""
        return self.mav.seq

    def pack(self, msg) -> bytes:
        mav = self.mav
        if mav.signing.sign_outgoing or _crc16 is None:
            data = (msg.message() if type(msg) is Wire else msg).pack(mav)
        else:
            data = frame(msg, mav.seq, mav.srcSystem, mav.srcComponent)
        mav.seq = (mav.seq + 1) & 0xFF  # pymavlink's pack() does not advance it (only its send() does)
        name = msg._type
        self.sent[name] = self.sent.get(name, 0) + 1
        sent = self.encoder.sent
        sent[name] = sent.get(name, 0) + 1
        self.packets += 1
        self.bytes += len(data)
        return data


class MavlinkEncoder:
    """Builds our messages, and the streams that pack them.

    Each ``*_msg`` method returns a pymavlink message or ``None`` (skipped: not
    finite); the estimate messages' ``wire=True`` returns a :class:`Wire`
    instead (the same bytes on the wire, without the pymavlink object: what
    the live output sends). :meth:`stream` makes a :class:`MavlinkStream` for one link (our ids,
    that link's sequence number, optional signature); :meth:`pack` packs on the
    encoder's own default stream (for a single output, e.g. a file).
    """

    def __init__(self, sysid: int = 1, compid: int = 191, signing_key: Optional[bytes] = None):
        self._sysid = sysid
        self._compid = compid
        self.signing_key = signing_key
        self.streams: list = []
        self._default: Optional[MavlinkStream] = None
        self.skipped: dict = {}
        self.sent: dict = {}
        """Packets sent on all streams together, by message name."""
        self._home_alt = None
        self.wind_variability = WindVariability()

    def stream(self) -> MavlinkStream:
        """A new stream (sequence from 0) for one more link."""
        s = MavlinkStream(self, len(self.streams))
        self.streams.append(s)
        return s

    @property
    def default_stream(self) -> MavlinkStream:
        if self._default is None:
            self._default = self.stream()
        return self._default

    @property
    def mav(self):
        """The default stream's pymavlink MAVLink object."""
        return self.default_stream.mav

    def refresh_signing_clock(self) -> None:
        """Keep the signing timestamps (10 µs units since 2015-01-01) near the wall
        clock: pymavlink only adds 1 per packet, and a receiver rejects a new
        stream whose timestamps lag its own clock by more than a minute."""
        if self.signing_key is None:
            return
        now = _signing_now()
        for s in self.streams:
            if now > s.mav.signing.timestamp:
                s.mav.signing.timestamp = now

    @property
    def sysid(self) -> int:
        return self._sysid

    @sysid.setter
    def sysid(self, value: int) -> None:
        self._sysid = value
        for s in self.streams:
            s.mav.srcSystem = value

    @property
    def compid(self) -> int:
        return self._compid

    def pack(self, msg) -> bytes:
        return self.default_stream.pack(msg)

    def _skip(self, name: str):
        self.skipped[name] = self.skipped.get(name, 0) + 1
        return None

    # ------------------------------------------------------------ estimates

    def attitude_msg(self, est, time_s: float, wire: bool = False):
        r, p, y = est.roll_rad, est.pitch_rad, est.yaw_rad
        if not _finite(r, p, y, est.p_rps, est.q_rps, est.r_rps, time_s):
            return self._skip("ATTITUDE")
        return _make(mavlink.MAVLink_attitude_message, (_ms(time_s), r, p, y, est.p_rps, est.q_rps, est.r_rps), wire)

    def attitude_quaternion_msg(self, est, time_s: float, wire: bool = False):
        r, p, y = est.roll_rad, est.pitch_rad, est.yaw_rad
        if not _finite(r, p, y, est.p_rps, est.q_rps, est.r_rps, time_s):
            return self._skip("ATTITUDE_QUATERNION")
        w, x, yq, z = euler_to_quaternion(r, p, y)
        return _make(mavlink.MAVLink_attitude_quaternion_message, (_ms(time_s), w, x, yq, z, est.p_rps, est.q_rps, est.r_rps, [0.0, 0.0, 0.0, 0.0]), wire)

    def wind_msg(self, est, wire: bool = False):
        wn, we = est.wind_north_mps, est.wind_east_mps
        if not _finite(wn, we):
            return self._skip("WIND")
        direction, speed = wind_from(wn, we)
        return _make(mavlink.MAVLink_wind_message, (direction, speed, 0.0), wire)

    def observe_wind(self, est, time_s: float) -> None:
        """Feed the wind estimate to :attr:`wind_variability` (at the wind output rate)."""
        self.wind_variability.update(time_s, est.wind_north_mps, est.wind_east_mps)

    def wind_cov_msg(self, est, time_s: float, wire: bool = False):
        wn, we, sn, se = est.wind_north_mps, est.wind_east_mps, est.wind_north_sd, est.wind_east_sd
        alt = est.alt_m
        if not _finite(alt):
            alt = math.nan  # "NaN if unknown"
        if not _finite(wn, we, sn, se, time_s):
            return self._skip("WIND_COV")
        sd = math.sqrt(sn * sn + se * se)  # horizontal 1σ: of the vector, as var_horiz is
        nan = math.nan
        return _make(mavlink.MAVLink_wind_cov_message, (_us(time_s), wn, we, nan, self.wind_variability.sd_mps, nan, alt, sd, 0.0), wire)

    def global_position_msg(self, est, time_s: float, wire: bool = False):
        lat, lon, alt = est.lat_deg, est.lon_deg, est.alt_m
        vg, chi, climb = est.groundspeed_mps, est.course_rad, est.climb_rate_mps
        if not _finite(lat, lon, alt, vg, chi, time_s) or not (-90.0 <= lat <= 90.0 and -180.0 <= lon <= 180.0):
            return self._skip("GLOBAL_POSITION_INT")
        if not _finite(climb):
            climb = 0.0
        if self._home_alt is None:
            self._home_alt = alt
        yaw = est.yaw_rad
        hdg = int(round(math.degrees(yaw) * 100.0)) % 36000 if _finite(yaw) else 65535
        return _make(mavlink.MAVLink_global_position_int_message, (
            _ms(time_s),
            int(round(lat * 1e7)),
            int(round(lon * 1e7)),
            _clamp_i32(alt * 1000.0),
            _clamp_i32((alt - self._home_alt) * 1000.0),
            _clamp_i16(vg * math.cos(chi) * 100.0),
            _clamp_i16(vg * math.sin(chi) * 100.0),
            _clamp_i16(-climb * 100.0),
            hdg,
        ), wire)

    def estimator_status_msg(self, est, time_s: float, wire: bool = False):
        h = est.health
        flags = 0
        if h.attitude_ok:
            flags |= mavlink.ESTIMATOR_ATTITUDE
        if h.navigation_ok:
            flags |= mavlink.ESTIMATOR_VELOCITY_HORIZ | mavlink.ESTIMATOR_POS_HORIZ_REL | mavlink.ESTIMATOR_POS_HORIZ_ABS
        if _finite(est.alt_m):
            flags |= mavlink.ESTIMATOR_POS_VERT_ABS
        if _finite(est.climb_rate_mps):
            flags |= mavlink.ESTIMATOR_VELOCITY_VERT
        if h.navigation_ok and not h.gps_ok:
            flags |= mavlink.ESTIMATOR_CONST_POS_MODE | mavlink.ESTIMATOR_GPS_GLITCH
        ratios = [h.navigation_test_ratio, h.heading_test_ratio, h.attitude_test_ratio]
        ratios = [x if _finite(x) else 0.0 for x in ratios]
        hacc = math.hypot(est.north_sd, est.east_sd)
        vacc = est.alt_sd
        if not _finite(time_s):
            return self._skip("ESTIMATOR_STATUS")
        return _make(mavlink.MAVLink_estimator_status_message, (
            _us(time_s), flags, ratios[0], ratios[0], 0.0, ratios[1], 0.0, ratios[2],
            hacc if _finite(hacc) else 0.0, vacc if _finite(vacc) else 0.0,
        ), wire)

    # ------------------------------------------------------------ others

    def heartbeat_msg(self, initialised: bool, healthy: bool = True):
        state = mavlink.MAV_STATE_ACTIVE if initialised and healthy else (mavlink.MAV_STATE_CRITICAL if initialised else mavlink.MAV_STATE_STANDBY)
        return mavlink.MAVLink_heartbeat_message(MAV_TYPE_ONBOARD_CONTROLLER, MAV_AUTOPILOT_INVALID, 0, 0, state, 3)

    def statustext_msgs(self, text: str, severity: int) -> list:
        """STATUSTEXT, in MAVLink 2 chunks (same ``id``, ``chunk_seq`` 0, 1, ...) when
        longer than 50 characters; at most 4 chunks."""
        data = text.encode("ascii", "replace")[:200]
        if len(data) <= 50:
            return [mavlink.MAVLink_statustext_message(severity, data, 0, 0)]
        self._text_id = getattr(self, "_text_id", 0) % 65535 + 1
        chunks = [data[i:i + 50] for i in range(0, len(data), 50)]
        if len(chunks[-1]) == 50 and len(chunks) < 4:
            chunks.append(b"")  # the reader needs a chunk with the terminating NUL
        return [mavlink.MAVLink_statustext_message(severity, c, self._text_id, i) for i, c in enumerate(chunks)]

    def command_ack_msg(self, command: int, result: int, target_system: int, target_component: int):
        return mavlink.MAVLink_command_ack_message(command, result, 0, 0, target_system, target_component)

    def external_wind_msg(self, est, target_system: int, target_component: int = 1):
        """MAV_CMD_EXTERNAL_WIND_ESTIMATE: speed, speed 1σ, direction FROM (deg), direction 1σ (deg)."""
        wn, we = est.wind_north_mps, est.wind_east_mps
        if not _finite(wn, we, est.wind_north_sd, est.wind_east_sd):
            return self._skip("EXTERNAL_WIND_ESTIMATE")
        direction, speed = wind_from(wn, we)
        sd = math.sqrt(0.5 * (est.wind_north_sd ** 2 + est.wind_east_sd ** 2))
        dir_sd = min(180.0, math.degrees(sd / max(speed, 0.1)))
        return mavlink.MAVLink_command_long_message(target_system, target_component, MAV_CMD_EXTERNAL_WIND_ESTIMATE, 0, speed, sd, direction, dir_sd, 0.0, 0.0, 0.0)


def _make(cls, values: tuple, wire: bool):
    """The message ``cls(*values)``, or its :class:`Wire` (not built, only framed) when ``wire``."""
    return Wire(cls, values) if wire else cls(*values)


def _signing_now() -> int:
    """MAVLink 2 signing time: 10 µs units since 2015-01-01 00:00 UTC."""
    import time

    return int((time.time() - 1420070400) * 1e5)


def _ms(t: float) -> int:
    return int(t * 1000.0 + 0.5) & 0xFFFFFFFF


def _us(t: float) -> int:
    return int(t * 1e6 + 0.5) & 0xFFFFFFFFFFFFFFFF


def _clamp_i32(x: float) -> int:
    return max(-2147483648, min(2147483647, int(round(x))))


def _clamp_i16(x: float) -> int:
    return max(-32768, min(32767, int(round(x))))
