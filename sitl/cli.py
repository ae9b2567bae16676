"""``mavekf-sitl``: the fake ArduPilot on the command line."""

from __future__ import annotations

import argparse
import math
import signal
import sys
import time
from dataclasses import replace

EXAMPLES = """examples:
  mavekf-sitl --out udpout:127.0.0.1:14550 --speedup 1      # live, real time, to a GCS/mavekf
  mavekf-sitl --tlog flight.tlog --duration 1200 --seed 1    # 20-min mission into a tlog, fast
  mavekf-sitl --out udpin:0.0.0.0:14560 --fast               # answer whoever talks to us
  mavekf-sitl --out tcpin:127.0.0.1:5760 --imu-rate 1000     # TCP server, 1 kHz RAW_IMU
  mavekf-sitl --out /dev/pts/5:921600                        # serial device (pyserial)
  mavekf-sitl --tlog f.tlog --fault gps_outage@300+60 --fault mag_disturbance@400+20

default mission (--duration D, compressed for short D): climb 500->600 m for
max(50 s, 0.1 D), then of the rest 40 % cruise legs, 40 % loiter (200 m orbit),
20 % descent to 500 m. D = 1200: climb 0-120, cruise 120-552, loiter 552-984,
descent 984-1200 s. Phase in NAMED_VALUE_INT "PHASE" (0 climb, 1 cruise,
2 loiter, 3 descent); truth in SIMSTATE/SIM_STATE 50 Hz, NAMED_VALUE_FLOAT
TRUE_WN/TRUE_WE/TRUE_WD/TRUE_VA 10 Hz; ATTITUDE (10 Hz) is truth too.
"""


