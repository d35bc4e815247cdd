"""The excavator_sim node through the launch-free harness (excavator_dynamics.testing).

Every test runs the node and a probe in their own context and ROS domain, loopback only. Tests that need
exact numbers run paused and advance sim time step by step, so they don't depend on the machine's speed.
"""
from __future__ import annotations

import numpy as np
import pytest
from std_msgs.msg import Float64, Float64MultiArray

import msg_conversions as mc
from excavator_dynamics.dynamics.model import load_model
from excavator_dynamics.recording.hooks import RecorderHooks
from excavator_dynamics.testing import SimHarness

START = load_model().params.initial_joint_positions_rad.copy()   # the node's default start pose


def stamp_ns(msg) -> int:
    return mc.ns_from_stamp(msg.header.stamp)


def positions(msg) -> np.ndarray:
    return np.array(msg.position)


def static_forces(model, q=START):
    return model.actuator_forces(q, model.inverse_dynamics(q, np.zeros(4), np.zeros(4)))


def test_joint_states_at_the_configured_rate_with_sim_time_stamps():
    with SimHarness({'publish_rate_hz': 250.0}, paused=False) as h:
        msgs = h.wait_for_count('joint_states', 60)
        stamps = np.array([stamp_ns(m) for m in msgs])
        assert list(msgs[0].name) == ['slew', 'boom', 'arm', 'bucket']
        assert all(len(m.position) == len(m.velocity) == len(m.effort) == 4 for m in msgs)
        # Every stamp is a whole number of publication periods of sim time, with none missing.
        assert np.all(stamps % 4_000_000 == 0)
        assert np.all(np.diff(stamps) == 4_000_000)
        clocks = [mc.ns_from_stamp(c.clock) for c in h.messages('clock')]
        shared = stamps[(stamps >= clocks[0]) & (stamps <= clocks[-1])]    # both subscriptions were up
        assert len(shared) >= 10 and set(shared) <= set(clocks), (stamps, clocks)
        rtf = h.wait_for_message('real_time_factor', timeout_s=5.0).data
        assert rtf > 0.0


def test_paused_step_publishes_every_period_exactly():
    with SimHarness({'publish_rate_hz': 100.0}) as h:
        for _ in range(5):
            h.step(10)
        stamps = [stamp_ns(m) for m in h.messages('joint_states')]
        assert stamps == [10_000_000 * k for k in range(1, 6)]
        last = h.step(3)   # not a publication step: the state after it is published all the same
        assert stamp_ns(last) == 53_000_000


def test_step_returns_once_every_state_topic_has_its_last_publication():
    """Headerless topics too (their publication sequence numbers): no topic lags the joint state."""
    with SimHarness({'publish_rate_hz': 250.0, 'actuation': 'hydraulic'}) as h:
        keys = h.node.publication.state_keys
        assert {'clock', 'payload_mass', 'cutting_depth', 'pump_pressure', 'pump_flow'} <= set(keys)
        for n in (1, 4, 9, 40):
            t_ns = stamp_ns(h.step(n))
            for key in keys:
                last = h.latest(key)
                if key == 'clock':
                    assert mc.ns_from_stamp(last.clock) == t_ns
                elif hasattr(last, 'header'):
                    assert stamp_ns(last) == t_ns, key
            counts = {key: len(h.messages(key)) for key in keys}
            assert len(set(counts.values())) == 1, counts      # every topic has every publication since discovery


def test_constant_boom_force_moves_the_boom_as_the_model_says(model):
    from excavator_dynamics.sim.simulator import Simulator
    slew, cyl = static_forces(model)
    command = np.array(cyl) + np.array([40e3, 0.0, 0.0])   # 40 kN more than holding on the boom
    n = 400
    offline = Simulator(model, rate_hz=1000.0, initial_joint_positions=START)
    offline.command(slew_torque_nm=0.0, cylinder_forces_n=command)
    offline.step(n)
    with SimHarness({'publish_rate_hz': 100.0}) as h:
        h.command(cylinder_forces_n=command, slew_torque_nm=0.0)
        js = h.step(n)
    q = positions(js)
    np.testing.assert_allclose(q, offline.q[model.joint_index], rtol=0, atol=1e-9)
    assert abs(q[1] - START[1]) > 0.01   # the boom really moved


