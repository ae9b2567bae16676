"""Successive loop closure ([BM] ch. 6) on the true state.

Inner loops: roll -> elevon (aileron part), pitch -> elevon (elevator part)
with an integrator that finds the trim; outer loops: course -> roll command
(PI + turn feed-forward), altitude -> climb-rate command (P, limited) ->
pitch command (PI + flight-path feed-forward), airspeed -> throttle (PI +
climb feed-forward). The autopilot flies on truth: its own AHRS is assumed
good, which is also what ATTITUDE (= truth, as ArduPilot SITL with
AHRS_EKF_TYPE=10) reports.
"""

from __future__ import annotations

import math

from .mission import wrap_pi
from .parameters import AutopilotGains


def _sat(v, lo, hi):
    return lo if v < lo else (hi if v > hi else v)


class Autopilot:
    def __init__(self, g: AutopilotGains, de_trim: float, thr_trim: float, theta_trim: float, elevon_max: float,
                 climb_thr_ff: float):
        self.g = g
        self.de_trim, self.thr_trim, self.theta_trim = de_trim, thr_trim, theta_trim
        self.emax = elevon_max
        self.i_course = 0.0
        self.i_pitch = 0.0
        self.i_climb = 0.0
        self.i_speed = 0.0
        self.climb_thr_ff = climb_thr_ff
        self.theta_c = theta_trim
        self.phi_c = 0.0
        self.hdot_c = 0.0

    def control(self, dt, phi, theta, p, q, r, chi, chi_c, roll_ff, h, hdot, h_c, max_climb, max_sink, va, va_c):
        g = self.g
        # lateral
        e_chi = wrap_pi(chi_c - chi)
        phi_c = roll_ff + g.kp_course * e_chi + g.ki_course * self.i_course
        if abs(phi_c) < g.max_bank and abs(e_chi) < 0.35:
            self.i_course += e_chi * dt
        phi_c = _sat(phi_c, -g.max_bank, g.max_bank)
        # slew limits keep command steps (phase changes) from kicking the airframe
        phi_c = self.phi_c = _sat(phi_c, self.phi_c - g.roll_slew * dt, self.phi_c + g.roll_slew * dt)
        da = _sat(g.kp_roll * (phi_c - phi) - g.kd_roll * p, -self.emax, self.emax)
        # longitudinal
        hdot_c = _sat(g.kp_alt * (h_c - h), -max_sink, max_climb)
        hdot_c = self.hdot_c = _sat(hdot_c, self.hdot_c - g.climb_accel * dt, self.hdot_c + g.climb_accel * dt)
        e_hd = hdot_c - hdot
        gamma_ff = math.asin(_sat(hdot_c / max(va, 5.0), -0.5, 0.5))
        theta_c = self.theta_trim + gamma_ff + g.kp_climb * e_hd + g.ki_climb * self.i_climb
        if abs(theta_c) < g.max_pitch:
            self.i_climb = _sat(self.i_climb + e_hd * dt, -10.0, 10.0)
        if va < g.min_airspeed:  # stall protection (as TECS does): trade height for speed
            theta_c -= g.k_underspeed * (g.min_airspeed - va)
        theta_c = _sat(theta_c, -g.max_pitch, g.max_pitch)
        theta_c = self.theta_c = _sat(theta_c, self.theta_c - g.pitch_slew * dt, self.theta_c + g.pitch_slew * dt)
        e_th = theta_c - theta
        self.i_pitch = _sat(self.i_pitch + e_th * dt, -0.5, 0.5)
        de = _sat(self.de_trim - g.kp_pitch * e_th + g.kd_pitch * q - g.ki_pitch * self.i_pitch, -self.emax, self.emax)
        e_v = va_c - va
        thr = self.thr_trim + self.climb_thr_ff * hdot_c + g.kp_speed * e_v + g.ki_speed * self.i_speed
        if 0.0 < thr < 1.0:
            self.i_speed = _sat(self.i_speed + e_v * dt, -20.0, 20.0)
        thr = _sat(thr, 0.0, 1.0)
        return de, da, thr, phi_c, theta_c
