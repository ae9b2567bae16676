"""DataFlash logs written here (FMT + messages, read back by pymavlink's DFReader):
a plane's ARSP becomes airspeed, a copter's never does."""

from __future__ import annotations

import math
import struct

import pytest

from mavekf.replay import replay_file

HEAD = b"\xa3\x95"
# name -> (type id, format, columns); DataFlash format letters as in ArduPilot's LogStructure.h
FORMATS = {
    "MSG": (129, "QZ", "TimeUS,Message"),
    "IMU": (130, "Qfffffff", "TimeUS,GyrX,GyrY,GyrZ,AccX,AccY,AccZ,Temp"),
    "BARO": (131, "Qff", "TimeUS,Press,Temp"),
    "ARSP": (132, "Qfff", "TimeUS,Airspeed,DiffPress,Temp"),
    "GPS": (133, "QBIHBLLfff", "TimeUS,Status,GMS,GWk,NSats,Lat,Lng,Alt,Spd,GCrs"),
    "MAG": (134, "Qhhh", "TimeUS,MagX,MagY,MagZ"),
    "ATT": (135, "Qfff", "TimeUS,Roll,Pitch,Yaw"),
}
STRUCT = {"Q": "Q", "f": "f", "B": "B", "I": "I", "H": "H", "h": "h", "L": "i", "Z": "64s", "N": "16s"}


class DataflashWriter:
    def __init__(self, path, formats=FORMATS):
        self.f = open(path, "wb")
        self.structs = {}
        for name, (tid, fmt, cols) in formats.items():
            st = struct.Struct("<" + "".join(STRUCT[c] for c in fmt))
            self.structs[name] = (tid, st, fmt)
            body = struct.pack("<BB4s16s64s", tid, 3 + st.size, name.encode(), fmt.encode(), cols.encode())
            self.f.write(HEAD + bytes([128]) + body)

    def write(self, name, *values):
        tid, st, fmt = self.structs[name]
        vals = [int(round(v * 1e7)) if c == "L" else v for c, v in zip(fmt, values)]
        self.f.write(HEAD + bytes([tid]) + st.pack(*vals))

    def close(self):
        self.f.close()


RHO = 95461.0 / (287.05287 * (288.15 - 0.0065 * 500.0))
"""The ISA density at the logged static pressure: what the estimator uses."""


def _level_flight(w, seconds, airspeed, arsp):
    """Straight and level towards north at ``airspeed`` (TAS) in still air, 100 Hz IMU;
    ``arsp(w, time_us, eas)`` writes the airspeed record(s) at 10 Hz."""
    lat0, lon0, alt = 47.0, 8.0, 500.0
    eas = airspeed * math.sqrt(RHO / 1.225)
    for i in range(int(seconds * 100)):
        t = 1.0 + i * 0.01
        tu = int(t * 1e6)
        w.write("IMU", tu, 0.0, 0.0, 0.0, 0.0, 0.0, -9.80665, 30.0)
        if i % 10 == 0:
            w.write("MAG", tu + 100, 210, 0, 420)
            w.write("BARO", tu + 200, 95461.0, 28.0)
            arsp(w, tu + 300, eas)
            w.write("ATT", tu + 400, 0.0, 0.0, 0.0)
        if i % 20 == 0:
            lat = lat0 + math.degrees(airspeed * (t - 1.0) / 6378137.0)
            w.write("GPS", tu + 500, 3, 200_000_000 + int(t * 1000), 2200, 14, lat, lon0, alt, airspeed, 0.0)
    w.close()


def _flight(path, banner: str, seconds: float = 120.0, airspeed: float = 20.0):
    w = DataflashWriter(path)
    w.write("MSG", 0, banner.encode())
    # ArduPilot logs EAS = √(ARSPD_RATIO·DiffPress)
    _level_flight(w, seconds, airspeed, lambda w, tu, eas: w.write("ARSP", tu, eas, eas ** 2 / 1.9936, 28.0))
    return path


@pytest.mark.parametrize("banner,plane", [("ArduPlane V4.5.7 (abcdef12)", True), ("ArduCopter V4.5.7 (abcdef12)", False)])
def test_arsp_is_airspeed_only_on_a_plane(tmp_path, banner, plane):
    path = _flight(tmp_path / "f.bin", banner)
    s = replay_file(path, keep_recorder=True)
    assert s["format"] == "dataflash"
    assert 95.0 < s["imu_rate_hz"] < 105.0
    assert s["samples"]["gps"] > 500 and s["samples"]["pressure"] > 1000
    assert s["vehicle"]["fixed_wing"] is plane
    text = " | ".join(s["notes"])
    if plane:
        from mavekf.evaluation import EST_INDEX

        assert s["sensors"]["airspeed_measured"] > 0.9
        E = s["recorder"].estimates()
        assert abs(E[-1, EST_INDEX["airspeed"]] - 20.0) < 0.3  # TAS from the logged EAS
        assert "not a fixed wing" not in text
    else:
        assert s["sensors"]["airspeed_measured"] == 0.0
        assert "not a fixed wing" in text
    a = s["errors"]["autopilot"]["all"]
    assert a["roll_deg"]["rms"] < 1.0 and a["pitch_deg"]["rms"] < 1.0


