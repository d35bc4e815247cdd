"""The excavator model of Šalinić, Bošković, Nikolić (2014): Kane's equations, cylinders, soil foundation.

Usage::

    from excavator_dynamics import load_model
    model = load_model()                                 # packaged default, rigid foundation
    model = load_model(foundation='deformable')          # 10 DOF on a Winkler soil bed
    qdd = model.forward_dynamics(q, qd, tau)

Generalized coordinates (rad, m): rigid ``q = [q1 slew, q2 boom, q3 arm, q4 bucket]``; deformable
``q = [x, y, z, phi1, phi2, phi3, q1, q2, q3, q4]``. All vectors are in the paper's frames (docs/frames.md).
The equations of motion are Kane's (8), (38) in the form ``M(q) qdd + h(q, qd) = tau + J_K(q)^T F_K``:
h holds the velocity-product inertia terms of (9), (40), gravity (13), the soil foundation's forces (39)
and the cylinder end stops; tau is the generalized actuator force (14), (33); F_K the digging resistance
at K in the world frame (15)-(18).
"""
from __future__ import annotations

import copy
import os
from dataclasses import replace
from typing import Any, NamedTuple

import numpy as np

from ..config import ConfigError
from ..conventions import (
    BASE_COORDINATE_NAMES,
    BODY_NAMES,
    CYLINDER_NAMES,
    FOUNDATIONS,
    JOINT_AXES,
    JOINT_NAMES,
    SOIL_FOUNDATIONS,
)
from . import bound as kb
from . import kernel as k
from .limits import end_stops, joint_limits
from .model_file import ModelParameters, load_parameters
from .packing import bind

_NO_FORCE = np.zeros(3)   # writable: to numba a read-only array is another type, and another compile of the kernel


_ARRAY = np.ndarray


def _read_only(x: np.ndarray) -> np.ndarray:
    x.setflags(write=False)
    return x


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Row-wise a x b of (m, 3) arrays (np.cross's result, without its axis handling: a fifth of its cost)."""
    out = np.empty_like(a)
    out[:, 0] = a[:, 1] * b[:, 2] - a[:, 2] * b[:, 1]
    out[:, 1] = a[:, 2] * b[:, 0] - a[:, 0] * b[:, 2]
    out[:, 2] = a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0]
    return out


def _vec(x: np.ndarray) -> np.ndarray:
    """x as an array for the compiled entries: an ndarray as it is (they take any layout), else float64."""
    return x if type(x) is _ARRAY else np.asarray(x, dtype=float)


class Energy(NamedTuple):
    kinetic_j: float
    gravity_j: float
    soil_j: float
    end_stop_j: float

    @property
    def total_j(self) -> float:
        return self.kinetic_j + self.gravity_j + self.soil_j + self.end_stop_j


class BodyPose(NamedTuple):
    name: str
    rotation: np.ndarray            # (3, 3) body frame -> world
    origin_m: np.ndarray            # (3,) world position of the body frame's origin (C0, O1..O4)


class PointMotions(NamedTuple):
    """The motion of m points fixed on bodies (:meth:`ExcavatorModel.point_motions`); world = Oxyz."""

    rotation: np.ndarray                # (m, 3, 3) each point's body frame -> world
    position_m: np.ndarray              # (m, 3) world
    velocity_m_s: np.ndarray            # (m, 3) world
    acceleration_m_s2: np.ndarray       # (m, 3) world (gravity not included)
    angular_velocity_rad_s: np.ndarray  # (m, 3) of the body, in the body frame
    angular_acceleration_rad_s2: np.ndarray  # (m, 3) of the body, in the body frame


