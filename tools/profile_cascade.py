#!/usr/bin/env python3
"""Time the estimators per IMU sample on a synthetic flight (no simulator).

Usage: python tools/profile_cascade.py [--seconds 180] [--imu-hz 100] [--profile]

Feeds pre-built samples (IMU 100 Hz with a magnetometer reading on every
sample as RAW_IMU carries it, pressure 20 Hz, GPS 5 Hz by default) through CascadedEKF and VGO and prints the wall time per
IMU sample, *including* the amortised mag/pressure/GPS updates and one
``estimate`` per GPS fix. CPU time of this process (time.process_time), best of several repeats: the
figures least disturbed by other processes on a shared machine. ``--profile`` adds a cProfile table.
"""

from __future__ import annotations

import argparse
import importlib.util
import pathlib
import time

ROOT = pathlib.Path(__file__).resolve().parents[1]


def _synthetic():
    spec = importlib.util.spec_from_file_location("synthetic", ROOT / "tests" / "estimation" / "synthetic.py")
    mod = importlib.util.module_from_spec(spec)
    import sys

    sys.modules["synthetic"] = mod  # dataclasses look their module up
    spec.loader.exec_module(mod)
    return mod


def run_once(cls, cfg, events):
    est = cls(cfg)
    ui, up, ug = est.update_imu, est.update_pressure, est.update_gps
    t0 = time.process_time()  # CPU time: less disturbed by the other processes on a shared machine
    for kind, s in events:
        if kind == 0:
            ui(s)
        elif kind == 1:
            up(s)
        else:
            ug(s)
            _ = est.estimate
    return time.process_time() - t0, est


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=180.0)
    ap.add_argument("--imu-hz", type=float, default=100.0)
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--profile", action="store_true")
    ap.add_argument("--two-stage", action="store_true")
    ap.add_argument("--mag-every", type=int, default=1, help="a magnetometer reading on every Nth IMU sample (1 = RAW_IMU style)")
    a = ap.parse_args()
    from mavekf.estimation.cascade import CascadedEKF
    from mavekf.estimation.settings import EstimatorConfig
    from mavekf.estimation.vgo import VGO

    syn = _synthetic()
    k = a.imu_hz / 100.0
    fl = syn.make_flight(duration_s=a.seconds, imu_hz=a.imu_hz, mag_every=a.mag_every,
                         pressure_every=max(1, round(5 * k)), gps_every=max(1, round(20 * k)))
    code = {"imu": 0, "pressure": 1, "gps": 2}
    events = [(code[kind], s) for kind, s in fl.events()]
    n_imu = len(fl.imu)
    cfg = EstimatorConfig(mode="two_stage" if a.two_stage else "three_stage")
    print(f"{n_imu} IMU samples at {a.imu_hz:g} Hz, {len(fl.pressure)} pressure, {len(fl.gps)} GPS")
    for name, cls in (("CascadedEKF", CascadedEKF), ("VGO", VGO)):
        best = min(run_once(cls, cfg, events)[0] for _ in range(a.repeats))
        print(f"{name:12s} {best / n_imu * 1e6:6.2f} µs per IMU sample (all updates amortised), "
              f"{n_imu / best:,.0f} IMU samples/s")
    if a.profile:
        import cProfile
        import pstats

        pr = cProfile.Profile()
        pr.enable()
        run_once(CascadedEKF, cfg, events)
        pr.disable()
        pstats.Stats(pr).sort_stats("tottime").print_stats(15)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
