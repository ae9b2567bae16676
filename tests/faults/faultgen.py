"""Seeded generator of MAVLink bytes for the fault tests: a valid autopilot
stream mixed with hostile frames, all built with pymavlink (no hand-made
packets except where the point is to be malformed).

The valid stream is what an ArduPilot plane in straight, level flight sends
(sysid 1, compid 1): HEARTBEAT 1 Hz, RAW_IMU (mG, mrad/s, mgauss, time_usec
on the boot clock), SCALED_PRESSURE (hPa, cdegC), GPS_RAW_INT (degE7, mm,
cm/s, cdeg). Its values are physically consistent (specific force -g on z,
magnetic field = the NED field rotated by the heading, pitot pressure from the
airspeed and the ISA density), with a little noise so the filter works on
realistic numbers. Units are converted here from first principles, not with
any mavekf code, so a units mistake in the decoder cannot be shared.

Hostile frames, one category each (see :data:`BAD_KINDS`):

* ``random``   random bytes (magic bytes included, by chance)
* ``bitflip``  a good-looking frame with 1-4 bytes changed: CRC fails
* ``truncated``a frame cut short; the next frame follows immediately
* ``biglen``   a magic byte with a length larger than what follows
* ``nan``      valid CRC, SCALED_PRESSURE / GPS fields that make no sense
               (NaN / inf pressure, lat beyond ±90°) at a fresh time
* ``stale``    an exact re-send of an earlier good frame (duplicate burst,
               late reordered packet): its time is not new
* ``unknown``  a well-formed MAVLink 2 frame with an unknown message id
* ``foreign``  a valid RAW_IMU from another system (sysid 2) on its own clock

A good message is one the decoder must turn into exactly one sample; a bad
one must never become a sample.
"""

from __future__ import annotations

import math
import random
import struct
from dataclasses import dataclass, field

from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from sitl.parameters import G0  # a stream as the simulator makes it

# Where the synthetic aircraft flies (a plain field in Germany).
LAT0_DEG = 48.1
LON0_DEG = 11.5
ALT_M = 500.0
AIRSPEED_MPS = 15.0
HEADING_DEG = 40.0
# Local field (NED, gauss), WMM-like for the place above: north, east, down.
B_NED_GAUSS = (0.207, 0.016, 0.437)
EARTH_R_M = 6378137.0

BAD_KINDS = ("random", "bitflip", "truncated", "biglen", "nan", "stale", "unknown", "foreign")
GOOD_KINDS = ("imu", "pressure", "gps")


def isa_pressure_density(h_m: float) -> tuple[float, float, float]:
    """ISA troposphere: static pressure Pa, density kg/m³, temperature K."""
    t = 288.15 - 0.0065 * h_m
    p = 101325.0 * (t / 288.15) ** 5.25588
    rho = p / (287.05287 * t)
    return p, rho, t


class _Packer:
    """A pymavlink MAVLink 2 encoder for one (sysid, compid) with its own seq."""

    def __init__(self, sysid: int, compid: int):
        self.mav = mavlink2.MAVLink(None, srcSystem=sysid, srcComponent=compid)

    def pack(self, msg) -> bytes:
        buf = bytes(msg.pack(self.mav))
        self.mav.seq = (self.mav.seq + 1) % 256
        return buf


@dataclass
class Frame:
    kind: str       # one of GOOD_KINDS, "heartbeat", or one of BAD_KINDS
    data: bytes
    time_s: float   # autopilot boot time the frame belongs to (nan for garbage)


@dataclass
class StreamStats:
    good: dict = field(default_factory=lambda: {k: 0 for k in GOOD_KINDS})
    bad: dict = field(default_factory=lambda: {k: 0 for k in BAD_KINDS})
    heartbeats: int = 0
    n_bytes: int = 0


