"""The node's sensors (`sensors: true`, docs/sensors.md): the topics at their rates and stamps, frames in
the URDF, the run-time fix status, the recording and bag.load; off by default."""
from __future__ import annotations

import xml.etree.ElementTree as ET

import numpy as np
import pytest

from excavator_dynamics import bag, cli
from excavator_dynamics.testing import SimHarness

pytest.importorskip('pyproj')
IMUS = ('imu_platform', 'imu_boom', 'imu_arm', 'imu_bucket')


def _ns(stamp) -> int:
    return stamp.sec * 1_000_000_000 + stamp.nanosec


def test_the_sensor_topics_rates_stamps_frames_and_fix_status(tmp_path):
    path = tmp_path / 'sensors.mcap'
    with SimHarness({'sensors': True, 'record_path': str(path)}) as h:
        h.step(1000)                                    # 1 s: 100 IMU samples, 10 GNSS
        h.wait_for(lambda: all(len(h.messages(k)) >= 99 for k in IMUS) and len(h.messages('gnss_heading')) >= 9
                   and h.latest('robot_description') is not None)
        urdf = ET.fromstring(h.latest('robot_description').data)
        fixed = {j.find('child').get('link'): j.find('parent').get('link') for j in urdf.iter('joint')
                 if j.get('type') == 'fixed'}
        for key in IMUS:
            msgs = h.messages(key)
            stamps = np.array([_ns(m.header.stamp) for m in msgs])
            assert np.all(np.diff(stamps) == 10_000_000)
            m = msgs[-1]
            assert m.orientation_covariance[0] == -1.0
            assert fixed[m.header.frame_id] == key[4:]   # imu_<body>, a fixed frame on its body's link
            f = np.array([m.linear_acceleration.x, m.linear_acceleration.y, m.linear_acceleration.z])
            assert abs(np.linalg.norm(f) - 9.81) < 0.2   # held at rest: gravity, through the errors
        fix = h.messages('gnss_antenna1')[-1]
        assert fix.status.status == 2 and fixed[fix.header.frame_id] == 'platform'
        assert abs(fix.latitude - 47.3769) < 1e-3 and fix.position_covariance[0] == pytest.approx(1e-4)
        assert np.all(np.diff([_ns(m.header.stamp) for m in h.messages('gnss_antenna2')]) == 100_000_000)
        heading = h.messages('gnss_heading')[-1]
        assert heading.angular_velocity_covariance[0] == -1.0 and abs(2 * np.arctan2(heading.orientation.z,
                                                                                    heading.orientation.w)) < 0.05
        h.set_parameters(gnss_fix_status='float')
        h.step(200)
        h.wait_for(lambda: h.messages('gnss_antenna1')[-1].position_covariance[0] == pytest.approx(0.09))
        h.set_parameters(gnss_fix_status='none')
        h.step(200)
        h.wait_for(lambda: h.messages('gnss_antenna1')[-1].status.status == -1)
        n_imu = len(h.messages('imu_boom'))
        h.node.stop_recording()
    rec = bag.load(path)
    imu = rec.sensors['imu_boom']
    assert imu['linear_acceleration_m_s2'].shape == (n_imu, 3)
    assert np.all(np.diff(imu['time_ns']) == 10_000_000)
    np.testing.assert_allclose(np.linalg.norm(imu['linear_acceleration_m_s2'], axis=1), 9.81, atol=0.2)
    fix = rec.sensors['gnss_antenna1']
    assert list(np.unique(fix['status'])) == [-1, 2] and fix['latitude_deg'].shape == fix['time_s'].shape
    assert len(rec.sensors['gnss_heading']['yaw_rad']) < len(fix['status'])     # none: no heading


def test_sensors_are_off_by_default():
    with SimHarness({}) as h:
        assert not any(k.startswith(('imu_', 'gnss_', 'sensor_')) for k in h.node.publication.publishers)
        assert h.node.sensors is None and h.node.urdf == h.node.model.to_urdf()     # the URDF as before


