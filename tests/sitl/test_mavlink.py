"""MAVLink as ArduPilot sends it: SI values survive the unit conversions
(recomputed here independently), the tlog is standard, same seed same bytes,
faults show in the output."""

import math
import struct

import pytest
from pymavlink import mavutil
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from sitl.cli import main as sitl_main
from sitl.emitter import Emitter
from sitl.parameters import G0 as G
from sitl.parameters import SensorParams, SimParams
from sitl.simulation import Simulation

EPOCH_US = 1750000000 * 10**6


def _parse(buf):
    p = mavlink.MAVLink(None)
    p.robust_parsing = True
    return [m for m in p.parse_buffer(buf) or [] if m.get_type() != "BAD_DATA"]


@pytest.fixture(scope="module")
def ideal_stream():
    # no GPS lag, no INS low-pass delay, a fresh compass sample in every RAW_IMU: each message is compared
    # with the truth of its own tick (the lag, the delay and the compass's 10 Hz mean have their own tests)
    sim = Simulation(SimParams(ideal_sensors=True, sensors=SensorParams(gps_lag_s=0.0, ins_filter_hz=0.0, compass_read_hz=0.0)),
                     seed=1, duration=20.0)
    out = bytearray()
    em = Emitter(sim, lambda b, t: out.extend(b))
    em.tick()
    while not sim.done:
        sim.step()
        em.tick()
    return _parse(bytes(out))


def _isa_pressure(h):
    return 101325.0 * (1.0 - 0.0065 * h / 288.15) ** (9.80665 / (287.05287 * 0.0065))


def _wmm_ned():
    from pygeomag import GeoMag
    year = 1970.0 + 1750000000 / (365.2425 * 86400.0)
    r = GeoMag().calculate(glat=34.03, glon=108.76, alt=0.5, time=year, allow_date_outside_lifespan=True)
    return r.x * 1e-5, r.y * 1e-5, r.z * 1e-5


def _true_field_ned(seed=1):
    """The WMM moved by the seed's drawn anomaly, recomputed here from
    declination / inclination / intensity (not with sitl's function)."""
    d_decl, d_incl, d_f = Simulation(SimParams(ideal_sensors=True), seed=seed, duration=0.1).field_anomaly
    n, e, d = _wmm_ned()
    f = math.sqrt(n * n + e * e + d * d) * (1 + d_f)
    decl = math.atan2(e, n) + d_decl
    incl = math.asin(d / math.sqrt(n * n + e * e + d * d)) + d_incl
    return f * math.cos(incl) * math.cos(decl), f * math.cos(incl) * math.sin(decl), f * math.sin(incl)


def test_header_and_ids(ideal_stream):
    hb = [m for m in ideal_stream if m.get_type() == "HEARTBEAT"]
    assert len(hb) == 21
    h = hb[0]
    assert (h.type, h.autopilot) == (mavlink.MAV_TYPE_FIXED_WING, mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA)
    assert all(m.get_srcSystem() == 1 and m.get_srcComponent() == 1 for m in ideal_stream)
    assert all(m.get_msgbuf()[0] == 0xFD for m in ideal_stream)   # MAVLink 2


def test_rates(ideal_stream):
    c = {}
    for m in ideal_stream:
        c[m.get_type()] = c.get(m.get_type(), 0) + 1
    assert c["RAW_IMU"] == 2001 and c["SIMSTATE"] == 1001 and c["SIM_STATE"] == 1001
    assert c["SCALED_PRESSURE"] == 401 and c["GPS_RAW_INT"] == 101 and c["ATTITUDE"] == 201
    assert c["NAMED_VALUE_FLOAT"] == 4 * 201
    imu_t = [m.time_usec for m in ideal_stream if m.get_type() == "RAW_IMU"]
    assert imu_t[:3] == [0, 10000, 20000]


