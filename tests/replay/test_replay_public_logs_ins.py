"""Every public log in ../shared/data through ``--estimator ins``: no
internal error, estimates out; the 1-4 Hz ground-station tlogs are handed to
the cascade (and the INS says so). And issue 9's yardstick, the INS on the
shared ArduPlane SITL flight against ArduPilot's EKF3."""

from __future__ import annotations

import pytest

from mavekf.bench.reallog import compare, parse_wind
from mavekf.replay import replay_file

ARDUPLANE = "ArduPlane-SITL__master-90700977__banks-wind9.tlog.xz"
LOGS = sorted([
    "ArduPilot__UAVLogViewer__vtol.tlog", "brunoolivieri__mavlink-logs__20211202-132614.tlog",
    "brunoolivieri__mavlink-logs__20211208-151717.tlog", "code-lever__mavlink-log__2013-10-13_16-58-51.tlog",
    "jschall__magfit_scaling__test.tlog", "MarcusUWA__EAICS__flight.tlog", "dronekit__dronekit-la-testdata__log171.bin",
    ARDUPLANE, "PX4__pyulog__sample_px4_events.ulg",
])
# multirotors below the INS's 3 Hz (ins.min_imu_rate_hz) over their first samples;
# the wings' limit is 1.8 Hz (the VTOL tlog, jschall's and MarcusUWA's are integrated)
LOW_RATE = {"brunoolivieri__mavlink-logs__20211202-132614.tlog",
            "brunoolivieri__mavlink-logs__20211208-151717.tlog", "code-lever__mavlink-log__2013-10-13_16-58-51.tlog"}


@pytest.mark.slow
@pytest.mark.parametrize("name", LOGS)
def test_public_log_replays_with_the_ins(shared_data, public_replay, name):
    path = shared_data / name
    if not path.exists():
        pytest.skip(f"{name} not in {shared_data}")
    try:
        # the ArduPlane flight's replay is kept for the accuracy test below
        s = public_replay(name, "ins")[0] if name == ARDUPLANE else replay_file(path, estimator="ins")
    except ImportError as exc:  # the ULog reader is the [replay] extra
        pytest.skip(str(exc))
    assert not s["pipeline_errors"], s["notes"]
    assert s["estimates"] > 50, s["notes"]
    texts = [e["text"] for e in s["events"]]
    handed = any("too slow to integrate" in t for t in texts)
    assert handed == (name in LOW_RATE), texts[:20]


@pytest.mark.slow
def test_arduplane_ins_at_least_as_good_as_ekf3(public_replay):
    """``mavekf bench reallog --estimator ins LOG --truth-wind 9@250``: 0.197 / 0.192 /
    0.556°, 0.29 m, 0.15 m/s with each magnetometer reading fused at its time stamp;
    at its own instant, 55 ms before the RAW_IMU that carries it (ArduPilot's 10 Hz
    compass mean, mavekf/decode/mag_age.py) 0.196 / 0.184 / 0.410°, 0.29 m, 0.13 m/s;
    with each IMU sample stamped before ArduPilot's 20 Hz INS low-pass (11.3 ms,
    mavekf/decode/imu_delay.py) and the estimate carried forward again to the message's
    time 0.090 / 0.108 / 0.358°, 0.17 m, 0.13 m/s; with the magnetometer's heading
    carried over the up to one IMU interval between its validity and the filter step
    that fuses it 0.089 / 0.108 / 0.319°, 0.17 m, 0.13 m/s; with GPS and baro carried
    likewise and this SITL's fixes taken as 85 ms old (mavekf/decode/gps_delay.py)
    0.090 / 0.109 / 0.320°, 0.18 m, 0.13 m/s; against EKF3's 0.199 /
    0.335 / 0.803°, 0.95 m, 0.57 m/s. Bounds ~15 % above ours, and at most EKF3's."""
    res = compare(public_replay(ARDUPLANE, "ins")[1], parse_wind("9@250"))
    ours, ekf3 = res["rows"]["ours"], res["rows"]["autopilot"]
    for q, bound in (("roll_deg", 0.105), ("pitch_deg", 0.125), ("yaw_deg", 0.37), ("hpos_m", 0.20),
                     ("wind_vec_mps", 0.15)):
        assert ours[q]["rms"] < bound, q
        assert ours[q]["rms"] <= ekf3[q]["rms"], q


@pytest.mark.slow
def test_arduplane_ins_starts_level_on_the_rocking_plane(public_replay):
    """ArduPilot SITL's plane rocks fore and aft on its wheels for a second after
    start-up (±0.37 g on x, no rotation, truth level): its first ten samples read as
    12.9° of pitch, and the INS aligned there took 9 s to recover (0.82° pitch RMS
    over the whole flight against 0.11° after its first 20 %). The aligner waits
    for two steady windows at one level (supervision.Aligner): within 0.3° from
    the first estimate (0.25° measured)."""
    import numpy as np

    from mavekf.evaluation import error_series

    es = error_series(public_replay(ARDUPLANE, "ins")[1], "truth", pairing="nearest", clock="log", only_valid=False)
    p = es["pitch_deg"]
    first = np.isfinite(p.error) & (p.log_time_s - p.log_time_s[0] < 15.0)
    assert first.sum() > 500
    assert np.max(np.abs(p.error[first])) < 0.3


@pytest.mark.slow
@pytest.mark.parametrize("kind", ["ins", "cascade"])
def test_arduplane_heading_on_the_ground_from_its_still_compass(public_replay, kind):
    """ArduPilot SITL's compass has no noise: on the ground, for the 23 s before the
    take-off, RAW_IMU repeats one field, which the decoder took as no new reading,
    and neither estimator had a heading (no ATTITUDE published) until the GPS course
    after the take-off. A steady field on a vehicle at rest is a reading
    (mavlink_to_si.STEADY_MAG_REPEAT_S): a heading from the first seconds, true once
    the first fix places the field model (declination 12.7° here), and within 0.3° of
    the truth on the ground after it (0.04-0.06° RMS measured)."""
    import numpy as np

    from mavekf.evaluation import error_series

    s, rec = public_replay(ARDUPLANE, kind)
    texts = [(e["t_s"], e["text"]) for e in s["events"]]
    t_mag = next(t for t, x in texts if x.startswith("heading aligned from magnetometer"))
    t_wmm = next(t for t, x in texts if x.startswith("magnetic field from wmm"))
    assert t_mag < 4.0 and t_wmm < 10.0
    es = error_series(rec, "truth", pairing="nearest", clock="log", only_valid=False)
    y = es["yaw_deg"]
    t = y.log_time_s - y.log_time_s[0]
    ground = np.isfinite(y.error) & (t > t_wmm + 0.5) & (t < 24.0)
    assert ground.sum() > 500
    assert np.max(np.abs(y.error[ground])) < 0.3
