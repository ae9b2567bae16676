"""A tlog with its IMU streams thinned: what a ground station's lower SRx_RAW_SENS rate records.

    python tools/thin_imu_stream.py IN.tlog[.xz] OUT.tlog KEEP_ONE_IN
    mavekf bench reallog OUT.tlog --truth-wind 9@250 [--estimator cascade]

Every message is copied as pymavlink reads it, except RAW_IMU, SCALED_IMU2 and
SCALED_IMU3, of which only one in ``KEEP_ONE_IN`` is kept (2: the ArduPlane
flight's 50 Hz becomes 25 Hz). docs/RESULTS.md, "The default at lower IMU
rates", uses it to show which estimator to prefer below the autopilot's rate.
"""

from __future__ import annotations

import struct
import sys
from pathlib import Path

IMU_TYPES = ("RAW_IMU", "SCALED_IMU2", "SCALED_IMU3")


def thin(src: Path, dst: Path, keep_one_in: int) -> dict:
    """Copy ``src`` to ``dst`` keeping one IMU message in ``keep_one_in`` per type; returns the counts kept."""
    from pymavlink import mavutil

    from mavekf.link.log_files import plain_file

    with plain_file(src) as plain:  # mavutil reads plain tlogs only
        conn = mavutil.mavlink_connection(str(plain), dialect="ardupilotmega")
        seen: dict = {}
        kept: dict = {}
        with open(dst, "wb") as out:
            while (m := conn.recv_msg()) is not None:
                t = m.get_type()
                if t == "BAD_DATA":
                    continue
                if t in IMU_TYPES:
                    seen[t] = seen.get(t, 0) + 1
                    if (seen[t] - 1) % keep_one_in:
                        continue
                    kept[t] = kept.get(t, 0) + 1
                # a tlog record: the big-endian µs stamp, then the packet as received
                out.write(struct.pack(">Q", int(round(m._timestamp * 1e6))) + m.get_msgbuf())
        conn.close()
    return kept


def main(argv: list) -> int:
    if len(argv) != 3 or not argv[2].isdigit() or int(argv[2]) < 1:
        print(__doc__.strip().splitlines()[2].strip(), file=sys.stderr)
        return 2
    kept = thin(Path(argv[0]), Path(argv[1]), int(argv[2]))
    print(", ".join(f"{t} {n}" for t, n in sorted(kept.items())) or "no IMU messages")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
