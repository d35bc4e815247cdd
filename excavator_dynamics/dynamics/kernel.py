"""Compiled kernels of the Kane's-equation model (Šalinić, Bošković, Nikolić 2014).

Everything here works in the paper's frames (see docs/frames.md) on plain arrays, so that numba can
compile it; `model.py` is the typed, documented face of it. Bodies p = 0..4 are V0 chassis, V1 platform,
V2 boom, V3 arm, V4 bucket. Vectors carry the frame of their body (the paper's superscript (p)).

The generalized speeds are the time derivatives of the generalized coordinates:
rigid foundation ``q = [q1..q4]``; deformable ``q = [x, y, z, phi1, phi2, phi3, q1..q4]``.
"""
from __future__ import annotations

import math

import numpy as np

from ..conventions import FloatArray

# The names imported from here by other modules, re-exported explicitly (`name as name`, for mypy).
from .foundation import LINEAR as LINEAR
from .foundation import RIGID as RIGID
from .foundation import WINKLER as WINKLER
from .foundation import _soil_foundation_into
from .foundation import soil_foundation_forces as soil_foundation_forces
from .jit import njit as njit
from .packing import unpack
from .rotations import (  # noqa: F401
    _bryant_into,
    _bryant_of_into,
    _bryant_rate_of_into,
    bryant,
    bryant_rate_matrix,
    rodrigues,
)
from .rotations import _bryant_rate_into as _bryant_rate_into
from .rotations import _c3 as _c3
from .rotations import _mtv as _mtv
from .rotations import _mv as _mv
from .rotations import _rodrigues_into as _rodrigues_into
from .rotations import quaternion_xyzw as quaternion_xyzw
from .views import contiguous, keep_alive, unowned, window

_CACHE = True


@njit(cache=_CACHE)
def add_point_mass(mass: FloatArray, com: FloatArray, inertia: FloatArray, body: int, base_mass: float,
                   base_com: FloatArray, base_inertia: FloatArray, point_mass: float, point: FloatArray) -> None:
    """Body `body` of (mass, com, inertia) becomes its base values plus a point mass at `point`: the total
    mass, mass centre and centroidal inertia (parallel axes), written in place."""
    total = base_mass + point_mass
    for r in range(3):
        com[body, r] = (base_mass * base_com[r] + point_mass * point[r]) / total
    d1 = base_com - com[body]
    d2 = point - com[body]
    n1 = d1[0] * d1[0] + d1[1] * d1[1] + d1[2] * d1[2]
    n2 = d2[0] * d2[0] + d2[1] * d2[1] + d2[2] * d2[2]
    for r in range(3):
        for c in range(3):
            inertia[body, r, c] = base_inertia[r, c] - base_mass * d1[r] * d1[c] - point_mass * d2[r] * d2[c]
        inertia[body, r, r] += base_mass * n1 + point_mass * n2
    mass[body] = total




# -- workspace ---------------------------------------------------------------------------------------------
# The kernels below allocate nothing in their loops: each compiled entry takes one float64 scratch array
# (`ws`, of `workspace_size(n)`) and carves its arrays out of it, so that a call costs one allocation.
@njit(cache=_CACHE, inline='always')
def workspace_size(n: int) -> int:
    """Length of the scratch array of an evaluation with n generalized coordinates."""
    return 177 + 47 * n + 2 * n * n        # kinematics, I jw, cylinders, M, its factor, f, jk, ds, RK4 stages


@njit(cache=_CACHE, inline='always')
def _kin_views(ws: FloatArray,
               n: int) -> tuple[FloatArray, ...]:
    """The kinematics' arrays (see :func:`kinematics`) as views into ws, plus A^r_i (arot[i], i = 1..4)."""
    rot = window(ws, 0, (5, 3, 3))
    arot = window(ws, 45, (5, 3, 3))
    r_o = window(ws, 90, (5, 3))
    r_c = window(ws, 105, (5, 3))
    omega = window(ws, 120, (5, 3))
    eps_b = window(ws, 135, (5, 3))
    acc_b = window(ws, 150, (5, 3))
    jw = window(ws, 165, (5, 3, n))
    jv = window(ws, 165 + 15 * n, (5, 3, n))
    return rot, arot, r_o, r_c, omega, jw, jv, eps_b, acc_b


@njit(cache=_CACHE)
def _kinematics_into(q: FloatArray, qd: FloatArray, mode: int, ell: FloatArray, ell_c: FloatArray, axes: FloatArray,
                     ws: FloatArray) -> None:
    """Recursive kinematics, eqs. (4)-(7) with (10)-(11), and (34)-(37) on the deformable foundation, into
    the views of :func:`_kin_views` (see :func:`kinematics` for what they hold)."""
    if q.shape[0] == 10:
        _kinematics_10(q, qd, ell, ell_c, axes, ws)
    else:
        _kinematics_4(q, qd, ell, ell_c, axes, ws)


