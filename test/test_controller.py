"""The ``excavator_controller`` node against the sim node, lock-step (SimHarness; the controller on an executor
of its own, spun here): the paper's digging cycle as one JointTrajectory in both actuations, replacement in
flight, a future start stamp, invalid trajectories refused, partial joint sets, position and velocity
commands, joystick teleoperation (sensor_msgs/Joy). Every wait is a condition with a deadline; nothing is timed."""
from __future__ import annotations

import math
import time
from typing import Any

import numpy as np
import pytest

pytest.importorskip('trajectory_msgs')

from excavator_dynamics.sim.paper import REFERENCE  # noqa: E402
from excavator_dynamics.sim.trajectory import trajectory_from_reference  # noqa: E402
from excavator_dynamics.testing import HarnessTimeout, SimHarness  # noqa: E402

START = [float(v) for v in REFERENCE(0.0)[0]]


def _points(traj: Any) -> list[tuple]:
    return [(p.time_from_start_s, p.positions, p.velocities, p.accelerations) for p in traj.points]


class Loop:
    """The sim (paused, in the harness) and the controller stepped together: each publication period the
    sim steps, the controller answers the joint state, and the sim takes its command before the next."""

    def __init__(self, h: SimHarness, **parameters: Any) -> None:
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.parameter import Parameter

        from excavator_dynamics.ros.controller import ExcavatorController
        self.h = h
        self.ctl = ExcavatorController(context=h.context, namespace=h.namespace,
                                       parameter_overrides=[Parameter(k, value=v) for k, v in parameters.items()])
        self.executor = SingleThreadedExecutor(context=h.context)
        self.executor.add_node(self.ctl)
        self.until(lambda: self.ctl.connected, 'the controller to read the sim\'s parameters and connect')
        self.errors: list[np.ndarray] = []
        self.references: list[np.ndarray] = []
        self._pubs: dict[str, Any] = {}

    def until(self, condition: Any, what: str, timeout_s: float = 20.0, *, spin: bool = True) -> None:
        """Wait for ``condition``, spinning the controller (``spin``) or only polling it every 0.2 ms (a
        condition of the sim node, whose executor is the harness's thread)."""
        deadline = time.monotonic() + timeout_s
        while not condition():
            if time.monotonic() > deadline:
                raise HarnessTimeout(f'timed out after {timeout_s:g} s waiting for {what}')
            if spin:
                self.executor.spin_once(timeout_sec=0.002)
            else:
                time.sleep(0.0002)

    def periods(self, n: int) -> None:
        node, ctl = self.h.node, self.ctl
        per_answer = 1 if ctl.core.actuation == 'hydraulic' else 2
        for _ in range(n):
            answered = ctl.command_count
            taken = node.accepted_command_count + node.rejected_command_count
            node.step(node.steps_per_publish)
            self.until(lambda: ctl.command_count > answered, 'the controller to answer the joint state')
            self.until(lambda: node.accepted_command_count + node.rejected_command_count >= taken + per_answer,
                       'the sim to take the command', spin=False)
            self.errors.append(ctl.last_error_rad.copy())
            self.references.append(ctl.last_reference.positions_rad.copy())

    def send(self, topic: str, msg: Any) -> None:
        """Publish to the controller's ``~/topic`` from the probe, and wait until the controller took or
        refused it."""
        if topic not in self._pubs:
            pub = self.h.probe.create_publisher(type(msg), f'/excavator_controller/{topic}', 10)
            self.until(lambda: pub.get_subscription_count() > 0, f'the controller to subscribe to {topic}')
            self._pubs[topic] = pub
        before = self.ctl.accepted_count + self.ctl.rejected_count
        self._pubs[topic].publish(msg)
        self.until(lambda: self.ctl.accepted_count + self.ctl.rejected_count > before, f'{topic} to be taken')

    def trajectory(self, traj: Any, *, start_ns: int = 0) -> None:
        from msg_conversions.trajectory import joint_trajectory_msg
        self.send('joint_trajectory', joint_trajectory_msg(traj.joint_names, _points(traj), start_ns=start_ns))

    def max_error(self, since: int = 0) -> np.ndarray:
        return np.abs(np.array(self.errors[since:])).max(axis=0)

    @property
    def q(self) -> np.ndarray:
        return np.array(self.h.latest('joint_states').position)