def build_parser() -> argparse.ArgumentParser:
    from .faults import help_text

    p = argparse.ArgumentParser(
        prog="mavekf-sitl",
        description="Fake ArduPilot (sysid 1, compid 1, MAVLink 2) flying a 15 kg solar flying wing "
                    "with MPU-6050 / LSM303D / MS5611 / MPXV7002 / NEO-M8N class sensors.",
        epilog=EXAMPLES + "\n" + help_text(),
        formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--out", action="append", default=[], metavar="SPEC",
                   help="output link, repeatable: udpout:HOST:PORT (send), udpin:HOST:PORT (listen, reply to "
                        "the sender), tcpin:HOST:PORT (server), serial:PATH:BAUD or /dev/PATH:BAUD")
    p.add_argument("--tlog", metavar="FILE", help="write a .tlog (as fast as possible unless --speedup is given)")
    p.add_argument("--duration", type=float, default=1200.0, help="flight time, s (default 1200)")
    p.add_argument("--seed", type=int, default=1, help="random seed: same seed, same bytes (default 1)")
    p.add_argument("--speedup", type=float, default=None,
                   help="real-time factor (default 1 with --out, fast with only --tlog); 0 = as fast as possible")
    p.add_argument("--fast", action="store_true", help="as fast as possible (= --speedup 0)")
    p.add_argument("--wind", metavar="N,E", default=None,
                   help="steady wind the air moves TOWARDS, north,east m/s (default -2.83,-2.83: 4 m/s from 045°)")
    p.add_argument("--turbulence", choices=("none", "light", "moderate"), default="light",
                   help="Dryden turbulence, Beard & McLain table 4.1 at 600 m (light: sigma 1.5 m/s)")
    p.add_argument("--imu-rate", type=float, default=100.0, help="RAW_IMU rate, Hz (default 100, up to 1000)")
    p.add_argument("--pressure-rate", type=float, default=20.0, help="SCALED_PRESSURE rate, Hz (default 20)")
    p.add_argument("--gps-rate", type=float, default=5.0, help="GPS receiver and GPS_RAW_INT rate, Hz (default 5)")
    p.add_argument("--truth-rate", type=float, default=50.0, help="SIMSTATE and SIM_STATE rate, Hz (default 50)")
    p.add_argument("--gps-lag", "--gps-latency", dest="gps_lag", type=float, default=0.12,
                   help="age of each GPS fix when it is sent, s, invisible in GPS_RAW_INT (default 0.12, "
                        "ArduPilot's figure for u-blox M8; 0 = none)")
    p.add_argument("--ins-filter", type=float, default=20.0, metavar="HZ",
                   help="ArduPilot's INS low-pass (INS_GYRO_FILTER): the IMU messages carry the motion of its "
                        "delay, sqrt(2)/(2 pi HZ), before their time (default 20: 11.3 ms; 0 = none)")
    p.add_argument("--compass-rate", type=float, default=10.0, metavar="HZ",
                   help="the compass is read as the mean of its samples at this rate, as ArduPilot's 10 Hz "
                        "update_compass (default 10; 0 = every IMU message a fresh sample)")
    p.add_argument("--no-field-anomaly", action="store_true",
                   help="the Earth field is exactly the WMM (default: WMM plus a seeded local anomaly of "
                        "~1 deg declination and inclination and ~3 %% intensity)")
    p.add_argument("--scaled-imu2", action="store_true", help="also send SCALED_IMU2 (a second IMU+compass) at the IMU rate")
    p.add_argument("--no-attitude", action="store_true", help="do not send ATTITUDE (it is truth)")
    p.add_argument("--no-truth", action="store_true", help="no SIMSTATE, SIM_STATE, NAMED_VALUE_* (a plain autopilot)")
    p.add_argument("--ideal-sensors", action="store_true", help="tests only: no sensor noise, bias or scale error")
    p.add_argument("--physics-rate", type=float, default=100.0, help="RK4 rate, Hz (default 100)")
    p.add_argument("--airspeed", type=float, default=16.0, help="commanded airspeed, m/s (default 16)")
    p.add_argument("--lat", type=float, default=None, help="home latitude, deg (default 34.03)")
    p.add_argument("--lon", type=float, default=None, help="home longitude, deg (default 108.76)")
    p.add_argument("--isa-offset", type=float, default=0.0, help="day temperature minus ISA, °C")
    p.add_argument("--arspd-ratio", type=float, default=1.9936,
                   help="ArduPilot ARSPD_RATIO of the airspeed sensor: press_diff = EAS²/ratio; answered to "
                        "PARAM_REQUEST_READ (default 1.9936, ArduPilot's)")
    p.add_argument("--board-trim", type=board_trim, default=(0.0, 0.0), metavar="ROLL,PITCH",
                   help="the IMU board's tilt on the airframe, deg: its readings are in the board's axes, and "
                        "AHRS_TRIM_X/Y say it to PARAM_REQUEST_READ (default 0,0)")
    p.add_argument("--gps-antenna", type=gps_antenna, default=(0.0, 0.0, 0.0), metavar="X,Y,Z",
                   help="the GPS antenna from the IMU, m, body axes (forward, right, down): the fixes are its "
                        "position and velocity, and GPS_POS1_X/Y/Z say it to PARAM_REQUEST_READ (default 0,0,0)")
    p.add_argument("--fault", action="append", default=[], metavar="NAME[@START[+DUR]][:VALUE]",
                   help="inject a fault (see below); repeatable")
    p.add_argument("-q", "--quiet", action="store_true", help="no summary on stderr")
    return p


def _numbers(text: str, n: int, limit: float, what: str) -> tuple:
    """``n`` comma-separated finite numbers within ±``limit``, or an argparse error saying ``what``."""
    try:
        v = tuple(float(x) for x in text.split(","))
    except ValueError:
        v = ()
    if len(v) != n or not all(math.isfinite(x) and abs(x) <= limit for x in v):
        raise argparse.ArgumentTypeError(f"{text!r}: want {what}")
    return v


def board_trim(text: str) -> tuple:
    """``ROLL,PITCH`` in degrees, each within ArduPilot's ±10° of AHRS_TRIM."""
    return _numbers(text, 2, 10.0, "ROLL,PITCH in degrees, each within ±10 (ArduPilot's AHRS_TRIM range)")


def gps_antenna(text: str) -> tuple:
    """``X,Y,Z`` in metres, each within ArduPilot's ±5 m of GPS_POS1_*."""
    return _numbers(text, 3, 5.0, "X,Y,Z in metres, each within ±5 (ArduPilot's GPS_POS1 range)")


