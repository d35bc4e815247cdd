"""The soil foundation under the tracks (Section 4, eq. (39)): a Winkler bed with the tracks' grip at its
contact points, or the paper's linear spring-damper on the chassis coordinates. Compiled; the dynamics
kernels add its forces to the right-hand side.
"""
from __future__ import annotations

import math

import numpy as np

from ..conventions import FloatArray
from .jit import njit
from .rotations import _c3, _mtv, _mv, bryant_rate_matrix
from .views import contiguous

RIGID = 0
WINKLER = 1
LINEAR = 2

_CACHE = True


@njit(cache=_CACHE, inline='always')
def _soil_foundation_into(q: FloatArray, qd: FloatArray, mode: int, rot0: FloatArray, e_mat: FloatArray,
                          contact_pts: FloatArray, contact_k: FloatArray, contact_c: FloatArray, ground_z: float,
                          grip: FloatArray, lin_k: FloatArray, lin_c: FloatArray, gen: FloatArray) -> float:
    """Generalized soil forces -dPi/dchi - dD/dchid of eq. (39), added to gen (n,); returns the soil's
    potential energy Pi. rot0 = A_{-1,0}, e_mat = E(phi) of eq. (35).

    WINKLER: a compression-only Kelvin-Voigt bed at quadrature points of the track footprints: point k is in
    contact while its sink w_k = ground_z - z_k > 0, with the normal force N_k = max(0, k_k w_k - c_k wd_k)
    (Pi = 1/2 sum k_k w_k^2). The grip (the tracks' traction) acts at the same points, only in contact:
    Coulomb friction on the normal load, regularised, -mu N_k s(|v_k| / (2 v_s)) v_k / |v_k| on the point's
    horizontal velocity v_k, with IPC's C1 friction mollifier s(u) = 2u - u^2 below u = 1 and 1 beyond (Li et
    al., Incremental Potential Contact, ACM Trans. Graph. 39(4), 2020): the slope mu N_k / v_s at rest,
    exactly mu N_k once sliding faster than 2 v_s; it only ever dissipates. grip = [mu, v_s (m/s)].
    LINEAR: Pi = 1/2 chi^T K chi, D = 1/2 chid^T C chid.
    """
    energy = 0.0
    if mode == RIGID:
        return energy
    if mode == LINEAR:
        for i in range(6):
            gen[i] += -lin_k[i] * q[i] - lin_c[i] * qd[i]
            energy += 0.5 * lin_k[i] * q[i] * q[i]
        return energy
    w0, w1, w2 = _mv(e_mat, qd[3], qd[4], qd[5])      # omega_0^(0), eq. (35)
    # a point r of frame 0 moves at qd[0:3] + A_{-1,0} (omega x r) = qd[0:3] + B r in the world, B = A_{-1,0} ~omega
    b00, b01, b02 = _c3(rot0[0, 0], rot0[0, 1], rot0[0, 2], w0, w1, w2)   # row i of B: (row i of A) x omega
    b10, b11, b12 = _c3(rot0[1, 0], rot0[1, 1], rot0[1, 2], w0, w1, w2)
    b20, b21, b22 = _c3(rot0[2, 0], rot0[2, 1], rot0[2, 2], w0, w1, w2)
    a20, a21, a22 = rot0[2, 0], rot0[2, 1], rot0[2, 2]
    mu = grip[0]
    to_u = 0.5 / grip[1]                               # u = |v| / (2 v_s)
    s0, s1, s2 = 0.0, 0.0, 0.0                         # sum of the points' world forces f
    f00, f01, f02, f10, f11, f12, f20, f21, f22 = 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0   # sum of f r^T
    for k in range(contact_pts.shape[0]):
        r0, r1, r2 = contact_pts[k, 0], contact_pts[k, 1], contact_pts[k, 2]
        sink = ground_z - (q[2] + a20 * r0 + a21 * r1 + a22 * r2)
        if sink <= 0.0:
            continue
        vx = qd[0] + b00 * r0 + b01 * r1 + b02 * r2   # the point's world velocity
        vy = qd[1] + b10 * r0 + b11 * r1 + b12 * r2
        vz = qd[2] + b20 * r0 + b21 * r1 + b22 * r2
        fz = max(0.0, contact_k[k] * sink - contact_c[k] * vz)
        energy += 0.5 * contact_k[k] * sink * sink
        speed = math.sqrt(vx * vx + vy * vy)
        if speed * to_u < 1.0:                         # mu N s(u) / |v|, s(u) / |v| = (2 - u) / (2 v_s)
            g = mu * fz * (2.0 - speed * to_u) * to_u
        else:
            g = mu * fz / speed
        fx = -g * vx
        fy = -g * vy
        s0 += fx
        s1 += fy
        s2 += fz
        f00 += fx * r0
        f01 += fx * r1
        f02 += fx * r2
        f10 += fy * r0
        f11 += fy * r1
        f12 += fy * r2
        f20 += fz * r0
        f21 += fz * r1
        f22 += fz * r2
    # the moment about C0 in frame 0: sum r x (A^T f) = the axial vector of the skew part of A^T sum f r^T
    g00, g01, g02 = _mtv(rot0, f00, f10, f20)          # columns of A^T F
    g10, g11, g12 = _mtv(rot0, f01, f11, f21)
    g20, g21, g22 = _mtv(rot0, f02, f12, f22)
    m0 = g12 - g21
    m1 = g20 - g02
    m2 = g01 - g10
    g3, g4, g5 = _mtv(e_mat, m0, m1, m2)
    gen[0] += s0
    gen[1] += s1
    gen[2] += s2
    gen[3] += g3
    gen[4] += g4
    gen[5] += g5
    return energy


@njit(cache=_CACHE)
def soil_foundation_forces(q: FloatArray, qd: FloatArray, mode: int, rot0: FloatArray, contact_pts: FloatArray,
                           contact_k: FloatArray, contact_c: FloatArray, ground_z: float, grip: FloatArray,
                           lin_k: FloatArray, lin_c: FloatArray) -> tuple[FloatArray, float]:
    """The generalized soil forces (n,) of :func:`_soil_foundation_into` and the soil's potential energy."""
    gen = np.zeros(q.shape[0])
    if mode == RIGID:
        return gen, 0.0
    q, qd = contiguous(q), contiguous(qd)
    e_mat, _ = bryant_rate_matrix(q[3:6], qd[3:6])
    energy = _soil_foundation_into(q, qd, mode, rot0, e_mat, contact_pts, contact_k, contact_c, ground_z, grip,
                                   lin_k, lin_c, gen)
    return gen, energy
