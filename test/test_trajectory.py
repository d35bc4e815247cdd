"""The ROS-free trajectory core (sim/trajectory.py): interpolation against hand calculations, validation
reasons, and the follower's semantics (start from the machine, future starts, replacement, partial joint
sets, tolerances, position and velocity commands)."""
from __future__ import annotations

import math
import re

import numpy as np
import pytest

from excavator_dynamics.sim.paper import REFERENCE
from excavator_dynamics.sim.trajectory import (
    JointTrajectory,
    Tolerances,
    TrajectoryError,
    TrajectoryFollower,
    TrajectoryPoint,
    evaluate_polynomial,
    segment_coefficients,
    trajectory_from_reference,
    validate_trajectory,
)

LIMITS = np.array([[-math.inf, math.inf], [-0.97, 0.95], [0.2, 2.5], [-2.45, 0.38]])   # as the model's
Z = np.zeros(4)
Q0 = np.array([0.0, -0.1744, 0.436, 0.0])


def _seg(p0, v0, a0, p1, v1, a1, T, kind, tau):
    c = segment_coefficients(*(np.array([x], dtype=float) for x in (p0, v0, a0, p1, v1, a1)), T, kind)
    return tuple(float(x[0]) for x in evaluate_polynomial(c, tau))


def test_linear_segment_has_the_slope_as_velocity():
    assert _seg(1.0, 9, 9, 3.0, 9, 9, 4.0, 'linear', 1.0) == pytest.approx((1.5, 0.5, 0.0))


def test_cubic_hermite_endpoints_and_midpoints():
    # 0 -> 1 in 2 s at rest: smoothstep 3 s^2 - 2 s^3; mid-point p = 1/2, v = 6 s (1 - s) / T = 0.75
    assert _seg(0, 0, 0, 1, 0, 0, 2.0, 'cubic', 1.0) == pytest.approx((0.5, 0.75, 0.0))
    # ends: the given positions and velocities
    assert _seg(0.2, 1.0, 0, 1.0, -0.5, 0, 1.0, 'cubic', 0.0)[:2] == pytest.approx((0.2, 1.0))
    assert _seg(0.2, 1.0, 0, 1.0, -0.5, 0, 1.0, 'cubic', 1.0)[:2] == pytest.approx((1.0, -0.5))
    # 0 -> 1 in 1 s, v0 = 1, v1 = 0: Hermite basis at s = 1/2: h10 = 1/8, h01 = 1/2 -> 0.625
    assert _seg(0, 1, 0, 1, 0, 0, 1.0, 'cubic', 0.5)[0] == pytest.approx(0.625)


def test_quintic_with_zero_boundary_is_the_minimum_jerk_polynomial():
    T = 2.0
    for s in (0.0, 0.25, 0.5, 0.8, 1.0):
        p, v, a = _seg(0, 0, 0, 1, 0, 0, T, 'quintic', s * T)
        assert p == pytest.approx(10 * s ** 3 - 15 * s ** 4 + 6 * s ** 5, abs=1e-12)
        assert v == pytest.approx((30 * s ** 2 - 60 * s ** 3 + 30 * s ** 4) / T, abs=1e-12)
        assert a == pytest.approx((60 * s - 180 * s ** 2 + 120 * s ** 3) / T ** 2, abs=1e-12)
    assert _seg(0, 0, 0, 1, 0, 0, T, 'quintic', 0.25 * T)[0] == pytest.approx(0.103515625)


def test_quintic_meets_all_six_boundary_values():
    T = 0.7
    assert _seg(0.1, -0.3, 2.0, 0.5, 0.4, -1.0, T, 'quintic', 0.0) == pytest.approx((0.1, -0.3, 2.0))
    assert _seg(0.1, -0.3, 2.0, 0.5, 0.4, -1.0, T, 'quintic', T) == pytest.approx((0.5, 0.4, -1.0))


def _traj(points, names=('slew', 'boom', 'arm', 'bucket'), start=0.0):
    return JointTrajectory(tuple(names), tuple(TrajectoryPoint(*p) for p in points), start)


