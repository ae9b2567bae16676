"""Figures and pass/fail of one fault scenario on one seed, and over seeds.

The errors against the simulator's truth are :func:`mavekf.evaluation.error_series`
with ``only_valid=False`` (a lost attitude or heading counts against the
estimator), on the flight's time line: seconds from the first message of the
log, which is the simulator's mission clock (a reboot restarts the
autopilot's clock, not this one). ``Errors`` below is ``{quantity: (t, error)}``.

* error **before** the fault (baseline), **during** it (from
  ``START_TRANSIENT_S`` on) and **after** it (the ``after_s`` seconds
  following its end): max and RMS of roll, pitch, yaw (degrees) and
  horizontal position (m), and the same windows of the no-fault flight;
* **time to recover**: how long after the fault's end the error last exceeds
  its threshold within the after-window. Threshold per quantity: the larger
  of an absolute floor (2° roll/pitch, 3° yaw, 5 m position) and 3× the RMS
  error of the *same seconds of the same flight without the fault*; without
  that reference, 3× the RMS of the minute before the fault (the floor alone
  for the temperature swing). ``None`` when it never comes back in the window;
* **samples rejected**: what the decoder rejected (by reason), what the
  estimator gated (counted from the fault's start to the end of the
  after-window), what the tlog reader rejected (whole flight); the
  estimator's and decoder's events during and after the fault;
* **crashes and non-finite outputs**: an exception escaping the replay, one
  caught by the pipeline (it resets the filter and carries on: still a crash
  here), one while encoding the outputs, the simulator failing; non-finite
  values published or claimed valid (:mod:`.output_check`).
"""

from __future__ import annotations

from typing import Optional

import numpy as np

from mavekf.evaluation import error_series, first_log_time

from .scenarios import BASELINE_K, FLOOR, QUANTITIES, RECOVERY_TARGET_S, START_TRANSIENT_S, Scenario


def flight_errors(rec) -> dict:
    """``{quantity: (t, error)}`` of a recorded flight against its truth, t in
    seconds from the log's first message, sorted by t."""
    t0 = first_log_time(rec)
    out = {}
    if t0 is None:
        return out
    for q, s in error_series(rec, "truth", only_valid=False).items():
        t = s.log_time_s - t0
        order = np.argsort(t, kind="stable")
        out[q] = (t[order], s.error[order])
    return out


def window_stats(err: dict, a: float, b: float, quantities=QUANTITIES) -> dict:
    """``{quantity: {"max": …, "rms": …}}`` over ``a ≤ t < b`` (absolute errors;
    ``None`` where no finite error lies in the window), plus ``n`` (samples of
    the first quantity present)."""
    res: dict = {"n": 0}
    first = True
    for k in quantities:
        if k not in err:
            res[k] = None
            continue
        t, v = err[k]
        sel = (t >= a) & (t < b)
        if first:
            res["n"] = int(sel.sum())
            first = False
        x = np.abs(v[sel])
        x = x[np.isfinite(x)]
        res[k] = {"max": round(float(x.max()), 3), "rms": round(float(np.sqrt(np.mean(x * x))), 3)} if len(x) else None
    return res


def recovery_time(err: dict, end_s: float, after_s: float, thresholds: dict) -> Optional[float]:
    """Seconds after ``end_s`` from which every error stays within its
    threshold for the rest of the after-window; 0 if it never left. ``None``
    if an error is still beyond its threshold (or unknown) at the window's end."""
    worst = 0.0
    seen = False
    for k, thr in thresholds.items():
        if k not in err:
            continue
        t, v = err[k]
        sel = (t >= end_s) & (t < end_s + after_s)
        if not sel.any():
            continue
        seen = True
        ts = t[sel]
        bad = ~(np.abs(v[sel]) <= thr)  # nan counts as not recovered
        if not bad.any():
            continue
        last_bad = int(np.nonzero(bad)[0][-1])
        if last_bad == len(ts) - 1:
            return None
        worst = max(worst, float(ts[last_bad + 1] - end_s))
    return round(worst, 2) if seen else None


def value_at(err: dict, quantity: str, at_s: float, span_s: float = 1.0) -> Optional[float]:
    """Largest error of ``quantity`` in the last ``span_s`` before ``at_s`` (e.g. "at the end of the outage")."""
    if quantity not in err:
        return None
    t, v = err[quantity]
    x = np.abs(v[(t >= at_s - span_s) & (t < at_s)])
    x = x[np.isfinite(x)]
    return round(float(x.max()), 3) if len(x) else None


def worst_between(err: dict, quantity: str, a: float, b: float) -> Optional[float]:
    """Largest absolute error of ``quantity`` over ``a ≤ t < b``."""
    s = window_stats(err, a, b, (quantity,))[quantity]
    return None if s is None else s["max"]


