"""Small compiled helpers of the kernels: 3-vector products on scalars, the joint rotation (1), the Bryant
angles' rotation (34) and rate matrix (35)-(36), and the quaternion of a rotation matrix.
"""
from __future__ import annotations

import math

import numpy as np

from ..conventions import FloatArray
from .jit import njit

_CACHE = True


@njit(cache=_CACHE)
def _c3(a0: float, a1: float, a2: float, b0: float, b1: float, b2: float) -> tuple[float, float, float]:
    """(a0, a1, a2) x (b0, b1, b2) on scalars, so that the hot loops allocate nothing."""
    return a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0


@njit(cache=_CACHE)
def _mtv(a: FloatArray, x0: float, x1: float, x2: float) -> tuple[float, float, float]:
    """a^T x for a 3 x 3 a, on scalars."""
    return (a[0, 0] * x0 + a[1, 0] * x1 + a[2, 0] * x2, a[0, 1] * x0 + a[1, 1] * x1 + a[2, 1] * x2,
            a[0, 2] * x0 + a[1, 2] * x1 + a[2, 2] * x2)


@njit(cache=_CACHE)
def _mv(a: FloatArray, x0: float, x1: float, x2: float) -> tuple[float, float, float]:
    """a x for a 3 x 3 a, on scalars."""
    return (a[0, 0] * x0 + a[0, 1] * x1 + a[0, 2] * x2, a[1, 0] * x0 + a[1, 1] * x1 + a[1, 2] * x2,
            a[2, 0] * x0 + a[2, 1] * x1 + a[2, 2] * x2)


@njit(cache=_CACHE, inline='always')
def _rodrigues_into(e: FloatArray, angle: float, a: FloatArray) -> None:
    """eq. (1): A^r = I + (1 - cos q) ~e^2 + sin q ~e, the rotation by `angle` about the unit axis e, into a."""
    c = math.cos(angle)
    s = math.sin(angle)
    v = 1.0 - c
    x, y, z = e[0], e[1], e[2]
    a[0, 0] = c + x * x * v
    a[0, 1] = x * y * v - z * s
    a[0, 2] = x * z * v + y * s
    a[1, 0] = y * x * v + z * s
    a[1, 1] = c + y * y * v
    a[1, 2] = y * z * v - x * s
    a[2, 0] = z * x * v - y * s
    a[2, 1] = z * y * v + x * s
    a[2, 2] = c + z * z * v


@njit(cache=_CACHE)
def rodrigues(e: FloatArray, angle: float) -> FloatArray:
    """eq. (1) as a new 3 x 3 array."""
    a = np.empty((3, 3))
    _rodrigues_into(e, angle, a)
    return a


@njit(cache=_CACHE, inline='always')
def _bryant_into(phi0: float, phi1: float, phi2: float, a: FloatArray) -> None:
    """eq. (34): A_{-1,0} for the Bryant angles (phi1, phi2, phi3), no small-angle linearisation, into a."""
    _bryant_of_into(math.cos(phi0), math.sin(phi0), math.cos(phi1), math.sin(phi1), math.cos(phi2),
                    math.sin(phi2), a)


@njit(cache=_CACHE, inline='always')
def _bryant_of_into(c1: float, s1: float, c2: float, s2: float, c3: float, s3: float, a: FloatArray) -> None:
    """:func:`_bryant_into` from the angles' cosines and sines."""
    a[0, 0] = c2 * c3
    a[0, 1] = -c2 * s3
    a[0, 2] = s2
    a[1, 0] = c3 * s1 * s2 + c1 * s3
    a[1, 1] = c1 * c3 - s1 * s2 * s3
    a[1, 2] = -c2 * s1
    a[2, 0] = -c1 * c3 * s2 + s1 * s3
    a[2, 1] = c3 * s1 + c1 * s2 * s3
    a[2, 2] = c1 * c2


@njit(cache=_CACHE)
def bryant(phi: FloatArray) -> FloatArray:
    """eq. (34) as a new 3 x 3 array."""
    a = np.empty((3, 3))
    _bryant_into(phi[0], phi[1], phi[2], a)
    return a


