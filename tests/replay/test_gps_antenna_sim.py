"""A GPS antenna off the IMU, end to end: ``mavekf-sitl --gps-antenna``
(a separate process) flies with its antenna 0.3 m forward, 0.8 m right and
0.2 m up of the IMU, its fixes are that point's, and GPS_POS1_X/Y/Z say so
as an ArduPilot would. The full-state filter reads them from the tlog and
fuses the lever arm (mavekf/estimation/ins/model.py, h_gps_antenna): its
roll stays what it is with the antenna at the IMU; told the antenna is at
the IMU (``[input] gps_antenna_m = [0, 0, 0]``) it reads the antenna's
motion in the turns as acceleration, and so as roll."""

from __future__ import annotations

import pytest

from mavekf.bench import reallog
from mavekf.config import MavekfConfig

from replay_helpers import make_sim_tlog


@pytest.fixture(scope="module")
def antenna_tlog(tmp_path_factory):
    return make_sim_tlog(tmp_path_factory.mktemp("antenna") / "antenna.tlog", 240.0, seed=4,
                         extra=("--gps-antenna", "0.3,0.8,-0.2"))


def _replay(log, config=None):
    from mavekf.replay import replay_file

    s = replay_file(log, config, estimator="ins", keep_recorder=True)
    return reallog.compare(s.pop("recorder"))["rows"]["ours"]["roll_deg"]["rms"], [e["text"] for e in s["events"]]


def test_the_lever_arm_is_read_and_fused(antenna_tlog):
    modelled, events = _replay(antenna_tlog)
    assert any("GPS antenna +0.30, +0.80, -0.20 m from the IMU" in e for e in events), events[:20]
    cfg = MavekfConfig()
    cfg.input.gps_antenna_m = (0.0, 0.0, 0.0)
    ignored, events = _replay(antenna_tlog, cfg)
    assert any("config's is used" in e for e in events)
    # seed 4, 240 s, the first 20 % left out: 0.090° modelled (0.091° with the antenna at the IMU), 0.27° ignored
    assert modelled < 0.12, modelled
    assert ignored > 0.2 and ignored > 2.0 * modelled, (modelled, ignored)