@njit(cache=_CACHE)
def _kinematics_4(q: FloatArray, qd: FloatArray, ell: FloatArray, ell_c: FloatArray, axes: FloatArray,
                  ws: FloatArray) -> None:
    """:func:`_kinematics_n` on the rigid foundation (n = 4)."""
    _kinematics_n(4, q, qd, ell, ell_c, axes, ws)


@njit(cache=_CACHE)
def _kinematics_10(q: FloatArray, qd: FloatArray, ell: FloatArray, ell_c: FloatArray, axes: FloatArray,
                   ws: FloatArray) -> None:
    """:func:`_kinematics_n` on the deformable foundation (n = 10)."""
    _kinematics_n(10, q, qd, ell, ell_c, axes, ws)


@njit(cache=_CACHE, inline='always')
def _kinematics_n(n: int, q: FloatArray, qd: FloatArray, ell: FloatArray, ell_c: FloatArray, axes: FloatArray,
                  ws: FloatArray) -> None:
    """:func:`_kinematics_into` for n (4: rigid, 10: deformable foundation) coordinates, inlined where n is
    a constant, so that the compiler knows every loop's length and every view's strides."""
    j0 = n - 4
    tr = 0 if j0 == 0 else 3
    rot, arot, r_o, r_c, omega, jw, jv, eps_b, acc_b = _kin_views(ws, n)
    for r in range(3):
        r_o[0, r] = 0.0
        r_c[0, r] = 0.0
        omega[0, r] = 0.0
        eps_b[0, r] = 0.0
        acc_b[0, r] = 0.0
        for c in range(n):
            jw[0, r, c] = 0.0
            jv[0, r, c] = 0.0
    if j0 == 0:
        for r in range(3):
            for c in range(3):
                rot[0, r, c] = 1.0 if r == c else 0.0
    else:
        c2, s2, c3, s3 = math.cos(q[4]), math.sin(q[4]), math.cos(q[5]), math.sin(q[5])
        _bryant_of_into(math.cos(q[3]), math.sin(q[3]), c2, s2, c3, s3, rot[0])
        e_mat = arot[0]
        _bryant_rate_of_into(c2, s2, c3, s3, qd[3:6], e_mat, eps_b[0])   # eq. (36), the part without phidd
        for r in range(3):
            r_o[0, r] = q[r]
            r_c[0, r] = q[r]
            for c in range(3):
                omega[0, r] += e_mat[r, c] * qd[3 + c]  # eq. (35)
                jw[0, r, 3 + c] = e_mat[r, c]
                jv[0, r, c] = rot[0, c, r]             # eq. (37)
    for i in range(1, 5):
        a = arot[i]
        _rodrigues_into(axes[i], q[j0 + i - 1], a)    # A^r_i = A_{i-1,i}, eq. (1)
        e0, e1, e2 = axes[i, 0], axes[i, 1], axes[i, 2]
        d0 = ell[i - 1, 0] - ell_c[i - 1, 0]           # C_{i-1} O_i in frame i-1
        d1 = ell[i - 1, 1] - ell_c[i - 1, 1]
        d2 = ell[i - 1, 2] - ell_c[i - 1, 2]
        c0, c1, c2 = ell_c[i, 0], ell_c[i, 1], ell_c[i, 2]
        w0, w1, w2 = omega[i - 1, 0], omega[i - 1, 1], omega[i - 1, 2]
        qdi = qd[j0 + i - 1]
        o0, o1, o2 = _mtv(a, w0, w1, w2)
        o0 += qdi * e0                                 # eq. (4)
        o1 += qdi * e1
        o2 += qdi * e2
        omega[i, 0], omega[i, 1], omega[i, 2] = o0, o1, o2
        ncol = j0 + i
        for kk in range(tr):                           # the chassis translations: jw = 0, jv = A_{-1,i}^T e_kk
            jv[i, 0, kk], jv[i, 1, kk], jv[i, 2, kk] = _mtv(a, jv[i - 1, 0, kk], jv[i - 1, 1, kk], jv[i - 1, 2, kk])
            for r in range(3):
                jw[i, r, kk] = 0.0
        for kk in range(tr, ncol - 1):                 # eqs. (10), (11): d/dqd of (4), (6)
            pw0, pw1, pw2 = jw[i - 1, 0, kk], jw[i - 1, 1, kk], jw[i - 1, 2, kk]
            nw0, nw1, nw2 = _mtv(a, pw0, pw1, pw2)
            jw[i, 0, kk], jw[i, 1, kk], jw[i, 2, kk] = nw0, nw1, nw2
            x0, x1, x2 = _c3(pw0, pw1, pw2, d0, d1, d2)
            v0, v1, v2 = _mtv(a, jv[i - 1, 0, kk] + x0, jv[i - 1, 1, kk] + x1, jv[i - 1, 2, kk] + x2)
            y0, y1, y2 = _c3(nw0, nw1, nw2, c0, c1, c2)
            jv[i, 0, kk], jv[i, 1, kk], jv[i, 2, kk] = v0 + y0, v1 + y1, v2 + y2
        jw[i, 0, ncol - 1], jw[i, 1, ncol - 1], jw[i, 2, ncol - 1] = e0, e1, e2   # body i-1 does not move with q_i
        jv[i, 0, ncol - 1], jv[i, 1, ncol - 1], jv[i, 2, ncol - 1] = _c3(e0, e1, e2, c0, c1, c2)
        for kk in range(ncol, n):
            for r in range(3):
                jw[i, r, kk] = 0.0
                jv[i, r, kk] = 0.0
        x0, x1, x2 = _c3(w0, w1, w2, e0, e1, e2)        # eq. (5) without qdd
        b0, b1, b2 = _mtv(a, eps_b[i - 1, 0] + qdi * x0, eps_b[i - 1, 1] + qdi * x1, eps_b[i - 1, 2] + qdi * x2)
        eps_b[i, 0], eps_b[i, 1], eps_b[i, 2] = b0, b1, b2
        # eq. (7) without qdd
        x0, x1, x2 = _c3(eps_b[i - 1, 0], eps_b[i - 1, 1], eps_b[i - 1, 2], d0, d1, d2)
        y0, y1, y2 = _c3(w0, w1, w2, d0, d1, d2)
        z0, z1, z2 = _c3(w0, w1, w2, y0, y1, y2)
        u0, u1, u2 = _mtv(a, acc_b[i - 1, 0] + x0 + z0, acc_b[i - 1, 1] + x1 + z1, acc_b[i - 1, 2] + x2 + z2)
        x0, x1, x2 = _c3(b0, b1, b2, c0, c1, c2)
        y0, y1, y2 = _c3(o0, o1, o2, c0, c1, c2)
        z0, z1, z2 = _c3(o0, o1, o2, y0, y1, y2)
        acc_b[i, 0], acc_b[i, 1], acc_b[i, 2] = u0 + x0 + z0, u1 + x1 + z1, u2 + x2 + z2
        for r in range(3):
            for c in range(3):
                rot[i, r, c] = rot[i - 1, r, 0] * a[0, c] + rot[i - 1, r, 1] * a[1, c] + rot[i - 1, r, 2] * a[2, c]
        l0, l1, l2 = _mv(rot[i - 1], ell[i - 1, 0], ell[i - 1, 1], ell[i - 1, 2])
        r_o[i, 0], r_o[i, 1], r_o[i, 2] = r_o[i - 1, 0] + l0, r_o[i - 1, 1] + l1, r_o[i - 1, 2] + l2
        l0, l1, l2 = _mv(rot[i], c0, c1, c2)
        r_c[i, 0], r_c[i, 1], r_c[i, 2] = r_o[i, 0] + l0, r_o[i, 1] + l1, r_o[i, 2] + l2


