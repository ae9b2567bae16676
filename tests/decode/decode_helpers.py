"""Real MAVLink bytes for decoder tests: messages are packed by pymavlink with a
sender's ids and parsed back by a separate pymavlink parser, so the decoder sees
exactly what a link or a tlog would give it."""

from __future__ import annotations

from pymavlink.dialects.v20 import ardupilotmega as mavlink


class Wire:
    """Packs messages as (sysid, compid) and parses them back into message objects."""

    def __init__(self):
        self._senders = {}
        self.parser = mavlink.MAVLink(None)
        self.parser.robust_parsing = True

    def sender(self, sysid, compid):
        key = (sysid, compid)
        if key not in self._senders:
            self._senders[key] = mavlink.MAVLink(None, srcSystem=sysid, srcComponent=compid)
        return self._senders[key]

    def bytes(self, msg, sysid=1, compid=1) -> bytes:
        return msg.pack(self.sender(sysid, compid))

    def parse(self, data: bytes) -> list:
        out = self.parser.parse_buffer(data) or []
        return out

    def msg(self, msg, sysid=1, compid=1):
        got = self.parse(self.bytes(msg, sysid, compid))
        assert len(got) == 1, got
        return got[0]


def heartbeat(vehicle_type=1, autopilot=3):
    return mavlink.MAVLink_heartbeat_message(vehicle_type, autopilot, 0, 0, 4, 3)


def raw_imu(t_us, acc=(0, 0, -1000), gyro=(0, 0, 0), mag=(200, 0, 400), temp=0):
    return mavlink.MAVLink_raw_imu_message(t_us, *acc, *gyro, *mag, 0, temp)


def scaled_pressure(t_ms, press_hpa=1000.0, diff_hpa=0.0, temp_cdeg=2000, name="SCALED_PRESSURE"):
    cls = mavlink.MAVLink_scaled_pressure_message if name == "SCALED_PRESSURE" else mavlink.MAVLink_scaled_pressure2_message
    return cls(t_ms, press_hpa, diff_hpa, temp_cdeg, 0)


def gps_raw(t_us, lat=473977420, lon=85455940, alt_mm=500000, vel=1500, cog=9000, fix=3, h_acc=1500, v_acc=2500, vel_acc=300, eph=120, epv=200, sats=12):
    return mavlink.MAVLink_gps_raw_int_message(t_us, fix, lat, lon, alt_mm, eph, epv, vel, cog, sats, 0, h_acc, v_acc, vel_acc, 0, 0)


def param(name, value, ptype=mavlink.MAV_PARAM_TYPE_REAL32):
    """PARAM_VALUE of one parameter, as an autopilot answers PARAM_REQUEST_READ."""
    return mavlink.MAVLink_param_value_message(name.encode(), value, ptype, 900, 17)


def run(dec, wire, msgs) -> list:
    """Every sample the decoder makes of ``msgs`` sent over ``wire``."""
    out = []
    for m in msgs:
        out.extend(dec.feed(wire.msg(m)))
    return out
