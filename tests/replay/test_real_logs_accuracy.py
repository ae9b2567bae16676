"""Accuracy on the public logs of ../shared/data (README there), against
the reference each log carries. Bounds are the figures measured after each
fix with margin (the figures before the fix in each docstring), so a
regression of that fix fails here.

The logs are low-rate ground-station tlogs (RAW_IMU at 1-4 Hz): the gyro
alone cannot give a good attitude there, but the accelerometer and the
magnetometer must keep it sane.
"""

from __future__ import annotations

import pytest


def _rms(summary, ref, q):
    return summary["errors"][ref]["all"][q]["rms"]


@pytest.fixture(scope="module")
def vtol(public_replay):
    return public_replay("ArduPilot__UAVLogViewer__vtol.tlog")[0]


def test_vtol_attitude_vs_truth(vtol):
    """ArduPlane SITL quadplane, RAW_IMU at 3.9 Hz, SIMSTATE truth.

    Input discretisation (rectangle rule on 0.25 s gyro samples, no process
    noise for it) left roll 10.9°, pitch 10.6° RMS; with the trapezoid and
    the (|Δω|dt)²/12 process noise 3.4°, 4.1°; yaw 10.1° -> 6.8° (the
    magnetometer is no longer refused for the tilt error: 672 -> 45 gated).

    With ArduPilot's airspeed calibration (ARSPD_RATIO 1.9936 from the log's
    PARAM_VALUE, not ½ρV²) the airspeed matches the ground speed of this
    windless flight instead of reading ~7 % low, and yaw got worse, 7.7° ->
    14.8° RMS, all of it in the fast transition at 690-710 s: the Va·q, Va·r
    terms of the steady-flight accelerometer model on 0.25 s samples (issue
    10's manoeuvre compensation is the fix, not a wrong airspeed)."""
    assert _rms(vtol, "truth", "roll_deg") < 5.5
    assert _rms(vtol, "truth", "pitch_deg") < 6.5
    assert _rms(vtol, "truth", "yaw_deg") < 18.0


@pytest.mark.slow
def test_one_hz_copter_stays_sane(public_replay):
    """Real ArduCopter 4.1, RAW_IMU at ~1 Hz, vs the autopilot's ATTITUDE.

    Before the discretisation fix: roll 64.7°, pitch 25.9°, yaw 83.7° and 33
    attitude resets; after: ~5°, ~9°, ~12°, ≤ 2 attitude resets."""
    s, _ = public_replay("brunoolivieri__mavlink-logs__20211202-132614.tlog")
    assert _rms(s, "autopilot", "roll_deg") < 10.0
    assert _rms(s, "autopilot", "pitch_deg") < 15.0
    assert _rms(s, "autopilot", "yaw_deg") < 25.0
    assert s["resets"].get("attitude", 0) <= 5


def test_heading_before_b0_is_known_southern_hemisphere(public_replay):
    """ArduPlane on the bench, no GPS fix ever: B0 stays the default (+60°
    inclination) while the real field points up (~-66°). With the default
    vertical component the joint gate refused 813 of 813 samples and yaw
    was 8.6-8.8° RMS vs ATTITUDE; with the levelled measured field (only the
    declination from B0) none is refused and yaw is ~5.9° (the cascade; the
    INS, the default for this 4 Hz stream, 9.1°: docs/RESULTS.md)."""
    s, _ = public_replay("MarcusUWA__EAICS__flight.tlog", "cascade")
    assert s["rejected"]["estimator"].get("mag_gated", 0) < 50
    assert _rms(s, "autopilot", "yaw_deg") < 7.5


def test_vtol_navigation_through_hover_and_transition(vtol):
    """The quadplane hovers (pitot reads prop wash, ~4 m/s) then transitions:
    the wind triangle (no sideslip, air velocity along the nose) fused in the
    hover made a 6 m/s wind out of nothing, GPS was gated for 10 s and the
    position ran 270 m off (hpos 42.9 m RMS, a navigation reset); with the
    rows only at a flying airspeed: 4.3 m, no reset."""
    assert _rms(vtol, "truth", "hpos_m") < 12.0
    assert vtol["resets"].get("navigation", 0) == 0


