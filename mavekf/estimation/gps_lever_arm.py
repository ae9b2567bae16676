"""A GPS fix moved from its antenna to the IMU, for the cascade.

A fix is the antenna's position and velocity (mavekf/decode/gps_antenna.py):
with the antenna at ``r`` (body axes, m, from the IMU) the IMU is at
``p_fix − R r`` and moves at ``v_fix − R (ω × r)``. The full-state filter
fuses that lever arm as part of its measurement model, with its attitude
error in the Jacobian (``h_gps_antenna`` in mavekf/estimation/ins/model.py).
The cascade's stages take the GPS as inputs and measurements in their own
forms (position, ground speed and course; the manoeuvre reference's
velocity differences), so the fix is moved before any of them sees it, with
the attitude and rates of now: the fix is 0.1 s older, and what the attitude
turned meanwhile (0.2 rad in a 2 rad/s roll entry) is 10 % of the lever
arm, against all of it unmoved.
"""

from __future__ import annotations

import math

from ..constants import offset_latlon
from ..samples import GpsFix
from .frontend import GpsInput
from .magnetics import dcm_ned_to_body


def lever_arm(antenna: tuple, roll: float, pitch: float, yaw: float, p: float, q: float, r: float) -> tuple:
    """``(R r, R (ω × r))`` in NED, m and m/s: where an antenna at ``antenna``
    (body axes, m) is from the IMU and how much faster it moves (rad, rad/s)."""
    d = dcm_ned_to_body(roll, pitch, yaw)  # its transpose turns body into NED
    r0, r1, r2 = antenna
    c = (q * r2 - r * r1, r * r0 - p * r2, p * r1 - q * r0)  # ω × r, body
    a = tuple(d[0][i] * r0 + d[1][i] * r1 + d[2][i] * r2 for i in range(3))
    b = tuple(d[0][i] * c[0] + d[1][i] * c[1] + d[2][i] * c[2] for i in range(3))
    return a, b


def fix_at_imu(g: GpsInput, roll: float, pitch: float, yaw: float, p: float, q: float, r: float) -> GpsInput:
    """``g`` with its position, altitude, velocity, ground speed and course
    those of the IMU under an antenna at ``g.fix.antenna_m`` (rad, rad/s)."""
    fix: GpsFix = g.fix
    if fix.antenna_m is None:
        return g
    (an, ae, ad), (bn, be, _) = lever_arm(fix.antenna_m, roll, pitch, yaw, p, q, r)
    vn, ve = g.vn_mps - bn, g.ve_mps - be
    lat, lon = offset_latlon(fix.lat_deg, fix.lon_deg, -an, -ae)
    moved = fix._replace(lat_deg=lat, lon_deg=lon, alt_m=fix.alt_m + ad, groundspeed_mps=math.hypot(vn, ve),
                         course_rad=math.atan2(ve, vn) % (2.0 * math.pi))
    return g._replace(fix=moved, vn_mps=vn, ve_mps=ve)
