"""Every fault switch leaves its mark in the output stream."""

import math

import pytest
from pymavlink import mavutil

from sitl.cli import main as sitl_main
from sitl.faults import FAULTS, parse_fault

EPOCH = 1750000000.0


def _read(path):
    mlog = mavutil.mavlink_connection(str(path))
    out = []
    while True:
        m = mlog.recv_match()
        if m is None:
            return out
        if m.get_type() != "BAD_DATA":
            out.append((m._timestamp - EPOCH, m))


def test_parse_fault_defaults_and_errors():
    f = parse_fault("gps_outage@300+60", 1200)
    assert (f.start, f.end, f.value) == (300.0, 360.0, 0.0)
    f = parse_fault("gps_jump", 1200)
    assert (f.start, f.end - f.start, f.value) == (420.0, 5.0, 50.0)
    f = parse_fault("corrupt_bytes:0.05", 100)
    assert (f.start, f.end, f.value) == (0.0, 100.0, 0.05)
    for bad in ("nope", "gps_outage@x", "gps_outage@1+y", "gps_jump:z"):
        with pytest.raises(ValueError):
            parse_fault(bad, 100)
    assert set(FAULTS) >= {"gps_outage", "gps_jump", "mag_disturbance", "imu_dropout", "accel_saturation",
                           "reboot", "corrupt_bytes", "duplicate_reorder", "temperature_swing"}


@pytest.fixture(scope="module")
def faulty(tmp_path_factory):
    p = tmp_path_factory.mktemp("f") / "faults.tlog"
    # the raw sensors (no INS low-pass delay, a fresh compass sample in every RAW_IMU): each compared with the truth of its tick
    rc = sitl_main(["--tlog", str(p), "--duration", "60", "--ideal-sensors", "-q", "--gps-lag", "0", "--no-field-anomaly",
                    "--ins-filter", "0", "--compass-rate", "0",
                    "--fault", "gps_outage@5+5", "--fault", "gps_jump@15+5", "--fault", "imu_dropout@22+2",
                    "--fault", "mag_disturbance@30+5", "--fault", "accel_saturation@40+2",
                    "--fault", "reboot@50+3", "--fault", "temperature_swing@0+60:40"])
    assert rc == 0
    return _read(p)


def test_gps_outage_and_jump(faulty):
    gps = [(t, m) for t, m in faulty if m.get_type() == "GPS_RAW_INT"]
    sim = {round(t, 2): m for t, m in faulty if m.get_type() == "SIM_STATE"}
    assert all(m.fix_type == 1 and m.lat == 0 for t, m in gps if 5.05 < t < 9.95)
    assert all(m.fix_type == 3 for t, m in gps if t < 4.95 or 10.05 < t < 49)
    errs_in, errs_out = [], []
    for t, m in gps:
        s = sim.get(round(t, 2))
        if s is None or m.fix_type != 3:
            continue
        dn = (m.lat - s.lat_int) * 1e-7 * math.pi / 180 * 6.3567e6
        de = (m.lon - s.lon_int) * 1e-7 * math.pi / 180 * 6.3757e6 * math.cos(math.radians(34.03))
        if 15.0 <= t < 19.99:
            errs_in.append(math.hypot(dn, de))
        elif t < 14.99 or t >= 20.0:
            errs_out.append(math.hypot(dn, de))
    assert min(errs_in) > 48.0 and max(errs_in) < 52.0
    assert max(errs_out) < 1.0


def test_imu_dropout_gap(faulty):
    t_imu = [t for t, m in faulty if m.get_type() == "RAW_IMU" and t < 49]
    gaps = [(b - a, a) for a, b in zip(t_imu, t_imu[1:]) if b - a > 0.05]
    assert len(gaps) == 1 and gaps[0][0] == pytest.approx(2.0, abs=0.02) and gaps[0][1] == pytest.approx(22.0, abs=0.02)


def _field_body(s):
    """The undisturbed field in body axes from the SIM_STATE quaternion and the WMM (independent of sitl)."""
    from pygeomag import GeoMag
    r = GeoMag().calculate(glat=34.03, glon=108.76, alt=0.5, time=1970.0 + EPOCH / (365.2425 * 86400.0),
                           allow_date_outside_lifespan=True)
    B = (r.x * 1e-2, r.y * 1e-2, r.z * 1e-2)   # mgauss
    q0, q1, q2, q3 = s.q1, s.q2, s.q3, s.q4
    R = [[q0*q0+q1*q1-q2*q2-q3*q3, 2*(q1*q2-q0*q3), 2*(q1*q3+q0*q2)],
         [2*(q1*q2+q0*q3), q0*q0-q1*q1+q2*q2-q3*q3, 2*(q2*q3-q0*q1)],
         [2*(q1*q3-q0*q2), 2*(q2*q3+q0*q1), q0*q0-q1*q1-q2*q2+q3*q3]]
    return [sum(R[i][k] * B[i] for i in range(3)) for k in range(3)]


