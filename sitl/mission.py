"""The paper's mission as a fixed schedule plus [BM] ch. 10 path following.

Schedule for a flight of D seconds (``MissionParams``):
climb [0, Tc) with Tc = max(climb_min_s, climb_fraction D); the remaining
R = D - Tc is split into cruise (cruise_share R), loiter (loiter_share R)
and descent (the rest). Default D = 1200 s: climb 0-120 s, cruise
120-552 s, loiter 552-984 s, descent 984-1200 s. A short D compresses every
phase, so a 120 s run still has all four.

Guidance: climb and descent fly a straight line along the current course;
cruise flies a square of right-hand legs (leg length = cruise distance / 4,
300-2500 m); loiter orbits a centre placed ``loiter_radius`` to the right of
the aircraft at loiter entry. Straight lines: χc = χq - χ∞ (2/π) atan(k e_py)
([BM] eq 10.8); orbit: χc = γ + λ(π/2 + atan(k (d - R)/R)) ([BM] eq 10.13),
with a coordinated-turn roll feed-forward atan(Vg²/(g R)).
"""

from __future__ import annotations

import math

from .parameters import G0, AutopilotGains, MissionParams

CLIMB, CRUISE, LOITER, DESCENT = 0, 1, 2, 3
PHASE_NAMES = ("climb", "cruise", "loiter", "descent")


def wrap_pi(a: float) -> float:
    return (a + math.pi) % (2.0 * math.pi) - math.pi


def schedule(m: MissionParams, duration: float | None = None) -> list:
    """[(phase, start_s, end_s)] for a flight of ``duration`` seconds."""
    d = m.duration_s if duration is None else duration
    tc = min(d, max(m.climb_min_s, m.climb_fraction * d))
    r = d - tc
    t1 = tc + m.cruise_share * r
    t2 = t1 + m.loiter_share * r
    return [(CLIMB, 0.0, tc), (CRUISE, tc, t1), (LOITER, t1, t2), (DESCENT, t2, d)]


class Guidance:
    def __init__(self, m: MissionParams, gains: AutopilotGains, duration: float):
        self.m, self.k = m, gains
        self.sched = schedule(m, duration)
        self.phase = -1
        self.line = None  # (n0, e0, chi)
        self.legs = []
        self.leg_i = 0
        self.centre = None
        tc = self.sched[0][2]
        self.climb_rate = min(m.max_climb_rate, max(0.5, 1.25 * (m.cruise_alt_m - m.start_alt_m) / max(tc, 1.0)))
        td = self.sched[3][2] - self.sched[3][1]
        self.sink_rate = min(m.max_sink_rate, max(0.5, 1.25 * (m.cruise_alt_m - m.end_alt_m) / max(td, 1.0)))

    def phase_at(self, t: float) -> int:
        for ph, _a, b in self.sched:
            if t < b:
                return ph
        return DESCENT

    def _enter(self, ph, t, n, e, chi, va):
        m = self.m
        self.phase = ph
        if ph in (CLIMB, DESCENT):
            self.line = (n, e, chi if ph == DESCENT or t > 0 else math.radians(m.start_course_deg))
        elif ph == CRUISE:
            dur = self.sched[1][2] - self.sched[1][1]
            leg = min(2500.0, max(300.0, va * dur / 4.0))
            self.legs = []
            pn, pe, c = n, e, chi
            for _ in range(4):
                self.legs.append((pn, pe, c, leg))
                pn, pe = pn + leg * math.cos(c), pe + leg * math.sin(c)
                c = wrap_pi(c + math.pi / 2)
            self.leg_i = 0
        elif ph == LOITER:
            lam = 1.0 if m.loiter_clockwise else -1.0
            self.centre = (n + m.loiter_radius * math.cos(chi + lam * math.pi / 2),
                           e + m.loiter_radius * math.sin(chi + lam * math.pi / 2))

    def command(self, t, n, e, h, chi, vg, va):
        """Returns (phase, course_cmd, roll_ff, alt_cmd, max_climb, max_sink, airspeed_cmd)."""
        m, k = self.m, self.k
        ph = self.phase_at(t)
        if ph != self.phase:
            self._enter(ph, t, n, e, chi, va)
        ff = 0.0
        if ph == LOITER:
            cn, ce = self.centre
            lam = 1.0 if m.loiter_clockwise else -1.0
            d = math.hypot(n - cn, e - ce)
            gam = math.atan2(e - ce, n - cn)
            r = m.loiter_radius
            chi_c = gam + lam * (math.pi / 2 + math.atan(k.orbit_k * (d - r) / r))
            ff = lam * math.atan(vg * vg / (G0 * r))
        else:
            if ph == CRUISE:
                n0, e0, cq, leg = self.legs[self.leg_i % 4]
                # past the end of the leg (half-plane test) -> next leg
                along = (n - n0) * math.cos(cq) + (e - e0) * math.sin(cq)
                # no new leg (a 90° turn) in the last 20 s: the loiter starts from straight flight
                if along > leg and t < self.sched[1][2] - 20.0:
                    self.leg_i += 1
                    n0, e0, cq, leg = self.legs[self.leg_i % 4]
            else:
                n0, e0, cq = self.line
            epy = -math.sin(cq) * (n - n0) + math.cos(cq) * (e - e0)
            chi_c = cq - k.path_chi_inf * (2.0 / math.pi) * math.atan(k.path_k * epy)
        chi_c = chi + wrap_pi(chi_c - chi)
        if ph == CLIMB:
            alt = m.cruise_alt_m
        elif ph == DESCENT:
            alt = m.end_alt_m
        else:
            alt = m.cruise_alt_m
        return ph, chi_c, ff, alt, self.climb_rate, self.sink_rate, m.airspeed