@pytest.fixture
def loop_factory():
    made: list[tuple[SimHarness, Loop]] = []

    def make(sim: dict[str, Any], **controller: Any) -> Loop:
        h = SimHarness({'initial_joint_positions': START, 'soil_resistance': 'none', **sim}).start()
        try:
            loop = Loop(h, **controller)
        except BaseException:
            h.close()
            raise
        made.append((h, loop))
        return loop
    yield make
    for h, loop in reversed(made):
        loop.executor.shutdown()
        loop.ctl.destroy_node()
        h.close()


def test_the_digging_cycle_as_one_trajectory_is_tracked_in_force_actuation(loop_factory):
    loop = loop_factory({'soil_resistance': 'paper'})
    loop.periods(1)                                   # the first joint state: the controller holds it
    loop.trajectory(trajectory_from_reference(REFERENCE))
    loop.periods(int(3.5 * 250))
    err = loop.max_error()
    print('force actuation, max |q_ref - q| per joint (rad):', err)
    assert np.all(err < 5e-3), err
    assert loop.ctl.core.follower.status.result == 'succeeded'
    np.testing.assert_allclose(loop.q, REFERENCE(3.0)[0], atol=5e-3)


def test_the_digging_cycle_through_the_valves_in_hydraulic_actuation(loop_factory):
    """The paper's 3 s cycle asks the bucket cylinder for more flow than its valve passes at full opening,
    so the bucket lags (measured 0.63 rad at the default gain; the boom and the arm within 5e-3 rad) and
    catches up after the end; the same cycle slowed to 6 s, within the valves' flow, tracks within 0.1 rad
    (measured offline, sim/joint_controller.py)."""
    from diagnostic_msgs.msg import DiagnosticArray
    from sensor_msgs.msg import JointState

    from msg_conversions.trajectory import limits_from_msg
    loop = loop_factory({'soil_resistance': 'paper', 'actuation': 'hydraulic'})
    assert loop.ctl.core.actuation == 'hydraulic'     # read from the sim node's parameter
    limits: list[Any] = []                            # ~/state/limits as a planner receives it
    sub = loop.h.probe.create_subscription(DiagnosticArray, '/excavator_controller/state/limits', limits.append, 10)
    errors: list[Any] = []                            # ~/state/error, published while someone listens
    err_sub = loop.h.probe.create_subscription(JointState, '/excavator_controller/state/error', errors.append, 10)
    loop.until(lambda: sub.get_publisher_count() > 0 and loop.ctl.limits_pub.get_subscription_count() > 0
               and err_sub.get_publisher_count() > 0 and loop.ctl.error_pub.get_subscription_count() > 0,
               'the controller and the probe to match on ~/state/limits and ~/state/error')
    loop.periods(1)
    loop.trajectory(trajectory_from_reference(REFERENCE))
    loop.periods(int(3.0 * 250))
    err = loop.max_error()
    print('hydraulic actuation, max |q_ref - q| per joint (rad):', err)
    assert err[1] < 5e-3 and err[2] < 5e-3, err
    assert err[3] < 0.7, err
    assert loop.ctl.core.saturated_count > 0          # the valve's flow is the limit, not the law
    loop.h.wait_for(lambda: len(limits) >= 700, what='~/state/limits at the control rate')
    flags = [limits_from_msg(m) for m in limits]
    assert sum(f['bucket'] == 'saturated' for f in flags) > 100, 'the bucket valve saturated: said per joint'
    assert all(f['slew'] == 'ok' for f in flags)
    warn = next(m for m in limits if limits_from_msg(m)['bucket'] == 'saturated').status[0]
    assert warn.level == warn.WARN and 'bucket saturated' in warn.message
    assert loop.ctl.chamber_pressures_pa is not None  # the sim's pressures arrive: the stall flags' input
    loop.h.wait_for(lambda: len(errors) >= 700, what='~/state/error at the control rate')
    assert list(errors[-1].name) == ['slew', 'boom', 'arm', 'bucket']
    lag = max(abs(m.position[3]) for m in errors)   # the bucket's lag, as a planner sees it on the topic
    assert 0.5 * err[3] <= lag <= err[3] * (1 + 1e-12), (lag, err[3])
    loop.periods(int(1.0 * 250))
    print('hydraulic, error 1 s after the end (rad):', np.abs(loop.errors[-1]))
    assert np.all(np.abs(loop.errors[-1]) < 0.03), loop.errors[-1]


