"""Fault injection: ``--fault NAME[@START[+DURATION]][:VALUE]`` (combinable).

START and DURATION are seconds of flight time; VALUE is the fault's size.
Omitted parts take the defaults below (START as a fraction of the flight).
"""

from __future__ import annotations

from dataclasses import dataclass

# name: (default start as fraction of the flight, default duration s (None = to the end), default value, help)
FAULTS = {
    "gps_outage": (0.30, 60.0, 0.0, "GPS_RAW_INT reports fix_type 1 (NO_FIX), no position, for the window"),
    "gps_jump": (0.35, 5.0, 50.0, "GPS position offset by VALUE m (towards 045°) for the window, then returns"),
    "mag_disturbance": (0.40, 20.0, 30.0, "magnetic field rotated about body z: VALUE° heading offset (current spike at the wingtip)"),
    "imu_dropout": (0.45, 2.0, 0.0, "no RAW_IMU / SCALED_IMU2 for the window"),
    "accel_saturation": (0.50, 2.0, 8.0, "1-cos vertical gust of VALUE m/s over the window plus a 25 g, 0.2 s structural shock at its start: accels clip at ±16 g"),
    "reboot": (0.55, 3.0, 0.0, "autopilot silent for the window, then time_boot/time_usec restart from 0, sequence numbers from 0, stream rates back to defaults"),
    "corrupt_bytes": (0.0, None, 0.01, "each link byte flipped with probability VALUE (default 1 %) in the window (tlog framing stays intact)"),
    "duplicate_reorder": (0.0, None, 0.02, "with probability VALUE per packet a burst starts: next 6 packets duplicated or pairwise swapped"),
    "temperature_swing": (0.0, None, 40.0, "avionics (IMU/baro die) temperature rises linearly by VALUE °C over the window"),
    "pitot_blockage": (0.40, 30.0, 0.4, "the pitot blocks slowly (water, ice, an insect): the airspeed it indicates falls linearly to VALUE (fraction, default 40 %) low over the window, and stays"),
}


@dataclass(frozen=True)
class Fault:
    name: str
    start: float
    end: float
    value: float

    def active(self, t: float) -> bool:
        return self.start <= t < self.end

    def fraction(self, t: float) -> float:
        """0 at start, 1 at end (clipped)."""
        if self.end <= self.start:
            return 1.0
        return min(1.0, max(0.0, (t - self.start) / (self.end - self.start)))


def parse_fault(spec: str, duration: float) -> Fault:
    s = spec.strip()
    value = None
    if ":" in s:
        s, v = s.split(":", 1)
        try:
            value = float(v)
        except ValueError:
            raise ValueError(f"fault {spec!r}: value {v!r} is not a number") from None
    start = dur = None
    if "@" in s:
        s, w = s.split("@", 1)
        if "+" in w:
            w, d = w.split("+", 1)
            try:
                dur = float(d)
            except ValueError:
                raise ValueError(f"fault {spec!r}: duration {d!r} is not a number") from None
        try:
            start = float(w)
        except ValueError:
            raise ValueError(f"fault {spec!r}: start {w!r} is not a number") from None
    name = s.strip()
    if name not in FAULTS:
        raise ValueError(f"unknown fault {name!r}; known: {', '.join(FAULTS)}")
    f0, d0, v0, _ = FAULTS[name]
    if start is None:
        start = f0 * duration
    if dur is None:  # the default length, cut to the flight
        dur = (duration - start) if d0 is None else min(d0, max(0.0, duration - start))
    if dur < 0 or start < 0:
        raise ValueError(f"fault {spec!r}: negative start or duration")
    if start + dur > duration:
        raise ValueError(f"fault {spec!r}: its window {start:g}-{start + dur:g} s is outside the flight "
                         f"(--duration {duration:g} s)")
    return Fault(name, start, start + dur, v0 if value is None else value)


class FaultSet:
    def __init__(self, faults=()):
        self.faults = list(faults)

    def of(self, name: str) -> list:
        return [f for f in self.faults if f.name == name]

    def active(self, name: str, t: float):
        for f in self.faults:
            if f.name == name and f.start <= t < f.end:
                return f
        return None

    def __bool__(self):
        return bool(self.faults)


def help_text() -> str:
    lines = ["fault switches (--fault NAME[@START[+DURATION]][:VALUE], repeatable, combinable):"]
    for n, (f0, d0, v0, h) in FAULTS.items():
        dd = "to the end" if d0 is None else f"{d0:g} s"
        lines.append(f"  {n:18s} {h}; default start {f0:g}·duration, {dd}, value {v0:g}")
    lines.append("  e.g. --fault gps_outage@300+60 --fault gps_outage@700+60 --fault mag_disturbance@400+20")
    return "\n".join(lines)
