"""``mavekf run`` asks the autopilot for its airspeed calibration over a real UDP
link: ``mavekf-sitl`` (a separate process, ArduPilot's convention: press_diff =
EAS²/ARSPD_RATIO) flies with a non-default ARSPD_RATIO, answers
PARAM_REQUEST_READ, and the estimated airspeed follows the simulator's truth.
Read with the default ratio instead, the airspeed would be √(1.9936/2.4) = 0.91
of the truth (1.4 m/s low at 16 m/s)."""

from __future__ import annotations

import pytest

from mavekf.config import load_config
from mavekf.pipeline import Sink

from daemon_helpers import fly_against_sitl

RATIO = 2.4


class AirspeedLog(Sink):
    def __init__(self):
        self.est, self.truth, self.events = [], [], []

    def on_estimate(self, est, due, log_time_s, boot_time_s):
        if est.health.airspeed_measured:
            self.est.append((est.time_s, est.airspeed_mps))

    def on_reference(self, ref, log_time_s):
        if ref.source == "truth" and ref.airspeed_mps is not None:
            self.truth.append((ref.time_s, ref.airspeed_mps))

    def on_event(self, text, severity, log_time_s):
        self.events.append(text)


def _fly(cfg, duration=40.0):
    sink = AirspeedLog()
    daemon = fly_against_sitl(cfg, sink, ("--arspd-ratio", str(RATIO)), duration_s=duration)
    return daemon, sink


def _mean_error(sink, after_s=15.0):
    truth = dict((round(t, 1), v) for t, v in sink.truth)
    errs = [va - truth[round(t, 1)] for t, va in sink.est if t > after_s and round(t, 1) in truth]
    assert len(errs) > 50
    return sum(errs) / len(errs)


def test_run_reads_arspd_ratio_from_the_autopilot():
    daemon, sink = _fly(load_config())
    cal = daemon.decoder.airspeed_cal
    assert cal.ratio(0) == pytest.approx(RATIO, rel=1e-6) and cal.source(0) == "autopilot"  # a float32 on the wire
    assert sum("ARSPD_RATIO=2.4 from the autopilot" in e for e in sink.events) == 1
    assert abs(_mean_error(sink)) < 0.4


@pytest.mark.slow
def test_run_config_ratio_wins_over_the_autopilots_and_says_so():
    cfg = load_config()
    cfg.input.airspeed_ratio = 1.9936
    daemon, sink = _fly(cfg)
    assert daemon.decoder.airspeed_cal.source(0) == "config"
    assert sum("disagrees with input.airspeed_ratio" in e for e in sink.events) == 1
    # the config is believed: the airspeed reads √(1.9936/2.4) of the truth, 9 % low
    assert -1.8 < _mean_error(sink) < -1.0
