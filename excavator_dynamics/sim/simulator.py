"""The simulation loop: the state, the actuator command, fixed-step RK4 and the soil coupling.

The node, the offline `excavator simulate`, the bag replay and the benchmarks all step this one class, so
that the same commands at the same steps give the same states to the last bit.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Protocol

import numpy as np

from ..conventions import ACTUATIONS, R_REP_PAPER
from ..dynamics import kernel as k
from ..dynamics.model import ExcavatorModel
from ..hydraulics import HydraulicCircuit, HydraulicParameters, parse_hydraulics, require_stable
from ..hydraulics import kernel as hk


class SoilCoupling(Protocol):
    """What the simulator needs of a soil model (excavator_dynamics.soil provides one)."""

    payload_mass_kg: float
    payload_centre_m: np.ndarray
    cutting_depth_m: float

    def resistance_force_n(self, time_s: float, tip_position_m: np.ndarray, tip_velocity_m_s: np.ndarray,
                           bucket_rotation: np.ndarray) -> np.ndarray: ...

    def steps_with(self, model: ExcavatorModel, q: np.ndarray, qd: np.ndarray, dt_s: float, steps: int,
                   first_step: int, actuators: np.ndarray, tip_force_n: np.ndarray) -> tuple[np.ndarray, np.ndarray]: ...

    def reset(self) -> None: ...


@dataclass(frozen=True)
class Snapshot:
    """Everything the node publishes at one instant; vectors in REP 103 `odom` / `base_link` frames."""

    time_s: float
    step: int
    joint_positions_rad: np.ndarray         # (4,) slew, boom, arm, bucket
    joint_velocities_rad_s: np.ndarray      # (4,)
    joint_efforts: np.ndarray               # (4,) N m: the generalized actuator force on each joint
    cylinder_lengths_m: np.ndarray          # (3,) boom, arm, bucket
    cylinder_velocities_m_s: np.ndarray     # (3,)
    cylinder_forces_n: np.ndarray           # (3,) as commanded, positive extends
    base_position_m: np.ndarray             # (3,) C0 in odom
    base_orientation_xyzw: np.ndarray       # (4,)
    base_linear_velocity_m_s: np.ndarray    # (3,) in base_link
    base_angular_velocity_rad_s: np.ndarray  # (3,) in base_link
    tip_position_m: np.ndarray              # (3,) K in odom
    tip_orientation_xyzw: np.ndarray        # (4,) the bucket frame in odom
    tip_force_world_n: np.ndarray           # (3,) digging resistance on the bucket at K, odom axes
    tip_force_bucket_n: np.ndarray          # (3,) the same in the bucket link's axes
    cutting_depth_m: float
    payload_mass_kg: float
    # with actuation='hydraulic' only (zeros otherwise): the circuit's state
    chamber_pressures_pa: np.ndarray = field(default_factory=lambda: np.zeros((4, 2)))  # slew, boom, arm, bucket: a, b
    pump_pressure_pa: float = 0.0
    pump_flow_m3_s: float = 0.0
    spool_positions: np.ndarray = field(default_factory=lambda: np.zeros(4))            # slew, boom, arm, bucket


def _quaternion_xyzw(rotation_paper: np.ndarray) -> np.ndarray:
    """The REP 103 quaternion of a rotation given in the paper's frames."""
    return k.quaternion_xyzw(R_REP_PAPER @ rotation_paper @ R_REP_PAPER.T)