@njit(cache=_CACHE)
def kinematics(q: FloatArray, qd: FloatArray, mode: int, ell: FloatArray, ell_c: FloatArray,
               axes: FloatArray) -> tuple[FloatArray, ...]:
    """Recursive kinematics, eqs. (4)-(7) with (10)-(11), and (34)-(37) on the deformable foundation.

    Returns, for p = 0..4: R[p] = A_{-1,p}; r_o[p] the world position of the body frame origin (C0 for
    p = 0, O_p otherwise); r_c[p] of the mass centre C_p; omega[p]^(p); the partial angular velocities
    jw[p] = d omega_p / d qd and partial velocities jv[p] = d V_Cp / d qd (3 x n, frame p); and the
    velocity-product parts eps_b[p], acc_b[p] of epsilon_p and a_Cp (the terms of (5), (7) without qdd).
    """
    n = q.shape[0]
    ws = np.empty(workspace_size(n))
    _kinematics_into(contiguous(q), contiguous(qd), mode, unowned(ell), unowned(ell_c), unowned(axes), ws)
    o = 165 + 30 * n
    return (ws[0:45].reshape((5, 3, 3)), ws[90:105].reshape((5, 3)), ws[105:120].reshape((5, 3)),
            ws[120:135].reshape((5, 3)), ws[165:165 + 15 * n].reshape((5, 3, n)),
            ws[165 + 15 * n:o].reshape((5, 3, n)), ws[135:150].reshape((5, 3)), ws[150:165].reshape((5, 3)))


