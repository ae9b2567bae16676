"""Replay reads the autopilot's airspeed calibration from PARAM_VALUE in a tlog
(a ground station records them when it fetches the parameters). The simulator
flies with ARSPD_RATIO 2.4 (press_diff = EAS²/2.4, ArduPilot's convention); the
same flight with and without the PARAM_VALUE in front."""

from __future__ import annotations

import struct

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from mavekf.replay import replay_file

from replay_helpers import make_sim_tlog, tlog_records


@pytest.fixture(scope="module")
def tlogs(tmp_path_factory):
    d = tmp_path_factory.mktemp("as")
    made = make_sim_tlog(d / "made.tlog", duration=60.0, seed=2, extra=["--arspd-ratio", "2.4"])
    data = _without_parameters(made.read_bytes())  # the simulator's tlog opens with its parameter table
    bare = d / "bare.tlog"
    bare.write_bytes(data)
    (t0,) = struct.unpack(">Q", data[:8])
    mav = mavlink.MAVLink(None, srcSystem=1, srcComponent=1)
    pv = mavlink.MAVLink_param_value_message(b"ARSPD_RATIO", 2.4, mavlink.MAV_PARAM_TYPE_REAL32, 900, 17).pack(mav)
    with_param = d / "param.tlog"
    with_param.write_bytes(struct.pack(">Q", t0) + pv + data)
    return bare, with_param


def _without_parameters(data: bytes) -> bytes:
    """The tlog without its PARAM_VALUE records (a log recorded without fetching them)."""
    recs = tlog_records(data)
    kept = [data[a:b] for a, b, msgid in recs if msgid != 22]
    assert len(kept) < len(recs)  # there were parameters to take out
    return b"".join(kept)


def _airspeed_bias(s):
    return s["errors"]["truth"]["all"]["airspeed_mps"]["bias"]  # signed mean of ours − truth


def test_tlog_param_value_sets_the_ratio(tlogs):
    bare, with_param = tlogs
    s0, s1 = replay_file(bare), replay_file(with_param)
    # without the parameter, the default 1.9936 reads √(1.9936/2.4) = 0.91 of the truth
    assert -1.9 < _airspeed_bias(s0) < -1.0
    assert abs(_airspeed_bias(s1)) < 0.4
    assert any("ARSPD_RATIO=2.4 from the autopilot" in e["text"] for e in s1["events"])
