"""``mavekf bench faults``: what the estimator does on a bad day, measured.

For each scenario of issue 6 the fake autopilot (``mavekf-sitl``, run as a
separate process: mavekf never imports the simulator) flies a short version of
the paper's mission into a tlog with one fault switched on in the intended
flight phase. The tlog is replayed through the same reader, decoder, pipeline
and estimator as ``mavekf replay`` / ``mavekf run``, and the estimate is
compared with the simulator's truth (SIMSTATE) on the log's own time line:

* error **before** the fault (baseline), **during** it (from 40 s on: the
  start-up transient is nobody's fault) and **after** it (the ``after_s``
  seconds following its end): max and RMS of roll, pitch, yaw (degrees) and
  horizontal position (m), and the same windows of the no-fault flight;
* **time to recover**: how long after the fault's end the error last exceeds
  its threshold within the after-window. Threshold per quantity: the larger
  of an absolute floor (2° roll/pitch, 3° yaw, 5 m position) and 3× the RMS
  error of the *same seconds of the same flight without the fault* (one
  extra no-fault flight per run, so a loiter's normal error is not mistaken
  for a fault's); without that reference, 3× the RMS of the minute before
  the fault (the floor alone for the temperature swing). ``None`` when it
  never comes back within the window;
* **samples rejected**: what the decoder rejected (by reason), what the
  estimator gated (``EstimatorHealth.rejected``, counted from the fault's
  start to the end of the after-window), what the tlog reader rejected
  (whole flight); the estimator's and decoder's events
  (state changes, resets) during and after the fault;
* **crashes and non-finite outputs**: an exception escaping the replay, one
  caught by the pipeline (it resets the filter and carries on: still counted
  as a crash here), one while encoding the outputs, the simulator failing;
  every estimate is encoded and packed as the daemon would publish it
  (ATTITUDE, GLOBAL_POSITION_INT, WIND, WIND_COV, ESTIMATOR_STATUS) and every
  float on the wire checked, and a NaN in an estimate field whose health flag
  claims it valid (``attitude_ok``, ``heading_ok``, ``navigation_ok``) is
  counted too. Outputs the encoder skips because a quantity is not known yet
  (right after a reset) are reported, not failed.

Pass/fail (issue 6): 60 s GPS outage → horizontal error ≤ 60 m at its end;
GPS glitch → horizontal error ≤ 5 m throughout (during and after); magnetometer
disturbance → yaw error ≤ 3° throughout; recovery ≤ 10 s after every fault;
zero crashes; zero non-finite outputs.

Scenarios run in ``--jobs`` worker processes (2 by default), each of which
starts its own simulator process.
"""

from __future__ import annotations

import json
import math
import os
import shutil
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Optional

from mavekf.pipeline import Sink
from mavekf.sitl_process import sitl_command

DEG = math.pi / 180.0
EARTH_R_M = 6378137.0

# Mission length for every scenario. With sitl's schedule (climb
# max(50 s, 10 %), then cruise 40 %, loiter 40 %, descent 20 % of the rest)
# a 400 s flight is climb 0-50 s, cruise 50-190 s, loiter 190-330 s,
# descent 330-400 s. The phase at each fault is checked from the log's own
# phase labels and reported (``phase_at_start``).
DURATION_S = 400.0
AFTER_S = 40.0
"""Seconds after the fault's end in which errors and recovery are measured."""
RECOVERY_TARGET_S = 10.0
OUTAGE_HPOS_TARGET_M = 60.0
GLITCH_HPOS_TARGET_M = 5.0
MAG_YAW_TARGET_DEG = 3.0
# Recovery thresholds: max(floor, k × baseline RMS).
FLOOR = {"roll_deg": 2.0, "pitch_deg": 2.0, "yaw_deg": 3.0, "hpos_m": 5.0}
BASELINE_K = 3.0


@dataclass(frozen=True)
class Scenario:
    name: str
    faults: tuple
    """``--fault`` switches for mavekf-sitl (NAME@START+DURATION[:VALUE])."""
    start_s: float
    end_s: float
    """The fault window on the flight's time line, s."""
    phase: str
    """The flight phase the fault is meant to hit."""
    description: str
    after_s: float = AFTER_S
    relative_thresholds: bool = True
    """False: recovery thresholds are the absolute floors only (for a fault
    present from take-off, whose "baseline" would already carry it)."""


