"""The ``excavator_sim`` node's parameters as data: one table (name, default, description, constraints, and
what a run-time change sets), and the node's run-time settings that a change sets.

It imports no ROS: ``excavator_dynamics.ros.parameters`` declares, checks and applies these parameters on
the node (rclpy), and the docs build renders docs/node.md's parameter table from :data:`PARAMETERS`
(docs/hooks/tables.py), so the table is written once, here.
"""
from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, NamedTuple

import numpy as np

from excavator_dynamics.conventions import (
    ACTUATIONS,
    DIVERGENCE_POLICIES,
    FIX_STATUSES,
    FOUNDATIONS,
    MACHINE_NAMES,
    SOIL_FOUNDATIONS,
    SOIL_RESISTANCES,
    TIMEOUT_POLICIES,
)
from excavator_dynamics.sim.pacing import batch_steps

if TYPE_CHECKING:
    from excavator_dynamics.ros.command_inbox import CommandInbox
    from excavator_dynamics.sim.command_policy import CommandPolicy
    from excavator_dynamics.sim.pacing import PacingLoop
    from excavator_dynamics.sim.stepping import SteppedSimulation


@dataclass
class NodeSettings:
    """The node's own run-time settings that no component holds."""

    initial_q_rad: list[float]
    """The pose of the next ``~/reset`` (rad; 4 NaN: the model file's)."""
    terrain_stride: int
    """Every N-th terrain node in x and y on ``~/terrain``."""
    frames: dict[str, str]
    """The frame ids the messages carry, by parameter name (the publication holds the same dict)."""
    gnss_fix_status: str = 'fix'
    """The GNSS receiver's fix status (the SensorSuite's, with sensors)."""


class RunTime(NamedTuple):
    """What a run-time parameter change sets: the node's components (under the node's lock)."""

    core: SteppedSimulation
    pacing: PacingLoop
    policy: CommandPolicy
    inbox: CommandInbox
    settings: NodeSettings
    rate_hz: float
    sensors: Any = None         # the SensorSuite with `sensors: true`


#: A parameter's run-time change: (what it sets, the new value, every parameter's value with it).
Apply = Callable[[RunTime, Any, dict[str, Any]], None]


class ParamSpec(NamedTuple):
    """One node parameter: its default, description, constraints and, unless it is read-only, what a
    change at run time sets (``apply``)."""

    name: str
    default: Any
    description: str
    read_only: bool = False
    range: tuple[float, float] | None = None
    choices: tuple[str, ...] | None = None
    apply: Apply | None = None
    constraint: str = ''
    """What else :func:`excavator_dynamics.ros.parameters.check` asks of a value, in words (the docs'
    range column; the range and the choices speak for themselves)."""


def _publish_rate(t: RunTime, value: float, p: dict[str, Any]) -> None:
    t.core.steps_per_publish = steps_per_publish(value, p['physics_rate_hz'])
    t.pacing.batch_steps = batch_steps(t.core.steps_per_publish, 1.0 / t.rate_hz)


def _force_limits(t: RunTime, value: list[float], _p: dict[str, Any]) -> None:
    t.inbox.cylinder_force_limits_n = np.array(value, dtype=float)
    t.policy.hold_limits[1:] = value


def _torque_limit(t: RunTime, value: float, _p: dict[str, Any]) -> None:
    t.inbox.slew_torque_limit_nm = float(value)
    t.policy.hold_limits[0] = value


def _fix_status(t: RunTime, value: str, _p: dict[str, Any] | None = None) -> None:
    t.settings.gnss_fix_status = value
    if t.sensors is not None:
        t.sensors.set_fix_status(value, t.core.total_steps)


def _frame(name: str) -> Apply:
    def apply(t: RunTime, value: str, _p: dict[str, Any]) -> None:
        t.settings.frames[name] = value
    return apply