# ArduPilot 4.x: one message name per sensor kind, instance field I, IMU temperature in T
FORMATS_4X = {
    "MSG": (129, "QZ", "TimeUS,Message"),
    "IMU": (130, "QBfffffff", "TimeUS,I,GyrX,GyrY,GyrZ,AccX,AccY,AccZ,T"),
    "BARO": (131, "QBff", "TimeUS,I,Press,Temp"),
    "ATT": (135, "Qfff", "TimeUS,Roll,Pitch,Yaw"),
}


def test_ardupilot_4x_instances_first_sensor_only(tmp_path):
    """Two IMUs in one IMU message stream: only I = 0 is fused (I = 1 reads a 10° bank)."""
    w = DataflashWriter(tmp_path / "4x.bin", FORMATS_4X)
    w.write("MSG", 0, b"ArduPlane V4.5.7 (abcdef12)")
    g, bank = 9.80665, math.radians(10.0)
    for i in range(3000):
        tu = int((1.0 + i * 0.01) * 1e6)
        w.write("IMU", tu, 0, 0.0, 0.0, 0.0, 0.0, 0.0, -g, 31.5)
        w.write("IMU", tu + 50, 1, 0.0, 0.0, 0.0, 0.0, -g * math.sin(bank), -g * math.cos(bank), 40.0)
        if i % 10 == 0:
            w.write("BARO", tu + 100, 0, 95461.0, 28.0)
            w.write("BARO", tu + 150, 1, 90000.0, 28.0)
            w.write("ATT", tu + 200, 0.0, 0.0, 0.0)
    w.close()
    from mavekf.decode.dataflash_to_si import WANTED_TYPES, DataflashDecoder
    from mavekf.link.dataflash_source import DataflashSource
    from mavekf.samples import ImuSample, PressureSample

    dec = DataflashDecoder()
    imu, press = [], []
    for _, m in DataflashSource(tmp_path / "4x.bin", WANTED_TYPES):
        for smp in dec.feed(m):
            (imu if type(smp) is ImuSample else press if type(smp) is PressureSample else []).append(smp)
    assert len(imu) == 3000 and all(x.temperature_c == 31.5 and x.ay_mps2 == 0.0 for x in imu)
    assert len(press) == 300 and all(p.static_pa == 95461.0 for p in press)
    assert dec.ignored == {"IMU.other_instance": 3000, "BARO.other_instance": 300}
    s = replay_file(tmp_path / "4x.bin")
    assert s["errors"]["autopilot"]["all"]["roll_deg"]["rms"] < 0.5


# ArduPilot 4.x ARSP (AP_Airspeed::Log_Airspeed) and PARM
FORMATS_ARSP = {
    **FORMATS,
    "ARSP": (132, "QBffhffBBfB", "TimeUS,I,Airspeed,DiffPress,Temp,RawPress,Offset,U,H,Hp,Pri"),
    "PARM": (136, "QNf", "TimeUS,Name,Value"),
}


def _arsp_flight(path, params=(), ratio_logged=2.5, use=1, pri=0, second=None, seconds=60.0, airspeed=20.0,
                 first_factor=1.0):
    """Level flight north at ``airspeed`` TAS in still air; ARSP as ArduPilot 4.x
    logs it (Airspeed = EAS = √(ratio·DiffPress)) with the autopilot's ratio
    ``ratio_logged``; ``second`` = (ratio, airspeed) of a sensor 2 (I=1);
    sensor 1 reads ``first_factor`` × the airspeed."""
    w = DataflashWriter(path, FORMATS_ARSP)
    w.write("MSG", 0, b"ArduPlane V4.5.7 (abcdef12)")
    for name, value in params:
        w.write("PARM", 1, name.encode(), value)

    def arsp(w, tu, eas):
        e1 = eas * first_factor
        w.write("ARSP", tu, 0, e1, e1 ** 2 / ratio_logged, 2800, 0.0, 0.0, use, 1, 0.0, pri)
        if second is not None:
            r2, va2 = second
            e2 = eas * va2 / airspeed
            w.write("ARSP", tu + 10, 1, e2, e2 ** 2 / r2, 2800, 0.0, 0.0, 1, 1, 0.0, pri)

    _level_flight(w, seconds, airspeed, arsp)
    return path


