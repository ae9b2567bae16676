"""Heading control: which source stage 2 follows, and when the magnetometer
is admitted.

Sources (``HeadingControl.source``):

* ``"mag"`` — three-stage mode with a magnetometer that spoke within
  ``heading.mag_timeout_s``: stage 2 is aligned from the tilt-compensated
  heading and corrected by the joint 3-axis magnetometer update
  (:meth:`~mavekf.estimation.heading_stage.HeadingStage.correct_mag`).
  Before the Earth field B0 is known (no GPS fix, nothing configured) the
  model field takes its vertical part and intensity from the sample itself
  and only the declination from B0 (:func:`measured_field`).
* ``"course"`` — two-stage mode, or the magnetometer silent: heading from
  the GPS course and the wind triangle (eq 36 inverted), as a scalar
  pseudo-measurement at each fix while moving.
* ``None`` — not known (start, or re-acquired after a long IMU gap).

Resets (counted, WARNING events): magnetometer gated at every update for
``heading.divergence_time_s`` → re-aligned from it; covariance above
``max_sd_rad`` → re-aligned; the course heading refused 6 times running →
re-initialised from it. The first GPS fix moves a magnetometer heading by
the change of declination (default → WMM) instead of letting the gate refuse
the new field.
"""

from __future__ import annotations

import math
from collections import deque
from typing import Callable, Optional

from .attitude_stage import AttitudeStage
from .events import EstimatorEvent, notice
from .gyro_bias import GyroBiasLearner
from .hard_iron import HardIronLearner
from .heading_stage import HeadingStage
from .magnetics import Magnetics, tilt_compensated_heading
from .navigation_stage import NavigationStage, triangle_heading
from .settings import EstimatorConfig
from .supervision import GateTimer


def measured_field(mb: tuple, phi: float, theta: float, b0: tuple) -> tuple:
    """Model field before B0 is known: the default inclination (+60°) is
    wrong by ~130° in the southern hemisphere, and its vertical component
    alone makes the joint gate refuse every sample. The vertical part and
    the intensity carry no heading information, so take them from this
    sample, levelled with roll/pitch, and keep only the declination of
    ``b0``: the update is then a tilt-compensated heading update."""
    sf, cf = math.sin(phi), math.cos(phi)
    st, ct = math.sin(theta), math.cos(theta)
    u = sf * mb[1] + cf * mb[2]
    mhx = ct * mb[0] + st * u
    mhy = cf * mb[1] - sf * mb[2]
    md = -st * mb[0] + ct * u
    bh = math.hypot(mhx, mhy)
    d = math.atan2(b0[1], b0[0])
    return (bh * math.cos(d), bh * math.sin(d), md)