PARAMETERS: tuple[ParamSpec, ...] = (
    ParamSpec('model_file', '', 'YAML model file; empty = the packaged file of the machine named by machine',
              read_only=True),
    ParamSpec('machine', 'paper', 'the packaged machine when model_file is empty: paper (Section 5, a 16-17 t '
              'class linkage) or class20t (a 20-22 t class machine from Cat 320 spec-sheet dimensions; '
              'docs/machines.md)', read_only=True, choices=MACHINE_NAMES),
    ParamSpec('foundation', 'rigid', 'rigid (4 DOF) or deformable (10 DOF, eq. (34)-(40))', read_only=True,
              choices=FOUNDATIONS),
    ParamSpec('soil_foundation', 'winkler', 'deformable foundation\'s soil: winkler (compression-only bed '
              'under the tracks) or linear', read_only=True, choices=SOIL_FOUNDATIONS),
    ParamSpec('soil_resistance', 'fee', 'digging resistance at K: none (free air), fee (Reece/McKyes on a '
              'terrain the bucket cuts), paper (eq. (15) with the F_w(t) of Section 5)', read_only=True,
              choices=SOIL_RESISTANCES),
    ParamSpec('actuation', 'force', 'force = the actuator forces on ~/cylinder_forces and ~/slew_torque; '
              'hydraulic = spool positions on ~/valve_commands through the hydraulic circuit '
              '(docs/hydraulics.md), pressures on ~/cylinder_pressures; there the command timeout sets the spools to '
              'neutral (the closed valves hold the machine) under either command_timeout_policy', read_only=True,
              choices=ACTUATIONS),
    ParamSpec('soil_file', '', 'YAML file with a soil: section (docs/soil.md); empty = the packaged '
              'config/soil.yaml',
              read_only=True),
    ParamSpec('record_path', '', 'MCAP file to record every publication and command to from start-up '
              '(docs/recording.md); empty = not recording until ~/record true', read_only=True),
    ParamSpec('physics_rate_hz', 1000.0, 'fixed physics (RK4) step rate, Hz of sim time', read_only=True,
              range=(10.0, 20000.0)),
    ParamSpec('publish_rate_hz', 250.0, 'state publication rate, Hz of sim time; must divide physics_rate_hz',
              range=(1.0, 1000.0), apply=_publish_rate, constraint='divides physics_rate_hz'),
    ParamSpec('real_time_factor', 1.0, 'sim seconds per wall second; 0 = as fast as possible',
              range=(0.0, 1000.0), apply=lambda t, v, _p: t.pacing.set_real_time_factor(v)),
    ParamSpec('start_paused', False, 'start paused (then ~/pause false, or ~/step N)', read_only=True),
    ParamSpec('initial_joint_positions', [float('nan')] * 4,
              'slew, boom, arm, bucket at start and after ~/reset (rad); NaN = the model file\'s '
              'initial_joint_positions_rad; a change applies at the next reset',
              apply=lambda t, v, _p: setattr(t.settings, 'initial_q_rad', [float(x) for x in v]),
              constraint='4 finite values within the joint ranges, or 4 NaN'),
    ParamSpec('cylinder_force_limits_n', [1.0e6, 1.0e6, 1.0e6],
              'largest |force| accepted on ~/cylinder_forces, boom, arm, bucket (N)', apply=_force_limits,
              constraint='3 values >= 0'),
    ParamSpec('slew_torque_limit_nm', 5.0e5, 'largest |torque| accepted on ~/slew_torque (N m)',
              range=(0.0, 1.0e9), apply=_torque_limit),
    ParamSpec('command_timeout_s', 0.5, 'sim seconds without a command before the fallback; 0 = never',
              range=(0.0, 3600.0),
              apply=lambda t, v, _p: setattr(t.policy, 'timeout_steps', period_in_steps(v, t.rate_hz))),
    ParamSpec('command_timeout_policy', 'hold',
              'hold = forces that hold the pose where the timeout struck; zero = all forces zero',
              choices=TIMEOUT_POLICIES, apply=lambda t, v, _p: t.policy.set_timeout_policy(v)),
    ParamSpec('hold_frequency_hz', 2.0, 'natural frequency of the hold policy\'s PD on the latched pose',
              range=(0.01, 50.0), apply=lambda t, v, _p: t.policy.set_hold_gains(frequency_hz=v)),
    ParamSpec('hold_damping_ratio', 1.0, 'damping ratio of the hold policy\'s PD', range=(0.0, 10.0),
              apply=lambda t, v, _p: t.policy.set_hold_gains(damping_ratio=v)),
    ParamSpec('divergence_speed_limit', 50.0,
              'sanity bound on the norm of the generalized speeds |qd| (rad/s, m/s); beyond it the state '
              'has diverged',
              range=(1.0e-3, 1.0e6), apply=lambda t, v, _p: setattr(t.core, 'speed_limit', float(v))),
    ParamSpec('divergence_policy', 'reset',
              'reset = back to the initial state and hold; pause = stop stepping until ~/reset',
              choices=DIVERGENCE_POLICIES, apply=lambda t, v, _p: setattr(t.core, 'divergence_policy', v)),
    ParamSpec('terrain_period_s', 1.0, 'sim seconds between ~/terrain clouds (with a soil model); 0 = only '
              'at start and after ~/reset', range=(0.0, 3600.0),
              apply=lambda t, v, _p: setattr(t.core, 'terrain_steps', period_in_steps(v, t.rate_hz))),
    ParamSpec('terrain_stride', 4, 'publish every N-th terrain node in x and y', range=(1, 100),
              apply=lambda t, v, _p: setattr(t.settings, 'terrain_stride', int(v))),
    ParamSpec('odom_frame_id', 'odom', 'fixed frame of ~/base_odom and ~/bucket_tip_pose',
              apply=_frame('odom_frame_id'), constraint='not empty'),
    ParamSpec('base_frame_id', 'base_link', 'child frame of ~/base_odom and of /tf\'s odom transform (chassis, '
              'at C0; the URDF\'s root is base_link: keep it so for one connected tree)',
              apply=_frame('base_frame_id'), constraint='not empty'),
    ParamSpec('tip_frame_id', 'bucket_tip', 'frame of ~/bucket_tip_wrench: at K, bucket axes (the URDF\'s '
              'bucket_tip link)', apply=_frame('tip_frame_id'), constraint='not empty'),
    ParamSpec('sensors', False, 'publish what a machine-control system sees: IMUs on the links, the cab\'s GNSS, '
              'the hydraulic transducers, with their errors (docs/sensors.md) on ~/sensors/...', read_only=True),
    ParamSpec('sensors_file', '', 'YAML file with a sensors: section (docs/sensors.md); empty = the packaged '
              'config/sensors.yaml', read_only=True),
    ParamSpec('gnss_fix_status', 'fix', 'the GNSS receiver\'s fix (with sensors): fix (RTK fixed), float (RTK '
              'float: larger noise) or none (no fix: status -1, no position, no heading)', choices=FIX_STATUSES,
              apply=lambda t, v, _p: _fix_status(t, v)),
    ParamSpec('clock_topic', '/clock', "topic of the sim clock: /clock (what use_sim_time nodes follow), a "
              "relative name such as clock (under the node's namespace: several machines in one domain), or "
              "empty for no clock", read_only=True, constraint='a topic name, or empty'),
)

PARAMETER_SPECS: dict[str, ParamSpec] = {p.name: p for p in PARAMETERS}


def steps_per_publish(publish_rate_hz: float, physics_rate_hz: float) -> int:
    """Physics steps per publication."""
    return max(1, round(physics_rate_hz / publish_rate_hz))


def period_in_steps(period_s: float, physics_rate_hz: float) -> int:
    """A period of sim time in whole physics steps (at least one); 0 for a period <= 0 (never)."""
    return 0 if period_s <= 0 else max(1, round(period_s * physics_rate_hz))
