#!/usr/bin/env python3
"""How far behind their messages an autopilot's IMU and magnetometer data
are, measured against simulator truth (mavekf/decode/imu_delay.py and
mag_age.py use the results).

Usage: python tools/sensor_timing.py FLIGHT.tlog[.xz]

Reads RAW_IMU (or SCALED_IMU) and the simulator's SIMSTATE (true attitude
and body rates) from a tlog of ArduPilot SITL, or of mavekf-sitl.

* The gyro: the RAW_IMU rates against the true rates of ``shift`` ms
  earlier (truth interpolated on the log's time stamps); the shift with the
  smallest RMS is the IMU's delay (ArduPilot's INS low-pass: 11.3 ms at 20 Hz).
* The magnetometer: the IMU messages that carry a *new* field (the autopilot
  repeats the last one in between), their tilt-compensated heading against
  the true heading of ``shift`` ms earlier (levelled with the true roll and
  pitch of that instant); the best shift is the readings' age, printed with
  the interval between new readings and half of it (the decoder's rule).
* The GPS: each fix as the decoder stamps it (``GpsFix.time_s``), its
  position against SIMSTATE's and its velocity against SIM_STATE's of
  ``shift`` ms before (truth on the autopilot clock of its arrival); the best
  shift is the fixes' true lag (mavekf/decode/gps_delay.py: 85 ms on the
  shared ArduPlane SITL flight, against SITL's SIM_GPS1_LAG_MS of 100 ms).
"""

from __future__ import annotations

import argparse
import math

import numpy as np
from pymavlink import mavutil


def _read(path: str):
    conn = mavutil.mavlink_connection(path)
    imu, gyro, truth, last = [], [], [], None
    while (m := conn.recv_match(type=["RAW_IMU", "SCALED_IMU", "SIMSTATE"])) is not None:
        if m.get_type() == "SIMSTATE":
            truth.append((m._timestamp, m.roll, m.pitch, m.yaw, m.xgyro, m.ygyro, m.zgyro))
            continue
        gyro.append((m._timestamp, m.xgyro * 1e-3, m.ygyro * 1e-3, m.zgyro * 1e-3))
        if (field := (m.xmag, m.ymag, m.zmag)) != last:
            last = field
            t_ap = m.time_usec * 1e-6 if hasattr(m, "time_usec") else m.time_boot_ms * 1e-3
            imu.append((m._timestamp, t_ap, *field))
    return np.array(imu), np.array(gyro), np.array(truth)


def _gps_and_truth(path: str):
    """(fixes: t, lat, lon, vn, ve), (SIMSTATE: t, lat, lon), (SIM_STATE: t, vn, ve), all on the autopilot clock."""
    from mavekf.decode.mavlink_to_si import MavlinkDecoder
    from mavekf.samples import GpsFix

    conn = mavutil.mavlink_connection(path)
    dec = MavlinkDecoder()
    fixes, pos, vel = [], [], []
    while (m := conn.recv_match()) is not None:
        now, kind = dec.tb.now, m.get_type()
        if now is not None and kind == "SIMSTATE":
            pos.append((now, m.lat * 1e-7, m.lng * 1e-7))
        elif now is not None and kind == "SIM_STATE":
            vel.append((now, m.vn, m.ve))
        for x in dec.feed(m):
            if isinstance(x, GpsFix) and x.fix_type >= 3:
                v = x.groundspeed_mps
                fixes.append((x.time_s, x.lat_deg, x.lon_deg, v * math.cos(x.course_rad), v * math.sin(x.course_rad)))
    return np.array(fixes), np.array(pos), np.array(vel)


