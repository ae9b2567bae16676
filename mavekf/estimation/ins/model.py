"""The full-state navigation filter's model, in one place: nominal state,
strapdown prediction ``f``, error-state transition ``F``, process noise
``Q`` and every measurement ``h`` with its Jacobian ``H``.

The filter is an *error-state* (indirect) Kalman filter, the structure of
ArduPilot's EKF3 and PX4's EKF2 and of Solà, "Quaternion kinematics for the
error-state Kalman filter" (2017), written here from those descriptions:

* a **nominal state** is propagated by the strapdown equations (integrating
  the gyro and the accelerometer), with no approximation and no covariance;
* a small **error state** ``δx`` carries the covariance ``P``; measurements
  estimate ``δx``, which is then injected into the nominal state and reset
  to zero.

Nominal state (:class:`Nominal`)
================================

========  =======================================================  =====
``q``     attitude quaternion ``[w, x, y, z]``, rotates body → NED  –
``v``     velocity, NED                                            m/s
``p``     position, NED, from the navigation origin (``-p_D`` is
          the altitude above the origin altitude)                  m
``bg``    gyro bias (body)                                         rad/s
``ba``    accelerometer bias (body)                                m/s²
``w``     horizontal wind (velocity of the air mass), north, east  m/s
``bb``    barometer offset: baro altitude = altitude + ``bb``      m
``s``     pitot scale: measured airspeed = ``s`` · true airspeed   –
``dm``    magnetic heading offset: magnetometer heading =
          heading + ``dm`` (local field anomaly, declination error,
          calibration residual)                                    rad
``kg``    gyro scale error (body): true rate =
          ``(1 − kg) ⊙ (ω_m − bg)``                                 –
``md``    magnetometer deviation ``B, C``: the heading error of a
          residual hard iron, ``B sin ψ + C cos ψ``                 rad
========  =======================================================  =====

Error state (25 elements, indices below): ``δθ`` (3), ``δv`` (3), ``δp``
(3), ``δbg`` (3), ``δba`` (3), ``δw`` (2), ``δbb``, ``δs``, ``δdm``,
``δkg`` (3), ``δmd`` (2). The
attitude error is a small rotation in **NED** axes: ``R = (I + [δθ]×) R̂``
(:func:`inject`); tilt errors are then ``δθ_N, δθ_E`` and the heading error
mostly ``δθ_D``, whatever the vehicle's attitude — no Euler singularity, a
board rolled through the full sphere is followed.

Why these states (and not more)
-------------------------------

* Gyro and accelerometer biases: MEMS offsets drift with temperature by more
  than the attitude and velocity accuracy asked for; GPS velocity observes
  the accelerometer bias, the tilt and heading observations the gyro bias.
* Wind: the air-relative velocity ``v − w`` is what the pitot and the
  sideslip constraint measure; with GPS velocity they observe ``w`` (and,
  in turns, the heading: the wind triangle closes only at the true heading).
* Barometer offset: baro and GPS altitude differ by metres (QNH, weather);
  altitude follows the smooth baro while GPS teaches the offset.
* Pitot scale: a wrong pressure-to-airspeed ratio (ArduPilot's ARSPD_RATIO,
  probe position error) makes the wind wrong by the same relative amount;
  in turns GPS ground speed separates the two.
* Gyro scale: ArduPilot calibrates the gyro's offsets, never its scale,
  and a MEMS gyro's sensitivity is off by 1-3 % (MPU-6000 ±3 %, ICM-20602
  ±1 % datasheet tolerance). 1 % of a 25 °/s turn is 0.25 °/s: a 180°
  reversal leaves 1.8° of heading error, and a loiter's steady turn rate
  looks like a gyro bias that is wrong again when the turn ends (measured
  on the simulated mission, whose gyros have 1 % scale errors: the bias
  states wandered 0.1-0.15 °/s). Turns of both signs and straight flight
  separate scale from bias. (EKF3 models neither; PX4 EKF2 neither.)
* Magnetic heading offset instead of 3-D field states: the local field
  differs from the model (WMM) by degrees, and a 3-D magnetometer fusion with
  a wrong inclination would tilt the attitude; fusing only the
  tilt-compensated heading keeps roll and pitch out of it (EKF3's
  "magnetometer yaw" mode, PX4's heading fusion), and one offset state,
  observable from GPS in turns and from the wind triangle, absorbs the
  declination error. :func:`h_mag_field` (3-D) is here for the comparison.
* Magnetometer deviation: a compass calibration leaves a few mgauss of hard
  iron (a field error fixed in the body), 1-2° of heading error on a
  0.2 gauss horizontal field that turns with the aircraft: its heading
  error goes once round per turn, ``B sin ψ + C cos ψ`` (the first harmonic
  of the deviation curve of a compass swing). One offset follows it round
  and is wrong on every other heading (measured on the simulated mission:
  a ±1.7° sinusoid of the yaw error with heading). The two coefficients are
  linear in the heading measurement and observed in turns; the offset
  ``dm`` is the curve's constant term.

Discrete prediction (:func:`predict_nominal`)
=============================================

Inputs are the IMU's delta angle ``Δθ_m`` and delta velocity ``Δv_m`` over
``dt`` (accumulated from one or several samples). With
``Δθ = (1 − kg) ⊙ (Δθ_m − bg dt)`` and ``Δv = Δv_m − ba dt``::

    q⁺ = q ⊗ Exp(Δθ)
    Δv_n = R(q) (Δv + ½ Δθ × Δv)           (velocity rotation in the interval)
    v⁺ = v + Δv_n + g dt,   g = [0, 0, g0]
    p⁺ = p + ½ (v + v⁺) dt

Earth rotation and transport rate (15 °/h) are below the gyro noise of the
sensors this is for and are not modelled.

Error-state transition (:func:`transition`), first order in ``δx`` and in
the rotation of one step (``R_m = R(q)(I + ½[Δθ]×)`` the rotation at the
middle of the interval)::

    δΔθ = −(1 − kg) ⊙ δbg dt − u ⊙ δkg,    u = Δθ_m − bg dt
    δθ⁺ = δθ + R_m δΔθ
    δv⁺ = δv − [Δv_n]× δθ − R_m δba dt − ½ R(q)[Δv]× δΔθ
    δp⁺ = δp + δv dt + ½ dt (δv⁺ − δv)
    (biases, scales, wind, offsets: random walks)

Process noise (:func:`process_noise`) is diagonal: the gyro and
accelerometer white noises are isotropic, so ``R Q Rᵀ = Q`` and no rotation
is needed; velocity random walk ``σ_a² dt``, angle random walk ``σ_g² dt``,
and random walks of the biases, wind, baro offset, pitot scale and heading
offset, all as power spectral densities (unit²/s), independent of the rate.

Measurements
============

Every ``h_*`` returns the predicted measurement and its Jacobian row(s) with
respect to the *error state* (``H δx`` = change of ``h`` when ``δx`` is
injected). Scalar measurements are fused one at a time (the filter's
sequential update). See each function.
"""

