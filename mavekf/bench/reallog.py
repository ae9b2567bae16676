"""``mavekf bench reallog LOG``: one recorded flight, our estimate beside the autopilot's, against truth.

The log is replayed through the production path (:func:`mavekf.replay.replay_file`:
the decoder, pipeline and estimator of ``mavekf run``) and every estimate is
compared with the reference the log carries, the way issue 10 measures the
shared ArduPlane SITL flight:

* **pairing**: each estimate (ours at the ATTITUDE output rate; the
  autopilot's ATTITUDE, AHRS2, GLOBAL_POSITION_INT and WIND messages at their
  own rates) is paired with the reference sample *nearest in time* in the
  same autopilot boot, not interpolated. SIMSTATE / SIM_STATE carry no time
  of their own: the decoder stamps them with the autopilot time of the
  message before them (the same scheduler loop), so nearest in autopilot time
  is nearest in log time. Pairs further apart than ``--max-dt`` are dropped.
* **window**: the first ``--skip`` fraction (default 20 %) of each boot's
  reference span is excluded (alignment, take-off roll).
* **quantities**: roll, pitch, yaw (ours − reference, wrapped to ±180°),
  horizontal position (the distance), altitude (ours − reference, MSL), and the **wind vector error**
  |w_est − w_ref| (both horizontal components). The reference wind is the
  log's own truth wind when it has one (our simulator's TRUE_WN / TRUE_WE),
  else ``--truth-wind SPEED@FROM_DEG`` (a constant wind: ArduPilot's SITL
  does not log it), else none.
* **reference**: ``truth`` (SIMSTATE / SIM_STATE / HIL_STATE_QUATERNION)
  when the log has it, else the autopilot's own estimate (``autopilot``:
  ATTITUDE / GLOBAL_POSITION_INT), which then is not also a row.

Rows: ``mavekf <estimator>`` (ours), ``autopilot`` (ATTITUDE / GLOBAL_POSITION_INT
/ WIND; on ArduPilot EKF3) and ``autopilot2`` (AHRS2; on ArduPilot DCM), each
with RMS, mean absolute error, bias and the number of pairs. The recorder, the
pairing and the errors are :mod:`mavekf.evaluation`'s (its ``error_series`` with
``pairing="nearest"``); this module chooses the reference, the window and the rows.
"""

from __future__ import annotations

import json
import math
import sys
from pathlib import Path
from typing import Optional

import numpy as np

from mavekf.estimation import estimator_kind
from mavekf.wiring import ESTIMATOR_KINDS

ROWS = (("ours", None), ("autopilot", "autopilot (ATTITUDE, GLOBAL_POSITION_INT, WIND; EKF3 on ArduPilot)"),
        ("autopilot2", "autopilot2 (AHRS2; DCM on ArduPilot)"))
QUANTITIES = ("roll_deg", "pitch_deg", "yaw_deg", "hpos_m", "alt_m", "wind_vec_mps")


def add_arguments(parser) -> None:
    parser.add_argument("log", metavar="LOG", help="a .tlog or DataFlash .bin log (with simulator truth, or at least the autopilot's estimate)")
    parser.add_argument("--estimator", choices=ESTIMATOR_KINDS, default=None,
                        help="our estimator, as mavekf replay --estimator (default: the configuration's, ins)")
    parser.add_argument("--config", metavar="FILE", help="TOML configuration (the same file as mavekf run)")
    parser.add_argument("--truth-wind", metavar="SPEED@FROM_DEG", default=None,
                        help="constant truth wind for logs that do not carry it, e.g. 9@250 (m/s, the direction it comes from)")
    parser.add_argument("--skip", type=float, default=0.2, metavar="FRACTION", help="leading fraction of each boot excluded (default 0.2)")
    parser.add_argument("--max-dt", type=float, default=0.1, metavar="S", help="largest estimate-reference time difference paired, s (default 0.1)")
    parser.add_argument("--clock", choices=("log", "autopilot"), default=None,
                        help="pair on log time (default where every sample has one) or on autopilot time")
    parser.add_argument("--json", action="store_true", help="print one JSON object")


def parse_wind(text: Optional[str]) -> Optional[tuple]:
    """``"9@250"`` → (north, east) velocity of the air, m/s (it blows *towards* 70°)."""
    if text is None:
        return None
    try:
        speed_s, from_s = text.split("@")
        speed, from_deg = float(speed_s), float(from_s)
    except ValueError:
        raise ValueError(f"--truth-wind {text!r}: expected SPEED@FROM_DEG, e.g. 9@250") from None
    if not (math.isfinite(speed) and math.isfinite(from_deg) and speed >= 0.0):
        raise ValueError(f"--truth-wind {text!r}: speed must be finite and ≥ 0")
    a = math.radians(from_deg)
    return (-speed * math.cos(a), -speed * math.sin(a))


def _stats(m) -> Optional[dict]:
    st = m.stats()
    if st is None:
        return None
    return {"rms": st["rms"], "mean_abs": st["mean"], "bias": st["bias"], "max_abs": st["max"], "n": st["n"]}


