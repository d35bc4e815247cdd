"""The trajectory controller, ROS-free: the joint reference of sim/trajectory.py through a law for either
actuation of the Simulator (and the ``excavator_sim`` node), reusing sim/control.py.

Force actuation (``~/cylinder_forces``, ``~/slew_torque``)::

    tau = ID(q_ref, qd_ref, qdd_ref; F_K) + kp (q_ref - q) + kd (qd_ref - qd)    (control.feedforward_pd_state)
    (slew torque, cylinder forces) = actuator_forces(q, tau), clipped to the sim's limits

with kp = M_jj wn^2, kd = 2 zeta wn M_jj (control.pd_gains) at the first measured pose, F_K the measured
digging force at K. This is the example commander's law, on a sampled reference instead of a polynomial.

Hydraulic actuation (``~/valve_commands``)::

    r = (A ds/dq qd_ref) / Q_full + gain_per_m ds/dq (q_ref - q)     (control.spools_for_reference)
    u = sign(r) spool_for_area(min(|r|, 1))

the flow that moves the cylinder at the reference's speed (area x lever x joint speed, over the meter-in
flow at full spool under load sensing) fed forward, plus a proportional feedback on the cylinder's error;
the stroke-to-area table inverted compensates the spool's overlap (deadband), and |u| <= 1 (saturated).
Tuning (``SPOOL_GAIN_PER_M``): the feedback gain is spool travel per m of cylinder error (per rad on the
slew). Measured on the paper's digging cycle (soil resistance ``paper``, control at 250 Hz, lock-step),
max |q_ref - q| of the bucket (the boom's and the arm's stay below 5e-3 rad at every gain):

    gain (1/m)                 5       10      20      40      80
    paper's 3 s cycle        0.670   0.646   0.633   0.651   0.650   rad  (bucket valve saturated most of it)
    the cycle slowed to 6 s  0.266   0.127   0.100   0.095   0.058   rad
      saturated samples         0       0       0      85     342
      error 0.5 s after end  0.028   0.006   0.0014  0.0010  0.011   rad  (80: the oil spring rings)

At the paper's speed no gain helps: the cycle asks the bucket cylinder for more flow than its valve passes
at full opening (the same law through ``spool_from_joint_error`` in the scenario ``digging_cycle_hydraulic``
lags as far). On the slower cycle the error falls with the gain until the valve saturates (40) and the
boom's lightly damped oil spring rings (80); 20 per m is the largest gain that never saturates there and
settles within 1.5e-3 rad. Under load the bucket lags ~0.1 rad on the slow cycle: the flow fed forward
assumes the load-sensing margin across the meter-in orifice, and the rest is left to the proportional term.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from ..conventions import ACTUATIONS, R_REP_PAPER, AnyArray, FloatArray
from .control import feedforward_pd_state, pd_gains, spools_for_reference
from .reference import JointReference
from .trajectory import Reference, Tolerances, TrajectoryFollower

#: Spool travel per m of cylinder error (per rad on the slew) of the hydraulic law (module docstring).
SPOOL_GAIN_PER_M = 20.0
#: A joint whose drive is at its limit is stalled while it moves slower than this (rad/s): the machine
#: pushes as hard as it can and does not move (the soil holds the bucket, or the load is too much).
STALL_SPEED_RAD_S = 0.005
#: Through the valves the drive's limit is the relief: a chamber of the function within this fraction of the
#: lower of the main and the port relief (test_stall: a stalled bucket's cap side is >= 0.98 x its relief).
RELIEF_FRACTION = 0.97


@dataclass(frozen=True)
class ActuatorCommand:
    """What the law commands: under ``force`` the slew torque (N m) and the cylinder forces (N; boom, arm,
    bucket; positive extends), under ``hydraulic`` the spools (4,: slew, boom, arm, bucket, in [-1, 1]);
    ``saturated_joints`` (4,) bool: that joint's command clipped to its limit (forces) or its valve asked
    for more than its full opening; ``saturated``: any of them."""

    actuation: str
    slew_torque_nm: float
    cylinder_forces_n: FloatArray
    spools: FloatArray
    saturated_joints: AnyArray              # (4,) bool

    @property
    def saturated(self) -> bool:
        return bool(np.any(self.saturated_joints))


def clip_to_limits(slew_torque_nm: float, cylinder_forces_n: FloatArray, cylinder_force_limits_n: Any,
                   slew_torque_limit_nm: float | None) -> tuple[float, FloatArray, AnyArray]:
    """The command clipped to the sim node's limits (None: none): (slew torque N m, cylinder forces (3,) N,
    saturated (4,) bool, per joint: slew, boom, arm, bucket). The commander's and the controller's."""
    cyl = np.asarray(cylinder_forces_n, dtype=float)
    slew = float(slew_torque_nm)
    saturated = np.zeros(4, dtype=bool)
    if cylinder_force_limits_n is not None:
        limits = np.asarray(cylinder_force_limits_n, dtype=float)
        limited = np.clip(cyl, -limits, limits)
        saturated[1:] = limited != cyl
        cyl = limited
    if slew_torque_limit_nm is not None and abs(slew) > slew_torque_limit_nm:
        slew = float(np.copysign(slew_torque_limit_nm, slew))
        saturated[0] = True
    return slew, cyl, saturated


def stalled_joints(qd: FloatArray, at_limit: AnyArray) -> AnyArray:
    """(4,) bool: each joint whose drive is at its limit (``at_limit``) and that moves slower than
    :data:`STALL_SPEED_RAD_S` (qd (4,), rad/s)."""
    stalled: AnyArray = np.logical_and(np.asarray(at_limit, dtype=bool),
                                       np.abs(np.asarray(qd, dtype=float)) < STALL_SPEED_RAD_S)
    return stalled


def at_relief(chamber_pressures_pa: FloatArray, hydraulics: Any) -> AnyArray:
    """(4,) bool: a chamber of the function (``~/cylinder_pressures``' a and b of the slew motor, boom, arm and
    bucket cylinders: (4, 2) Pa) within :data:`RELIEF_FRACTION` of the lower of the main and its port relief."""
    relief = np.minimum(hydraulics.main_relief_pa, np.asarray(hydraulics.port_relief_pa, dtype=float))
    return np.asarray(np.max(np.asarray(chamber_pressures_pa, dtype=float).reshape(4, 2), axis=1)
                      >= RELIEF_FRACTION * relief)


def tip_force_world_n(model: Any, q: FloatArray, tip_force_bucket_n: FloatArray) -> FloatArray:
    """The digging force at K from ``~/bucket_tip_wrench`` (REP 103 axes of the bucket link) in the
    paper's world frame Oxyz (N), with the bucket's rotation at q (n,)."""
    rotation = model.bucket_tip(q, np.zeros_like(q))[2]               # bucket -> world, paper frames
    return rotation @ (R_REP_PAPER.T @ np.asarray(tip_force_bucket_n, dtype=float))  # type: ignore[no-any-return]


class JointControlLaw:
    """The law of the module docstring for one actuation.

    Args:
        model: the ExcavatorModel (the feed-forward's; rigid or deformable: the base taken at rest).
        actuation: ``force`` or ``hydraulic``.
        hydraulics: the circuit's HydraulicParameters (hydraulic; default: the model file's section).
        frequency_hz, damping_ratio: the PD's (force).
        spool_gain_per_m: the valves' feedback gain (hydraulic).
        cylinder_force_limits_n, slew_torque_limit_nm: the sim node's command limits (force; None: none).
    """

    def __init__(self, model: Any, *, actuation: str = 'force', hydraulics: Any = None,
                 frequency_hz: float = 3.0, damping_ratio: float = 1.0,
                 spool_gain_per_m: float = SPOOL_GAIN_PER_M, cylinder_force_limits_n: Any = None,
                 slew_torque_limit_nm: float | None = None) -> None:
        if actuation not in ACTUATIONS:
            raise ValueError(f'actuation {actuation!r}: choose one of {", ".join(ACTUATIONS)}')
        self.model = model
        self.actuation = actuation
        if actuation == 'hydraulic' and hydraulics is None:
            from ..hydraulics import parse_hydraulics
            hydraulics = parse_hydraulics(model.params)
        self.hydraulics = hydraulics
        self.frequency_hz = float(frequency_hz)
        self.damping_ratio = float(damping_ratio)
        self.spool_gain_per_m = float(spool_gain_per_m)
        self.cylinder_force_limits_n = None if cylinder_force_limits_n is None else np.asarray(
            cylinder_force_limits_n, dtype=float)
        self.slew_torque_limit_nm = None if slew_torque_limit_nm is None else float(slew_torque_limit_nm)
        q0 = model.state_from_joints()
        self.set_gain_pose(q0[model.joint_index])
        zero = Reference(q0[model.joint_index], np.zeros(4), np.zeros(4))
        self.command(q0[model.joint_index], np.zeros(4), zero, tip_force_n=np.zeros(3))   # kernels loaded now
        model.bucket_tip(q0, np.zeros_like(q0))

    def set_gain_pose(self, q_joints: FloatArray) -> None:
        """The PD gains from the mass matrix's diagonal at this pose (4,)."""
        pose = JointReference(tuple((float(v),) for v in q_joints), 1.0)
        self.gains = pd_gains(self.model, pose, frequency_hz=self.frequency_hz, damping_ratio=self.damping_ratio)

    def full(self, q_joints: FloatArray) -> FloatArray:
        """Joint values (4,) as generalized coordinates (n,): the base at zero on the deformable foundation."""
        q_joints = np.asarray(q_joints, dtype=float)
        if self.model.dof == 4:
            return q_joints
        q = np.zeros(self.model.dof)
        q[self.model.joint_index] = q_joints
        return q

    def command(self, q: FloatArray, qd: FloatArray, reference: Reference, *,
                tip_force_n: FloatArray | None = None) -> ActuatorCommand:
        """The command for the measured joints (q, qd (4,)) and the reference; ``tip_force_n`` the measured
        digging force at K in world axes (force actuation; None: none)."""
        qf, qdf = self.full(q), self.full(qd)
        if self.actuation == 'hydraulic':
            spools = spools_for_reference(self.model, self.hydraulics, qf, reference.positions_rad,
                                          reference.velocities_rad_s, gain_per_m=self.spool_gain_per_m)
            return ActuatorCommand('hydraulic', 0.0, np.zeros(3), spools, np.abs(spools) >= 1.0)
        slew, cyl = feedforward_pd_state(self.model, qf, qdf, reference.positions_rad, reference.velocities_rad_s,
                                         reference.accelerations_rad_s2, gains=self.gains, tip_force_n=tip_force_n)
        slew, cyl, saturated = clip_to_limits(slew, cyl, self.cylinder_force_limits_n, self.slew_torque_limit_nm)
        return ActuatorCommand('force', slew, cyl, np.zeros(4), saturated)


