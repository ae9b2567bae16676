"""Issue 10 on recorded flights: the position follows the GPS on logs that are
not fixed-wing fliers, and the cascade on the shared ArduPlane SITL flight.

Multirotor tlogs (1-2 Hz IMU, ArduCopter): stage 3 predicted the course with
the fixed-wing coordinated turn (χ' = g tanφ / Vg), which a multirotor tilting
to translate does not fly; the GPS was gated and the position ran 34-53 m RMS
from the autopilot's GLOBAL_POSITION_INT (13 navigation resets on 20211202).
With constant-velocity kinematics for a non-wing (docs/estimator.md §14) it
is ~2 m. Bounds ~1.5x the measured values (`mavekf bench reallog LOG --skip 0`).
"""

from __future__ import annotations

import numpy as np
import pytest

from mavekf.bench.reallog import compare, parse_wind
from mavekf.evaluation import error_series


@pytest.mark.slow
@pytest.mark.parametrize("name, measured_m", [
    ("brunoolivieri__mavlink-logs__20211202-132614.tlog", 2.3),   # was 52.6 m
    ("brunoolivieri__mavlink-logs__20211208-151717.tlog", 2.0),   # was 33.7 m (two reboots)
    ("code-lever__mavlink-log__2013-10-13_16-58-51.tlog", 2.3),   # was 45.8 m (aggressive, 20 m/s)
])
def test_multirotor_position_follows_gps(public_replay, name, measured_m):
    res = compare(public_replay(name)[1], skip=0.0)  # bench reallog LOG --skip 0
    assert res["reference"] == "autopilot"
    hpos = res["rows"]["ours"]["hpos_m"]
    assert hpos["rms"] < 1.5 * measured_m and hpos["rms"] < 10.0
    assert hpos["n"] > 100


@pytest.mark.slow
def test_vtol_position_follows_gps(public_replay):
    """ArduPlane quadplane SITL (3.8 Hz IMU): 3.9 m RMS against SIMSTATE."""
    res = compare(public_replay("ArduPilot__UAVLogViewer__vtol.tlog")[1], skip=0.0)
    assert res["rows"]["ours"]["hpos_m"]["rms"] < 6.0


@pytest.fixture(scope="module")
def arduplane(arduplane_replay):
    """``bench reallog``'s comparison of the one shared replay (tests/conftest.py), truth wind 9 m/s from 250°."""
    return compare(arduplane_replay[1], parse_wind("9@250"))


@pytest.mark.slow
def test_arduplane_cascade(arduplane):
    """The shared ArduPlane SITL flight (banks to 71°, 119°/s), issue 10's yardstick:
    before the manoeuvre reference and the bias changes 1.82 / 1.78 / 4.20°, wind 2.18 m/s;
    with them 1.41 / 1.42 / 3.16°, 1.56 m/s; with the residual's mean heading axes and the
    air-velocity direction noise 1.07 / 0.96 / 1.92°, 1.14 m/s; with the GPS tilt reference
    0.71 / 0.61 / 1.56°, 1.06 m/s; with the air velocity's direction in the wind rows'
    noise measured 0.71 / 0.61 / 1.56°, 0.88 m/s; with the bias gain grown after pauses and
    the stages' PSDs with it 0.53 / 0.41 / 1.35°; with each correction mapped to body rates
    with the geometry that made its error 0.50 / 0.40 / 1.21°, 0.87 m/s; with the bias's
    slope with the IMU temperature learnt (SITL's die warms 25 -> 43.5 °C over the flight,
    while its gyro drift is a ramp in time: the slope follows it by correlation, see
    docs/estimator.md §3) 0.43 / 0.34 / 1.13°, 0.86 m/s; with each magnetometer reading
    fused against the attitude of its own instant, 55 ms before the RAW_IMU that carries it
    (ArduPilot's 10 Hz compass mean, mavekf/decode/mag_age.py) 0.38 / 0.33 / 0.83°,
    0.84 m/s; with each IMU sample stamped before ArduPilot's 20 Hz INS low-pass
    (mavekf/decode/imu_delay.py) and the estimate carried forward again 0.34 / 0.32 /
    0.82°, 0.84 m/s. Bounds ~15 % above."""
    ours = arduplane["rows"]["ours"]
    assert ours["roll_deg"]["rms"] < 0.40 and ours["pitch_deg"]["rms"] < 0.37
    assert ours["yaw_deg"]["rms"] < 0.95 and ours["wind_vec_mps"]["rms"] < 0.97


@pytest.mark.slow
def test_arduplane_altitude_through_the_doublets(arduplane_replay):
    """The FBWA doublets at the end of the flight (−6 → +11 m/s of climb in 0.6 s at 719 s,
    ~3 g): with a constant-velocity climb the altitude stage fell behind baro and GPS,
    gated both and was reset at 720 s (0.39 m RMS, 12.8 m max against SIM_STATE); driven
    by the accelerometer's vertical acceleration 0.13 m RMS, 1.1 m max, no reset (EKF3
    0.23 m, the raw baro altitude 0.16 m)."""
    summary, rec = arduplane_replay
    assert summary["resets"].get("altitude", 0) == 0, summary["resets"]
    es = error_series(rec, "truth")["alt_m"]
    t, e = np.asarray(es.time_s), np.asarray(es.error)
    keep = (t >= t[0] + 0.2 * (t[-1] - t[0])) & np.isfinite(e)  # bench reallog's first 20 % excluded
    e = e[keep]
    assert e.size > 10000
    assert np.sqrt(np.mean(e**2)) < 0.16 and np.abs(e).max() < 1.5


@pytest.mark.slow
def test_arduplane_cascade_at_least_as_good_as_dcm(arduplane):
    """Issue 10's target: 0.34 / 0.32 / 0.82° against DCM's 0.43 / 0.47 / 1.08°, wind 0.84 m/s."""
    ours, dcm = arduplane["rows"]["ours"], arduplane["rows"]["autopilot2"]
    for q in ("roll_deg", "pitch_deg", "yaw_deg"):
        assert ours[q]["rms"] <= dcm[q]["rms"], q
    assert ours["wind_vec_mps"]["rms"] <= 1.0
