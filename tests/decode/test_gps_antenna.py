"""The GPS antenna's place from the autopilot's parameters, through real
MAVLink bytes (mavekf/decode/gps_antenna.py): every fix carries the antenna
from the IMU, ``GPS_POS1_*`` (``GPS1_POS_*`` from ArduPilot 4.6, PX4's
``EKF2_GPS_POS_*``) less the IMU's own ``INS_POS1_*`` (``EKF2_IMU_POS_*``),
said once; ``[input] gps_antenna_m`` wins."""

from __future__ import annotations

import pytest

from mavekf.config import ConfigError, InputConfig
from mavekf.decode.mavlink_to_si import MavlinkDecoder
from mavekf.samples import GpsFix

from decode_helpers import Wire, gps_raw, heartbeat, param, raw_imu, run


@pytest.fixture
def wire():
    return Wire()


def _fixes(dec, wire, msgs):
    return [s for s in run(dec, wire, msgs) if isinstance(s, GpsFix)]


def _texts(dec):
    return [t for k, t in dec.pop_events() if k == "gps_antenna"]


def test_no_parameter_no_lever_arm(wire):
    dec = MavlinkDecoder()
    (fix,) = _fixes(dec, wire, [heartbeat(1), raw_imu(1_000_000), gps_raw(1_000_000)])
    assert fix.antenna_m is None and _texts(dec) == []
    # an autopilot that reports zeros says nothing new
    (fix,) = _fixes(dec, wire, [param("GPS_POS1_X", 0.0), param("INS_POS1_X", 0.0), raw_imu(1_200_000), gps_raw(1_200_000, lat=473977430)])
    assert fix.antenna_m is None and _texts(dec) == []


@pytest.mark.parametrize("names", [("GPS_POS1_X", "GPS_POS1_Y", "GPS_POS1_Z", "INS_POS1_X"),
                                   ("GPS1_POS_X", "GPS1_POS_Y", "GPS1_POS_Z", "INS_POS1_X"),
                                   ("EKF2_GPS_POS_X", "EKF2_GPS_POS_Y", "EKF2_GPS_POS_Z", "EKF2_IMU_POS_X")])
def test_the_antenna_from_the_imu_is_on_every_fix_and_said_once(wire, names):
    dec = MavlinkDecoder()
    gx, gy, gz, ix = names
    msgs = [heartbeat(1, autopilot=12 if gx.startswith("EKF2") else 3), param(gx, 0.25), param(gy, -0.5),
            param(gz, -0.1), param(ix, 0.05), raw_imu(1_000_000), gps_raw(1_000_000), raw_imu(1_200_000), gps_raw(1_200_000, lat=473977430)]
    fixes = _fixes(dec, wire, msgs)
    assert len(fixes) == 2
    for f in fixes:
        assert f.antenna_m == pytest.approx((0.20, -0.5, -0.1))
    (text,) = _texts(dec)
    assert "+0.20, -0.50, -0.10 m" in text and gx[:-1] + "X/Y/Z" in text and "less " + ix[:-1] + "X/Y/Z" in text


def test_the_daemon_asks_for_them():
    dec = MavlinkDecoder()
    ardupilot = dec.autopilot_params.wanted_params(3)
    assert {"GPS_POS1_X", "GPS1_POS_Z", "INS_POS1_Y"} <= set(ardupilot)
    assert {"EKF2_GPS_POS_X", "EKF2_IMU_POS_Z"} <= set(dec.autopilot_params.wanted_params(12))


def test_the_config_wins_and_a_disagreement_is_said(wire):
    dec = MavlinkDecoder(InputConfig(gps_antenna_m=(0.1, 0.0, 0.0)))
    (fix,) = _fixes(dec, wire, [heartbeat(1), param("GPS_POS1_Y", 0.4), raw_imu(1_000_000), gps_raw(1_000_000)])
    assert fix.antenna_m == (0.1, 0.0, 0.0)
    (text,) = _texts(dec)
    assert "config's is used" in text and "+0.00, +0.40, +0.00" in text
    # the autopilot's answer after the first fix (a live link): said then
    dec = MavlinkDecoder(InputConfig(gps_antenna_m=(0.1, 0.0, 0.0)))
    (fix,) = _fixes(dec, wire, [heartbeat(1), raw_imu(1_000_000), gps_raw(1_000_000)])
    assert fix.antenna_m == (0.1, 0.0, 0.0) and _texts(dec) == []
    (fix,) = _fixes(dec, wire, [param("GPS_POS1_Y", 0.4), raw_imu(1_200_000), gps_raw(1_200_000, lat=473977430)])
    assert fix.antenna_m == (0.1, 0.0, 0.0)
    (text,) = _texts(dec)
    assert "config's is used" in text
    # [0, 0, 0]: at the IMU whatever the autopilot says
    dec = MavlinkDecoder(InputConfig(gps_antenna_m=(0.0, 0.0, 0.0)))
    (fix,) = _fixes(dec, wire, [heartbeat(1), param("GPS_POS1_Y", 0.4), raw_imu(1_000_000), gps_raw(1_000_000)])
    assert fix.antenna_m is None


def test_impossible_values_are_refused(wire):
    dec = MavlinkDecoder()
    (fix,) = _fixes(dec, wire, [heartbeat(1), param("GPS_POS1_X", 250.0), param("GPS_POS1_Y", float("nan")),
                                raw_imu(1_000_000), gps_raw(1_000_000)])
    assert fix.antenna_m is None
    (text,) = _texts(dec)
    assert "GPS_POS1_X=250 m" in text and "ignored" in text
    for bad in ((0.1, 0.2), (0.0, 0.0, 9.0), (0.0, float("inf"), 0.0)):
        with pytest.raises(ConfigError, match="gps_antenna_m"):
            InputConfig(gps_antenna_m=bad)


def test_the_second_receiver_and_the_second_imu_have_their_own(wire):
    """GPS2_RAW is receiver 2's antenna (GPS_POS2_*), SCALED_IMU2 is IMU 2
    (INS_POS2_*): a fix carries the antenna of the receiver that made it
    from the IMU the estimator reads."""
    from pymavlink.dialects.v20 import ardupilotmega as mavlink

    dec = MavlinkDecoder(InputConfig(gps_source="GPS2_RAW", imu_source="SCALED_IMU2"))
    g2 = mavlink.MAVLink_gps2_raw_message(1_000_000, 3, 473977420, 85455940, 500000, 100, 100, 1500, 9000, 12, 0, 0)
    imu2 = mavlink.MAVLink_scaled_imu2_message(1000, 0, 0, -1000, 0, 0, 0, 200, 0, 400)
    params = [param("GPS_POS1_X", 0.5), param("GPS_POS2_X", -0.3), param("GPS_POS2_Z", -0.1),
              param("INS_POS1_X", 0.2), param("INS_POS2_X", 0.1)]
    (fix,) = _fixes(dec, wire, [heartbeat(1), *params, imu2, g2])
    assert fix.antenna_m == pytest.approx((-0.4, 0.0, -0.1))
    (text,) = _texts(dec)
    assert "GPS_POS2_X/Y/Z less INS_POS2_X/Y/Z" in text
