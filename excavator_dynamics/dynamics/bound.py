"""One compiled entry per public model call, each taking the model's bound parameter array (packing.py).

Every entry takes that array, the state and preallocated outputs: one dispatch of a few arrays per call.
Inputs of any layout; the kernels they call see them C-contiguous (views.contiguous).
"""
from __future__ import annotations

import numpy as np

from ..conventions import FloatArray
from . import kernel as k
from .kernel import njit
from .packing import KernelArgs, unpack
from .views import contiguous, keep_alive, window

_CACHE = True


@njit(cache=_CACHE, inline='always')
def _dof(args: KernelArgs, q: FloatArray) -> int:
    n = 4 if args[0] == k.RIGID else 10
    if q.shape[0] != n:
        raise ValueError('the state vector has the wrong length for the model')
    return n


@njit(cache=_CACHE, inline='always')
def _inputs(n: int, qd: FloatArray, actuators: FloatArray, tip_force: FloatArray, q_out: FloatArray,
            qd_out: FloatArray) -> None:
    if qd.shape[0] != n or q_out.shape[0] != n or qd_out.shape[0] != n:
        raise ValueError('a velocity or output vector has the wrong length for the model')
    if actuators.shape[0] != 4 or tip_force.shape[0] != 3:
        raise ValueError('actuators must have 4 entries (slew torque, 3 cylinder forces), tip_force 3')


@njit(cache=_CACHE, inline='always')
def _vectors(n: int, qd: FloatArray, v: FloatArray, tip_force: FloatArray) -> None:
    if qd.shape[0] != n or v.shape[0] != n:
        raise ValueError('qd and qdd (or tau) must have one entry per generalized coordinate')
    if tip_force.shape[0] != 3:
        raise ValueError('tip_force must have 3 entries (world frame, N)')


@njit(cache=_CACHE)
def mass_matrix(p: FloatArray, q: FloatArray, out: FloatArray) -> None:
    """M(q) into out (n, n)."""
    args = unpack(p)
    n = _dof(args, q)
    ws = np.empty(k.workspace_size(n))
    m_mat, _, f, jk, ds, _ = k._solve_views(ws, n)
    q = contiguous(q)
    k._terms_into(q, q, p, ws, window(out, 0, (n, n)), f, jk, ds)    # f, jk, ds: scratch


@njit(cache=_CACHE)
def tip_jacobian(p: FloatArray, q: FloatArray, out: FloatArray) -> None:
    """dV_K/dqd (3, n), world frame, into out."""
    args = unpack(p)
    n = _dof(args, q)
    ws = np.empty(k.workspace_size(n))
    m_mat, _, f, _, ds, _ = k._solve_views(ws, n)
    q = contiguous(q)
    k._terms_into(q, q, p, ws, m_mat, f, window(out, 0, (3, n)), ds)  # m_mat, f, ds: scratch


@njit(cache=_CACHE)
def inverse_dynamics(p: FloatArray, q: FloatArray, qd: FloatArray, qdd: FloatArray, tip_force: FloatArray,
                     out: FloatArray) -> None:
    """tau = M qdd + h - J_K^T F_K into out (n,); bias forces h alone with qdd = 0 and F_K = 0."""
    args = unpack(p)
    n = _dof(args, q)
    _vectors(n, qd, qdd, tip_force)
    ws = np.empty(k.workspace_size(n))
    m_mat, _, f, jk, ds, _ = k._solve_views(ws, n)
    k._terms_into(contiguous(q), contiguous(qd), p, ws, m_mat, f, jk, ds)
    for r in range(n):
        acc = -f[r]
        for c in range(n):
            acc += m_mat[r, c] * qdd[c]
        out[r] = acc - (jk[0, r] * tip_force[0] + jk[1, r] * tip_force[1] + jk[2, r] * tip_force[2])
    keep_alive(ws)