def counts_between(snaps, a, b):
    """Increase of the estimator's rejection and reset counters from the last
    snapshot at or before ``a`` to the last one at or before ``b`` (snapshots:
    (t, rejected, resets) as :attr:`mavekf.evaluation.Recorder.health_snapshots`)."""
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


def _thresholds(sc: Scenario, baseline: dict, ref_after: Optional[dict]) -> dict:
    thr = {}
    for k, floor in FLOOR.items():
        if ref_after is not None:
            # normal = the same seconds of the same flight without the fault
            rms = (ref_after.get(k) or {}).get("rms")
            thr[k] = round(max(floor, BASELINE_K * rms) if rms is not None else floor, 3)
        else:
            rms = (baseline.get(k) or {}).get("rms")
            thr[k] = round(max(floor, BASELINE_K * rms) if rms is not None and sc.relative_thresholds else floor, 3)
    return thr


def target_figure(sc: Scenario, err: dict) -> Optional[float]:
    """The scenario's own figure (see :class:`.scenarios.Target`), or None without a target."""
    tg = sc.target
    if tg is None:
        return None
    if tg.where == "end":
        return value_at(err, tg.quantity, sc.end_s)
    if tg.where == "after_rms":
        st = window_stats(err, sc.end_s + sc.detect_within_s, sc.end_s + sc.after_s, (tg.quantity,))[tg.quantity]
        return None if st is None else st["rms"]
    return worst_between(err, tg.quantity, max(sc.start_s, START_TRANSIENT_S), sc.end_s + sc.after_s)


def _phase_at(rec, t0: float, at_s: float) -> Optional[str]:
    labels = [(lt - t0, ph) for _, _, ph, lt in rec.phases if lt == lt]
    before = [ph for t, ph in labels if t <= at_s]
    return before[-1] if before else (labels[0][1] if labels else None)


def analyse(sc: Scenario, flight, sim: dict, ref: Optional[dict] = None) -> dict:
    """Figures and pass/fail of one scenario on one flight (:class:`.runner.Flight`).
    ``ref``: the errors of the same seed flown without the fault, which set the
    recovery thresholds (what "normal" is at that moment) and are reported beside."""
    rec, check, pipe, src, crash = flight.recorder, flight.check, flight.pipeline, flight.source, flight.crash
    res: dict = {"description": sc.description, "faults": list(sc.faults), "window_s": [sc.start_s, sc.end_s]}
    t0 = first_log_time(rec)
    if t0 is None or rec.n_estimates == 0:
        res.update({"pass": False, "why": ["no estimates or no truth in the log"], "sim": sim, "crash": crash,
                    "crashes": 1 if crash else 0})
        return res
    err = flight_errors(rec)
    a, b = sc.start_s, sc.end_s
    # baseline: the minute before the fault, after the start-up transient;
    # for a fault from take-off (temperature), 40-80 s
    base_a = max(START_TRANSIENT_S, a - 60.0)
    base_b = a if a - base_a >= 10.0 else base_a + 40.0
    baseline = window_stats(err, base_a, base_b)
    during = window_stats(err, max(a, START_TRANSIENT_S), b)
    after = window_stats(err, b, b + sc.after_s) if sc.after_s > 0 else None
    ref_during = ref_after = None
    if ref is not None:
        ref_during = window_stats(ref, max(a, START_TRANSIENT_S), b)
        ref_after = window_stats(ref, b, b + sc.after_s) if sc.after_s > 0 else None
    thr = _thresholds(sc, baseline, ref_after)
    rec_s = recovery_time(err, b, sc.after_s, thr) if sc.after_s > 0 else 0.0
    d_rej, d_res = counts_between(rec.health_snapshots, t0 + a, t0 + b + sc.after_s)
    ev = [(round(x - t0, 2), txt) for x, _, txt in rec.events if x is not None and a - 1.0 <= x - t0 <= b + sc.after_s]
    pipe_errors = dict(getattr(pipe, "errors", {}) or {})
    n_crash = (1 if crash else 0) + sum(pipe_errors.values()) + (0 if sim.get("returncode") == 0 else 1) + check.publish_errors
    ts = src.stats
    figure = target_figure(sc, err)
    long_fault = b - a >= 180.0
    res.update({
        "phase_at_start": _phase_at(rec, t0, a),
        "phase_intended": sc.phase,
        "baseline_window_s": [base_a, base_b],
        "baseline": baseline,
        "during": during,
        "after": after,
        "no_fault_during": ref_during,
        "no_fault_after": ref_after,
        "recovery_thresholds": thr,
        "recovery_s": rec_s,
        "hpos_at_end_m": value_at(err, "hpos_m", b),
        "target": None if sc.target is None else sc.target.describe(),
        "target_figure": figure,
        # how the error grows through a long fault: first and last minute of the window
        "first_minute": window_stats(err, max(a, START_TRANSIENT_S), max(a, START_TRANSIENT_S) + 60.0) if long_fault else None,
        "last_minute": window_stats(err, b - 60.0, b) if long_fault else None,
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
        "nonfinite_outputs": check.nonfinite_claimed_valid + check.nonfinite_published,
        "nonfinite_claimed_valid": check.nonfinite_claimed_valid,
        "nonfinite_published": check.nonfinite_published,
        "publish_errors": check.publish_errors,
        "outputs_skipped_unknown": check.skipped,
        "nonfinite_examples": check.examples,
        "n_estimates": rec.n_estimates,
        "sim": {"returncode": sim.get("returncode"), "wall_s": round(sim.get("wall_s", 0.0), 2),
                "stderr": (sim.get("stderr") or "")[-500:] if sim.get("returncode") else ""},
    })
    why = []
    if n_crash:
        why.append(f"{n_crash} crash(es): sim rc {sim.get('returncode')}, replay {crash!r}, pipeline {pipe_errors}")
    if res["nonfinite_outputs"]:
        why.append(f"{check.nonfinite_claimed_valid} non-finite values claimed valid, {check.nonfinite_published} published")
    if sc.after_s > 0 and (rec_s is None or rec_s > RECOVERY_TARGET_S):
        why.append(_recovery_why(sc, err, thr, rec_s))
    if sc.target is not None and (figure is None or figure > sc.target.bound):
        why.append(f"{sc.target.describe()}: {figure}{sc.target.unit}")
    why += _detection(sc, rec, t0, ev, res)
    res["pass"] = not why
    res["why"] = why
    return res