from __future__ import annotations

import math

import numpy as np

from ...constants import wrap_pi
from ..settings import G0

N_STATES = 25
"""Size of the error state."""

# error-state indices
ATT = 0  # δθ, NED rotation, 3
VEL = 3  # δv NED, 3
POS = 6  # δp NED, 3
BG = 9  # gyro bias, 3
BA = 12  # accelerometer bias, 3
WIND = 15  # wind N, E, 2
BARO = 17  # baro offset
SCALE = 18  # pitot scale
MAGOFF = 19  # magnetic heading offset
GS = 20  # gyro scale error, 3
MAGDEV = 23  # magnetometer deviation coefficients B, C (heading error B sin ψ + C cos ψ), 2

STATE_NAMES = ("att_n", "att_e", "att_d", "vn", "ve", "vd", "pn", "pe", "pd",
               "bgx", "bgy", "bgz", "bax", "bay", "baz", "wn", "we", "baro", "scale", "mag_offset", "kgx", "kgy", "kgz", "mag_dev_b", "mag_dev_c")


# ---------------------------------------------------------------- rotations

def quat_mult(a, b) -> tuple:
    """Hamilton product ``a ⊗ b`` of ``[w, x, y, z]`` quaternions."""
    aw, ax, ay, az = a
    bw, bx, by, bz = b
    return (aw * bw - ax * bx - ay * by - az * bz,
            aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw)


def quat_exp(rx: float, ry: float, rz: float) -> tuple:
    """Quaternion of the rotation vector ``r`` (axis · angle, rad)."""
    a2 = rx * rx + ry * ry + rz * rz
    if a2 < 1e-12:
        # second-order series: exact to double precision at these angles
        return (1.0 - a2 / 8.0, 0.5 * rx, 0.5 * ry, 0.5 * rz)
    a = math.sqrt(a2)
    k = math.sin(0.5 * a) / a
    return (math.cos(0.5 * a), k * rx, k * ry, k * rz)


def quat_log(q) -> tuple:
    """Rotation vector of a unit quaternion (inverse of :func:`quat_exp`)."""
    w, x, y, z = q
    if w < 0.0:
        w, x, y, z = -w, -x, -y, -z
    s = math.sqrt(x * x + y * y + z * z)
    if s < 1e-9:
        return (2.0 * x, 2.0 * y, 2.0 * z)
    k = 2.0 * math.atan2(s, w) / s
    return (k * x, k * y, k * z)


def quat_normalise(q) -> tuple:
    w, x, y, z = q
    n = 1.0 / math.sqrt(w * w + x * x + y * y + z * z)
    return (w * n, x * n, y * n, z * n)


def quat_conj(q) -> tuple:
    return (q[0], -q[1], -q[2], -q[3])


def rotation(q) -> tuple:
    """Row-major 3×3 ``R`` (body → NED) of a unit quaternion, as 9 floats."""
    w, x, y, z = q
    xx, yy, zz = x * x, y * y, z * z
    xy, xz, yz = x * y, x * z, y * z
    wx, wy, wz = w * x, w * y, w * z
    return (1.0 - 2.0 * (yy + zz), 2.0 * (xy - wz), 2.0 * (xz + wy),
            2.0 * (xy + wz), 1.0 - 2.0 * (xx + zz), 2.0 * (yz - wx),
            2.0 * (xz - wy), 2.0 * (yz + wx), 1.0 - 2.0 * (xx + yy))


def rotation_matrix(q) -> np.ndarray:
    return np.array(rotation(q)).reshape(3, 3)


def quat_from_euler(roll: float, pitch: float, yaw: float) -> tuple:
    """Z-Y-X (yaw, pitch, roll) Euler angles → quaternion body → NED."""
    cr, sr = math.cos(0.5 * roll), math.sin(0.5 * roll)
    cp, sp = math.cos(0.5 * pitch), math.sin(0.5 * pitch)
    cy, sy = math.cos(0.5 * yaw), math.sin(0.5 * yaw)
    return (cr * cp * cy + sr * sp * sy,
            sr * cp * cy - cr * sp * sy,
            cr * sp * cy + sr * cp * sy,
            cr * cp * sy - sr * sp * cy)


