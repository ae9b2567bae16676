"""The fault scenarios and their pass rules (issue 6).

Mission length for every scenario: with sitl's schedule (climb max(50 s,
10 %), then cruise 40 %, loiter 40 %, descent 20 % of the rest) a 400 s
flight is climb 0-50 s, cruise 50-190 s, loiter 190-330 s, descent
330-400 s. The phase at each fault is checked from the log's own phase
labels and reported (``phase_at_start``).

Every scenario must: recover within ``RECOVERY_TARGET_S`` after the fault
(each error back within max(floor, 3 × the no-fault RMS of the same
seconds)), crash nowhere, publish nothing non-finite. Some have a
:class:`Target` of their own on top (60 m at the end of a GPS outage, 5 m
through a GPS glitch, 3° of yaw through a magnetometer disturbance).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Optional

DURATION_S = 400.0
AFTER_S = 40.0
"""Seconds after the fault's end in which errors and recovery are measured."""
RECOVERY_TARGET_S = 10.0
START_TRANSIENT_S = 40.0
"""The start-up transient (alignment, first fixes) is nobody's fault: windows start here at the earliest."""
QUANTITIES = ("roll_deg", "pitch_deg", "yaw_deg", "hpos_m")
"""What the table reports; a :class:`Target` may name any quantity of :mod:`mavekf.evaluation`."""
FLOOR = {"roll_deg": 2.0, "pitch_deg": 2.0, "yaw_deg": 3.0, "hpos_m": 5.0}
"""Recovery thresholds: max(floor, ``BASELINE_K`` × the no-fault RMS)."""
BASELINE_K = 3.0


@dataclass(frozen=True)
class Target:
    """A scenario's own figure and bound: ``quantity`` ≤ ``bound`` in the
    last second of the fault (``where="end"``), at every sample during it
    and the after-window (``where="throughout"``), or as the RMS over the
    after-window (``where="after_rms"``: a fault that stays, carried on)."""

    quantity: str
    bound: float
    where: str = "throughout"

    @property
    def unit(self) -> str:
        return "°" if self.quantity.endswith("_deg") else (" m" if self.quantity.endswith("_m") else " m/s")

    def describe(self) -> str:
        what = {"hpos_m": "horizontal error", "yaw_deg": "yaw error", "wind_mps": "wind error"}.get(self.quantity, self.quantity)
        when = {"end": "at the fault's end", "after_rms": "RMS after the fault (from its detection deadline)"}.get(self.where, "during and after")
        return f"{what} {when} ≤ {self.bound:g}{self.unit}"


OUTAGE_TARGET = Target("hpos_m", 60.0, "end")
GLITCH_TARGET = Target("hpos_m", 5.0, "throughout")
MAG_TARGET = Target("yaw_deg", 3.0, "throughout")
PITOT_TARGET = Target("wind_mps", 2.5, "after_rms")
"""Wind carried on with the pitot dropped (a filter that keeps fusing it: ~6 m/s)."""


@dataclass(frozen=True)
class Scenario:
    name: str
    faults: tuple
    """``--fault`` switches for mavekf-sitl (NAME@START+DURATION[:VALUE])."""
    start_s: float
    end_s: float
    """The fault window on the flight's time line, s."""
    phase: str
    """The flight phase the fault is meant to hit."""
    description: str
    after_s: float = AFTER_S
    relative_thresholds: bool = True
    """False: recovery thresholds are the absolute floors only (for a fault
    present from take-off, whose "baseline" would already carry it)."""
    target: Optional[Target] = None
    expect_event: str = ""
    """An event containing this text must come between the fault's start and
    the end of the after-window (the fault was detected and reported)."""
    dropped_flag: str = ""
    """This health flag (:data:`mavekf.evaluation.EST_FIELDS`) must be false
    from ``detect_within_s`` after the fault's end to the end of the
    after-window (the faulty input was dropped and stays dropped)."""
    detect_within_s: float = 20.0
    """``expect_event`` must come by the fault's end plus this; an
    ``after_rms`` target is measured from then on."""


def scenario(name, fault, start, dur, phase, desc, value=None, after_s=AFTER_S, relative=True, target=None,
             expect_event="", dropped_flag="", detect_within_s=20.0) -> Scenario:
    """One fault switch ``fault@start+dur[:value]`` as a :class:`Scenario`."""
    spec = f"{fault}@{start:g}+{dur:g}" + (f":{value:g}" if value is not None else "")
    return Scenario(name, (spec,), start, start + dur, phase, desc, after_s, relative, target, expect_event, dropped_flag,
                    detect_within_s)


SCENARIOS = {s.name: s for s in (
    scenario("gps_outage_cruise", "gps_outage", 110, 60, "cruise", "GPS reports no fix for 60 s on a cruise leg",
             target=OUTAGE_TARGET),
    scenario("gps_outage_loiter", "gps_outage", 230, 60, "loiter", "GPS reports no fix for 60 s in the loiter orbit",
             target=OUTAGE_TARGET),
    scenario("gps_glitch", "gps_jump", 130, 5, "cruise", "GPS position jumps 50 m for 5 s, then returns", 50,
             target=GLITCH_TARGET),
    scenario("mag_disturbance", "mag_disturbance", 130, 20, "cruise", "magnetic field rotated 30° about body z for 20 s",
             30, target=MAG_TARGET),
    scenario("imu_dropout", "imu_dropout", 130, 2, "cruise", "no IMU message for 2 s"),
    scenario("accel_saturation", "accel_saturation", 130, 2, "cruise",
             "strong vertical gust with a 25 g shock: accelerometers clip at ±16 g", 8),
    scenario("reboot", "reboot", 130, 3, "cruise", "autopilot silent 3 s, then its clocks restart from 0"),
    scenario("corrupt_bytes", "corrupt_bytes", 80, 120, "cruise", "1 % of link bytes flipped for 120 s", 0.01),
    scenario("duplicate_reorder", "duplicate_reorder", 80, 120, "cruise",
             "bursts of duplicated and pairwise swapped packets for 120 s", 0.02),
    scenario("temperature_swing", "temperature_swing", 0, 300, "all",
             "avionics temperature rises 40 °C over 300 s, then stays (recovery: the 40 s at the new temperature)", 40,
             relative=False),
    scenario("pitot_blockage", "pitot_blockage", 130, 30, "cruise",
             "the pitot blocks slowly: indicated airspeed 40 % low over 30 s, then stays (after: 60 s still blocked)",
             0.4, after_s=60.0, target=PITOT_TARGET, expect_event="airspeed sensor dropped",
             dropped_flag="airspeed_measured"),
)}