def test_a_future_start_waits_holding_then_a_replacement_in_flight_and_a_partial_set(loop_factory):
    loop = loop_factory({})
    loop.periods(1)
    now_ns = round(loop.ctl.now_s * 1e9)
    from excavator_dynamics.sim.trajectory import JointTrajectory, TrajectoryPoint
    up = JointTrajectory(('boom',), (TrajectoryPoint(2.0, (0.2,), (0.0,), (0.0,)),))
    loop.trajectory(up, start_ns=now_ns + 500_000_000)       # 0.5 s from now
    loop.periods(int(0.4 * 250))
    assert loop.ctl.core.follower.status.mode == 'waiting'
    held = np.array(loop.references)
    np.testing.assert_array_equal(held, np.tile(held[0], (len(held), 1)))   # held where it stood
    np.testing.assert_allclose(held[0], START, atol=1e-9)
    loop.periods(int(0.2 * 250))
    assert loop.ctl.core.follower.status.mode == 'following'
    assert loop.references[-1][1] > START[1]                  # the boom started to rise
    loop.periods(int(0.5 * 250))
    before = loop.references[-1]
    down = JointTrajectory(('boom',), (TrajectoryPoint(1.0, (-0.3,), (0.0,), (0.0,)),))
    loop.trajectory(down)                                      # replaces the rest, from now
    loop.periods(1)
    assert loop.ctl.core.follower.status.result == 'replaced'
    assert abs(loop.references[-1][1] - before[1]) < 0.01      # continuous: no jump of the reference
    loop.periods(int(1.5 * 250))
    assert loop.ctl.core.follower.status.result == 'succeeded'
    np.testing.assert_allclose(loop.q[1], -0.3, atol=5e-3)     # the new goal, never the first one's 0.2
    # the joining segment leaves with the old speed (up), turns and goes down: it never nears the old goal
    assert max(r[1] for r in loop.references[-376:]) < 0.0
    # a partial set: the bucket alone moves, the others hold
    curl = JointTrajectory(('bucket',), (TrajectoryPoint(1.0, (-0.5,), (0.0,), (0.0,)),))
    others = loop.q[[0, 1, 2]]
    loop.trajectory(curl)
    loop.periods(int(1.5 * 250))
    np.testing.assert_allclose(loop.q[3], -0.5, atol=5e-3)
    np.testing.assert_allclose(loop.q[[0, 1, 2]], others, atol=5e-3)
    assert loop.max_error().max() < 0.05