@njit(cache=_CACHE, inline='always')
def _four_bar_into(a4: FloatArray, anchors: FloatArray, links: FloatArray, branch: float, ell3: FloatArray,
                   e4: FloatArray, a6: FloatArray, a6d: FloatArray) -> float:
    """Bucket four-bar A8 O4 A7 A6 (Fig. 6) closed by vectors, eqs. (23)-(31), in the arm frame (3), with
    a4 = A^r_4. A6^(3) into a6, dA6/dq4 into a6d; returns the sine of the transmission angle at A6 (zero at
    a singular position)."""
    a8 = anchors[7]
    r0, r1, r2 = _mv(a4, anchors[6, 0], anchors[6, 1], anchors[6, 2])   # O4 A7, frame 3
    a7y, a7z = ell3[1] + r1, ell3[2] + r2
    _, a7d1, a7d2 = _c3(e4[0], e4[1], e4[2], r0, r1, r2)
    dy, dz = a7y - a8[1], a7z - a8[2]
    p = math.sqrt(dy * dy + dz * dz)                   # the diagonal p of eq. (29)
    side, link = links[0], links[1]                    # |A8 A6| (p6) and |A7 A6| (p9)
    along = (side * side - link * link + p * p) / (2.0 * p)
    h2 = side * side - along * along
    h = math.sqrt(h2) if h2 > 0.0 else math.nan      # nan: the four-bar cannot close here
    uy, uz = dy / p, dz / p
    a6[0] = a8[0]
    a6[1] = a8[1] + along * uy - branch * h * uz
    a6[2] = a8[2] + along * uz + branch * h * uy
    # d/dq4 of |A6 - A8| = p6 and |A6 - A7| = p9: (A6 - A8).dA6 = 0, (A6 - A7).(dA6 - dA7) = 0
    b1y, b1z = a6[1] - a8[1], a6[2] - a8[2]
    b2y, b2z = a6[1] - a7y, a6[2] - a7z
    det = b1y * b2z - b1z * b2y
    rhs = b2y * a7d1 + b2z * a7d2
    a6d[0] = 0.0
    a6d[1] = -b1z * rhs / det
    a6d[2] = b1y * rhs / det
    return det / (side * link)  # type: ignore[no-any-return]  # an array element: Any to numpy's stubs


@njit(cache=_CACHE)
def four_bar(q4: float, anchors: FloatArray, links: FloatArray, branch: float, ell3: FloatArray,
             e4: FloatArray) -> tuple[FloatArray, FloatArray, float]:
    """A6^(3), dA6/dq4 and the transmission angle's sine at the bucket joint angle q4 (:func:`_four_bar_into`)."""
    a4 = rodrigues(e4, q4)
    a6, a6d = np.empty(3), np.empty(3)
    sin_t = _four_bar_into(a4, anchors, links, branch, ell3, e4, a6, a6d)
    return a6, a6d, sin_t


@njit(cache=_CACHE, inline='always')
def _cylinders_into(anchors: FloatArray, links: FloatArray, branch: float, ell: FloatArray, axes: FloatArray,
                    arot: FloatArray, s: FloatArray, ds: FloatArray, a6: FloatArray) -> float:
    """Cylinder lengths s_12, s_34, s_56 (eqs. (20)-(22)) into s and ds/dq_{i+1} for the joint each one
    drives into ds, from the joint rotations arot[i] = A^r_i; a6 (2, 3) scratch. Returns the four-bar's sine.

    Anchors: rows A1..A8, each in the frame of its body (A1: V1; A2, A3: V2; A4, A5, A8: V3; A7: V4;
    A6 is solved by the four-bar).
    """
    for c in range(2):                                 # HC1 on joint 2 (V1-V2), HC2 on joint 3 (V2-V3)
        body = c + 2
        far = anchors[2 * c + 1]
        f0, f1, f2 = _mv(arot[body], far[0], far[1], far[2])
        near = anchors[2 * c]
        d0 = ell[body - 1, 0] + f0 - near[0]
        d1 = ell[body - 1, 1] + f1 - near[1]
        d2 = ell[body - 1, 2] + f2 - near[2]
        s[c] = math.sqrt(d0 * d0 + d1 * d1 + d2 * d2)
        x0, x1, x2 = _c3(axes[body, 0], axes[body, 1], axes[body, 2], f0, f1, f2)
        ds[c] = (d0 * x0 + d1 * x1 + d2 * x2) / s[c]  # eq. (32): u . d r_A/dq
    sin_t = _four_bar_into(arot[4], anchors, links, branch, ell[3], axes[4], a6[0], a6[1])
    d0, d1, d2 = a6[0, 0] - anchors[4, 0], a6[0, 1] - anchors[4, 1], a6[0, 2] - anchors[4, 2]
    s[2] = math.sqrt(d0 * d0 + d1 * d1 + d2 * d2)
    ds[2] = (d0 * a6[1, 0] + d1 * a6[1, 1] + d2 * a6[1, 2]) / s[2]
    return sin_t


@njit(cache=_CACHE)
def cylinders(qj: FloatArray, anchors: FloatArray, links: FloatArray, branch: float, ell: FloatArray,
              axes: FloatArray) -> tuple[FloatArray, FloatArray, float]:
    """Cylinder lengths s (3,), ds/dq (3,) for the joint each one drives and the four-bar's sine, at the
    joints qj = (q1..q4) (see :func:`_cylinders_into`)."""
    ws = np.empty(51)
    arot = window(ws, 0, (5, 3, 3))
    axes, qj = unowned(axes), unowned(qj)
    for i in range(2, 5):
        _rodrigues_into(axes[i], qj[i - 1], arot[i])
    s = np.empty(3)
    ds = np.empty(3)
    sin_t = _cylinders_into(unowned(anchors), unowned(links), branch, unowned(ell), axes, arot, unowned(s),
                            unowned(ds), window(ws, 45, (2, 3)))
    keep_alive(ws)
    return s, ds, sin_t


