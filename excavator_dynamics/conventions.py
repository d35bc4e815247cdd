"""Names, axes and choices shared by every layer: the one place each of them is spelled out.

The paper's frames and the REP 103 frames the ROS side uses are related by :data:`R_REP_PAPER`
(docs/frames.md).
"""
from __future__ import annotations

from fractions import Fraction
from typing import Any, NamedTuple, TypeAlias

import numpy as np
import numpy.typing as npt

#: The type of every float64 array of the package (the kernels' arguments, the states, the forces): for mypy.
FloatArray: TypeAlias = npt.NDArray[np.float64]
#: An array of any dtype (int indices, bool masks, and floats where the dtype is not known to mypy).
AnyArray: TypeAlias = npt.NDArray[Any]

#: The arm's joints, in the order of the paper's q1..q4 (rad).
JOINT_NAMES = ('slew', 'boom', 'arm', 'bucket')
#: The bodies V0..V4 of Section 2.
BODY_NAMES = ('chassis', 'platform', 'boom', 'arm', 'bucket')
#: The hydraulic cylinders HC1..HC3, in the order of the joints they drive (boom, arm, bucket). These are the
#: names of ``~/cylinder_states`` and of recordings: distinct from the joint names, so the two JointStates can
#: be merged. Recordings made before the rename carry 'boom', 'arm', 'bucket' and load with those names.
CYLINDER_NAMES = ('boom_cylinder', 'arm_cylinder', 'bucket_cylinder')
#: The joint each cylinder drives; the model file's ``cylinders.stroke_m`` is keyed by these.
CYLINDER_JOINTS = ('boom', 'arm', 'bucket')
#: The deformable foundation's extra coordinates, eq. (34): C0's position and the chassis's Bryant angles.
BASE_COORDINATE_NAMES = ('x', 'y', 'z', 'phi1', 'phi2', 'phi3')
#: Eq. (3): e_1 = [0, 0, 1], e_2 = e_4 = [1, 0, 0], e_3 = [-1, 0, 0] (row 0 unused: the chassis has no joint).
JOINT_AXES = np.array([[0.0, 0.0, 0.0], [0.0, 0.0, 1.0], [1.0, 0.0, 0.0], [-1.0, 0.0, 0.0], [1.0, 0.0, 0.0]])

#: The packaged machines (``load_model(machine=...)``, the node's ``machine``, the CLI's ``--machine``): the
#: paper's Section 5 machine (a 16-17 t class linkage on a 19.7 t machine) and a 20-22 t class machine built
#: from Caterpillar 320 spec-sheet dimensions (docs/machines.md).
MACHINE_NAMES = ('paper', 'class20t')
#: ``load_model(foundation=...)``: 4 DOF on a rigid base, or 10 DOF on a deformable soil foundation.
FOUNDATIONS = ('rigid', 'deformable')
#: The deformable foundation's soil: a compression-only Winkler bed under the tracks, or linear springs.
SOIL_FOUNDATIONS = ('winkler', 'linear')
#: The digging resistance at K: Reece/McKyes on a terrain (fee), the paper's F_w(t) (paper), none.
SOIL_RESISTANCES = ('none', 'fee', 'paper')

#: ``Simulator(actuation=...)`` and the node's ``actuation`` parameter: actuator forces commanded directly
#: (``~/cylinder_forces``, ``~/slew_torque``), or spool positions through the hydraulic circuit (``~/valve_commands``).
ACTUATIONS = ('force', 'hydraulic')
#: The order of ``~/valve_commands``, ``Simulator.valve_command``, the Snapshot's spools and recordings: the
#: joints' (as ``joint_states`` and ``~/cylinder_pressures``). Recordings of format version 1 carry
#: ``~/valve_commands`` as boom, arm, bucket, slew; ``bag.load`` puts them in this order.
VALVE_COMMAND_NAMES = JOINT_NAMES
#: The node's ``command_timeout_policy`` (``CommandPolicy``): hold the pose where the timeout struck, or zero forces.
TIMEOUT_POLICIES = ('hold', 'zero')
#: The node's ``divergence_policy`` (``SteppedSimulation``): back to the initial state and hold, or stop stepping.
DIVERGENCE_POLICIES = ('reset', 'pause')
#: The GNSS receiver's fix status (the node's ``gnss_fix_status``, ``SensorSuite.set_fix_status``).
FIX_STATUSES = ('fix', 'float', 'none')
#: The chambers of ``~/cylinder_pressures``: a (cap side, motor port a) and b (rod side, port b) of each function.
CHAMBER_NAMES = ('slew_motor_a', 'slew_motor_b', 'boom_cylinder_a', 'boom_cylinder_b', 'arm_cylinder_a',
                 'arm_cylinder_b', 'bucket_cylinder_a', 'bucket_cylinder_b')