def euler(q) -> tuple:
    """Roll, pitch, yaw (Z-Y-X) of a quaternion, rad; yaw in (-π, π]."""
    w, x, y, z = q
    r20 = 2.0 * (x * z - w * y)
    r20 = 1.0 if r20 > 1.0 else (-1.0 if r20 < -1.0 else r20)
    return (math.atan2(2.0 * (y * z + w * x), 1.0 - 2.0 * (x * x + y * y)),
            -math.asin(r20),
            math.atan2(2.0 * (x * y + w * z), 1.0 - 2.0 * (y * y + z * z)))


def euler_jacobian(q) -> np.ndarray:
    """``∂(roll, pitch, yaw) / ∂δθ`` for the NED-frame attitude error:
    ``δθ = R W δe`` with ``W`` the Euler-rate → body-rate matrix, so
    ``δe = W⁻¹ Rᵀ δθ`` (``W⁻¹`` is the Euler kinematics matrix). Used to
    turn the attitude covariance into roll/pitch/yaw standard deviations;
    singular at ±90° pitch, where Euler angles are."""
    roll, pitch, _ = euler(q)
    sf, cf = math.sin(roll), math.cos(roll)
    ct = math.cos(pitch)
    ct = ct if abs(ct) > 1e-6 else math.copysign(1e-6, ct)
    tt = math.sin(pitch) / ct
    winv = np.array([[1.0, sf * tt, cf * tt], [0.0, cf, -sf], [0.0, sf / ct, cf / ct]])
    return winv @ rotation_matrix(q).T


def euler_sd(q, P3) -> tuple:
    """Roll, pitch, yaw standard deviations from the 3×3 attitude-error
    covariance ``P3`` (nested lists): the diagonal of ``J P3 Jᵀ`` with
    ``J`` = :func:`euler_jacobian`."""
    return attitude_and_sd(q, P3)[3:]


def attitude_and_sd(q, P3) -> tuple:
    """``euler(q)`` and ``euler_sd(q, P3)`` together, in plain floats from
    five entries of the rotation matrix (called for every estimate).

    ``J = W⁻¹ Rᵀ`` in closed form: a NED-frame rotation rate is
    ``ω = φ̇ (cψ cθ, sψ cθ, −sθ) + θ̇ (−sψ, cψ, 0) + ψ̇ (0, 0, 1)``, whose
    inverse has rows ``(cψ, sψ, 0)/cθ``, ``(−sψ, cψ, 0)`` and
    ``(tθ cψ, tθ sψ, 1)``; with ``R₀₀ = cψ cθ``, ``R₁₀ = sψ cθ``,
    ``R₂₀ = −sθ`` they need no trigonometry. ``P3`` is symmetric (its upper
    triangle is read)."""
    w, x, y, z = q
    r00 = 1.0 - 2.0 * (y * y + z * z)
    r10 = 2.0 * (x * y + w * z)
    r20 = 2.0 * (x * z - w * y)
    r21 = 2.0 * (y * z + w * x)
    r22 = 1.0 - 2.0 * (x * x + y * y)
    st = -(1.0 if r20 > 1.0 else (-1.0 if r20 < -1.0 else r20))
    c2 = r00 * r00 + r10 * r10  # cos² θ
    if c2 < 1e-12:
        c2 = 1e-12
    a, b, c = P3
    a00, a01, a02, a11, a12, a22 = a[0], a[1], a[2], b[1], b[2], c[2]
    u = r00 * r00 * a00 + 2.0 * r00 * r10 * a01 + r10 * r10 * a11  # c2² × var(roll)
    vr = u / (c2 * c2)
    vp = (r10 * r10 * a00 - 2.0 * r00 * r10 * a01 + r00 * r00 * a11) / c2
    vy = st * st * vr + 2.0 * st * (r00 * a02 + r10 * a12) / c2 + a22
    sqrt = math.sqrt
    return (math.atan2(r21, r22), math.asin(st), math.atan2(r10, r00),
            sqrt(vr) if vr > 0.0 else 0.0, sqrt(vp) if vp > 0.0 else 0.0, sqrt(vy) if vy > 0.0 else 0.0)


def skew(v) -> np.ndarray:
    return np.array([[0.0, -v[2], v[1]], [v[2], 0.0, -v[0]], [-v[1], v[0], 0.0]])


# ---------------------------------------------------------------- state

class Nominal:
    """The nominal state as plain floats (the runtime reads and writes them
    one by one; numpy scalars would cost more than the arithmetic)."""

    __slots__ = ("q", "v", "p", "bg", "ba", "w", "bb", "s", "dm", "kg", "md")

    def __init__(self, q=(1.0, 0.0, 0.0, 0.0), v=(0.0, 0.0, 0.0), p=(0.0, 0.0, 0.0), bg=(0.0, 0.0, 0.0),
                 ba=(0.0, 0.0, 0.0), w=(0.0, 0.0), bb=0.0, s=1.0, dm=0.0, kg=(0.0, 0.0, 0.0), md=(0.0, 0.0)):
        self.q = tuple(float(x) for x in q)
        self.v = [float(x) for x in v]
        self.p = [float(x) for x in p]
        self.bg = [float(x) for x in bg]
        self.ba = [float(x) for x in ba]
        self.w = [float(x) for x in w]
        self.bb = float(bb)
        self.s = float(s)
        self.dm = float(dm)
        self.kg = [float(x) for x in kg]
        self.md = [float(x) for x in md]

    def copy(self) -> "Nominal":
        return Nominal(self.q, self.v, self.p, self.bg, self.ba, self.w, self.bb, self.s, self.dm, self.kg, self.md)


# error-state index → (Nominal attribute, element; None for a scalar), past the attitude
_COMPONENT = {**{VEL + i: ("v", i) for i in range(3)}, **{POS + i: ("p", i) for i in range(3)},
              **{BG + i: ("bg", i) for i in range(3)}, **{BA + i: ("ba", i) for i in range(3)},
              **{WIND + i: ("w", i) for i in range(2)}, BARO: ("bb", None), SCALE: ("s", None),
              MAGOFF: ("dm", None), **{GS + i: ("kg", i) for i in range(3)},
              **{MAGDEV + i: ("md", i) for i in range(2)}}