@njit(cache=_CACHE, inline='always')
def _add_end_stops(qj: FloatArray, qdj: FloatArray, stop_q: FloatArray, stop_k: FloatArray, stop_c: FloatArray,
                   f: FloatArray, j0: int) -> None:
    """Cylinder end stops as a stiff, damped contact on the joint each cylinder drives (N m), added to f.

    stop_q (3, 2) holds the joint angles at which cylinders 1..3 reach their stroke limits, stop_k and
    stop_c (3, 2) the contact's stiffness and damping there: the cylinder's stiffness times (ds/dq)^2
    at the limit. Acting on the joint rather than along the cylinder keeps the stop stiff up to and past
    the singular position (ds/dq = 0) that lies beyond each stroke limit.
    """
    for c in range(3):
        q = qj[c + 1]
        qd = qdj[c + 1]
        under = stop_q[c, 0] - q
        over = q - stop_q[c, 1]
        tau = 0.0
        if under > 0.0:
            tau = max(0.0, stop_k[c, 0] * under - stop_c[c, 0] * qd)
        elif over > 0.0:
            tau = min(0.0, -stop_k[c, 1] * over - stop_c[c, 1] * qd)
        f[j0 + c + 1] += tau


@njit(cache=_CACHE, inline='always')
def _terms_into(q: FloatArray, qd: FloatArray, p: FloatArray, ws: FloatArray, m_mat: FloatArray, f: FloatArray,
                jk: FloatArray, ds: FloatArray) -> None:
    """Mass matrix M and passive forcing f_p of Kane's equations (8), (38): M qdd = f_p + tau, into m_mat
    and f; the tip Jacobian dV_K/dqd in the world frame (eqs. (16)-(18)) into jk and ds/dq (3,) for the
    actuator map (33) into ds, for the model's bound parameters p.

    f_p = Q_g (13), (39) + soil foundation forces (39) + the cylinder end stops, minus the
    velocity-product part of the generalized inertia forces (9), (40).
    """
    if q.shape[0] == 10:
        _terms_10(q, qd, p, ws, m_mat, f, jk, ds)
    else:
        _terms_4(q, qd, p, ws, m_mat, f, jk, ds)


# The terms are compiled once for each n, as two functions (not inlined into each caller: for a runtime n
# and for each constant one, that cost five times the compile for no measurable speed, issue 19), so that
# two processes can compile them at once (`excavator warm`): the integrators' right-hand side, the per-call
# methods and the control law all call these.
@njit(cache=_CACHE)
def _terms_4(q: FloatArray, qd: FloatArray, p: FloatArray, ws: FloatArray, m_mat: FloatArray, f: FloatArray,
             jk: FloatArray, ds: FloatArray) -> None:
    """:func:`_terms_into` on the rigid foundation (n = 4)."""
    _terms_n(4, q, qd, p, ws, m_mat, f, jk, ds)


@njit(cache=_CACHE)
def _terms_10(q: FloatArray, qd: FloatArray, p: FloatArray, ws: FloatArray, m_mat: FloatArray, f: FloatArray,
              jk: FloatArray, ds: FloatArray) -> None:
    """:func:`_terms_into` on the deformable foundation (n = 10)."""
    _terms_n(10, q, qd, p, ws, m_mat, f, jk, ds)


