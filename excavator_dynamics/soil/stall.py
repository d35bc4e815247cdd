"""The digging resistance as a set-valued force at the simulator's step: the bucket sticks or slides.

Like Coulomb friction, the resistance F_w of Reece's equation does not depend on the speed: a tip that moves
meets F = −F_w L t^ (t^ its direction of travel, L t^ = cos δ t^ − sin δ n^ resolving it as eq. (15),
:func:`~excavator_dynamics.soil.resistance._resolved_into`), a tip at rest meets whatever force holds it
there, as long as that lies in the set {−F_w L s : |s| ≤ 1}. The step decides it at the velocity level, as
Moreau's time-stepping does for friction: with the tip's velocity V, its acceleration a without the soil
(the actuators' command, gravity, everything else, held over the step) and the tip's inverse inertia
W = J M⁻¹ Jᵀ (3 x 3), the velocity at the step's end is V⁺ = V + dt (a + W F), and

    stick: V⁺ = 0,                            F = −W⁻¹ (V + dt a) / dt   if |L⁻¹ F| ≤ F_w
    slip:  V⁺ = λ t^, λ > 0,                  F = −F_w L t^,  (λ I + dt F_w W L) t^ = V + dt a

a 1-D root in λ (|t^| = 1), found by a bracketed Newton iteration. The RK4 step then holds F over the step.
F·V⁺ ≤ 0 either way: the soil never gives energy back (docs/soil.md, "Stall"). No ROS import.
"""
from __future__ import annotations

import math

from ..conventions import FloatArray
from ..dynamics import kernel as _kernel
from ..dynamics.jit import njit
from ..dynamics.packing import unpack as _unpack
from ..dynamics.views import window
from .payload import _S_EX, _S_STUCK
from .resistance import _COS_D, _MODE, _SIN_D, _magnitude_kernel, _paper_into, _resolved_into

#: A step in the soil is decided again and redone if its tip ends this far off the prediction (m/s): above
#: the prediction's own error (the change of the tip's acceleration over a step, ~1e-6 m/s with the error
#: carried), well below the stall's 1 mm/s.
REDO_M_S = 1e-5
#: ... and a sliding tip's if it ends off by more than this fraction of its speed too (its force's direction
#: is the prediction's: an event within the step, not the prediction's own error, turns it).
REDO_SLIDING = 0.1
#: The stage scratch of :func:`_soil_rk4_step` is STAGE_SIZE + 6 n floats.
STAGE_SIZE = 66


@njit(cache=True)
def _solve3_into(a: FloatArray, b: FloatArray, x: FloatArray) -> float:
    """x = a⁻¹ b for a 3 x 3 a by its adjugate; returns det(a) (x untouched when it is 0)."""
    c00 = a[1, 1] * a[2, 2] - a[1, 2] * a[2, 1]
    c01 = a[1, 2] * a[2, 0] - a[1, 0] * a[2, 2]
    c02 = a[1, 0] * a[2, 1] - a[1, 1] * a[2, 0]
    det = a[0, 0] * c00 + a[0, 1] * c01 + a[0, 2] * c02
    if det == 0.0:
        return det  # type: ignore[no-any-return]  # an array element: Any to numpy's stubs
    c10 = a[0, 2] * a[2, 1] - a[0, 1] * a[2, 2]
    c11 = a[0, 0] * a[2, 2] - a[0, 2] * a[2, 0]
    c12 = a[0, 1] * a[2, 0] - a[0, 0] * a[2, 1]
    c20 = a[0, 1] * a[1, 2] - a[0, 2] * a[1, 1]
    c21 = a[0, 2] * a[1, 0] - a[0, 0] * a[1, 2]
    c22 = a[0, 0] * a[1, 1] - a[0, 1] * a[1, 0]
    b0, b1, b2 = b[0], b[1], b[2]
    x[0] = (c00 * b0 + c10 * b1 + c20 * b2) / det
    x[1] = (c01 * b0 + c11 * b1 + c21 * b2) / det
    x[2] = (c02 * b0 + c12 * b1 + c22 * b2) / det
    return det  # type: ignore[no-any-return]  # an array element: Any to numpy's stubs