@njit(cache=_CACHE, inline='always')
def _bryant_rate_into(phi: FloatArray, phid: FloatArray, e: FloatArray, edot_phid: FloatArray) -> None:
    """E(phi) with omega_0^(0) = E phid (from eq. (35)) into e, and dE/dt phid, the velocity-product part
    of (36), into edot_phid."""
    _bryant_rate_of_into(math.cos(phi[1]), math.sin(phi[1]), math.cos(phi[2]), math.sin(phi[2]), phid, e,
                         edot_phid)


@njit(cache=_CACHE, inline='always')
def _bryant_rate_of_into(c2: float, s2: float, c3: float, s3: float, phid: FloatArray, e: FloatArray,
                         edot_phid: FloatArray) -> None:
    """:func:`_bryant_rate_into` from the cosines and sines of phi2 and phi3."""
    e[0, 0] = c2 * c3
    e[0, 1] = s3
    e[0, 2] = 0.0
    e[1, 0] = -c2 * s3
    e[1, 1] = c3
    e[1, 2] = 0.0
    e[2, 0] = s2
    e[2, 1] = 0.0
    e[2, 2] = 1.0
    d2, d3 = phid[1], phid[2]
    p0, p1 = phid[0], phid[1]
    edot_phid[0] = (-s2 * c3 * d2 - c2 * s3 * d3) * p0 + (c3 * d3) * p1
    edot_phid[1] = (s2 * s3 * d2 - c2 * c3 * d3) * p0 + (-s3 * d3) * p1
    edot_phid[2] = (c2 * d2) * p0


@njit(cache=_CACHE)
def bryant_rate_matrix(phi: FloatArray, phid: FloatArray) -> tuple[FloatArray, FloatArray]:
    """E(phi) and dE/dt phid (see :func:`_bryant_rate_into`) as new arrays."""
    e = np.empty((3, 3))
    edot_phid = np.empty(3)
    _bryant_rate_into(phi, phid, e, edot_phid)
    return e, edot_phid


@njit(cache=_CACHE)
def quaternion_xyzw(m: FloatArray) -> FloatArray:
    """The unit quaternion (x, y, z, w), w >= 0, of a rotation matrix (Shepperd's method).

    scipy's Rotation.from_matrix gives the same values at ~90 µs a call; this runs at every publication.
    """
    tr = m[0, 0] + m[1, 1] + m[2, 2]
    q = np.empty(4)
    if tr > 0.0:
        s = 2.0 * math.sqrt(tr + 1.0)
        q[0], q[1], q[2], q[3] = (m[2, 1] - m[1, 2]) / s, (m[0, 2] - m[2, 0]) / s, (m[1, 0] - m[0, 1]) / s, 0.25 * s
    elif m[0, 0] > m[1, 1] and m[0, 0] > m[2, 2]:
        s = 2.0 * math.sqrt(1.0 + m[0, 0] - m[1, 1] - m[2, 2])
        q[0], q[1], q[2], q[3] = 0.25 * s, (m[0, 1] + m[1, 0]) / s, (m[0, 2] + m[2, 0]) / s, (m[2, 1] - m[1, 2]) / s
    elif m[1, 1] > m[2, 2]:
        s = 2.0 * math.sqrt(1.0 + m[1, 1] - m[0, 0] - m[2, 2])
        q[0], q[1], q[2], q[3] = (m[0, 1] + m[1, 0]) / s, 0.25 * s, (m[1, 2] + m[2, 1]) / s, (m[0, 2] - m[2, 0]) / s
    else:
        s = 2.0 * math.sqrt(1.0 + m[2, 2] - m[0, 0] - m[1, 1])
        q[0], q[1], q[2], q[3] = (m[0, 2] + m[2, 0]) / s, (m[1, 2] + m[2, 1]) / s, 0.25 * s, (m[1, 0] - m[0, 1]) / s
    if q[3] < 0.0:
        q = -q
    return q