def component(x: Nominal, i: int) -> float:
    """The nominal value of error state ``i`` (not the attitude's)."""
    name, k = _COMPONENT[i]
    v = getattr(x, name)
    return v if k is None else v[k]


def set_component(x: Nominal, i: int, value: float) -> None:
    name, k = _COMPONENT[i]
    if k is None:
        setattr(x, name, float(value))
    else:
        getattr(x, name)[k] = float(value)


def inject(x: Nominal, dx) -> None:
    """``x ← x ⊕ δx``: the attitude error rotates in NED axes
    (``q ← Exp(δθ) ⊗ q``), everything else adds."""
    # one conversion, not 25 numpy scalars; the lists are updated in place
    # (the output predictor shares bg, ba, kg) and written out (it runs
    # after every fusion)
    (t0, t1, t2, v0, v1, v2, p0, p1, p2, g0, g1, g2, a0, a1, a2, w0, w1, bb, s, dm, k0, k1, k2, b, c) = (
        dx.tolist() if isinstance(dx, np.ndarray) else [float(v) for v in dx])
    x.q = quat_normalise(quat_mult(quat_exp(t0, t1, t2), x.q))
    v, p, bg, ba, kg, w, md = x.v, x.p, x.bg, x.ba, x.kg, x.w, x.md
    v[0] += v0
    v[1] += v1
    v[2] += v2
    p[0] += p0
    p[1] += p1
    p[2] += p2
    bg[0] += g0
    bg[1] += g1
    bg[2] += g2
    ba[0] += a0
    ba[1] += a1
    ba[2] += a2
    kg[0] += k0
    kg[1] += k1
    kg[2] += k2
    w[0] += w0
    w[1] += w1
    x.bb += bb
    x.s += s
    x.dm += dm
    md[0] += b
    md[1] += c


def difference(a: Nominal, b: Nominal) -> np.ndarray:
    """``a ⊖ b``: the error state that takes ``b`` to ``a``."""
    d = np.zeros(N_STATES)
    d[0:3] = quat_log(quat_mult(a.q, quat_conj(b.q)))
    d[VEL:VEL + 3] = np.subtract(a.v, b.v)
    d[POS:POS + 3] = np.subtract(a.p, b.p)
    d[BG:BG + 3] = np.subtract(a.bg, b.bg)
    d[BA:BA + 3] = np.subtract(a.ba, b.ba)
    d[WIND:WIND + 2] = np.subtract(a.w, b.w)
    d[BARO] = a.bb - b.bb
    d[SCALE] = a.s - b.s
    d[MAGOFF] = wrap_pi(a.dm - b.dm)
    d[GS:GS + 3] = np.subtract(a.kg, b.kg)
    d[MAGDEV:MAGDEV + 2] = np.subtract(a.md, b.md)
    return d


# ---------------------------------------------------------------- prediction

def predict_nominal(x: Nominal, dang, dvel, dt: float) -> None:
    """Strapdown step (module doc) in place; ``dang``, ``dvel`` are the raw
    delta angle (rad) and delta velocity (m/s) in body axes over ``dt``."""
    bg, ba, kg = x.bg, x.ba, x.kg
    ax_ = (dang[0] - bg[0] * dt) * (1.0 - kg[0])
    ay_ = (dang[1] - bg[1] * dt) * (1.0 - kg[1])
    az_ = (dang[2] - bg[2] * dt) * (1.0 - kg[2])
    ux, uy, uz = dvel[0] - ba[0] * dt, dvel[1] - ba[1] * dt, dvel[2] - ba[2] * dt
    # ½ Δθ × Δv: the velocity increment turns with the body during the step
    wx = ux + 0.5 * (ay_ * uz - az_ * uy)
    wy = uy + 0.5 * (az_ * ux - ax_ * uz)
    wz = uz + 0.5 * (ax_ * uy - ay_ * ux)
    # R(q) w and q ⊗ Exp(Δθ) written out (this runs twice per IMU sample:
    # the function calls cost as much as the arithmetic); R(q) w as
    # w + q_w t + q_v × t with t = 2 q_v × w (15 products instead of R's 27)
    qw, qx, qy, qz = x.q
    tx = 2.0 * (qy * wz - qz * wy)
    ty = 2.0 * (qz * wx - qx * wz)
    tz = 2.0 * (qx * wy - qy * wx)
    v0, v1, v2 = x.v
    vn = v0 + wx + qw * tx + (qy * tz - qz * ty)
    ve = v1 + wy + qw * ty + (qz * tx - qx * tz)
    vd = v2 + wz + qw * tz + (qx * ty - qy * tx) + G0 * dt
    p = x.p
    h = 0.5 * dt
    p[0] += (v0 + vn) * h
    p[1] += (v1 + ve) * h
    p[2] += (v2 + vd) * h
    x.v = [vn, ve, vd]
    a2 = ax_ * ax_ + ay_ * ay_ + az_ * az_
    if a2 < 1e-12:  # quat_exp's series
        bw, k = 1.0 - a2 / 8.0, 0.5
    else:
        a = math.sqrt(a2)
        bw, k = math.cos(0.5 * a), math.sin(0.5 * a) / a
    bx, by, bz = k * ax_, k * ay_, k * az_
    w = qw * bw - qx * bx - qy * by - qz * bz
    i = qw * bx + qx * bw + qy * bz - qz * by
    j = qw * by - qx * bz + qy * bw + qz * bx
    c = qw * bz + qx * by - qy * bx + qz * bw
    n = 1.0 / math.sqrt(w * w + i * i + j * j + c * c)
    x.q = (w * n, i * n, j * n, c * n)