def test_the_hydraulic_transducers():
    with SimHarness({'sensors': True, 'actuation': 'hydraulic'}) as h:
        h.step(100)
        h.wait_for(lambda: len(h.messages('sensor_chamber_pressures')) >= 9)
        m = h.messages('sensor_chamber_pressures')[-1]
        assert len(m.position) == 8 and m.name[2] == 'boom_cylinder_a'
        truth = h.latest('cylinder_pressures').position
        resolution = 4.0e7 / 4096
        assert np.all(np.abs(np.array(m.position) - np.clip(truth, 0, 4e7)) < 6 * 2.0e4 + resolution)
        assert h.messages('sensor_pump_pressure')[-1].fluid_pressure >= 0.0


def _sensor_run(path, *, start_at: int = 0) -> str:
    """A lock-step run with sensors and commands, ``gnss_fix_status`` changed three times (once at a GNSS
    sample step, 100 steps apart), recorded from step ``start_at`` (mid-run: samples taken before it are
    released inside the recording)."""
    parameters = {'sensors': True}
    if not start_at:
        parameters['record_path'] = str(path)
    with SimHarness(parameters) as h:
        if start_at:
            h.step(start_at)
            path = h.node.start_recording(str(path))
        h.step(150)
        h.command(cylinder_forces_n=[2.0e5, 5.0e4, 1.0e4], slew_torque_nm=1.0e3)
        h.step(150)
        h.set_parameters(gnss_fix_status='float')
        h.step(237)
        h.command(cylinder_forces_n=[1.0e5, 8.0e4, 2.0e4], slew_torque_nm=-2.0e3)
        h.set_parameters(gnss_fix_status='none')
        h.step(263)                                     # onto a GNSS sample step: the change comes after it
        h.set_parameters(gnss_fix_status='fix')
        h.step(200)
        h.node.stop_recording()
    return str(path)


def _sensor_payloads(path) -> dict[str, list[bytes]]:
    from excavator_dynamics.recording.reader import read
    raw = read(path)
    return {name: [bytes(d) for d in t.data] for name, t in raw.topics.items() if '/sensors/' in name}


def _with_run_info(src, dst, change, *, drop: str = '') -> None:
    """``src`` rewritten to ``dst`` with its run information changed by ``change(info)`` (decoded values),
    without the topics whose name ends with ``drop``."""
    import json
    from pathlib import Path

    from mcap.writer import Writer

    from excavator_dynamics.recording.reader import read_streaming
    from excavator_dynamics.recording.recorder import RUN_INFO_NAME, typestore
    raw = read_streaming(Path(src), None)
    info = {k: json.loads(v) for k, v in raw.metadata[RUN_INFO_NAME].items()}
    change(info)
    ts = typestore()
    with open(dst, 'wb') as f:
        w = Writer(f)
        w.start(profile='ros2', library='test')
        w.add_metadata(RUN_INFO_NAME, {k: json.dumps(v) for k, v in info.items()})
        schemas, chans = {}, {}
        for topic, msgtype in raw.channels.items():
            if drop and topic.endswith(drop):
                continue
            if msgtype not in schemas:
                schemas[msgtype] = w.register_schema(msgtype, 'ros2msg', ts.generate_msgdef(msgtype, ros_version=2)[0]
                                                     .encode())
            chans[topic] = w.register_channel(topic, 'cdr', schemas[msgtype], {'offered_qos_profiles': ''})
        rows = sorted((t_ns, topic, data) for topic, t in raw.topics.items()
                      for t_ns, data in zip(t.log_time_ns, t.data, strict=True) if topic in chans)
        for t_ns, topic, data in rows:
            w.add_message(chans[topic], log_time=t_ns, data=bytes(data), publish_time=t_ns)
        w.finish()