@njit(cache=_CACHE, inline='always')
def _terms_n(n: int, q: FloatArray, qd: FloatArray, params: FloatArray, ws: FloatArray, m_mat: FloatArray,
             f: FloatArray, jk: FloatArray, ds: FloatArray) -> None:
    """:func:`_terms_into` for n coordinates (a constant, see :func:`_kinematics_n`), the parameters unpacked."""
    (mode, gravity, mass, inertia, ell, ell_c, axes, tip, anchors, links, branch, stop_q, stop_k, stop_c,
     contact_pts, contact_k, contact_c, ground_z, grip, lin_k, lin_c) = unpack(params)
    j0 = n - 4
    if n == 10:
        _kinematics_10(q, qd, ell, ell_c, axes, ws)
    else:
        _kinematics_4(q, qd, ell, ell_c, axes, ws)
    rot, arot, r_o, r_c, omega, jw, jv, eps_b, acc_b = _kin_views(ws, n)
    m_mat, f, jk = window(m_mat, 0, (n, n)), window(f, 0, (n,)), window(jk, 0, (3, n))
    iw = window(ws, 165 + 30 * n, (3, n))
    for kk in range(n):
        for ll in range(n):
            m_mat[kk, ll] = 0.0
        f[kk] = 0.0
    first = 0 if j0 > 0 else 1
    # the chassis translations x, y, z (columns 0..2, deformable): jw_p = 0 and jv_p = A_{-1,p}^T e there, so
    # their block of M is the total mass times I and their rows are sum_p m_p A_{-1,p} jv_p (world frame)
    tr = 0 if j0 == 0 else 3
    for p in range(first, 5):
        ip = inertia[p]
        ncol = 6 if p == 0 else j0 + p                 # body p moves with chi and q1..qp only (V0: chi)
        for kk in range(tr, ncol):
            iw[0, kk], iw[1, kk], iw[2, kk] = _mv(ip, jw[p, 0, kk], jw[p, 1, kk], jw[p, 2, kk])
        mp = mass[p]
        for kk in range(tr, ncol):                     # eq. (9), the qdd terms: M
            for ll in range(kk, ncol):
                v = mp * (jv[p, 0, kk] * jv[p, 0, ll] + jv[p, 1, kk] * jv[p, 1, ll] + jv[p, 2, kk] * jv[p, 2, ll])
                v += jw[p, 0, kk] * iw[0, ll] + jw[p, 1, kk] * iw[1, ll] + jw[p, 2, kk] * iw[2, ll]
                m_mat[kk, ll] += v
        for kk in range(tr):
            m_mat[kk, kk] += mp
        if tr > 0 and p > 0:                           # V0's rotations do not move C0
            for ll in range(3, ncol):
                u0, u1, u2 = _mv(rot[p], jv[p, 0, ll], jv[p, 1, ll], jv[p, 2, ll])
                m_mat[0, ll] += mp * u0
                m_mat[1, ll] += mp * u1
                m_mat[2, ll] += mp * u2
        w0, w1, w2 = omega[p, 0], omega[p, 1], omega[p, 2]
        h0, h1, h2 = _mv(ip, w0, w1, w2)
        x0, x1, x2 = _c3(w0, w1, w2, h0, h1, h2)
        e0, e1, e2 = _mv(ip, eps_b[p, 0], eps_b[p, 1], eps_b[p, 2])
        t0, t1, t2 = e0 + x0, e1 + x1, e2 + x2          # I eps + omega x I omega, velocity part of (9)
        g0 = mp * (-gravity * rot[p, 2, 0] - acc_b[p, 0])   # m ([0, 0, -g]^(p) - a), eqs. (13), (9)
        g1 = mp * (-gravity * rot[p, 2, 1] - acc_b[p, 1])
        g2 = mp * (-gravity * rot[p, 2, 2] - acc_b[p, 2])
        for kk in range(ncol):
            f[kk] += (jv[p, 0, kk] * g0 + jv[p, 1, kk] * g1 + jv[p, 2, kk] * g2
                      - jw[p, 0, kk] * t0 - jw[p, 1, kk] * t1 - jw[p, 2, kk] * t2)
    for kk in range(n):
        for ll in range(kk):
            m_mat[kk, ll] = m_mat[ll, kk]
    _soil_foundation_into(q, qd, mode, rot[0], arot[0], contact_pts, contact_k, contact_c, ground_z, grip,
                          lin_k, lin_c, f)          # arot[0] holds E(phi) on the deformable foundation
    _add_end_stops(q[j0:], qd[j0:], stop_q, stop_k, stop_c, f, j0)
    o = 165 + 33 * n                                   # the cylinders' scratch: s (3,), A6 and dA6/dq4
    _cylinders_into(anchors, links, branch, ell, axes, arot, window(ws, o, (3,)), ds, window(ws, o + 3, (2, 3)))
    r0, r1, r2 = tip[0] - ell_c[4, 0], tip[1] - ell_c[4, 1], tip[2] - ell_c[4, 2]
    for kk in range(n):                                # eq. (18), world frame
        x0, x1, x2 = _c3(jw[4, 0, kk], jw[4, 1, kk], jw[4, 2, kk], r0, r1, r2)
        jk[0, kk], jk[1, kk], jk[2, kk] = _mv(rot[4], jv[4, 0, kk] + x0, jv[4, 1, kk] + x1, jv[4, 2, kk] + x2)


@njit(cache=_CACHE)
def dynamics_terms(q: FloatArray, qd: FloatArray,
                   p: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
    """(M, f_p, dV_K/dqd, ds/dq) of :func:`_terms_into` as new arrays; p: the model's bound parameters."""
    n = q.shape[0]
    m_mat, f, jk, ds = np.empty((n, n)), np.empty(n), np.empty((3, n)), np.empty(3)
    ws = np.empty(workspace_size(n))
    _terms_into(unowned(q), unowned(qd), p, ws, unowned(m_mat), unowned(f), unowned(jk), unowned(ds))
    keep_alive(ws)
    return m_mat, f, jk, ds


@njit(cache=_CACHE, inline='always')
def _cholesky_solve_into(a: FloatArray, b: FloatArray, l: FloatArray, x: FloatArray) -> None:
    """Solve a x = b for a small symmetric positive definite a (the mass matrix); l (n, n) scratch."""
    n = b.shape[0]
    if n == 10:
        _cholesky_n(10, a, b, l, x)
    elif n == 4:
        _cholesky_n(4, a, b, l, x)
    else:
        _cholesky_n(n, a, b, l, x)


@njit(cache=_CACHE, inline='always')
def _cholesky_n(n: int, a: FloatArray, b: FloatArray, l: FloatArray, x: FloatArray) -> None:
    """:func:`_cholesky_solve_into` for a constant n: a = L L^T column by column (the rows of a column are
    independent), then the two triangular solves into x."""
    a, b, l, x = window(a, 0, (n, n)), window(b, 0, (n,)), window(l, 0, (n, n)), window(x, 0, (n,))
    for j in range(n):
        acc = a[j, j]
        for k in range(j):
            acc -= l[j, k] * l[j, k]
        d = math.sqrt(acc)
        l[j, j] = d
        for i in range(j + 1, n):
            acc = a[i, j]
            for k in range(j):
                acc -= l[i, k] * l[j, k]
            l[i, j] = acc / d
    for i in range(n):                                 # forward, then back substitution, in x
        acc = b[i]
        for k in range(i):
            acc -= l[i, k] * x[k]
        x[i] = acc / l[i, i]
    for i in range(n - 1, -1, -1):
        acc = x[i]
        for k in range(i + 1, n):
            acc -= l[k, i] * x[k]
        x[i] = acc / l[i, i]


@njit(cache=_CACHE, inline='always')
def _solve_views(ws: FloatArray, n: int) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray, FloatArray, int]:
    """M, f, dV_K/dqd, ds and the Cholesky factor of an evaluation, as views into ws (after the terms')."""
    o = 174 + 33 * n
    m_mat = window(ws, o, (n, n))
    chol = window(ws, o + n * n, (n, n))
    o += 2 * n * n
    f = window(ws, o, (n,))
    jk = window(ws, o + n, (3, n))
    ds = window(ws, o + 4 * n, (3,))
    return m_mat, chol, f, jk, ds, o + 4 * n + 3