def _sc(name, fault, start, dur, phase, desc, value=None, after_s=AFTER_S, relative=True):
    spec = f"{fault}@{start:g}+{dur:g}" + (f":{value:g}" if value is not None else "")
    return Scenario(name, (spec,), start, start + dur, phase, desc, after_s, relative)


SCENARIOS = {s.name: s for s in (
    _sc("gps_outage_cruise", "gps_outage", 110, 60, "cruise", "GPS reports no fix for 60 s on a cruise leg"),
    _sc("gps_outage_loiter", "gps_outage", 230, 60, "loiter", "GPS reports no fix for 60 s in the loiter orbit"),
    _sc("gps_glitch", "gps_jump", 130, 5, "cruise", "GPS position jumps 50 m for 5 s, then returns", 50),
    _sc("mag_disturbance", "mag_disturbance", 130, 20, "cruise", "magnetic field rotated 30° about body z for 20 s", 30),
    _sc("imu_dropout", "imu_dropout", 130, 2, "cruise", "no IMU message for 2 s"),
    _sc("accel_saturation", "accel_saturation", 130, 2, "cruise", "strong vertical gust with a 25 g shock: accelerometers clip at ±16 g", 8),
    _sc("reboot", "reboot", 130, 3, "cruise", "autopilot silent 3 s, then its clocks restart from 0"),
    _sc("corrupt_bytes", "corrupt_bytes", 80, 120, "cruise", "1 % of link bytes flipped for 120 s", 0.01),
    _sc("duplicate_reorder", "duplicate_reorder", 80, 120, "cruise", "bursts of duplicated and pairwise swapped packets for 120 s", 0.02),
    _sc("temperature_swing", "temperature_swing", 0, 300, "all",
        "avionics temperature rises 40 °C over 300 s, then stays (recovery: the 40 s at the new temperature)", 40,
        relative=False),
)}


# ----------------------------------------------------------------- running


def run_sitl(tlog: Path, faults, duration_s: float, seed: int, extra=(), timeout_s: float = 600.0) -> dict:
    """Fly the simulator into ``tlog``; returns the process outcome (never raises on its failure)."""
    cmd = sitl_command("--tlog", str(tlog), "--duration", f"{duration_s:g}", "--seed", str(seed))
    for f in faults:
        cmd += ["--fault", f]
    cmd += list(extra)
    t0 = time.perf_counter()
    try:
        p = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout_s)
        rc, err = p.returncode, p.stderr[-2000:]
    except subprocess.TimeoutExpired:
        rc, err = -1, f"timed out after {timeout_s:g} s"
    return {"cmd": cmd, "returncode": rc, "stderr": err, "wall_s": time.perf_counter() - t0}


