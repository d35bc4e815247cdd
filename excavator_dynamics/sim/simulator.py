"""The simulation loop: the state, the actuator command, fixed-step RK4 and the soil coupling.

The node, the offline `excavator simulate`, the bag replay and the benchmarks all step this one class, so
that the same commands at the same steps give the same states to the last bit.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Protocol

import numpy as np

from ..conventions import ACTUATIONS, R_REP_PAPER, FloatArray, record_offsets, record_row
from ..dynamics import bound
from ..dynamics import kernel as k
from ..dynamics.model import ExcavatorModel, ModelData
from ..dynamics.packing import unpack
from ..dynamics.views import keep_alive, unowned, window
from ..hydraulics import HydraulicCircuit, HydraulicParameters, parse_hydraulics, require_stable
from ..hydraulics import kernel as hk


class SoilCoupling(Protocol):
    """What the simulator needs of a soil model (excavator_dynamics.soil provides one)."""

    @property
    def payload_mass_kg(self) -> float: ...

    @property
    def payload_centre_m(self) -> np.ndarray: ...

    @property
    def cutting_depth_m(self) -> float: ...

    def resistance_force_n(self, time_s: float, tip_position_m: np.ndarray, tip_velocity_m_s: np.ndarray,
                           bucket_rotation: np.ndarray) -> np.ndarray: ...

    def steps_with(self, data: ModelData, q: np.ndarray, qd: np.ndarray, dt_s: float, steps: int,
                   first_step: int, actuators: np.ndarray, tip_force_n: np.ndarray, ring: np.ndarray = ...,
                   period: int = 0, record_from: int = 0) -> tuple[np.ndarray, np.ndarray]: ...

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


#: The Snapshot fields :func:`_outputs_kernel` computes, with their lengths, in the order of its output (the
#: order of Snapshot's fields from joint_positions_rad on).
OUTPUT_FIELDS: tuple[tuple[str, int], ...] = (
    ('joint_positions_rad', 4), ('joint_velocities_rad_s', 4), ('joint_efforts', 4), ('cylinder_lengths_m', 3),
    ('cylinder_velocities_m_s', 3), ('cylinder_forces_n', 3), ('base_position_m', 3),
    ('base_orientation_xyzw', 4), ('base_linear_velocity_m_s', 3), ('base_angular_velocity_rad_s', 3),
    ('tip_position_m', 3), ('tip_orientation_xyzw', 4), ('tip_force_world_n', 3), ('tip_force_bucket_n', 3))
_OUTPUT_ENDS = np.cumsum([n for _, n in OUTPUT_FIELDS]).tolist()
_OUTPUT_SLICES = tuple(slice(end - n, end) for (_, n), end in zip(OUTPUT_FIELDS, _OUTPUT_ENDS))
_OUTPUT_SIZE = _OUTPUT_ENDS[-1]
#: The numbers of a Snapshot in the order of its outputs array (the ``.base`` of its array fields, which
#: :meth:`Simulator.snapshot` fills): OUTPUT_FIELDS, then the two scalars (float copies of the last two).
SNAPSHOT_NUMBERS: tuple[tuple[str, int], ...] = OUTPUT_FIELDS + (('cutting_depth_m', 1), ('payload_mass_kg', 1))


_R_REP = np.ascontiguousarray(R_REP_PAPER)       # a constant of the compiled code below


@k.njit(cache=True)
def _rep(out: FloatArray, at: int, x0: float, x1: float, x2: float) -> None:
    """R_REP_PAPER (x0, x1, x2) into out[at:at + 3]."""
    out[at], out[at + 1], out[at + 2] = k._mv(_R_REP, x0, x1, x2)


@k.njit(cache=True)
def _rep_quaternion(out: FloatArray, at: int, rot: FloatArray, scratch: FloatArray) -> None:
    """The REP 103 quaternion (x, y, z, w) of the paper-frame rotation rot, R_REP rot R_REP^T, into out."""
    for i in range(3):
        for c in range(3):
            acc = 0.0
            for a in range(3):
                acc += _R_REP[i, a] * (rot[a, 0] * _R_REP[c, 0] + rot[a, 1] * _R_REP[c, 1] + rot[a, 2] * _R_REP[c, 2])
            scratch[i, c] = acc
    quat = k.quaternion_xyzw(scratch)
    for i in range(4):
        out[at + i] = quat[i]


@k.njit(cache=True)
def _outputs_kernel(bound: FloatArray, q: FloatArray, qd: FloatArray, actuators: FloatArray, tip_force: FloatArray,
                    out: FloatArray) -> None:
    """The numbers of a Snapshot that follow from the state, the command and the held resistance, in one
    compiled call: into out in the order of OUTPUT_FIELDS, vectors in REP 103 frames. The joints' efforts
    are eqs. (14) and (33) (the slew torque, F_i ds_i/dq_i+1); K and its velocity eq. (16); the chassis's
    velocities on the deformable foundation from (35) (omega = E(phi) phid)."""
    args = unpack(bound)
    n = q.shape[0]
    j0 = n - 4
    kin_size = k.workspace_size(n)
    ws = np.empty(72 + kin_size)      # K, A_-1,4, V_K, A^r_i, s, ds, the four-bar's scratch, the kinematics
    kin = window(ws, 72, (kin_size,))
    q, qd = unowned(q), unowned(qd)
    tip, rot4 = window(ws, 0, (3,)), window(ws, 3, (3, 3))
    k._tip_state_into(q, qd, args[0], args[4], args[5], args[6], args[7], kin, tip, window(ws, 12, (3,)), rot4)
    rot, _, r_o, _, _, _, _, _, _ = k._kin_views(kin, n)     # the kinematics _tip_state_into left there
    arot, s, ds = window(ws, 15, (5, 3, 3)), window(ws, 60, (3,)), window(ws, 63, (3,))
    for i in range(2, 5):
        k._rodrigues_into(args[6][i], q[j0 + i - 1], arot[i])
    k._cylinders_into(args[8], args[9], args[10], args[4], args[6], arot, s, ds, window(ws, 66, (2, 3)))
    for i in range(4):
        out[i] = q[j0 + i]
        out[4 + i] = qd[j0 + i]
    out[8] = actuators[0]
    for c in range(3):
        out[9 + c] = actuators[1 + c] * ds[c]
        out[12 + c] = s[c]
        out[15 + c] = ds[c] * qd[j0 + 1 + c]
        out[18 + c] = actuators[1 + c]
    scratch = window(ws, 15, (3, 3))                          # A^r_i's place, free again
    _rep(out, 21, r_o[0, 0], r_o[0, 1], r_o[0, 2])
    _rep_quaternion(out, 24, rot[0], scratch)
    if n == 10:
        x0, x1, x2 = k._mtv(rot[0], qd[0], qd[1], qd[2])
        _rep(out, 28, x0, x1, x2)
        e_mat = window(ws, 24, (3, 3))
        k._bryant_rate_into(q[3:6], qd[3:6], e_mat, window(ws, 33, (3,)))
        x0, x1, x2 = k._mv(e_mat, qd[3], qd[4], qd[5])
        _rep(out, 31, x0, x1, x2)
    else:
        for i in range(6):
            out[28 + i] = 0.0
    _rep(out, 34, tip[0], tip[1], tip[2])
    _rep_quaternion(out, 37, rot4, scratch)
    _rep(out, 41, tip_force[0], tip_force[1], tip_force[2])
    x0, x1, x2 = k._mtv(rot4, tip_force[0], tip_force[1], tip_force[2])
    _rep(out, 44, x0, x1, x2)
    keep_alive(ws)


class Simulator:
    """Fixed-step simulation of an :class:`ExcavatorModel` driven by actuator commands.

    :attr:`model` is the model given (immutable, shared freely); what the soil changes as it fills the
    bucket (the payload and the bucket's mass properties with it) is this simulator's, in :attr:`data`
    (``ExcavatorModel`` and ``ModelData``, as MuJoCo's ``MjModel`` and ``MjData``): Simulators made from one
    model never disturb each other. ``data.snapshot()`` is the model with the payload of now.

    Args:
        model: the model (rigid or deformable foundation); its payload is the initial one without soil.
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
        self.model = model
        self.data = ModelData(model)
        self.rate_hz = float(rate_hz)
        self.dt_s = 1.0 / self.rate_hz
        self.soil = soil
        self._q0 = self.model.state_from_joints(initial_joint_positions)
        if self.hydraulics is not None:
            require_stable(self.data.loaded, self.hydraulics.params, self._q0, rate_hz=self.rate_hz)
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
            self.data.set_payload(self.soil.payload_mass_kg, self.soil.payload_centre_m)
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
        return self._q0.copy()  # type: ignore[no-any-return]  # numpy's stubs: Any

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
        return self._actuators[1:].copy()  # type: ignore[no-any-return]  # numpy's stubs: Any

    def holding_command(self) -> tuple[float, np.ndarray]:
        """The slew torque and cylinder forces that hold the current pose at rest (gravity, soil, payload)."""
        return self.data.loaded.static_actuator_forces(self.q)

    # -- stepping -------------------------------------------------------------------------------------
    def step(self, n: int = 1, ring: FloatArray | None = None, period: int = 0, record_from: int = 0) -> None:
        """Advance n physics steps of fixed RK4 with the current command.

        With ``ring``, the sensors' record (conventions.record_offsets; a SensorSuite's): each step after these
        steps' start that is a multiple of ``period`` on the sensors' count (``record_from`` before the first,
        the count across resets) gets its state written into row (step // period) % rows: in the soil's
        compiled steps (force actuation, the default), else between steps split there (:meth:`record_state`).
        The same steps, the same bits, with or without the record."""
        if ring is None or period <= 0:
            self._advance(n)
            return
        if self.soil is not None and self.hydraulics is None:
            self.q, self.qd = self.soil.steps_with(self.data, self.q, self.qd, self.dt_s, n, self.step_count,
                                                   self._actuators, self._tip_force, ring, period, record_from)
            self.step_count += n
            return
        at, end = record_from, record_from + n
        nxt = (at // period + 1) * period
        while nxt <= end:
            self._advance(nxt - at)
            self.record_state(ring, period, nxt)
            at, nxt = nxt, nxt + period
        if at < end:
            self._advance(end - at)

    def record_state(self, ring: FloatArray, period: int, step: int) -> None:
        """The sensors' record of the state now as step ``step`` (a multiple of ``period``), with the circuit's
        pressures and the cylinder lengths under hydraulic actuation (see :meth:`step`)."""
        bound.record_state(self.data.loaded.bound_parameters, self.q, self.qd, self._actuators, self._tip_force,
                           ring, period, step)
        h = self.hydraulics
        if h is not None:
            _, _, _, chambers, pump, lengths = record_offsets(self.model.dof)
            row = record_row(ring, period, step)
            row[chambers:chambers + 8] = h.chamber_pressures_pa.reshape(-1)
            row[pump] = h.pump_pressure_pa
            row[lengths:lengths + 3] = self.model.cylinder_lengths(self.q)

    def _advance(self, n: int) -> None:
        m = self.data.loaded
        hyd = self.hydraulics
        if self.soil is None and hyd is not None:
            q, qd = np.empty_like(self.q), np.empty_like(self.qd)
            hk.hydraulic_rk4_steps(self.q, self.qd, self.dt_s, n, hyd.substeps, hyd.state, self._actuators,
                                   self._tip_force, *hyd.args, m.bound_parameters, q, qd)
            self.q, self.qd = q, qd
            self.step_count += n
            return
        if self.soil is None:
            self.q, self.qd = m.rk4(self.q, self.qd, self.dt_s, n, self._actuators, self._tip_force)
            self.step_count += n
            return
        # the resistance at a step's start state is held over the step; steps_with() advances the soil at
        # the step's end state, leaves the next step's resistance in self._tip_force and the payload in m
        if hyd is None:
            self.q, self.qd = self.soil.steps_with(self.data, self.q, self.qd, self.dt_s, n, self.step_count,
                                                   self._actuators, self._tip_force)
            self.step_count += n
            return
        for _ in range(n):
            hyd.update(self.q, self.qd, self.dt_s, self._actuators, m)
            self.q, self.qd = self.soil.steps_with(self.data, self.q, self.qd, self.dt_s, 1, self.step_count,
                                                   self._actuators, self._tip_force)
            self.step_count += 1

    def is_finite(self) -> bool:
        return bool(np.all(np.isfinite(self.q)) and np.all(np.isfinite(self.qd)))

    # -- outputs --------------------------------------------------------------------------------------
    def snapshot(self) -> Snapshot:
        """A copy of the current outputs, in REP 103 frames (the state's in one compiled call)."""
        values = np.empty(_OUTPUT_SIZE + 2)         # SNAPSHOT_NUMBERS
        _outputs_kernel(self.data.loaded.bound_parameters, self.q, self.qd, self._actuators, self._tip_force, values)
        soil = self.soil
        if soil is not None:
            values[_OUTPUT_SIZE] = soil.cutting_depth_m
            values[_OUTPUT_SIZE + 1] = soil.payload_mass_kg
        else:
            values[_OUTPUT_SIZE:] = 0.0
        depth, payload = values[_OUTPUT_SIZE:].tolist()
        # mypy cannot match a spread list and dict to the Snapshot's fields
        return Snapshot(self.step_count * self.dt_s, self.step_count,  # type: ignore[call-arg]
                        *[values[at] for at in _OUTPUT_SLICES],  # type: ignore[arg-type]
                        depth, payload, **(self._hydraulic_outputs() if self.hydraulics is not None else {}))  # type: ignore[arg-type]

    def _hydraulic_outputs(self) -> dict[str, object]:
        h = self.hydraulics
        assert h is not None
        return {'chamber_pressures_pa': h.chamber_pressures_pa, 'pump_pressure_pa': h.pump_pressure_pa,
                'pump_flow_m3_s': h.pump_flow_m3_s(), 'spool_positions': h.u.copy()}