def test_replay_redraws_the_sensor_streams_exactly_and_the_same_seed_gives_the_same_bytes(tmp_path):
    a = _sensor_run(tmp_path / 'a.mcap')
    b = _sensor_run(tmp_path / 'b.mcap')
    pa, pb = _sensor_payloads(a), _sensor_payloads(b)
    assert len(pa) == 7 and all(len(v) >= 6 for v in pa.values())    # 4 IMUs, 2 fixes, the heading
    assert pa == pb                                                  # the same seed, the same bytes
    rec = bag.load(a)
    assert [e['gnss_fix_status'] for e in rec.sensor_events] == ['float', 'none', 'fix']
    assert [e['step'] for e in rec.sensor_events] == [300, 537, 800]
    status = rec.sensors['gnss_antenna1']['status']
    assert list(status) == [2] * 5 + [-1] * 3 + [2]                 # none from 600 to 800
    result = bag.replay(a)
    assert result.state_deviation <= 1e-12
    assert set(result.sensor_deviation) == set(rec.info['sensor_topics'])
    assert result.sensor_deviation == dict.fromkeys(result.sensor_deviation, 0.0), str(result)
    assert result.sensor_samples['imu_boom'] == len(rec.sensors['imu_boom']['time_ns'])
    assert result.sensor_samples['gnss_antenna1'] == len(status) and not any(result.sensor_missing.values())
    # the check can fail: another seed (the turn-on biases, scale factors, misalignments of the IMUs), another
    # random state (the GNSS noise), the fix status's changes not recorded
    for name, change, drop in (('seed', lambda i: i['sensors'].update(seed=1), ''),
                               ('state', lambda i: i['initial_sensor_state']['gnss']['rng']['state'].update(state=1),
                                ''),
                               ('events', lambda i: None, '/recorder/sensor_events')):
        _with_run_info(a, tmp_path / f'{name}.mcap', change, drop=drop)
        r = bag.replay(tmp_path / f'{name}.mcap')
        assert r.state_deviation <= 1e-12
        if name == 'seed':
            assert min(r.sensor_deviation[k] for k in IMUS) > 0.0
        else:
            assert r.sensor_deviation['gnss_antenna1'] > 0.0 and r.sensor_deviation['gnss_heading'] > 0.0
            assert max(r.sensor_deviation[k] for k in IMUS) == 0.0
    assert cli.main(['bag', 'replay', a]) == 0 and cli.main(['bag', 'replay', str(tmp_path / 'seed.mcap')]) == 1


def test_replay_of_a_sensor_recording_started_mid_run(tmp_path):
    """Samples taken before the recording started and released inside it are in the file, not compared; the
    comparison starts with the first sample after the start and is exact."""
    path = _sensor_run(tmp_path / 'mid.mcap', start_at=205)   # the GNSS sample of step 200 leaves at 252
    rec = bag.load(path)
    assert rec.info['initial_sensor_step'] == 205
    assert rec.sensors['gnss_antenna1']['time_ns'][0] == 200_000_000       # taken before the start
    result = bag.replay(path)
    assert result.state_deviation <= 1e-12 and result.sensor_skipped >= 3   # 2 fixes and the heading
    assert result.sensor_deviation == dict.fromkeys(result.sensor_deviation, 0.0), str(result)
    assert result.sensor_samples['gnss_antenna1'] == len(rec.sensors['gnss_antenna1']['time_ns']) - 1


def test_a_recorder_handed_to_the_node_records_the_run_and_its_start_and_replays_exactly(tmp_path):
    """A Recorder given to the node (not record_path or ~/record): the node writes the run's description and
    the state it starts from, the sensors' random state included, so that its sensor streams are re-drawn
    exactly (before: no initial_sensor_state, no sensors section: the sensors were not replayed)."""
    from excavator_dynamics.dynamics.model import load_model
    from excavator_dynamics.recording.recorder import Recorder
    path = tmp_path / 'handed.mcap'
    recorder = Recorder(path, model=load_model())
    with SimHarness({'sensors': True, 'publish_rate_hz': 250.0}, recorder=recorder) as h:
        h.step(60)
        h.command(cylinder_forces_n=[2.0e5, -1.5e4, 3e3], slew_torque_nm=500.0)
        h.step(300)
    recorder.close()
    rec = bag.load(path)
    assert 'initial_sensor_state' in rec.info and set(rec.info['sensor_topics']) >= set(IMUS)
    result = bag.replay(path)
    assert result.state_deviation <= 1e-12
    assert set(result.sensor_deviation) == set(rec.info['sensor_topics'])
    assert result.sensor_deviation == dict.fromkeys(result.sensor_deviation, 0.0), str(result)
    assert result.sensor_samples['imu_boom'] >= 30


