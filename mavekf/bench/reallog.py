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
  horizontal position (the distance), and the **wind vector error**
  |w_est − w_ref| (both horizontal components). The reference wind is the
  log's own truth wind when it has one (our simulator's TRUE_WN / TRUE_WE),
  else ``--truth-wind SPEED@FROM_DEG`` (a constant wind: ArduPilot's SITL
  does not log it), else none.
* **reference**: ``truth`` (SIMSTATE / SIM_STATE / HIL_STATE_QUATERNION)
  when the log has it, else the autopilot's own estimate (``autopilot``:
  ATTITUDE / GLOBAL_POSITION_INT), which then is not also a row.

Rows: ``mavekf <estimator>`` (ours), ``autopilot`` (ATTITUDE / GLOBAL_POSITION_INT
/ WIND; on ArduPilot EKF3) and ``autopilot2`` (AHRS2; on ArduPilot DCM), each
with RMS, mean absolute error, bias and the number of pairs. The recorder and
the reference series are :mod:`mavekf.evaluation`'s.
"""

from __future__ import annotations

import json
import math
import sys
from pathlib import Path
from typing import Optional

import numpy as np

from mavekf.constants import wrap_deg
from mavekf.wiring import ESTIMATOR_KINDS

ROWS = (("ours", None), ("autopilot", "autopilot (ATTITUDE, GLOBAL_POSITION_INT, WIND; EKF3 on ArduPilot)"),
        ("autopilot2", "autopilot2 (AHRS2; DCM on ArduPilot)"))
QUANTITIES = ("roll_deg", "pitch_deg", "yaw_deg", "hpos_m", "wind_vec_mps")
EARTH_RADIUS_M = 6378137.0


def add_arguments(parser) -> None:
    parser.add_argument("log", metavar="LOG", help="a .tlog or DataFlash .bin log (with simulator truth, or at least the autopilot's estimate)")
    parser.add_argument("--estimator", choices=ESTIMATOR_KINDS, default="ekf",
                        help="our estimator, as mavekf replay --estimator (default ekf, the cascade)")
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


def _stats(e: np.ndarray) -> Optional[dict]:
    e = e[np.isfinite(e)]
    if e.size == 0:
        return None
    return {"rms": float(np.sqrt(np.mean(e * e))), "mean_abs": float(np.mean(np.abs(e))),
            "bias": float(np.mean(e)), "max_abs": float(np.max(np.abs(e))), "n": int(e.size)}


def _nearest(t_ref: np.ndarray, t: np.ndarray, max_dt: float) -> tuple:
    """Index into ``t_ref`` (sorted) of the sample nearest each ``t``, and the mask of pairs within ``max_dt``."""
    if t_ref.size == 0:
        return np.zeros(t.shape, dtype=int), np.zeros(t.shape, dtype=bool)
    i = np.clip(np.searchsorted(t_ref, t), 1, max(1, t_ref.size - 1))
    if t_ref.size == 1:
        j = np.zeros(t.shape, dtype=int)
    else:
        j = np.where(np.abs(t_ref[i - 1] - t) <= np.abs(t_ref[i] - t), i - 1, i)
    return j, np.abs(t_ref[j] - t) <= max_dt


def _series(rec, source: str, fields: tuple, boot: float, clock: str) -> np.ndarray:
    """Rows (time, *fields) of ``source`` in ``boot`` on ``clock`` ("log" or "autopilot"), sorted."""
    R = rec.reference_series(source, fields + (("log_time_s",) if clock == "log" else ()))
    if R is None:
        return np.zeros((0, 1 + len(fields)))
    R = R[R[:, 0] == boot]
    R = np.column_stack([R[:, -1], R[:, 2:2 + len(fields)]]) if clock == "log" else R[:, 1:]
    return R[np.argsort(R[:, 0], kind="stable")]


class _Truth:
    """The reference series of one boot: attitude, position and wind, sorted in time."""

    def __init__(self, rec, source: str, boot: float, wind_const: Optional[tuple], clock: str):
        self.att = _series(rec, source, ("roll_rad", "pitch_rad", "yaw_rad"), boot, clock)
        self.pos = _series(rec, source, ("lat_deg", "lon_deg"), boot, clock)
        wn = _series(rec, source, ("wind_north_mps",), boot, clock)
        we = _series(rec, source, ("wind_east_mps",), boot, clock)
        self.wind_series = (wn, we) if wn.shape[0] and we.shape[0] else None
        self.wind_const = wind_const
        spans = [a[:, 0] for a in (self.att, self.pos) if a.shape[0]]
        self.span = (min(float(x[0]) for x in spans), max(float(x[-1]) for x in spans)) if spans else None

    def wind_at(self, t: np.ndarray, max_dt: float) -> tuple:
        if self.wind_series is not None:
            wn, we = self.wind_series
            jn, okn = _nearest(wn[:, 0], t, max_dt + 0.5)  # truth wind is slower (10 Hz) and smooth
            je, oke = _nearest(we[:, 0], t, max_dt + 0.5)
            n, e = wn[jn, 1], we[je, 1]
            ok = okn & oke
            return np.where(ok, n, np.nan), np.where(ok, e, np.nan)
        if self.wind_const is not None:
            return np.full(t.shape, self.wind_const[0]), np.full(t.shape, self.wind_const[1])
        return np.full(t.shape, np.nan), np.full(t.shape, np.nan)


def _errors(truth: _Truth, t0: float, max_dt: float, att=None, pos=None, wind=None) -> dict:
    """Error arrays of one estimator against ``truth`` after ``t0``. ``att`` = (t, roll, pitch, yaw) in rad,
    ``pos`` = (t, lat, lon) in deg, ``wind`` = (t, north, east) in m/s."""
    out: dict = {}
    if att is not None and truth.att.shape[0]:
        t = att[0]
        keep = t >= t0
        j, ok = _nearest(truth.att[:, 0], t[keep], max_dt)
        for q, k in (("roll_deg", 1), ("pitch_deg", 2), ("yaw_deg", 3)):
            out[q] = wrap_deg(np.degrees(att[k][keep] - truth.att[j, k]))[ok]
    if pos is not None and truth.pos.shape[0]:
        t = pos[0]
        keep = t >= t0
        j, ok = _nearest(truth.pos[:, 0], t[keep], max_dt)
        lat_r = truth.pos[j, 1]
        dn = np.radians(pos[1][keep] - lat_r) * EARTH_RADIUS_M
        de = np.radians(pos[2][keep] - truth.pos[j, 2]) * EARTH_RADIUS_M * np.cos(np.radians(lat_r))
        out["hpos_m"] = np.hypot(dn, de)[ok]
    if wind is not None:
        t = wind[0]
        keep = t >= t0
        wn, we = truth.wind_at(t[keep], max_dt)
        out["wind_vec_mps"] = np.hypot(wind[1][keep] - wn, wind[2][keep] - we)
    return out


def _clock(rec) -> str:
    """"log" when every estimate and reference has a finite log time (tlogs, DataFlash), else "autopilot"."""
    from mavekf.evaluation import EST_INDEX

    E = rec.estimates()
    if E.shape[0] == 0 or not np.all(np.isfinite(E[:, EST_INDEX["log_time_s"]])):
        return "autopilot"
    for src in rec.sources:
        if not np.all(np.isfinite(rec.references(src)[:, -1])):
            return "autopilot"
    return "log"


def compare(rec, truth_wind: Optional[tuple] = None, skip: float = 0.2, max_dt: float = 0.1, clock: Optional[str] = None) -> dict:
    """{"reference": name, "clock": ..., "rows": {row: {quantity: stats}}} from a
    :class:`~mavekf.evaluation.Recorder`; pairs on ``clock`` ("log" time, "autopilot"
    time, or ``None``: log time where every sample has one)."""
    from mavekf.evaluation import EST_INDEX

    ref_source = "truth" if "truth" in rec.sources else ("autopilot" if "autopilot" in rec.sources else None)
    clock = clock or _clock(rec)
    result: dict = {"reference": ref_source, "clock": clock, "rows": {}}
    if ref_source is None:
        return result
    E = rec.estimates()
    acc: dict = {name: {} for name, _ in ROWS}

    def add(row, errs):
        for q, e in errs.items():
            acc[row].setdefault(q, []).append(e)

    boots = set(np.unique(E[:, EST_INDEX["boot"]]).tolist()) if E.shape[0] else set()
    boots |= set(np.unique(rec.references(ref_source)[:, 0]).tolist())
    tcol = EST_INDEX["log_time_s"] if clock == "log" else EST_INDEX["boot_time_s"]
    for boot in sorted(boots):
        truth = _Truth(rec, ref_source, boot, truth_wind, clock)
        if truth.span is None:
            continue
        t0 = truth.span[0] + skip * (truth.span[1] - truth.span[0])
        Eb = E[E[:, EST_INDEX["boot"]] == boot]
        if Eb.shape[0]:
            t = Eb[:, tcol]
            ok_att = Eb[:, EST_INDEX["attitude_ok"]] > 0.5
            ok_hdg = Eb[:, EST_INDEX["heading_ok"]] > 0.5
            roll = np.where(ok_att, Eb[:, EST_INDEX["roll"]], np.nan)
            pitch = np.where(ok_att, Eb[:, EST_INDEX["pitch"]], np.nan)
            yaw = np.where(ok_hdg, Eb[:, EST_INDEX["yaw"]], np.nan)
            add("ours", _errors(truth, t0, max_dt, att=(t, roll, pitch, yaw),
                                pos=(t, Eb[:, EST_INDEX["lat_deg"]], Eb[:, EST_INDEX["lon_deg"]]),
                                wind=(t, Eb[:, EST_INDEX["wind_n"]], Eb[:, EST_INDEX["wind_e"]])))
        for row in ("autopilot", "autopilot2"):
            if row == ref_source:
                continue
            parts = {}
            for key, fields in (("att", ("roll_rad", "pitch_rad", "yaw_rad")), ("pos", ("lat_deg", "lon_deg")),
                                ("wind", ("wind_north_mps", "wind_east_mps"))):
                S = _series(rec, row, fields, boot, clock)
                parts[key] = tuple(S.T) if S.shape[0] else None
            add(row, _errors(truth, t0, max_dt, **parts))
    for row, qs in acc.items():
        st = {q: _stats(np.concatenate(v)) for q, v in qs.items()}
        st = {q: x for q, x in st.items() if x is not None}
        if st:
            result["rows"][row] = st
    return result


def run(log, estimator: str = "ekf", config=None, truth_wind=None, skip: float = 0.2, max_dt: float = 0.1,
        clock: Optional[str] = None) -> dict:
    """Replay ``log`` (plain or compressed) and compare; the JSON-able result of ``mavekf bench reallog``."""
    from mavekf.replay import replay_file

    path = Path(log)
    if not path.is_file():
        raise FileNotFoundError(f"{path}: no such file")
    wind = parse_wind(truth_wind) if isinstance(truth_wind, str) else truth_wind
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
        cells = [f"{st[q]['rms']:13.2f}" if q in st else f"{'-':>13s}" for q in QUANTITIES]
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
