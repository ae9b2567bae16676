"""``mavekf run`` asks the autopilot for its AHRS trim over a real UDP link:
``mavekf-sitl`` (a separate process) flies with its IMU board tilted 3° right
and 2° nose-down on the airframe, so its RAW_IMU is in the board's axes,
answers PARAM_REQUEST_READ with AHRS_TRIM_X/Y as an ArduPilot would, and
reports the airframe's attitude as truth. Turned into the vehicle's axes
(mavekf/decode/ahrs_trim.py) the published roll and pitch follow the truth;
in the board's axes they would be off by the trim."""

from __future__ import annotations

import math

from mavekf.config import load_config
from mavekf.pipeline import Sink

from daemon_helpers import fly_against_sitl

TRIM_DEG = (3.0, -2.0)


class AttitudeLog(Sink):
    def __init__(self):
        self.est, self.truth, self.events = {}, {}, []

    def on_estimate(self, est, due, log_time_s, boot_time_s):
        if est.health.attitude_ok:
            self.est[round(est.time_s, 2)] = (est.roll_rad, est.pitch_rad)

    def on_reference(self, ref, log_time_s):
        if ref.source == "truth" and ref.roll_rad is not None:
            self.truth[round(ref.time_s, 2)] = (ref.roll_rad, ref.pitch_rad)

    def on_event(self, text, severity, log_time_s):
        self.events.append(text)


def test_run_reads_the_ahrs_trim_and_reports_the_airframes_attitude():
    sink = AttitudeLog()
    daemon = fly_against_sitl(load_config(), sink, ("--board-trim", ",".join(f"{a:g}" for a in TRIM_DEG)),
                              duration_s=60.0, seed=2)
    trim = daemon.decoder.autopilot_params.trim
    assert trim.active and [round(math.degrees(a), 3) for a in trim.angles_rad[:2]] == list(TRIM_DEG)
    assert sum("AHRS trim" in e for e in sink.events) == 2  # AHRS_TRIM_X, then _Y
    pairs = [(e, sink.truth[t]) for t, e in sink.est.items() if t > 20.0 and t in sink.truth]
    assert len(pairs) > 200
    for axis in (0, 1):
        mean = math.degrees(sum(e[axis] - tr[axis] for e, tr in pairs) / len(pairs))
        assert abs(mean) < 0.4, (axis, mean)  # the trim itself is 2-3°