def test_replay_of_the_hydraulic_transducers(tmp_path):
    path = tmp_path / 'hydraulic.mcap'
    with SimHarness({'sensors': True, 'actuation': 'hydraulic', 'record_path': str(path)}) as h:
        h.step(100)
        h.command(valve_commands=[0.1, 0.3, -0.2, 0.1])
        h.step(300)
        h.set_parameters(gnss_fix_status='float')
        h.step(200)
        h.node.stop_recording()
    result = bag.replay(path)
    assert result.state_deviation <= 1e-12 and result.sensor_samples['sensor_chamber_pressures'] >= 50
    assert {'sensor_chamber_pressures', 'sensor_pump_pressure'} <= set(result.sensor_deviation)
    assert result.sensor_deviation == dict.fromkeys(result.sensor_deviation, 0.0), str(result)


def test_the_sensor_topics_go_out_and_into_the_recording_as_rosbags_cdr_of_their_messages(tmp_path):
    """The node publishes each sensor sample's CDR straight from a template (no message object; the IMUs' from
    their compiled call, through rcl): the bytes a raw subscriber receives are rosbags' serialization of the
    message msg_conversions.sensors builds for the same sample (every kind: IMU, fix, heading, chamber
    pressures, pump pressure; with and without a fix), and the recording holds those bytes, which rosbags
    reads back."""
    import threading

    from rclpy.serialization import serialize_message

    import msg_conversions.sensors as mcs
    from excavator_dynamics.recording import topics as tp
    from excavator_dynamics.recording.messages import deserialize, typestore
    from excavator_dynamics.recording.reader import read
    from excavator_dynamics.ros.publication import topic_qos, topic_type
    ts = typestore()
    path = tmp_path / 'raw.mcap'
    with SimHarness({'sensors': True, 'actuation': 'hydraulic', 'record_path': str(path)}) as h:
        pub = h.node.publication
        keys = h.node.sensors.keys
        assert {'sensor_chamber_pressures', 'sensor_pump_pressure', 'gnss_heading', *IMUS} <= set(keys)
        received: dict[str, list[bytes]] = {k: [] for k in keys}
        lock = threading.Lock()

        def on_raw(key):
            def cb(data):
                with lock:
                    received[key].append(bytes(data))
            return cb
        for key in keys:
            qos = topic_qos(key)
            qos.depth = 1000
            h.probe.create_subscription(topic_type(key), pub.publishers[key].topic_name, on_raw(key), qos, raw=True)
        h.wait_for(lambda: all(pub.publishers[k].get_subscription_count() >= 2 for k in keys))
        released: list = []
        publish = pub.sensors

        imu_published: list[bool] = []          # each IMU sample time: sent by its compiled call (through rcl)

        def capture(groups, sent=None):
            released.extend(s for samples in groups for s in samples)
            imu_published.extend(samples.published for samples in groups if type(samples).__name__ == 'ImuSamples')
            publish(groups, sent)
        pub.sensors = capture
        h.step(300)
        h.set_parameters(gnss_fix_status='none')
        h.step(200)
        want = {k: sum(s.key == k for s in released) for k in keys}
        h.wait_for(lambda: all(len(received[k]) == want[k] for k in keys))
        h.node.stop_recording()
    assert min(want.values()) >= 3 and sum(type(s).__name__ == 'FixSample' and s.status < 0 for s in released) >= 2
    # all but the first (which teaches the IMU array its messages) and one computed ahead at the fix status's
    # change went out from the IMUs' compiled call; their bytes are checked below with the others
    assert len(imu_published) >= 45 and imu_published.count(False) <= 2, imu_published
    for key in keys:
        msgtype = tp.BY_KEY[key].msgtype
        samples = [s for s in released if s.key == key]
        for sample, data in zip(samples, received[key], strict=True):
            reference = ts.serialize_cdr(deserialize(ts, serialize_message(mcs.sensor_msg(sample)), msgtype), msgtype)
            assert data == bytes(reference), (key, sample)
    recorded = {name: t for name, t in read(path).topics.items() if '/sensors/' in name}
    by_key = {tp.resolve(tp.BY_KEY[k].name, node_name=tp.NODE_NAME, namespace='/'): k for k in keys}
    assert set(recorded) == set(by_key)
    for name, t in recorded.items():
        key = by_key[name]
        datas = [bytes(d) for d in t.data]
        assert datas == received[key][-len(datas):] and len(datas) >= want[key] - 2     # as published
        for data in datas:
            msg = ts.deserialize_cdr(data, t.msgtype)
            assert bytes(ts.serialize_cdr(msg, t.msgtype)) == data
