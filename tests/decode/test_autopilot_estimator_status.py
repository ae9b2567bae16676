"""The autopilot's own estimator status (EKF_STATUS_REPORT, ESTIMATOR_STATUS): where a
comparison with its estimate may start, on real MAVLink bytes."""

from __future__ import annotations

import numpy as np
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from mavekf.decode.mavlink_to_si import MavlinkDecoder
from mavekf.evaluation import ErrorSeries, from_times

from decode_helpers import Wire, heartbeat, run


def _attitude(t_ms, pitch=0.0):
    return mavlink.MAVLink_attitude_message(t_ms, 0.0, pitch, 0.0, 0.0, 0.0, 0.0)


def _ekf(flags):
    return mavlink.MAVLink_ekf_status_report_message(flags, 0.1, 0.1, 0.1, 0.1, 0.0, 0.0)


def _px4(t_ms, flags):
    return mavlink.MAVLink_estimator_status_message(t_ms * 1000, flags, 0.1, 0.1, 0.1, 0.1, 0.0, 0.0, 0.5, 0.5)


def _decode(msgs):
    dec, wire = MavlinkDecoder(), Wire()
    run(dec, wire, [heartbeat()] + msgs)
    return dec


def test_ardupilot_uninitialised_then_good_is_where_its_estimate_starts():
    # ArduPlane SITL's order: EKF_UNINITIALIZED, then nothing, then attitude, velocity, position
    dec = _decode([_attitude(1000, 0.4), _ekf(0x400), _attitude(5000, 0.37), _ekf(0x0),
                   _attitude(11300), _ekf(0xA7), _attitude(19500), _ekf(0x33F)])
    assert dec.autopilot_ready == {0: 11.3}
    said = [text for kind, text in dec.events if kind == "autopilot_estimator"]
    assert len(said) == 1 and "0xa7" in said[0]


def test_a_status_good_from_the_first_report_or_never_good_starts_nothing():
    # a log that begins in flight: no sign its estimate was ever unusable
    assert _decode([_attitude(1000), _ekf(0x33F), _attitude(2000), _ekf(0x33F)]).autopilot_ready == {}
    # never a good attitude (an EKF that is off, the attitude DCM's): nothing to go by, compare all
    assert _decode([_attitude(1000), _ekf(0), _attitude(2000), _ekf(0)]).autopilot_ready == {}
    # the attitude bit with ArduPilot's EKF_UNINITIALIZED is not good
    assert _decode([_attitude(1000), _ekf(0x400), _attitude(2000), _ekf(0x401)]).autopilot_ready == {}


def test_px4_estimator_status_bit_10_is_a_gps_glitch_not_uninitialised():
    dec = _decode([_attitude(1000), _px4(1000, 0x0), _attitude(4000), _px4(4000, 0x401)])
    assert dec.autopilot_ready == {0: 4.0}


def test_pairs_before_the_start_of_their_boot_are_left_out():
    t = np.array([1.0, 5.0, 12.0, 20.0, 2.0, 30.0])
    boot = np.array([0.0, 0.0, 0.0, 0.0, 1.0, 1.0])
    err = np.array([20.0, 15.0, 0.3, 0.2, 9.0, 0.1])
    es = ErrorSeries(err, np.full(6, ""), t + 100.0, boot, t)
    out = from_times({"pitch_deg": es}, {0: 11.3})
    assert out["pitch_deg"].error.tolist() == [0.3, 0.2, 9.0, 0.1]  # boot 1 has no start: all of it
    out = from_times({"pitch_deg": es}, {0: 11.3, 1: 10.0})
    assert out["pitch_deg"].error.tolist() == [0.3, 0.2, 0.1]
    assert from_times({"pitch_deg": es}, {})["pitch_deg"] is es
