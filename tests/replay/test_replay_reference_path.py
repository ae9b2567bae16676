"""Replay's fast paths (the tlog reader that frames records itself, the
pipeline's output schedule, the Estimate built positionally, the recorder's
row slices) give exactly what the plain path gives: pymavlink's own
``mavutil`` reader, the decoder, the estimator's update calls and its
``estimate`` read after every IMU sample (and carried forward by the IMU's
low-pass delay, :mod:`mavekf.estimation.estimate_lead`)."""

from __future__ import annotations

import math

import numpy as np

from mavekf.evaluation import EST_INDEX


def reference_estimates(path) -> dict:
    """(boot, IMU time) -> Estimate, read after every IMU sample of the plain path."""
    from pymavlink import mavutil

    from mavekf.config import MavekfConfig
    from mavekf.decode.mavlink_to_si import MavlinkDecoder
    from mavekf.estimation.estimate_lead import lead_estimate
    from mavekf.link.tlog_source import first_record_utc
    from mavekf.samples import GpsFix, ImuSample, PressureSample
    from mavekf.wiring import field_model_at, make_estimator

    cfg = field_model_at(MavekfConfig(), first_record_utc(path))  # as replay configures it for this log
    dec = MavlinkDecoder(cfg.input, own_compid=cfg.output.compid)
    ekf = make_estimator("cascade", cfg)
    conn = mavutil.mavlink_connection(str(path), dialect="ardupilotmega")
    out = {}
    while True:
        m = conn.recv_match()
        if m is None:
            break
        for s in dec.feed(m):
            k = type(s)
            if k is ImuSample:
                ekf.update_imu(s)
                est = ekf.estimate
                if est is not None:  # carried to the message's time past the autopilot's IMU low-pass, as the pipeline does
                    out[(s.boot, s.time_s + dec.imu_delay_s)] = lead_estimate(est, dec.imu_delay_s)
            elif k is PressureSample:
                ekf.update_pressure(s)
            elif k is GpsFix:
                ekf.update_gps(s)
        if dec.events:
            assert all(kind not in ("reboot", "jump") for kind, _ in dec.pop_events())
    conn.close()
    return out


def test_replay_equals_the_plain_path(sim_tlog):
    from mavekf.replay import replay_file

    s = replay_file(sim_tlog, estimator="cascade", keep_recorder=True)
    E = s["recorder"].estimates()
    ref = reference_estimates(sim_tlog)
    assert E.shape[0] > 2000 and s["pipeline_errors"] == {}
    fields = {"roll": "roll_rad", "pitch": "pitch_rad", "yaw": "yaw_rad", "yaw_sd": "yaw_sd",
              "north_m": "north_m", "alt_m": "alt_m", "lat_deg": "lat_deg", "wind_e": "wind_east_mps",
              "wind_n_sd": "wind_north_sd", "airspeed": "airspeed_mps", "climb_rate": "climb_rate_mps"}
    flags = {"heading_ok": "heading_ok", "navigation_ok": "navigation_ok", "mag_used": "mag_used",
             "att_ratio": "attitude_test_ratio"}
    n_nav = 0
    for row in E:
        est = ref[(int(row[EST_INDEX["boot"]]), row[EST_INDEX["boot_time_s"]])]
        for col, name in fields.items():
            a, b = row[EST_INDEX[col]], getattr(est, name)
            assert a == b or (math.isnan(a) and math.isnan(b)), (col, row[EST_INDEX["boot_time_s"]], a, b)
        for col, name in flags.items():
            assert row[EST_INDEX[col]] == float(getattr(est.health, name)), col
        n_nav += bool(est.health.navigation_ok)
    assert n_nav > 0.5 * E.shape[0]  # the comparison covers navigation, not only attitude
    # every due output was recorded: 50 Hz attitude of the 100 Hz IMU, and the
    # 5 Hz wind / position outputs where they fall between two attitude ones
    span = np.ptp(E[:, EST_INDEX["boot_time_s"]])
    assert E.shape[0] == s["estimates"] and 50.0 <= E.shape[0] / span <= 56.0