class Recorder(Sink):
    """A pipeline sink keeping what the analysis needs, as flat lists (cheap)."""

    def __init__(self):
        self.est_t: list = []
        self.est: list = []       # (roll, pitch, yaw, lat, lon, alt)
        self.flags: list = []     # (gps_ok, navigation_ok, heading_ok, mag_used)
        from mavekf.publish.si_to_mavlink import MavlinkEncoder

        self._enc = MavlinkEncoder()
        self.nonfinite = 0
        self.nonfinite_published = 0
        self.publish_errors = 0
        self.nonfinite_examples: list = []
        self.truth_t: list = []
        self.truth: list = []     # (roll, pitch, yaw, lat, lon)
        self.phase_t: list = []
        self.phase: list = []
        self.events: list = []    # (log_time, text)
        self.rejected_snap: list = []  # (log_time, dict) once per second
        self._next_snap = -math.inf

    # (field, health flag that claims it valid): a NaN there while the flag is
    # set is an estimator fault even though the encoder would skip it
    CLAIMS = (("roll_rad", "attitude_ok"), ("pitch_rad", "attitude_ok"), ("yaw_rad", "heading_ok"),
              ("lat_deg", "navigation_ok"), ("lon_deg", "navigation_ok"), ("north_m", "navigation_ok"),
              ("east_m", "navigation_ok"), ("groundspeed_mps", "navigation_ok"), ("course_rad", "navigation_ok"),
              ("wind_north_mps", "navigation_ok"), ("wind_east_mps", "navigation_ok"))

    def on_estimate(self, est, due, log_time_s, boot_time_s):
        self.est_t.append(log_time_s)
        self.est.append((est.roll_rad, est.pitch_rad, est.yaw_rad, est.lat_deg, est.lon_deg, est.alt_m))
        h = est.health
        self.flags.append((h.gps_ok, h.navigation_ok, h.heading_ok, h.mag_used))
        for name, flag in self.CLAIMS:
            v = getattr(est, name)
            if not (v == v and abs(v) != math.inf) and getattr(h, flag):
                self.nonfinite += 1
                if len(self.nonfinite_examples) < 5:
                    self.nonfinite_examples.append((log_time_s, name, "claimed valid by " + flag))
        self._publish(est, boot_time_s, log_time_s)
        if log_time_s >= self._next_snap:
            self._next_snap = log_time_s + 1.0
            self.rejected_snap.append((log_time_s, dict(h.rejected), dict(h.resets)))

    def _publish(self, est, boot_time_s, log_time_s):
        """Encode what the daemon would publish, pack it with pymavlink, and
        check every float that goes on the wire (a message the encoder skips
        because its values are unknown is counted, not an error)."""
        from mavekf.publish.si_to_mavlink import nonfinite_fields

        enc = self._enc
        try:
            msgs = (enc.attitude_msg(est, boot_time_s), enc.global_position_msg(est, boot_time_s),
                    enc.wind_msg(est), enc.wind_cov_msg(est, boot_time_s), enc.estimator_status_msg(est, boot_time_s))
            for m in msgs:
                if m is None:
                    continue
                enc.pack(m)
                for f in nonfinite_fields(m):  # NaN where the definition says "NaN if unknown" is no error
                    self.nonfinite_published += 1
                    if len(self.nonfinite_examples) < 5:
                        self.nonfinite_examples.append((log_time_s, f"{m._type}.{f}", "published"))
        except Exception as exc:  # a publishing crash is a crash
            self.publish_errors += 1
            if len(self.nonfinite_examples) < 5:
                self.nonfinite_examples.append((log_time_s, "publish", f"{type(exc).__name__}: {exc}"))

    def on_reference(self, ref, log_time_s):
        if ref.source != "truth":
            return
        if ref.phase is not None:
            self.phase_t.append(log_time_s)
            self.phase.append(ref.phase)
        if ref.roll_rad is not None and ref.lat_deg is not None:
            self.truth_t.append(log_time_s)
            self.truth.append((ref.roll_rad, ref.pitch_rad, ref.yaw_rad, ref.lat_deg, ref.lon_deg))

    def on_event(self, text, severity, log_time_s):
        self.events.append((log_time_s, text))

    def close(self):
        pass


def replay(tlog: Path, estimator: str = "ekf", config=None):
    """Replay ``tlog`` exactly as ``mavekf replay`` builds its pipeline (same
    config objects, reader, decoder, estimator factory, output schedule and
    cross-check), with a :class:`Recorder` as the sink; returns
    ``(recorder, pipeline, source, crash_text_or_None)``."""
    from mavekf.wiring import build_pipeline, open_log, run_log

    rec = Recorder()
    log = open_log(tlog, config)
    pipe = build_pipeline(log.decoder, log.config, estimator, [rec])
    crash = None
    try:
        run_log(pipe, log.source)
    except Exception as exc:  # the point of the benchmark: report it, do not hide it
        import traceback

        crash = f"{type(exc).__name__}: {exc} | " + traceback.format_exc(limit=4).replace("\n", " ")
    return rec, pipe, log.source, crash


# ---------------------------------------------------------------- analysis


def _wrap_deg(a):
    import numpy as np

    return (np.asarray(a) + 180.0) % 360.0 - 180.0