def _transition_index() -> np.ndarray:
    """Flat indices into the N×N ``F`` of the entries :func:`transition_entries`
    returns, in its order."""
    idx: list = []

    def block(r0, c0):
        idx.extend((r0 + i) * N_STATES + c0 + j for i in range(3) for j in range(3))

    block(ATT, BG)     # δθ ← δbg
    block(VEL, ATT)    # δv ← δθ
    block(VEL, BG)     # δv ← δbg
    block(VEL, BA)     # δv ← δba
    block(POS, ATT)    # δp ← δθ
    block(POS, BG)     # δp ← δbg
    block(POS, BA)     # δp ← δba
    block(ATT, GS)     # δθ ← δkg
    block(VEL, GS)     # δv ← δkg
    block(POS, GS)     # δp ← δkg
    idx.extend((POS + i) * N_STATES + VEL + i for i in range(3))  # δp ← δv
    return np.array(idx)


TRANSITION_INDEX = _transition_index()


def transition_entries(x: Nominal, dang, dvel, dt: float, q=None) -> list:
    """The entries of ``F − I`` (there are no others) at
    :data:`TRANSITION_INDEX`, in plain floats: building them with numpy 3×3
    operations costs several times more than the arithmetic. The algebra is
    the module doc's, written out. ``q``: the attitude to take instead of
    ``x.q`` (the start of an accumulated interval)."""
    bg, ba, kg = x.bg, x.ba, x.kg
    gx, gy, gz = dang[0] - bg[0] * dt, dang[1] - bg[1] * dt, dang[2] - bg[2] * dt  # u of the module doc
    sx, sy, sz = 1.0 - kg[0], 1.0 - kg[1], 1.0 - kg[2]
    tx, ty, tz = gx * sx, gy * sy, gz * sz
    ux, uy, uz = dvel[0] - ba[0] * dt, dvel[1] - ba[1] * dt, dvel[2] - ba[2] * dt
    r00, r01, r02, r10, r11, r12, r20, r21, r22 = rotation(x.q if q is None else q)
    ht = 0.5
    # Rm = R (I + ½[Δθ]×), [Δθ]× = [[0,-tz,ty],[tz,0,-tx],[-ty,tx,0]]
    m00 = r00 + ht * (r01 * tz - r02 * ty)
    m01 = r01 + ht * (-r00 * tz + r02 * tx)
    m02 = r02 + ht * (r00 * ty - r01 * tx)
    m10 = r10 + ht * (r11 * tz - r12 * ty)
    m11 = r11 + ht * (-r10 * tz + r12 * tx)
    m12 = r12 + ht * (r10 * ty - r11 * tx)
    m20 = r20 + ht * (r21 * tz - r22 * ty)
    m21 = r21 + ht * (-r20 * tz + r22 * tx)
    m22 = r22 + ht * (r20 * ty - r21 * tx)
    # Δv_n = R (Δv + ½ Δθ × Δv)
    wx = ux + ht * (ty * uz - tz * uy)
    wy = uy + ht * (tz * ux - tx * uz)
    wz = uz + ht * (tx * uy - ty * ux)
    an = r00 * wx + r01 * wy + r02 * wz
    ae = r10 * wx + r11 * wy + r12 * wz
    ad = r20 * wx + r21 * wy + r22 * wz
    # ½ R [Δv]× dt, [Δv]× = [[0,-uz,uy],[uz,0,-ux],[-uy,ux,0]]
    k = ht * dt
    c00 = k * (r01 * uz - r02 * uy)
    c01 = k * (-r00 * uz + r02 * ux)
    c02 = k * (r00 * uy - r01 * ux)
    c10 = k * (r11 * uz - r12 * uy)
    c11 = k * (-r10 * uz + r12 * ux)
    c12 = k * (r10 * uy - r11 * ux)
    c20 = k * (r21 * uz - r22 * uy)
    c21 = k * (-r20 * uz + r22 * ux)
    c22 = k * (r20 * uy - r21 * ux)
    # ∂Δθ/∂bg = −dt (1 − kg), ∂Δθ/∂kg = −u: the columns of R_m and of
    # ½ R [Δv]× scaled by them (c above carries the dt already); one list
    # literal in TRANSITION_INDEX's order (no temporary lists: this runs at
    # every covariance prediction)
    a = -dt
    h = 0.5 * dt
    rm00, rm01, rm02, rm10, rm11, rm12, rm20, rm21, rm22 = (a * m00, a * m01, a * m02, a * m10, a * m11, a * m12,
                                                            a * m20, a * m21, a * m22)
    cb00, cb01, cb02, cb10, cb11, cb12, cb20, cb21, cb22 = (c00 * sx, c01 * sy, c02 * sz, c10 * sx, c11 * sy, c12 * sz,
                                                            c20 * sx, c21 * sy, c22 * sz)
    kx, ky, kz = gx / dt, gy / dt, gz / dt
    ck00, ck01, ck02, ck10, ck11, ck12, ck20, ck21, ck22 = (c00 * kx, c01 * ky, c02 * kz, c10 * kx, c11 * ky, c12 * kz,
                                                            c20 * kx, c21 * ky, c22 * kz)
    han, hae, had = h * an, h * ae, h * ad
    return [
        # δθ ← δbg: R_m dt (1 − kg) (negated)
        rm00 * sx, rm01 * sy, rm02 * sz, rm10 * sx, rm11 * sy, rm12 * sz, rm20 * sx, rm21 * sy, rm22 * sz,
        # δv ← δθ: −[Δv_n]×
        0.0, ad, -ae, -ad, 0.0, an, ae, -an, 0.0,
        # δv ← δbg, δv ← δba
        cb00, cb01, cb02, cb10, cb11, cb12, cb20, cb21, cb22,
        rm00, rm01, rm02, rm10, rm11, rm12, rm20, rm21, rm22,
        # δp ← δθ, δbg, δba: ½ dt of the velocity rows
        0.0, had, -hae, -had, 0.0, han, hae, -han, 0.0,
        h * cb00, h * cb01, h * cb02, h * cb10, h * cb11, h * cb12, h * cb20, h * cb21, h * cb22,
        h * rm00, h * rm01, h * rm02, h * rm10, h * rm11, h * rm12, h * rm20, h * rm21, h * rm22,
        # δθ ← δkg: −R_m u, δv ← δkg, δp ← δkg
        -m00 * gx, -m01 * gy, -m02 * gz, -m10 * gx, -m11 * gy, -m12 * gz, -m20 * gx, -m21 * gy, -m22 * gz,
        ck00, ck01, ck02, ck10, ck11, ck12, ck20, ck21, ck22,
        h * ck00, h * ck01, h * ck02, h * ck10, h * ck11, h * ck12, h * ck20, h * ck21, h * ck22,
        # δp ← δv
        dt, dt, dt,
    ]