@njit(cache=_CACHE)
def _accelerations_into(p: FloatArray, q: FloatArray, qd: FloatArray, actuators: FloatArray, tip_force: FloatArray,
                        ws: FloatArray, qdd: FloatArray) -> None:
    """Forward dynamics qdd from the actuators (slew torque N m, three cylinder forces N) and the
    digging resistance at K (world frame, N) into qdd: the right-hand side the integrators evaluate.

    The model comes as its bound parameter array p (packing.py), unpacked here: a call that passed the
    21 parameter arrays would pass some two hundred machine words, and cost a tenth of the evaluation.
    """
    if q.shape[0] == 10:
        _accelerations_n(10, q, qd, actuators, tip_force, p, ws, qdd)
    else:
        _accelerations_n(4, q, qd, actuators, tip_force, p, ws, qdd)


@njit(cache=_CACHE, inline='always')
def _record_into(p: FloatArray, q: FloatArray, qd: FloatArray, actuators: FloatArray, tip_force: FloatArray,
                 ws: FloatArray, ring: FloatArray, period: int, step: int) -> None:
    """The sensors' record of physics step ``step`` if it is a multiple of ``period`` (> 0): the step, q, qd
    and qdd, the accelerations of :func:`_accelerations_into` at the actuators and tip force held, into row
    (step // period) % rows of ``ring`` (conventions.record_offsets; the circuit's columns are not touched)."""
    if period <= 0 or step % period != 0:
        return
    n = q.shape[0]
    at = ((step // period) % ring.shape[0]) * ring.shape[1]
    row = window(ring, at, (1 + 3 * n,))
    row[0] = step
    for i in range(n):
        row[1 + i] = q[i]
        row[1 + n + i] = qd[i]
    _accelerations_into(p, q, qd, actuators, tip_force, ws, window(ring, at + 1 + 2 * n, (n,)))


@njit(cache=_CACHE, inline='always')
def _accelerations_n(n: int, q: FloatArray, qd: FloatArray, actuators: FloatArray, tip_force: FloatArray, p: FloatArray,
                     ws: FloatArray, qdd: FloatArray) -> None:
    """:func:`_accelerations_into` for n coordinates (a constant); p: the bound parameters."""
    j0 = n - 4
    m_mat, chol, f, jk, ds, _ = _solve_views(ws, n)
    if n == 10:
        _terms_10(q, qd, p, ws, m_mat, f, jk, ds)
    else:
        _terms_4(q, qd, p, ws, m_mat, f, jk, ds)
    f[j0] += actuators[0]                                                  # eq. (14)
    for c in range(3):
        f[j0 + c + 1] += actuators[c + 1] * ds[c]                          # eq. (33)
    for kk in range(n):                                                    # eq. (17)
        f[kk] += jk[0, kk] * tip_force[0] + jk[1, kk] * tip_force[1] + jk[2, kk] * tip_force[2]
    _cholesky_n(n, m_mat, f, chol, qdd)


@njit(cache=_CACHE)
def _rk4_into(p: FloatArray, q: FloatArray, qd: FloatArray, dt: float, steps: int, actuators: FloatArray,
              tip_force: FloatArray, ws: FloatArray, q_out: FloatArray, qd_out: FloatArray) -> None:
    """Classical fourth-order Runge-Kutta, `steps` fixed steps of dt seconds with constant inputs, from
    (q, qd) into (q_out, qd_out) (which may be q and qd themselves); p: the bound parameters."""
    n = q.shape[0]
    _, _, _, _, _, o = _solve_views(ws, n)
    st = window(ws, o, (10, n))
    y, v, ys, vs, k1v, k2v, k3v, k4v, k2q, k3q = (st[0], st[1], st[2], st[3], st[4], st[5], st[6], st[7],
                                                  st[8], st[9])
    h = 0.5 * dt
    w = dt / 6.0
    for i in range(n):
        y[i] = q[i]
        v[i] = qd[i]
    for _ in range(steps):
        _accelerations_into(p, y, v, actuators, tip_force, ws, k1v)
        for i in range(n):
            ys[i] = y[i] + h * v[i]
            vs[i] = v[i] + h * k1v[i]
            k2q[i] = vs[i]
        _accelerations_into(p, ys, vs, actuators, tip_force, ws, k2v)
        for i in range(n):
            ys[i] = y[i] + h * k2q[i]
            vs[i] = v[i] + h * k2v[i]
            k3q[i] = vs[i]
        _accelerations_into(p, ys, vs, actuators, tip_force, ws, k3v)
        for i in range(n):
            ys[i] = y[i] + dt * k3q[i]
            vs[i] = v[i] + dt * k3v[i]
        _accelerations_into(p, ys, vs, actuators, tip_force, ws, k4v)
        for i in range(n):                             # vs holds k4q
            y[i] = y[i] + w * (v[i] + 2.0 * k2q[i] + 2.0 * k3q[i] + vs[i])
            v[i] = v[i] + w * (k1v[i] + 2.0 * k2v[i] + 2.0 * k3v[i] + k4v[i])
    for i in range(n):
        q_out[i] = y[i]
        qd_out[i] = v[i]


@njit(cache=_CACHE)
def rk4_steps(p: FloatArray, q: FloatArray, qd: FloatArray, dt: float, steps: int, actuators: FloatArray,
              tip_force: FloatArray) -> tuple[FloatArray, FloatArray]:
    """:func:`_rk4_into` returning the new (q, qd) as new arrays."""
    n = q.shape[0]
    q_out, qd_out = np.empty(n), np.empty(n)
    ws = np.empty(workspace_size(n))
    _rk4_into(p, unowned(q), unowned(qd), dt, steps, unowned(actuators), unowned(tip_force), ws,
              unowned(q_out), unowned(qd_out))
    return q_out, qd_out


@njit(cache=_CACHE)
def _tip_state_into(q: FloatArray, qd: FloatArray, mode: int, ell: FloatArray, ell_c: FloatArray, axes: FloatArray,
                    tip: FloatArray, ws: FloatArray, position: FloatArray, velocity: FloatArray,
                    rotation: FloatArray) -> None:
    """K's world position and velocity (eq. (16)) and the bucket's rotation A_{-1,4}, into the outputs."""
    _kinematics_into(q, qd, mode, ell, ell_c, axes, ws)
    n = q.shape[0]
    rot, _, r_o, _, omega, _, jv, _, _ = _kin_views(ws, n)
    r = rot[4]
    p0, p1, p2 = _mv(r, tip[0], tip[1], tip[2])
    position[0], position[1], position[2] = r_o[4, 0] + p0, r_o[4, 1] + p1, r_o[4, 2] + p2
    v0 = v1 = v2 = 0.0                                 # V_C4^(4) = jv_4 qd, then eq. (16)
    for kk in range(n):
        v0 += jv[4, 0, kk] * qd[kk]
        v1 += jv[4, 1, kk] * qd[kk]
        v2 += jv[4, 2, kk] * qd[kk]
    x0, x1, x2 = _c3(omega[4, 0], omega[4, 1], omega[4, 2],
                     tip[0] - ell_c[4, 0], tip[1] - ell_c[4, 1], tip[2] - ell_c[4, 2])
    velocity[0], velocity[1], velocity[2] = _mv(r, v0 + x0, v1 + x1, v2 + x2)
    for i in range(3):
        for c in range(3):
            rotation[i, c] = r[i, c]


@njit(cache=_CACHE)
def tip_state(q: FloatArray, qd: FloatArray, mode: int, ell: FloatArray, ell_c: FloatArray, axes: FloatArray,
              tip: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray]:
    """(position (3,), velocity (3,), rotation (3, 3)) of :func:`_tip_state_into` as new arrays."""
    position, velocity, rotation = np.empty(3), np.empty(3), np.empty((3, 3))
    ws = np.empty(workspace_size(q.shape[0]))
    _tip_state_into(unowned(q), unowned(qd), mode, unowned(ell), unowned(ell_c), unowned(axes), unowned(tip),
                    ws, unowned(position), unowned(velocity), unowned(rotation))
    return position, velocity, rotation


@njit(cache=_CACHE)
def repeat_accelerations(count: int, p: FloatArray, q: FloatArray, qd: FloatArray, actuators: FloatArray,
                         tip_force: FloatArray) -> float:
    """`count` evaluations of :func:`_accelerations_into` in compiled code, for the benchmark."""
    acc = 0.0
    ws = np.empty(workspace_size(q.shape[0]))
    qdd = np.empty(q.shape[0])
    for _ in range(count):
        _accelerations_into(p, unowned(q), unowned(qd), unowned(actuators), unowned(tip_force), ws, unowned(qdd))
        acc += qdd[0]
    return acc