class HeadingControl:
    """Owns stage 2's source choice and resets (the stage owns its state)."""

    def __init__(self, cfg: EstimatorConfig, hdg: HeadingStage, att: AttitudeStage, mag: Magnetics,
                 bias: GyroBiasLearner, event: Callable[[EstimatorEvent], None],
                 count_reset: Callable[[str, str], None], hard_iron: Optional[HardIronLearner] = None):
        self.hdg, self.att, self.mag, self.bias = hdg, att, mag, bias
        self.hard_iron = hard_iron  # learns from each reading and removes the body-axes offset it learnt
        self._event, self._count_reset = event, count_reset
        hc = cfg.heading
        self.hc = hc
        self.min_course_speed = cfg.navigation.min_course_speed_mps
        self.two_stage = cfg.mode == "two_stage"
        self.max_var = hc.max_sd_rad**2
        self.timer = GateTimer(hc.divergence_time_s)
        self.source: Optional[str] = None
        self.t_mag: Optional[float] = None
        # (t, φ, θ, ψ − shift) at each IMU step once a reading older than the
        # state has come (ImuSample.mag_age_s): 0.1 s at up to 1.3 kHz
        self.history: deque = deque(maxlen=128)
        self.use_history = False

    @property
    def known(self) -> bool:
        """A heading from the magnetometer (not one derived from the wind triangle)."""
        return self.source == "mag" and self.hdg.initialised

    def mag_fresh(self, t: float) -> bool:
        return self.t_mag is not None and t - self.t_mag <= self.hc.mag_timeout_s

    def forget(self, reason: str = "") -> None:
        """The heading is unknown from here (re-acquired from the next source)."""
        self.hdg.forget()
        self.source = None
        if reason:
            self._count_reset("heading", reason)

    def predict(self, t: float, psidot: float, dt: float, extra_var: float, q_scale: float,
                phi: float, theta: float) -> None:
        """Stage 2's predict to this IMU step (:meth:`HeadingStage.predict`),
        and the state remembered for an older reading (:meth:`mag_update`)."""
        hdg = self.hdg
        hdg.predict(psidot, dt, extra_var, q_scale)
        if self.use_history:
            self.history.append((t, phi, theta, hdg.psi - hdg.shift))

    def state_at(self, t: float) -> tuple:
        """(φ, θ, ψ) at the remembered step nearest ``t``, ψ moved by every
        correction since (``psi`` None: nothing that old, the current
        roll and pitch)."""
        h = self.history
        newer = None
        for i in range(len(h) - 1, -1, -1):
            e = h[i]
            if e[0] <= t:
                if newer is not None and newer[0] - t < t - e[0]:
                    e = newer
                return e[1], e[2], e[3] + self.hdg.shift
            newer = e
        if newer is not None and newer[0] - t < 0.02:
            return newer[1], newer[2], newer[3] + self.hdg.shift
        return self.att.phi, self.att.theta, None

    def _align(self, psi: float, sd: float, t: float) -> None:
        self.hdg.initialise(psi, sd)
        self.bias.hold(t, heading=True)

    # ------------------------------------------------------- magnetometer
    def mag_update(self, mb: tuple, t: float, pf: float, qf: float, rf: float, age: float = 0.0) -> None:
        """One calibrated body-axes reading (checked and decimated by the
        front-end), ``age`` s old: fused against the roll, pitch and heading
        of its own instant."""
        if self.hard_iron is not None:
            mb = self.hard_iron.update(mb, t - age)
        tm = self.t_mag
        dtm = t - tm if tm is not None and t > tm else 0.0
        att, hdg = self.att, self.hdg
        if self.source != "mag" and (tm is None or t - tm > self.hc.mag_timeout_s):
            self._event(notice("source", "magnetometer in use for heading", "heading"))
        self.t_mag = t
        if age > 0.0 and not self.use_history:
            self.use_history = True  # (from the next step: this one is fused at arrival)
        if age > 0.0 and self.history and hdg.initialised:
            phi, theta, psi_then = self.state_at(t - age)
        else:
            phi, theta, psi_then = att.phi, att.theta, None
        b0 = self.mag.b0
        if not self.mag.field_known:
            b0 = measured_field(mb, phi, theta, b0)
        if not hdg.initialised:
            psi = tilt_compensated_heading(mb, att.phi, att.theta, b0)
            self._align(psi, self.hc.initial_sd_rad, t)
            self.source = "mag"
            self._event(notice("aligned", f"heading aligned from magnetometer: {math.degrees(psi):.1f} deg", "heading"))
            return
        self.source = "mag"
        pp = hdg.pp
        if hdg.correct_mag(mb, b0, phi, theta, att.p11, att.p12, att.p22, dtm, psi_then):
            self.bias.decay_heading(pp, hdg.pp)
            self.bias.from_heading(t, hdg.dpsi, att.phi, att.theta, pf, qf, rf)
        if self.timer.expired(t, hdg.consecutive != 0):
            # gated for so long that the state, not the field, is the suspect
            self._align(tilt_compensated_heading(mb, att.phi, att.theta, b0), self.hc.initial_sd_rad, t)
            self._count_reset("heading", "magnetometer persistently gated: re-aligned from it")
        if not hdg.pp < self.max_var or hdg.psi != hdg.psi:
            self._align(tilt_compensated_heading(mb, att.phi, att.theta, b0), self.hc.initial_sd_rad, t)
            self._count_reset("heading", "covariance diverged: re-aligned from the magnetometer")

    def field_changed(self, b0_old: tuple) -> None:
        """B0 changed (the WMM at the first fix): move a magnetometer heading
        by the change of declination instead of letting the gate refuse it."""
        b0 = self.mag.b0
        dd = math.atan2(b0[1], b0[0]) - math.atan2(b0_old[1], b0_old[0])
        if dd and self.hdg.initialised and self.source == "mag":
            self.hdg.rotate(dd)
            self.timer.clear()
            self._event(notice("field", f"heading moved {math.degrees(dd):+.1f} deg to the local declination", "heading"))

    # ------------------------------------------------------------- course
    def from_course(self, t: float, t_imu: float, gs: float, nav: NavigationStage,
                    pf: float, qf: float, rf: float) -> None:
        """At a GPS fix of time ``t`` (the state is at ``t_imu``): in
        two-stage mode, or with the magnetometer silent, the heading from the
        course and the wind triangle."""
        hc = self.hc
        if not self.two_stage and self.mag_fresh(t_imu):
            return
        if gs < self.min_course_speed or not nav.initialised:
            return
        psi, grad = triangle_heading(nav.x)
        var = float(grad @ nav.P @ grad) + hc.course_heading_noise_rad**2
        hdg = self.hdg
        if not hdg.initialised or self.source != "course":
            self._align(psi, max(hc.course_initial_sd_rad, math.sqrt(var)), t_imu)
            if self.source != "course":
                self._event(notice("source", f"heading from GPS course and wind triangle: {math.degrees(psi):.1f} deg", "heading"))
            self.source = "course"
            return
        pp = hdg.pp
        if hdg.correct_heading(psi, var):
            self.bias.decay_heading(pp, hdg.pp)
            self.bias.from_heading(t, hdg.dpsi, self.att.phi, self.att.theta, pf, qf, rf)
        if hdg.consecutive > 5:
            self._align(psi, hc.course_initial_sd_rad, t_imu)
            self._count_reset("heading", "course-derived heading persistently rejected")

    def widen_for_gap(self, var: float, gap_s: float) -> None:
        """An IMU gap that was not integrated: the heading may have turned;
        beyond 30° (σ) it is re-acquired from the next source."""
        hdg = self.hdg
        if hdg.initialised:
            hdg.widen(var)
            if hdg.pp > 0.5**2:
                self.forget(f"IMU gap of {gap_s:.1f} s: heading to be re-acquired")