def test_round_trip_units(ideal_stream):
    """Ideal sensors: each sensor message equals the truth sent in the same
    scheduler tick, after converting MAVLink units back to SI by hand."""
    B = _true_field_ned()
    last = {}
    checked = {"imu": 0, "baro": 0, "gps": 0, "att": 0}
    for m in ideal_stream:
        t = m.get_type()
        if t == "NAMED_VALUE_FLOAT":
            last[m.name] = m.value
            sp, s = last.get("SCALED_PRESSURE"), last.get("SIM_STATE")
            if m.name == "TRUE_VA" and sp is not None and s is not None and sp.time_boot_ms == m.time_boot_ms:
                # same tick: static = ISA at the true altitude, diff = ArduPilot's Δp = EAS²/ARSPD_RATIO
                assert sp.press_abs * 100 == pytest.approx(_isa_pressure(s.alt), abs=1.0)
                rho = _isa_pressure(s.alt) / (287.05287 * (288.15 - 0.0065 * s.alt))
                eas2 = m.value ** 2 * rho / 1.225
                assert sp.press_diff * 100 == pytest.approx(eas2 / 1.9936, rel=1e-3)
                checked["baro"] += 1
            continue
        last[t] = m
        if t == "SIM_STATE" and "RAW_IMU" in last:
            s, r = m, last["RAW_IMU"]
            # RAW_IMU went out first in this tick: mG, mrad/s, mgauss, rounded
            assert r.xacc * G / 1000 == pytest.approx(s.xacc, abs=0.51 * G / 1000 + 1e-5)
            assert r.zacc * G / 1000 == pytest.approx(s.zacc, abs=0.51 * G / 1000 + 1e-5)
            assert r.ygyro / 1000 == pytest.approx(s.ygyro, abs=0.00051)
            # the field in body axes: R(q)^T B_ned
            q0, q1, q2, q3 = s.q1, s.q2, s.q3, s.q4
            R = [[q0*q0+q1*q1-q2*q2-q3*q3, 2*(q1*q2-q0*q3), 2*(q1*q3+q0*q2)],
                 [2*(q1*q2+q0*q3), q0*q0-q1*q1+q2*q2-q3*q3, 2*(q2*q3-q0*q1)],
                 [2*(q1*q3-q0*q2), 2*(q2*q3+q0*q1), q0*q0-q1*q1-q2*q2+q3*q3]]
            bb = [sum(R[i][k] * B[i] for i in range(3)) for k in range(3)]
            assert [r.xmag, r.ymag, r.zmag] == pytest.approx([v * 1000 for v in bb], abs=0.6)
            checked["imu"] += 1
            # quaternion and Euler angles agree
            assert math.atan2(2*(q0*q3+q1*q2), 1-2*(q2*q2+q3*q3)) == pytest.approx(s.yaw, abs=1e-5)
            g = last.get("GPS_RAW_INT")
            if g is not None and g.time_usec == r.time_usec:
                assert g.lat == pytest.approx(s.lat_int, abs=2) and g.lon == pytest.approx(s.lon_int, abs=2)
                assert g.alt / 1000 == pytest.approx(s.alt, abs=0.002)
                assert g.vel / 100 == pytest.approx(math.hypot(s.vn, s.ve), abs=0.006)
                cog = math.degrees(math.atan2(s.ve, s.vn)) % 360
                assert abs((g.cog / 100 - cog + 180) % 360 - 180) < 0.006 and 0 <= g.cog < 36000
                assert g.fix_type == 3 and g.eph == 90 and g.satellites_visible == 15
                checked["gps"] += 1
        if t == "SIMSTATE" and "ATTITUDE" in last and last["ATTITUDE"].time_boot_ms * 1000 == last["RAW_IMU"].time_usec:
            a, s = last["ATTITUDE"], m   # same tick (ATTITUDE goes first)
            checked["att"] += 1
            assert (a.roll, a.pitch, a.yaw) == pytest.approx((s.roll, s.pitch, s.yaw), abs=1e-6)
    assert checked["imu"] > 900 and checked["baro"] > 190 and checked["gps"] > 90 and checked["att"] > 190


def test_true_wind_is_what_the_aircraft_flies_in(ideal_stream):
    """Ground velocity - wind = air velocity, and its magnitude is TRUE_VA."""
    last, n = {}, 0
    for m in ideal_stream:
        if m.get_type() == "NAMED_VALUE_FLOAT":
            last[m.name] = m.value
            if m.name == "TRUE_VA" and "SIM_STATE" in last:
                s = last["SIM_STATE"]
                va = math.sqrt((s.vn - last["TRUE_WN"]) ** 2 + (s.ve - last["TRUE_WE"]) ** 2 + (s.vd - last["TRUE_WD"]) ** 2)
                assert va == pytest.approx(m.value, abs=1e-3)
                n += 1
        elif m.get_type() == "SIM_STATE":
            last["SIM_STATE"] = m
    assert n > 150