def _gps_lag(path: str):
    """Prints the scan; returns the best shifts (position, velocity), s, or None."""
    fix, pos, vel = _gps_and_truth(path)
    if len(fix) < 50 or len(pos) < 50:
        print("GPS: needs GPS_RAW_INT fixes and SIMSTATE")
        return None
    k_n = 6378137.0 * math.pi / 180.0
    k_e = k_n * math.cos(math.radians(float(fix[0, 1])))
    print("GPS: shift ms   RMS position error vs SIMSTATE (m)   RMS velocity error vs SIM_STATE (m/s)")
    best_p, best_v = (math.inf, 0.0), (math.inf, 0.0)
    for shift in np.arange(0.0, 0.2001, 0.005):
        ts = fix[:, 0] - shift
        dn = (fix[:, 1] - np.interp(ts, pos[:, 0], pos[:, 1])) * k_n
        de = (fix[:, 2] - np.interp(ts, pos[:, 0], pos[:, 2])) * k_e
        rp = float(np.sqrt(np.mean(dn * dn + de * de)))
        best_p = min(best_p, (rp, shift))
        rv = math.nan
        if len(vel) >= 50:
            dvn = fix[:, 3] - np.interp(ts, vel[:, 0], vel[:, 1])
            dve = fix[:, 4] - np.interp(ts, vel[:, 0], vel[:, 2])
            rv = float(np.sqrt(np.mean(dvn * dvn + dve * dve)))
            best_v = min(best_v, (rv, shift))
        print(f"     {shift * 1000:8.0f}   {rp:.3f}   {rv:.3f}")
    print(f"the fixes' lag behind their stamps: {best_p[1] * 1000:.0f} ms by position, "
          f"{best_v[1] * 1000:.0f} ms by velocity")
    return best_p[1], best_v[1]


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("tlog")
    args = ap.parse_args()
    from mavekf.link.log_files import plain_file

    with plain_file(args.tlog) as plain:  # mavutil reads plain tlogs only
        return _report(str(plain))


def _report(path: str) -> int:
    imu, gyro, truth = _read(path)
    if len(imu) < 100 or len(truth) < 100:
        print("needs a tlog with RAW_IMU / SCALED_IMU and SIMSTATE (ArduPilot SITL)")
        return 2
    g = gyro[np.arange(len(gyro)) > len(gyro) // 5]
    scan = []
    for shift in np.arange(0.0, 0.0401, 0.0025):
        d = [g[:, 1 + i] - np.interp(g[:, 0] - shift, truth[:, 0], truth[:, 4 + i]) for i in range(3)]
        scan.append((math.degrees(float(np.sqrt(np.mean(np.square(d))))), shift))
    print("gyro: shift ms   RMS rate error (deg/s)")
    for rms, shift in scan:
        print(f"      {shift * 1000:8.1f}   {rms:.3f}")
    print(f"the IMU's delay: {min(scan)[1] * 1000:.1f} ms (a 2-pole 20 Hz low-pass: 11.3 ms)")
    keep = np.arange(len(imu)) > len(imu) // 5  # after the alignment on the ground
    t, mx, my, mz = imu[keep, 0], imu[keep, 2], imu[keep, 3], imu[keep, 4]
    yaw_true = np.unwrap(truth[:, 3])
    best = (math.inf, 0.0)
    print("magnetometer: shift ms   RMS heading error (deg, mean removed)")
    for shift in np.arange(0.0, 0.1501, 0.005):
        ts = t - shift
        phi = np.interp(ts, truth[:, 0], truth[:, 1])
        theta = np.interp(ts, truth[:, 0], truth[:, 2])
        psi = np.interp(ts, truth[:, 0], yaw_true)
        xh = mx * np.cos(theta) + (my * np.sin(phi) + mz * np.cos(phi)) * np.sin(theta)
        yh = my * np.cos(phi) - mz * np.sin(phi)
        err = np.angle(np.exp(1j * (np.arctan2(-yh, xh) - psi)))
        rms = math.degrees(float(np.sqrt(np.mean((err - np.median(err)) ** 2))))
        best = min(best, (rms, shift))
        print(f"              {shift * 1000:8.0f}   {rms:.3f}")
    interval = float(np.median(np.diff(imu[:, 1])))
    print(f"new readings every {interval * 1000:.1f} ms (autopilot clock); the smallest error at "
          f"{best[1] * 1000:.0f} ms; half the interval: {interval * 500:.1f} ms")
    _gps_lag(path)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
