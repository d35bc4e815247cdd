"""Bag tools: load, info, export, plot, replay (exact), simulate, the CLI; and node -> MCAP when the node runs."""
from __future__ import annotations

import csv
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest
from rosbags.highlevel import AnyReader

from excavator_dynamics import bag, cli
from excavator_dynamics.dynamics.model import ExcavatorModel, load_model
from excavator_dynamics.recording.fields import SIGNALS
from excavator_dynamics.recording.reader import deserialize, read
from excavator_dynamics.recording.recorder import Recorder
from excavator_dynamics.recording.runs import scenario_run_info, simulate
from excavator_dynamics.sim.scenarios import (
    ScenarioError,
    digging_cycle_reference,
    feedforward_pd,
    get_scenario,
    load_scenarios,
    pd_gains,
)
from excavator_dynamics.sim.simulator import Simulator
from msg_conversions.stamps import ns_from_stamp

FIELDS = {s.recording: s.snapshot for s in SIGNALS}   # Recording attribute -> Snapshot field


def record_varying_commands(path: Path, model, *, steps: int = 1200, seed: int = 3, real_time: bool = False):
    """A run with commands that change at irregular steps; returns the snapshots published.

    ``real_time``: step at 1 kHz of wall time while another thread sends commands at random wall-clock
    instants; they take effect at whatever step the physics loop picks them up (as the node does).
    """
    rng = np.random.default_rng(seed)
    sim = Simulator(model, rate_hz=1000.0)
    hold_slew, hold_cyl = sim.holding_command()
    info = scenario_run_info(sim, model, scenario='test', publish_rate_hz=250.0)
    snaps = []
    pending: list = []
    lock = threading.Lock()
    stop = threading.Event()

    def new_command():
        return hold_slew + rng.normal(0, 5e3), hold_cyl * rng.uniform(0.8, 1.2, 3)

    def commander():
        while not stop.is_set():
            time.sleep(rng.uniform(0.0, 0.03))
            with lock:
                pending.append(new_command())

    if real_time:
        thread = threading.Thread(target=commander, daemon=True)
        thread.start()
    change_at = set(rng.choice(steps, size=steps // 25, replace=False).tolist())
    with Recorder(path, model=model, info=info) as rec:
        rec.write(0, sim.snapshot())
        snaps.append(sim.snapshot())
        t0 = time.monotonic()
        for k in range(steps):
            cmd = None
            if real_time:
                with lock:
                    cmd = pending[-1] if pending else None
                    pending.clear()
            elif k in change_at:
                cmd = new_command()
            if cmd is not None:
                sim.command(slew_torque_nm=cmd[0], cylinder_forces_n=cmd[1])
                rec.record_applied_command(sim.step_count, cmd[0], cmd[1], time_ns=k * 1_000_000)
            sim.step(1)
            if sim.step_count % 4 == 0:
                snap = sim.snapshot()
                rec.write(sim.step_count * 1_000_000, snap)
                snaps.append(snap)
            if real_time:
                time.sleep(max(0.0, t0 + (k + 1) * 1e-3 - time.monotonic()))
    stop.set()
    return snaps


@pytest.fixture(scope='module')
def varying(tmp_path_factory, model):
    path = tmp_path_factory.mktemp('bag') / 'varying.mcap'
    return path, record_varying_commands(path, model)


def test_load_equals_what_was_published(varying):
    path, snaps = varying
    rec = bag.load(path)
    assert len(rec) == len(snaps) == 301 and rec.finished
    np.testing.assert_array_equal(rec.time_ns, [round(s.time_s * 1e9) for s in snaps])
    np.testing.assert_array_equal(rec.step, [s.step for s in snaps])
    for attr, fname in FIELDS.items():
        np.testing.assert_array_equal(getattr(rec, attr), np.array([getattr(s, fname) for s in snaps]),
                                      err_msg=attr)
    assert rec.joint_names == ('slew', 'boom', 'arm', 'bucket')
    assert rec.cylinder_names == ('boom_cylinder', 'arm_cylinder', 'bucket_cylinder')
    assert rec.info['scenario'] == 'test' and rec.info['rate_hz'] == 1000.0
    assert len(rec.applied_step) == 48 and rec.applied_cylinder_forces_n.shape == (48, 3)
    # the commands changed the motion: the signals are not constant
    assert np.ptp(rec.q[:, 1]) > 1e-4 and np.ptp(rec.cylinder_force_n[:, 0]) > 1e3


def test_info_lists_topics_counts_rates(varying):
    path, _ = varying
    result = bag.info(path)
    by_topic = {t.topic: t for t in result.topics}
    assert result.finished and result.duration_s == pytest.approx(1.2)
    for topic in ('/joint_states', '/excavator_sim/cylinder_states', '/excavator_sim/base_odom', '/tf', '/clock'):
        assert by_topic[topic].count == 301
        assert by_topic[topic].rate_hz == pytest.approx(250.0)
    assert by_topic['/joint_states'].msgtype == 'sensor_msgs/msg/JointState'
    assert by_topic['/robot_description'].count == 1
    assert 0 < by_topic['/excavator_sim/recorder/applied_commands'].count <= 48    # batched per publication
    text = str(result)
    assert '/excavator_sim/base_odom' in text and 'nav_msgs/msg/Odometry' in text and '250.000' in text


def test_export_csv_one_flat_file_per_topic(varying, tmp_path):
    path, snaps = varying
    files = bag.export_csv(path, tmp_path / 'csv')
    names = {f.name for f in files}
    assert {'joint_states.csv', 'excavator_sim__base_odom.csv', 'tf.csv', 'clock.csv'} <= names
    with (tmp_path / 'csv' / 'joint_states.csv').open() as f:
        rows = list(csv.DictReader(f))
    assert len(rows) == len(snaps)
    assert rows[10]['name.1'] == 'boom'
    assert float(rows[10]['position.1']) == snaps[10].joint_positions_rad[1]     # repr round-trips exactly
    assert int(rows[10]['log_time_ns']) == round(snaps[10].time_s * 1e9)
    with (tmp_path / 'csv' / 'excavator_sim__base_odom.csv').open() as f:
        header = next(csv.reader(f))
    assert 'pose.pose.orientation.w' in header and 'twist.covariance.35' in header


def test_plot_writes_png(varying, tmp_path):
    pytest.importorskip('matplotlib')
    out = bag.plot(varying[0], tmp_path / 'out.png')
    assert out.read_bytes()[:8] == b'\x89PNG\r\n\x1a\n' and out.stat().st_size > 10_000


def test_plot_without_matplotlib_says_how_to_get_it(varying, tmp_path, monkeypatch):
    monkeypatch.setitem(sys.modules, 'matplotlib', None)
    with pytest.raises(bag.BagError, match='matplotlib'):
        bag.plot(varying[0], tmp_path / 'out.png')


def test_replay_is_exact_for_varying_commands(varying):
    result = bag.replay(varying[0])
    assert result.rows == 301 and result.steps == 1200
    for key in bag.STATE_SIGNALS:
        assert result.deviation[key] <= 1e-12, key
    assert result.deviation['effort'] <= 1e-12 and result.deviation['cylinder_force_n'] <= 1e-12
    assert 'q ' in str(result)


def test_replay_is_exact_for_a_real_time_recording(tmp_path, model):
    path = tmp_path / 'rt.mcap'
    record_varying_commands(path, model, steps=1000, real_time=True, seed=5)
    rec = bag.load(path)
    assert len(rec.applied_step) > 10          # commands arrived at steps the wall clock chose
    result = bag.replay(path)
    assert result.state_deviation <= 1e-12


def test_replay_of_a_recording_started_mid_run(tmp_path, model):
    """Recording starts at step 123 in motion, under a command that is not the holding one."""
    sim = Simulator(model, rate_hz=1000.0)
    slew, cyl = sim.holding_command()
    sim.command(slew_torque_nm=slew + 4e3, cylinder_forces_n=cyl * 1.1)
    sim.step(123)
    path = tmp_path / 'mid.mcap'
    with Recorder(path, model=model, info=scenario_run_info(sim, model, publish_rate_hz=250.0)) as rec:
        for k in range(400):
            if k == 150:
                sim.command(slew_torque_nm=slew - 2e3, cylinder_forces_n=cyl * 0.95)
                rec.record_applied_command(sim.step_count, slew - 2e3, cyl * 0.95, time_ns=sim.step_count * 10**6)
            sim.step(1)
            if sim.step_count % 4 == 0:
                rec.write(sim.step_count * 10**6, sim.snapshot())
    rec_ = bag.load(path)
    assert rec_.step[0] == 124 and rec_.info['initial_step'] == 123
    result = bag.replay(path)
    assert result.rows == 100 and result.state_deviation <= 1e-12
    assert result.deviation['cylinder_force_n'] == 0.0


def test_replay_notices_a_missing_command(tmp_path, model):
    """Replay is not trivially exact: drop one applied command from the file and the state deviates."""
    path = tmp_path / 'full.mcap'
    record_varying_commands(path, model, steps=800, seed=9)
    cut = tmp_path / 'cut.mcap'
    from mcap.reader import make_reader
    from mcap.writer import Writer
    with path.open('rb') as f, cut.open('wb') as g:
        reader = make_reader(f)
        summary = reader.get_summary()
        w = Writer(g)
        w.start(profile='ros2')
        for m in reader.iter_metadata():
            w.add_metadata(m.name, m.metadata)
        sids = {sid: w.register_schema(s.name, s.encoding, s.data) for sid, s in summary.schemas.items()}
        cids = {cid: w.register_channel(c.topic, c.message_encoding, sids[c.schema_id], c.metadata)
                for cid, c in summary.channels.items()}
        dropped = False
        for _, channel, message in reader.iter_messages(log_time_order=False):
            if channel.topic.endswith('applied_commands') and not dropped:
                dropped = True
                continue
            w.add_message(cids[channel.id], message.log_time, message.data, message.publish_time)
        w.finish()
    assert bag.replay(cut).state_deviation > 1e-6


def test_scenarios_file_has_the_digging_cycle():
    scenarios = load_scenarios()
    dig = scenarios['digging_cycle']
    ref = digging_cycle_reference()
    for t in (0.0, 0.7, 1.5, 2.9, 3.0, 3.5):
        for a, b in zip(dig.reference(t), ref(t), strict=True):
            np.testing.assert_allclose(a, b, atol=1e-15)
    q, qd, qdd = ref(2.0)
    assert q[3] == pytest.approx(0.1744 * 8 - 0.7848 * 4) and qd[3] == pytest.approx(0.5232 * 4 - 1.5696 * 2)
    assert qdd[3] == pytest.approx(1.0464 * 2 - 1.5696)
    np.testing.assert_array_equal(q[:3], [0.0, -0.1744, 0.436])
    with pytest.raises(ValueError, match='no scenario'):
        get_scenario('nope')


def test_a_scenario_with_an_unknown_foundation_fails_naming_file_and_field(tmp_path):
    src = tmp_path / 'bad.yaml'
    src.write_text('scenarios:\n  wobbly:\n    duration_s: 1.0\n    foundation: jelly\n    reference_rad:\n'
                   '      {slew: [0.0], boom: [0.0], arm: [0.0], bucket: [0.0]}\n')
    with pytest.raises(ScenarioError, match=r'bad\.yaml: scenarios\.wobbly\.foundation: must be one of '
                                            r'rigid, deformable, got .jelly.'):
        load_scenarios(src)


def test_feedforward_pd_is_pure_and_matches_inverse_dynamics(model):
    """On the reference, the law is exactly the inverse dynamics of the reference, in actuator terms."""
    ref = digging_cycle_reference()
    q, qd, qdd = ref(1.2)
    slew, cyl = feedforward_pd(model, 1.2, q, qd)
    tau = model.inverse_dynamics(q, qd, qdd)
    np.testing.assert_allclose(model.generalized_actuator_forces(q, slew, cyl), tau, rtol=1e-9, atol=1e-6)
    kp, kd = pd_gains(model)
    slew2, cyl2 = feedforward_pd(model, 1.2, q + 0.01, qd, gains=(kp, kd))
    tau2 = model.generalized_actuator_forces(q + 0.01, slew2, cyl2)
    np.testing.assert_allclose(tau2, model.inverse_dynamics(q, qd, qdd) - kp * 0.01, rtol=1e-9, atol=1e-6)


def test_simulate_writes_the_node_layout(tmp_path):
    out = simulate('digging_cycle', tmp_path / 'dig.mcap', progress=False, duration_s=0.2)
    with AnyReader([out]) as reader:
        counts = {c.topic: c.msgcount for c in reader.connections}
    for topic in ('/joint_states', '/excavator_sim/cylinder_states', '/excavator_sim/base_odom',
                  '/excavator_sim/bucket_tip_wrench', '/excavator_sim/bucket_tip_pose',
                  '/excavator_sim/payload_mass', '/excavator_sim/cutting_depth', '/clock', '/tf'):
        assert counts[topic] == 51, topic               # steps 0, 4, ..., 200 at 250 Hz
    assert counts['/robot_description'] == 1
    assert counts['/excavator_sim/cylinder_forces'] == counts['/excavator_sim/slew_torque'] == 50
    # one batch per publication period holding that period's commands
    assert counts['/excavator_sim/recorder/applied_commands'] == 50
    assert counts['/excavator_sim/recorder/command_events'] == 50
    rec = bag.load(out)
    assert len(rec.applied_step) == 50
    np.testing.assert_array_equal(rec.commands['cylinder_forces'].values, rec.applied_cylinder_forces_n)
    np.testing.assert_array_equal(rec.commands['slew_torque'].values, rec.applied_slew_torque_nm)
    np.testing.assert_array_equal(rec.commands['cylinder_forces'].effective_step, np.arange(0, 200, 4))
    assert rec.info['scenario'] == 'digging_cycle' and rec.info['model_yaml']
    q_ref = np.array([digging_cycle_reference()(t)[0] for t in rec.time_s])
    assert np.max(np.abs(rec.q - q_ref)) < 0.02           # the control law tracks the paper's motion
    assert bag.replay(out).state_deviation <= 1e-12


def test_simulate_digging_cycle_follows_the_paper(tmp_path):
    out = simulate('digging_cycle', tmp_path / 'full.mcap', progress=False)
    rec = bag.load(out)
    assert rec.time_s[-1] == pytest.approx(4.0)
    q_ref = np.array([digging_cycle_reference()(t)[0] for t in rec.time_s])
    assert np.max(np.abs(rec.q - q_ref)) < 0.02
    assert rec.q[-1, 3] == pytest.approx(0.1744 * 27 - 0.7848 * 9, abs=1e-3)


def test_simulate_digging_in_soil_records_terrain_and_payload(tmp_path):
    out = simulate('digging_cycle_soil', tmp_path / 'soil.mcap', progress=False)
    rec = bag.load(out)
    np.testing.assert_array_equal(rec.terrain_time_s, [0.0, 1.0, 2.0, 3.0, 4.0])      # terrain_period_s 1 s
    assert rec.terrain_points_m[0].shape[1] == 3 and len(rec.terrain_points_m[0]) > 100
    assert not np.array_equal(rec.terrain_points_m[0], rec.terrain_points_m[-1])     # the bucket cut it
    assert rec.payload_mass_kg[0] == 0.0 and rec.payload_mass_kg.max() > 100.0
    assert np.abs(rec.tip_force_n).max() > 1e3 and rec.cutting_depth_m.max() > 0.0
    assert rec.info['soil']['resistance'] == 'fee' and rec.info['soil']['terrain']['height_m'] == -2.2
    result = bag.replay(out)
    assert result.state_deviation <= 1e-12 and result.deviation['payload_mass_kg'] <= 1e-12


def test_simulate_deformable_replays_exactly(tmp_path):
    out = simulate('digging_cycle_deformable', tmp_path / 'def.mcap', progress=False, duration_s=0.1)
    rec = bag.load(out)
    assert rec.info['foundation'] == 'deformable' and len(rec.info['initial_q']) == 10
    # the chassis moves on its bed under the digging load (2.9 um in z, 7.9 um in x over these 0.1 s; at rest
    # it already sits 1.45 mm down, which the check before this one let pass as motion)
    assert np.ptp(rec.base_position_m[:, 2]) > 1e-6 and np.ptp(rec.base_position_m[:, 0]) > 1e-6
    assert bag.replay(out).state_deviation <= 1e-12


def test_cli_subcommands(varying, tmp_path, capsys):
    path = str(varying[0])
    assert cli.main(['bag', 'info', path]) == 0
    assert '/joint_states' in capsys.readouterr().out
    assert cli.main(['bag', 'export', path, '--csv', str(tmp_path / 'c')]) == 0
    assert (tmp_path / 'c' / 'joint_states.csv').is_file()
    assert cli.main(['bag', 'replay', path]) == 0
    assert 'largest |deviation|' in capsys.readouterr().out
    out = tmp_path / 'sim.mcap'
    assert cli.main(['simulate', '--scenario', 'digging_cycle', '--out', str(out), '--duration', '0.05',
                     '--no-progress']) == 0
    assert bag.info(out).message_count > 0
    assert cli.main(['bag', 'info', str(tmp_path / 'missing.mcap')]) == 2
    assert 'no such file' in capsys.readouterr().err


def test_commands_serialized_by_rclpy_read_back(tmp_path, model):
    """Raw command bytes as the node gets them from rclpy (an empty layout may end in junk bytes)."""
    pytest.importorskip('rclpy')
    from rclpy.serialization import serialize_message
    from std_msgs.msg import Float64, Float64MultiArray
    path = tmp_path / 'raw.mcap'
    sent = [[1e5 + i, 2e4 * i, -3e3] for i in range(20)]
    with Recorder(path, model=model) as rec:
        for i, f in enumerate(sent):
            rec.record_command('cylinder_forces', 'std_msgs/msg/Float64MultiArray',
                               serialize_message(Float64MultiArray(data=f)), receive_time_ns=i * 10**6,
                               effective_step=i if i % 3 else None, receive_wall_time_ns=i, note='x' * (i % 3 == 0))
            rec.record_command('slew_torque', 'std_msgs/msg/Float64', serialize_message(Float64(data=float(i))),
                               receive_time_ns=i * 10**6, effective_step=i)
    r = bag.load(path)
    np.testing.assert_array_equal(r.commands['cylinder_forces'].values, sent)
    np.testing.assert_array_equal(r.commands['slew_torque'].values, np.arange(20.0))
    np.testing.assert_array_equal(r.commands['cylinder_forces'].effective_step,
                                  [i if i % 3 else -1 for i in range(20)])
    np.testing.assert_array_equal(r.commands['cylinder_forces'].accepted, [bool(i % 3) for i in range(20)])
    rows = bag.export_csv(path, tmp_path / 'csv')
    assert any(p.name == 'excavator_sim__cylinder_forces.csv' for p in rows)


def test_valve_commands_load_in_the_joints_order_from_either_format_version(tmp_path, model):
    """Format version 1 wrote ~/valve_commands as boom, arm, bucket, slew; version 2 as slew, boom, arm,
    bucket (the joints'). bag.load gives both in the joints' order."""
    import json

    from excavator_dynamics.recording.recorder import typestore
    ts = typestore()
    f64ma = ts.types['std_msgs/msg/Float64MultiArray']
    layout = ts.types['std_msgs/msg/MultiArrayLayout'](dim=[], data_offset=0)
    joints_order = np.array([[0.1, 0.2, 0.3, 0.4], [-0.5, 0.6, -0.7, 0.8]])   # slew, boom, arm, bucket
    for version, rows in ((1, joints_order[:, [1, 2, 3, 0]]), (2, joints_order)):
        path = tmp_path / f'v{version}.mcap'
        info = {'format_version': json.dumps(version)} if version == 1 else None
        with Recorder(path, model=model, info=info) as rec:
            for i, row in enumerate(rows):
                msg = f64ma(layout=layout, data=row.copy())
                rec.record_command('valve_commands', 'std_msgs/msg/Float64MultiArray',
                                   bytes(ts.serialize_cdr(msg, 'std_msgs/msg/Float64MultiArray')),
                                   receive_time_ns=i * 10**6, effective_step=i)
        r = bag.load(path)
        assert r.info['format_version'] == version
        np.testing.assert_array_equal(r.commands['valve_commands'].values, joints_order)


def test_lenient_decoding_of_rclpy_trailing_bytes():
    """rclpy ends an all-empty JointState with 8 stray bytes that rosbags rejects; the bag tools decode it."""
    pytest.importorskip('rclpy')
    from rclpy.serialization import serialize_message
    from sensor_msgs.msg import JointState

    from excavator_dynamics.recording.recorder import typestore
    data = serialize_message(JointState())
    with pytest.raises(Exception, match='size mismatch'):
        typestore().deserialize_cdr(data, 'sensor_msgs/msg/JointState')
    msg = deserialize(typestore(), data, 'sensor_msgs/msg/JointState')
    assert msg.name == [] and len(msg.position) == 0


# ------------------------------------------------------------------ node -> MCAP (needs rclpy and the node)
def _stamp(m) -> int:
    return ns_from_stamp(m.header.stamp)


def test_record_node(tmp_path, model):
    """The node's recorder hook: what the probe received equals what bag.load reads back, topic by topic."""
    pytest.importorskip('rclpy')
    from excavator_dynamics import testing
    path = tmp_path / 'node.mcap'
    rec = Recorder(path, model=model)
    with testing.SimHarness({'publish_rate_hz': 250.0}, recorder=rec) as h:     # the harness's domain
        rec.set_run_info(scenario_run_info(h.node.simulator, h.node.model, scenario='node', publish_rate_hz=250.0,
                                           soil=h.node.simulator.soil.config))   # the bucket reaches the soil
        h.step(40)
        h.command(cylinder_forces_n=[2.0e5, 5.0e4, 1.0e4], slew_torque_nm=1.0e3)
        h.step(200)
        h.command(cylinder_forces_n=[1.0e5, 8.0e4, 2.0e4], slew_torque_nm=-2.0e3)
        h.step(200)
        received = {key: list(h.messages(key)) for key in ('joint_states', 'cylinder_states', 'base_odom',
                                                           'bucket_tip_wrench', 'bucket_tip_pose', 'clock',
                                                           'payload_mass', 'cutting_depth')}
    rec.close()
    r = bag.load(path)
    assert r.info['scenario'] == 'node' and len(r) >= 110          # steps 0, 4, ..., 440
    assert len(received['joint_states']) >= 100
    row = {int(t): i for i, t in enumerate(r.time_ns)}

    def rows(key):
        return [row[_stamp(m)] for m in received[key]]

    js = received['joint_states']
    idx = rows('joint_states')
    np.testing.assert_array_equal(r.q[idx], [m.position for m in js])
    np.testing.assert_array_equal(r.qd[idx], [m.velocity for m in js])
    np.testing.assert_array_equal(r.effort[idx], [m.effort for m in js])
    cs = received['cylinder_states']
    idx = rows('cylinder_states')
    np.testing.assert_array_equal(r.cylinder_s_m[idx], [m.position for m in cs])
    np.testing.assert_array_equal(r.cylinder_force_n[idx], [m.effort for m in cs])
    od = received['base_odom']
    idx = rows('base_odom')
    np.testing.assert_array_equal(r.base_position_m[idx], [[m.pose.pose.position.x, m.pose.pose.position.y,
                                                            m.pose.pose.position.z] for m in od])
    np.testing.assert_array_equal(r.base_orientation_xyzw[idx],
                                  [[m.pose.pose.orientation.x, m.pose.pose.orientation.y,
                                    m.pose.pose.orientation.z, m.pose.pose.orientation.w] for m in od])
    tw = received['bucket_tip_wrench']
    np.testing.assert_array_equal(r.tip_force_n[rows('bucket_tip_wrench')],
                                  [[m.wrench.force.x, m.wrench.force.y, m.wrench.force.z] for m in tw])
    tp = received['bucket_tip_pose']
    np.testing.assert_array_equal(r.tip_position_m[rows('bucket_tip_pose')],
                                  [[m.pose.position.x, m.pose.position.y, m.pose.position.z] for m in tp])
    clock = {ns_from_stamp(m.clock) for m in received['clock']}
    assert clock <= set(row)
    for key, attr in (('payload_mass', 'payload_mass_kg'), ('cutting_depth', 'cutting_depth_m')):
        got = np.array([m.data for m in received[key]])         # no stamp: the probe saw a run of them
        recorded = getattr(r, attr)                             # (its last may still be in flight)
        assert len(got) >= 50 and any(np.array_equal(recorded[i:i + len(got)], got)
                                      for i in range(len(recorded) - len(got) + 1)), key
    # the commands moved the machine: the comparison is not of constants
    assert np.ptp(r.q[:, 1]) > 1e-5 and len(set(r.cylinder_force_n[:, 0])) >= 3
    # commands as received, with the step they took effect at; and the node's recording replays exactly
    cyl = r.commands['cylinder_forces']
    np.testing.assert_array_equal(cyl.values, [[2.0e5, 5.0e4, 1.0e4], [1.0e5, 8.0e4, 2.0e4]])
    np.testing.assert_array_equal(cyl.effective_step, [40, 240])
    assert bag.replay(path).state_deviation <= 1e-12


def test_record_node_in_real_time_replays_exactly(tmp_path, model):
    """The node running on the wall clock, commands arriving whenever they do: replay is still exact."""
    pytest.importorskip('rclpy')
    from excavator_dynamics import testing
    path = tmp_path / 'rt_node.mcap'
    rec = Recorder(path, model=model)
    rng = np.random.default_rng(11)
    with testing.SimHarness({'publish_rate_hz': 250.0, 'real_time_factor': 1.0}, paused=False, recorder=rec) as h:
        rec.set_run_info(scenario_run_info(h.node.simulator, h.node.model, scenario='rt', publish_rate_hz=250.0,
                                           soil=h.node.simulator.soil.config))
        base = np.array([2.0e5, 5.0e4, 1.0e4])
        for _ in range(8):
            time.sleep(float(rng.uniform(0.02, 0.08)))
            h.command(cylinder_forces_n=base * rng.uniform(0.9, 1.1, 3), slew_torque_nm=float(rng.normal(0, 2e3)))
        time.sleep(0.05)
    rec.close()
    r = bag.load(path)
    assert len(r) > 50 and (r.commands['cylinder_forces'].effective_step >= 0).sum() >= 1
    result = bag.replay(path)
    assert result.state_deviation <= 1e-12, str(result)


def test_simulate_and_the_node_write_the_same_contents(tmp_path, model):
    """The digging cycle offline (simulate) and on the node (the same control law, commands over ROS, the
    node stepped in lockstep): the same messages on every state topic, the same commands."""
    pytest.importorskip('rclpy')
    from excavator_dynamics import testing
    duration_s = 0.12
    offline = simulate('digging_cycle', tmp_path / 'offline.mcap', progress=False, duration_s=duration_s)
    sc = get_scenario('digging_cycle')
    gains = pd_gains(model, sc.reference, frequency_hz=sc.frequency_hz, damping_ratio=sc.damping_ratio)
    path = tmp_path / 'node.mcap'
    rec = Recorder(path, model=model)
    start = [float(c[0]) for c in sc.reference.coefficients]         # the reference's start pose
    with testing.SimHarness({'publish_rate_hz': 250.0, 'initial_joint_positions': start, 'soil_resistance': 'none'},
                            recorder=rec) as h:
        sim = h.node.simulator
        for _ in range(round(duration_s * 250)):
            slew, cyl = feedforward_pd(model, sim.time_s, sim.q, sim.qd, reference=sc.reference, gains=gains)
            h.command(cylinder_forces_n=cyl, slew_torque_nm=slew)
            h.step(4)
    rec.close()
    a, b = bag.load(offline), bag.load(path)
    np.testing.assert_array_equal(a.time_ns, b.time_ns)
    for attr in FIELDS:
        np.testing.assert_array_equal(getattr(a, attr), getattr(b, attr), err_msg=attr)
    np.testing.assert_array_equal(a.commands['cylinder_forces'].values, b.commands['cylinder_forces'].values)
    np.testing.assert_array_equal(a.commands['slew_torque'].values, b.commands['slew_torque'].values)
    np.testing.assert_array_equal(a.commands['cylinder_forces'].effective_step,
                                  b.commands['cylinder_forces'].effective_step)
    # byte for byte on the published topics (the node's first hold command is the only extra applied one)
    ra, rb = read(offline), read(path)
    for topic in ('/joint_states', '/excavator_sim/cylinder_states', '/excavator_sim/base_odom', '/tf', '/clock',
                  '/excavator_sim/bucket_tip_pose', '/excavator_sim/bucket_tip_wrench', '/robot_description'):
        assert [bytes(x) for x in ra.topics[topic].data] == [bytes(x) for x in rb.topics[topic].data], topic


def test_recordings_from_before_the_cylinder_rename_still_load_and_replay(tmp_path):
    class BeforeTheRename(ExcavatorModel):
        cylinder_names = ('boom', 'arm', 'bucket')     # what ~/cylinder_states carried before the rename

    old = BeforeTheRename(load_model().params)
    path = tmp_path / 'old_names.mcap'
    snaps = record_varying_commands(path, old, steps=200)
    rec = bag.load(path)
    assert rec.cylinder_names == ('boom', 'arm', 'bucket')
    np.testing.assert_array_equal(rec.cylinder_force_n, [s.cylinder_forces_n for s in snaps])
    assert bag.replay(path).state_deviation <= 1e-12