def test_raw_imu_level_sign_and_noise_by_default(tmp_path):
    path = tmp_path / "n.tlog"
    assert sitl_main(["--tlog", str(path), "--duration", "5", "-q"]) == 0
    mlog = mavutil.mavlink_connection(str(path))
    zs, ts = [], []
    while True:
        m = mlog.recv_match(type=["RAW_IMU"])
        if m is None:
            break
        zs.append(m.zacc); ts.append(m.temperature)
    assert -1200 < sum(zs) / len(zs) < -800          # level flight: about -1000 mG
    assert len(set(zs)) > 20                          # never noise-free by default
    assert 2000 < ts[0] < 4000                        # cdegC: a ~25-35 °C die


def test_tlog_read_back_by_mavutil_and_same_seed_same_bytes(tmp_path):
    a, b, c = tmp_path / "a.tlog", tmp_path / "b.tlog", tmp_path / "c.tlog"
    for p, seed in ((a, 1), (b, 1), (c, 2)):
        assert sitl_main(["--tlog", str(p), "--duration", "15", "--seed", str(seed), "-q"]) == 0
    assert a.read_bytes() == b.read_bytes()
    assert a.read_bytes() != c.read_bytes()
    raw = a.read_bytes()
    assert struct.unpack(">Q", raw[:8])[0] == EPOCH_US and raw[8] == 0xFD
    mlog = mavutil.mavlink_connection(str(a))
    types, last_ts, n = set(), 0.0, 0
    while True:
        m = mlog.recv_match()
        if m is None:
            break
        assert m._timestamp >= last_ts
        last_ts = m._timestamp
        types.add(m.get_type())
        n += 1
    assert {"HEARTBEAT", "RAW_IMU", "SCALED_PRESSURE", "GPS_RAW_INT", "ATTITUDE", "SIMSTATE", "SIM_STATE",
            "NAMED_VALUE_FLOAT", "NAMED_VALUE_INT", "SYSTEM_TIME"} <= types
    assert last_ts == pytest.approx(EPOCH_US / 1e6 + 15.0, abs=0.02)
    assert n > 4000


@pytest.mark.parametrize("lag_arg, lag_us", [(None, 120000), ("0.2", 200000)])
def test_scaled_imu2_and_gps_lag(tmp_path, lag_arg, lag_us):
    """The fix describes the aircraft ``lag`` before its time_usec (default
    0.12 s), and nothing in GPS_RAW_INT says so."""
    p = tmp_path / "l.tlog"
    assert sitl_main(["--tlog", str(p), "--duration", "10", "--ideal-sensors", "--scaled-imu2", "-q"]
                     + (["--gps-lag", lag_arg] if lag_arg else [])) == 0
    mlog = mavutil.mavlink_connection(str(p))
    raw, imu2, sims, gps = {}, {}, [], []
    while True:
        m = mlog.recv_match()
        if m is None:
            break
        t = m.get_type()
        if t == "RAW_IMU":
            raw[m.time_usec] = m
        elif t == "SCALED_IMU2":
            imu2[m.time_boot_ms * 1000] = m
        elif t == "SIM_STATE":
            sims.append((round((m._timestamp - EPOCH_US / 1e6) * 1e6), m))
        elif t == "GPS_RAW_INT":
            gps.append(m)
    assert len(imu2) == len(raw) == 1001
    for k, m in imu2.items():   # ideal second IMU: same truth, same units
        r = raw[k]
        assert abs(m.zacc - r.zacc) <= 1 and abs(m.xgyro - r.xgyro) <= 1 and abs(m.xmag - r.xmag) <= 1
    truth = dict(sims)
    n = 0
    for g in gps[5:]:
        old = truth[g.time_usec - lag_us]   # the fix describes the aircraft lag_us before it arrived
        assert g.lat == pytest.approx(old.lat_int, abs=2) and g.alt / 1000 == pytest.approx(old.alt, abs=0.002)
        now = truth[g.time_usec]
        off = math.hypot(g.lat - now.lat_int, (g.lon - now.lon_int) * math.cos(math.radians(34.03)))
        assert off > 0.5 * 16.0 * lag_us * 1e-6 / 0.0111   # ~Va x lag off the truth at time_usec (1e-7 deg = 1.11 cm)
        n += 1
    assert n > 40
