"""A pitot that blocks slowly, through the production path: ``mavekf-sitl``
(a separate process) flies with ``--fault pitot_blockage@160+30`` (the
indicated airspeed falls to 40 % low over 30 s on a cruise leg, then stays),
the tlog is replayed through the decoder, the pipeline and the cascade, and
the same seed is flown without the fault. The cascade must say so, stop
using the probe (health ``airspeed_measured`` false) and carry wind and
position on; the healthy probe of the same flight must never be dropped.
Figures measured at the commit that added this (seed 1): dropped at 183.0 s
(the ramp ends at 190 s); wind error after 200 s 1.8 m/s RMS (the truth
includes the light turbulence the held wind cannot follow), 6.3 m/s with the
monitor off; airspeed 1.2 vs 4.2 m/s RMS, roll 0.76 vs 1.10°; the no-fault
flight never drops (nor six 600 s flights, seeds 1-6, nor the ArduPlane SITL
flight and vtol.tlog of the public logs)."""

from __future__ import annotations

import subprocess

import numpy as np
import pytest

from mavekf.bench.faults.analysis import flight_errors
from mavekf.config import MavekfConfig
from mavekf.evaluation import EST_INDEX
from mavekf.replay import replay_file
from mavekf.sitl_process import sitl_command

pytestmark = pytest.mark.slow

START, RAMP, DURATION = 160.0, 30.0, 320.0


def _fly(path, *faults):
    cmd = sitl_command("--tlog", str(path), "--duration", f"{DURATION:g}", "--seed", "1", "-q")
    for f in faults:
        cmd += ["--fault", f]
    subprocess.run(cmd, check=True, capture_output=True, timeout=300)
    return path


@pytest.fixture(scope="module")
def flights(tmp_path_factory):
    d = tmp_path_factory.mktemp("pitot")
    blocked = _fly(d / "blocked.tlog", f"pitot_blockage@{START:g}+{RAMP:g}:0.4")
    clean = _fly(d / "clean.tlog")
    return blocked, clean


def _wind_error(s):
    """|w_est − w_true| per estimate (truth: the simulator's TRUE_WN/WE), with times."""
    rec = s["recorder"]
    E = rec.estimates()
    t = E[:, EST_INDEX["boot_time_s"]]
    Rn = rec.reference_series("truth", ("wind_north_mps",))
    Re = rec.reference_series("truth", ("wind_east_mps",))
    wn = np.interp(t, Rn[:, 1], Rn[:, 2])
    we = np.interp(t, Re[:, 1], Re[:, 2])
    return t, np.hypot(E[:, EST_INDEX["wind_n"]] - wn, E[:, EST_INDEX["wind_e"]] - we), E


def _drops(s):
    return [e for e in s["events"] if "airspeed sensor dropped" in e["text"]]


def test_blocked_pitot_is_detected_reported_and_dropped(flights):
    blocked, _ = flights
    s = replay_file(blocked, keep_recorder=True)
    drops = _drops(s)
    assert len(drops) == 1, [e["text"] for e in s["events"]]
    t_drop = drops[0]["t_s"] - s["events"][0]["t_s"]  # flight time (the first event is at start-up)
    assert START < t_drop < START + RAMP + 15.0, t_drop
    assert "disagrees with GPS and wind" in drops[0]["text"] and drops[0]["severity"] <= 4  # a warning
    assert not [e for e in s["events"] if "usable again" in e["text"]]  # it stays blocked
    t, werr, E = _wind_error(s)
    t_rel = t - t[0]
    after = t_rel > t_drop + 2.0
    assert after.sum() > 1000
    assert not E[after, EST_INDEX["airspeed_measured"]].any()
    # wind and position carried on
    assert float(np.sqrt(np.mean(werr[after] ** 2))) < 2.7
    assert s["errors"]["truth"]["all"]["hpos_m"]["rms"] < 6.0


def test_without_the_monitor_the_wind_soaks_up_the_blockage(flights):
    """The same blocked flight with the monitor off: the wind is metres per
    second off after the ramp (what the test above guards against)."""
    blocked, _ = flights
    cfg = MavekfConfig()
    cfg.estimator.air_data.pitot_health.enabled = False
    s = replay_file(blocked, config=cfg, keep_recorder=True)
    assert _drops(s) == []
    t, werr, _ = _wind_error(s)
    after = (t - t[0]) > START + RAMP + 10.0
    assert float(np.sqrt(np.mean(werr[after] ** 2))) > 4.2


def test_healthy_pitot_is_never_dropped(flights):
    _, clean = flights
    s = replay_file(clean, keep_recorder=True)
    assert _drops(s) == []
    assert s["sensors"]["airspeed_measured"] > 0.99


def test_ins_drops_the_blocked_pitot_and_carries_the_wind_on(flights):
    """The full-state filter with the same monitor: the blocked probe is
    dropped once, by the ramp's end plus 15 s, never re-admitted; its wind
    restarts from the monitor's reference, which then holds it loosely (a
    pseudo-measurement) while β = 0 carries it on; the airspeed samples
    still queued at the fusion horizon when it is dropped are not fused
    (they pulled the wind back 3 m/s towards the blockage); the heading does
    not drift; the healthy probe is kept. Seed 1 at the commit that added
    this: dropped at 186 s, wind 1.7 m/s RMS after (5.1 without the hold:
    the wind walks along the nose in the descent), yaw 0.8° (a hard reset
    of the wind at every fix instead: yaw 5-9° in a loiter)."""
    blocked, clean = flights
    cfg = MavekfConfig()
    cfg.estimator.kind = "ins"
    s = replay_file(blocked, config=cfg, keep_recorder=True)
    drops = _drops(s)
    assert len(drops) == 1, [e["text"] for e in s["events"]]
    t_drop = drops[0]["t_s"] - s["events"][0]["t_s"]
    assert START < t_drop < START + RAMP + 15.0, t_drop
    assert not [e for e in s["events"] if "usable again" in e["text"]]
    t, werr, E = _wind_error(s)
    after = (t - t[0]) > t_drop + 2.0
    assert after.sum() > 1000
    assert not E[after, EST_INDEX["airspeed_measured"]].any()
    wind_rms = float(np.sqrt(np.mean(werr[after] ** 2)))
    assert wind_rms < 2.5, wind_rms
    ty, yaw = flight_errors(s["recorder"])["yaw_deg"]
    sel = ty > t_drop + 2.0
    yaw_rms = float(np.sqrt(np.nanmean(yaw[sel] ** 2)))
    assert yaw_rms < 2.0, yaw_rms
    assert s["errors"]["truth"]["all"]["hpos_m"]["rms"] < 6.0
    c = replay_file(clean, config=cfg, keep_recorder=True)
    assert _drops(c) == []
    assert c["sensors"]["airspeed_measured"] > 0.99