def test_mag_disturbance_rotates_heading_30_degrees(faulty):
    """In the window the measured field is the true one turned by -30° about
    body z: a heading computed from it reads 30° too high."""
    last, rot = None, {}
    for t, m in faulty:
        if m.get_type() == "SIM_STATE":
            last = m
        elif m.get_type() == "RAW_IMU" and last is not None and 28 < t < 37:
            bx, by, _ = _field_body(last)
            a = math.degrees(math.atan2(bx * m.ymag - by * m.xmag, bx * m.xmag + by * m.ymag))
            rot[round(t, 2)] = a
    during = [a for t, a in rot.items() if 30.05 < t < 34.95]
    outside = [a for t, a in rot.items() if t < 29.95 or t > 35.05]
    assert all(a == pytest.approx(-30.0, abs=1.0) for a in during)
    assert all(abs(a) < 1.0 for a in outside)


def test_accel_saturation_clips_at_16g(faulty):
    z = [m.zacc for t, m in faulty if m.get_type() == "RAW_IMU" and 40.0 <= t < 40.3]
    assert min(z) <= -15999 or max(z) >= 15999
    assert all(abs(v) <= 16000 for v in z)


def test_reboot_restarts_clocks_and_sequence(faulty):
    raw = [(t, m) for t, m in faulty if m.get_type() == "RAW_IMU"]
    assert not any(50.0 <= t < 53.0 for t, _ in faulty)        # silent while rebooting
    after = [(t, m) for t, m in raw if t >= 53.0]
    assert after[0][1].time_usec == 0
    assert after[-1][1].time_usec == pytest.approx((after[-1][0] - 53.0) * 1e6, abs=1)
    first_after = next(m for t, m in faulty if t >= 53.0)
    assert first_after.get_seq() == 0
    before = [m for t, m in raw if t < 50.0]
    assert before[-1].time_usec > 49e6


def test_temperature_swing(faulty):
    temp = [(t, m.temperature / 100.0) for t, m in faulty if m.get_type() == "RAW_IMU"]
    t0 = sum(v for t, v in temp if t < 1.0) / len([1 for t, _ in temp if t < 1.0])
    t1 = sum(v for t, v in temp if t > 59.0) / len([1 for t, _ in temp if t > 59.0])
    assert t1 - t0 == pytest.approx(40.0 * 59.5 / 60.0, abs=1.5)


def test_corrupt_bytes_and_duplicate_reorder(tmp_path):
    p = tmp_path / "c.tlog"
    assert sitl_main(["--tlog", str(p), "--duration", "20", "-q", "--fault", "corrupt_bytes:0.01"]) == 0
    clean = tmp_path / "clean.tlog"
    assert sitl_main(["--tlog", str(clean), "--duration", "20", "-q"]) == 0
    a, b = p.read_bytes(), clean.read_bytes()
    assert len(a) == len(b)
    # tlog framing intact (8-byte stamps unchanged); 1 % of the packet bytes flipped
    diff = sum(1 for x, y in zip(a, b) if x != y)
    assert 0.006 * len(b) < diff < 0.012 * len(b)
    good_a, good_b = len(_read(p)), len(_read(clean))
    assert good_a < 0.9 * good_b
    # duplicates and swaps: same sequence number twice / sequence going back
    d = tmp_path / "d.tlog"
    assert sitl_main(["--tlog", str(d), "--duration", "20", "-q", "--fault", "duplicate_reorder:0.05"]) == 0
    seqs = [m.get_seq() for _, m in _read(d)]
    dup = sum(1 for x, y in zip(seqs, seqs[1:]) if x == y)
    back = sum(1 for x, y in zip(seqs, seqs[1:]) if (y - x) % 256 > 128)
    assert dup > 20 and back > 20


def test_pitot_blockage_ramps_and_stays(tmp_path):
    """press_diff is ArduPilot's Δp (EAS = √(ARSPD_RATIO·Δp)); the blockage makes
    the indicated airspeed fall to 40 % low over its 10 s window and stay there."""
    p = tmp_path / "pitot.tlog"
    assert sitl_main(["--tlog", str(p), "--duration", "40", "--ideal-sensors", "-q", "--fault", "pitot_blockage@10+10"]) == 0
    last, ratio = {}, []
    for _t, m in _read(p):
        typ = m.get_type()
        if typ in ("SCALED_PRESSURE", "SIM_STATE"):
            last[typ] = m
        elif typ == "NAMED_VALUE_FLOAT" and m.name == "TRUE_VA":
            sp, s = last.get("SCALED_PRESSURE"), last.get("SIM_STATE")
            if sp is None or s is None or sp.time_boot_ms != m.time_boot_ms:
                continue
            rho = 101325.0 * (1 - 0.0065 * s.alt / 288.15) ** 5.2559 / (287.05287 * (288.15 - 0.0065 * s.alt))
            eas_true = m.value * math.sqrt(rho / 1.225)
            ratio.append((m.time_boot_ms * 1e-3, math.sqrt(1.9936 * sp.press_diff * 100) / eas_true))
    before = [r for t, r in ratio if t < 9.9]
    mid = [r for t, r in ratio if 14.9 < t < 15.1]
    after = [r for t, r in ratio if t > 20.1]
    assert before and mid and after
    assert all(abs(r - 1.0) < 0.01 for r in before)
    assert all(abs(r - 0.8) < 0.02 for r in mid)
    assert all(abs(r - 0.6) < 0.01 for r in after)
