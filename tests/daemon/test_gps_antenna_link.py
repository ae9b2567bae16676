"""``mavekf run`` asks the autopilot where its GPS antenna is, over a real UDP
link: ``mavekf-sitl`` (a separate process) flies with its antenna 0.3 m
ahead, 0.8 m right and 0.2 m above the IMU and answers PARAM_REQUEST_READ of
GPS_POS1_X/Y/Z as an ArduPilot would; every fix the daemon decodes then
carries the lever arm the estimator fuses (mavekf/decode/gps_antenna.py)."""

from __future__ import annotations

import pytest

from mavekf.config import load_config
from mavekf.pipeline import Sink

from daemon_helpers import fly_against_sitl


class Events(Sink):
    def __init__(self):
        self.events = []

    def on_event(self, text, severity, log_time_s):
        self.events.append(text)


def test_run_reads_the_antennas_place_from_the_autopilot():
    sink = Events()
    daemon = fly_against_sitl(load_config(), sink, ("--gps-antenna", "0.3,0.8,-0.2"), duration_s=30.0, seed=2)
    antenna = daemon.decoder.autopilot_params.antenna
    assert antenna.source == "autopilot" and antenna.offset_m == pytest.approx((0.3, 0.8, -0.2))
    from mavekf.publish.params import PARAMETERS

    ours = {p.name: p.value(daemon) for p in PARAMETERS if p.name.startswith("MEKF_GPS_ANT_")}
    assert ours == pytest.approx({"MEKF_GPS_ANT_X": 0.3, "MEKF_GPS_ANT_Y": 0.8, "MEKF_GPS_ANT_Z": -0.2})  # what a GCS reads of ours
    said = [e for e in sink.events if "GPS antenna" in e]
    assert said and "+0.30, +0.80, -0.20 m from the IMU" in said[-1] and "GPS_POS1_X/Y/Z" in said[-1], sink.events
