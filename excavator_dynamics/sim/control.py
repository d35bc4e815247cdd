"""The example control law: inverse-dynamics feed-forward on a joint reference plus a joint PD.

    tau = ID(q_ref, qd_ref, qdd_ref) + kp (q_ref - q) + kd (qd_ref - qd)   (joints; ID: eq. (8) inverted)
    (slew torque, cylinder forces) = model.actuator_forces(q, tau)         (inverse of eq. (14), (33))
    kp = M_jj wn^2, kd = 2 zeta wn M_jj, M_jj the mass matrix diagonal at the reference's start pose

The offline scenarios and the example commander node use this one law. Through the valves
(``actuation: hydraulic``) the scenarios use :func:`spool_from_joint_error` instead. The trajectory
controller (sim/joint_controller.py) uses both on a sampled reference state: :func:`feedforward_pd_state`,
:func:`spools_for_reference`.
"""
from __future__ import annotations

import math
from typing import Any

import numpy as np

from ..conventions import FloatArray
from ..dynamics import kernel as k
from ..dynamics.packing import unpack
from ..dynamics.views import assign
from ..hydraulics import function_levers, spool_for_area
from .paper import REFERENCE
from .reference import JointReference, evaluate_reference

_NO_FORCE = np.zeros(3)


def digging_cycle_reference() -> JointReference:
    """The paper's digging motion (Section 5), :data:`excavator_dynamics.sim.paper.REFERENCE`."""
    return REFERENCE


def _full(model: Any, q_joints: FloatArray) -> FloatArray:
    """Joint values in a generalized-coordinate vector (base coordinates zero on the deformable foundation)."""
    if model.dof == 4:
        return np.asarray(q_joints, dtype=float)
    q = np.zeros(model.dof)
    q[model.joint_index] = q_joints
    return q


def pd_gains(model: Any, reference: JointReference | None = None, *, frequency_hz: float = 3.0,
             damping_ratio: float = 1.0) -> tuple[FloatArray, FloatArray]:
    """Per-joint PD gains scaled by the joint's inertia at the reference's start pose.

    Returns:
        (kp N m/rad, kd N m s/rad), each (4,): kp = M_jj wn^2, kd = 2 zeta wn M_jj, wn = 2 pi frequency_hz.
    """
    ref = digging_cycle_reference() if reference is None else reference
    q0, _, _ = ref(0.0)
    inertia = np.diag(model.mass_matrix(_full(model, q0)))[model.joint_index]
    wn = 2.0 * math.pi * frequency_hz
    return inertia * wn ** 2, inertia * 2.0 * damping_ratio * wn


def spool_from_joint_error(model: Any, hydraulics: Any, t_s: float, q: FloatArray, *,
                           reference: JointReference, gain_per_m: float) -> FloatArray:
    """Spool positions (4,) from the joint error, with the reference's speed fed forward
    (:func:`spools_for_reference` on ``reference(t_s)``).

    Args:
        model: the ExcavatorModel; hydraulics: its HydraulicParameters.
        t_s: time on the reference; q: the generalized coordinates (n,).
        reference: the joint targets; gain_per_m: spool travel per m of cylinder error (per rad on the slew).
    """
    q_ref, qd_ref, _ = reference(t_s)
    return spools_for_reference(model, hydraulics, q, q_ref, qd_ref, gain_per_m=gain_per_m)


def spools_for_reference(model: Any, hydraulics: Any, q: FloatArray, q_ref: FloatArray, qd_ref: FloatArray, *,
                         gain_per_m: float) -> FloatArray:
    """Spool positions (4,) for a joint reference (q_ref, qd_ref (4,)) from the generalized coordinates q (n,):

        e = ds/dq (q_ref - q),  v = ds/dq qd_ref      (per function: cylinder m, m/s; the slew rad, rad/s)
        r = v A / Q_full + gain_per_m e,  Q_full = C_d a_in sqrt(2 margin / rho)   (the meter-in flow at full
        spool under load sensing, a_in summed over the pumps that feed that direction), A the area the flow
        enters
        u = sign(r) spool_for_area(min(|r|, 1))   (the spool's stroke-to-area table inverted: its deadband
        compensated; |u| <= 1)
    """
    h = hydraulics
    j = model.joint_index
    ds = function_levers(model, q)
    speed = ds * np.asarray(qd_ref, dtype=float)
    side = np.where(speed >= 0.0, 0, 1)
    area = h.areas_m2[np.arange(4), side]
    meter_in = h.meter_in_area_m2.sum(axis=1)[np.arange(4), side]
    full = h.discharge_coefficient * meter_in * math.sqrt(2.0 * h.load_sensing_margin_pa / h.density_kg_m3)
    r = speed * area / full + gain_per_m * ds * (np.asarray(q_ref, dtype=float) - np.asarray(q, dtype=float)[j])
    return np.sign(r) * spool_for_area(h, np.abs(r)) * (r != 0.0)  # type: ignore[no-any-return]  # numpy's stubs: Any


@k.njit(cache=True, nogil=True)
def feedforward_pd_kernel(t_s: float, q: FloatArray, qd: FloatArray, coefficients: FloatArray, duration_s: float,
                          kp: FloatArray, kd: FloatArray, tip_force: FloatArray, out: FloatArray,
                          p: FloatArray) -> None:
    """The law of :func:`feedforward_pd` compiled: (slew torque, cylinder forces) into out (4,); tip_force
    (3,) the digging force fed forward (zero: none).

    `p` is the model's bound parameters (``model.bound_parameters``); the rollouts call this in their loop,
    :func:`feedforward_pd` once, so that both give the same commands to the last bit.
    """
    q_ref, qd_ref, qdd_ref = np.empty(4), np.empty(4), np.empty(4)
    evaluate_reference(coefficients, duration_s, t_s, q_ref, qd_ref, qdd_ref)
    feedforward_pd_state_kernel(q, qd, q_ref, qd_ref, qdd_ref, kp, kd, tip_force, out, p)