@pytest.mark.parametrize('traj, reason', [
    (_traj([(1.0, (0.0,) * 4)], names=()), 'names no joints'),
    (_traj([(1.0, (0.0,))], names=('stick',)), "unknown joint 'stick'"),
    (_traj([(1.0, (0.0, 0.0))], names=('boom', 'boom')), "joint 'boom' is named 2 times"),
    (_traj([(1.0, Q0), (1.0, Q0)]), "point 1: time_from_start 1 s is not after point 0's 1 s"),
    (_traj([(1.0, Q0), (0.5, Q0)]), 'times must increase'),
    (_traj([(-1.0, Q0)]), 'not a finite time >= 0'),
    (_traj([(1.0, (0.0, 0.0, 0.5))]), 'point 0: 3 positions for 4 joints'),
    (_traj([(1.0, Q0, (0.0,) * 3)]), 'point 0: 3 velocities for 4 joints'),
    (_traj([(1.0, Q0, (), (0.0,) * 4)]), 'accelerations without velocities'),
    (_traj([(1.0, (0.0, math.nan, 0.5, 0.0))]), 'point 0: positions[1] (boom) is nan'),
    (_traj([(1.0, Q0, (0.0, 0.0, math.inf, 0.0))]), 'point 0: velocities[2] (arm) is inf'),
    (_traj([(1.0, (0.0, 1.2, 0.5, 0.0))]), "point 0: boom position 1.2 rad is outside the joint's range"),
    (_traj([(1.0, Q0)], start=math.nan), 'start time nan'),
])
def test_each_invalid_trajectory_is_refused_with_a_one_line_reason(traj, reason):
    with pytest.raises(TrajectoryError, match=re.escape(reason)) as info:
        validate_trajectory(traj, limits_rad=LIMITS)
    assert '\n' not in str(info.value)


def test_a_trajectory_that_ends_in_the_past_is_refused():
    with pytest.raises(TrajectoryError, match='in the past'):
        validate_trajectory(_traj([(1.0, Q0)], start=2.0), limits_rad=LIMITS, now_s=5.0)
    validate_trajectory(_traj([(1.0, Q0)], start=2.0), limits_rad=LIMITS, now_s=2.5)


def test_the_paper_reference_as_one_trajectory_is_reproduced_exactly():
    traj = trajectory_from_reference(REFERENCE, dt_s=0.1)
    assert len(traj.points) == 31 and traj.points[-1].time_from_start_s == pytest.approx(3.0)
    f = TrajectoryFollower(LIMITS)
    f.submit(traj, 10.0)
    for t in np.linspace(0.0, 3.2, 161):
        ref = f.sample(10.0 + t, Q0, Z)
        q, qd, qdd = REFERENCE(t)
        np.testing.assert_allclose(ref.positions_rad, q, atol=1e-12)
        if t < 3.0:
            np.testing.assert_allclose(ref.velocities_rad_s, qd, atol=1e-10)
            np.testing.assert_allclose(ref.accelerations_rad_s2, qdd, atol=1e-8)
    assert f.status.mode == 'holding' and f.status.result == 'succeeded'


def test_the_joining_segment_starts_where_the_machine_is():
    f = TrajectoryFollower(LIMITS)
    q = np.array([0.1, 0.0, 0.5, -0.2])
    qd = np.array([0.0, 0.2, 0.0, 0.0])
    assert np.array_equal(f.sample(0.0, q, qd).positions_rad, q)          # holds the first measured pose
    target = (0.1, 0.3, 0.5, -0.2)
    f.submit(_traj([(2.0, target, (0.0,) * 4)]), 0.0)                   # cubic: positions and velocities
    ref = f.sample(0.0, q, qd)
    np.testing.assert_allclose(ref.positions_rad, q)
    np.testing.assert_allclose(ref.velocities_rad_s, qd)                 # the measured speed too
    expected = _seg(0.0, 0.2, 0, 0.3, 0.0, 0, 2.0, 'cubic', 1.0)
    assert f.sample(1.0, q, qd).positions_rad[1] == pytest.approx(expected[0])
    np.testing.assert_allclose(f.sample(2.0, q, qd).positions_rad, target)