class FlightStream:
    """Valid ArduPilot-like frames for straight and level flight.

    ``imu_hz`` (100 default, up to 1000), pressure 20 Hz, GPS 5 Hz,
    heartbeat 1 Hz. ``mag_every`` puts a magnetometer reading in every n-th
    RAW_IMU (ArduPilot always fills the fields; the decoder sees a change).
    """

    def __init__(self, seed: int = 0, imu_hz: int = 100, t0_s: float = 10.0, noise: bool = True,
                 with_airspeed: bool = True):
        self.rng = random.Random(seed)
        self.imu_hz = imu_hz
        self.t0 = t0_s
        self.noise = noise
        self.with_airspeed = with_airspeed
        self.ap = _Packer(1, 1)
        psi = math.radians(HEADING_DEG)
        bn, be, bd = B_NED_GAUSS
        # level: body field = Rz(psi)^T applied to NED field
        self.mag_body = (math.cos(psi) * bn + math.sin(psi) * be, -math.sin(psi) * bn + math.cos(psi) * be, bd)
        self.p_static, self.rho, self.t_air = isa_pressure_density(ALT_M)

    def _n(self, sd: float) -> float:
        return self.rng.gauss(0.0, sd) if self.noise else 0.0

    def raw_imu(self, t_s: float) -> bytes:
        mg = 1000.0 / G0
        m = mavlink2.MAVLink_raw_imu_message(
            int(round(t_s * 1e6)),
            int(round((0.0 + self._n(0.05)) * mg)), int(round((0.0 + self._n(0.05)) * mg)),
            int(round((-G0 + self._n(0.05)) * mg)),
            int(round(self._n(0.002) * 1000)), int(round(self._n(0.002) * 1000)), int(round(self._n(0.002) * 1000)),
            int(round((self.mag_body[0] + self._n(0.003)) * 1000)), int(round((self.mag_body[1] + self._n(0.003)) * 1000)),
            int(round((self.mag_body[2] + self._n(0.003)) * 1000)),
            0, 3500)
        return self.ap.pack(m)

    def scaled_pressure(self, t_s: float) -> bytes:
        q = 0.5 * self.rho * AIRSPEED_MPS ** 2 if self.with_airspeed else 0.0
        m = mavlink2.MAVLink_scaled_pressure_message(
            int(round(t_s * 1000)), (self.p_static + self._n(1.0)) / 100.0, (q + self._n(0.5)) / 100.0,
            int(round((self.t_air - 273.15) * 100)), 0)
        return self.ap.pack(m)

    def position(self, t_s: float) -> tuple[float, float]:
        d = AIRSPEED_MPS * (t_s - self.t0)
        psi = math.radians(HEADING_DEG)
        lat = LAT0_DEG + math.degrees(d * math.cos(psi) / EARTH_R_M)
        lon = LON0_DEG + math.degrees(d * math.sin(psi) / (EARTH_R_M * math.cos(math.radians(LAT0_DEG))))
        return lat, lon

    def gps_raw_int(self, t_s: float) -> bytes:
        lat, lon = self.position(t_s)
        m = mavlink2.MAVLink_gps_raw_int_message(
            int(round(t_s * 1e6)), 3, int(round(lat * 1e7)), int(round(lon * 1e7)), int(round(ALT_M * 1000)),
            120, 180, int(round(AIRSPEED_MPS * 100)), int(round(HEADING_DEG * 100)) % 36000, 12,
            int(round((ALT_M + 47.0) * 1000)), 1500, 2500, 200, 0, 0)
        return self.ap.pack(m)

    def heartbeat(self) -> bytes:
        m = mavlink2.MAVLink_heartbeat_message(mavlink2.MAV_TYPE_FIXED_WING, mavlink2.MAV_AUTOPILOT_ARDUPILOTMEGA,
                                               mavlink2.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | mavlink2.MAV_MODE_FLAG_SAFETY_ARMED,
                                               10, mavlink2.MAV_STATE_ACTIVE, 3)
        return self.ap.pack(m)

    def frames(self, duration_s: float):
        """Yield good :class:`Frame` s in time order for ``duration_s`` seconds."""
        n_imu = int(round(duration_s * self.imu_hz))
        per_p = max(1, self.imu_hz // 20)
        per_g = max(1, self.imu_hz // 5)
        per_h = self.imu_hz
        for i in range(n_imu):
            t = self.t0 + i / self.imu_hz
            if i % per_h == 0:
                yield Frame("heartbeat", self.heartbeat(), t)
            yield Frame("imu", self.raw_imu(t), t)
            if i % per_p == 0:
                yield Frame("pressure", self.scaled_pressure(t), t)
            if i % per_g == 0:
                yield Frame("gps", self.gps_raw_int(t), t)


def _fails_alone(data: bytes) -> bool:
    """True when pymavlink, parsing ``data`` alone, finds no valid message in it."""
    mav = mavlink2.MAVLink(None)
    mav.robust_parsing = True
    try:
        msgs = mav.parse_buffer(data) or []
    except Exception:
        return True
    return all(m.get_type() == "BAD_DATA" or m.get_type().startswith("UNKNOWN") for m in msgs)


class BadFrames:
    """Hostile frames. ``recent`` good frames feed ``stale`` and ``bitflip``."""

    def __init__(self, seed: int, stream: FlightStream, kinds=BAD_KINDS):
        self.rng = random.Random(seed ^ 0x5EED)
        self.stream = stream
        self.kinds = tuple(kinds)
        self.foreign = _Packer(2, 1)
        self.gcs = _Packer(255, 190)
        self.recent: list[bytes] = []

    def note_good(self, data: bytes) -> None:
        self.recent.append(data)
        if len(self.recent) > 64:
            del self.recent[:32]

    def make(self, t_s: float) -> Frame:
        kind = self.rng.choice(self.kinds)
        return Frame(kind, getattr(self, "_" + kind)(t_s), float("nan"))

    def _template(self, t_s: float) -> bytes:
        if self.recent:
            return self.rng.choice(self.recent)
        return self.stream.raw_imu(t_s)

    def _random(self, t_s: float) -> bytes:
        while True:
            data = bytes(self.rng.getrandbits(8) for _ in range(self.rng.randint(1, 300)))
            if _fails_alone(data):
                return data

    def _bitflip(self, t_s: float) -> bytes:
        src = bytearray(self._template(t_s))
        while True:
            buf = bytearray(src)
            for _ in range(self.rng.randint(1, 4)):
                i = self.rng.randrange(1, len(buf))  # keep the magic: the parser must take it as a frame
                buf[i] ^= 1 << self.rng.randrange(8)
            if _fails_alone(bytes(buf)):
                return bytes(buf)

    def _truncated(self, t_s: float) -> bytes:
        src = self._template(t_s)
        return src[: self.rng.randint(1, len(src) - 1)]

    def _biglen(self, t_s: float) -> bytes:
        magic = self.rng.choice((0xFD, 0xFE))
        body = bytes(self.rng.getrandbits(8) for _ in range(self.rng.randint(0, 8)))
        return bytes([magic, self.rng.randint(200, 255)]) + body

    def _nan(self, t_s: float) -> bytes:
        # a fresh time between good samples (1 ms before the next good frame,
        # after the last one of its stream): only the content is wrong
        choice = self.rng.randrange(3)
        if choice == 0:
            bad = self.rng.choice((float("nan"), float("inf"), -float("inf")))
            m = mavlink2.MAVLink_scaled_pressure_message(int(round(t_s * 1000)) - 1, bad, 1.3, 1175, 0)
        elif choice == 1:
            bad = self.rng.choice((float("nan"), float("inf"), -1e30))
            m = mavlink2.MAVLink_scaled_pressure_message(int(round(t_s * 1000)) - 1, 954.6, bad, 1175, 0)
        else:
            m = mavlink2.MAVLink_gps_raw_int_message(int(round(t_s * 1e6)) - 7000, 3, 1_900_000_000 * self.rng.choice((1, -1)),
                                                     int(LON0_DEG * 1e7), 500000, 120, 180, 1500, 4000, 12)
        return self.stream.ap.pack(m)

    def _stale(self, t_s: float) -> bytes:
        # An exact re-send of an earlier good frame: duplicated or late packet.
        return self._template(t_s)

    def _unknown(self, t_s: float) -> bytes:
        payload = bytes(self.rng.getrandbits(8) for _ in range(self.rng.randint(1, 40)))
        msgid = self.rng.choice((0x00ABCD, 0x7FFFF0, 60000))
        hdr = struct.pack("<BBBBBBBHB", 0xFD, len(payload), 0, 0, 0, 1, 1, msgid & 0xFFFF, msgid >> 16)
        crc = mavlink2.x25crc(hdr[1:] + payload)  # no crc_extra known for this id
        return hdr + payload + struct.pack("<H", crc.crc)

    def _foreign(self, t_s: float) -> bytes:
        # another vehicle on the same network, with its own (much later) clock
        m = mavlink2.MAVLink_raw_imu_message(int((t_s + 5000.0) * 1e6), 100, -50, -900, 30, -20, 10, 150, 40, 420, 0, 3000)
        return self.foreign.pack(m)


def mixed_stream(seed: int, duration_s: float, n_bad: int, imu_hz: int = 100, kinds=BAD_KINDS,
                 chunk: int | None = None):
    """Return ``(chunks, stats)``: a list of byte strings forming one stream
    where ``n_bad`` hostile frames are spread at random between the good
    frames of ``duration_s`` seconds of flight, and the counts of each.

    ``chunk`` (bytes) regroups the stream into reads of that size, as a
    serial port or UDP socket would deliver it, cutting across frames.
    """
    stream = FlightStream(seed, imu_hz=imu_hz)
    bad = BadFrames(seed, stream, kinds)
    goods = list(stream.frames(duration_s))
    rng = random.Random(seed * 7919 + 1)
    # how many bad frames before each good one
    slots = [0] * len(goods)
    for _ in range(n_bad):
        slots[rng.randrange(1, len(goods))] += 1
    stats = StreamStats()
    parts: list[bytes] = []
    for frame, nb in zip(goods, slots):
        for _ in range(nb):
            b = bad.make(frame.time_s)
            stats.bad[b.kind] += 1
            parts.append(b.data)
        parts.append(frame.data)
        if frame.kind == "heartbeat":
            stats.heartbeats += 1
        else:
            stats.good[frame.kind] += 1
            bad.note_good(frame.data)
    blob = b"".join(parts)
    stats.n_bytes = len(blob)
    if chunk:
        parts = [blob[i:i + chunk] for i in range(0, len(blob), chunk)]
    return parts, stats
