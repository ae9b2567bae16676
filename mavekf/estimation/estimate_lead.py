"""An estimate carried a short time forward with its own rates.

The decoders stamp IMU samples at their time of validity, before the
autopilot's own IMU low-pass (mavekf/decode/imu_delay.py: 11.3 ms on an
ArduPilot at its default 20 Hz), so every estimate describes the vehicle
that long before the newest IMU message. What the pipeline hands its sinks
(the ATTITUDE it publishes, the recorder, the CSV) is carried forward to the
message's time: the Euler angles by the Euler rates of the body rates, the
position by the ground velocity, the altitude by the climb rate. Over 11 ms
this is the attitude's first-order term (119°/s roll rate: 1.3° carried, its
second-order error ~0.01° at a 10 rad/s² angular acceleration); the
uncertainties and everything else are kept.
"""

from __future__ import annotations

import math

from ..constants import offset_latlon, wrap_pi
from ..samples import Estimate


def lead_estimate(e: Estimate, dt: float) -> Estimate:
    """``e`` carried ``dt`` s forward (constant body rates, ground velocity and climb)."""
    phi, theta = e.roll_rad, e.pitch_rad
    ct = math.cos(theta)
    roll, pitch, yaw = phi, theta, e.yaw_rad
    if ct > 0.05:  # (within 3° of ±90° pitch the Euler rates are not defined: kept)
        sf, cf = math.sin(phi), math.cos(phi)
        p, q, r = e.p_rps, e.q_rps, e.r_rps
        u = q * sf + r * cf
        roll = wrap_pi(phi + (p + u * math.sin(theta) / ct) * dt)
        pitch = theta + (q * cf - r * sf) * dt
        yaw = wrap_pi(yaw + u / ct * dt)
    vn = e.groundspeed_mps * math.cos(e.course_rad)
    ve = e.groundspeed_mps * math.sin(e.course_rad)
    lat, lon = e.lat_deg, e.lon_deg
    if math.isfinite(vn) and math.isfinite(ve):
        lat, lon = offset_latlon(lat, lon, vn * dt, ve * dt)
        north, east = e.north_m + vn * dt, e.east_m + ve * dt
    else:
        north, east = e.north_m, e.east_m
    climb = e.climb_rate_mps
    alt = e.alt_m + climb * dt if math.isfinite(climb) else e.alt_m
    return e._replace(time_s=e.time_s + dt, roll_rad=roll, pitch_rad=pitch, yaw_rad=yaw,
                      north_m=north, east_m=east, alt_m=alt, lat_deg=lat, lon_deg=lon)