@njit(cache=True)
def _set_valued_force(p: FloatArray, v: FloatArray, R: FloatArray, grid: FloatArray, prm: FloatArray, time_s: float,
                      payload_m3: float, v_free: FloatArray, w_mat: FloatArray, dt_s: float, scratch: FloatArray,
                      out: FloatArray) -> tuple[float, float]:
    """The soil's force at K (world, N) for the step that starts at K = p moving at v, into ``out``:
    stick or slip as in the module's docstring, v_free = V + dt a the tip's velocity at the step's end
    without the soil, w_mat = J M⁻¹ Jᵀ; ``paper`` and ``none`` as prescribed. scratch: (24,) float64.
    Returns (mean cutting depth m, 1.0 if the tip sticks else 0.0)."""
    if prm[_MODE] == 1.0:
        _paper_into(R, prm, time_s, out)
        return _magnitude_kernel(p, v, R, grid, prm, payload_m3)[1], 0.0
    fw, depth, side = _magnitude_kernel(p, v_free, R, grid, prm, payload_m3)
    out[0] = 0.0
    out[1] = 0.0
    out[2] = 0.0
    if fw <= 0.0:
        return depth, 0.0
    # A(λ) = λ I + c W L, c = dt F_w, L = cos δ I − σ sin δ ~ξ4 (F = −F_w L t^, resistance._resolved_into),
    # σ the face's side for the direction the tip is pushed (v_free), as the rake angle
    cd, sd = prm[_COS_D], prm[_SIN_D] * side
    ex, ey, ez = R[0, 0], R[1, 0], R[2, 0]
    c = dt_s * fw
    wl = window(scratch, 0, (3, 3))
    a = window(scratch, 9, (3, 3))
    t = window(scratch, 18, (3,))
    dtl = window(scratch, 21, (3,))
    for i in range(3):                                 # row i of c W L: c (cos δ w − σ sin δ w ~ξ4), w ~ξ4 = w × ξ4
        w0, w1, w2 = w_mat[i, 0], w_mat[i, 1], w_mat[i, 2]
        k0, k1, k2 = w1 * ez - w2 * ey, w2 * ex - w0 * ez, w0 * ey - w1 * ex
        wl[i, 0] = c * (cd * w0 - sd * k0)
        wl[i, 1] = c * (cd * w1 - sd * k1)
        wl[i, 2] = c * (cd * w2 - sd * k2)
    norm_v = math.sqrt(v_free[0] * v_free[0] + v_free[1] * v_free[1] + v_free[2] * v_free[2])
    if norm_v == 0.0:
        return depth, 1.0                              # nothing pushes: at rest, no force
    # stick: |t(0)| = |(c W L)⁻¹ V⁺_free| <= 1
    det = _solve3_into(wl, v_free, t)
    nt = math.sqrt(t[0] * t[0] + t[1] * t[1] + t[2] * t[2]) if det != 0.0 else math.inf
    stuck = nt <= 1.0
    if not stuck:
        # slip: φ(λ) = 1/|t(λ)| − 1 = 0 on [0, hi]; |t(hi)| < 1 since |A(λ)⁻¹| <= 1/(λ − |c W L|)
        frob = 0.0
        for i in range(3):
            for j in range(3):
                frob += wl[i, j] * wl[i, j]
        lo, hi = 0.0, norm_v + math.sqrt(frob) + 1e-12 * (1.0 + norm_v)
        lam = 0.0
        for _ in range(60):
            for i in range(3):
                for j in range(3):
                    a[i, j] = wl[i, j] + (lam if i == j else 0.0)
            if _solve3_into(a, v_free, t) == 0.0:     # singular W at λ = 0
                lo = lam
                lam = 0.5 * (lo + hi)
                continue
            nt = math.sqrt(t[0] * t[0] + t[1] * t[1] + t[2] * t[2])
            phi = 1.0 / nt - 1.0
            if phi < 0.0:
                lo = lam
            else:
                hi = lam
            if abs(phi) < 1e-12 or hi - lo <= 1e-14 * hi:
                break
            _solve3_into(a, t, dtl)                    # φ'(λ) = tᵀ A⁻¹ t / |t|³
            slope = (t[0] * dtl[0] + t[1] * dtl[1] + t[2] * dtl[2]) / (nt * nt * nt)
            step = lam - phi / slope if slope > 0.0 else -1.0
            lam = step if lo < step < hi else 0.5 * (lo + hi)
        for i in range(3):
            t[i] /= nt
    # F = −F_w L t (t = t^ when sliding, |t| <= 1 when stuck)
    _resolved_into(fw, side, t[0], t[1], t[2], R, prm, out)
    return depth, 1.0 if stuck else 0.0


