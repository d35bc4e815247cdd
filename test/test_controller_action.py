"""``excavator_controller``'s ``~/follow_joint_trajectory`` (control_msgs/action/FollowJointTrajectory) against the
sim node, lock-step as test_controller.py (the controller and an action client on one executor, spun here):
a goal that succeeds within its tolerance, refused goals with their error codes and reasons, a path-tolerance
abort, cancel, preemption by a second goal and by ~/joint_trajectory. control_msgs has no wheel on the pip
path: tools/build_control_msgs.sh builds it (docs/testing.md); elsewhere this module is skipped. The
outcome rules themselves, ROS-free: test_controller_goal_outcomes.py."""
from __future__ import annotations

from typing import Any

import numpy as np
import pytest

pytest.importorskip('control_msgs', reason='control_msgs has no wheel on the pip path: '
                                           'tools/build_control_msgs.sh builds it')
pytest.importorskip('trajectory_msgs')

from action_msgs.msg import GoalStatus  # noqa: E402
from control_msgs.action import FollowJointTrajectory  # noqa: E402
from control_msgs.msg import JointTolerance  # noqa: E402
from test_controller import START, Loop, loop_factory  # noqa: E402, F401 - the fixture

from excavator_dynamics.sim import trajectory_action as ta  # noqa: E402

R = FollowJointTrajectory.Result


class Client:
    """An action client on a node of its own, on the loop's executor."""

    def __init__(self, loop: Loop) -> None:
        import rclpy
        from rclpy.action import ActionClient
        self.loop = loop
        self.node = rclpy.create_node('action_client', context=loop.h.context, namespace=loop.h.namespace)
        loop.executor.add_node(self.node)
        self.client = ActionClient(self.node, FollowJointTrajectory, '/excavator_controller/follow_joint_trajectory')
        loop.until(self.client.server_is_ready, 'the action server')
        self.feedback: list[Any] = []

    def send(self, goal: Any) -> Any:
        future = self.client.send_goal_async(goal, feedback_callback=lambda fb: self.feedback.append(fb.feedback))
        self.loop.until(future.done, 'the goal response')
        handle = future.result()
        assert handle.accepted
        handle.result_future = handle.get_result_async()
        return handle

    def result(self, handle: Any, periods: int) -> Any:
        """Step the loop until the goal's result is in (at most ``periods``), and return it."""
        for _ in range(periods):
            if handle.result_future.done():
                break
            self.loop.periods(1)
        self.loop.until(handle.result_future.done, 'the result')
        return handle.result_future.result()

    def close(self) -> None:
        self.client.destroy()
        self.loop.executor.remove_node(self.node)
        self.node.destroy_node()


@pytest.fixture
def client_factory(loop_factory):   # noqa: F811 - test_controller's fixture
    made: list[Client] = []

    def make(sim: dict[str, Any] | None = None, **controller: Any) -> Client:
        loop = loop_factory(sim or {}, **controller)
        loop.periods(1)                                # the first joint state: the controller holds it
        client = Client(loop)
        made.append(client)
        return client
    yield make
    for client in made:
        client.close()


def goal(names: list[str], points: list[tuple], *, start_ns: int = 0, path: dict[str, float] | None = None,
         goal_tol: dict[str, float] | None = None, goal_time_s: float = 0.0) -> Any:
    from builtin_interfaces.msg import Duration

    from msg_conversions.trajectory import joint_trajectory_msg
    g = FollowJointTrajectory.Goal()
    g.trajectory = joint_trajectory_msg(names, points, start_ns=start_ns)
    g.path_tolerance = [JointTolerance(name=k, position=v) for k, v in (path or {}).items()]
    g.goal_tolerance = [JointTolerance(name=k, position=v) for k, v in (goal_tol or {}).items()]
    sec = int(goal_time_s)
    g.goal_time_tolerance = Duration(sec=sec, nanosec=round((goal_time_s - sec) * 1e9))
    return g


def test_the_error_codes_are_control_msgs():
    for name, value in ta.ERROR_CODES.items():
        assert getattr(R, name) == value, name


def test_a_goal_succeeds_within_its_tolerance_with_feedback_at_the_control_rate(client_factory):
    c = client_factory({}, actuation='force')
    target = START[1] + 0.1
    handle = c.send(goal(['boom'], [(1.0, (target,), (0.0,), (0.0,))], goal_tol={'boom': 5e-3},
                         goal_time_s=1.0))
    res = c.result(handle, int(2.5 * 250))
    assert res.status == GoalStatus.STATUS_SUCCEEDED, res.result.error_string
    assert res.result.error_code == R.SUCCESSFUL
    assert abs(c.loop.q[1] - target) < 5e-3
    assert c.loop.ctl.goal_outcomes[-1].state == 'succeeded'
    # feedback: one per joint state while the goal ran (the client's last ones may still be in flight)
    assert len(c.feedback) > 200, len(c.feedback)
    fb = c.feedback[-1]
    assert list(fb.joint_names) == ['slew', 'boom', 'arm', 'bucket']
    for point in (fb.desired, fb.actual, fb.error):
        assert len(point.positions) == 4 and len(point.velocities) == 4
    np.testing.assert_allclose(np.array(fb.error.positions), np.array(fb.desired.positions) -
                               np.array(fb.actual.positions), atol=1e-12)
    assert max(abs(fb.desired.positions[1] - START[1]) for fb in c.feedback) > 0.05   # the reference moved
    # the time on the trajectory, as joint_trajectory_controller's feedback: it grows at the control rate
    elapsed = [f.desired.time_from_start.sec + f.desired.time_from_start.nanosec * 1e-9 for f in c.feedback]
    assert all(b > a for a, b in zip(elapsed, elapsed[1:])) and 0.8 < elapsed[-1] < 2.5, elapsed[-1]
    assert fb.actual.time_from_start == fb.error.time_from_start == fb.desired.time_from_start