#: R_rep_paper: components in the paper's frames -> components in REP 103 frames (x_rep = eta, y_rep = -xi).
R_REP_PAPER = np.array([[0.0, 1.0, 0.0], [-1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])


class SensorInputs(NamedTuple):
    """A state the sensors (excavator_dynamics.sensors) read, given whole (paper frames, SI): what
    ``SensorSuite.record`` takes offline. The simulator writes the same numbers into the suite's record
    itself (:func:`record_offsets`)."""

    q: np.ndarray
    qd: np.ndarray
    qdd: np.ndarray
    chamber_pressures_pa: np.ndarray | None = None      # (4, 2): hydraulic only
    pump_pressure_pa: float = 0.0
    cylinder_lengths_m: np.ndarray | None = None        # (3,): hydraulic only


def record_width(n: int) -> int:
    """The width of a row of the sensors' record of a model of ``n`` coordinates (:func:`record_offsets`)."""
    return 13 + 3 * n


def record_offsets(n: int) -> tuple[int, int, int, int, int, int]:
    """Where a row of the sensors' record keeps each number of one physics step, for ``n`` coordinates:
    (q, qd, qdd, the 8 chamber pressures (Pa), the pump pressure (Pa), the 3 cylinder lengths (m)); column 0
    is the step itself (the sensors' count, across resets). The simulator writes a row at each step that is a
    multiple of the record's period, into row (step // period) % rows (``Simulator.step``'s ``ring``); the
    circuit's numbers are zeros without one."""
    return 1, 1 + n, 1 + 2 * n, 1 + 3 * n, 9 + 3 * n, 10 + 3 * n


def write_record(row: np.ndarray, step: int, inputs: SensorInputs) -> None:
    """Write a given state into a row of the sensors' record as physics step ``step`` (:func:`record_offsets`;
    the circuit's numbers only where given)."""
    n = len(inputs.q)
    at_q, at_qd, at_qdd, chambers, pump, lengths = record_offsets(n)
    row[0] = step
    row[at_q:at_q + n], row[at_qd:at_qd + n], row[at_qdd:at_qdd + n] = inputs.q, inputs.qd, inputs.qdd
    if inputs.chamber_pressures_pa is not None:
        row[chambers:chambers + 8] = np.ravel(inputs.chamber_pressures_pa)
    row[pump] = inputs.pump_pressure_pa
    if inputs.cylinder_lengths_m is not None:
        row[lengths:lengths + 3] = inputs.cylinder_lengths_m


def record_row(ring: np.ndarray, period: int, step: int) -> np.ndarray:
    """The row of the sensors' record ``ring`` that holds physics step ``step`` (a multiple of ``period``):
    row (step // period) % rows (:func:`record_offsets`; its column 0 says which step it holds)."""
    return ring[(step // period) % ring.shape[0]]


def given_record(q: np.ndarray, qd: np.ndarray | None = None, qdd: np.ndarray | None = None) -> np.ndarray:
    """A record of one row (period 1) holding a given state as step 0, zeros for qd and qdd not given: what
    the sensors' offline calls read (their ``sample`` at a given state)."""
    rest = np.zeros(len(q))
    record = np.zeros((1, record_width(len(q))))
    write_record(record[0], 0, SensorInputs(q, rest if qd is None else qd, rest if qdd is None else qdd))
    return record


def physics_clock(rate_hz: float) -> Fraction:
    """A physics rate as the node's clock keeps it: a fraction of denominator <= 1000, whose steps' stamps are
    whole nanoseconds (the node, its sensors, a replay of its recording)."""
    return Fraction(float(rate_hz)).limit_denominator(1000)
