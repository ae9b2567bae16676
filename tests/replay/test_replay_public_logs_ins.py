"""Every public log in ../shared/data through ``--estimator ins``: no
internal error, estimates out; the 1-4 Hz ground-station tlogs are handed to
the cascade (and the INS says so)."""

from __future__ import annotations

import pytest

from mavekf.replay import replay_file

LOGS = sorted([
    "ArduPilot__UAVLogViewer__vtol.tlog", "brunoolivieri__mavlink-logs__20211202-132614.tlog",
    "brunoolivieri__mavlink-logs__20211208-151717.tlog", "code-lever__mavlink-log__2013-10-13_16-58-51.tlog",
    "jschall__magfit_scaling__test.tlog", "MarcusUWA__EAICS__flight.tlog", "dronekit__dronekit-la-testdata__log171.bin",
    "ArduPlane-SITL__master-90700977__banks-wind9.tlog.xz", "PX4__pyulog__sample_px4_events.ulg",
])
LOW_RATE = {"ArduPilot__UAVLogViewer__vtol.tlog", "brunoolivieri__mavlink-logs__20211202-132614.tlog",
            "brunoolivieri__mavlink-logs__20211208-151717.tlog", "code-lever__mavlink-log__2013-10-13_16-58-51.tlog",
            "jschall__magfit_scaling__test.tlog", "MarcusUWA__EAICS__flight.tlog"}


@pytest.mark.slow
@pytest.mark.parametrize("name", LOGS)
def test_public_log_replays_with_the_ins(shared_data, name):
    path = shared_data / name
    if not path.exists():
        pytest.skip(f"{name} not in {shared_data}")
    try:
        s = replay_file(path, estimator="ins")
    except ImportError as exc:  # the ULog reader is the [replay] extra
        pytest.skip(str(exc))
    assert not s["pipeline_errors"], s["notes"]
    assert s["estimates"] > 50, s["notes"]
    texts = [e["text"] for e in s["events"]]
    handed = any("too slow to integrate" in t for t in texts)
    assert handed == (name in LOW_RATE), texts[:20]