def test_hold_keeps_the_pose_for_10_s_of_sim_time(model):
    params = {'publish_rate_hz': 10.0, 'command_timeout_s': 0.5}
    with SimHarness(params) as h:
        slew, cyl = static_forces(model)
        # A slow motion, then the commander falls silent: the timeout latches the pose and holds it.
        h.command(cylinder_forces_n=np.array(cyl) + [3e3, 0.0, 0.0], slew_torque_nm=0.0)
        h.step(300)
        assert h.node.held_pose is None
        h.step(300)                                  # past the 0.5 s timeout
        held = h.node.held_pose
        assert held is not None and h.node.timeout_count == 1
        h.clear('joint_states')
        for _ in range(100):                         # 10 s of sim time, one message every 0.1 s
            h.step(100)
        msgs = h.messages('joint_states')
        assert len(msgs) == 100
        error = np.max([np.abs(positions(m) - held) for m in msgs])
        assert error < 1e-3, f'the pose drifted {error:.2e} rad from the held pose'
        assert np.max(np.abs(msgs[-1].velocity)) < 1e-3


def test_hold_from_start_and_zero_policy_for_contrast():
    with SimHarness({'publish_rate_hz': 10.0}) as h:
        js = h.step(2000)
        assert np.max(np.abs(positions(js) - START)) < 1e-6
    with SimHarness({'publish_rate_hz': 10.0, 'command_timeout_policy': 'zero'}) as h:
        js = h.step(2000)
        assert np.max(np.abs(positions(js) - START)) > 1e-2   # with no force the front sinks


def test_bad_commands_are_dropped_and_the_node_keeps_publishing():
    with SimHarness({'publish_rate_hz': 100.0}) as h:
        h.step(10)
        before = positions(h.latest('joint_states'))
        bad_cylinders = [[1.0, 2.0], [float('nan'), 0.0, 0.0], [0.0, float('inf'), 0.0], [0.0, 0.0, 5.0e6]]
        for data in bad_cylinders:
            h.publish('cylinder_forces', Float64MultiArray(data=data))
        for torque in (float('nan'), 1.0e9):
            h.publish('slew_torque', Float64(data=torque))
        h.wait_for(lambda: h.node.rejected_command_count == 6, what='6 rejected commands')
        assert h.node.accepted_command_count == 0
        js = h.step(100)                             # still stepping, still publishing, still holding
        assert stamp_ns(js) == 110_000_000
        assert h.node.held_pose is not None
        np.testing.assert_allclose(positions(js), before, atol=1e-9)
    with SimHarness({'publish_rate_hz': 250.0}, paused=False) as h:
        h.wait_for_count('joint_states', 5)
        for i in range(1, 21):
            h.publish('cylinder_forces', Float64MultiArray(data=[float('nan')] * 3))
            h.wait_for(lambda i=i: h.node.rejected_command_count == i, what=f'{i} rejected commands')
        assert h.node.accepted_command_count == 0 and h.node.held_pose is not None
        n = len(h.messages('joint_states'))
        h.wait_for_count('joint_states', n + 25)     # the running sim kept publishing


def test_pause_reset_and_a_monotonic_clock(model):
    with SimHarness({'publish_rate_hz': 250.0}, paused=False) as h:
        h.wait_for_count('clock', 20)
        assert h.pause(True).success                   # the reply comes after the physics stopped
        frozen = h.node.sim_time_ns
        for _ in range(5):                              # service round trips through the executor
            assert h.pause(True).success
        h.wait_for(lambda: h.node.pacing.lateness_s().size > 0, what='the pacing record')
        assert h.node.sim_time_ns == frozen           # no sim time passes while paused
        assert h.pause(False).success
        h.wait_for_message('clock', lambda c: mc.ns_from_stamp(c.clock) > frozen)
        # Drive the boom away, then reset.
        slew, cyl = static_forces(model)
        h.command(cylinder_forces_n=np.array(cyl) + [60e3, 0.0, 0.0], slew_torque_nm=0.0)
        h.wait_for_message('joint_states', lambda m: abs(m.position[1] - START[1]) > 1e-3)
        t_before_reset = h.node.sim_time_ns
        response = h.reset()
        assert response.success
        h.wait_for_message('joint_states', lambda m: stamp_ns(m) >= t_before_reset
                           and np.max(np.abs(positions(m) - START)) < 1e-9)
        h.wait_for_message('clock', lambda c: mc.ns_from_stamp(c.clock) > t_before_reset + 40_000_000)
        clocks = [mc.ns_from_stamp(c.clock) for c in h.messages('clock')]
        assert np.all(np.diff(clocks) > 0), 'the /clock went backwards or repeated'
        stamps = [stamp_ns(m) for m in h.messages('joint_states')]
        assert np.all(np.diff(stamps) >= 0)