def transition(x: Nominal, dang, dvel, dt: float) -> np.ndarray:
    """Error-state transition matrix ``F`` of one :func:`predict_nominal`
    step from state ``x`` (evaluated *before* the step). Module doc."""
    F = np.eye(N_STATES)
    F.flat[TRANSITION_INDEX] += transition_entries(x, dang, dvel, dt)
    return F


def process_noise(dt: float, gyro_noise: float, accel_noise: float, gyro_bias_psd: float, accel_bias_psd: float,
                  wind_psd: float, baro_psd: float, scale_psd: float, mag_offset_psd: float,
                  wind_active: bool = True, scale_active: bool = True, gyro_scale_psd: float = 0.0,
                  mag_deviation_psd: float = 0.0) -> np.ndarray:
    """Diagonal of ``Q dt`` for one step of ``dt`` (module doc): white-noise
    densities ``gyro_noise`` (rad/s/√Hz) and ``accel_noise`` (m/s²/√Hz),
    random-walk PSDs for the rest (unit²/s). Inactive wind / scale states
    (nothing observes them) get no noise, so their variance stays put."""
    q = np.empty(N_STATES)
    q[0:3] = gyro_noise * gyro_noise * dt
    q[3:6] = accel_noise * accel_noise * dt
    q[6:9] = 0.25 * accel_noise * accel_noise * dt * dt * dt
    q[BG:BG + 3] = gyro_bias_psd * dt
    q[BA:BA + 3] = accel_bias_psd * dt
    q[WIND:WIND + 2] = wind_psd * dt if wind_active else 0.0
    q[BARO] = baro_psd * dt
    q[SCALE] = scale_psd * dt if scale_active else 0.0
    q[MAGOFF] = mag_offset_psd * dt
    q[GS:GS + 3] = gyro_scale_psd * dt
    q[MAGDEV:MAGDEV + 2] = mag_deviation_psd * dt
    return q


# ---------------------------------------------------------------- measurements
# Each returns (predicted value, Jacobian) with the Jacobian a length-N_STATES
# numpy row (or rows) with respect to the error state.

def _row(*entries) -> np.ndarray:
    """A constant Jacobian row: ``(index, value)`` pairs, read-only (the
    linear measurements' rows are shared, not built at every fusion)."""
    h = np.zeros(N_STATES)
    for i, v in entries:
        h[i] = v
    h.flags.writeable = False
    return h


_H_POS = tuple(_row((POS + i, 1.0)) for i in range(2))
_H_VEL = tuple(_row((VEL + i, 1.0)) for i in range(3))
_H_WIND = tuple(_row((WIND + i, 1.0)) for i in range(2))
_H_HEIGHT = _row((POS + 2, -1.0))
_H_BARO = _row((POS + 2, -1.0), (BARO, 1.0))


def h_gps_position(x: Nominal, axis: int):
    """GPS north (``axis`` 0) or east (1) position in the local frame, m."""
    return x.p[axis], _H_POS[axis]


def h_gps_velocity(x: Nominal, axis: int):
    """GPS north (0), east (1) or down (2) velocity, m/s."""
    return x.v[axis], _H_VEL[axis]


GPS_INDEX = (POS, POS + 1, VEL, VEL + 1, POS + 2)
"""A GPS fix's measurements, north, east, velocity north, east and height
(:func:`h_gps`), each one error state times ``GPS_SIGN``."""
GPS_SIGN = (1.0, 1.0, 1.0, 1.0, -1.0)
GPS_ROWS = (_H_POS[0], _H_POS[1], _H_VEL[0], _H_VEL[1], _H_HEIGHT)
"""Their Jacobian rows (:func:`h_gps_position`, :func:`h_gps_velocity`, :func:`h_height`)."""


def h_gps(x: Nominal) -> tuple:
    """A GPS fix's north, east position, north, east velocity and height
    (:data:`GPS_INDEX`), as :func:`h_gps_position`, :func:`h_gps_velocity`
    and :func:`h_height`."""
    p = x.p
    return (p[0], p[1], x.v[0], x.v[1], -p[2])


