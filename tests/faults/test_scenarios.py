"""One test per fault scenario of issue 6: the expected behaviour (rejected,
counted, flagged, recovered), and the benchmark's own pass rule where it has
one (``mavekf bench faults``: 60 m at the end of a 60 s GPS outage, 5 m
through a GPS glitch, 3° of yaw through a magnetometer disturbance); other
bounds sit within ~1.5x of the figure measured on these flights, so that a
regression fails.

Three real flights of ``mavekf-sitl`` (subprocesses, two at a time) are
replayed through the production reader → decoder → pipeline → CascadedEKF:
``nav`` (link damage, GPS glitch, two 60 s GPS outages, IMU dropout, accel
saturation, reboot, spaced so each has settled before the next), ``mag``
(a 30° magnetometer disturbance) and ``temp`` (a 40 °C avionics temperature
ramp), through the same runner and errors as the benchmark. A test marked
``xfail`` (strict) states a target the estimator misses today, with the
measured figure; it runs, and fails once the estimator meets the target, so
the marker must then go.
"""

from __future__ import annotations

import math
from concurrent.futures import ProcessPoolExecutor

import numpy as np
import pytest

from flights import FLIGHTS, counts_at, events_between, fly, increase, max_err, window

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def flights():
    with ProcessPoolExecutor(max_workers=2) as pool:
        out = {f["name"]: f for f in pool.map(fly, FLIGHTS)}
    for f in out.values():
        assert f["sim"]["returncode"] == 0, f["sim"]["stderr"]
    return out


def _never_fatal(f):
    assert f["crash"] is None
    assert f["pipe_errors"] == {}  # no exception caught inside the pipeline either
    assert f["publish_errors"] == 0 and f["nonfinite_published"] == 0
    assert f["nonfinite_claimed_valid"] == 0, f["examples"]


def _outputs_continue(f, a, b, min_rate_hz=25.0):
    n = int(window(f, a, b).sum())
    assert n >= min_rate_hz * (b - a), f"only {n} estimates in [{a}, {b}] s"


def _attitude_ok(f, a, b, bound_deg=3.0):
    for k in ("roll_deg", "pitch_deg"):
        assert max_err(f, k, a, b) < bound_deg, (k, a, b, max_err(f, k, a, b))


def test_every_flight_survives_without_nan(flights):
    for f in flights.values():
        _never_fatal(f)


def test_corrupted_bytes_rejected_counted_never_fatal(flights):
    f = flights["nav"]  # 1 % of bytes flipped in [55, 70] s
    assert f["tlog"]["bad_packets"] > 100 and f["tlog"]["bytes_skipped"] > 1000
    _never_fatal(f)
    _outputs_continue(f, 55, 70)  # fewer IMU samples get through, outputs keep coming
    _attitude_ok(f, 55, 75)
    assert max_err(f, "hpos_m", 55, 75) < 5.0  # the benchmark's position floor (2.5 m measured)


def test_duplicated_and_reordered_packets_dropped_and_counted(flights):
    f = flights["nav"]  # bursts of duplicated / swapped packets in [55, 70] s
    rej = f["decoder_rejected"]
    assert rej.get("RAW_IMU.duplicate", 0) > 20 and rej.get("RAW_IMU.reordered", 0) > 5
    # none reached the filter as a backwards time step
    assert counts_at(f, 75)[0].get("imu_dt", 0) == 0
    _attitude_ok(f, 55, 75)


def test_gps_glitch_rejected_counted_heading_held_accepted_again(flights):
    f = flights["nav"]  # position +50 m for [80, 85] s
    assert increase(f, "gps_north", 79, 82) + increase(f, "gps_east", 79, 82) >= 4  # gated and counted
    assert max_err(f, "hpos_m", 80, 81.5) < 5.0  # the first fixes of the jump do not move the estimate
    assert max_err(f, "yaw_deg", 80, 90) < max_err(f, "yaw_deg", 40, 80) + 2.0  # heading held
    # accepted again once consistent: fused, no more rejections, position back
    assert increase(f, "gps_north", 92, 99) + increase(f, "gps_east", 92, 99) == 0
    assert f["flags"][window(f, 92, 99)][:, 0].all()
    assert max_err(f, "hpos_m", 92, 99) < 5.0  # 2.4 m measured


def test_gps_glitch_never_adopted(flights):
    f = flights["nav"]
    # the benchmark's rule: within 5 m for the whole 5 s and after it (until the outage at 100 s)
    assert max_err(f, "hpos_m", 80, 100) <= 5.0


def _outage(f, a, b, bound_m):
    # degraded state reported within the GPS timeout, GPS not claimed during the outage
    assert any("GPS lost" in e for e in events_between(f, a, a + 5)), events_between(f, a, a + 5)
    assert not f["flags"][window(f, a + 4, b)][:, 0].any()
    assert increase(f, "gps_nofix", a, b) > 200  # every no-fix message counted
    # dead reckoning: the navigation output goes on, and moves with the aircraft
    # (a frozen position would be ~60 s x 16 m/s = 960 m off at the end)
    _outputs_continue(f, a, b)
    lat = f["lat"][window(f, a + 4, b)]
    assert np.isfinite(lat).all() and np.ptp(lat) > 0
    assert max_err(f, "hpos_m", b - 1, b) < bound_m  # ~1.5x today's figure; the 60 m target: below
    # GPS back: fused and reported, converged, without a jump in attitude
    assert any("GPS fused" in e for e in events_between(f, b, b + 3))
    assert max_err(f, "hpos_m", b + 2, b + 10) < 6.0
    t = f["t"][1:]
    around = (t > b - 1) & (t < b + 5)
    for k in ("roll", "pitch"):
        step = np.degrees(np.abs(np.diff(f[k])))[around]
        assert np.nanmax(step) < 1.0, (k, np.nanmax(step))  # largest change between 50 Hz outputs
    _attitude_ok(f, b, b + 10)


