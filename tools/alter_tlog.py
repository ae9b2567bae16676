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
``start=T``             nothing before the autopilot's boot time T s (a companion computer that
                        starts in flight; the parameters sent before T are lost with it)

Noise and losses are drawn from ``--seed`` (default 1). docs/RESULTS.md,
"The ArduPlane flight altered", uses it; the truth (SIMSTATE) and the
autopilot's own estimates are left as they were.
"""

from __future__ import annotations

import argparse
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
        elif name in ("mag-offset", "gyro-bias", "accel-bias"):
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
        with open(dst, "wb") as out:
            while (m := conn.recv_msg()) is not None:
                t = m.get_type()
                if t == "BAD_DATA":
                    continue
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