def errors_vs_truth(est_t, est, truth_t, truth):
    """Errors of each estimate against the truth interpolated at its time.

    ``est`` rows: roll, pitch, yaw (rad), lat, lon (deg); ``truth`` rows the
    same. Returns ``(t, {"roll_deg", "pitch_deg", "yaw_deg", "hpos_m"})``
    numpy arrays; an estimate outside the truth's time span, or whose position
    is not yet known, gets ``nan`` (excluded, not counted as zero).
    """
    import numpy as np

    t = np.asarray(est_t, float)
    e = np.asarray(est, float).reshape(-1, 6) if len(est) else np.zeros((0, 6))
    tt = np.asarray(truth_t, float)
    tr = np.asarray(truth, float).reshape(-1, 5) if len(truth) else np.zeros((0, 5))
    out = {k: np.full(len(t), np.nan) for k in ("roll_deg", "pitch_deg", "yaw_deg", "hpos_m")}
    if len(t) == 0 or len(tt) < 2:
        return t, out
    order = np.argsort(tt, kind="stable")
    tt, tr = tt[order], tr[order]
    inside = (t >= tt[0]) & (t <= tt[-1])
    for i, k in ((0, "roll_deg"), (1, "pitch_deg")):
        ref = np.interp(t, tt, np.unwrap(tr[:, i]))
        out[k] = np.where(inside, _wrap_deg(np.degrees(e[:, i] - ref)), np.nan)
    yref = np.interp(t, tt, np.unwrap(tr[:, 2]))
    out["yaw_deg"] = np.where(inside, _wrap_deg(np.degrees(e[:, 2] - yref)), np.nan)
    lat = np.interp(t, tt, tr[:, 3])
    lon = np.interp(t, tt, tr[:, 4])
    dn = np.radians(e[:, 3] - lat) * EARTH_R_M
    de = np.radians(e[:, 4] - lon) * EARTH_R_M * np.cos(np.radians(lat))
    out["hpos_m"] = np.where(inside, np.hypot(dn, de), np.nan)
    return t, out


def window_stats(t, err, a, b) -> dict:
    """``{quantity: {"max": …, "rms": …}}`` over ``a ≤ t < b`` (absolute errors;
    ``None`` where no finite error lies in the window), plus ``n``."""
    import numpy as np

    sel = (t >= a) & (t < b)
    res = {"n": int(sel.sum())}
    for k, v in err.items():
        x = np.abs(v[sel])
        x = x[np.isfinite(x)]
        res[k] = {"max": round(float(x.max()), 3), "rms": round(float(np.sqrt(np.mean(x * x))), 3)} if len(x) else None
    return res


def recovery_time(t, err, end_s, after_s, thresholds) -> Optional[float]:
    """Seconds after ``end_s`` at which every error is back within its
    threshold for the rest of the after-window; 0 if it never left. ``None``
    if an error is still beyond its threshold (or unknown) at the window's end."""
    import numpy as np

    sel = (t >= end_s) & (t < end_s + after_s)
    if not sel.any():
        return None
    ts = t[sel]
    bad = np.zeros(len(ts), bool)
    for k, thr in thresholds.items():
        v = np.abs(err[k][sel])
        bad |= ~(v <= thr)  # nan counts as not recovered
    if not bad.any():
        return 0.0
    last_bad = int(np.nonzero(bad)[0][-1])
    if last_bad == len(ts) - 1:
        return None
    return round(float(ts[last_bad + 1] - end_s), 2)


def value_at(t, err_k, at_s, span_s=1.0) -> Optional[float]:
    """Largest error in the last ``span_s`` before ``at_s`` (e.g. "at the end of the outage")."""
    import numpy as np

    sel = (t >= at_s - span_s) & (t < at_s)
    x = np.abs(err_k[sel])
    x = x[np.isfinite(x)]
    return round(float(x.max()), 3) if len(x) else None


def _counts_between(snaps, a, b):
    """Increase of the estimator's rejection and reset counters from the last
    snapshot at or before ``a`` to the last one at or before ``b``."""
    first = last = None
    for ts, rej, res in snaps:
        if first is None or ts <= a:
            first = (rej, res)
        if ts <= b:
            last = (rej, res)
    if first is None or last is None:
        return {}, {}
    d_rej = {k: v - first[0].get(k, 0) for k, v in last[0].items() if v - first[0].get(k, 0)}
    d_res = {k: v - first[1].get(k, 0) for k, v in last[1].items() if v - first[1].get(k, 0)}
    return d_rej, d_res