def test_refused_goals_end_with_their_error_codes_and_reasons_and_preempt_nothing(client_factory):
    c = client_factory()
    refused = c.loop.ctl.rejected_count
    res = c.result(c.send(goal(['stick'], [(1.0, (0.0,), (), ())])), 5)
    assert res.status == GoalStatus.STATUS_ABORTED
    assert res.result.error_code == R.INVALID_JOINTS
    assert "unknown joint 'stick'" in res.result.error_string
    res = c.result(c.send(goal(['boom'], [(1.0, (1.5,), (), ())])), 5)
    assert res.result.error_code == R.INVALID_GOAL and "outside the joint's range" in res.result.error_string
    res = c.result(c.send(goal(['boom'], [(0.001, (0.0,), (), ())], start_ns=1)), 5)   # ended long ago
    assert res.result.error_code == R.OLD_HEADER_TIMESTAMP and 'in the past' in res.result.error_string
    assert c.loop.ctl.rejected_count == refused + 3
    # a good goal, then a bad one: the good one goes on
    handle = c.send(goal(['boom'], [(1.0, (START[1] + 0.05,), (0.0,), (0.0,))]))
    c.loop.periods(25)
    res = c.result(c.send(goal(['boom', 'boom'], [(1.0, (0.0, 0.0), (), ())])), 5)
    assert res.result.error_code == R.INVALID_JOINTS and 'named 2 times' in res.result.error_string
    assert c.result(handle, int(1.5 * 250)).status == GoalStatus.STATUS_SUCCEEDED


def test_a_path_tolerance_violation_aborts_the_goal_and_holds(client_factory):
    c = client_factory()
    handle = c.send(goal(['boom'], [(0.5, (START[1] + 0.3,), (0.0,), (0.0,))], path={'boom': 1e-5}))
    res = c.result(handle, 250)
    assert res.status == GoalStatus.STATUS_ABORTED
    assert res.result.error_code == R.PATH_TOLERANCE_VIOLATED
    assert 'path tolerance: boom error' in res.result.error_string
    assert c.loop.ctl.core.follower.status.mode == 'holding'
    # the node's own default tolerances are unchanged by the goal's
    assert c.loop.ctl.core.follower.tolerances.path_rad == (0.0, 0.0, 0.0, 0.0)


def test_cancel_holds_where_the_machine_is(client_factory):
    c = client_factory()
    handle = c.send(goal(['boom'], [(3.0, (START[1] + 0.3,), (0.0,), (0.0,))]))
    c.loop.periods(int(0.5 * 250))
    cancel = handle.cancel_goal_async()
    c.loop.until(cancel.done, 'the cancel response')
    assert len(cancel.result().goals_canceling) == 1
    res = c.result(handle, 5)
    assert res.status == GoalStatus.STATUS_CANCELED
    assert c.loop.ctl.core.follower.status.mode == 'holding'
    since = len(c.loop.references)
    c.loop.periods(int(0.5 * 250))
    held = np.array(c.loop.references[since:])
    np.testing.assert_array_equal(held, np.tile(held[0], (len(held), 1)))    # held, not followed on
    assert held[0][1] < START[1] + 0.15                                       # well short of the goal


def test_a_second_goal_and_a_joint_trajectory_preempt_the_goal(client_factory):
    from msg_conversions.trajectory import joint_trajectory_msg
    c = client_factory()
    first = c.send(goal(['boom'], [(3.0, (START[1] + 0.3,), (0.0,), (0.0,))]))
    c.loop.periods(50)
    second = c.send(goal(['boom'], [(1.0, (START[1] + 0.05,), (0.0,), (0.0,))]))
    res = c.result(first, 5)
    assert res.status == GoalStatus.STATUS_ABORTED
    assert res.result.error_code == R.INVALID_GOAL
    assert res.result.error_string == 'preempted by a new goal'
    assert c.result(second, int(1.5 * 250)).status == GoalStatus.STATUS_SUCCEEDED
    np.testing.assert_allclose(c.loop.q[1], START[1] + 0.05, atol=5e-3)   # the second's goal
    third = c.send(goal(['bucket'], [(3.0, (-0.5,), (0.0,), (0.0,))]))
    c.loop.periods(25)
    c.loop.send('joint_trajectory', joint_trajectory_msg(['arm'], [(1.0, (0.4,), (0.0,), (0.0,))]))
    res = c.result(third, 5)
    assert res.status == GoalStatus.STATUS_ABORTED and res.result.error_code == R.INVALID_GOAL
    assert res.result.error_string == 'preempted by a trajectory on ~/joint_trajectory'
