"""Supervision of the cascade's stages: when a stage is no longer believed,
and what is done about it. The stages fuse; this module decides.

* :class:`GateTimer` — a measurement refused at every update for longer
  than a stage's ``divergence_time_s`` means the state, not the sensor, is
  wrong: a short glitch (a GPS jump, a magnetic disturbance) is held off,
  a persistent one is adopted by a reset.
* :class:`AttitudeSupervisor` — stage 1: accelerometer gated for 5 s →
  covariance re-opened (the state may be a few σ off); still gated 5 s
  later → re-aligned from the accelerometer (the vehicle tumbled, or lies
  upside down after a crash); covariance above ``max_sd_rad`` (or NaN) →
  re-aligned. An IMU gap that was not integrated widens the covariances by
  ``gap_rate_rps · gap`` (the vehicle may have rotated meanwhile); one above
  ``reset_gap_s`` re-aligns.
* :func:`tilt_from_accelerometer` — re-alignment accepts ANY attitude: roll
  in (−π, π] (upside down included) and pitch in [−π/2, π/2] from the
  specific force with the centripetal term removed, as long as its norm is
  within ``align_tolerance_g`` of gravity (else it is no tilt sensor now).

Every reset is counted in ``health.resets`` by stage and reported as a
WARNING :class:`~mavekf.estimation.events.EstimatorEvent` (``stage_reset``)
by the estimator's ``count_reset``.
"""

from __future__ import annotations

import math
from typing import Optional

from .attitude_stage import AttitudeStage, accel_tilt
from .settings import G0, EstimatorConfig


class GateTimer:
    """How long a stage's measurements have been refused at every update."""

    __slots__ = ("limit_s", "since")

    def __init__(self, limit_s: float):
        self.limit_s = limit_s
        self.since: Optional[float] = None

    def clear(self) -> None:
        self.since = None

    def expired(self, t: float, gated: bool) -> bool:
        """Feed one update's verdict at ``t``; True (once, and restarted)
        when it has been gated for longer than the limit."""
        if not gated:
            self.since = None
            return False
        since = self.since
        if since is None:
            self.since = t
            return False
        if t - since > self.limit_s:
            self.since = None
            return True
        return False

    def note(self, t: float, gated: bool) -> None:
        """Feed a verdict without the automatic restart (see :meth:`longer_than_limit`)."""
        if not gated:
            self.since = None
        elif self.since is None:
            self.since = t

    def longer_than_limit(self, t: float) -> bool:
        since = self.since
        return since is not None and t - since > self.limit_s


def tilt_from_accelerometer(ax: float, ay: float, az: float, q: float, r: float, va: float,
                            tolerance_g: float) -> Optional[tuple[float, float]]:
    """Roll and pitch (rad) of any attitude from one specific-force sample,
    the centripetal term of ``v ≈ [Va, 0, 0]`` removed; None when its norm
    is more than ``tolerance_g`` from gravity (accelerating: no tilt sensor)."""
    gx, gy, gz = ax, ay - r * va, az + q * va
    if abs(math.sqrt(gx * gx + gy * gy + gz * gz) - G0) < tolerance_g * G0:
        return accel_tilt(gx, gy, gz)
    return None


def _gravity_cos(phi1: float, theta1: float, phi2: float, theta2: float) -> float:
    """Cosine of the angle between the body-axes gravity directions of two
    attitudes (heading does not matter)."""
    c1, c2 = math.cos(theta1), math.cos(theta2)
    return (math.sin(theta1) * math.sin(theta2) + math.sin(phi1) * c1 * math.sin(phi2) * c2
            + math.cos(phi1) * c1 * math.cos(phi2) * c2)


REOPEN = 1
"""Stage 1 re-opened (its covariance): count it."""
REALIGN = 2
"""The accelerometer stayed gated after re-opening: re-align from it."""
DIVERGED = 3
"""Stage 1's covariance exceeded ``max_sd_rad`` (or is NaN): re-align."""
REFUSED: tuple = ()