def test_a_future_start_waits_holding():
    f = TrajectoryFollower(LIMITS)
    f.sample(0.0, Q0, Z)
    f.submit(_traj([(1.0, (0.0, 0.0, 0.436, 0.0))], start=5.0), 0.5)
    assert f.status.mode == 'waiting'
    for t in (0.5, 2.0, 4.99):
        ref = f.sample(t, Q0 + 1e-3, Z)
        np.testing.assert_array_equal(ref.positions_rad, Q0)
        np.testing.assert_array_equal(ref.velocities_rad_s, Z)
    assert f.sample(5.0, Q0, Z).positions_rad[1] == pytest.approx(Q0[1])
    assert f.status.mode == 'following'
    assert f.sample(5.5, Q0, Z).positions_rad[1] == pytest.approx(Q0[1] / 2)   # linear: half way
    assert f.sample(6.0, Q0, Z).positions_rad[1] == pytest.approx(0.0)


def test_replacing_in_flight_keeps_the_reference_continuous_and_the_rest_is_new():
    f = TrajectoryFollower(LIMITS)
    f.sample(0.0, Q0, Z)
    f.submit(_traj([(2.0, (0.0, 0.5, 0.436, 0.0), Z, Z)]), 0.0)           # quintic, boom to 0.5
    mid = f.sample(1.0, Q0, Z)
    f.submit(_traj([(1.0, (0.0, -0.3, 0.436, 0.0), Z, Z)]), 1.0)          # from now: boom back to -0.3
    after = f.sample(1.0, Q0, Z)
    np.testing.assert_allclose(after.positions_rad, mid.positions_rad)    # no jump
    np.testing.assert_allclose(after.velocities_rad_s, mid.velocities_rad_s)
    assert f.status.result == 'replaced'
    assert f.sample(2.0, Q0, Z).positions_rad[1] == pytest.approx(-0.3)
    assert f.sample(3.0, Q0, Z).positions_rad[1] == pytest.approx(-0.3)   # not the first one's 0.5


def test_a_partial_joint_set_moves_its_joints_and_the_others_hold():
    f = TrajectoryFollower(LIMITS)
    q = np.array([0.2, 0.1, 0.6, -0.3])
    f.sample(0.0, q, Z)
    f.submit(_traj([(1.0, (-0.5, 0.4))], names=('bucket', 'slew')), 0.0)
    f.sample(0.0, q, Z)                                                   # starts here
    np.testing.assert_allclose(f.sample(0.5, q, Z).positions_rad, [0.3, 0.1, 0.6, -0.4])
    np.testing.assert_allclose(f.sample(1.0, q, Z).positions_rad, [0.4, 0.1, 0.6, -0.5])


def test_a_path_tolerance_aborts_and_holds_where_the_machine_is():
    f = TrajectoryFollower(LIMITS, tolerances=Tolerances(path_rad=(0.0, 0.05, 0.0, 0.0)))
    f.sample(0.0, Q0, Z)
    f.submit(_traj([(1.0, (0.0, 0.5, 0.436, 0.0))]), 0.0)
    f.sample(0.1, Q0, Z)
    assert f.status.mode == 'following'
    stuck = Q0.copy()
    ref = f.sample(0.2, stuck, Z)                                         # ref 0.1096 ahead of the boom
    assert f.status.mode == 'holding' and f.status.result == 'aborted'
    assert 'path tolerance: boom error' in f.status.reason and '> 0.05 rad' in f.status.reason
    np.testing.assert_array_equal(ref.positions_rad, stuck)
    np.testing.assert_array_equal(f.sample(0.5, stuck, Z).positions_rad, stuck)


def test_a_goal_tolerance_succeeds_within_it_and_aborts_after_the_goal_time():
    tol = Tolerances(goal_rad=(0.01, 0.01, 0.01, 0.01), goal_time_s=0.5)
    end = np.array([0.0, 0.2, 0.436, 0.0])
    f = TrajectoryFollower(LIMITS, tolerances=tol)
    f.sample(0.0, Q0, Z)
    f.submit(_traj([(1.0, end)]), 0.0)
    f.sample(1.2, end + 0.02, Z)
    assert f.status.mode == 'following'                                   # not there yet: waiting for it
    f.sample(1.3, end + 0.005, Z)
    assert f.status.result == 'succeeded'
    g = TrajectoryFollower(LIMITS, tolerances=tol)
    g.sample(0.0, Q0, Z)
    g.submit(_traj([(1.0, end)]), 0.0)
    g.sample(1.4, end + 0.02, Z)
    g.sample(1.6, end + 0.02, Z)
    assert g.status.result == 'aborted' and g.status.reason.startswith('goal tolerance: slew error 0.02')


