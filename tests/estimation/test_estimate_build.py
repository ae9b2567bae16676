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