def _run_sequence(h: SimHarness, sequence, *, via_topic: bool) -> list[tuple[bytes, bytes, bytes]]:
    out = []
    for forces, slew, steps in sequence:
        h.command(cylinder_forces_n=forces, slew_torque_nm=slew)
        if via_topic:
            target = h.node.sim_time_ns + steps * 1_000_000
            h.publish('step', mc.step_msg(steps))
            js = h.wait_for_message('joint_states', lambda m, t=target: stamp_ns(m) == t)
        else:
            js = h.step(steps)
        out.append((np.array(js.position).tobytes(), np.array(js.velocity).tobytes(),
                    np.array(js.effort).tobytes()))
    return out


def test_determinism_paused_and_stepped_gives_bit_identical_states(model):
    slew, cyl = static_forces(model)
    cyl = np.array(cyl)
    sequence = [(cyl + [30e3, 0, 0], 0.0, 37), (cyl + [0, 5e3, -2e3], 1e3, 100),
                (cyl + [-20e3, -5e3, 3e3], -1e3, 13), (cyl, 0.0, 250)]
    with SimHarness({'publish_rate_hz': 250.0}) as h:
        first = _run_sequence(h, sequence, via_topic=False)
        h.reset()
        again = _run_sequence(h, sequence, via_topic=False)
        h.reset()
        by_topic = _run_sequence(h, sequence, via_topic=True)    # ~/step, as another process would
    with SimHarness({'publish_rate_hz': 250.0}) as h:
        fresh = _run_sequence(h, sequence, via_topic=False)
    assert first == again == by_topic == fresh
    assert first[0] != first[1]                                  # and the states did change


def test_divergence_is_caught_within_a_step_and_reset(model):
    slew, cyl = static_forces(model)
    with SimHarness({'publish_rate_hz': 100.0, 'divergence_speed_limit': 0.05}) as h:
        h.command(cylinder_forces_n=np.array(cyl) + [200e3, 0, 0], slew_torque_nm=0.0)
        h.step(300)
        assert h.node.divergence_count >= 1
        for m in h.messages('joint_states'):                     # nothing past the bound was published
            assert np.max(np.abs(m.velocity)) <= 0.05
        js = h.latest('joint_states')
        np.testing.assert_allclose(positions(js), START, atol=1e-9)   # reset policy: back to the start
    with SimHarness({'publish_rate_hz': 100.0, 'divergence_speed_limit': 0.05,
                     'divergence_policy': 'pause'}) as h:
        h.command(cylinder_forces_n=np.array(cyl) + [200e3, 0, 0], slew_torque_nm=0.0)
        h.node.step(300)
        assert h.node.diverged and h.node.paused
        assert h.reset().success and not h.node.diverged


def test_parameters_are_applied_or_refused_with_a_reason():
    with SimHarness() as h:
        ok = h.set_parameters(real_time_factor=2.0, publish_rate_hz=50.0, command_timeout_s=1.0)
        assert all(r.successful for r in ok)
        assert h.node.steps_per_publish == 20
        bad = h.set_parameters(publish_rate_hz=300.0)            # 1000 / 300 is not a whole number
        assert not bad[0].successful and 'whole number' in bad[0].reason
        bad = h.set_parameters(physics_rate_hz=500.0)            # fixed at start-up: the project's refusal
        assert not bad[0].successful and bad[0].reason == 'physics_rate_hz is fixed at start-up: restart the node'
        bad = h.set_parameters(real_time_factor=-1.0)            # out of the declared range
        assert not bad[0].successful
        bad = h.set_parameters(command_timeout_policy='last')
        assert not bad[0].successful and 'hold' in bad[0].reason
        bad = h.set_parameters(initial_joint_positions=[0.0, 0.1])
        assert not bad[0].successful and '4 finite values' in bad[0].reason
        assert h.node.get_parameter('publish_rate_hz').value == 50.0


