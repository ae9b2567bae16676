"""Dead-reckoning without GPS: the wind's gust part (what the filter tracked
when the fixes stopped) decays towards the mean wind over L/Va (first-order
Gauss-Markov gust), instead of being frozen for the whole outage."""

import math

from mavekf.estimation.cascade import CascadedEKF
from mavekf.estimation.settings import EstimatorConfig

from .synthetic import make_flight

B0 = (0.20, 0.01, 0.43)


def _cfg(gust_length_m):
    c = EstimatorConfig()
    c.magnetics.declination_deg = math.degrees(math.atan2(B0[1], B0[0]))
    c.magnetics.inclination_deg = math.degrees(math.atan2(B0[2], math.hypot(B0[0], B0[1])))
    c.navigation.gust_length_m = gust_length_m
    return c


def _wind_error_after_outage(gust_length_m, wind=(3.0, -2.0)):
    fl = make_flight(wind=wind)
    ekf = CascadedEKF(_cfg(gust_length_m))
    t_out, kicked = 100.0, False
    for kind, s in fl.events():
        if kind == "imu":
            ekf.update_imu(s)
            if not kicked and s.time_s > t_out + 5.0:
                assert not ekf.navc.gps_ok and ekf.nav.initialised
                ekf.nav.x[4] += 3.0  # the gust of the moment, 3 m/s off the mean
                kicked = True
            if s.time_s > t_out + 45.0:
                break
        elif kind == "pressure":
            ekf.update_pressure(s)
        elif s.time_s < t_out:  # GPS fixes stop at t_out
            ekf.update_gps(s)
    assert kicked
    return math.hypot(ekf.nav.x[4] - wind[0], ekf.nav.x[5] - wind[1])


def test_gust_decays_to_the_mean_wind_without_gps():
    assert _wind_error_after_outage(200.0) < 1.0  # 40 s ≈ 3 L/Va: e^-3 of 3 m/s, plus the mean's error


def test_without_the_gust_model_the_gust_is_frozen():
    assert _wind_error_after_outage(0.0) > 2.0
