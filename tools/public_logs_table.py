"""The table of docs/RESULTS.md "Replaying the public logs", from `mavekf replay ... --json`.

    mavekf replay $DATA/*.tlog $DATA/*.bin --jobs 2 --json > logs.json
    python tools/public_logs_table.py logs.json          # or: ... --json | python tools/public_logs_table.py

One row per log: the IMU rate, the estimates made, the reference the errors are against (the
simulator's truth where the log has it, else the autopilot's own estimate), and the RMS errors over the
whole flight.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path


def _rms(errors: dict, name: str) -> str:
    x = errors.get(name)
    return "-" if x is None else f"{x['rms']:.1f}"


def table(reports: list) -> str:
    rows = ["| log | estimator | IMU | estimates | reference | roll / pitch / yaw RMS (deg) | hpos / alt RMS (m) |",
            "|---|---|---|---|---|---|---|"]
    for r in reports:
        ref = "truth" if "truth" in r.get("errors", {}) else "autopilot"
        e = r.get("errors", {}).get(ref, {}).get("all", {})
        att = " / ".join(_rms(e, k) for k in ("roll_deg", "pitch_deg", "yaw_deg"))
        pos = " / ".join(_rms(e, k) for k in ("hpos_m", "alt_m"))
        rows.append(f"| `{Path(r['file']).name}` | {r.get('estimator', '-')} | {r.get('imu_rate_hz', 0):.2f} Hz "
                    f"| {r.get('estimates', 0)} | {ref} | {att} | {pos} |")
    return "\n".join(rows)


def main(argv: list) -> int:
    text = Path(argv[1]).read_text() if len(argv) > 1 else sys.stdin.read()
    data = json.loads(text)
    print(table(data if isinstance(data, list) else [data]))
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv))