class TrajectoryController:
    """A :class:`~excavator_dynamics.sim.trajectory.TrajectoryFollower` and a :class:`JointControlLaw`: what
    the ``excavator_controller`` node runs on every joint state, and what a ROS-free loop can run against
    a Simulator.

    Args:
        model: the ExcavatorModel.
        actuation: ``force`` or ``hydraulic``.
        tolerances: the trajectories' path and goal tolerances.
        velocity_timeout_s: velocity commands' timeout.
        tip_force_feedforward: feed the measured digging force forward (force).
        **law: the law's options (:class:`JointControlLaw`).
    """

    def __init__(self, model: Any, *, actuation: str = 'force', tolerances: Tolerances | None = None,
                 velocity_timeout_s: float = 0.5, tip_force_feedforward: bool = True, **law: Any) -> None:
        self.model = model
        self.law = JointControlLaw(model, actuation=actuation, **law)
        self.follower = TrajectoryFollower(model.joint_limits_rad, tolerances=tolerances,
                                           velocity_timeout_s=velocity_timeout_s)
        self.tip_force_feedforward = tip_force_feedforward
        self._tuned = False
        self.saturated_count = 0

    @property
    def actuation(self) -> str:
        return self.law.actuation

    def update(self, t_s: float, q: FloatArray, qd: FloatArray, *,
               tip_force_bucket_n: FloatArray | None = None) -> tuple[ActuatorCommand, Reference]:
        """The command and the reference at ``t_s`` (s of sim time) for the measured joints (q, qd (4,)) and
        the digging force of ``~/bucket_tip_wrench`` (bucket axes, N; None: none)."""
        q = np.asarray(q, dtype=float)
        qd = np.asarray(qd, dtype=float)
        if not self._tuned:                     # the PD's gains at the first measured pose
            self.law.set_gain_pose(q)
            self._tuned = True
        ref = self.follower.sample(t_s, q, qd)
        tip = None
        if (self.tip_force_feedforward and self.actuation == 'force' and tip_force_bucket_n is not None
                and np.any(tip_force_bucket_n)):
            tip = tip_force_world_n(self.model, self.law.full(q), tip_force_bucket_n)
        cmd = self.law.command(q, qd, ref, tip_force_n=tip)
        self.saturated_count += cmd.saturated
        return cmd, ref

    def stalled(self, qd: FloatArray, cmd: ActuatorCommand, chamber_pressures_pa: FloatArray | None = None
                ) -> AnyArray:
        """(4,) bool: the joints stalled at ``cmd``: their drive at its limit (force: the command clipped; through
        the valves: a chamber at relief, from ``chamber_pressures_pa`` (4, 2), none without them) and not moving
        (qd (4,))."""
        if self.actuation == 'force':
            return stalled_joints(qd, cmd.saturated_joints)
        if chamber_pressures_pa is None:
            return np.zeros(4, dtype=bool)
        return stalled_joints(qd, at_relief(chamber_pressures_pa, self.law.hydraulics))


__all__ = ['RELIEF_FRACTION', 'SPOOL_GAIN_PER_M', 'STALL_SPEED_RAD_S', 'ActuatorCommand', 'JointControlLaw',
           'TrajectoryController', 'at_relief', 'clip_to_limits', 'stalled_joints', 'tip_force_world_n']
