"""What the ``excavator_sim`` node publishes, built from :mod:`excavator_dynamics.recording.topics`.

One :class:`StatePublication` per node: a publisher per published topic (QoS from the topic table), and
one call per publication that sends every state topic of one
:class:`~excavator_dynamics.sim.simulator.Snapshot` with the same stamp.

The state topics go out as pre-serialized CDR (``Publisher.publish`` takes bytes): the recorder's
self-checked encoder (:mod:`excavator_dynamics.recording.cdr`, which checks every topic's patched
bytes against rosbags' own serialization) patches the numbers of each snapshot into the bytes of the
first, which costs less than half of filling and publishing the message objects. Its messages carry the
default frame ids; with other ``*_frame_id`` parameters (or a topic the encoder could not learn) the node
fills and publishes message objects instead.

The sensor topics go out as the bytes their sources wrote (:meth:`StatePublication.sensors`); the IMUs'
from the compiled call that measures them, through rcl's C function (:func:`rcl_publish_serialized_address`,
what rclpy's ``publish_raw`` calls), with no Python between the four publishes (docs/performance.md).
"""
from __future__ import annotations

import ctypes
import functools
from collections.abc import Callable
from typing import Any

import numpy as np
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy

import msg_conversions as mc
from excavator_dynamics.conventions import CHAMBER_NAMES
from excavator_dynamics.recording import topics as tp
from excavator_dynamics.recording.cdr import SensorEncoder, SnapshotEncoder
from excavator_dynamics.recording.messages import MessageFactory, typestore
from excavator_dynamics.sim.simulator import Snapshot

#: The frame ids the recorder's encoder writes (its message factory's): the CDR path needs these.
ENCODER_FRAMES = {'odom_frame_id': 'odom', 'base_frame_id': 'base_link', 'tip_frame_id': 'bucket_tip'}
STATE_KEYS = ('joint_states', 'clock', 'cylinder_states', 'base_odom', 'bucket_tip_wrench', 'bucket_tip_pose',
              'payload_mass', 'cutting_depth')


def _qos(topic: tp.Topic) -> QoSProfile:
    return QoSProfile(
        depth=topic.depth,
        reliability=(ReliabilityPolicy.RELIABLE if topic.reliability is tp.Reliability.RELIABLE
                     else ReliabilityPolicy.BEST_EFFORT),
        durability=(DurabilityPolicy.TRANSIENT_LOCAL if topic.durability is tp.Durability.TRANSIENT_LOCAL
                    else DurabilityPolicy.VOLATILE),
    )


def _msg_class(msgtype: str) -> type:
    pkg, _, name = msgtype.split('/')
    module = __import__(f'{pkg}.msg', fromlist=[name])
    return getattr(module, name)


@functools.cache
def rcl_publish_serialized_address() -> int:
    """The address of rcl's ``rcl_publish_serialized_message`` in this process: the librcl that rclpy loaded
    (its path from /proc/self/maps; else the loader's search for librcl.so, as a colcon workspace sets it)."""
    try:
        with open('/proc/self/maps') as maps:
            path = next((line.split()[-1] for line in maps if line.rstrip().endswith('/librcl.so')), 'librcl.so')
    except OSError:
        path = 'librcl.so'
    try:
        function = ctypes.CDLL(path).rcl_publish_serialized_message
    except (OSError, AttributeError) as exc:
        raise RuntimeError(f'sensors: cannot find rcl_publish_serialized_message in {path} ({exc}): the IMUs '
                           'publish through it') from exc
    address = ctypes.cast(function, ctypes.c_void_p).value
    assert address is not None
    return address


def topic_qos(key: str) -> QoSProfile:
    """Return the QoS profile of a topic of :mod:`excavator_dynamics.recording.topics` by key."""
    return _qos(tp.BY_KEY[key])


def topic_type(key: str) -> type:
    """Return the message class of a topic of :mod:`excavator_dynamics.recording.topics` by key."""
    return _msg_class(tp.BY_KEY[key].msgtype)


