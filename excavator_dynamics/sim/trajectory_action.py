"""What decides a ``control_msgs/action/FollowJointTrajectory`` goal's outcome, ROS-free: the goal's tolerances
onto the follower's :class:`~excavator_dynamics.sim.trajectory.Tolerances`, and the follower's result (or a
refusal, a cancel, a preemption) onto the action's result: a terminal state and FollowJointTrajectory.Result's
standard error code with a one-line ``error_string``. The ``excavator_controller`` node (ros/controller.py) is
the plumbing around it, as ros2_controllers' joint_trajectory_controller (JTC) decides:

- **tolerances** (JTC's ``get_segment_tolerances``): per joint of the goal's ``path_tolerance`` and
  ``goal_tolerance``, a position > 0 replaces the node's default, 0 keeps it, -1 unchecks it (0 here);
  ``goal_time_tolerance`` the same way. Any other negative value, or a joint the controller does not have,
  keeps all the defaults (with a warning). The follower checks positions only: velocity and acceleration
  tolerances, and the component tolerances, are not checked (a warning says so when one is given);
- **a goal the follower refuses** (the reasons of ~/joint_trajectory, :class:`TrajectoryError`): aborted
  at once with INVALID_JOINTS (no, unknown or repeated joints), OLD_HEADER_TIMESTAMP (a start stamp with
  the end in the past) or INVALID_GOAL (anything else), ``error_string`` the reason. (JTC rejects such a
  goal without a result; accepting and aborting gives the client the code and the reason, as the .action
  documents them.) A refused goal preempts nothing;
- **succeeded**: SUCCESSFUL; **aborted by a tolerance**: PATH_TOLERANCE_VIOLATED or GOAL_TOLERANCE_VIOLATED
  with the follower's reason (the joint, its error, the tolerance); the machine holds where it is;
- **preempted** (a new goal, a trajectory on ``~/joint_trajectory``, a position or velocity command, the
  joystick, an empty trajectory): aborted with INVALID_GOAL and the reason (as JTC's "Current goal preempted
  by new incoming action.");
- **canceled**: the machine holds where it is; result canceled, error code SUCCESSFUL and the reason (JTC's
  result is empty).
"""
from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

from ..conventions import JOINT_NAMES
from .trajectory import Tolerances, TrajectoryError

#: FollowJointTrajectory.Result's error codes (the same integers as control_msgs').
SUCCESSFUL = 0
INVALID_GOAL = -1
INVALID_JOINTS = -2
OLD_HEADER_TIMESTAMP = -3
PATH_TOLERANCE_VIOLATED = -4
GOAL_TOLERANCE_VIOLATED = -5
ERROR_CODES = {'SUCCESSFUL': SUCCESSFUL, 'INVALID_GOAL': INVALID_GOAL, 'INVALID_JOINTS': INVALID_JOINTS,
               'OLD_HEADER_TIMESTAMP': OLD_HEADER_TIMESTAMP, 'PATH_TOLERANCE_VIOLATED': PATH_TOLERANCE_VIOLATED,
               'GOAL_TOLERANCE_VIOLATED': GOAL_TOLERANCE_VIOLATED}
#: JTC's value that unchecks a tolerance.
ERASE = -1.0


@dataclass(frozen=True)
class JointToleranceValues:
    """One control_msgs/JointTolerance as plain values (0: the default, -1: unchecked)."""

    name: str
    position: float = 0.0
    velocity: float = 0.0
    acceleration: float = 0.0


@dataclass(frozen=True)
class GoalOutcome:
    """A goal's end: ``state`` (succeeded, aborted or canceled), the error code and the one-line reason."""

    state: str
    error_code: int
    error_string: str


def _resolve(default: float, value: float) -> float:
    """JTC's ``resolve_tolerance_source``: > 0 the goal's, -1 none (0), 0 the default; ValueError otherwise."""
    if value > 0.0:
        return float(value)
    if abs(value - ERASE) < 1.2e-7:               # within float epsilon, as JTC
        return 0.0
    if value < 0.0 or not math.isfinite(value):
        raise ValueError(f'illegal tolerance {value!r}')
    return float(default)


