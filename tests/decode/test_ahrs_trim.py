"""The autopilot's AHRS trim, through real MAVLink bytes: an ArduPilot's
IMU data are in its board's axes and its reported attitude in the vehicle's,
``v_vehicle = R_trim · v_board`` with ``R_trim`` the Z-Y-X rotation of
AHRS_TRIM_X/Y/Z (mavekf/decode/ahrs_trim.py). The expected values are built
here from a board tilted by the trim on a level vehicle."""

from __future__ import annotations

import math

import numpy as np
import pytest

from mavekf.config import ConfigError, InputConfig
from mavekf.constants import G0
from mavekf.decode.mavlink_to_si import MavlinkDecoder

from decode_helpers import Wire, heartbeat, param, raw_imu, run


def rx(a):
    c, s = math.cos(a), math.sin(a)
    return np.array([[1, 0, 0], [0, c, -s], [0, s, c]])


def ry(a):
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])


@pytest.fixture
def wire():
    return Wire()


TRIM_X, TRIM_Y = 0.03, -0.02
# A level vehicle at rest whose board is turned by the trim: the board's
# axes see gravity's reaction and the field through R_trimᵀ.
R_TRIM = ry(TRIM_Y) @ rx(TRIM_X)
F_VEHICLE = np.array([0.0, 0.0, -G0])
B_VEHICLE = np.array([0.21, -0.03, 0.42])
W_VEHICLE = np.array([0.05, -0.10, 0.30])


def board_imu(t_us):
    f_mg = R_TRIM.T @ F_VEHICLE / G0 * 1000.0
    w = R_TRIM.T @ W_VEHICLE * 1000.0
    m = R_TRIM.T @ B_VEHICLE * 1000.0
    return raw_imu(t_us, acc=tuple(int(round(v)) for v in f_mg), gyro=tuple(int(round(v)) for v in w),
                   mag=tuple(int(round(v)) for v in m))


def test_imu_is_turned_into_the_vehicles_axes_by_the_trim(wire):
    dec = MavlinkDecoder()
    before = run(dec, wire, [heartbeat(1), board_imu(1_000_000)])[0]
    # untrimmed, the board's roll shows in the accelerometer: ay/az = -tan(roll)
    assert math.atan2(-before.ay_mps2, -before.az_mps2) == pytest.approx(TRIM_X, abs=2e-3)
    out = run(dec, wire, [param("AHRS_TRIM_X", TRIM_X), param("AHRS_TRIM_Y", TRIM_Y), board_imu(1_020_000)])
    s = out[0]
    got_f = np.array([s.ax_mps2, s.ay_mps2, s.az_mps2])
    got_w = np.array([s.p_rps, s.q_rps, s.r_rps])
    # mG and mrad/s integers: a rounding of 0.5e-3 of each
    assert got_f == pytest.approx(F_VEHICLE, abs=0.02)
    assert got_w == pytest.approx(W_VEHICLE, abs=2e-3)
    text = [t for k, t in dec.pop_events() if k == "trim"]
    assert len(text) == 2 and "roll 1.72°" in text[0] and "pitch -1.15°" in text[1]


def test_the_magnetometer_turns_with_the_rest(wire):
    dec = MavlinkDecoder()
    (s,) = run(dec, wire, [heartbeat(1), param("AHRS_TRIM_X", TRIM_X), param("AHRS_TRIM_Y", TRIM_Y), board_imu(1_000_000)])
    assert np.array(s.mag_gauss) == pytest.approx(B_VEHICLE, abs=2e-3)


def test_off_keeps_the_boards_axes_and_says_so(wire):
    dec = MavlinkDecoder(InputConfig(ahrs_trim="off"))
    (s,) = run(dec, wire, [heartbeat(1), param("AHRS_TRIM_X", TRIM_X), board_imu(1_000_000)])
    assert math.atan2(-s.ay_mps2, -s.az_mps2) == pytest.approx(TRIM_X, abs=2e-3)
    text = [t for k, t in dec.pop_events() if k == "trim"]
    assert len(text) == 1 and "not applied" in text[0]
    assert not any(n.startswith("AHRS_TRIM") for n in dec.autopilot_params.wanted_params(3))


def test_a_trim_outside_ardupilots_range_is_ignored_and_zero_is_no_work(wire):
    dec = MavlinkDecoder()
    (s,) = run(dec, wire, [heartbeat(1), param("AHRS_TRIM_X", 0.5), param("AHRS_TRIM_Y", 0.0), board_imu(1_000_000)])
    assert not dec.autopilot_params.trim.active
    assert math.atan2(-s.ay_mps2, -s.az_mps2) == pytest.approx(TRIM_X, abs=2e-3)
    text = [t for k, t in dec.pop_events() if k == "trim"]
    assert len(text) == 1 and "outside" in text[0]


def test_the_daemon_asks_an_ardupilot_for_the_trim_and_a_px4_not(wire):
    dec = MavlinkDecoder()
    assert {"AHRS_TRIM_X", "AHRS_TRIM_Y", "AHRS_TRIM_Z"} <= set(dec.autopilot_params.wanted_params(3))
    assert not any(n.startswith("AHRS_TRIM") for n in dec.autopilot_params.wanted_params(12))
    run(dec, wire, [heartbeat(1), param("AHRS_TRIM_X", 0.0), param("AHRS_TRIM_Y", 0.0), param("AHRS_TRIM_Z", 0.0)])
    assert not any(n.startswith("AHRS_TRIM") for n in dec.autopilot_params.wanted_params(3))


def test_a_bad_choice_is_a_config_error():
    with pytest.raises(ConfigError, match="input.ahrs_trim"):
        InputConfig(ahrs_trim="vehicle")


def test_an_ardupilots_highres_imu_is_turned_too(wire):
    from pymavlink.dialects.v20 import ardupilotmega as mavlink

    dec = MavlinkDecoder()
    f = R_TRIM.T @ F_VEHICLE
    hr = mavlink.MAVLink_highres_imu_message(1_000_000, *f, 0.0, 0.0, 0.0, 0.2, 0.0, 0.4, 950.0, 0.0, 0.0, 25.0, 0x3F)
    (s,) = run(dec, wire, [heartbeat(1), param("AHRS_TRIM_X", TRIM_X), param("AHRS_TRIM_Y", TRIM_Y), hr])
    assert np.array([s.ax_mps2, s.ay_mps2, s.az_mps2]) == pytest.approx(F_VEHICLE, abs=1e-5)
