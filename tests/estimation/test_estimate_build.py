"""The cascade builds its Estimate positionally (speed): each field must come
from the state it names."""

from __future__ import annotations

import math

from mavekf.estimation.cascade import CascadedEKF
from mavekf.samples import Estimate, EstimatorHealth

from .synthetic import make_flight, run


def test_each_estimate_field_is_the_state_it_names():
    ekf = CascadedEKF()
    run(ekf, make_flight(duration_s=60.0))
    est = ekf.estimate
    assert isinstance(est, Estimate) and isinstance(est.health, EstimatorHealth)
    # built by tuple.__new__, which checks no count
    assert len(est) == len(Estimate._fields) and len(est.health) == len(EstimatorHealth._fields)
    att, hdg, nav, alt, navc = ekf.att, ekf.hdg, ekf.nav, ekf.alt, ekf.navc
    assert nav.initialised and hdg.initialised and alt.initialised
    t = ekf._t_imu
    assert est.time_s == t
    assert (est.roll_rad, est.pitch_rad, est.yaw_rad) == (att.phi, att.theta, hdg.psi)
    assert (est.roll_sd, est.pitch_sd, est.yaw_sd) == (math.sqrt(att.p11), math.sqrt(att.p22), math.sqrt(hdg.pp))
    sd = [math.sqrt(v) for v in nav.P.diagonal().tolist()]
    assert (est.north_m, est.east_m, est.groundspeed_mps, est.course_rad, est.wind_north_mps, est.wind_east_mps) == tuple(nav.x)
    assert (est.north_sd, est.east_sd, est.groundspeed_sd, est.course_sd, est.wind_north_sd, est.wind_east_sd) == tuple(sd)
    assert (est.lat_deg, est.lon_deg) == navc.frame.to_latlon(nav.x[0], nav.x[1])
    h, a, vz, dd = alt.at(t)
    assert (est.alt_m, est.alt_sd, est.climb_rate_mps, est.climb_rate_sd) == (h, math.sqrt(a), vz, math.sqrt(dd))
    assert (est.airspeed_mps, est.airspeed_sd) == (navc.airspeed(), navc.airspeed_sd())
    assert (est.p_rps, est.q_rps, est.r_rps) == (ekf._pf, ekf._qf, ekf._rf)
    hl = est.health
    assert hl.attitude_ok == att.healthy(ekf.sup.max_var) and hl.heading_ok == (hdg.pp < 0.1225)
    assert hl.gps_ok == navc.gps_current(t) and hl.navigation_ok == (nav.initialised and hl.gps_ok)
    assert hl.mag_used == (ekf.headc.source == "mag") and hl.airspeed_measured == ekf.fe.airspeed_measured
    assert (hl.attitude_test_ratio, hl.heading_test_ratio, hl.navigation_test_ratio) == (att.test_ratio, hdg.test_ratio, nav.test_ratio)
    assert hl.rejected == ekf._rejected_all() and hl.resets == ekf.resets
    # distinct values where a swap would go unnoticed otherwise
    assert len({est.north_m, est.east_m, est.groundspeed_mps, est.course_rad, est.wind_north_mps, est.wind_east_mps}) == 6


def test_the_lead_carries_attitude_and_position_by_their_rates():
    """``lead_estimate`` against the Euler kinematics integrated in small steps
    (constant body rates), and the position by the ground velocity."""
    import pytest

    from mavekf.estimation.estimate_lead import lead_estimate

    ekf = CascadedEKF()
    run(ekf, make_flight(duration_s=60.0))
    e = ekf.estimate._replace(roll_rad=0.9, pitch_rad=0.3, yaw_rad=3.1, p_rps=1.5, q_rps=0.4, r_rps=-0.7,
                              groundspeed_mps=25.0, course_rad=2.0, climb_rate_mps=3.0)
    dt = 0.0113
    led = lead_estimate(e, dt)
    phi, theta, psi = e.roll_rad, e.pitch_rad, e.yaw_rad
    n = 1000
    for _ in range(n):
        sf, cf, tt, ct = math.sin(phi), math.cos(phi), math.tan(theta), math.cos(theta)
        u = e.q_rps * sf + e.r_rps * cf
        phi, theta, psi = (phi + (e.p_rps + u * tt) * dt / n, theta + (e.q_rps * cf - e.r_rps * sf) * dt / n,
                           psi + u / ct * dt / n)
    assert led.time_s == e.time_s + dt
    # first order over 11 ms: within 1e-4 rad of the integral (the rates move 0.02 rad)
    assert led.roll_rad == pytest.approx(phi, abs=1e-4) and led.pitch_rad == pytest.approx(theta, abs=1e-4)
    assert math.remainder(led.yaw_rad - psi, 2 * math.pi) == pytest.approx(0.0, abs=1e-4)  # wrapped through ±180°
    assert abs(led.yaw_rad) <= math.pi
    dn, de = 25.0 * math.cos(2.0) * dt, 25.0 * math.sin(2.0) * dt
    assert (led.north_m - e.north_m, led.east_m - e.east_m) == pytest.approx((dn, de), abs=1e-9)
    assert led.alt_m - e.alt_m == pytest.approx(3.0 * dt)
    m_per_deg = 6371008.8 * math.pi / 180.0
    assert (led.lat_deg - e.lat_deg) * m_per_deg == pytest.approx(dn, abs=1e-6)
    assert (led.lon_deg - e.lon_deg) * m_per_deg * math.cos(math.radians(e.lat_deg)) == pytest.approx(de, abs=1e-6)
    assert (led.roll_sd, led.p_rps, led.wind_north_mps) == (e.roll_sd, e.p_rps, e.wind_north_mps)