def _detection(sc: Scenario, rec, t0: float, ev: list, res: dict) -> list:
    """The scenario's detection rules (``expect_event``, ``dropped_flag``);
    fills ``res`` with what was seen and returns the failures."""
    why = []
    b = sc.end_s
    if sc.expect_event:
        hits = [x for x, txt in ev if sc.expect_event in txt and sc.start_s <= x <= b + sc.detect_within_s]
        res["detected_at_s"] = hits[0] if hits else None
        if not hits:
            why.append(f"no '{sc.expect_event}' event between {sc.start_s:g} and {b + sc.detect_within_s:g} s")
    if sc.dropped_flag:
        t, flag = rec.estimate_columns("log_time_s", sc.dropped_flag)
        t = t - t0
        sel = (t >= b + sc.detect_within_s) & (t < b + sc.after_s)
        share = round(float(np.mean(flag[sel] > 0.5)), 3) if sel.any() else None
        res[f"{sc.dropped_flag}_share_after"] = share
        if share is None or share > 0.0:
            why.append(f"health {sc.dropped_flag} true in {share} of the after-window (from {sc.detect_within_s:g} s)")
    return why


def _recovery_why(sc: Scenario, err: dict, thr: dict, rec_s: Optional[float]) -> str:
    """Which quantities were beyond their threshold last (what did not recover)."""
    b = sc.end_s
    culprits = []
    for k, v in thr.items():
        if k not in err:
            continue
        t, e = err[k]
        late = (t >= b + (0.0 if rec_s is None else RECOVERY_TARGET_S)) & (t < b + sc.after_s)
        if (~(np.abs(e[late]) <= v)).any():
            culprits.append(k)
    when = f"not within {sc.after_s:g} s" if rec_s is None else f"{rec_s} s"
    return (f"recovery {when} > {RECOVERY_TARGET_S:g} s "
            f"({', '.join(culprits)} beyond {', '.join(str(thr[k]) for k in culprits)})")


def combine(per_seed: dict) -> dict:
    """One scenario over several seeds: ``{"pass": all seeds pass, "seeds": {seed: result}}``."""
    seeds = {int(s): r for s, r in sorted(per_seed.items())}
    figures = [r.get("target_figure") for r in seeds.values()]
    return {"pass": bool(seeds) and all(r.get("pass") for r in seeds.values()),
            "passed_seeds": sum(1 for r in seeds.values() if r.get("pass")),
            "worst_target_figure": None if not figures or any(f is None for f in figures) else max(figures),
            "seeds": seeds}


def errors_to_arrays(err: dict) -> dict:
    """``Errors`` as flat arrays (``{q}_t``, ``{q}``) for ``numpy.savez``."""
    out = {}
    for q, (t, e) in err.items():
        out[f"{q}_t"] = t
        out[q] = e
    return out


def errors_from_arrays(z) -> dict:
    return {k: (z[f"{k}_t"], z[k]) for k in z.files if not k.endswith("_t")}


__all__ = ["analyse", "combine", "counts_between", "flight_errors", "recovery_time", "target_figure", "value_at",
           "window_stats", "worst_between", "errors_to_arrays", "errors_from_arrays"]