@njit(cache=True)
def _soil_rk4_step(bound: FloatArray, q: FloatArray, qd: FloatArray, dt_s: float, actuators: FloatArray,
                   tip_force: FloatArray, ws: FloatArray, stage: FloatArray, grid: FloatArray, prm: FloatArray,
                   state: FloatArray, payload_m3: float, time_s: float, q_out: FloatArray,
                   qd_out: FloatArray) -> tuple[float, float]:
    """One RK4 step of the machine with the set-valued soil force decided at its start (:func:`_set_valued_force`)
    and held over it, from (q, qd) into (q_out, qd_out) (which may be q and qd). The first stage's evaluation
    gives the force too: q̈ = q̈_free + M⁻¹ Jᵀ F, so the step costs the four evaluations of a plain RK4 step
    plus three triangular solves. The force goes into tip_force, K's position and rotation at the start into
    stage[0:3], stage[3:12] (K, A_{-1,4}). A step in the soil whose tip ends more than REDO_M_S off the
    first stage's prediction (what that stage could not see changed within the step: an end stop met, a fast
    turn about a stuck K) is decided again from the free end velocity the step found, and redone, at most
    twice. ws: the dynamics' workspace
    (kernel.workspace_size(n)); stage: (STAGE_SIZE + 6 n,) scratch. Returns (mean cutting depth, 1.0 if the
    tip sticks)."""
    n = q.shape[0]
    args = _unpack(bound)
    tip, ell_c = args[7], args[5]
    p, rot = window(stage, 0, (3,)), window(stage, 3, (3, 3))
    k1v = window(stage, 12, (n,))
    y = window(stage, 12 + n, (3, n))                   # M⁻¹ Jᵀ, by rows
    w_mat = window(stage, 12 + 4 * n, (3, 3))
    v, v_free = window(stage, 21 + 4 * n, (3,)), window(stage, 24 + 4 * n, (3,))
    scratch = window(stage, 27 + 4 * n, (24,))
    q0, qd0 = window(stage, 51 + 4 * n, (n,)), window(stage, 51 + 5 * n, (n,))
    pe, ve, re = window(stage, 51 + 6 * n, (3,)), window(stage, 54 + 6 * n, (3,)), window(stage, 57 + 6 * n, (3, 3))
    for i in range(n):
        q0[i], qd0[i] = q[i], qd[i]                    # q_out may be q
    for i in range(3):
        tip_force[i] = 0.0
    _kernel._accelerations_into(bound, q, qd, actuators, tip_force, ws, k1v)     # q̈ without the soil
    m_mat, chol, f, jk, ds, _ = _kernel._solve_views(ws, n)
    rot_all, _, r_o, _, omega, _, _, eps_b, acc_b = _kernel._kin_views(ws, n)
    # K, A_-1,4, V_K = J qd and the velocity-product part of K's acceleration, a_C4 + eps x r + w x (w x r)
    r4 = rot_all[4]
    r0, r1, r2 = tip[0] - ell_c[4, 0], tip[1] - ell_c[4, 1], tip[2] - ell_c[4, 2]
    x0, x1, x2 = _kernel._mv(r4, tip[0], tip[1], tip[2])
    p[0], p[1], p[2] = r_o[4, 0] + x0, r_o[4, 1] + x1, r_o[4, 2] + x2
    w0, w1, w2 = omega[4, 0], omega[4, 1], omega[4, 2]
    u0, u1, u2 = _kernel._c3(w0, w1, w2, r0, r1, r2)
    z0, z1, z2 = _kernel._c3(w0, w1, w2, u0, u1, u2)
    e0, e1, e2 = _kernel._c3(eps_b[4, 0], eps_b[4, 1], eps_b[4, 2], r0, r1, r2)
    g0, g1, g2 = _kernel._mv(r4, acc_b[4, 0] + e0 + z0, acc_b[4, 1] + e1 + z1, acc_b[4, 2] + e2 + z2)
    for i in range(3):
        for c in range(3):
            rot[i, c] = r4[i, c]
        acc, vel = 0.0, 0.0
        for kk in range(n):
            acc += jk[i, kk] * k1v[kk]
            vel += jk[i, kk] * qd[kk]
        v[i] = vel
        # a stuck tip's step ends at -e (e: the last step's error, its end velocity less its target): the
        # prediction's error, the change of a over the step, is carried over (an extrapolation, module docstring)
        err = vel + state[_S_EX + i] if state[_S_STUCK] == 1.0 else 0.0
        state[_S_EX + i] = err
        v_free[i] = vel + err + dt_s * (acc + (g0 if i == 0 else g1 if i == 1 else g2))
        # row i of M⁻¹ Jᵀ: solve L Lᵀ y = J[i] with M's factor from the evaluation
        for r in range(n):
            acc = jk[i, r]
            for kk in range(r):
                acc -= chol[r, kk] * y[i, kk]
            y[i, r] = acc / chol[r, r]
        for r in range(n - 1, -1, -1):
            acc = y[i, r]
            for kk in range(r + 1, n):
                acc -= chol[kk, r] * y[i, kk]
            y[i, r] = acc / chol[r, r]
    for i in range(3):
        for c in range(3):
            acc = 0.0
            for kk in range(n):
                acc += jk[i, kk] * y[c, kk]
            w_mat[i, c] = acc
    depth, stuck = _set_valued_force(p, v, rot, grid, prm, time_s, payload_m3, v_free, w_mat, dt_s, scratch,
                                     tip_force)
    for kk in range(n):
        k1v[kk] += y[0, kk] * tip_force[0] + y[1, kk] * tip_force[1] + y[2, kk] * tip_force[2]
    _rk4_from_first_stage(bound, q0, qd0, dt_s, actuators, tip_force, ws, k1v, q_out, qd_out)
    for _ in range(2):
        if prm[_MODE] != 0.0 or (tip_force[0] == 0.0 and tip_force[1] == 0.0 and tip_force[2] == 0.0):
            break                                      # prescribed, or nothing to decide
        _kernel._tip_state_into(q_out, qd_out, args[0], args[4], ell_c, args[6], tip, ws, pe, ve, re)
        miss, pred = 0.0, 0.0                          # the end velocity less the prediction, V + dt (a + W F)
        for i in range(3):
            end = v_free[i] - state[_S_EX + i] + dt_s * (w_mat[i, 0] * tip_force[0] + w_mat[i, 1] * tip_force[1]
                                                         + w_mat[i, 2] * tip_force[2])
            ve[i] -= end
            miss += ve[i] * ve[i]
            pred += end * end
        if miss <= REDO_M_S * REDO_M_S + REDO_SLIDING * REDO_SLIDING * pred:
            break
        for i in range(3):                             # the free end velocity as the step found it; pe: F before
            v_free[i] += ve[i]
            pe[i] = tip_force[i]
        depth, stuck = _set_valued_force(p, v, rot, grid, prm, time_s, payload_m3, v_free, w_mat, dt_s, scratch,
                                         tip_force)
        for i in range(3):
            pe[i] = tip_force[i] - pe[i]
        for kk in range(n):
            k1v[kk] += y[0, kk] * pe[0] + y[1, kk] * pe[1] + y[2, kk] * pe[2]
        _rk4_from_first_stage(bound, q0, qd0, dt_s, actuators, tip_force, ws, k1v, q_out, qd_out)
    if stuck == 0.0:
        for i in range(3):
            state[_S_EX + i] = 0.0
    return depth, stuck