def test_gps_outage_cruise_dead_reckons_and_reconverges(flights):
    _outage(flights["nav"], 100, 160, 120.0)  # 81 m at the end measured


def test_gps_outage_loiter_dead_reckons_and_reconverges(flights):
    _outage(flights["nav"], 200, 260, 200.0)  # 134 m at the end measured


@pytest.mark.xfail(strict=True, reason=(
    "the benchmark's 60 m at the end of a 60 s outage: this flight (seed 4) ends 81 m off in cruise and "
    "134 m in the loiter, with the simulator's 0.12 s GPS lag and receiver accuracy figures"))
def test_gps_outage_within_target(flights):
    f = flights["nav"]
    assert max_err(f, "hpos_m", 159, 160) <= 60.0 and max_err(f, "hpos_m", 259, 260) <= 60.0


def test_imu_dropout_no_nan_counted_and_recovered(flights):
    f = flights["nav"]  # no RAW_IMU for [280, 282] s
    assert increase(f, "imu_gap", 279, 284) >= 1  # the gap is seen and counted, never integrated
    assert window(f, 280.1, 281.9).sum() == 0  # nothing invented while there is no IMU
    _outputs_continue(f, 282.2, 290)
    _never_fatal(f)
    _attitude_ok(f, 282, 292)
    assert max_err(f, "hpos_m", 285, 292) < 7.5  # 5.2 m measured


def test_accel_saturation_no_nan_counted_and_recovered(flights):
    f = flights["nav"]  # strong gust + 25 g shock at 295 s: accelerometers clip
    rej = counts_at(f, 300)[0]
    assert rej.get("accel_saturated", 0) - counts_at(f, 294)[0].get("accel_saturated", 0) >= 1
    _outputs_continue(f, 295, 297)
    _never_fatal(f)
    _attitude_ok(f, 299, 310)


def test_reboot_detected_reinitialised_reported(flights):
    f = flights["nav"]  # autopilot silent [345, 348] s, then its clocks restart from 0
    ev = events_between(f, 345, 352)
    assert any("rebooted" in e for e in ev), ev
    assert any("estimator reset" in e for e in ev)
    assert any("attitude aligned" in e for e in ev) and any("navigation initialised" in e for e in ev)
    _outputs_continue(f, 348.5, 352)
    _never_fatal(f)
    assert max_err(f, "hpos_m", 350, 360) < 5.0  # 2.0 m measured
    _attitude_ok(f, 358, 370)


def test_mag_disturbance_gated_and_counted(flights):
    f = flights["mag"]  # field rotated 30° about body z for [70, 90] s
    assert increase(f, "mag_gated", 69, 72) > 5
    _never_fatal(f)
    assert max_err(f, "yaw_deg", 120, 200) < max(3.0, max_err(f, "yaw_deg", 40, 70) + 1.0)  # back to normal


def test_mag_disturbance_accepted_again(flights):
    f = flights["mag"]
    # the true field accepted again once it is back
    assert increase(f, "mag_gated", 95, 120) < increase(f, "mag_gated", 70, 90) / 4


def test_mag_disturbance_heading_held_within_target(flights):
    """The benchmark's rule: yaw within 3° during the disturbance and the 40 s after it, with the
    simulator's local field anomaly (+0.5° declination, +1.4° inclination, -4 % intensity) that the
    WMM does not know. 2.59° during and 2.68° after at ee1178e; missed by a hair (3.001°) before stage
    1's manoeuvre terms."""
    f = flights["mag"]
    during, after = max_err(f, "yaw_deg", 70, 90), max_err(f, "yaw_deg", 90, 130)
    assert during <= 3.0, during  # held by the gyro while the field is refused
    assert after <= 3.0, after    # and back on the true field


def test_temperature_swing_survived(flights):
    f = flights["temp"]  # avionics +40 °C over [0, 150] s
    _never_fatal(f)
    _outputs_continue(f, 10, 200, min_rate_hz=45.0)
    assert f["flags"][window(f, 10, 200)][:, 1].all()  # navigation kept throughout
    # ~1.5x the 4.8° / 4.6° / 8.2° measured with the bias's temperature slope learnt
    # (9.7° / 10.8° / 24.6° in the last 100 s with the integral alone)
    for k, bound in (("roll_deg", 7.5), ("pitch_deg", 7.0), ("yaw_deg", 12.5)):
        assert math.isfinite(max_err(f, k, 10, 200)) and max_err(f, k, 10, 200) < bound, (k, max_err(f, k, 10, 200))


def test_temperature_swing_attitude_held(flights):
    """Without temperature coefficients in the configuration the bias's slope with the
    die temperature is learnt from the integral's corrections: in the last 100 s of the
    40 °C ramp roll / pitch / yaw stay within 2.1° / 0.9° / 2.1°."""
    f = flights["temp"]
    _attitude_ok(f, 100, 200, bound_deg=3.0)
    assert max_err(f, "yaw_deg", 100, 200) < 5.0