@k.njit(cache=True, nogil=True)
def feedforward_pd_state_kernel(q: FloatArray, qd: FloatArray, q_ref: FloatArray, qd_ref: FloatArray,
                                qdd_ref: FloatArray, kp: FloatArray, kd: FloatArray, tip_force: FloatArray,
                                out: FloatArray, p: FloatArray) -> None:
    """The law on a reference state (q_ref, qd_ref, qdd_ref (4,)): (slew torque, cylinder forces) into out (4,)."""
    n = q.shape[0]
    j0 = n - 4
    qf, qdf = np.zeros(n), np.zeros(n)
    assign(qf[j0:], q_ref)
    assign(qdf[j0:], qd_ref)
    m_mat, f, jk, _ = k.dynamics_terms(qf, qdf, p)
    args = unpack(p)
    # anchors, links, the branch (a float, as Python passes it: one compile), ell, axes
    _, ds, _ = k.cylinders(q[j0:], args[8], args[9], float(args[10]), args[4], args[6])
    for j in range(4):
        c = j0 + j                                         # ID: M qdd_ref - f_p - J_K^T F_K, eq. (8)
        tau = -f[c] - (jk[0, c] * tip_force[0] + jk[1, c] * tip_force[1] + jk[2, c] * tip_force[2])
        for i in range(4):
            tau += m_mat[c, j0 + i] * qdd_ref[i]
        tau += kp[j] * (q_ref[j] - q[j0 + j]) + kd[j] * (qd_ref[j] - qd[j0 + j])
        out[j] = tau if j == 0 else tau / ds[j - 1]        # inverse of eqs. (14), (33)


def feedforward_pd_state(model: Any, q: FloatArray, qd: FloatArray, q_ref: FloatArray, qd_ref: FloatArray,
                         qdd_ref: FloatArray, *, gains: tuple[FloatArray, FloatArray],
                         tip_force_n: FloatArray | None = None) -> tuple[float, FloatArray]:
    """:func:`feedforward_pd` on a reference state given at this instant (e.g. a sampled trajectory):
    ``tau = ID(q_ref, qd_ref, qdd_ref; F_K) + kp (q_ref - q) + kd (qd_ref - qd)``, then the actuators.

    Returns:
        (slew_torque_nm, cylinder_forces_n (3,)).
    """
    out = np.empty(4)
    tip = _NO_FORCE if tip_force_n is None else np.asarray(tip_force_n, dtype=float)
    feedforward_pd_state_kernel(np.asarray(q, dtype=float), np.asarray(qd, dtype=float),
                                np.asarray(q_ref, dtype=float), np.asarray(qd_ref, dtype=float),
                                np.asarray(qdd_ref, dtype=float), np.asarray(gains[0], dtype=float),
                                np.asarray(gains[1], dtype=float), tip, out, model.bound_parameters)
    return float(out[0]), out[1:]


def feedforward_pd(model: Any, t_s: float, q: FloatArray, qd: FloatArray, *,
                   reference: JointReference | None = None, frequency_hz: float = 3.0,
                   damping_ratio: float = 1.0, gains: tuple[FloatArray, FloatArray] | None = None,
                   tip_force_n: FloatArray | None = None) -> tuple[float, FloatArray]:
    """The example commander's control law: inverse-dynamics feed-forward on the reference + joint PD.

    ``tau = ID(q_ref, qd_ref, qdd_ref) + kp (q_ref - q) + kd (qd_ref - qd)`` on the joints, then
    ``model.actuator_forces(q, tau)``. ID is the model's inverse dynamics with the base coordinates at
    zero on the deformable foundation (a model error the PD absorbs). One compiled call
    (:func:`feedforward_pd_kernel`, the one the batched rollouts run).

    Args:
        model: the ExcavatorModel.
        t_s: time on the reference (s).
        q, qd: the generalized coordinates and speeds (n,): rigid 4; deformable 10, base first.
        reference: the joint targets (default: the paper's digging cycle).
        frequency_hz, damping_ratio: for :func:`pd_gains` when ``gains`` is None.
        gains: precomputed ``pd_gains(...)`` (saves a mass matrix per call).
        tip_force_n: a measured digging force on the bucket at K (world frame Oxyz, N) for the feed-forward
            (``- J_K^T F_K`` in the inverse dynamics), or None.

    Returns:
        (slew_torque_nm, cylinder_forces_n (3,)): boom, arm, bucket; positive extends.
    """
    ref = digging_cycle_reference() if reference is None else reference
    kp, kd = pd_gains(model, ref, frequency_hz=frequency_hz, damping_ratio=damping_ratio) \
        if gains is None else gains
    out = np.empty(4)
    tip = _NO_FORCE if tip_force_n is None else np.asarray(tip_force_n, dtype=float)
    feedforward_pd_kernel(float(t_s), np.asarray(q, dtype=float), np.asarray(qd, dtype=float),
                          ref.coefficient_matrix, float(ref.duration_s), np.asarray(kp, dtype=float),
                          np.asarray(kd, dtype=float), tip, out, model.bound_parameters)
    return float(out[0]), out[1:]
