"""Is the pitot telling the truth? A blocked or leaking probe against the wind triangle.

A pitot whose total-pressure port slowly fills (water, ice, an insect) reads
low, and more and more so; a leak in the tubing does the same. Nothing in
the reading itself says so. What does is the wind triangle: with a ground
velocity **v_g** from GPS and a wind **w**, the air-relative velocity is
**v_a** = **v_g** − **w**, and a healthy probe measures its length::

    e = Va_measured − |v_g − w|          (horizontal, plus the climb rate)

The catch is that the wind estimate is itself corrected with the measured
airspeed: in straight flight an airspeed error along the heading cannot be
told from a wind along it, so a filter's wind slowly absorbs a drifting
probe. This monitor therefore keeps a **reference wind** of its own: the
estimator's wind, low-passed with ``reference_time_constant_s`` (slower than
a blockage builds up), and *frozen* while the probe is suspect or dropped,
so that a fault cannot teach the reference its own error. Gusts, which the
estimator's wind follows but the reference does not, are allowed for by
``gust_sd_mps``; the error is low-passed over ``error_time_constant_s``.

Verdict (ArduPilot's AP_Airspeed health check compares airspeed with ground
speed against ARSPD_WIND_MAX in the same spirit, with GPS speed alone):

* **dropped** when −e (|e| without ``low_only``) exceeds
  ``max(threshold_mps, threshold_fraction·Va)``
  for ``drop_after_s`` without a break (and ``|e| / σ_e`` > ``gate_sigma``,
  σ_e² = σ_Va² + gust_sd², so a noisy sensor is not dropped for its noise).
  Then an estimator uses the wind-triangle airspeed instead, with the wind
  held at :attr:`AirspeedHealth.reference_wind` (the wind from before the
  fault) as in a GPS-less case;
* **re-admitted** when |e| stays below ``readmit_fraction`` of that limit (or
  σ_e, if larger) for ``readmit_after_s``: the probe agrees again with the (frozen) reference
  wind. Stricter than the drop, because the held wind ages: a shear of a few
  m/s in a descent must not make a still-blocked probe look healthy.

No GPS velocity, no wind yet, or an airspeed below
``min_airspeed_mps`` (on the ground, hovering): no judgement, the verdict
stands. The monitor knows nothing about MAVLink or any estimator's state
layout: it is fed plain floats (SI units) and is used by every estimator.
"""

from __future__ import annotations

import math
from typing import Optional

from .settings import PitotHealthConfig


