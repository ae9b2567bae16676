"""A tlog with one thing about its sensors changed: how robust is an estimator to it?

    python tools/alter_tlog.py IN.tlog[.xz] OUT.tlog ALTERATION [ALTERATION ...] [--seed N]
    mavekf bench reallog OUT.tlog --truth-wind 9@250 [--estimator cascade]

Every message is copied as pymavlink reads it (its tlog stamp, sequence,
system and component kept), except what the alterations change:

``no-airspeed``         SCALED_PRESSURE(2) press_diff 0, the ARSPD_TYPE parameters dropped
``no-mag``              RAW_IMU / SCALED_IMU2/3 magnetometer 0 (no compass)
``mag-offset=X,Y,Z``    those magnetometers + a hard iron of X,Y,Z mgauss (body axes)
``pitot-scale=F``       press_diff × F (a pitot reading F of the Δp its ARSPD_RATIO expects)
``gyro-bias=X,Y,Z``     the IMUs' gyros + X,Y,Z mrad/s
``accel-bias=X,Y,Z``    the IMUs' accelerometers + X,Y,Z mG
``imu-noise=G,A``       the IMUs + white noise of σ G mrad/s (gyro) and A mG (accelerometer) per message
``drop=P``              each message lost with probability P (a telemetry radio's losses)
``gps-antenna=X,Y,Z``   GPS_RAW_INT moved to an antenna X,Y,Z m from the IMU (body axes, forward,
                        right, down), by the truth's attitude and rates (SIMSTATE) at each fix's
                        instant, and GPS1_POS_X/Y/Z parameters sent at the start to say so
``start=T``             nothing before the autopilot's boot time T s (a companion computer that
                        starts in flight; the parameters sent before T are lost with it)

Noise and losses are drawn from ``--seed`` (default 1). docs/RESULTS.md,
"The ArduPlane flight altered", uses it; the truth (SIMSTATE) and the
autopilot's own estimates are left as they were.
"""

from __future__ import annotations

import argparse
import bisect
import math
import random
import struct
import sys
from pathlib import Path

IMU_TYPES = ("RAW_IMU", "SCALED_IMU2", "SCALED_IMU3")
PRESSURE_TYPES = ("SCALED_PRESSURE", "SCALED_PRESSURE2")


def _triple(text: str) -> tuple:
    v = tuple(float(x) for x in text.split(","))
    if len(v) != 3:
        raise ValueError(f"expected X,Y,Z, got {text!r}")
    return v


def parse_alterations(items: list) -> dict:
    """``{name: value}`` of the command line's alterations (ValueError for a bad one)."""
    out: dict = {}
    for item in items:
        name, _, value = item.partition("=")
        if name in ("no-airspeed", "no-mag") and not value:
            out[name] = True
        elif name in ("mag-offset", "gyro-bias", "accel-bias", "gps-antenna"):
            out[name] = _triple(value)
        elif name == "imu-noise":
            g, a = (float(x) for x in value.split(","))
            out[name] = (g, a)
        elif name in ("pitot-scale", "drop", "start"):
            out[name] = float(value)
        else:
            raise ValueError(f"unknown alteration {item!r} (see the module doc)")
    return out


def _alter_imu(m, alt: dict, rng: random.Random) -> None:
    if alt.get("no-mag"):
        m.xmag = m.ymag = m.zmag = 0
    if "mag-offset" in alt:
        x, y, z = alt["mag-offset"]
        m.xmag, m.ymag, m.zmag = (int(round(m.xmag + x)), int(round(m.ymag + y)), int(round(m.zmag + z)))
    if "gyro-bias" in alt:
        x, y, z = alt["gyro-bias"]
        m.xgyro, m.ygyro, m.zgyro = (int(round(m.xgyro + x)), int(round(m.ygyro + y)), int(round(m.zgyro + z)))
    if "accel-bias" in alt:
        x, y, z = alt["accel-bias"]
        m.xacc, m.yacc, m.zacc = (int(round(m.xacc + x)), int(round(m.yacc + y)), int(round(m.zacc + z)))
    if "imu-noise" in alt:
        g, a = alt["imu-noise"]
        m.xgyro, m.ygyro, m.zgyro = (int(round(v + rng.gauss(0.0, g))) for v in (m.xgyro, m.ygyro, m.zgyro))
        m.xacc, m.yacc, m.zacc = (int(round(v + rng.gauss(0.0, a))) for v in (m.xacc, m.yacc, m.zacc))


GPS_FIX_AGE_S = 0.085
"""How long before its stamp an ArduPilot SITL fix describes the vehicle (mavekf/decode/gps_delay.py, source 5)."""