class StatePublication:
    """The node's publishers and the messages they send.

    Args:
        node: the node that owns the publishers.
        joint_names, cylinder_names: the names in ``joint_states`` and ``~/cylinder_states``.
        frames: ``odom_frame_id``, ``base_frame_id``, ``tip_frame_id`` (a dict the node keeps current).
        terrain: publish ``~/terrain`` (there is a soil model).
        clock_topic: where the sim clock goes (the ``clock_topic`` parameter; '' for no clock).
        actuation: ``hydraulic`` adds the circuit's topics (``~/cylinder_pressures``, ``~/pump_pressure``,
            ``~/pump_flow``), published with every state.
    """

    def __init__(self, node: Node, *, joint_names: tuple[str, ...], cylinder_names: tuple[str, ...],
                 frames: dict[str, str], terrain: bool, clock_topic: str = '/clock',
                 actuation: str = 'force') -> None:
        self.publishers: dict[str, Any] = {}
        self.hydraulic = actuation == 'hydraulic'
        for topic in tp.of_actuation(actuation):
            name = clock_topic if topic.key == 'clock' else topic.name
            if topic.direction is tp.Direction.PUBLISHED and name and (topic.key != 'terrain' or terrain):
                self.publishers[topic.key] = node.create_publisher(_msg_class(topic.msgtype), name, _qos(topic))
        self.joint_names, self.cylinder_names, self.frames = joint_names, cylinder_names, frames
        #: the number of :meth:`state` calls: each topic of :attr:`state_keys` is published once in each, so
        #: this is also the publication sequence number (from 1) of each one's last message
        self.count = 0
        #: the topics :meth:`state` publishes, each once per call: STATE_KEYS and the actuation's own ones
        circuit = tuple(t.key for t in tp.TOPICS if t.actuation == 'hydraulic')
        self.state_keys = tuple(key for key in (*STATE_KEYS, *circuit) if key in self.publishers)
        self._js = topic_type('joint_states')()
        self._cs = topic_type('cylinder_states')()
        self._odom = topic_type('base_odom')()
        self._wrench = topic_type('bucket_tip_wrench')()
        self._pose = topic_type('bucket_tip_pose')()
        self._clock = topic_type('clock')()
        self._payload = topic_type('payload_mass')()
        self._depth = topic_type('cutting_depth')()
        self._rtf = topic_type('real_time_factor')()
        self._pressures = topic_type('cylinder_pressures')()
        self._pump_p = topic_type('pump_pressure')()
        self._pump_q = topic_type('pump_flow')()
        ts = typestore()
        #: the CDR encoder of the state topics (a recorder takes each snapshot's numbers from it: recording_hooks)
        self.encoder = SnapshotEncoder(ts, MessageFactory(ts, joint_names, cylinder_names), None)
        #: the sensor topics' CDR encoder (:meth:`sensors`), and each sensor publisher's publish_raw by key
        self.sensor_encoder = SensorEncoder(ts)
        self._sensor_raw: dict[str, Callable[[bytes], None]] = {}
        self._msgtypes = {key: tp.BY_KEY[key].msgtype for key in STATE_KEYS}
        #: (index in the encoder's output, the publisher's own publish_raw) per published state topic, in
        #: STATE_KEYS order: set at the first CDR publication. rclpy's ``Publisher.publish`` adds a use guard
        #: and a type check to the C call, which cost as much as the call itself here (5 µs of 11 µs for the
        #: eight); the node destroys its publishers only after the physics thread has stopped.
        self._raw: list[tuple[int, Any]] | None = None

    def state(self, snap: Snapshot, t_ns: int) -> None:
        """Publish ``/clock``, ``joint_states`` and the other state topics of one snapshot, stamped ``t_ns``.

        ``joint_states`` goes first: it is what a controller waits for; the circuit's topics come last.
        """
        if self.frames == ENCODER_FRAMES:
            encoded = self.encoder.encode(snap, t_ns, self._msgtypes)
            if len(self.encoder.fast) == len(STATE_KEYS):
                if self._raw is None:
                    slot = {key: i for i, (key, _) in enumerate(encoded)}
                    self._raw = [(slot[key], self.publishers[key].handle.publish_raw)
                                 for key in STATE_KEYS if key in self.publishers]
                for i, publish_raw in self._raw:
                    publish_raw(encoded[i][1])
                self._hydraulics(snap, t_ns)
                self.count += 1
                return
        pub, f = self.publishers, self.frames
        pub['joint_states'].publish(mc.joint_state_msg(snap, self.joint_names, time_ns=t_ns, msg=self._js))
        clock = pub.get('clock')
        if clock is not None:
            clock.publish(mc.clock_msg(t_ns, msg=self._clock))
        pub['cylinder_states'].publish(
            mc.cylinder_state_msg(snap, self.cylinder_names, time_ns=t_ns, msg=self._cs))
        pub['base_odom'].publish(
            mc.odometry_msg(snap, time_ns=t_ns, frame_id=f['odom_frame_id'], child_frame_id=f['base_frame_id'],
                            msg=self._odom))
        pub['bucket_tip_wrench'].publish(
            mc.tip_wrench_msg(snap, time_ns=t_ns, frame_id=f['tip_frame_id'], msg=self._wrench))
        pub['bucket_tip_pose'].publish(
            mc.tip_pose_msg(snap, time_ns=t_ns, frame_id=f['odom_frame_id'], msg=self._pose))
        pub['payload_mass'].publish(mc.float64_msg(snap.payload_mass_kg, msg=self._payload))
        pub['cutting_depth'].publish(mc.float64_msg(snap.cutting_depth_m, msg=self._depth))
        self._hydraulics(snap, t_ns)
        self.count += 1

    def _hydraulics(self, snap: Snapshot, t_ns: int) -> None:
        """The circuit's topics of one snapshot (message objects: three small messages, not worth the CDR path)."""
        if not self.hydraulic:
            return
        pub = self.publishers
        pub['cylinder_pressures'].publish(
            mc.cylinder_pressures_msg(snap, CHAMBER_NAMES, time_ns=t_ns, msg=self._pressures))
        pub['pump_pressure'].publish(mc.float64_msg(snap.pump_pressure_pa, msg=self._pump_p))
        pub['pump_flow'].publish(mc.float64_msg(snap.pump_flow_m3_s, msg=self._pump_q))

    def add_sensors(self, node: Node, suite: Any) -> None:
        """Publishers for the sensor topics of ``suite`` (a SensorSuite), its IMUs publishing through rcl from
        their compiled call (:meth:`~excavator_dynamics.sensors.imu.ImuArray.publish_through`; the node
        destroys its publishers only after the physics thread has stopped)."""
        for key in suite.keys:
            topic = tp.BY_KEY[key]
            self.publishers[key] = node.create_publisher(_msg_class(topic.msgtype), topic.name, _qos(topic))
            self._sensor_raw[key] = self.publishers[key].handle.publish_raw
        if suite.imus is not None:
            suite.imus.publish_through(rcl_publish_serialized_address(),
                                       [self.publishers[key].handle.pointer for key in suite.imus.keys])

    def sensors(self, released: list, sent: Callable[[str, bytes], None] | None = None) -> None:
        """Publish sensor sample times released together (:meth:`SensorSuite.release`: each one group's
        samples) as their CDR bytes: those an IMU array or a GNSS receiver wrote as it measured (their
        ``messages``), the others patched into templates of rosbags' serialization
        (:class:`~excavator_dynamics.recording.cdr.SensorEncoder`, the messages msg_conversions.sensors builds),
        no message object, but those their source sent already (``published``: the IMUs' compiled call);
        ``sent(topic key, CDR bytes)`` right after each publish (a recorder keeps these bytes: no second
        serialization)."""
        raw, encode = self._sensor_raw, self.sensor_encoder.encode
        for samples in released:
            views = getattr(samples, 'messages', None)
            published = views is not None and samples.published
            if published and sent is None:
                continue
            pairs = encode(samples) if views is None else zip(samples.keys, map(bytes, views))
            for key, data in pairs:
                if not published:
                    raw[key](data)
                if sent is not None:
                    sent(key, data)

    def terrain(self, points_m: np.ndarray, t_ns: int) -> None:
        """``~/terrain``: (N, 3) float32 points in the odom frame (REP 103)."""
        self.publishers['terrain'].publish(
            mc.terrain_msg(points_m, time_ns=t_ns, frame_id=self.frames['odom_frame_id']))

    def real_time_factor(self, value: float) -> None:
        self.publishers['real_time_factor'].publish(mc.float64_msg(value, msg=self._rtf))

    def robot_description(self, urdf: str) -> None:
        self.publishers['robot_description'].publish(mc.string_msg(urdf))

    def all_matched(self) -> bool:
        """True when every publisher has a subscriber."""
        return all(p.get_subscription_count() > 0 for p in self.publishers.values())