def test_invalid_trajectories_are_refused_and_position_and_velocity_commands_work(loop_factory):
    from std_msgs.msg import Float64MultiArray

    from msg_conversions.trajectory import joint_trajectory_msg
    loop = loop_factory({})
    loop.periods(1)
    bad = {
        'unknown joint': joint_trajectory_msg(['stick'], [(1.0, (0.0,), (), ())]),
        'times not increasing': joint_trajectory_msg(['boom'], [(1.0, (0.0,), (), ()), (0.5, (0.1,), (), ())]),
        'NaN': joint_trajectory_msg(['boom'], [(1.0, (math.nan,), (), ())]),
        'beyond the limits': joint_trajectory_msg(['boom'], [(1.0, (1.5,), (), ())]),
        'mismatched lengths': joint_trajectory_msg(['boom', 'arm'], [(1.0, (0.0,), (), ())]),
    }
    reasons = {}
    for name, msg in bad.items():
        refused = loop.ctl.rejected_count
        loop.send('joint_trajectory', msg)
        assert loop.ctl.rejected_count == refused + 1, name
        reasons[name] = loop.ctl.last_rejection
        loop.periods(5)
        assert loop.ctl.core.follower.status.mode == 'holding'
    assert "unknown joint 'stick'" in reasons['unknown joint']
    assert 'times must increase' in reasons['times not increasing']
    assert 'is nan' in reasons['NaN']
    assert "outside the joint's range" in reasons['beyond the limits']
    assert '1 positions for 2 joints' in reasons['mismatched lengths']
    assert loop.max_error().max() < 1e-3                      # held all along
    # position commands: all four joints; a bad one refused, the pose kept
    target = [0.0, -0.1, 0.5, -0.2]
    loop.send('joint_position_commands', Float64MultiArray(data=target))
    loop.periods(int(1.5 * 250))
    np.testing.assert_allclose(loop.q, target, atol=5e-3)
    refused = loop.ctl.rejected_count
    loop.send('joint_position_commands', Float64MultiArray(data=[0.0, 0.1, 0.5]))
    loop.send('joint_position_commands', Float64MultiArray(data=[0.0, math.inf, 0.5, 0.0]))
    assert loop.ctl.rejected_count == refused + 2
    loop.periods(10)
    np.testing.assert_allclose(loop.q, target, atol=5e-3)
    # velocity commands: the reference moves at the speed; without a new one it holds (timeout 0.5 s)
    loop.send('joint_velocity_commands', Float64MultiArray(data=[0.0, 0.1, 0.0, 0.0]))
    start = loop.references[-1][1]
    loop.periods(int(0.4 * 250))
    assert loop.ctl.core.follower.status.mode == 'velocity'
    assert loop.references[-1][1] == pytest.approx(start + 0.1 * 0.4, abs=1e-3)
    loop.periods(int(0.5 * 250))
    assert loop.ctl.core.follower.status.mode == 'holding'     # timed out
    stop = loop.references[-1][1]
    assert stop == pytest.approx(start + 0.05, abs=1e-3)
    loop.periods(int(0.5 * 250))
    assert loop.q[1] == pytest.approx(stop, abs=5e-3)


def test_the_trajectory_demo_tracks_the_cycle_lock_step():
    """``excavator demo --real-time-factor 0``: the sim and the controller through DDS, each on its
    own executor, the cycle sent as one JointTrajectory; the default demo (the commander) is unchanged."""
    from excavator_dynamics.ros.demo import run_trajectory_demo
    from excavator_dynamics.testing import next_domain_id
    summary = run_trajectory_demo(real_time_factor=0.0, print_summary=False, domain_id=next_domain_id())
    assert summary.within_bound, summary.verdict()
    assert summary.samples == 750 and summary.duration_s == pytest.approx(2.996)


def _joy(right_y: float = 0.0, *, enable: bool = True) -> Any:
    """A gamepad's Joy (joy_node's Xbox layout: 8 axes, 11 buttons), the right stick's y and LB (enable)."""
    from sensor_msgs.msg import Joy
    axes = [0.0] * 8
    axes[4] = right_y
    buttons = [0] * 11
    buttons[4] = int(enable)
    return Joy(axes=axes, buttons=buttons)