class _Antenna:
    """Moves each GPS_RAW_INT to an antenna ``r`` off the IMU, from the truth (SIMSTATE)
    at the fix's own instant: position + R r, velocity + R (ω × r)."""

    def __init__(self, r: tuple):
        from mavekf.constants import offset_latlon
        from mavekf.estimation.gps_lever_arm import lever_arm

        self.r = r
        self.lever_arm, self.offset_latlon = lever_arm, offset_latlon
        self.t: list = []  # boot time of each SIMSTATE (that of the IMU message before it)
        self.truth: list = []
        self.done: dict = {}  # time_usec -> (lat, lon, alt, vel, cog): a repeated fix moves alike

    def simstate(self, boot: float, m) -> None:
        if self.t and boot <= self.t[-1]:
            return
        self.t.append(boot)
        self.truth.append((m.roll, m.pitch, m.yaw, m.xgyro, m.ygyro, m.zgyro))

    def gps(self, m) -> bool:
        key = m.time_usec
        if key not in self.done:
            if not self.t or m.fix_type < 3:
                return False
            i = min(bisect.bisect_left(self.t, key * 1e-6 - GPS_FIX_AGE_S), len(self.t) - 1)
            a, b = self.lever_arm(self.r, *self.truth[i])
            lat, lon = self.offset_latlon(m.lat * 1e-7, m.lon * 1e-7, a[0], a[1])
            vn = m.vel * 0.01 * math.cos(math.radians(m.cog * 0.01)) + b[0]
            ve = m.vel * 0.01 * math.sin(math.radians(m.cog * 0.01)) + b[1]
            self.done[key] = (int(round(lat * 1e7)), int(round(lon * 1e7)),
                              int(round(m.alt - a[2] * 1e3)), int(round(math.hypot(vn, ve) * 100.0)),
                              int(round(math.degrees(math.atan2(ve, vn)) * 100.0)) % 36000)
        m.lat, m.lon, m.alt, m.vel, m.cog = self.done[key]
        return True


def alter(src: Path, dst: Path, alt: dict, seed: int = 1) -> dict:
    """Copy ``src`` to ``dst`` with the alterations; returns counts of what was changed."""
    from pymavlink import mavutil

    rng = random.Random(seed)
    imu_changed = any(k in alt for k in ("no-mag", "mag-offset", "gyro-bias", "accel-bias", "imu-noise"))
    counts = {"copied": 0, "changed": 0, "dropped": 0}
    from mavekf.link.log_files import plain_file

    with plain_file(src) as plain:  # mavutil reads plain tlogs only
        conn = mavutil.mavlink_connection(str(plain), dialect="ardupilotmega")
        packer = mavutil.mavlink.MAVLink(None)
        boot = 0.0
        antenna = _Antenna(alt["gps-antenna"]) if "gps-antenna" in alt else None
        antenna_said = False
        with open(dst, "wb") as out:
            while (m := conn.recv_msg()) is not None:
                t = m.get_type()
                if t == "BAD_DATA":
                    continue
                if antenna is not None and not antenna_said and t == "HEARTBEAT" and m.get_srcComponent() == 1:
                    # the autopilot says where its antenna is (ArduPilot 4.6+ names), once, first
                    antenna_said = True
                    packer.seq, packer.srcSystem, packer.srcComponent = 0, m.get_srcSystem(), 1
                    for k, name in enumerate(("GPS1_POS_X", "GPS1_POS_Y", "GPS1_POS_Z")):
                        buf = packer.param_value_encode(name.encode(), antenna.r[k], 9, 3, k).pack(packer)
                        out.write(struct.pack(">Q", int(round(m._timestamp * 1e6))) + bytes(buf))
                    counts["changed"] += 3
                if hasattr(m, "time_boot_ms"):
                    boot = m.time_boot_ms * 1e-3
                elif hasattr(m, "time_usec") and t in IMU_TYPES:
                    boot = m.time_usec * 1e-6
                if "start" in alt and boot < alt["start"]:
                    counts["dropped"] += 1
                    continue
                if "drop" in alt and rng.random() < alt["drop"]:
                    counts["dropped"] += 1
                    continue
                if alt.get("no-airspeed") and t == "PARAM_VALUE" and m.param_id.startswith("ARSPD") and "TYPE" in m.param_id:
                    counts["dropped"] += 1
                    continue
                changed = False
                if t in IMU_TYPES and imu_changed:
                    _alter_imu(m, alt, rng)
                    changed = True
                elif antenna is not None and t == "SIMSTATE":
                    antenna.simstate(boot, m)
                elif antenna is not None and t == "GPS_RAW_INT":
                    changed = antenna.gps(m)
                elif t in PRESSURE_TYPES and (alt.get("no-airspeed") or "pitot-scale" in alt):
                    m.press_diff = 0.0 if alt.get("no-airspeed") else m.press_diff * alt["pitot-scale"]
                    changed = True
                if changed:
                    packer.seq, packer.srcSystem, packer.srcComponent = m.get_seq(), m.get_srcSystem(), m.get_srcComponent()
                    buf = m.pack(packer)
                    counts["changed"] += 1
                else:
                    buf = m.get_msgbuf()
                # a tlog record: the big-endian µs stamp, then the packet
                out.write(struct.pack(">Q", int(round(m._timestamp * 1e6))) + bytes(buf))
                counts["copied"] += 1
        conn.close()
    return counts


def main(argv: list) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("src", type=Path)
    ap.add_argument("dst", type=Path)
    ap.add_argument("alterations", nargs="+")
    ap.add_argument("--seed", type=int, default=1)
    a = ap.parse_args(argv)
    try:
        alt = parse_alterations(a.alterations)
    except ValueError as exc:
        print(f"alter_tlog: {exc}", file=sys.stderr)
        return 2
    c = alter(a.src, a.dst, alt, a.seed)
    print(f"{c['copied']} messages written ({c['changed']} changed), {c['dropped']} dropped")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