#: Every run-time parameter: a new value, and what it must have set on the node's components (issue 21: the
#: table's ParamSpec.apply drives the change; before, a 15-branch elif in parameters.apply_changes).
RUN_TIME_CHANGES = {
    'publish_rate_hz': (50.0, lambda n: n.core.steps_per_publish == 20),
    'real_time_factor': (0.0, lambda n: n.pacing.real_time_factor == 0.0),
    'initial_joint_positions': ([0.1, 0.35, 0.9, -0.3], lambda n: n.settings.initial_q_rad == [0.1, 0.35, 0.9, -0.3]),
    'cylinder_force_limits_n': ([5e5, 4e5, 3e5], lambda n: n.inbox.cylinder_force_limits_n.tolist() == [5e5, 4e5, 3e5]
                                and n.policy.hold_limits[1:].tolist() == [5e5, 4e5, 3e5]),
    'slew_torque_limit_nm': (1e5, lambda n: n.inbox.slew_torque_limit_nm == 1e5 and n.policy.hold_limits[0] == 1e5),
    'command_timeout_s': (0.25, lambda n: n.policy.timeout_steps == 250),
    'command_timeout_policy': ('zero', lambda n: n.policy.timeout_policy == 'zero'),
    'hold_frequency_hz': (3.0, lambda n: abs(n.policy.hold_wn - 6.0 * np.pi) < 1e-12),
    'hold_damping_ratio': (0.7, lambda n: n.policy.hold_zeta == 0.7),
    'divergence_speed_limit': (20.0, lambda n: n.core.speed_limit == 20.0),
    'divergence_policy': ('pause', lambda n: n.core.divergence_policy == 'pause'),
    'terrain_period_s': (0.5, lambda n: n.core.terrain_steps == 500),
    'terrain_stride': (7, lambda n: n.settings.terrain_stride == 7),
    'odom_frame_id': ('world', lambda n: n.publication.frames['odom_frame_id'] == 'world'),
    'base_frame_id': ('chassis', lambda n: n.publication.frames['base_frame_id'] == 'chassis'),
    'tip_frame_id': ('tip', lambda n: n.publication.frames['tip_frame_id'] == 'tip'),
    'gnss_fix_status': ('float', lambda n: n.settings.gnss_fix_status == 'float'),
}


def test_the_parameter_table_drives_every_run_time_change():
    from excavator_dynamics.ros.parameters import PARAMETERS
    assert {s.name for s in PARAMETERS if not s.read_only} == set(RUN_TIME_CHANGES)
    assert all((s.apply is None) == s.read_only for s in PARAMETERS), 'a run-time parameter needs its apply'
    with SimHarness() as h:
        node = h.node
        for name, (value, applied) in RUN_TIME_CHANGES.items():
            assert not applied(node), f'{name}: {value!r} is already in effect'
            result = h.set_parameters(**{name: value})[0]
            assert result.successful, (name, result.reason)
            assert applied(node), f'{name}: set to {value!r}, not applied'


def test_initial_joint_positions_apply_at_the_next_reset():
    with SimHarness({'publish_rate_hz': 100.0}) as h:
        pose = [0.1, 0.35, 0.9, -0.3]    # the bucket in the air, 0.85 m clear of the soil
        assert h.set_parameters(initial_joint_positions=pose)[0].successful
        assert h.reset().success
        js = h.step(10)
        np.testing.assert_allclose(positions(js), pose, atol=1e-6)


def test_robot_description_is_latched():
    with SimHarness() as h:
        msg = h.wait_for_message('robot_description')
        assert '<robot' in msg.data


def test_the_shipped_parameter_file_loads_and_holds_the_defaults():
    from pathlib import Path

    from excavator_dynamics.ros.parameters import PARAMETERS
    path = Path(__file__).resolve().parents[1] / 'config' / 'excavator_sim.yaml'
    with SimHarness({'publish_rate_hz': 50.0}, cli_args=['--ros-args', '--params-file', str(path)]) as h:
        for spec in PARAMETERS:
            value = h.node.get_parameter(spec.name).value
            expected = 50.0 if spec.name == 'publish_rate_hz' else (True if spec.name == 'start_paused'
                                                                      else spec.default)
            np.testing.assert_equal(list(value) if isinstance(expected, list) else value, expected, spec.name)


class ListRecorder(RecorderHooks):
    def __init__(self):
        self.snapshots = []
        self.applied = []
        self.commands = []

    def write(self, time_ns, snapshot):
        self.snapshots.append((time_ns, snapshot))

    def record_applied_command(self, step, slew_torque_nm, cylinder_forces_n, *, time_ns):
        self.applied.append((step, slew_torque_nm, list(cylinder_forces_n), time_ns))

    def record_command(self, topic, msgtype, data, *, receive_time_ns, effective_step,
                       receive_wall_time_ns=None, accepted=None, note=''):
        self.commands.append((topic, msgtype, bytes(data), receive_time_ns, effective_step, accepted, note))


