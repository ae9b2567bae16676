"""The fault benchmark's results as text (terminal) and Markdown (docs/RESULTS.md).

Both show every seed: a scenario passes only when it passes on each of them.
"""

from __future__ import annotations

from .scenarios import SCENARIOS


def _fmt(x, nd=1):
    return "-" if x is None else f"{x:.{nd}f}"


def _mx(r: dict, part: str, k: str):
    v = (r.get(part) or {}).get(k)
    return v["max"] if v else None


def _rejected(r: dict) -> str:
    rej = r.get("rejected_by_estimator") or {}
    text = ", ".join(f"{k} {v}" for k, v in sorted(rej.items())) or "none"
    sr = r.get("samples_rejected") or {}
    if sr.get("decoder") or sr.get("reader_bad_packets"):
        text += f"; decoder {sr.get('decoder', 0)}, reader {sr.get('reader_bad_packets', 0)} bad packets"
    return text


def _figure(name: str, r: dict) -> str:
    sc = SCENARIOS.get(name)
    if sc is None or sc.target is None:
        return ""
    return f"{_fmt(r.get('target_figure'))}{sc.target.unit}"


def table(summary: dict) -> str:
    """Terminal table: per scenario its verdict over the seeds, then one line per seed."""
    lines = [f"{'scenario / seed':22s} {'pass':4s} {'phase':8s} | {'target':9s} | "
             f"{'during: roll pitch yaw(max°) hpos(max m)':42s} | {'after: yaw° hpos m':18s} | {'recov s':7s} | "
             "rejected (estimator, from the fault on; decoder and reader, whole flight)"]
    n_seeds = len(summary.get("seeds", []))
    for name, c in summary["scenarios"].items():
        sc = SCENARIOS.get(name)
        target = sc.target.describe() if sc is not None and sc.target is not None else ""
        lines.append(f"{name:22s} {'PASS' if c.get('pass') else 'FAIL':4s} {c.get('passed_seeds', 0)}/{n_seeds} seeds"
                     + (f"  ({target})" if target else ""))
        for seed, r in c["seeds"].items():
            d, a = r.get("during") or {}, r.get("after") or {}
            lines.append(
                f"{'  seed ' + str(seed):22s} {'pass' if r.get('pass') else 'FAIL':4s} {str(r.get('phase_at_start')):8s} | "
                f"{_figure(name, r):>9s} | "
                f"{_fmt((d.get('roll_deg') or {}).get('max')):>6s} "
                f"{_fmt((d.get('pitch_deg') or {}).get('max')):>5s} {_fmt((d.get('yaw_deg') or {}).get('max')):>5s} "
                f"{_fmt((d.get('hpos_m') or {}).get('max')):>8s}{'':15s} | "
                f"{_fmt((a.get('yaw_deg') or {}).get('max')):>6s} {_fmt((a.get('hpos_m') or {}).get('max')):>8s}    | "
                f"{_fmt(r.get('recovery_s')):>7s} | {_rejected(r)}")
            for w in r.get("why", []):
                lines.append(f"{'':26s}-> {w}")
    return "\n".join(lines)


def markdown(summary: dict) -> str:
    """Two Markdown tables: the verdict per scenario and seed, then every figure per scenario and seed."""
    seeds = summary.get("seeds", [])
    head = "| scenario | target | " + " | ".join(f"seed {s}" for s in seeds) + " | pass |"
    lines = [head, "|---|---|" + "---|" * len(seeds) + "---|"]
    for name, c in summary["scenarios"].items():
        sc = SCENARIOS.get(name)
        target = sc.target.describe() if sc is not None and sc.target is not None else "recovery ≤ 10 s"
        cells = []
        for s in seeds:
            r = c["seeds"].get(s) or c["seeds"].get(str(s)) or {}
            fig = _figure(name, r)
            cells.append(f"{'pass' if r.get('pass') else '**FAIL**'}: {fig + ', ' if fig else ''}"
                         f"recovery {_fmt(r.get('recovery_s'), 2)} s")
        lines.append(f"| {name} | {target} | " + " | ".join(cells) + f" | {'**pass**' if c.get('pass') else 'FAIL'} "
                     f"({c.get('passed_seeds', 0)}/{len(seeds)}) |")
    lines += ["", "| scenario | seed | phase | pass | during: roll / pitch / yaw max ° | during: hpos max m "
              "| after: roll / pitch / yaw max ° | after: hpos max m | hpos at end m | recovery s "
              "| rejected: estimator / decoder / reader | why not |",
              "|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for name, c in summary["scenarios"].items():
        for s, r in c["seeds"].items():
            sr = r.get("samples_rejected") or {}
            lines.append(
                f"| {name} | {s} | {r.get('phase_at_start')} | {'**pass**' if r.get('pass') else 'FAIL'} "
                f"| {_fmt(_mx(r, 'during', 'roll_deg'))} / {_fmt(_mx(r, 'during', 'pitch_deg'))} / "
                f"{_fmt(_mx(r, 'during', 'yaw_deg'))} | {_fmt(_mx(r, 'during', 'hpos_m'))} "
                f"| {_fmt(_mx(r, 'after', 'roll_deg'))} / {_fmt(_mx(r, 'after', 'pitch_deg'))} / "
                f"{_fmt(_mx(r, 'after', 'yaw_deg'))} | {_fmt(_mx(r, 'after', 'hpos_m'))} "
                f"| {_fmt(r.get('hpos_at_end_m'))} | {_fmt(r.get('recovery_s'), 2)} "
                f"| {sr.get('estimator', '-')} / {sr.get('decoder', '-')} / {sr.get('reader_bad_packets', '-')} "
                f"| {'; '.join(r.get('why') or []) or '-'} |")
    return "\n".join(lines)