class ExcavatorModel:
    """The multibody model: V0 chassis, V1 platform, V2 boom, V3 arm, V4 bucket (Section 2).

    Immutable, as MuJoCo's ``MjModel`` is meant to be: its attributes cannot be set, and a model with soil in
    the bucket is a new model (:meth:`with_payload`). What changes while a machine is simulated (the payload
    the soil puts in the bucket, with the bucket's mass properties) is the simulator's, in a
    :class:`ModelData` beside the model (``Simulator.data``), as ``MjData`` is beside ``MjModel``.
    """

    joint_names: tuple[str, ...] = JOINT_NAMES
    cylinder_names: tuple[str, ...] = CYLINDER_NAMES
    _bound: np.ndarray                      # the parameters in one array (packing.py), set by _pack

    def __init__(self, params: ModelParameters, *, foundation: str = 'rigid',
                 soil_foundation: str = 'winkler') -> None:
        if foundation not in FOUNDATIONS:
            raise ConfigError(f'foundation: must be one of {", ".join(FOUNDATIONS)}, got {foundation!r}')
        if soil_foundation not in SOIL_FOUNDATIONS:
            raise ConfigError(f'soil_foundation: must be one of {", ".join(SOIL_FOUNDATIONS)}, '
                              f'got {soil_foundation!r}')
        self.params = params
        self.foundation = foundation
        self.soil_foundation = soil_foundation
        self.dof = 4 if foundation == 'rigid' else 10
        self.coordinate_names = JOINT_NAMES if foundation == 'rigid' else BASE_COORDINATE_NAMES + JOINT_NAMES
        self.joint_index = slice(self.dof - 4, self.dof)
        self._mode = k.RIGID if foundation == 'rigid' else (k.WINKLER if soil_foundation == 'winkler'
                                                            else k.LINEAR)
        self._mass = params.mass_kg.copy()
        self._inertia = params.inertia_kg_m2.copy()
        self._com = params.com_m.copy()
        self.payload_mass_kg = 0.0
        self.payload_centre_m = _read_only(np.zeros(3))
        self.joint_limits_rad = _read_only(joint_limits(params))
        self._stop_q, self._stop_k, self._stop_c = end_stops(params, self.joint_limits_rad)
        self._args: tuple[Any, ...] = ()
        self._pack()
        self._frozen = True

    def __setattr__(self, name: str, value: object) -> None:
        if self.__dict__.get('_frozen'):
            raise AttributeError(f'ExcavatorModel is immutable: cannot set {name!r} (soil in the bucket: '
                                 f'model.with_payload(mass_kg, centre_m); other parameters: a new model from '
                                 f'dataclasses.replace(model.params, ...))')
        object.__setattr__(self, name, value)

    # -- parameters handed to the kernels ------------------------------------------------------------
    def _pack(self) -> None:
        p, f = self.params, self.params.foundation
        args = (self._mode, p.gravity_m_s2, self._mass, self._inertia, p.ell_m, self._com, JOINT_AXES,
                p.tip_m, p.anchors_m, p.links_m, p.linkage_branch, self._stop_q, self._stop_k,
                self._stop_c, f.contact_points_m,
                f.contact_stiffness_n_m, f.contact_damping_n_s_m, f.ground_height_m,
                f.grip, f.linear_stiffness, f.linear_damping)
        # one array for the compiled entries (packing.py); the body arrays become views into it
        bound, views = bind(args)
        vars(self).update(_bound=bound, _args=views, _mass=views[2], _inertia=views[3], _com=views[5])

    @property
    def bound_parameters(self) -> np.ndarray:
        """The model's parameters in one array (dynamics/packing.py), for compiled code: ``packing.unpack``
        gives :attr:`kernel_args` back from it; ``k.rk4_steps(model.bound_parameters, ...)``."""
        return self._bound

    @property
    def kernel_args(self) -> tuple[Any, ...]:
        """The model's parameters as a flat tuple of arrays (``packing.unpack`` of :attr:`bound_parameters`)."""
        return self._args

    def with_payload(self, mass_kg: float, centre_m: np.ndarray | None = None) -> ExcavatorModel:
        """This model with soil in the bucket: a point mass (kg) at centre_m (bucket frame, from O4, m; default
        O4) added to V4 (13). A new model; this one is unchanged."""
        new = copy.copy(self)
        new._pack()                           # arrays of its own
        new._load(mass_kg, centre_m)
        return new

    def _load(self, mass_kg: float, centre_m: np.ndarray | None) -> None:
        """Re-form the bucket's mass properties for a payload, in place: only for a model just made
        (:meth:`with_payload`) or a :class:`ModelData`'s own."""
        if not (np.isfinite(mass_kg) and mass_kg >= 0.0):
            raise ValueError(f'with_payload: mass_kg must be finite and >= 0, got {mass_kg}')
        centre = np.zeros(3) if centre_m is None else np.array(centre_m, dtype=float)
        if centre.shape != (3,) or not np.all(np.isfinite(centre)):
            raise ValueError(f'with_payload: centre_m must be 3 finite numbers (m, bucket frame), got {centre_m!r}')
        p = self.params
        k.add_point_mass(self._mass, self._com, self._inertia, 4, p.mass_kg[4], p.com_m[4], p.inertia_kg_m2[4],
                         float(mass_kg), centre)
        vars(self).update(payload_mass_kg=float(mass_kg), payload_centre_m=_read_only(centre))

    # -- geometry --------------------------------------------------------------------------------------
    def _joints(self, q: np.ndarray) -> np.ndarray:
        return np.ascontiguousarray(q[self.joint_index], dtype=float)

    def _cylinder_terms(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray, float]:
        p = self.params
        return k.cylinders(self._joints(q), p.anchors_m, p.links_m, p.linkage_branch, p.ell_m, JOINT_AXES)

    def cylinder_motion(self, q: np.ndarray, qd: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Cylinder lengths (3,) m, eqs. (20)-(22), and extension speeds (3,) m/s, ds/dq times the joint speeds."""
        s, ds = np.empty(3), np.empty(3)
        kb.cylinders(self._bound, _vec(q), s, ds)
        return s, ds * np.asarray(qd)[self.joint_index][1:]

    def cylinder_lengths(self, q: np.ndarray) -> np.ndarray:
        """s_12, s_34, s_56 (m), eqs. (20)-(22), with the four-bar (23)-(31) for the bucket cylinder."""
        s, ds = np.empty(3), np.empty(3)
        kb.cylinders(self._bound, _vec(q), s, ds)
        return s

    def cylinder_jacobian(self, q: np.ndarray) -> np.ndarray:
        """ds/dq (3, n), m/rad: row c is nonzero only in the column of the joint cylinder c drives."""
        s, ds = np.empty(3), np.empty(3)
        kb.cylinders(self._bound, _vec(q), s, ds)
        jac = np.zeros((3, self.dof))
        j0 = self.dof - 3
        jac[0, j0], jac[1, j0 + 1], jac[2, j0 + 2] = ds
        return jac

    def linkage_parameters(self) -> dict[str, float]:
        """The paper's planar linkage parameters derived from the 3-D anchors (Figs. 3-6, Section 5):
        p1..p9 (m), delta1..delta3 (rad) and gamma3 + gamma4 (rad), all at q = 0."""
        p = self.params
        a = p.anchors_m
        ell = p.ell_m

        def angle(u: np.ndarray, v: np.ndarray) -> float:
            return float(np.arccos(np.clip(u @ v / np.linalg.norm(u) / np.linalg.norm(v), -1.0, 1.0)))

        o2a1, o2a2 = a[0] - ell[1], a[1]          # frame 1 (O2 = l1) and frame 2, parallel at q = 0
        o3a3, o3a4 = a[2] - ell[2], a[3]
        o4a8, o4a7 = a[7] - ell[3], a[6]
        a8a5 = a[4] - a[7]
        return {
            'p1': float(np.linalg.norm(o2a1)), 'p2': float(np.linalg.norm(o2a2)),
            'p3': float(np.linalg.norm(o3a3)), 'p4': float(np.linalg.norm(o3a4)),
            'p5': float(np.linalg.norm(a8a5)), 'p6': float(p.links_m[0]), 'p7': float(np.linalg.norm(o4a8)),
            'p8': float(np.linalg.norm(o4a7)), 'p9': float(p.links_m[1]),
            'delta1': angle(o2a1, o2a2), 'delta2': angle(o3a3, o3a4), 'delta3': angle(a8a5, o4a8),
            'gamma3_plus_gamma4': float(np.pi - angle(o4a8, o4a7)),
        }

    # -- dynamics --------------------------------------------------------------------------------------
    def _terms(self, q: np.ndarray, qd: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        return k.dynamics_terms(np.asarray(q, dtype=float), np.asarray(qd, dtype=float), self._bound)

    # Each public per-state call below is one compiled call (bound.py) on preallocated outputs.
    def mass_matrix(self, q: np.ndarray) -> np.ndarray:
        """M(q) (n, n), kg m^2 / kg: the qdd terms of the generalized inertia forces (9), (40)."""
        out = np.empty((self.dof, self.dof))
        kb.mass_matrix(self._bound, _vec(q), out)
        return out

    def bias_forces(self, q: np.ndarray, qd: np.ndarray) -> np.ndarray:
        """h(q, qd) (n,): velocity-product inertia terms, gravity, soil foundation and end stops."""
        out = np.empty(self.dof)
        kb.inverse_dynamics(self._bound, _vec(q), _vec(qd), np.zeros(self.dof), _NO_FORCE, out)
        return out

    def inverse_dynamics(self, q: np.ndarray, qd: np.ndarray, qdd: np.ndarray, *,
                         tip_force_n: np.ndarray | None = None) -> np.ndarray:
        """tau (n,) with M qdd + h = tau + J_K^T F_K: the generalized actuator forces for a motion."""
        out = np.empty(self.dof)
        kb.inverse_dynamics(self._bound, _vec(q), _vec(qd), _vec(qdd),
                            _NO_FORCE if tip_force_n is None else _vec(tip_force_n), out)
        return out

    def forward_dynamics(self, q: np.ndarray, qd: np.ndarray, tau: np.ndarray, *,
                         tip_force_n: np.ndarray | None = None) -> np.ndarray:
        """qdd (n,) from the state, the generalized actuator forces tau (n,) and the tip force (world, N)."""
        out = np.empty(self.dof)
        kb.forward_dynamics(self._bound, _vec(q), _vec(qd), _vec(tau),
                            _NO_FORCE if tip_force_n is None else _vec(tip_force_n), out)
        return out

    def actuator_accelerations(self, q: np.ndarray, qd: np.ndarray, slew_torque_nm: float,
                               cylinder_forces_n: np.ndarray, tip_force_n: np.ndarray) -> np.ndarray:
        """qdd straight from the actuators, in one compiled call (the integrators' right-hand side)."""
        act = np.empty(4)
        act[0] = slew_torque_nm
        act[1:] = cylinder_forces_n
        out = np.empty(self.dof)
        kb.actuator_accelerations(self._bound, _vec(q), _vec(qd), act, _vec(tip_force_n), out)
        return out

    def rk4(self, q: np.ndarray, qd: np.ndarray, dt_s: float, steps: int, actuators: np.ndarray,
            tip_force_n: np.ndarray, out: tuple[np.ndarray, np.ndarray] | None = None
            ) -> tuple[np.ndarray, np.ndarray]:
        """`steps` fixed RK4 steps of dt_s from (q, qd), actuators (slew torque, cylinder forces) and the tip
        force held; one compiled call. Returns the new (q, qd): new arrays, or ``out`` = (q_out, qd_out)
        written in place (float64 arrays of n; they may be q and qd themselves, which steps the state in
        place as ``mujoco.mj_step`` steps its MjData, and saves the two allocations)."""
        if not (type(q) is _ARRAY and type(qd) is _ARRAY and type(actuators) is _ARRAY
                and type(tip_force_n) is _ARRAY):       # one test, not four calls: this runs every step
            q, qd, actuators, tip_force_n = _vec(q), _vec(qd), _vec(actuators), _vec(tip_force_n)
        if out is None:
            out = np.empty(self.dof), np.empty(self.dof)
        kb.rk4(self._bound, q, qd, float(dt_s), int(steps), actuators, tip_force_n, out[0], out[1])
        return out

    def generalized_actuator_forces(self, q: np.ndarray, slew_torque_nm: float,
                                    cylinder_forces_n: np.ndarray) -> np.ndarray:
        """tau (n,): Q_1,(M) = M_1 (14) and Q_{i+1},(hc) = F_i ds_i/dq_{i+1} (33); zero on chi."""
        ds = self._cylinder_terms(q)[1]
        tau = np.zeros(self.dof)
        j0 = self.dof - 4
        tau[j0] = slew_torque_nm
        tau[j0 + 1:j0 + 4] = np.asarray(cylinder_forces_n, dtype=float) * ds
        return tau

    def actuator_forces(self, q: np.ndarray, tau_joints: np.ndarray) -> tuple[float, np.ndarray]:
        """The slew torque (N m) and cylinder forces (N, positive extends) that give the joint torques
        tau_joints (4,): the inverse of :meth:`generalized_actuator_forces` on the joints."""
        ds = self._cylinder_terms(q)[1]
        tau_joints = np.asarray(tau_joints, dtype=float)
        return float(tau_joints[0]), tau_joints[1:4] / ds

    def static_actuator_forces(self, q: np.ndarray) -> tuple[float, np.ndarray]:
        """The actuator forces that hold the pose q at rest (the paper's t = 0 equilibrium forces)."""
        tau = self.inverse_dynamics(q, np.zeros(self.dof), np.zeros(self.dof))
        return self.actuator_forces(q, tau[self.joint_index])

    # -- kinematics --------------------------------------------------------------------------------------
    def _kinematics(self, q: np.ndarray, qd: np.ndarray | None = None) -> tuple[Any, ...]:
        qd = np.zeros(self.dof) if qd is None else np.asarray(qd, dtype=float)
        return k.kinematics(np.asarray(q, dtype=float), qd, self._mode, self.params.ell_m, self._com,
                            JOINT_AXES)

    @property
    def kinematics_arguments(self) -> tuple[int, np.ndarray, np.ndarray, np.ndarray]:
        """What the compiled recursive kinematics (``kernel._kinematics_into``) takes beside q, qd and its
        workspace: the foundation's mode, the link vectors, the mass centres, the joint axes (what
        :meth:`point_motions` computes from; a compiled caller of its own, the IMUs' kernel, passes them)."""
        return self._mode, self.params.ell_m, self._com, JOINT_AXES

    @property
    def mass_centres_m(self) -> np.ndarray:
        """(5, 3) each body's mass centre in its frame (l_Ci; row 0, the chassis, is C0: zero), a copy."""
        com = np.array(self._com, dtype=float)
        com[0] = 0.0
        return com

    def body_poses(self, q: np.ndarray) -> list[BodyPose]:
        """World pose of each body frame: chassis (at C0), platform (O1), boom (O2), arm (O3), bucket (O4)."""
        rot, r_o = self._kinematics(q)[:2]
        return [BodyPose(name, rot[p], r_o[p]) for p, name in enumerate(BODY_NAMES)]

    def point_motions(self, q: np.ndarray, qd: np.ndarray, qdd: np.ndarray, bodies: np.ndarray,
                      points_m: np.ndarray) -> PointMotions:
        """The motion of points fixed on bodies (an IMU's mount), from the recursive kinematics (4)-(7):
        point ``points_m[j]`` (body frame, from the body frame's origin C0, O1..O4) on body ``bodies[j]``
        (0 chassis .. 4 bucket). Velocities and accelerations are the partial-velocity forms
        ``v = J qd``, ``a = J qdd + (the velocity-product part)`` of eqs. (5), (7), moved from the body's mass
        centre to the point by ``a_S = a_C + eps x r + omega x (omega x r)``. See :class:`PointMotions`."""
        q, qd, qdd = (np.asarray(x, dtype=float) for x in (q, qd, qdd))
        bodies = np.asarray(bodies, dtype=np.int64)
        points = np.asarray(points_m, dtype=float).reshape(-1, 3)
        rot, r_o, r_c, omega, jw, jv, eps_b, acc_b = self._kinematics(q, qd)
        com = np.array(self._com)
        com[0] = 0.0                                  # C0 is the chassis frame's origin (r_c[0] = r_o[0])
        b = bodies
        r = points - com[b]                           # C_p S, body frame
        w = omega[b]
        eps = np.einsum('jrc,c->jr', jw[b], qdd) + eps_b[b]
        v_c = np.einsum('jrc,c->jr', jv[b], qd)
        a_c = np.einsum('jrc,c->jr', jv[b], qdd) + acc_b[b]
        w_r = _cross(w, r)
        v = v_c + w_r
        a = a_c + _cross(eps, r) + _cross(w, w_r)
        position = r_o[b] + np.einsum('jrc,jc->jr', rot[b], points)
        return PointMotions(rot[b].copy(), position, np.einsum('jrc,jc->jr', rot[b], v),
                            np.einsum('jrc,jc->jr', rot[b], a), w.copy(), eps)

    def bucket_tip(self, q: np.ndarray, qd: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """K's world position (m) and velocity (m/s), eq. (16), and the bucket's rotation A_{-1,4}."""
        position, velocity, rotation = np.empty(3), np.empty(3), np.empty((3, 3))
        kb.bucket_tip(self._bound, _vec(q), _vec(qd), position, velocity, rotation)
        return position, velocity, rotation

    def tip_jacobian(self, q: np.ndarray) -> np.ndarray:
        """dV_K/dqd (3, n) in the world frame, eq. (18)."""
        out = np.empty((3, self.dof))
        kb.tip_jacobian(self._bound, _vec(q), out)
        return out

    def energy(self, q: np.ndarray, qd: np.ndarray) -> Energy:
        """Kinetic energy and the potentials of gravity (zero at z = 0 of Oxyz), the soil foundation and
        the cylinder end stops, in J."""
        q = np.asarray(q, dtype=float)
        qd = np.asarray(qd, dtype=float)
        m_mat = self.mass_matrix(q)
        rot, _, r_c = self._kinematics(q)[:3]
        first = 0 if self.foundation == 'deformable' else 1
        gravity = float(self.params.gravity_m_s2 * np.sum(self._mass[first:] * r_c[first:, 2]))
        f = self.params.foundation
        soil = k.soil_foundation_forces(q, qd, self._mode, rot[0], f.contact_points_m, f.contact_stiffness_n_m,
                                        f.contact_damping_n_s_m, f.ground_height_m, f.grip,
                                        f.linear_stiffness, f.linear_damping)[1]
        joints = q[self.joint_index][1:]
        under = np.maximum(self._stop_q[:, 0] - joints, 0.0)
        over = np.maximum(joints - self._stop_q[:, 1], 0.0)
        stops = 0.5 * float(self._stop_k[:, 0] @ under**2 + self._stop_k[:, 1] @ over**2)
        return Energy(float(0.5 * qd @ m_mat @ qd), gravity, float(soil), stops)

    # -- states ----------------------------------------------------------------------------------------
    def state_from_joints(self, joint_positions_rad: np.ndarray | None = None) -> np.ndarray:
        """Generalized coordinates q (n,) for a joint pose: on the deformable foundation the chassis is
        put where the soil holds it at rest under the static actuator forces."""
        joints = (self.params.initial_joint_positions_rad if joint_positions_rad is None
                  else np.asarray(joint_positions_rad, dtype=float))
        if self.foundation == 'rigid':
            return joints.copy()  # type: ignore[no-any-return]  # numpy's stubs: Any
        from scipy.optimize import root

        # the soil's forces are vertical at rest (the grip is friction), so the chassis's x, y and yaw stay 0
        vertical = [2, 3, 4]

        def residual(chi: np.ndarray) -> np.ndarray:
            q = np.concatenate([np.zeros(6), joints])
            q[vertical] = chi
            # numpy's stubs: Any
            return -self._terms(q, np.zeros(self.dof))[1][vertical] * 1e-6  # type: ignore[no-any-return]

        chi0 = np.zeros(3)
        chi0[0] = -float(np.sum(self.params.mass_kg) * self.params.gravity_m_s2
                         / max(np.sum(self.params.foundation.contact_stiffness_n_m), 1.0))
        chi = root(residual, chi0, method='hybr', options={'xtol': 1e-13}).x
        q = np.concatenate([np.zeros(6), joints])
        q[vertical] = chi
        if np.max(np.abs(self._terms(q, np.zeros(self.dof))[1][:6])) > 1.0:
            raise ConfigError(f'{self.params.source}: foundation: no static equilibrium found for the pose '
                              f'{joints.tolist()} (the machine tips over?)')
        return q

    def to_urdf(self, extra_frames: tuple[Any, ...] = ()) -> str:
        """The serial tree as URDF in REP 103 frames (see excavator_dynamics.dynamics.urdf); ``extra_frames``:
        more fixed frames, (child, parent link, xyz, rpy) in the parent link (the sensors' mounts)."""
        from .urdf import model_to_urdf
        return model_to_urdf(self.params, self._mass, self._com, self._inertia, self.joint_limits_rad,
                             extra_frames=extra_frames)


class ModelData:
    """What changes as a model is simulated, kept beside the immutable model (MuJoCo's ``MjData`` beside its
    ``MjModel``): the soil in the bucket and the bucket's mass properties with it.

    :attr:`loaded` is a model of its own whose parameter array follows the payload in place (the soil's
    compiled step rewrites the bucket's mass, centre and inertia in it): evaluate with it, don't keep it;
    :meth:`snapshot` gives an immutable model with the payload of now.
    """

    def __init__(self, model: ExcavatorModel) -> None:
        self.model = model
        self.loaded = model.with_payload(model.payload_mass_kg, model.payload_centre_m)

    @property
    def payload_mass_kg(self) -> float:
        """The soil in the bucket (kg)."""
        return self.loaded.payload_mass_kg

    @property
    def payload_centre_m(self) -> np.ndarray:
        """Its mass centre (3,), bucket frame, from O4 (m)."""
        return self.loaded.payload_centre_m

    def set_payload(self, mass_kg: float, centre_m: np.ndarray | None = None) -> None:
        """Put mass_kg (kg) of soil in the bucket, its centre at centre_m (bucket frame, from O4, m)."""
        self.loaded._load(mass_kg, centre_m)

    def snapshot(self) -> ExcavatorModel:
        """The model with the payload of now, immutable (``model.with_payload(...)``)."""
        return self.model.with_payload(self.payload_mass_kg, self.payload_centre_m)


def load_model(path: str | os.PathLike[str] | None = None, *, machine: str | None = None,
               foundation: str = 'rigid', soil_foundation: str = 'winkler') -> ExcavatorModel:
    """Load a model file (None: the packaged ``config/excavator.yaml``) and build the model.

    Args:
        path: the YAML model file.
        machine: instead of ``path``, a packaged machine by name: 'paper' (the default file) or 'class20t'
            (docs/machines.md).
        foundation: 'rigid' (4 DOF) or 'deformable' (10 DOF, Section 4).
        soil_foundation: on the deformable foundation, 'winkler' (compression-only bed under the tracks)
            or 'linear' (Pi = 1/2 chi^T K chi, D = 1/2 chid^T C chid).
    Raises:
        ConfigError: the file is unreadable or a field is missing, out of range or geometrically infeasible.
    """
    return ExcavatorModel(load_parameters(path, machine=machine), foundation=foundation,
                          soil_foundation=soil_foundation)


def without_damping(model: ExcavatorModel) -> ExcavatorModel:
    """A copy of the model without dissipation: the soil foundation's damping, the tracks' grip (friction)
    and the end-stop damping set to zero."""
    p = model.params
    f = replace(p.foundation, contact_damping_n_s_m=np.zeros_like(p.foundation.contact_damping_n_s_m),
                grip=np.array([0.0, p.foundation.grip[1]]), linear_damping=np.zeros(6))
    return ExcavatorModel(replace(p, foundation=f, end_stop_damping_n_s_m=0.0),
                          foundation=model.foundation, soil_foundation=model.soil_foundation)