def make_params(args):
    from .parameters import AtmosphereParams, MagneticFieldParams, MissionParams, SensorParams, SimParams, WindParams

    wind = WindParams(turbulence=args.turbulence)
    if args.wind is not None:
        try:
            n, e = (float(v) for v in args.wind.split(","))
        except ValueError:
            raise ValueError(f"--wind {args.wind!r}: expected N,E in m/s") from None
        wind = replace(wind, wind_n=n, wind_e=e)
    mission = MissionParams(duration_s=args.duration, airspeed=args.airspeed)
    if args.lat is not None:
        mission = replace(mission, home_lat_deg=args.lat)
    if args.lon is not None:
        mission = replace(mission, home_lon_deg=args.lon)
    sensors = SensorParams(gps_rate_hz=args.gps_rate, gps_lag_s=args.gps_lag, arspd_ratio=args.arspd_ratio,
                           ins_filter_hz=args.ins_filter, compass_read_hz=args.compass_rate,
                           board_trim_deg=args.board_trim, gps_antenna_m=args.gps_antenna)
    geomag = MagneticFieldParams(0.0, 0.0, 0.0) if args.no_field_anomaly else MagneticFieldParams()
    return SimParams(wind=wind, mission=mission, sensors=sensors, geomag=geomag,
                     atmosphere=AtmosphereParams(isa_offset_c=args.isa_offset),
                     physics_rate_hz=args.physics_rate, ideal_sensors=args.ideal_sensors)


PAIR_OPTIONS = ("--wind", "--board-trim", "--gps-antenna")


def join_negative_pairs(argv: list) -> list:
    """``--wind -3,-2`` as ``--wind=-3,-2``: argparse takes a value that starts
    with '-' and is not a single number for an option of its own, and refuses
    the pair the help shows (the default wind is -2.83,-2.83)."""
    out: list = []
    for a in argv:
        if out and out[-1] in PAIR_OPTIONS and a.startswith("-") and "," in a:
            out[-1] = f"{out[-1]}={a}"
        else:
            out.append(a)
    return out