class AirspeedHealth:
    """Pitot-health monitor; see the module docstring.

    :meth:`update` returns ``"dropped"`` or ``"readmitted"`` on a change of
    :attr:`usable` (else ``None``); :attr:`reason` says why it was dropped."""

    __slots__ = ("cfg", "usable", "reason", "error_mps", "test_ratio", "_wn", "_we", "_w_var", "_t",
                 "_bad_since", "_good_since", "_e_f", "_t0", "_suspect_since")

    def __init__(self, cfg: Optional[PitotHealthConfig] = None):
        self.cfg = cfg or PitotHealthConfig()
        self.usable = True
        self.reason = ""
        self.error_mps = math.nan
        """Low-passed measured minus wind-triangle airspeed, m/s."""
        self.test_ratio = 0.0
        """The disagreement that counts (−error, or |error| without
        ``low_only``) over its drop limit (> 1: disagreeing)."""
        self.reset()

    def reset(self) -> None:
        """Forget the reference wind and the timers (the estimator re-initialised
        its wind); the verdict stands, and a new reference is taken from the
        next wind given (while dropped that wind owes nothing to the probe)."""
        self._wn = self._we = math.nan
        self._w_var = 0.0
        self._t: Optional[float] = None
        self._t0: Optional[float] = None
        self._suspect_since: Optional[float] = None
        self._bad_since: Optional[float] = None
        self._good_since: Optional[float] = None
        self._e_f = math.nan

    @property
    def reference_wind(self) -> tuple:
        """(north, east, σ) of the reference wind, m/s: what the wind was while
        the probe agreed (nan before the first comparison)."""
        return self._wn, self._we, math.sqrt(self._w_var)

    def update(self, t: float, tas_mps: float, tas_sd_mps: float, vn_mps: float, ve_mps: float, vd_mps: float,
               wind_n_mps: float, wind_e_mps: float, wind_sd_mps: float = 0.0) -> Optional[str]:
        """One comparison at time ``t``: the latest measured TAS (and its σ),
        the GPS ground velocity (NED) and the estimator's wind (and its σ)."""
        c = self.cfg
        vals = (t, tas_mps, vn_mps, ve_mps, wind_n_mps, wind_e_mps)
        if not c.enabled or not all(math.isfinite(v) for v in vals):
            return None
        vd = vd_mps if math.isfinite(vd_mps) else 0.0
        dt = 0.0 if self._t is None else t - self._t
        if dt < 0.0 or dt > c.max_gap_s:
            self.reset()
            dt = 0.0
        self._t = t
        if self._t0 is None or self._wn != self._wn:
            self._wn, self._we = wind_n_mps, wind_e_mps
            self._w_var = wind_sd_mps * wind_sd_mps if math.isfinite(wind_sd_mps) else 0.0
            self._t0 = t
        if self.usable and t - self._t0 < c.warmup_s:
            # the estimator's wind is still converging (a first heading can be
            # tens of degrees off): follow it closely, judge nothing yet
            self._learn(dt, c.warmup_time_constant_s, wind_n_mps, wind_e_mps, wind_sd_mps)
            return None
        dn, de = vn_mps - self._wn, ve_mps - self._we
        va_tri = math.sqrt(dn * dn + de * de + vd * vd)
        if va_tri < c.min_airspeed_mps and tas_mps < c.min_airspeed_mps:
            return None  # on the ground / hovering: the triangle says nothing
        e = tas_mps - va_tri
        a = 1.0 - math.exp(-dt / c.error_time_constant_s) if dt > 0.0 else 1.0
        self._e_f = e if self._e_f != self._e_f else self._e_f + a * (e - self._e_f)
        ef = self._e_f
        self.error_mps = ef
        limit = max(c.threshold_mps, c.threshold_fraction * va_tri)
        sd_tas = tas_sd_mps if math.isfinite(tas_sd_mps) else 0.0
        sigma = math.sqrt(sd_tas * sd_tas + c.gust_sd_mps * c.gust_sd_mps)
        dev = -ef if c.low_only else abs(ef)
        self.test_ratio = max(dev, 0.0) / limit
        suspect = abs(ef) > c.suspect_fraction * limit
        if not suspect or not self.usable:
            self._suspect_since = None
        elif self._suspect_since is None:
            self._suspect_since = t
        if self.usable and (self._suspect_since is None or t - self._suspect_since > c.max_suspect_s):
            # learn the reference only from a probe that agrees with it, or
            # from a disagreement too lasting and too small for a blockage
            # (the wind itself changed: a climb or descent through a shear)
            self._learn(dt, c.reference_time_constant_s, wind_n_mps, wind_e_mps, wind_sd_mps)
        if self.usable:
            bad = dev > limit and dev > c.gate_sigma * sigma
            return self._judge_drop(t, bad, tas_mps, va_tri, ef)
        return self._judge_readmit(t, abs(ef) <= max(c.readmit_fraction * limit, sigma))

    def _learn(self, dt: float, tau: float, wn: float, we: float, wsd: float) -> None:
        k = 1.0 - math.exp(-dt / tau) if dt > 0.0 else 0.0
        self._wn += k * (wn - self._wn)
        self._we += k * (we - self._we)
        if math.isfinite(wsd):
            self._w_var += k * (wsd * wsd - self._w_var)

    def _judge_drop(self, t: float, bad: bool, tas: float, va_tri: float, ef: float) -> Optional[str]:
        self._good_since = None
        if not bad:
            self._bad_since = None
            return None
        if self._bad_since is None:
            self._bad_since = t
        c = self.cfg
        if t - self._bad_since < c.drop_after_s:
            return None
        self.usable = False
        self._bad_since = None
        self.reason = (f"airspeed {tas:.1f} m/s disagrees with GPS and wind ({va_tri:.1f} m/s) "
                       f"by {ef:+.1f} m/s for {c.drop_after_s:g} s (blocked or leaking pitot?)")
        return "dropped"

    def _judge_readmit(self, t: float, agrees: bool) -> Optional[str]:
        if not agrees:
            self._good_since = None
            return None
        if self._good_since is None:
            self._good_since = t
        if t - self._good_since < self.cfg.readmit_after_s:
            return None
        self.usable = True
        self._good_since = None
        self.reason = ""
        return "readmitted"