def compare(rec, truth_wind: Optional[tuple] = None, skip: float = 0.2, max_dt: float = 0.1, clock: Optional[str] = None) -> dict:
    """{"reference": name, "clock": ..., "rows": {row: {quantity: stats}}} from a
    :class:`~mavekf.evaluation.Recorder`; pairs on ``clock`` ("log" time, "autopilot"
    time, or ``None``: log time where every sample has one). The errors are
    :func:`mavekf.evaluation.error_series` with ``pairing="nearest"``; this
    function only chooses the reference, the window and the rows."""
    from mavekf.evaluation import Moments, default_clock, error_series, reference_span

    ref_source = "truth" if "truth" in rec.sources else ("autopilot" if "autopilot" in rec.sources else None)
    clock = clock or default_clock(rec)
    result: dict = {"reference": ref_source, "clock": clock, "rows": {}}
    if ref_source is None:
        return result
    t0: dict = {}  # boot → start of the window (the first `skip` of its reference span left out)
    for row, _ in ROWS:
        of = "ours" if row == "ours" else row
        if of == ref_source or (of != "ours" and of not in rec.sources):
            continue
        moments: dict = {}
        for q, s in error_series(rec, ref_source, pairing="nearest", of=of, clock=clock, max_dt=max_dt,
                                 truth_wind=truth_wind).items():
            keep = np.zeros(s.error.shape, dtype=bool)
            for boot in np.unique(s.boot):
                if boot not in t0:
                    span = reference_span(rec, ref_source, boot, clock)
                    t0[boot] = span[0] + skip * (span[1] - span[0]) if span else np.inf
                keep |= (s.boot == boot) & (s.time_s >= t0[boot])
            moments[q] = m = Moments()
            m.add(s.error[keep])
        st = {q: x for q in QUANTITIES if q in moments and (x := _stats(moments[q])) is not None}
        if st:
            result["rows"][row] = st
    return result


def run(log, estimator: Optional[str] = None, config=None, truth_wind=None, skip: float = 0.2, max_dt: float = 0.1,
        clock: Optional[str] = None) -> dict:
    """Replay ``log`` (plain or compressed) and compare; the JSON-able result of ``mavekf bench reallog``."""
    from mavekf.replay import replay_file

    path = Path(log)
    if not path.is_file():
        raise FileNotFoundError(f"{path}: no such file")
    wind = parse_wind(truth_wind) if isinstance(truth_wind, str) else truth_wind
    estimator = estimator_kind(estimator, config.estimator if config is not None else None)
    summary = replay_file(path, config, estimator=estimator, keep_recorder=True)
    rec = summary.pop("recorder")
    res = compare(rec, wind, skip, max_dt, clock)
    res.update({"file": str(path), "estimator": estimator, "skip_fraction": skip, "max_dt_s": max_dt,
                "truth_wind": truth_wind if isinstance(truth_wind, str) else None,
                "autopilot_time_s": summary.get("autopilot_time_s"), "imu_rate_hz": summary.get("imu_rate_hz"),
                "resets": summary.get("resets"), "notes": summary.get("notes", [])})
    return res


def format_table(res: dict) -> str:
    labels = {"ours": f"mavekf {res['estimator']}", **{k: v for k, v in ROWS if v}}
    L = [f"mavekf bench reallog {res['file']}: RMS against {res['reference']}, each estimate paired with the nearest "
         f"reference sample in {res['clock']} time (≤ {res['max_dt_s']:g} s), the first {res['skip_fraction'] * 100:.0f} % excluded"
         + (f"; truth wind {res['truth_wind']} (m/s @ from-deg)" if res.get("truth_wind") else ""), ""]
    head = f"{'':62s} " + " ".join(f"{q:>13s}" for q in QUANTITIES)
    L.append(head)
    for row, st in res["rows"].items():
        cells = [f"{st[q]['rms']:13.3f}" if q in st else f"{'-':>13s}" for q in QUANTITIES]
        L.append(f"{labels.get(row, row):62s} " + " ".join(cells))
    for n in res.get("notes", []):
        L.append(f"note: {n}")
    return "\n".join(L)


def main(args) -> int:
    import logging

    logging.getLogger("mavekf").setLevel(logging.ERROR)  # cross-check warnings are not results
    from mavekf.config import ConfigError, load_config

    try:
        cfg = load_config(args.config)
        wind = parse_wind(args.truth_wind)
    except (ConfigError, ValueError) as exc:
        print(f"mavekf bench reallog: {exc}", file=sys.stderr)
        return 2
    if not 0.0 <= args.skip < 1.0:
        print("mavekf bench reallog: --skip must be in [0, 1)", file=sys.stderr)
        return 2
    from mavekf.wiring import LogError

    try:
        res = run(args.log, args.estimator, cfg, wind, args.skip, args.max_dt, args.clock)
    except (FileNotFoundError, LogError) as exc:
        print(f"mavekf bench reallog: {exc}", file=sys.stderr)
        return 2
    res["truth_wind"] = args.truth_wind
    print(json.dumps(res, indent=1) if args.json else format_table(res))
    return 0 if res["rows"] else 1