def goal_tolerances(defaults: Tolerances, path: Sequence[JointToleranceValues],
                    goal: Sequence[JointToleranceValues], goal_time_s: float, *,
                    joint_names: Sequence[str] = JOINT_NAMES) -> tuple[Tolerances, list[str]]:
    """The tolerances of a goal (module docstring) over the node's ``defaults``, and the warnings (one line
    each): why the defaults were kept, or which given tolerances are not checked."""
    names = tuple(joint_names)
    warnings: list[str] = []
    try:
        goal_time = _resolve(defaults.goal_time_s, goal_time_s)
    except ValueError:
        return defaults, [f'goal_time_tolerance {goal_time_s!r} s is illegal: the default tolerances are used']
    resolved = {'path_tolerance': list(defaults.path_rad), 'goal_tolerance': list(defaults.goal_rad)}
    for field, given in (('path_tolerance', path), ('goal_tolerance', goal)):
        values = resolved[field]
        for tol in given:
            if tol.name not in names:
                return defaults, [f'{field} names joint {tol.name!r}, which the controller does not have '
                                  f'({", ".join(names)}): the default tolerances are used']
            j = names.index(tol.name)
            try:
                values[j] = _resolve(values[j], tol.position)
                for kind in ('velocity', 'acceleration'):
                    _resolve(0.0, getattr(tol, kind))
            except ValueError:
                return defaults, [f'{field} of joint {tol.name!r} has an illegal tolerance: the default '
                                  'tolerances are used']
            unchecked = [kind for kind in ('velocity', 'acceleration') if getattr(tol, kind) > 0.0]
            if unchecked:
                warnings.append(f'{field} of joint {tol.name!r}: {" and ".join(unchecked)} not checked '
                                '(positions only)')
    return Tolerances(tuple(resolved['path_tolerance']), tuple(resolved['goal_tolerance']), goal_time), warnings


def refused(exc: TrajectoryError) -> GoalOutcome:
    """A goal whose trajectory the follower refused: aborted with the code of the reason's kind."""
    code = {'joints': INVALID_JOINTS, 'old': OLD_HEADER_TIMESTAMP}.get(getattr(exc, 'kind', ''), INVALID_GOAL)
    return GoalOutcome('aborted', code, str(exc))


def preempted(reason: str) -> GoalOutcome:
    """Ended by something else the controller took: aborted, INVALID_GOAL, ``preempted <reason>``."""
    return GoalOutcome('aborted', INVALID_GOAL, f'preempted {reason}'.strip())


def canceled(reason: str = 'canceled by the client: holding') -> GoalOutcome:
    return GoalOutcome('canceled', SUCCESSFUL, reason)


def follower_outcome(result: str, reason: str, violated: str = '') -> GoalOutcome | None:
    """The outcome of the follower's result for the goal's trajectory (FollowerStatus.result, .reason,
    .violated), or None while it runs ('' : waiting or following)."""
    if result == 'succeeded':
        return GoalOutcome('succeeded', SUCCESSFUL, reason or 'the goal is reached within its tolerance')
    if result == 'aborted':
        code = GOAL_TOLERANCE_VIOLATED if violated == 'goal' else PATH_TOLERANCE_VIOLATED
        return GoalOutcome('aborted', code, reason)
    if result in ('replaced', 'stopped'):
        return preempted(reason or f'({result})')
    return None


__all__ = ['ERASE', 'ERROR_CODES', 'GOAL_TOLERANCE_VIOLATED', 'INVALID_GOAL', 'INVALID_JOINTS',
           'OLD_HEADER_TIMESTAMP', 'PATH_TOLERANCE_VIOLATED', 'SUCCESSFUL', 'GoalOutcome', 'JointToleranceValues',
           'canceled', 'follower_outcome', 'goal_tolerances', 'preempted', 'refused']