def h_gps_antenna(x: Nominal, r, rate_m) -> tuple:
    """A GPS fix of an antenna at ``r`` (body axes, m, from the IMU): the
    five values of :func:`h_gps` plus the lever arm, and their Jacobian rows.

    With ``a = R r`` and ``b = R (ω × r)``, ``ω = (1 − kg) ⊙ (ω_m − bg)``
    (``rate_m`` the measured body rate, rad/s)::

        north, east  = p_N + a_N, p_E + a_E
        v_N, v_E     = v_N + b_N, v_E + b_E
        height       = −p_D − a_D

    ``R = (I + [δθ]×) R̂`` turns ``a`` into ``a + δθ × a``: ``∂a/∂δθ = −[a]×``
    (``∂b/∂δθ = −[b]×`` likewise); ``ω × r = −[r]× ω`` with ``∂ω/∂bg = −(1 −
    kg)`` and ``∂ω/∂kg = −(ω_m − bg)`` gives ``∂b/∂bg = R [r]× diag(1 − kg)``,
    ``∂b/∂kg = R [r]× diag(ω_m − bg)``."""
    r0, r1, r2 = r
    R = rotation(x.q)
    a0 = R[0] * r0 + R[1] * r1 + R[2] * r2
    a1 = R[3] * r0 + R[4] * r1 + R[5] * r2
    a2 = R[6] * r0 + R[7] * r1 + R[8] * r2
    bg, kg = x.bg, x.kg
    u0, u1, u2 = rate_m[0] - bg[0], rate_m[1] - bg[1], rate_m[2] - bg[2]
    w0, w1, w2 = (1.0 - kg[0]) * u0, (1.0 - kg[1]) * u1, (1.0 - kg[2]) * u2
    c0, c1, c2 = w1 * r2 - w2 * r1, w2 * r0 - w0 * r2, w0 * r1 - w1 * r0  # ω × r, body
    b0 = R[0] * c0 + R[1] * c1 + R[2] * c2
    b1 = R[3] * c0 + R[4] * c1 + R[5] * c2
    p, v = x.p, x.v
    values = (p[0] + a0, p[1] + a1, v[0] + b0, v[1] + b1, -p[2] - a2)
    # rows i of R [r]×: (R [r]×)_ij = Σ_k R_ik [r]×_kj, [r]× = [[0, −r2, r1], [r2, 0, −r0], [−r1, r0, 0]]
    rx = [[R[3 * i + 1] * r2 - R[3 * i + 2] * r1,
           -R[3 * i] * r2 + R[3 * i + 2] * r0,
           R[3 * i] * r1 - R[3 * i + 1] * r0] for i in range(2)]
    rows = [np.zeros(N_STATES) for _ in range(5)]
    h = rows[0]
    h[POS], h[ATT + 1], h[ATT + 2] = 1.0, a2, -a1
    h = rows[1]
    h[POS + 1], h[ATT], h[ATT + 2] = 1.0, -a2, a0
    bd = R[6] * c0 + R[7] * c1 + R[8] * c2
    for i, h in ((0, rows[2]), (1, rows[3])):
        h[VEL + i] = 1.0
        if i == 0:
            h[ATT + 1], h[ATT + 2] = bd, -b1
        else:
            h[ATT], h[ATT + 2] = -bd, b0
        m_ = rx[i]
        for j in range(3):
            h[BG + j] = m_[j] * (1.0 - kg[j])
        h[GS], h[GS + 1], h[GS + 2] = m_[0] * u0, m_[1] * u1, m_[2] * u2
    h = rows[4]
    h[POS + 2], h[ATT], h[ATT + 1] = -1.0, -a1, a0
    return values, rows


def h_wind(x: Nominal, axis: int):
    """Wind north (0) or east (1), m/s (a held wind as a pseudo-measurement)."""
    return x.w[axis], _H_WIND[axis]


def h_height(x: Nominal):
    """Height above the origin altitude (GPS altitude − origin), m: ``−p_D``."""
    return -x.p[2], _H_HEIGHT


def h_baro(x: Nominal):
    """Barometric height above the origin altitude: ``−p_D + bb``, m."""
    return -x.p[2] + x.bb, _H_BARO


def air_velocity(x: Nominal) -> tuple:
    """Air-relative velocity ``v − w`` in NED (wind has no vertical part)."""
    return (x.v[0] - x.w[0], x.v[1] - x.w[1], x.v[2])


_ZEROS = (0.0,) * N_STATES


def h_airspeed(x: Nominal):
    """Measured (indicated → true) airspeed ``s |v − w|``, m/s.

    ``∂/∂v = s aᵀ/|a|``, ``∂/∂w = −s a_NE/|a|``, ``∂/∂s = |a|`` with
    ``a = v − w``; nothing depends on the attitude (a pitot measures the
    magnitude; its direction is the sideslip's business)."""
    a0, a1, a2 = air_velocity(x)
    va = math.sqrt(a0 * a0 + a1 * a1 + a2 * a2)
    h = list(_ZEROS)
    if va > 1e-6:
        k = x.s / va
        h[VEL], h[VEL + 1], h[VEL + 2] = k * a0, k * a1, k * a2
        h[WIND], h[WIND + 1] = -k * a0, -k * a1
    h[SCALE] = va
    return x.s * va, np.array(h)