def test_an_empty_trajectory_stops_and_holds_where_the_machine_is():
    f = TrajectoryFollower(LIMITS)
    f.sample(0.0, Q0, Z)
    f.submit(_traj([(2.0, (0.0, 0.5, 0.436, 0.0))]), 0.0)
    f.sample(1.0, Q0, Z)
    here = Q0 + 0.01
    f.submit(JointTrajectory(('boom',), ()), 1.0)
    np.testing.assert_array_equal(f.sample(1.004, here, Z).positions_rad, here)
    assert f.status.mode == 'holding' and f.status.result == 'stopped'


def test_position_commands_step_the_reference_and_are_checked():
    f = TrajectoryFollower(LIMITS)
    f.sample(0.0, Q0, Z)
    f.command_positions([0.1, 0.2, 0.5, -0.1], 0.0)
    np.testing.assert_array_equal(f.sample(0.004, Q0, Z).positions_rad, [0.1, 0.2, 0.5, -0.1])
    assert f.status.mode == 'position'
    for bad, reason in (([0.0] * 3, '3 values for the 4 joints'), ([0, math.nan, 0.5, 0], 'boom is nan'),
                        ([0, 0, 5.0, 0], "arm 5 rad is outside the joint's range")):
        with pytest.raises(TrajectoryError, match=reason):
            f.command_positions(bad, 0.1)
    np.testing.assert_array_equal(f.sample(0.2, Q0, Z).positions_rad, [0.1, 0.2, 0.5, -0.1])   # unchanged


def test_velocity_commands_integrate_stop_at_the_range_and_time_out():
    f = TrajectoryFollower(LIMITS, velocity_timeout_s=0.5)
    f.sample(0.0, Q0, Z)
    f.command_velocities([0.0, 0.2, 0.0, -1.0], 0.0)
    ref = f.sample(0.25, Q0, Z)
    np.testing.assert_allclose(ref.positions_rad, Q0 + [0, 0.05, 0, -0.25])
    np.testing.assert_allclose(ref.velocities_rad_s, [0, 0.2, 0, -1.0])
    f.command_velocities([0.0, 0.2, 0.0, -10.0], 0.25)                    # re-anchored: continuous
    ref = f.sample(0.5, Q0, Z)
    np.testing.assert_allclose(ref.positions_rad, Q0 + [0, 0.1, 0, -2.45])  # the bucket stops at -2.45
    assert ref.velocities_rad_s[3] == 0.0 and ref.velocities_rad_s[1] == pytest.approx(0.2)
    ref = f.sample(1.0, Q0, Z)                                            # 0.75 s after the last command
    assert f.status.mode == 'holding'
    np.testing.assert_allclose(ref.positions_rad, Q0 + [0, 0.15, 0, -2.45])  # held where the timeout struck (0.75 s)
    np.testing.assert_array_equal(ref.velocities_rad_s, Z)
    with pytest.raises(TrajectoryError, match='velocity command: slew is inf'):
        f.command_velocities([math.inf, 0, 0, 0], 1.0)


def test_hold_stops_a_trajectory_or_a_velocity_command_where_the_reference_is_or_at_a_pose():
    """The joystick's release: hold() ends what runs ('stopped', the reason) and holds the reference's
    position (continuous), or the pose given."""
    f = TrajectoryFollower(LIMITS)
    f.sample(0.0, Q0, Z)
    f.submit(JointTrajectory(('boom',), (TrajectoryPoint(2.0, (0.3,), (0.0,), (0.0,)),)), 0.0)
    ref = f.sample(1.0, Q0, Z)
    f.hold(reason='by the joystick')
    assert (f.status.mode, f.status.result, f.status.reason) == ('holding', 'stopped', 'by the joystick')
    np.testing.assert_array_equal(f.sample(1.5, Q0, Z).positions_rad, ref.positions_rad)
    f.command_velocities([0.0, 0.1, 0.0, 0.0], 2.0)
    moving = f.sample(2.2, Q0, Z)
    f.hold()
    held = f.sample(2.3, Q0, Z)
    np.testing.assert_array_equal(held.positions_rad, moving.positions_rad)
    assert f.status.mode == 'holding' and not held.velocities_rad_s.any()
    pose = Q0 + [0.0, 0.05, 0.0, 0.0]
    f.hold(pose)
    np.testing.assert_array_equal(f.sample(2.4, Q0, Z).positions_rad, pose)
    with pytest.raises(TrajectoryError, match='hold: 3 values'):
        f.hold([0.0, 0.1, 0.2])


