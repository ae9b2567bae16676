"""The mission is flown: 600 m reached and held, orbit radius holds, every
phase occurs, no stall or spin, with the default wind and turbulence."""

import math

import pytest

from sitl.mission import CLIMB, CRUISE, DESCENT, LOITER, schedule
from sitl.parameters import MissionParams, SimParams, WindParams
from sitl.simulation import Simulation


@pytest.fixture(scope="module")
def flight():
    sim = Simulation(SimParams(), seed=3, duration=300.0)
    rows = []
    centre = None
    while not sim.done:
        sim.step()
        T = sim.truth
        if T.phase == LOITER and centre is None:
            centre = sim.guidance.centre
        if sim.t_us % 100000 == 0:
            rows.append((T.t, T.phase, T.h, T.va, T.alpha, T.roll, T.pitch, T.p, T.q, T.r, T.pn, T.pe, T.beta))
    return sim, rows, centre


def test_schedule_compresses_but_keeps_every_phase():
    for d in (120.0, 300.0, 1200.0):
        s = schedule(MissionParams(), d)
        assert [p for p, _, _ in s] == [CLIMB, CRUISE, LOITER, DESCENT]
        assert s[0][1] == 0.0 and s[-1][2] == pytest.approx(d)
        assert all(b > a for _, a, b in s)
    s = schedule(MissionParams(), 1200.0)
    assert [round(x) for _, x, _ in s] == [0, 120, 552, 984]


def test_every_phase_occurs_in_order(flight):
    _, rows, _ = flight
    seen = []
    for r in rows:
        if not seen or seen[-1] != r[1]:
            seen.append(r[1])
    assert seen == [CLIMB, CRUISE, LOITER, DESCENT]


def test_climbs_to_600_and_holds(flight):
    _, rows, _ = flight
    assert rows[0][2] == pytest.approx(500.0, abs=2.0)
    held = [r[2] for r in rows if r[1] in (CRUISE, LOITER) and r[0] > 70.0]
    assert max(r[2] for r in rows) > 595.0
    assert all(abs(h - 600.0) < 10.0 for h in held), (min(held), max(held))
    assert abs(sum(held) / len(held) - 600.0) < 3.0
    desc = [r[2] for r in rows if r[1] == DESCENT]
    assert desc[-1] < desc[0] - 20.0  # it does descend


def test_orbit_radius_holds(flight):
    sim, rows, centre = flight
    t_loiter = sim.guidance.sched[2][1]
    cn, ce = centre
    d = [math.hypot(r[10] - cn, r[11] - ce) for r in rows if r[1] == LOITER and r[0] > t_loiter + 30.0]
    assert len(d) > 300
    mean = sum(d) / len(d)
    assert abs(mean - 200.0) < 15.0, mean
    assert max(abs(x - 200.0) for x in d) < 40.0


def test_no_stall_no_spin(flight):
    sim, rows, _ = flight
    a0 = sim.p.aircraft.stall_alpha0
    assert max(r[4] for r in rows) < a0 - math.radians(4)
    assert min(r[3] for r in rows) > 11.0 and max(r[3] for r in rows) < 22.0
    assert max(abs(r[5]) for r in rows) < math.radians(40)
    assert max(abs(r[6]) for r in rows) < math.radians(20)
    assert max(max(abs(r[7]), abs(r[8]), abs(r[9])) for r in rows) < 1.0
    assert max(abs(r[12]) for r in rows) < math.radians(15)


def test_atmosphere_and_temperatures(flight):
    sim, _, _ = flight
    atm = sim.atm
    # ISA lapse: -6.5 K per km; standard sea-level pressure
    assert atm.temperature_k(1000.0, 0.0) - atm.temperature_k(0.0, 0.0) == pytest.approx(-6.5)
    assert atm.pressure(0.0, 0.0) == pytest.approx(101325.0)
    assert atm.pressure(500.0, 0.0) == pytest.approx(95461.0, abs=5.0)  # ICAO table
    # air warms with time (diurnal), die sits above ambient
    T = sim.truth
    assert atm.temperature_k(600.0, 3600.0) - atm.temperature_k(600.0, 0.0) == pytest.approx(2.0)
    assert T.die_c - T.air_c == pytest.approx(sim.p.sensors.imu_self_heating_c, abs=2.0)


def test_specific_force_is_what_the_accelerometer_should_see():
    """d(v_ned)/dt = R_b^n f + [0, 0, g]: the truth's specific force has the
    accelerometer's sign (level flight f_z ≈ -g) and is consistent with the motion."""
    # no turbulence: Dryden's w gust has a white-noise derivative, so the force jumps every step
    sim = Simulation(SimParams(wind=WindParams(turbulence="none")), seed=2, duration=40.0)
    prev = None
    worst = 0.0
    fz = []
    while not sim.done:
        sim.step()
        T = sim.truth
        q0, q1, q2, q3 = T.quat
        R = [[q0*q0+q1*q1-q2*q2-q3*q3, 2*(q1*q2-q0*q3), 2*(q1*q3+q0*q2)],
             [2*(q1*q2+q0*q3), q0*q0-q1*q1+q2*q2-q3*q3, 2*(q2*q3-q0*q1)],
             [2*(q1*q3-q0*q2), 2*(q2*q3+q0*q1), q0*q0-q1*q1-q2*q2+q3*q3]]
        a = [sum(R[i][k] * T.sf[k] for k in range(3)) for i in range(3)]
        a[2] += 9.80665
        if prev is not None:
            pa, pv = prev
            fd = [(T.vn - pv[0]) / sim.dt, (T.ve - pv[1]) / sim.dt, (T.vd - pv[2]) / sim.dt]
            mid = [(x + y) / 2 for x, y in zip(a, pa)]
            worst = max(worst, max(abs(x - y) for x, y in zip(fd, mid)))
        prev = (a, (T.vn, T.ve, T.vd))
        fz.append(T.sf[2])
    assert worst < 0.05
    assert sum(fz) / len(fz) == pytest.approx(-9.8, abs=0.3)