def test_recorder_hook_gets_every_publication_and_every_applied_command(model):
    recorder = ListRecorder()
    with SimHarness({'publish_rate_hz': 100.0}, recorder=recorder) as h:
        h.step(20)
        h.command(cylinder_forces_n=[150e3, -30e3, 5e3], slew_torque_nm=0.0)
        h.publish('cylinder_forces', Float64MultiArray(data=[1.0]))
        h.wait_for(lambda: h.node.rejected_command_count == 1, what='the rejection')
        h.step(10)
        stamps = [stamp_ns(m) for m in h.messages('joint_states')]
    recorded = [t for t, _ in recorder.snapshots]
    assert set(stamps) <= set(recorded) and recorded[-1] == 30_000_000
    assert recorder.snapshots[-1][1].step == 30
    # The hold fallback commanded every batch (10 steps at 100 Hz publication), then the received command
    # once, at step 20.
    assert [a[0] for a in recorder.applied[-2:]] == [10, 20]
    assert recorder.applied[-1][2] == [150e3, -30e3, 5e3]
    # Every command message, as received: when it took effect, or why not.
    from rclpy.serialization import deserialize_message
    by_topic = {(c[0], c[4]) for c in recorder.commands}
    assert ('cylinder_forces', 20) in by_topic and ('slew_torque', 20) in by_topic
    rejected = [c for c in recorder.commands if c[4] is None]
    assert len(rejected) == 1 and 'expected 3' in rejected[0][6] and rejected[0][5] is False
    accepted = next(c for c in recorder.commands if c[0] == 'cylinder_forces' and c[4] == 20)
    assert list(deserialize_message(accepted[2], Float64MultiArray).data) == [150e3, -30e3, 5e3]
    assert accepted[3] == 20_000_000


def test_deformable_foundation_publishes_the_base_pose():
    with SimHarness({'foundation': 'deformable', 'publish_rate_hz': 100.0}) as h:
        h.step(50)
        odom = h.wait_for_message('base_odom')
        assert (odom.header.frame_id, odom.child_frame_id) == ('odom', 'base_link')
        assert odom.pose.pose.position.z < 0.0                # the chassis settled into the soil
        js = h.latest('joint_states')
        np.testing.assert_allclose(positions(js), START, atol=1e-3)


def test_demo_tracks_the_digging_cycle_in_real_time():
    from excavator_dynamics.ros.demo import run_demo
    from excavator_dynamics.testing import next_domain_id
    summary = run_demo(domain_id=next_domain_id(), print_summary=False)
    assert summary.samples > 100 and summary.duration_s >= 2.99
    # Idle: < 2e-3 rad (the README's bound is 5e-3); loaded, it tracks worse but does not diverge (a
    # diverged loop is off by radians): 10x the bound is the margin for a slow, loaded machine.
    assert np.all(summary.max_error_rad < 10 * summary.bound_rad), summary.verdict()
    assert summary.dropped_commands == 0 and summary.real_time_factor > 0


def test_demo_says_so_in_one_line_and_exits_1_when_the_bound_is_exceeded(capsys):
    import os

    from excavator_dynamics.cli import main
    from excavator_dynamics.testing import next_domain_id
    os.environ['ROS_DOMAIN_ID'] = str(next_domain_id())
    # A PD at 200 Hz sampled at 250 Hz is unstable: lock-step, so this fails the same way on every machine.
    assert main(['demo', '--commander', '--real-time-factor', '0', '--frequency-hz', '200']) == 1
    out = [line for line in capsys.readouterr().out.splitlines() if line.strip()]
    assert len(out) == 1 and out[0].startswith('digging cycle FAILED: max joint error'), out


def test_commander_saturates_to_the_nodes_limits_and_nothing_is_dropped():
    from excavator_dynamics.ros.demo import run_demo
    from excavator_dynamics.testing import next_domain_id
    limits = [60e3, 60e3, 60e3]             # below the cycle's peak boom and arm forces (196, 120 kN)
    summary = run_demo(domain_id=next_domain_id(), real_time_factor=0.0, print_summary=False,
                       parameters={'cylinder_force_limits_n': limits})
    assert summary.saturated > 10 and summary.dropped_commands == 0
    assert np.all(summary.peak_cylinder_forces_n <= 60e3)
    assert not summary.within_bound          # the machine cannot follow with too little force