class AttitudeSupervisor:
    """Decides stage 1's resets (see the module docstring)."""

    __slots__ = ("timer", "reopened", "idle", "max_var", "initial_sd", "gap_rate", "tolerance_g", "cos_linear",
                 "reach_time", "reach_w2", "t_reach", "beyond_since")

    def __init__(self, cfg: EstimatorConfig):
        a = cfg.attitude
        self.timer = GateTimer(a.divergence_time_s)
        self.reopened = False
        self.idle = True
        """Nothing pending: :meth:`check` would return 0 while stage 1 is
        not gated and its covariance is bounded (callers may skip it then)."""
        self.max_var = a.max_sd_rad**2
        self.initial_sd = a.initial_sd_rad
        self.gap_rate = cfg.guards.gap_rate_rps
        self.tolerance_g = a.align_tolerance_g
        # beyond ~20° of tilt error stage 1's linearised update cannot pull
        # the state back (the same bound caps its discretisation noise)
        self.cos_linear = math.cos(min(math.radians(20.0), a.max_sd_rad))
        self.reach_time = a.beyond_reach_time_s
        self.reach_w2 = a.gyro_bias_max_rate_rps**2
        self.t_reach = -math.inf  # next reach check, s
        self.beyond_since: Optional[float] = None

    REACH_PERIOD_S = 0.1

    def beyond_reach_for(self, t: float, att: AttitudeStage, ax: float, ay: float, az: float, p: float, q: float,
                         r: float, va: float, usable: bool = True) -> bool:
        """Every ``REACH_PERIOD_S`` (the caller checks :attr:`t_reach`): True when the
        accelerometer, a tilt sensor now (rates below ``gyro_bias_max_rate_rps``, |f|
        within ``align_tolerance_g`` of g), has shown a tilt beyond the linearised
        update's reach of the state at every check for ``beyond_reach_time_s``. Its
        gate cannot say so: the noise R (model error, a manoeuvre's) passes a 10 m/s²
        innovation, and a state at the pitch limit or upright over an inverted vehicle
        (log171's crash) takes it without moving. ``usable``: no saturated axis."""
        self.t_reach = t + self.REACH_PERIOD_S
        if self.reach_time <= 0.0:
            return False
        if usable and p * p + q * q + r * r < self.reach_w2 and self._beyond_reach(att, ax, ay, az, q, r, va):
            since = self.beyond_since
            if since is None:
                self.beyond_since = t
            elif t - since >= self.reach_time:
                self.beyond_since = None
                return True
        else:
            self.beyond_since = None
        return False

    def check(self, t: float, att: AttitudeStage, ax: float, ay: float, az: float, q: float, r: float,
              va: float) -> int:
        """After each stage 1 update (with this sample's specific force, its
        q, r and the airspeed of the centripetal term): 0, :data:`REOPEN`
        (the stage has been re-opened here), :data:`REALIGN` or
        :data:`DIVERGED` (the caller re-aligns).

        Gated for ``divergence_time_s``: where the accelerometer, at rest or
        in steady flight, shows a tilt further from the state than the
        linearised update can bridge (upside down after a crash), re-opening
        would only wait another ``divergence_time_s``, so it re-aligns at
        once; otherwise it re-opens first."""
        act = self._decide(t, att, ax, ay, az, q, r, va)
        self.idle = self.timer.since is None and not self.reopened
        return act

    def _decide(self, t: float, att: AttitudeStage, ax: float, ay: float, az: float, q: float, r: float,
                va: float) -> int:
        gated = att.consecutive != 0
        if self.timer.expired(t, gated):
            if self.reopened or self._beyond_reach(att, ax, ay, az, q, r, va):
                # re-opening did not (or could not) let the accelerometer back
                # in: the state is off by more than a few σ: re-align from it
                self.reopened = False
                return REALIGN
            att.reopen(self.initial_sd)
            self.reopened = True
            return REOPEN
        if not gated:
            self.reopened = False
        if not (att.p11 < self.max_var and att.p22 < self.max_var):  # also catches NaN
            return DIVERGED
        return 0

    def _beyond_reach(self, att: AttitudeStage, ax: float, ay: float, az: float, q: float, r: float,
                      va: float) -> bool:
        tilt = tilt_from_accelerometer(ax, ay, az, q, r, va, self.tolerance_g)
        if tilt is None:
            return False  # accelerating or tumbling: no tilt reference now
        return _gravity_cos(tilt[0], tilt[1], att.phi, att.theta) < self.cos_linear

    def gap_variance(self, gap_s: float) -> float:
        """Variance (rad²) the attitude may have gained over an unintegrated gap."""
        g = self.gap_rate * gap_s
        return g * g


LONG_WINDOW_S = 0.3
"""An alignment window this long is steady on its own (:class:`Aligner`)."""