def test_the_control_bench_times_both_laws_over_the_cycle():
    """``excavator bench``'s control line (issue 22): the commander's and the controller's cost a sample, each
    law alone and with its messages, beside pin.aba. Figures, not a timed test: each must exist and be a time
    (that the messages cost something on top of the law is what the figures show, not an assertion: CI, stop
    27, timed the hydraulic law alone at 69 us and with its messages at 61 us on a loaded machine)."""
    from excavator_dynamics.bench.control import SAMPLE_RATE_HZ, bench_control, format_control_bench
    r = bench_control()
    assert r['samples'] == pytest.approx(REFERENCE.duration_s * SAMPLE_RATE_HZ, abs=1)
    for who in ('commander', 'controller', 'controller_hydraulic'):
        assert 0.0 < r[f'{who}_law_us'] < math.inf and 0.0 < r[f'{who}_us'] < math.inf, who
    text = format_control_bench(r)
    assert len(text.splitlines()) == 4 and 'no ROS message classes' not in text


def test_the_limit_flags_name_each_saturated_and_stalled_joint():
    """Issue 22's flags: a force command clipped per joint; a joint stalls when its drive is at its limit (the
    clipped force, or through the valves a chamber at the lower of the main and its port relief) and it does
    not move."""
    from excavator_dynamics.dynamics.model import load_model
    from excavator_dynamics.hydraulics import parse_hydraulics
    from excavator_dynamics.sim.joint_controller import (
        RELIEF_FRACTION,
        STALL_SPEED_RAD_S,
        JointControlLaw,
        TrajectoryController,
        at_relief,
    )
    from excavator_dynamics.sim.trajectory import Reference
    model = load_model()
    q0 = model.state_from_joints()
    _, holding = model.static_actuator_forces(q0)
    # the boom's limit below what holds it: only the boom is clipped
    law = JointControlLaw(model, cylinder_force_limits_n=[0.5 * abs(holding[0]), 1e9, 1e9], slew_torque_limit_nm=1e9)
    cmd = law.command(q0, np.zeros(4), Reference(q0, np.zeros(4), np.zeros(4)))
    assert cmd.saturated_joints.tolist() == [False, True, False, False] and cmd.saturated
    core = TrajectoryController(model, cylinder_force_limits_n=[0.5 * abs(holding[0]), 1e9, 1e9],
                                slew_torque_limit_nm=1e9)
    slow, moving = np.zeros(4), np.array([0.0, -2 * STALL_SPEED_RAD_S, 0.0, 0.0])
    assert core.stalled(slow, cmd).tolist() == [False, True, False, False]
    assert not core.stalled(moving, cmd).any()                 # sagging under its load: saturated, not stalled
    # through the valves: the chambers' pressures against the relief
    hyd = parse_hydraulics(model.params)
    relief = np.minimum(hyd.main_relief_pa, hyd.port_relief_pa)
    pressures = np.zeros((4, 2))
    pressures[3, 0] = RELIEF_FRACTION * relief[3]              # the bucket's cap side at relief
    pressures[2, 1] = 0.9 * relief[2]                          # the arm's rod side high, below it
    assert at_relief(pressures, hyd).tolist() == [False, False, False, True]
    hydraulic = TrajectoryController(model, actuation='hydraulic')
    valve_cmd, _ = hydraulic.update(0.0, q0, np.zeros(4))
    assert hydraulic.stalled(slow, valve_cmd, pressures).tolist() == [False, False, False, True]
    assert not hydraulic.stalled(slow, valve_cmd, None).any()  # no pressures yet: no stall claimed
