"""The interface every estimator offers: samples in, an :class:`Estimate` out.

:class:`~mavekf.estimation.cascade.CascadedEKF`, :class:`~mavekf.estimation.vgo.VGO`
and any later estimator derive from :class:`Estimator` (through
:class:`~mavekf.estimation.bookkeeping.EstimatorBookkeeping`), so the
pipeline, the benchmarks and a library user can drive any of them the same
way, and the documentation of each method below is the one ``help()`` shows
for all of them.

Conventions (those of :mod:`mavekf.samples`): SI units and radians; time in
seconds on the autopilot's clock; body axes x forward, y right, z down;
world frame NED (north, east, down) with headings and courses clockwise from
true north. No method raises on bad input: a sample that cannot be used is
rejected and counted by name in ``estimate.health.rejected``.
"""

from __future__ import annotations

from typing import Optional, Protocol

from mavekf.samples import Estimate, GpsFix, ImuSample, PressureSample

from .events import EstimatorEvent


class Estimator(Protocol):
    """What the pipeline needs from an estimator (see the module docstring)."""

    def update_imu(self, s: ImuSample) -> None:
        """Propagate the state to ``s.time_s`` with one inertial sample.

        ``s`` carries the body rates (rad/s), the specific force (m/s²,
        about ``az = -g`` level at rest) and, when the sample has a new
        reading, the magnetometer (gauss, sensor axes; the mount rotation and
        iron calibration of the configuration are applied here). Until the
        attitude is aligned the samples feed the alignment only. A sample not
        later than the previous one is rejected (``imu_dt``); a gap longer
        than the configured guard is not integrated (``imu_gap``) but widens
        the covariances, and a longer one re-aligns; a change of ``s.boot``
        (the autopilot rebooted) resets every state first. Returns nothing:
        read :attr:`estimate`."""
        ...

    def update_pressure(self, s: PressureSample) -> None:
        """Fuse one air-data sample: the static pressure (Pa) gives the
        barometric altitude (standard atmosphere) and the air density; the
        differential pressure (Pa, dynamic pressure q), where there is a
        sensor, gives the true airspeed ``sqrt(2 q / rho)`` (m/s). Out of
        range pressures are rejected (``pressure_invalid``,
        ``diff_pressure_invalid``, ``airspeed_range``). Returns nothing."""
        ...

    def update_gps(self, fix: GpsFix) -> None:
        """Fuse one new GPS solution: position (deg WGS-84, altitude m above
        mean sea level), ground speed (m/s) and course over ground (rad,
        clockwise from true north). The first good fix sets the navigation
        origin (and the World Magnetic Model's field at that place); fixes
        without a fix of the configured type, less accurate than the
        configured limit, not newer than the last, or arriving before the
        attitude is aligned are rejected and counted. Returns nothing."""
        ...

    @property
    def estimate(self) -> Optional[Estimate]:
        """The state at the last sample's time, or ``None`` before the
        attitude is aligned. Angles in rad (roll, pitch; yaw clockwise from
        true north in (-π, π]), position north/east of the navigation origin
        in m and as latitude/longitude in degrees, altitude m above mean sea
        level, ground speed and airspeed m/s, wind as the air mass's velocity
        towards north/east in m/s, each with its standard deviation (``*_sd``),
        plus :class:`~mavekf.samples.EstimatorHealth`. A quantity not yet known
        is ``nan``. Built when first read after an update, then cached."""
        ...

    @property
    def initialised(self) -> bool:
        """True once the attitude is aligned (:attr:`estimate` is not None)."""
        ...

    def reset_all(self, reason: str) -> None:
        """Forget every state and start again from the next samples (the
        rejection and reset counters survive); ``reason`` goes into the
        event that says so. Called on an autopilot reboot or a long gap."""
        ...

    def pop_events(self) -> list[EstimatorEvent]:
        """The state changes since the last call (aligned, source changes,
        GPS lost, stage resets, ...), oldest first, as
        :class:`~mavekf.estimation.events.EstimatorEvent`: a stable ``kind``,
        a ``severity`` (RFC 5424 / MAV_SEVERITY numbers), the ``text`` for
        STATUSTEXT and logs, and the ``stage`` it concerns; the queue is
        emptied. At most ``MAX_EVENTS`` unread ones are kept."""
        ...

    def set_vehicle(self, fixed_wing: bool) -> None:
        """Tell the estimator whether the vehicle flies on a wing (the
        decoder knows it from HEARTBEAT or the firmware banner). An estimator
        whose models do not depend on it ignores the call."""
        ...