@pytest.mark.parametrize('actuation', ['hydraulic', 'force'])
def test_the_joystick_raises_the_boom_and_releasing_enable_stops_it(loop_factory, actuation):
    """ISO pattern: the right stick pulled back with the enable button held raises the boom (+q2); in
    hydraulic actuation the Joy's spools go to the valves, bypassing the law; released: neutral, then hold."""
    from sensor_msgs.msg import Joy
    loop = loop_factory({'actuation': actuation})
    assert loop.ctl.core.actuation == actuation
    loop.periods(5)
    q0 = loop.q.copy()
    refused = loop.ctl.rejected_count
    loop.send('joy', Joy(axes=[0.0] * 4, buttons=[0] * 11))         # too few axes: refused, nothing moves
    loop.send('joy', _joy(float('nan')))
    assert loop.ctl.rejected_count == refused + 2
    loop.send('joy', _joy(-1.0, enable=False))                       # no enable: nothing moves
    loop.periods(int(0.3 * 250))
    assert not loop.ctl.joystick_engaged
    assert abs(loop.q[1] - q0[1]) < 2e-3, loop.q - q0
    for _ in range(4):                                              # 0.8 s, a Joy every 0.2 s (autorepeat)
        loop.send('joy', _joy(-1.0))
        loop.periods(int(0.2 * 250))
        assert loop.ctl.joystick_engaged
    assert loop.ctl.status_line.startswith('joystick (iso pattern) drives'), loop.ctl.status_line   # ~/status
    if actuation == 'hydraulic':
        np.testing.assert_array_equal(loop.ctl.last_spools, [0.0, 1.0, 0.0, 0.0])   # the lever's, not the law's
    raised = loop.q[1] - q0[1]
    print(f'{actuation}: the boom rose {raised:.4f} rad in 0.8 s; the other joints {loop.q - q0}')
    assert raised > 0.05, raised                                     # up
    # the others' valves are closed (hydraulic) or their reference held (force); through the valves the arm
    # gives a little as the boom accelerates (measured 0.032 rad as the boom rose 0.24 rad: its oil spring)
    assert np.all(np.abs((loop.q - q0)[[0, 2, 3]]) < 0.05), loop.q - q0
    released = loop.q[1]
    loop.send('joy', _joy(-1.0, enable=False))                       # released: neutral, then holding
    loop.periods(1)
    assert not loop.ctl.joystick_engaged and not loop.ctl.status_line.startswith('joystick')
    if actuation == 'hydraulic':                                     # neutral until the machine stops
        assert loop.ctl.joystick_neutral
        for _ in range(250):
            np.testing.assert_array_equal(loop.ctl.last_spools, np.zeros(4))
            loop.periods(1)
            if not loop.ctl.joystick_neutral:
                break
        assert not loop.ctl.joystick_neutral
    assert loop.ctl.core.follower.status.mode == 'holding'
    stopped = loop.q[1]
    print(f'{actuation}: after the release the boom went on {stopped - released:.2e} rad, then held')
    assert abs(stopped - released) < 0.1
    since = len(loop.references)
    loop.periods(int(0.5 * 250))
    held = np.array([r[1] for r in loop.references[since:]])
    assert np.all(held == held[0])                                   # the reference held: where it stopped
    assert held[0] == pytest.approx(stopped, abs=0.0 if actuation == 'hydraulic' else 5e-3)
    drift = loop.q[1] - stopped
    print(f'{actuation}: holding, the boom moved {drift:.2e} rad in 0.5 s')
    # through the valves the law's hold rings on the boom's oil spring (measured +-0.012 rad); force: 0
    assert abs(drift) < (0.02 if actuation == 'hydraulic' else 5e-3)
    # a fresh Joy then silence: neutral after joy_timeout_s (0.5 s) without one
    loop.send('joy', _joy(-1.0))
    loop.periods(int(0.3 * 250))
    assert loop.ctl.joystick_engaged
    loop.periods(int(0.3 * 250))
    assert not loop.ctl.joystick_engaged