def analyse(sc: Scenario, rec: Recorder, pipe, src, crash, sim: dict, ref=None) -> dict:
    """Figures and pass/fail of one scenario. ``ref``: ``(t, err)`` of the same
    seed flown without the fault, which sets the recovery thresholds (what
    "normal" is at that moment of the flight) and is reported beside."""
    import numpy as np

    res: dict = {"description": sc.description, "faults": list(sc.faults), "window_s": [sc.start_s, sc.end_s]}
    t0 = None
    if rec.truth_t or rec.est_t:
        t0 = min(x[0] for x in (rec.truth_t, rec.est_t) if x)
    if t0 is None:
        res.update({"pass": False, "why": ["no estimates or no truth in the log"], "sim": sim, "crash": crash})
        return res
    rel = lambda xs: [x - t0 for x in xs]  # noqa: E731
    t, err = errors_vs_truth(rel(rec.est_t), rec.est, rel(rec.truth_t), rec.truth)
    a, b = sc.start_s, sc.end_s
    # baseline: the minute before the fault, after the start-up transient
    # (the first 40 s); for a fault from take-off (temperature), 40-80 s
    base_a = max(40.0, a - 60.0)
    base_b = a if a - base_a >= 10.0 else base_a + 40.0
    baseline = window_stats(t, err, base_a, base_b)
    # (the start-up transient, alignment and first fixes, is nobody's fault)
    during = window_stats(t, err, max(a, 40.0), b)
    after = window_stats(t, err, b, b + sc.after_s) if sc.after_s > 0 else None
    ref_during = ref_after = None
    if ref is not None:
        ref_during = window_stats(ref[0], ref[1], max(a, 40.0), b)
        ref_after = window_stats(ref[0], ref[1], b, b + sc.after_s) if sc.after_s > 0 else None
    thr = {}
    for k, floor in FLOOR.items():
        if ref_after is not None:
            # normal = the same seconds of the same flight without the fault
            rms = (ref_after.get(k) or {}).get("rms")
            thr[k] = round(max(floor, BASELINE_K * rms) if rms is not None else floor, 3)
        else:
            rms = (baseline.get(k) or {}).get("rms")
            thr[k] = round(max(floor, BASELINE_K * rms) if rms is not None and sc.relative_thresholds else floor, 3)
    rec_s = recovery_time(t, err, b, sc.after_s, thr) if sc.after_s > 0 else 0.0
    # phase at the fault start, from the log's labels
    phase = None
    if rec.phase_t:
        pt = np.asarray(rel(rec.phase_t))
        i = int(np.searchsorted(pt, a, side="right")) - 1
        phase = rec.phase[max(i, 0)]
    d_rej, d_res = _counts_between(rec.rejected_snap, t0 + a, t0 + b + sc.after_s)
    ev = [(round(x - t0, 2), txt) for x, txt in rec.events if x is not None and a - 1.0 <= x - t0 <= b + sc.after_s]
    pipe_errors = dict(getattr(pipe, "errors", {}) or {})
    n_crash = (1 if crash else 0) + sum(pipe_errors.values()) + (0 if sim.get("returncode") == 0 else 1) + rec.publish_errors
    ts = src.stats
    res.update({
        "phase_at_start": phase,
        "phase_intended": sc.phase,
        "baseline_window_s": [base_a, base_b],
        "baseline": baseline,
        "during": during,
        "after": after,
        "no_fault_during": ref_during,
        "no_fault_after": ref_after,
        "recovery_thresholds": thr,
        "recovery_s": rec_s,
        "hpos_at_end_m": value_at(t, err["hpos_m"], b),
        # how the error grows through a long fault: first and last minute of the window
        "first_minute": window_stats(t, err, max(a, 40.0), max(a, 40.0) + 60.0) if b - a >= 180.0 else None,
        "last_minute": window_stats(t, err, b - 60.0, b) if b - a >= 180.0 else None,
        "samples_rejected": {"estimator": sum(d_rej.values()), "decoder": sum(pipe.decoder.rejected.values()),
                             "reader_bad_packets": ts.bad_packets},
        "rejected_by_estimator": d_rej,
        "resets": d_res,
        "rejected_by_decoder": dict(pipe.decoder.rejected),
        "ignored_by_decoder": dict(pipe.decoder.ignored),
        "tlog": {"bad_packets": ts.bad_packets, "bytes_skipped": ts.bytes_skipped, "resyncs": ts.resyncs,
                 "unknown_packets": ts.unknown_packets, "packets": ts.packets},
        "events": ev[:40],
        "n_events": len(ev),
        "crashes": n_crash,
        "crash": crash,
        "pipeline_errors": pipe_errors,
        "nonfinite_outputs": rec.nonfinite + rec.nonfinite_published,
        "nonfinite_claimed_valid": rec.nonfinite,
        "nonfinite_published": rec.nonfinite_published,
        "publish_errors": rec.publish_errors,
        "outputs_skipped_unknown": dict(rec._enc.skipped),
        "nonfinite_examples": rec.nonfinite_examples,
        "n_estimates": len(rec.est_t),
        "sim": {"returncode": sim.get("returncode"), "wall_s": round(sim.get("wall_s", 0.0), 2),
                "stderr": (sim.get("stderr") or "")[-500:] if sim.get("returncode") else ""},
    })
    why = []
    if n_crash:
        why.append(f"{n_crash} crash(es): sim rc {sim.get('returncode')}, replay {crash!r}, pipeline {pipe_errors}")
    if rec.nonfinite or rec.nonfinite_published:
        why.append(f"{rec.nonfinite} non-finite values claimed valid, {rec.nonfinite_published} published")
    if sc.after_s > 0 and (rec_s is None or rec_s > RECOVERY_TARGET_S):
        # which quantities were beyond their threshold last (what did not recover)
        late = (t >= b) & (t < b + sc.after_s)
        culprits = [k for k, v in thr.items()
                    if (~(np.abs(err[k][late]) <= v)).any()
                    and (rec_s is None or (~(np.abs(err[k][late & (t >= b + RECOVERY_TARGET_S)]) <= v)).any())]
        why.append(f"recovery {'not within ' + format(sc.after_s, 'g') + ' s' if rec_s is None else str(rec_s) + ' s'}"
                   f" > {RECOVERY_TARGET_S:g} s ({', '.join(culprits)} beyond {', '.join(str(thr[k]) for k in culprits)})")
    if sc.name.startswith("gps_outage"):
        h = res["hpos_at_end_m"]
        if h is None or h > OUTAGE_HPOS_TARGET_M:
            why.append(f"horizontal error at the outage's end {h} m > {OUTAGE_HPOS_TARGET_M:g} m")
    if sc.name == "gps_glitch":
        worst = max([(s or {}).get("hpos_m", {}) and s["hpos_m"]["max"] for s in (during, after) if s and s.get("hpos_m")] or [math.inf])
        if worst > GLITCH_HPOS_TARGET_M:
            why.append(f"horizontal error {worst} m > {GLITCH_HPOS_TARGET_M:g} m during/after the glitch")
    if sc.name == "mag_disturbance":
        worst = max([s["yaw_deg"]["max"] for s in (during, after) if s and s.get("yaw_deg")] or [math.inf])
        if worst > MAG_YAW_TARGET_DEG:
            why.append(f"yaw error {worst}° > {MAG_YAW_TARGET_DEG:g}° during/after the disturbance")
    if len(rec.est_t) == 0:
        why.append("no estimates")
    res["pass"] = not why
    res["why"] = why
    return res