class Aligner:
    """Stage 1's first alignment: average the accelerometer and remove the
    centripetal term ω × v, v ≈ [Va, 0, 0], with the airspeed known at the
    end of the average (it is linear, so the mean of q and r suffices): a
    start in flight, e.g. in a turn, then aligns to gravity, not to the
    apparent vertical.

    The average is only a tilt if the vehicle did not rotate meanwhile:
    once the gyro says it turned by more than the alignment σ
    (``initial_sd_rad``) since the window began (a board turned by hand,
    ten samples at 4 Hz = 2.5 s), the window restarts at this sample and
    aligns from it alone (one sample's tilt, σ ≈ σ_a / g ≈ 3°, is within
    that σ). Any attitude is accepted (upside down included).

    Nor is it a tilt if the vehicle accelerated meanwhile: the average is
    taken once an axis of the accelerometer has stayed within
    ``align_steady_g`` peak to peak over a window and, for a window shorter
    than 0.3 s (above 33 Hz), the window's mean is within half that of the
    window before (a plane rocking on its wheels, a vehicle being carried,
    a gust restart it), for at most ``align_max_wait_s``; after that (a
    motor's vibration, turbulence) the next window is taken as it is. ArduPilot SITL's plane rocks fore and
    aft by ±0.37 g for a second after start-up with no rotation at all:
    its first ten samples read as 13° of pitch. (A steadiness of several
    windows, 0.35 s, was tried: it also delays a start in flight into a
    roll entry, where a coordinated turn's accelerometer shows no bank:
    1.7° of roll off at the simulated mission's start.)"""

    __slots__ = ("n", "sx", "sy", "sz", "sq", "sr", "rot", "need", "tol", "max_rot", "lo", "hi", "span", "steady",
                 "max_wait", "waited", "prev")

    def __init__(self, cfg: EstimatorConfig):
        a = cfg.attitude
        self.need = max(1, a.align_samples)
        self.tol = a.align_tolerance_g
        self.max_rot = a.initial_sd_rad
        self.steady = a.align_steady_g * G0
        self.max_wait = a.align_max_wait_s
        self.waited = 0.0  # time since this alignment began, s (each sample at least 1 ms)
        self.prev: Optional[tuple] = None  # the mean of the last window, if it was steady
        self.clear()

    def clear(self) -> None:
        self.n = 0
        self.sx = self.sy = self.sz = self.sq = self.sr = 0.0
        self.rot = 0.0  # gyro rotation during the window, rad
        self.lo = [math.inf] * 3  # the window's accelerometer extremes, per axis
        self.hi = [-math.inf] * 3
        self.span = 0.0  # the window's duration, s

    def step(self, ax: float, ay: float, az: float, p: float, q: float, r: float, dt: float,
             va: float) -> Optional[tuple[float, ...]]:
        """One sample: (roll, pitch) once aligned; None while averaging;
        :data:`REFUSED` (an empty tuple) when the sample, or the average,
        is no tilt sensor (the caller counts ``align_accel``)."""
        n = math.sqrt(ax * ax + ay * ay + az * az)
        if abs(n - G0) > self.tol * G0 * 2.0:
            return REFUSED
        need = self.need
        if self.n:
            self.rot += math.sqrt(p * p + q * q + r * r) * dt
            if self.rot > self.max_rot:
                self.clear()
                need = 1
        else:
            self.rot = 0.0
        self.n += 1
        self.sx += ax
        self.sy += ay
        self.sz += az
        self.sq += q
        self.sr += r
        lo, hi = self.lo, self.hi
        for i, a in enumerate((ax, ay, az)):
            if a < lo[i]:
                lo[i] = a
            if a > hi[i]:
                hi[i] = a
        self.waited += dt if dt > 1e-3 else 1e-3  # (a stream whose time stands still must not wait forever)
        self.span += dt
        if self.n < need:
            return None
        k = 1.0 / self.n
        mx, my, mz = self.sx * k, self.sy * k, self.sz * k
        if need > 1 and self.steady > 0.0 and self.waited < self.max_wait:
            # steady within the window, and, for a short window, level with
            # the one before (a sustained acceleration, e.g. the crest of a
            # slow rocking, is as steady as gravity over 0.1-0.2 s, not over
            # twice that; a window of 0.3 s or more, 10 samples at 33 Hz or
            # less, is not at a crest throughout)
            calm = max(hi[0] - lo[0], hi[1] - lo[1], hi[2] - lo[2]) <= self.steady
            prev, self.prev = self.prev, ((mx, my, mz) if calm else None)
            short = self.span < LONG_WINDOW_S
            if not calm or (short and (prev is None or max(abs(mx - prev[0]), abs(my - prev[1]),
                                                               abs(mz - prev[2])) > 0.5 * self.steady)):
                self.clear()  # moved while averaging: the next window
                return None
            if short and prev is not None:  # (short without one has returned above)
                mx, my, mz = 0.5 * (mx + prev[0]), 0.5 * (my + prev[1]), 0.5 * (mz + prev[2])  # both windows
        tilt = tilt_from_accelerometer(mx, my, mz, self.sq * k, self.sr * k, va, self.tol)
        self.clear()  # aligned or refused: the next alignment (a re-alignment) starts afresh
        if tilt is None:
            return REFUSED
        self.waited = 0.0
        self.prev = None
        return tilt