@njit(cache=True)
def _rk4_from_first_stage(bound: FloatArray, q: FloatArray, qd: FloatArray, dt: float, actuators: FloatArray,
                          tip_force: FloatArray, ws: FloatArray, k1v: FloatArray, q_out: FloatArray,
                          qd_out: FloatArray) -> None:
    """The rest of one classical RK4 step (kernel._rk4_into's) given its first stage's q̈ k1v."""
    n = q.shape[0]
    _, _, _, _, _, o = _kernel._solve_views(ws, n)
    st = window(ws, o, (10, n))
    y, vv, ys, vs, k2v, k3v, k4v, k2q, k3q = st[0], st[1], st[2], st[3], st[5], st[6], st[7], st[8], st[9]
    h = 0.5 * dt
    w = dt / 6.0
    for i in range(n):
        y[i] = q[i]
        vv[i] = qd[i]
        ys[i] = y[i] + h * vv[i]
        vs[i] = vv[i] + h * k1v[i]
        k2q[i] = vs[i]
    _kernel._accelerations_into(bound, ys, vs, actuators, tip_force, ws, k2v)
    for i in range(n):
        ys[i] = y[i] + h * k2q[i]
        vs[i] = vv[i] + h * k2v[i]
        k3q[i] = vs[i]
    _kernel._accelerations_into(bound, ys, vs, actuators, tip_force, ws, k3v)
    for i in range(n):
        ys[i] = y[i] + dt * k3q[i]
        vs[i] = vv[i] + dt * k3v[i]
    _kernel._accelerations_into(bound, ys, vs, actuators, tip_force, ws, k4v)
    for i in range(n):                                 # vs holds k4q
        q_out[i] = y[i] + w * (vv[i] + 2.0 * k2q[i] + 2.0 * k3q[i] + vs[i])
        qd_out[i] = vv[i] + w * (k1v[i] + 2.0 * k2v[i] + 2.0 * k3v[i] + k4v[i])