def reference_errors(seed: int, estimator: str = "ekf", out: Optional[str] = None) -> str:
    """Fly the same mission and seed without any fault, replay it, and save
    its errors against truth (``.npz``: t, roll_deg, pitch_deg, yaw_deg,
    hpos_m); returns the file's path."""
    import numpy as np

    tmp = Path(tempfile.mkdtemp(prefix="mavekf-fault-reference-"))
    tlog = tmp / "no_fault.tlog"
    sim = run_sitl(tlog, (), DURATION_S, seed)
    if sim["returncode"] != 0:
        raise RuntimeError(f"simulator failed without faults: {sim['stderr'][-300:]}")
    rec, pipe, src, crash = replay(tlog, estimator)
    t0 = min(rec.truth_t[0], rec.est_t[0])
    t, err = errors_vs_truth([x - t0 for x in rec.est_t], rec.est, [x - t0 for x in rec.truth_t], rec.truth)
    path = Path(out) if out else tmp / "no_fault_errors.npz"
    np.savez(path, t=t, **err)
    tlog.unlink()
    return str(path)


def _load_reference(path):
    import numpy as np

    if not path:
        return None
    z = np.load(path)
    return z["t"], {k: z[k] for k in ("roll_deg", "pitch_deg", "yaw_deg", "hpos_m")}