def _final_airspeed(s):
    from mavekf.evaluation import EST_INDEX

    return s["recorder"].estimates()[-1, EST_INDEX["airspeed"]]


def _airspeed_events(s):
    texts = [e["text"] for e in s["events"]]  # each event: {"t_s", "log_time_s", "severity", "text"}
    return [t for t in texts if "ARSPD" in t or "airspeed sensor" in t]


def test_dataflash_arsp_airspeed_and_parm_ratio(tmp_path):
    """The logged airspeed is the autopilot's own conversion (its ratio, here
    2.5 from PARM): TAS comes out right, and PARM's ratio is reported."""
    s = replay_file(_arsp_flight(tmp_path / "a.bin", params=[("ARSPD_RATIO", 2.5)]), keep_recorder=True)
    assert abs(_final_airspeed(s) - 20.0) < 0.3
    assert any("ARSPD_RATIO=2.5" in e for e in _airspeed_events(s))


def test_dataflash_logged_airspeed_disagreeing_with_parm_is_said(tmp_path):
    """ARSPD_AUTOCAL changed the ratio in flight (the log's Airspeed uses 2.5,
    PARM still says 2.0): the logged airspeed is used, and the log says so."""
    s = replay_file(_arsp_flight(tmp_path / "b.bin", params=[("ARSPD_RATIO", 2.0)]), keep_recorder=True)
    assert abs(_final_airspeed(s) - 20.0) < 0.3
    assert sum("implies ratio 2.5" in e for e in _airspeed_events(s)) == 1


def test_dataflash_config_ratio_wins_and_says_so(tmp_path):
    """input.airspeed_ratio = 2.0 against a log flown on 2.5: q = ½ρ0·2.0·DiffPress,
    so TAS reads √(2.0/2.5) of the truth, and the disagreement is in the events."""
    from mavekf.config import MavekfConfig

    cfg = MavekfConfig()
    cfg.input.airspeed_ratio = 2.0
    s = replay_file(_arsp_flight(tmp_path / "c.bin", params=[("ARSPD_RATIO", 2.5)]), config=cfg, keep_recorder=True)
    assert _final_airspeed(s) == pytest.approx(20.0 * math.sqrt(2.0 / 2.5), abs=0.3)
    assert sum("disagrees with input.airspeed_ratio" in e for e in _airspeed_events(s)) == 1


def test_dataflash_primary_and_use_flags(tmp_path):
    """Pri = 1: sensor 2 (I = 1) is the one the autopilot flies on; U = 0: the
    autopilot does not use the sensor, so its EKF does not fuse it, nor do we."""
    s = replay_file(_arsp_flight(tmp_path / "d.bin", pri=1, second=(2.2, 20.0), first_factor=0.6), keep_recorder=True)
    assert s["sensors"]["airspeed_measured"] > 0.9 and abs(_final_airspeed(s) - 20.0) < 0.3
    s = replay_file(_arsp_flight(tmp_path / "e.bin", use=0), keep_recorder=True)
    assert s["sensors"]["airspeed_measured"] == 0.0


def test_dataflash_zero_calibration_is_no_airspeed(tmp_path):
    """ArduPilot's MSG 'Airspeed 1 calibration started' ... 'calibrated': the
    ARSP records between them carry the old zero (here 2 kPa, 63 m/s, as SITL's
    first boot logs it) and are not airspeed; after them the airspeed is."""
    from mavekf.evaluation import EST_INDEX

    w = DataflashWriter(tmp_path / "z.bin", FORMATS_ARSP)
    w.write("MSG", 0, b"ArduPlane V4.5.7 (abcdef12)")
    w.write("MSG", 1_000_000, b"Airspeed 1 calibration started")

    def arsp(w, tu, eas):
        if tu < 2_500_000:
            w.write("ARSP", tu, 0, math.sqrt(1.9936 * 2014.0), 2014.0, 2800, 0.0, 0.0, 1, 1, 0.0, 0)
            return
        if 2_500_000 <= tu < 2_510_000:
            w.write("MSG", tu, b"Airspeed 1 calibrated")
        w.write("ARSP", tu, 0, eas, eas ** 2 / 1.9936, 2800, 0.0, 0.0, 1, 1, 0.0, 0)

    _level_flight(w, 30.0, 20.0, arsp)
    s = replay_file(tmp_path / "z.bin", keep_recorder=True)
    va = s["recorder"].estimates()[:, EST_INDEX["airspeed"]]
    # 1.0-2.5 s at 10 Hz, and the two of the 0.2 s after the end that a MAVLink stream would repeat the old reading in
    assert s["rejected"]["decoder"]["ARSP.pitot_calibrating"] == 15 + 2
    assert not (va > 30.0).any() and abs(va[-1] - 20.0) < 0.3
    assert any("calibrating its zero" in e for e in _airspeed_events(s))