def test_commander_knows_stale_samples():
    import rclpy

    from excavator_dynamics.ros.commander import DiggingCommander
    from excavator_dynamics.testing import next_domain_id
    context = rclpy.context.Context()
    rclpy.init(context=context, domain_id=next_domain_id())
    try:
        commander = DiggingCommander(context=context, cylinder_force_limits_n=[1e5, 1e5, 1e5],
                                     slew_torque_limit_nm=1e3, stale_after_s=0.01)
        commander.note_age(0.002)
        commander.note_age(0.050)
        assert commander.stale_count == 1 and commander.max_age_s == 0.050
        slew, cyl = commander.saturate(-5e3, np.array([2e5, -3e5, 5e4]))
        assert slew == -1e3 and list(cyl) == [1e5, -1e5, 5e4] and commander.saturated_count == 1
        commander.destroy_node()
    finally:
        rclpy.try_shutdown(context=context)


def test_the_commander_loads_its_laws_kernels_before_the_first_sample():
    """In a fresh interpreter: constructing the commander has numba load the law's kernels (the first sample
    took 20 ms more without it, five samples late in real time, and the demo's error went past its bound)."""
    import subprocess
    import sys

    from excavator_dynamics.testing import next_domain_id
    code = (
        'import rclpy\n'
        'from excavator_dynamics.dynamics import bound\n'
        'from excavator_dynamics.sim import control\n'
        'from excavator_dynamics.ros.commander import DiggingCommander\n'
        f'rclpy.init(domain_id={next_domain_id()})\n'
        'before = len(control.feedforward_pd_kernel.signatures), len(bound.bucket_tip.signatures)\n'
        'c = DiggingCommander(cylinder_force_limits_n=[1e6] * 3, slew_torque_limit_nm=1e6)\n'
        'print(before, len(control.feedforward_pd_kernel.signatures), len(bound.bucket_tip.signatures))\n'
        'c.destroy_node()\n'
        'rclpy.try_shutdown()\n')
    out = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True, timeout=600)
    assert out.returncode == 0, out.stderr
    assert out.stdout.split() == ['(0,', '0)', '1', '1'], out.stdout


def test_soil_model_gives_a_tip_wrench_and_a_terrain_cloud():
    with SimHarness({'soil_resistance': 'paper', 'publish_rate_hz': 100.0, 'terrain_stride': 20}) as h:
        cloud = h.wait_for_message('terrain')                  # transient local: the start-up cloud
        points = mc.terrain_points_from_msg(cloud)
        assert cloud.header.frame_id == 'odom' and points.shape == (cloud.width, 3) and cloud.width > 100
        js = h.step(1000)                                      # 1 s into the paper's F_w(t)
        wrench = h.wait_for_message('bucket_tip_wrench', lambda m: stamp_ns(m) == stamp_ns(js))
        force, torque = mc.wrench_to_arrays(wrench)
        assert wrench.header.frame_id == 'bucket_tip'
        assert 10e3 < np.linalg.norm(force) < 30e3             # Fig. 7: about 20 kN at t = 1 s
        assert np.all(torque == 0.0)
        h.wait_for_message('terrain', lambda m: stamp_ns(m) == 1_000_000_000)   # terrain_period_s = 1


def test_demo_lockstep_is_exact_and_load_independent():
    from excavator_dynamics.ros.demo import run_demo
    from excavator_dynamics.testing import next_domain_id
    first = run_demo(domain_id=next_domain_id(), real_time_factor=0.0, print_summary=False)
    assert first.samples == 751 and first.within_bound and first.stale == first.saturated == 0
    again = run_demo(domain_id=next_domain_id(), real_time_factor=0.0, print_summary=False)
    np.testing.assert_array_equal(again.max_error_rad, first.max_error_rad)     # exact: the same numbers


def test_a_recorder_is_a_recorder_hooks_and_only_its_own_command_hook_costs_the_inbox_anything():
    """Issue 21: the node probed each optional hook with hasattr; now a recorder inherits the no-ops of
    RecorderHooks, and the inbox keeps a command's bytes only for a recorder that records commands."""
    import threading

    from excavator_dynamics.ros.recording_hooks import NodeRecording

    slot = NodeRecording(threading.RLock(), lambda: 0, lambda line: None, lambda: 0)
    with pytest.raises(TypeError, match='expected a RecorderHooks'):
        slot.set(object())
    slot.set(RecorderHooks())
    assert slot.recorder is not None and slot.command_recorder is None
    notes = ListRecorder()
    slot.set(notes)
    assert slot.command_recorder is notes
    assert slot.stop() == '' and slot.recorder is None and slot.command_recorder is None