def run_scenario(name: str, seed: int = 1, workdir: Optional[str] = None, keep: bool = False,
                 estimator: str = "ekf", reference: Optional[str] = None) -> dict:
    """Fly, replay and analyse one scenario (runs in a worker process);
    ``reference``: the no-fault errors file of :func:`reference_errors`."""
    sc = SCENARIOS[name]
    tmp = Path(workdir) if workdir else Path(tempfile.mkdtemp(prefix=f"mavekf-fault-{name}-"))
    tmp.mkdir(parents=True, exist_ok=True)
    tlog = tmp / f"{name}.tlog"
    sim = run_sitl(tlog, sc.faults, DURATION_S, seed)
    t0 = time.perf_counter()
    if sim["returncode"] != 0 or not tlog.exists():
        res = {"pass": False, "why": [f"simulator failed (rc {sim['returncode']}): {sim['stderr'][-300:]}"],
               "sim": {"returncode": sim["returncode"], "cmd": " ".join(sim["cmd"])}, "crashes": 1}
    else:
        rec, pipe, src, crash = replay(tlog, estimator)
        res = analyse(sc, rec, pipe, src, crash, sim, _load_reference(reference))
    res["replay_wall_s"] = round(time.perf_counter() - t0, 2)
    res["sim_cmd"] = " ".join(Path(c).name if i == 0 else c for i, c in enumerate(sim["cmd"]) if not str(c).endswith(".tlog"))
    if not keep and not workdir:
        shutil.rmtree(tmp, ignore_errors=True)
    return res


# ---------------------------------------------------------------------- CLI


def add_arguments(parser) -> None:
    from mavekf.wiring import ESTIMATOR_KINDS

    parser.add_argument("--json", action="store_true", help="print {\"scenarios\": {NAME: {\"pass\": bool, ...}}}")
    parser.add_argument("--markdown", action="store_true", help="print the results as a Markdown table")
    parser.add_argument("--seed", type=int, default=1, help="simulator seed (default 1)")
    parser.add_argument("--jobs", type=int, default=2, help="worker processes (default 2)")
    parser.add_argument("--only", action="append", metavar="NAME", choices=sorted(SCENARIOS),
                        help="run only this scenario (repeatable)")
    parser.add_argument("--estimator", choices=ESTIMATOR_KINDS, default="ekf", help="estimator under test")
    parser.add_argument("--keep", metavar="DIR", help="keep the generated tlogs in DIR")


def _fmt(x, nd=1):
    return "-" if x is None else f"{x:.{nd}f}"


def _table(results: dict) -> str:
    lines = [f"{'scenario':20s} {'pass':4s} {'phase':8s} | {'during: roll pitch yaw(max°) hpos(max m)':42s} | "
             f"{'after: yaw° hpos m':18s} | {'recov s':7s} | rejected (estimator, from the fault on; decoder and reader, whole flight)"]
    for name, r in results.items():
        d = r.get("during") or {}
        a = r.get("after") or {}

        def mx(s, k):
            v = s.get(k) if s else None
            return v["max"] if v else None

        rej = r.get("rejected_by_estimator") or {}
        rej_s = ", ".join(f"{k} {v}" for k, v in sorted(rej.items())) or "none"
        sr = r.get("samples_rejected") or {}
        if sr.get("decoder") or sr.get("reader_bad_packets"):
            rej_s += f"; decoder {sr.get('decoder', 0)}, reader {sr.get('reader_bad_packets', 0)} bad packets"
        lines.append(
            f"{name:20s} {'PASS' if r.get('pass') else 'FAIL':4s} {str(r.get('phase_at_start')):8s} | "
            f"{_fmt(mx(d, 'roll_deg')):>6s} {_fmt(mx(d, 'pitch_deg')):>5s} {_fmt(mx(d, 'yaw_deg')):>5s} {_fmt(mx(d, 'hpos_m')):>8s}{'':15s} | "
            f"{_fmt(mx(a, 'yaw_deg')):>6s} {_fmt(mx(a, 'hpos_m')):>8s}    | {_fmt(r.get('recovery_s')):>7s} | {rej_s}")
        for w in r.get("why", []):
            lines.append(f"{'':26s}-> {w}")
    return "\n".join(lines)