@pytest.mark.slow
def test_dataflash_copter_49hz_and_its_crash(public_replay):
    """Real ArduCopter 3.3 DataFlash, IMU 49 Hz, vs the autopilot's ATT. The
    flight ends in a crash, the copter upside down (ATT roll ~180°).

    Before the crash (t < 236 s): with the discretisation variance at full
    weight at 49 Hz (vibration, not unresolved motion) pitch was 4.4° RMS;
    weighted by the motion bandwidth ~2.0° (roll ~1.9°). After the crash the
    accelerometer, gated, was only re-opened every 5 s and never let back in;
    now the attitude is re-aligned from it and ends upside down, like ATT:
    at the first expiry of the 5 s gate timer, since re-opening cannot pull
    a 180° error in (5.1 s after ATT settles inverted; 10.2 s when it
    re-opened first). With stage 1's GPS tilt reference (bb3a316) it was 7.1 s:
    the tumble left the state near upright, the impact's GPS residual inflated
    the accelerometer's noise so that its innovations passed the gate for 2 s,
    and the tilt reference (two horizontal rows: zero for an upright and an
    inverted attitude alike) held the state upright meanwhile. The
    supervisor's reach check (beyond_reach_time_s) re-aligns a state the
    accelerometer, a tilt sensor at rest, shows more than 20° off for 1 s,
    gated or not: 1.1 s (pre-crash roll/pitch 1.89/1.20° RMS)."""
    import math

    import numpy as np

    from mavekf.evaluation import EST_INDEX, error_series

    _, rec = public_replay("dronekit__dronekit-la-testdata__log171.bin", "cascade")
    E = rec.estimates()
    R = rec.reference_series("autopilot", ("roll_rad", "pitch_rad"))
    t_est = E[:, EST_INDEX["boot_time_s"]]
    errors = error_series(rec, "autopilot", only_valid=False)  # every estimate, claimed valid or not
    for q, bound in (("roll_deg", 3.0), ("pitch_deg", 3.0)):
        e = errors[q].error[errors[q].time_s < 236.0]
        assert math.sqrt(np.mean(e[np.isfinite(e)] ** 2)) < bound, q
    assert abs(math.degrees(E[-1, EST_INDEX["roll"]])) > 150.0
    upright_ours = t_est[np.abs(np.degrees(E[:, EST_INDEX["roll"]])) <= 150.0][-1]
    upright_ap = R[np.abs(np.degrees(R[:, 2])) <= 150.0][-1, 1]
    assert upright_ours - upright_ap < 2.5  # the 1 s reach check, not the 5 s gate timer


def test_log171_ins_in_flight_follows_the_autopilot(public_replay):
    """The real ArduCopter DataFlash log at 50 Hz, in flight (take-off at
    80 s to the crash at 236 s), against ArduCopter's own EKF (ATT). Its
    roll gyro is rough (sample noise σ_w 0.20 rad/s from its third
    differences, 100 times the ArduPlane SITL flight's): with the configured gyro noise the filter's
    gyro scales ran to their ±10 % clamp and its magnetometer offset to
    −11° through a pirouette, roll / pitch / yaw 2.26 / 1.49 / 6.99° RMS;
    with the noise measured from the rates' roughness
    (``InsConfig.rate_roughness_weight``) 1.68 / 1.52 / 3.89°, and 1.76 /
    1.38 / 3.89° in the vehicle's axes (AHRS_TRIM, the test below).
    ArduCopter's DCM (AHR2) differs from its EKF by 0.99 / 0.53 / 4.46° there."""
    import math

    import numpy as np

    from mavekf.evaluation import error_series

    _, rec = public_replay("dronekit__dronekit-la-testdata__log171.bin", "ins")
    errors = error_series(rec, "autopilot", pairing="nearest", clock="autopilot")
    rms = {}
    for q in ("roll_deg", "pitch_deg", "yaw_deg"):
        t, e = np.asarray(errors[q].time_s), np.asarray(errors[q].error)
        e = e[np.isfinite(e) & (t > 80.0) & (t < 236.0)]
        rms[q] = math.sqrt(np.mean(e ** 2))
    assert rms["roll_deg"] < 1.9 and rms["pitch_deg"] < 1.5 and rms["yaw_deg"] < 4.4, rms


@pytest.mark.parametrize("kind", ["ins", "cascade"])
def test_log171_on_the_ground_agrees_with_the_autopilot_in_the_vehicles_axes(public_replay, kind):
    """The copter's board sits rolled 1.18° on its frame (AHRS_TRIM_X 0.0205
    rad, PARM), and ArduCopter reports the frame's attitude. Before take-off
    (25-75 s) the board's roll from its accelerometer was 1.21° above ATT's
    for both estimators; turned by the trim (mavekf/decode/ahrs_trim.py),
    0.04° (pitch, trim 0.30°: INS 0.16 → −0.14°, cascade −0.03 → −0.33°)."""
    import numpy as np

    from mavekf.evaluation import error_series

    _, rec = public_replay("dronekit__dronekit-la-testdata__log171.bin", kind)
    errors = error_series(rec, "autopilot", pairing="nearest", clock="autopilot")
    mean = {}
    for q in ("roll_deg", "pitch_deg"):
        t, e = np.asarray(errors[q].time_s), np.asarray(errors[q].error)
        mean[q] = float(np.mean(e[np.isfinite(e) & (t > 25.0) & (t < 75.0)]))
    assert abs(mean["roll_deg"]) < 0.25 and abs(mean["pitch_deg"]) < 0.45, mean
