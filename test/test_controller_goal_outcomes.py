"""The rules of ``~/follow_joint_trajectory``'s outcomes, ROS-free (sim/trajectory_action.py; no control_msgs, no
rclpy): the goal's tolerances over the node's (joint_trajectory_controller's resolve rules), the error codes
of refused trajectories, of the follower's results and of preemption; the follower's per-trajectory
tolerances and the numbers its results name. The action server itself: test_controller_action.py."""
from __future__ import annotations

import numpy as np
import pytest

from excavator_dynamics.sim import trajectory_action as ta
from excavator_dynamics.sim.trajectory import (
    JointTrajectory,
    Tolerances,
    TrajectoryError,
    TrajectoryFollower,
    TrajectoryPoint,
    validate_trajectory,
)

LIMITS = np.array([[-3.0, 3.0], [-1.0, 1.0], [-1.0, 1.0], [-2.0, 2.0]])
DEFAULTS = Tolerances((0.1, 0.1, 0.1, 0.1), (0.01, 0.01, 0.01, 0.01), 0.5)
J = ta.JointToleranceValues


def test_the_goals_tolerances_replace_keep_or_uncheck_the_defaults():
    tol, warnings = ta.goal_tolerances(DEFAULTS, [J('boom', 0.2), J('arm', -1.0), J('bucket', 0.0)],
                                       [J('slew', 0.05)], 0.0)
    assert tol == Tolerances((0.1, 0.2, 0.0, 0.1), (0.05, 0.01, 0.01, 0.01), 0.5)
    assert warnings == []
    assert ta.goal_tolerances(DEFAULTS, [], [], 2.0)[0].goal_time_s == 2.0
    assert ta.goal_tolerances(DEFAULTS, [], [], -1.0)[0].goal_time_s == 0.0        # -1: no limit


@pytest.mark.parametrize('path, goal_time, why', [
    ([J('stick', 0.1)], 0.0, "names joint 'stick'"),
    ([J('boom', -0.5)], 0.0, "joint 'boom' has an illegal tolerance"),
    ([J('boom', 0.1, velocity=-2.0)], 0.0, 'illegal tolerance'),
    ([J('boom', float('nan'))], 0.0, 'illegal tolerance'),
    ([], -3.0, 'goal_time_tolerance -3.0 s is illegal'),
])
def test_an_illegal_tolerance_keeps_all_the_defaults_with_a_warning(path, goal_time, why):
    tol, warnings = ta.goal_tolerances(DEFAULTS, path, [], goal_time)
    assert tol == DEFAULTS
    assert len(warnings) == 1 and why in warnings[0], warnings


def test_velocity_and_acceleration_tolerances_are_said_to_be_unchecked():
    tol, warnings = ta.goal_tolerances(DEFAULTS, [], [J('arm', 0.02, velocity=0.1, acceleration=1.0)], 0.0)
    assert tol.goal_rad == (0.01, 0.01, 0.02, 0.01)
    assert warnings == ["goal_tolerance of joint 'arm': velocity and acceleration not checked (positions only)"]


def _refusal(traj: JointTrajectory, now_s: float = 10.0) -> ta.GoalOutcome:
    with pytest.raises(TrajectoryError) as info:
        validate_trajectory(traj, limits_rad=LIMITS, now_s=now_s)
    return ta.refused(info.value)


@pytest.mark.parametrize('traj, code, why', [
    (JointTrajectory(('stick',), (TrajectoryPoint(1.0, (0.0,)),)), ta.INVALID_JOINTS, "unknown joint 'stick'"),
    (JointTrajectory(('boom', 'boom'), (TrajectoryPoint(1.0, (0.0, 0.0)),)), ta.INVALID_JOINTS, 'named 2 times'),
    (JointTrajectory((), ()), ta.INVALID_JOINTS, 'names no joints'),
    (JointTrajectory(('boom',), (TrajectoryPoint(1.0, (0.0,)),), 1.0), ta.OLD_HEADER_TIMESTAMP, 'in the past'),
    (JointTrajectory(('boom',), (TrajectoryPoint(1.0, (5.0,)),)), ta.INVALID_GOAL, "outside the joint's range"),
    (JointTrajectory(('boom',), (TrajectoryPoint(1.0, (0.0,)), TrajectoryPoint(0.5, (0.0,)))), ta.INVALID_GOAL,
     'times must increase'),
])
def test_a_refused_trajectory_aborts_with_the_code_of_its_reason(traj, code, why):
    outcome = _refusal(traj)
    assert outcome.state == 'aborted' and outcome.error_code == code
    assert why in outcome.error_string