@njit(cache=_CACHE)
def forward_dynamics(p: FloatArray, q: FloatArray, qd: FloatArray, tau: FloatArray, tip_force: FloatArray,
                     out: FloatArray) -> None:
    """qdd = M^-1 (f_p + tau + J_K^T F_K) into out (n,)."""
    args = unpack(p)
    n = _dof(args, q)
    _vectors(n, qd, tau, tip_force)
    ws = np.empty(k.workspace_size(n))
    m_mat, chol, f, jk, ds, _ = k._solve_views(ws, n)
    k._terms_into(contiguous(q), contiguous(qd), p, ws, m_mat, f, jk, ds)
    for r in range(n):
        f[r] += tau[r] + jk[0, r] * tip_force[0] + jk[1, r] * tip_force[1] + jk[2, r] * tip_force[2]
    k._cholesky_solve_into(m_mat, f, chol, window(out, 0, (n,)))
    keep_alive(ws)


@njit(cache=_CACHE)
def actuator_accelerations(p: FloatArray, q: FloatArray, qd: FloatArray, actuators: FloatArray, tip_force: FloatArray,
                           out: FloatArray) -> None:
    """qdd from the slew torque and cylinder forces (the integrators' right-hand side) into out (n,)."""
    n = _dof(unpack(p), q)
    _inputs(n, qd, actuators, tip_force, out, out)
    k._accelerations_into(p, contiguous(q), contiguous(qd), contiguous(actuators), contiguous(tip_force),
                          np.empty(k.workspace_size(n)), window(out, 0, (n,)))


@njit(cache=_CACHE)
def record_state(p: FloatArray, q: FloatArray, qd: FloatArray, actuators: FloatArray, tip_force: FloatArray,
                 ring: FloatArray, period: int, step: int) -> None:
    """The sensors' record of ``step`` at the state (q, qd) and the inputs held (kernel._record_into)."""
    n = _dof(unpack(p), q)
    _inputs(n, qd, actuators, tip_force, q, qd)
    ws = np.empty(k.workspace_size(n))
    k._record_into(p, contiguous(q), contiguous(qd), contiguous(actuators), contiguous(tip_force), ws, ring, period,
                   step)
    keep_alive(ws)


@njit(cache=_CACHE)
def rk4(p: FloatArray, q: FloatArray, qd: FloatArray, dt: float, steps: int, actuators: FloatArray,
        tip_force: FloatArray, q_out: FloatArray, qd_out: FloatArray) -> None:
    """`steps` RK4 steps of dt from (q, qd) into (q_out, qd_out) with the inputs held."""
    n = _dof(unpack(p), q)
    _inputs(n, qd, actuators, tip_force, q_out, qd_out)
    k._rk4_into(p, contiguous(q), contiguous(qd), dt, steps, contiguous(actuators), contiguous(tip_force),
                np.empty(k.workspace_size(n)), window(q_out, 0, (n,)), window(qd_out, 0, (n,)))


@njit(cache=_CACHE)
def cylinders(p: FloatArray, q: FloatArray, s_out: FloatArray,
              ds_out: FloatArray) -> None:
    """Cylinder lengths (3,) and ds/dq (3,) for the joint each one drives, into s_out and ds_out."""
    args = unpack(p)
    n = _dof(args, q)
    ws = np.empty(51)
    arot = window(ws, 0, (5, 3, 3))
    axes = args[6]
    for i in range(2, 5):
        k._rodrigues_into(axes[i], q[n - 5 + i], arot[i])
    k._cylinders_into(args[8], args[9], args[10], args[4], axes, arot, window(s_out, 0, (3,)),
                      window(ds_out, 0, (3,)), window(ws, 45, (2, 3)))
    keep_alive(ws)


@njit(cache=_CACHE)
def bucket_tip(p: FloatArray, q: FloatArray, qd: FloatArray, position: FloatArray, velocity: FloatArray,
               rotation: FloatArray) -> None:
    """K's world position and velocity and the bucket's rotation, into the outputs."""
    args = unpack(p)
    n = _dof(args, q)
    k._tip_state_into(contiguous(q), contiguous(qd), args[0], args[4], args[5], args[6], args[7],
                      np.empty(k.workspace_size(n)), window(position, 0, (3,)), window(velocity, 0, (3,)),
                      window(rotation, 0, (3, 3)))
