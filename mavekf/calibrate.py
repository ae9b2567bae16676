"""``mavekf calibrate LOG [--write FILE]``: temperature coefficients from a log at rest.

Record a log (tlog or DataFlash ``.bin``) of the vehicle standing still while
its temperature changes — a cold start warming up in the sun, or a cool box
— and this command fits the bias-versus-temperature model of the gyro,
accelerometer and pressure sensors with the estimator's own
:func:`mavekf.estimation.temperature.fit_temperature_model` (see its
docstring for what is and is not identifiable: the gyro's whole reading at
rest is bias; for the accelerometer and static pressure only the
temperature-dependent terms are fitted).

The samples come through the same decoders as ``run`` and ``replay``
(:mod:`mavekf.decode`), so units are converted in one place. Samples taken
while the vehicle moved (|ω| above ``--max-rate``, or the specific force
away from 1 g) are left out and counted. The fit is printed; ``--write FILE``
puts it into the ``[estimator.temperature]`` section of a TOML configuration
(other sections of an existing file are kept).
"""

from __future__ import annotations

import math
import sys
from pathlib import Path

from mavekf.constants import G0 as G


def add_arguments(parser) -> None:
    parser.add_argument("log", metavar="LOG", help=".tlog or DataFlash .bin of the vehicle at rest across a temperature change")
    parser.add_argument("--write", metavar="FILE", help="write the [estimator.temperature] section into this TOML file")
    parser.add_argument("--degree", type=int, default=1, help="polynomial degree in temperature (default 1)")
    parser.add_argument("--reference", type=float, default=None, metavar="DEG_C", help="reference temperature (default: the mean)")
    parser.add_argument("--max-rate", type=float, default=0.1, metavar="RAD_S", help="samples with |ω| above this are motion, not bias (default 0.1)")


def collect_samples(path, config=None):
    """(imu samples, pressure samples) of a log, through the project's decoders."""
    from mavekf.samples import ImuSample, PressureSample
    from mavekf.wiring import open_log

    log = open_log(path, config)
    dec, src = log.decoder, log.source
    imu, press = [], []
    for _, m in src:
        for s in dec.feed(m):
            k = type(s)
            if k is ImuSample:
                imu.append(s)
            elif k is PressureSample:
                press.append(s)
        if dec.events:
            dec.pop_events()
    return imu, press, dec


def at_rest(imu, max_rate: float):
    """Keep the samples of a vehicle at rest; returns (kept, n_moving)."""
    kept, moving = [], 0
    for s in imu:
        w = math.sqrt(s.p_rps ** 2 + s.q_rps ** 2 + s.r_rps ** 2)
        f = math.sqrt(s.ax_mps2 ** 2 + s.ay_mps2 ** 2 + s.az_mps2 ** 2)
        if w > max_rate or abs(f - G) > 0.5:
            moving += 1
        else:
            kept.append(s)
    return kept, moving


def write_section(path, temperature_config) -> None:
    """Set ``[estimator.temperature]`` in a TOML file, keeping everything else."""
    import tomli_w
    import tomllib

    from mavekf.config import to_dict

    p = Path(path)
    data = {}
    if p.exists() and p.read_text(encoding="utf-8").strip():
        data = tomllib.loads(p.read_text(encoding="utf-8"))
    data.setdefault("estimator", {})["temperature"] = to_dict(temperature_config)
    p.write_text(tomli_w.dumps(data), encoding="utf-8")


def section_text(temperature_config) -> str:
    import tomli_w

    from mavekf.config import to_dict

    return tomli_w.dumps({"estimator": {"temperature": to_dict(temperature_config)}})


def main(args) -> int:
    from mavekf.estimation.temperature import fit_temperature_model
    from mavekf.wiring import LogError

    path = Path(args.log)
    try:
        imu, press, dec = collect_samples(path)
    except LogError as exc:
        print(f"mavekf calibrate: {exc}", file=sys.stderr)
        return 2
    imu_t = [s for s in imu if s.temperature_c is not None]
    press_t = [s for s in press if s.temperature_c is not None]
    print(f"{path}: {len(imu)} IMU samples ({len(imu_t)} with a temperature), "
          f"{len(press)} pressure samples ({len(press_t)} with a temperature)")
    kept, moving = at_rest(imu_t, args.max_rate)
    if moving:
        print(f"  left out {moving} IMU samples taken while moving (|ω| > {args.max_rate} rad/s or |f| not 1 g)")
    if not kept and not press_t:
        print("mavekf calibrate: no samples with a temperature at rest: the log must carry IMU or barometer "
              "temperatures (RAW_IMU.temperature / SCALED_IMU.temperature / SCALED_PRESSURE, DataFlash IMU.Temp / BARO.Temp)",
              file=sys.stderr)
        return 1
    try:
        fit = fit_temperature_model(kept, press_t, degree=args.degree, reference_c=args.reference)
    except ValueError as exc:
        print(f"mavekf calibrate: {exc}", file=sys.stderr)
        return 1
    print(fit.summary())
    print()
    print(section_text(fit.config), end="")
    if args.write:
        write_section(args.write, fit.config)
        print(f"wrote [estimator.temperature] to {args.write}")
    return 0