def h_sideslip(x: Nominal):
    """Sideslip pseudo-measurement ``β ≈ v_by / v_bx`` (0 for a wing in
    coordinated flight), ``v_b = Rᵀ (v − w)`` the air velocity in body axes.

    With ``R = (I + [δθ]×) R̂``: ``v_b = R̂ᵀ (a + a × δθ)``, so
    ``∂v_b/∂δθ = R̂ᵀ [a]×``, ``∂v_b/∂v = R̂ᵀ``, ``∂v_b/∂w = −R̂ᵀ[:, 0:2]``;
    then ``∂β = (∂v_by − β ∂v_bx) / v_bx``. (Plain floats: as numpy 3×3
    products it cost ten times the arithmetic.)"""
    a0, a1, a2 = air_velocity(x)
    r00, r01, r02, r10, r11, r12, r20, r21, r22 = rotation(x.q)
    # v_b = Rᵀ a: row i of Rᵀ is column i of R
    vb0 = r00 * a0 + r10 * a1 + r20 * a2
    vb1 = r01 * a0 + r11 * a1 + r21 * a2
    vx = vb0 if abs(vb0) > 1e-3 else math.copysign(1e-3, vb0)
    beta = vb1 / vx
    iv = 1.0 / vx
    # rows 0 and 1 of Rᵀ [a]×: (Rᵀ[a]×)_ij = (c_i × a)_j ... written out with
    # [a]× = [[0, -a2, a1], [a2, 0, -a0], [-a1, a0, 0]] and Rᵀ_ik = R_ki
    d00 = r10 * a2 - r20 * a1
    d01 = -r00 * a2 + r20 * a0
    d02 = r00 * a1 - r10 * a0
    d10 = r11 * a2 - r21 * a1
    d11 = -r01 * a2 + r21 * a0
    d12 = r01 * a1 - r11 * a0
    h = list(_ZEROS)
    h[0] = (d10 - beta * d00) * iv
    h[1] = (d11 - beta * d01) * iv
    h[2] = (d12 - beta * d02) * iv
    hv0 = (r01 - beta * r00) * iv
    hv1 = (r11 - beta * r10) * iv
    h[VEL], h[VEL + 1], h[VEL + 2] = hv0, hv1, (r21 - beta * r20) * iv
    h[WIND], h[WIND + 1] = -hv0, -hv1
    return beta, np.array(h)


def mag_deviation(x: Nominal, psi: float) -> tuple:
    """The heading error of a residual hard iron at heading ``psi``,
    ``B sin ψ + C cos ψ`` (the first harmonic of a compass deviation curve),
    and its derivative with respect to ``ψ``."""
    sp, cp = math.sin(psi), math.cos(psi)
    b, c = x.md
    return b * sp + c * cp, b * cp - c * sp, sp, cp


def h_mag_heading(x: Nominal):
    """Magnetometer heading (tilt-compensated, declination applied) =
    ``ψ + dm + B sin ψ + C cos ψ``: an offset ``dm`` (local anomaly,
    declination error) and the first harmonic of the deviation a residual
    hard iron makes (a body-fixed field error turns with the aircraft: its
    heading error goes round once per turn; :func:`mag_deviation`).
    ``ψ = atan2(R₁₀, R₀₀)``; with ``δR = [δθ]× R`` the first column ``c``
    moves by ``δθ × c``, so
    ``∂ψ/∂δθ = [−c₂c₀, −c₂c₁, c₀² + c₁²] / (c₀² + c₁²)``, times
    ``1 + B cos ψ − C sin ψ``."""
    r = rotation(x.q)
    c0, c1, c2 = r[0], r[3], r[6]
    d = c0 * c0 + c1 * c1
    d = d if d > 1e-9 else 1e-9
    psi = math.atan2(c1, c0)
    dev, ddev, sp, cp = mag_deviation(x, psi)
    g = 1.0 + ddev
    h = np.zeros(N_STATES)
    h[0] = -c2 * c0 / d * g
    h[1] = -c2 * c1 / d * g
    h[2] = g
    h[MAGOFF] = 1.0
    h[MAGDEV] = sp
    h[MAGDEV + 1] = cp
    psi += x.dm + dev
    return wrap_pi(psi), h


def h_mag_yaw(x: Nominal):
    """:func:`h_mag_heading` fused as a rotation about the vertical only
    (its tilt columns zeroed: a heading levelled with the state's own roll
    and pitch carries no tilt information, and a wrong field must not tilt
    the attitude)."""
    r = rotation(x.q)
    psi = math.atan2(r[3], r[0])
    dev, ddev, sp, cp = mag_deviation(x, psi)
    h = list(_ZEROS)
    h[ATT + 2] = 1.0 + ddev
    h[MAGOFF] = 1.0
    h[MAGDEV], h[MAGDEV + 1] = sp, cp
    psi += x.dm + dev
    return wrap_pi(psi), np.array(h)


def h_mag_field(x: Nominal, b0):
    """3-D magnetometer in body axes: ``Rᵀ Rz(−dm) B0`` (``B0`` the NED
    model field; a field turned by ``−dm`` about Down makes the magnetometer
    indicate ``ψ + dm``, as :func:`h_mag_heading`). ``∂/∂δθ = R̂ᵀ [B]×``,
    ``∂/∂dm = R̂ᵀ (∂Rz(−dm)/∂dm) B0``. Returns (3 values, 3×N rows)."""
    c, s = math.cos(x.dm), math.sin(x.dm)
    b = np.array([c * b0[0] + s * b0[1], -s * b0[0] + c * b0[1], b0[2]])
    db = np.array([-s * b0[0] + c * b0[1], -c * b0[0] - s * b0[1], 0.0])
    Rt = rotation_matrix(x.q).T
    H = np.zeros((3, N_STATES))
    H[:, 0:3] = Rt @ skew(b)
    H[:, MAGOFF] = Rt @ db
    return Rt @ b, H


def tilt_compensated_heading(q, mag_body, declination: float) -> float:
    """Heading the magnetometer indicates with the attitude's roll and pitch
    (the measurement of :func:`h_mag_heading`): the body field levelled by
    roll and pitch, ``ψ_m = declination − atan2(m_hy, m_hx)``. Works at any
    attitude: the levelling uses ``R``'s roll/pitch part directly."""
    roll, pitch, _ = euler(q)
    sf, cf = math.sin(roll), math.cos(roll)
    st, ct = math.sin(pitch), math.cos(pitch)
    mx, my, mz = mag_body
    u = sf * my + cf * mz
    mhx = ct * mx + st * u
    mhy = cf * my - sf * mz
    psi = declination - math.atan2(mhy, mhx)
    return wrap_pi(psi)