def test_the_followers_results_map_onto_the_error_codes():
    assert ta.follower_outcome('', '') is None
    assert ta.follower_outcome('succeeded', '') == ta.GoalOutcome(
        'succeeded', ta.SUCCESSFUL, 'the goal is reached within its tolerance')
    assert ta.follower_outcome('aborted', 'path tolerance: x', 'path').error_code == ta.PATH_TOLERANCE_VIOLATED
    assert ta.follower_outcome('aborted', 'goal tolerance: x', 'goal').error_code == ta.GOAL_TOLERANCE_VIOLATED
    assert ta.follower_outcome('replaced', 'by a position command') == ta.GoalOutcome(
        'aborted', ta.INVALID_GOAL, 'preempted by a position command')
    assert ta.follower_outcome('stopped', 'by the joystick').error_string == 'preempted by the joystick'
    assert ta.canceled().state == 'canceled' and ta.canceled().error_code == ta.SUCCESSFUL
    assert ta.ERROR_CODES == {'SUCCESSFUL': 0, 'INVALID_GOAL': -1, 'INVALID_JOINTS': -2, 'OLD_HEADER_TIMESTAMP': -3,
                              'PATH_TOLERANCE_VIOLATED': -4, 'GOAL_TOLERANCE_VIOLATED': -5}


def _run(follower: TrajectoryFollower, t0: float, t1: float, q: np.ndarray, dt: float = 0.01) -> float:
    t = t0
    while t < t1 - 1e-12:
        follower.sample(t, q, np.zeros(4))
        t += dt
    return t


def test_the_follower_checks_each_trajectory_with_its_own_tolerances_and_names_it_in_its_result():
    f = TrajectoryFollower(LIMITS)                   # no tolerances of its own
    q = np.zeros(4)                                  # the machine does not move
    f.sample(0.0, q, np.zeros(4))
    move = JointTrajectory(('boom',), (TrajectoryPoint(1.0, (0.5,)),))
    f.submit(move, 0.0, tolerances=Tolerances(path_rad=(0.0, 0.05, 0.0, 0.0)))
    first = f.submitted
    _run(f, 0.0, 0.5, q)
    assert f.status.result == 'aborted' and f.status.violated == 'path' and f.status.trajectory == first
    f.submit(move, 0.5)                              # the follower's (none): followed to its end
    _run(f, 0.5, 2.0, q)
    assert f.status.result == 'succeeded' and f.status.trajectory == first + 1
    f.submit(move, 2.0, tolerances=Tolerances(goal_rad=(0.0, 0.01, 0.0, 0.0), goal_time_s=0.2))
    _run(f, 2.0, 3.5, q)
    assert (f.status.result, f.status.violated, f.status.trajectory) == ('aborted', 'goal', first + 2)
    assert f.tolerances == Tolerances()


def test_a_pending_trajectory_replaced_or_stopped_says_so_with_its_number():
    f = TrajectoryFollower(LIMITS)
    q = np.zeros(4)
    f.sample(0.0, q, np.zeros(4))
    later = JointTrajectory(('boom',), (TrajectoryPoint(1.0, (0.5,)),), 5.0)
    f.submit(later, 0.0)
    waiting = f.submitted
    assert f.status.mode == 'waiting'
    f.command_positions([0.0, 0.1, 0.0, 0.0], 0.1)
    assert (f.status.result, f.status.reason, f.status.trajectory) == ('replaced', 'by a position command',
                                                                       waiting)
    f.submit(later, 0.2)
    f.hold(reason='by the joystick')
    assert (f.status.result, f.status.trajectory) == ('stopped', waiting + 1)