class Simulator:
    """Fixed-step simulation of an :class:`ExcavatorModel` driven by actuator commands.

    The Simulator steps its own copy of the model (:attr:`model`, ``model.copy()``): the payload the soil
    puts in the bucket changes that copy only, so Simulators made from one model never disturb each other
    (nor the model given).

    Args:
        model: the model (rigid or deformable foundation), copied.
        rate_hz: the physics rate; each step is one RK4 step of 1/rate_hz s.
        initial_joint_positions: (4,) rad; default the model file's `initial_joint_positions_rad`.
        soil: a soil model giving the digging resistance and the payload, or None (free air).
        actuation: 'force' (commands are the actuator forces, :meth:`command`) or 'hydraulic' (commands are
            spool positions, :meth:`valve_command`, through the circuit of excavator_dynamics.hydraulics).
        hydraulics: the circuit's parameters (default: the model file's ``hydraulics:`` section).
    """

    def __init__(self, model: ExcavatorModel, *, rate_hz: float = 1000.0,
                 initial_joint_positions: np.ndarray | None = None, soil: SoilCoupling | None = None,
                 actuation: str = 'force', hydraulics: HydraulicParameters | None = None) -> None:
        if not (np.isfinite(rate_hz) and rate_hz > 0):
            raise ValueError(f'Simulator: rate_hz must be > 0, got {rate_hz}')
        if actuation not in ACTUATIONS:
            raise ValueError(f'Simulator: actuation must be one of {", ".join(ACTUATIONS)}, got {actuation!r}')
        self.actuation = actuation
        self.hydraulics = (HydraulicCircuit(hydraulics if hydraulics is not None else parse_hydraulics(model.params))
                           if actuation == 'hydraulic' else None)
        self.model = model.copy()
        self.rate_hz = float(rate_hz)
        self.dt_s = 1.0 / self.rate_hz
        self.soil = soil
        self._q0 = self.model.state_from_joints(initial_joint_positions)
        if self.hydraulics is not None:
            require_stable(self.model, self.hydraulics.params, self._q0, rate_hz=self.rate_hz)
        self._actuators = np.zeros(4)
        self._tip_force = np.zeros(3)
        self.reset()
        self.step()     # compile (or load from numba's cache) the step's kernels now, not in the first
        self.reset()    # real-time step; reset restores everything the step changed, soil included

    # -- state ----------------------------------------------------------------------------------------
    def reset(self) -> None:
        """Back to the initial state, holding it (the static actuator forces), soil as configured."""
        self.q = self._q0.copy()
        self.qd = np.zeros(self.model.dof)
        self.step_count = 0
        self._tip_force = np.zeros(3)
        if self.soil is not None:
            self.soil.reset()
            self.model.set_payload(self.soil.payload_mass_kg, self.soil.payload_centre_m)
            pos, vel, rot = self.model.bucket_tip(self.q, self.qd)
            self._tip_force = np.asarray(self.soil.resistance_force_n(0.0, pos, vel, rot), dtype=float)
        slew, forces = self.holding_command()
        if self.hydraulics is not None:
            self.hydraulics.hold(np.r_[slew, forces])     # neutral spools, chambers at the holding pressures
            self._actuators[:] = self.hydraulics.forces(np.zeros(4))
            return
        self.command(slew_torque_nm=slew, cylinder_forces_n=forces)

    @property
    def time_s(self) -> float:
        return self.step_count * self.dt_s

    @property
    def initial_q(self) -> np.ndarray:
        return self._q0.copy()

    def set_state(self, q: np.ndarray, qd: np.ndarray) -> None:
        """Put the machine in a given state (generalized coordinates and speeds of the model)."""
        q, qd = np.asarray(q, dtype=float), np.asarray(qd, dtype=float)
        if q.shape != (self.model.dof,) or qd.shape != (self.model.dof,):
            raise ValueError(f'set_state: q and qd must have shape ({self.model.dof},)')
        self.q, self.qd = q.copy(), qd.copy()

    # -- commands -------------------------------------------------------------------------------------
    def command(self, *, slew_torque_nm: float | None = None,
                cylinder_forces_n: np.ndarray | None = None) -> None:
        """Set the actuator command, held until the next one; it applies from the next step."""
        if self.hydraulics is not None:
            raise ValueError('command: the simulator is hydraulic (actuation="hydraulic"): forces follow the '
                             'pressures; command the spools with valve_command()')
        if slew_torque_nm is not None:
            self._actuators[0] = slew_torque_nm
        if cylinder_forces_n is not None:
            forces = np.asarray(cylinder_forces_n, dtype=float)
            if forces.shape != (3,):
                raise ValueError(f'command: cylinder_forces_n must have shape (3,), got {forces.shape}')
            self._actuators[1:] = forces

    def valve_command(self, spools: np.ndarray) -> None:
        """Set the spool positions (4,: slew, boom, arm, bucket, each in [-1, 1]; 0 neutral, > 0 turns the
        slew positive or extends the cylinder), held until the next command; they act from the next step
        through the spools' lag.

        Raises:
            ValueError: a force-driven simulator, or a bad command (length, non-finite, out of range).
        """
        if self.hydraulics is None:
            raise ValueError('valve_command: the simulator is force-driven (actuation="force"); '
                             'create it with actuation="hydraulic"')
        self.hydraulics.command(spools)

    @property
    def slew_torque_nm(self) -> float:
        return float(self._actuators[0])

    @property
    def cylinder_forces_n(self) -> np.ndarray:
        return self._actuators[1:].copy()

    def holding_command(self) -> tuple[float, np.ndarray]:
        """The slew torque and cylinder forces that hold the current pose at rest (gravity, soil, payload)."""
        return self.model.static_actuator_forces(self.q)

    # -- stepping -------------------------------------------------------------------------------------
    def step(self, n: int = 1) -> None:
        """Advance n physics steps of fixed RK4 with the current command."""
        m = self.model
        hyd = self.hydraulics
        if self.soil is None and hyd is not None:
            self.q, self.qd = hk.hydraulic_rk4_steps(self.q, self.qd, self.dt_s, n, hyd.substeps, hyd.state,
                                                     self._actuators, self._tip_force, *hyd.args,
                                                     m.bound_parameters)
            self.step_count += n
            return
        if self.soil is None:
            self.q, self.qd = m.rk4(self.q, self.qd, self.dt_s, n, self._actuators, self._tip_force)
            self.step_count += n
            return
        # the resistance at a step's start state is held over the step; steps_with() advances the soil at
        # the step's end state, leaves the next step's resistance in self._tip_force and the payload in m
        if hyd is None:
            self.q, self.qd = self.soil.steps_with(m, self.q, self.qd, self.dt_s, n, self.step_count,
                                                   self._actuators, self._tip_force)
            self.step_count += n
            return
        for _ in range(n):
            hyd.update(self.q, self.qd, self.dt_s, self._actuators, m)
            self.q, self.qd = self.soil.steps_with(m, self.q, self.qd, self.dt_s, 1, self.step_count,
                                                   self._actuators, self._tip_force)
            self.step_count += 1

    def is_finite(self) -> bool:
        return bool(np.all(np.isfinite(self.q)) and np.all(np.isfinite(self.qd)))

    # -- outputs --------------------------------------------------------------------------------------
    def snapshot(self) -> Snapshot:
        """A copy of the current outputs, in REP 103 frames."""
        m = self.model
        q, qd = self.q, self.qd
        j = m.joint_index
        s, sdot = m.cylinder_motion(q, qd)
        joints_qd = qd[j]
        poses = m.body_poses(q)
        chassis = poses[0]
        tip_pos, _, tip_rot = m.bucket_tip(q, qd)
        if m.foundation == 'deformable':
            rot0 = chassis.rotation
            e_mat, _ = k.bryant_rate_matrix(q[3:6], qd[3:6])
            lin = R_REP_PAPER @ (rot0.T @ qd[0:3])
            ang = R_REP_PAPER @ (e_mat @ qd[3:6])
        else:
            lin = np.zeros(3)
            ang = np.zeros(3)
        efforts = m.generalized_actuator_forces(q, self._actuators[0], self._actuators[1:])[j]
        force = self._tip_force
        soil = self.soil
        return Snapshot(
            time_s=self.time_s, step=self.step_count,
            joint_positions_rad=q[j].copy(), joint_velocities_rad_s=joints_qd.copy(), joint_efforts=efforts,
            cylinder_lengths_m=s, cylinder_velocities_m_s=sdot, cylinder_forces_n=self._actuators[1:].copy(),
            base_position_m=R_REP_PAPER @ chassis.origin_m, base_orientation_xyzw=_quaternion_xyzw(chassis.rotation),
            base_linear_velocity_m_s=lin, base_angular_velocity_rad_s=ang,
            tip_position_m=R_REP_PAPER @ tip_pos, tip_orientation_xyzw=_quaternion_xyzw(tip_rot),
            tip_force_world_n=R_REP_PAPER @ force, tip_force_bucket_n=R_REP_PAPER @ (tip_rot.T @ force),
            cutting_depth_m=float(soil.cutting_depth_m) if soil is not None else 0.0,
            payload_mass_kg=float(soil.payload_mass_kg) if soil is not None else 0.0,
            **(self._hydraulic_outputs() if self.hydraulics is not None else {}),
        )

    def _hydraulic_outputs(self) -> dict[str, object]:
        h = self.hydraulics
        return {'chamber_pressures_pa': h.chamber_pressures_pa, 'pump_pressure_pa': h.pump_pressure_pa,
                'pump_flow_m3_s': h.pump_flow_m3_s(), 'spool_positions': h.u.copy()}