def main(argv=None) -> int:
    parser = build_parser()
    args = parser.parse_args(join_negative_pairs(sys.argv[1:] if argv is None else list(argv)))
    if not args.out and not args.tlog:
        parser.error("give at least one --out or --tlog")
    for name, v, lo, hi in (("--duration", args.duration, 0.01, 1e6), ("--imu-rate", args.imu_rate, 0.1, 1000.0),
                            ("--physics-rate", args.physics_rate, 10.0, 2000.0), ("--gps-rate", args.gps_rate, 0.1, 20.0),
                            ("--pressure-rate", args.pressure_rate, 0.1, 1000.0), ("--truth-rate", args.truth_rate, 0.1, 1000.0),
                            ("--airspeed", args.airspeed, 11.0, 22.0), ("--gps-lag", args.gps_lag, 0.0, 2.0),
                            ("--arspd-ratio", args.arspd_ratio, 0.5, 10.0), ("--ins-filter", args.ins_filter, 0.0, 1000.0),
                            ("--compass-rate", args.compass_rate, 0.0, 1000.0)):
        if not (lo <= v <= hi):
            parser.error(f"{name} {v:g} outside [{lo:g}, {hi:g}]")
    dt_us, gps_us = 1e6 / args.physics_rate, 1e6 / args.gps_rate
    if abs(dt_us - round(dt_us)) > 1e-6 or abs(gps_us / round(dt_us) - round(gps_us / round(dt_us))) > 1e-6:
        parser.error("--physics-rate must be a whole number of µs per step and a multiple of --gps-rate")
    lag_steps = args.gps_lag * args.physics_rate
    if abs(lag_steps - round(lag_steps)) > 1e-6:
        parser.error(f"--gps-lag {args.gps_lag:g} is not a whole number of physics steps (1/{args.physics_rate:g} s)")
    from .emitter import Emitter
    from .faults import FaultSet, parse_fault
    from .simulation import Simulation
    from .transports import Link, TlogWriter, open_transport

    try:
        params = make_params(args)
        faults = FaultSet(parse_fault(s, args.duration) for s in args.fault)
    except ValueError as exc:
        parser.error(str(exc))
    speedup = args.speedup
    if args.fast:
        speedup = 0.0
    if speedup is None:
        speedup = 1.0 if args.out else 0.0
    if speedup < 0:
        parser.error("--speedup must be >= 0")

    transports = []
    try:
        for spec in args.out:
            transports.append(open_transport(spec))
    except (ValueError, OSError, ImportError) as exc:
        for t in transports:
            t.close()
        print(f"mavekf-sitl: cannot open output: {exc}", file=sys.stderr)
        return 2
    except Exception as exc:  # pyserial's SerialException
        for t in transports:
            t.close()
        print(f"mavekf-sitl: cannot open output: {exc}", file=sys.stderr)
        return 2
    sim = Simulation(params, seed=args.seed, faults=faults, duration=args.duration)
    tlog = None
    if args.tlog:
        try:
            tlog = TlogWriter(args.tlog, int(round(params.mission.epoch_unix_s * 1e6)))
        except OSError as exc:
            print(f"mavekf-sitl: cannot write {args.tlog}: {exc}", file=sys.stderr)
            return 2
    link = Link(transports, tlog, faults, args.seed, speedup)
    rates = {"RAW_IMU": args.imu_rate, "SCALED_PRESSURE": args.pressure_rate, "GPS_RAW_INT": args.gps_rate,
             "SIMSTATE": args.truth_rate, "SIM_STATE": args.truth_rate,
             "SCALED_IMU2": args.imu_rate if args.scaled_imu2 else 0.0}
    if args.no_truth:
        for n in ("SIMSTATE", "SIM_STATE"):
            rates[n] = 0.0
    em = Emitter(sim, link, rates, send_attitude=not args.no_attitude, send_truth=not args.no_truth)

    from pymavlink.dialects.v20 import ardupilotmega as mavlink

    parsers = []
    for _ in transports:
        pr = mavlink.MAVLink(None)
        pr.robust_parsing = True
        parsers.append(pr)

    stop = {"sig": None}

    def on_signal(signum, frame):
        stop["sig"] = signum

    import threading

    old = {}
    if threading.current_thread() is threading.main_thread():  # in-process callers (tests) may use a thread
        old = {s: signal.signal(s, on_signal) for s in (signal.SIGINT, signal.SIGTERM)}
    wall0 = time.monotonic()
    link.start_clock()
    bad_in = 0
    rc = 0
    try:
        if tlog is not None:
            em.log_parameters(tlog.write, sim.t_us)
        em.tick()
        n = 0
        while not sim.done and stop["sig"] is None:
            sim.step()
            em.tick()
            n += 1
            if transports and (speedup > 0 or n % 10 == 0):
                for tr, pr in zip(transports, parsers):
                    for data in tr.poll():
                        try:
                            msgs = pr.parse_buffer(data) or []
                        except Exception:  # a corrupt frame from a peer is counted, never fatal
                            bad_in += 1
                            continue
                        for m in msgs:
                            if m.get_type() == "BAD_DATA":
                                bad_in += 1
                                continue
                            em.handle(m)
        link.flush(sim.t_us)
    except BrokenPipeError:
        rc = 1
    finally:
        link.close()
        for s, h in old.items():
            signal.signal(s, h)
    wall = time.monotonic() - wall0
    if not args.quiet:
        from .mission import PHASE_NAMES

        counts = ", ".join(f"{k} {v}" for k, v in em.counts.items() if v)
        sched = ", ".join(f"{PHASE_NAMES[ph]} {a:.0f}-{b:.0f}" for ph, a, b in sim.guidance.sched)
        why = f"stopped by signal {stop['sig']}" if stop["sig"] else "duration reached"
        print(f"mavekf-sitl: {why}: flew {sim.t:.1f} s in {wall:.1f} s wall; {link.packets} packets, "
              f"{link.bytes} bytes; {counts}; commands {em.commands_seen}, bad input {bad_in}; "
              f"phases {sched}", file=sys.stderr)
        dd, di, df = sim.field_anomaly
        print(f"mavekf-sitl: Earth field = WMM {math.degrees(dd):+.2f} deg declination, {math.degrees(di):+.2f} deg "
              f"inclination, {100 * df:+.1f} % intensity; GPS fixes {params.sensors.gps_lag_s:.3f} s old", file=sys.stderr)
        if faults:
            print(f"mavekf-sitl: faults {', '.join(f'{f.name}@{f.start:g}+{f.end - f.start:g}:{f.value:g}' for f in faults.faults)}; "
                  f"bytes corrupted {link.corrupted}, duplicated {link.duplicated}, swapped {link.swapped}",
                  file=sys.stderr)
        for tr in transports:
            if tr.dropped:
                print(f"mavekf-sitl: {tr.name}: {tr.dropped} packets dropped (no peer or link full)", file=sys.stderr)
    return rc


if __name__ == "__main__":
    sys.exit(main())