def markdown(summary: dict) -> str:
    """The results as a Markdown table (for docs/RESULTS.md)."""

    def mx(r, part, k):
        s = r.get(part) or {}
        v = s.get(k)
        return _fmt(v["max"]) if v else "-"

    lines = ["| scenario | phase | pass | during: roll / pitch / yaw max ° | during: hpos max m | after: roll / pitch / yaw max ° "
             "| after: hpos max m | hpos at end m | recovery s | rejected: estimator / decoder / reader | why not |",
             "|---|---|---|---|---|---|---|---|---|---|---|"]
    for name, r in summary["scenarios"].items():
        sr = r.get("samples_rejected") or {}
        lines.append(
            f"| {name} | {r.get('phase_at_start')} | {'**pass**' if r.get('pass') else 'FAIL'} "
            f"| {mx(r, 'during', 'roll_deg')} / {mx(r, 'during', 'pitch_deg')} / {mx(r, 'during', 'yaw_deg')} "
            f"| {mx(r, 'during', 'hpos_m')} "
            f"| {mx(r, 'after', 'roll_deg')} / {mx(r, 'after', 'pitch_deg')} / {mx(r, 'after', 'yaw_deg')} "
            f"| {mx(r, 'after', 'hpos_m')} | {_fmt(r.get('hpos_at_end_m'))} | {_fmt(r.get('recovery_s'), 2)} "
            f"| {sr.get('estimator', '-')} / {sr.get('decoder', '-')} / {sr.get('reader_bad_packets', '-')} "
            f"| {'; '.join(r.get('why') or []) or '-'} |")
    return "\n".join(lines)


def main(args) -> int:
    from concurrent.futures import ProcessPoolExecutor

    names = args.only or list(SCENARIOS)
    t0 = time.perf_counter()
    results: dict = {}
    keep = getattr(args, "keep", None)
    jobs = max(1, int(getattr(args, "jobs", 2) or 1))
    est = getattr(args, "estimator", "ekf")

    def workdir(n):
        return os.path.join(keep, n) if keep else None

    ref = None
    if jobs == 1 or len(names) == 1:
        try:
            ref = reference_errors(args.seed, est)
        except Exception as exc:
            print(f"mavekf bench faults: no no-fault reference ({exc}); thresholds from the minute before", file=sys.stderr)
        for n in names:
            results[n] = run_scenario(n, args.seed, workdir(n), bool(keep), est, ref)
    else:
        with ProcessPoolExecutor(max_workers=jobs) as pool:
            try:
                ref = pool.submit(reference_errors, args.seed, est).result()
            except Exception as exc:
                print(f"mavekf bench faults: no no-fault reference ({exc}); thresholds from the minute before", file=sys.stderr)
            futs = {n: pool.submit(run_scenario, n, args.seed, workdir(n), bool(keep), est, ref) for n in names}
            for n in names:
                try:
                    results[n] = futs[n].result()
                except Exception as exc:  # a crash of the whole scenario: report it as a failure
                    results[n] = {"pass": False, "why": [f"scenario crashed: {type(exc).__name__}: {exc}"], "crashes": 1}
    if ref:
        shutil.rmtree(Path(ref).parent, ignore_errors=True)
    summary = {"scenarios": results, "seed": args.seed, "duration_s": DURATION_S, "estimator": est,
               "passed": sum(1 for r in results.values() if r.get("pass")), "total": len(results),
               "wall_s": round(time.perf_counter() - t0, 1)}
    if args.json:
        print(json.dumps(summary, indent=1, default=str))
    elif getattr(args, "markdown", False):
        print(markdown(summary))
    else:
        print(_table(results))
        print(f"{summary['passed']}/{summary['total']} scenarios pass (seed {args.seed}, {DURATION_S:g} s missions, "
              f"{summary['wall_s']} s wall)")
    return 0 if summary["passed"] == summary["total"] else 1
