"""The recording file: one MCAP file laid out for ROS 2 tools, and the work items that fill it.

Layout (see docs/recording.md):

- Header profile ``ros2``; one channel per topic of :mod:`excavator_dynamics.recording.topics` (schema encoding
  ``ros2msg``, message encoding ``cdr``, ``offered_qos_profiles`` in the channel metadata, in the
  rosbag2 *version 8* format: QoS enums as integers, which both Humble and Jazzy play; a metadata
  record ``rosbag2`` declares version 8 so that Jazzy and later parse the integers).
- A metadata record ``excavator_dynamics`` with what :func:`excavator_dynamics.recording.bag.replay` needs:
  rate, initial state, model options (:func:`excavator_dynamics.recording.recorder.run_info`).
- Every :class:`~excavator_dynamics.sim.simulator.Snapshot` becomes the node's published messages plus
  ``/tf`` (one TFMessage: odom -> base_link and every URDF joint, as robot_state_publisher would).
- Every command is written as received (raw CDR); per publication period, a sidecar message on
  :data:`COMMAND_EVENTS_TOPIC` (std_msgs/String, JSON) gives the received commands' receive times and the
  step at which each took effect, and one on :data:`APPLIED_COMMANDS_TOPIC` every command handed to the
  Simulator (what replay applies); under hydraulic actuation the spools handed to it on
  :data:`APPLIED_VALVE_COMMANDS_TOPIC`, and per snapshot the circuit's topics (``~/cylinder_pressures``,
  ``~/pump_pressure``, ``~/pump_flow``). Only the topics of the run's actuation (``actuation`` in the run
  information, default ``force``) get channels up front.

:class:`RunFile` is used by one thread only: the recorder's writer thread
(:class:`excavator_dynamics.recording.recorder.Recorder`), which hands it the queued work items.
"""
from __future__ import annotations

import functools
import itertools
import json
import os
import struct
from collections.abc import Callable, Mapping, Sequence
from enum import IntEnum
from typing import IO, TYPE_CHECKING, Any

import numpy as np
from mcap._chunk_builder import ChunkBuilder
from mcap.writer import CompressionType
from mcap.writer import Writer as McapWriter
from rosbags.interfaces import Qos, QosDurability, QosHistory, QosLiveliness, QosReliability, QosTime
from rosbags.rosbag2.metadata import dump_qos_v8

from excavator_dynamics.recording import topics as topics_mod
from excavator_dynamics.recording.cdr import SnapshotEncoder
from excavator_dynamics.recording.chunks import LeanChunkBuilder, MessageRows, Record, add_block, lean_chunks_ok
from excavator_dynamics.recording.messages import MessageFactory, deserialize, stamp_ns
from excavator_dynamics.recording.topics import TOPICS, Direction, Durability, Reliability, Topic

if TYPE_CHECKING:
    from rosbags.typesys.store import Typestore

__all__ = [
    'APPLIED_COMMANDS_MSGTYPE', 'APPLIED_COMMANDS_TOPIC', 'APPLIED_COMMAND_LABELS', 'APPLIED_VALVE_COMMANDS_TOPIC',
    'APPLIED_VALVE_COMMAND_LABELS', 'COMMAND_EVENTS_MSGTYPE',
    'COMMAND_EVENTS_TOPIC', 'COMPRESSIONS', 'FORMAT_VERSION', 'RUN_INFO_NAME', 'Item', 'RunFile', 'SnapshotBlock',
    'rosbags_qos',
]

FORMAT_VERSION = 2
"""Version of this file layout (metadata ``excavator_dynamics/format_version``). 2: ``~/valve_commands`` in
the joints' order (slew, boom, arm, bucket); 1 had boom, arm, bucket, slew (``bag.load`` reorders it)."""

RUN_INFO_NAME = 'excavator_dynamics'
"""Name of the MCAP metadata record holding the run information."""

COMMAND_EVENTS_TOPIC = '~/recorder/command_events'
"""Sidecar topic (relative to the node): std_msgs/String holding a JSON list of events, one per command
received since the previous publication: ``topic``, ``index`` (its position on that topic),
``receive_time_ns`` (sim), ``receive_wall_time_ns``, ``effective_step`` (None: never applied),
``accepted``, ``note``."""
COMMAND_EVENTS_MSGTYPE = 'std_msgs/msg/String'

APPLIED_COMMANDS_TOPIC = '~/recorder/applied_commands'
"""Sidecar topic: the commands handed to the Simulator since the previous publication, as a
std_msgs/Float64MultiArray of rows ``[step, slew_torque_nm, boom_force_n, arm_force_n, bucket_force_n]``
(what replay applies), logged at the last row's time."""
APPLIED_COMMANDS_MSGTYPE = 'std_msgs/msg/Float64MultiArray'
APPLIED_COMMAND_LABELS = ('step', 'slew_torque_nm', 'boom_force_n', 'arm_force_n', 'bucket_force_n')
APPLIED_VALVE_COMMANDS_TOPIC = '~/recorder/applied_valve_commands'
"""Sidecar topic of a hydraulic run: the spool commands handed to the Simulator (``sim.valve_command``)
since the previous publication, rows ``[step, slew, boom, arm, bucket]`` (the joints' order, as the
Simulator takes them), a std_msgs/Float64MultiArray like :data:`APPLIED_COMMANDS_TOPIC`."""
APPLIED_VALVE_COMMAND_LABELS = ('step', 'slew_spool', 'boom_spool', 'arm_spool', 'bucket_spool')
SENSOR_EVENTS_TOPIC = '~/recorder/sensor_events'
"""Sidecar topic of a node with sensors: a std_msgs/String per run-time change of the sensors (the
``gnss_fix_status`` parameter), JSON ``{"step": N, "gnss_fix_status": "float"}``: N is the sensors' step
count (``initial_sensor_step``'s clock) when it was set, so samples after step N have it (what replay
applies), logged at that step's sim time."""
SENSOR_EVENTS_MSGTYPE = 'std_msgs/msg/String'
RESETS_TOPIC = '~/recorder/resets'
"""Sidecar topic of a node's recording: a std_msgs/String per ``~/reset`` while it records, JSON ``{"step": N,
"initial_q": [...]}``: N is the step of the reset state on the recording's step axis (the published states'
numbering; applied commands after it are numbered on the same axis), ``initial_q`` the generalized
coordinates it reset to; what replay applies."""
RESETS_MSGTYPE = 'std_msgs/msg/String'

ROSBAG2_VERSION = 8
"""rosbag2 metadata version declared in the file: QoS enums as integers (Humble and Jazzy both play it)."""

_BLOCK_ROWS = 32
"""Snapshots laid out at once at most (keeps a block's arrays small enough to stay in the cache)."""

COMPRESSIONS = {'zstd': CompressionType.ZSTD, 'lz4': CompressionType.LZ4, 'none': CompressionType.NONE}
"""Chunk compressions by name."""



class Item(IntEnum):
    """Kinds of work item the recorder queues (the first element of each item tuple)."""

    SNAPSHOT = 0    # (SNAPSHOT, snapshot, time_ns or None, its SNAPSHOT_NUMBERS or None)
    RAW = 1         # (RAW, topic name, msgtype, time_ns, cdr bytes, command event or None)
    MSG = 2         # (MSG, topic name, msgtype, time_ns, rosbags message, ('terrain', points, frame) or ('cdr', bytes))
    APPLIED = 3     # (APPLIED, time_ns, (step, slew, boom, arm, bucket))
    FLUSH = 4       # (FLUSH,)
    INFO = 5        # (INFO, {key: JSON text})
    APPLIED_VALVES = 6  # (APPLIED_VALVES, time_ns, [step, slew, boom, arm, bucket])


def rosbags_qos(topic: Topic) -> Qos:
    """Return the offered QoS of ``topic`` as a rosbags :class:`Qos` (deadline etc. left at default)."""
    zero = QosTime(0, 0)
    return Qos(
        QosHistory.KEEP_LAST, topic.depth,
        QosReliability.RELIABLE if topic.reliability is Reliability.RELIABLE else QosReliability.BEST_EFFORT,
        QosDurability.TRANSIENT_LOCAL if topic.durability is Durability.TRANSIENT_LOCAL
        else QosDurability.VOLATILE,
        zero, zero, QosLiveliness.AUTOMATIC, zero, False,
    )


@functools.cache
def _offered_qos(depth: int, reliability: Reliability, durability: Durability) -> str:
    """A channel's ``offered_qos_profiles`` text, made once per QoS: rosbags' YAML dump costs about 10 ms
    a channel, and a recording starts with 17 channels."""
    return dump_qos_v8([rosbags_qos(Topic('', '', '', Direction.RECORDED, depth=depth, reliability=reliability,
                                          durability=durability))])


class SnapshotBlock:
    """Rows mode of a :class:`RunFile`: snapshots gathered (at most a wake-up's), with the records that come
    between them, written as rows of MCAP message records encoded and laid out at once (:class:`MessageRows`).

    Args:
        encoder: the snapshot encoder, every topic encoded by patching (its :attr:`~SnapshotEncoder.spans`).
        names, channel_ids: the resolved topic and channel of each of its spans.
    """

    def __init__(self, encoder: SnapshotEncoder, names: list[str], channel_ids: list[int]) -> None:
        self.encoder, self.names = encoder, names
        self.spans = [(start, length) for _, start, length in encoder.spans]
        self.rows = MessageRows(channel_ids, [length for _, length in self.spans])
        self.led: MessageRows | None = None
        """Rows led by a period's one applied command (:meth:`lead_with`)."""
        self._head = b''
        self.entries: list[tuple[Any, int, np.ndarray | None, tuple[int, int, list[float]] | None]] = []
        """``(snapshot, log time, its numbers or None, (time, sequence, values) of its applied command or None)``."""
        self.gaps: list[list[Record]] = [[]]
        """The records before each snapshot's row, then those after the last."""

    def lead_with(self, channel_id: int, head: bytes) -> None:
        """Rows may lead with a one-row applied-commands message: ``head`` and then its numbers."""
        self._head = head
        self.led = MessageRows([channel_id, *self.rows.channel_ids],
                               [len(head) + 8 * len(APPLIED_COMMAND_LABELS)] + [n for _, n in self.spans])

    def write(self, writer: McapWriter, counts: dict[str, int]) -> None:
        """Write the rows and the records between them to the open chunk; start a new block."""
        entries, gaps = self.entries, self.gaps
        self.entries, self.gaps = [], [[]]
        if not entries:
            if any(gaps):
                add_block(writer, gaps)
            return
        n, encoder = len(entries), self.encoder
        times = [t for _, t, _, _ in entries]
        cdr = encoder.encode_many(encoder.vectors([e[0] for e in entries], [e[2] for e in entries]), times)
        parts = [cdr[:, start:start + length] for start, length in self.spans]
        sequences = np.array([counts[name] for name in self.names])[None] + np.arange(n)[:, None]
        for name in self.names:
            counts[name] += n
        stamps = np.repeat(np.array(times, dtype=np.uint64)[:, None], len(parts), axis=1)
        # runs of rows without and with their period's applied command
        for led, run in itertools.groupby(range(n), key=lambda i: entries[i][3] is not None):
            a = next(run)
            b = a + 1 + sum(1 for _ in run)
            loose = [*gaps[a:b], gaps[n] if b == n else []]
            if not led:
                add_block(writer, loose, self.rows,
                          self.rows.build([p[a:b] for p in parts], sequences[a:b], stamps[a:b]), stamps[a:b])
                continue
            applied = [entries[i][3] for i in range(a, b)]
            head = self._head
            data = np.empty((b - a, len(head) + 8 * len(APPLIED_COMMAND_LABELS)), dtype=np.uint8)
            data[:, :len(head)] = np.frombuffer(head, dtype=np.uint8)
            data[:, len(head):] = np.array([v for _, _, v in applied], dtype='<f8').view(np.uint8)
            seqs = np.empty((b - a, len(parts) + 1), dtype=np.int64)
            seqs[:, 0] = [seq for _, seq, _ in applied]
            seqs[:, 1:] = sequences[a:b]
            tms = np.empty((b - a, len(parts) + 1), dtype=np.uint64)
            tms[:, 0] = [t for t, _, _ in applied]
            tms[:, 1:] = stamps[a:b]
            add_block(writer, loose, self.led, self.led.build([data, *(p[a:b] for p in parts)], seqs, tms), tms)


class RunFile:
    """One MCAP file of a run: its channels, metadata and the records the work items become.

    Args:
        stream: the file, open for binary writing (closed by :meth:`close`).
        name: the file's name (for the rosbag2 metadata record).
        ts: the rosbags typestore.
        factory: builds the messages of a snapshot.
        encoder: turns a snapshot into CDR bytes per topic.
        robot_description: URDF text, written once with the first message's log time ('' for none).
        info: the run information (``excavator_dynamics`` metadata record).
        node_name, namespace: resolve the topic names as the node does.
        chunk_size_bytes, compression: of the MCAP chunks (``COMPRESSIONS`` key).
        lean_chunks: use :class:`~excavator_dynamics.recording.chunks.LeanChunkBuilder` if it is exact here.
    """

    def __init__(self, stream: IO[bytes], *, name: str, ts: Typestore, factory: MessageFactory,
                 encoder: SnapshotEncoder, robot_description: str, info: Mapping[str, str],
                 node_name: str, namespace: str, chunk_size_bytes: int, compression: str,
                 lean_chunks: bool) -> None:
        self._stream, self._name, self._ts = stream, name, ts
        self._factory, self._encoder = factory, encoder
        self._node_name, self._namespace = node_name, namespace
        self._robot_description = robot_description
        self._writer = McapWriter(stream, chunk_size=int(chunk_size_bytes), compression=COMPRESSIONS[compression])
        self._lean = bool(lean_chunks and lean_chunks_ok()
                          and isinstance(getattr(self._writer, '_Writer__chunk_builder', None), ChunkBuilder))
        if self._lean:
            self._writer._Writer__chunk_builder = LeanChunkBuilder()
        self._writer.start(profile='ros2', library='excavator_dynamics recorder')
        self._schemas: dict[str, int] = {}
        self._channels: dict[str, int] = {}
        self.counts: dict[str, int] = {}
        """Messages written so far per resolved topic name."""
        self._write_metadata(info)
        self._key_names = {t.key: (self._resolve(t.name), t.msgtype) for t in TOPICS}
        self._msgtypes = {t.key: t.msgtype for t in TOPICS}
        self.actuation = json.loads(info.get('actuation', '"force"'))
        for topic in topics_mod.of_actuation(self.actuation):
            self._channel_for(self._resolve(topic.name), topic.msgtype, topic)
        for key in json.loads(info.get('sensor_topics', '[]')):      # a node's `sensors: true` (docs/sensors.md)
            topic = topics_mod.BY_KEY[key]
            self._channel_for(self._resolve(topic.name), topic.msgtype, topic)
        self._applied_valves: list[float] = []
        self._applied_valves_t_ns = 0
        self._applied_valves_topic = self._resolve(APPLIED_VALVE_COMMANDS_TOPIC)
        if self.actuation == 'hydraulic':
            self._channel_for(self._applied_valves_topic, APPLIED_COMMANDS_MSGTYPE, None)
        self._events_topic = self._resolve(COMMAND_EVENTS_TOPIC)
        self._channel_for(self._events_topic, COMMAND_EVENTS_MSGTYPE, None)
        self._applied_topic = self._resolve(APPLIED_COMMANDS_TOPIC)
        self._channel_for(self._applied_topic, APPLIED_COMMANDS_MSGTYPE, None)
        self._applied: list[float] = []
        self._applied_t_ns = 0
        self._rows_heads: dict[tuple[tuple[str, ...], int], bytes] = {}
        self._events: list[dict[str, Any]] = []
        self._events_t_ns = 0
        # written with the first message's log time, so that playback does not start with a gap
        self._description_pending = bool(robot_description)
        # rows mode (lean chunks, every snapshot topic encoded by patching): the snapshots of a wake-up are
        # written as one block of rows, the other records between them (see write)
        self._rows: SnapshotBlock | None = None
        self._hydraulic = self.actuation == 'hydraulic'
        self._handlers: dict[int, Callable[[tuple[Any, ...]], None]] = {
            Item.SNAPSHOT: self._on_snapshot, Item.APPLIED: self._on_applied, Item.RAW: self._on_raw,
            Item.MSG: self._on_msg, Item.APPLIED_VALVES: self._on_applied_valves,
            Item.FLUSH: lambda _item: self.flush(), Item.INFO: self._on_info}
        self._stream.flush()

    def resolve(self, topic: str) -> str:
        """The resolved name of a topic key of topics.py, a ``~/name``, a relative or an absolute name."""
        if topic in topics_mod.BY_KEY:
            return self._resolve(topics_mod.BY_KEY[topic].name)
        return self._resolve(topic)

    def write(self, items: Sequence[tuple[Any, ...]]) -> None:
        """Write work items (:class:`Item` tuples; a wake-up's worth), in order.

        In rows mode the snapshots among them become one block of rows (:class:`MessageRows`: encoded and
        laid out for all of them at once with numpy) and every other message a record between the rows, in
        item order; a flush, new run information or a snapshot that needs rosbags first writes the block.
        """
        handlers = self._handlers
        for item in items:
            handlers[item[0]](item)
        self._write_block()

    def _on_snapshot(self, item: tuple[Any, ...]) -> None:
        _, snap, t_ns, numbers = item
        t_ns = stamp_ns(snap.time_s) if t_ns is None else t_ns
        if self._rows is None:
            self._write_snapshot(snap, t_ns)
            return
        rows, applied = self._rows, None
        if (len(self._applied) == len(APPLIED_COMMAND_LABELS) and not rows.gaps[-1] and not self._events
                and not self._applied_valves and (rows.led is not None or self._lead_rows())):
            # the period's one applied command: its message goes in the row, before the snapshot's
            seq = self.counts[self._applied_topic]
            self.counts[self._applied_topic] = seq + 1
            applied, self._applied = (self._applied_t_ns, seq, self._applied), []
        elif self._applied or self._events or self._applied_valves:
            self._write_batches()
        rows.entries.append((snap, t_ns, numbers, applied))
        rows.gaps.append([])
        if self._hydraulic:
            self._write_extras(snap, t_ns)
        if len(rows.entries) >= _BLOCK_ROWS:
            self._write_block()

    def _lead_rows(self) -> bool:
        """Let rows lead with a one-command applied-commands message, once its CDR head is known."""
        head = self._rows_heads.get((APPLIED_COMMAND_LABELS, len(APPLIED_COMMAND_LABELS)))
        if head is not None:
            self._rows.lead_with(self._channels[self._applied_topic], head)
        return head is not None

    def _on_applied(self, item: tuple[Any, ...]) -> None:
        _, self._applied_t_ns, values = item
        self._applied.extend(values)

    def _on_applied_valves(self, item: tuple[Any, ...]) -> None:
        _, self._applied_valves_t_ns, row = item
        self._applied_valves.extend(row)

    def _on_raw(self, item: tuple[Any, ...]) -> None:
        _, name, msgtype, t_ns, data, event = item
        index = self.counts.get(name, 0)
        self._add(name, msgtype, t_ns, data)
        if event is not None:
            self._events.append({'topic': name, 'index': index, 'receive_time_ns': t_ns, **event})
            self._events_t_ns = t_ns

    def _on_msg(self, item: tuple[Any, ...]) -> None:
        _, name, msgtype, t_ns, msg = item
        if isinstance(msg, tuple) and msg and msg[0] == 'terrain':
            msg = self._factory.terrain(t_ns, msg[1], msg[2])
        elif isinstance(msg, tuple) and msg and msg[0] == 'cdr':
            # re-encoded: rclpy's serialize_message leaves CDR's alignment padding uninitialised, so the same
            # message could give other bytes; rosbags writes it zeroed (the same message, the same bytes)
            msg = deserialize(self._ts, msg[1], msgtype)
        self._add(name, msgtype, t_ns, bytes(self._ts.serialize_cdr(msg, msgtype)))

    def _on_info(self, item: tuple[Any, ...]) -> None:
        self._write_block()
        self._writer.add_metadata(RUN_INFO_NAME, item[1])

    def flush(self) -> None:
        """Write the pending sidecar batches, close the open chunk and hand it to the OS (survives SIGKILL)."""
        self._write_batches()
        self._write_block()
        self._writer.flush()

    def finish(self) -> None:
        """Write what is pending and the summary (the file is then finished)."""
        self._write_batches()
        self._write_block()
        if self._description_pending:        # nothing else was recorded
            self._description_pending = False
            self._write_msg('robot_description', 0, self._factory.String(data=self._robot_description))
        self._writer.finish()

    def close(self) -> None:
        """Close the stream (after :meth:`finish`, or after a failure: then the file ends at its last
        complete chunk, as a killed writer's does)."""
        self._stream.close()

    # ---- internals ----
    def _resolve(self, name: str) -> str:
        return topics_mod.resolve(name, node_name=self._node_name, namespace=self._namespace)

    def _write_metadata(self, info: Mapping[str, str]) -> None:
        distro = os.environ.get('ROS_DISTRO', 'kilted')
        rosbag2_meta = {
            'version': ROSBAG2_VERSION, 'storage_identifier': 'mcap',
            'duration': {'nanoseconds': 0}, 'starting_time': {'nanoseconds_since_epoch': 0},
            'message_count': 0, 'topics_with_message_count': [], 'compression_format': '',
            'compression_mode': '', 'relative_file_paths': [self._name], 'files': [],
            'custom_data': {'writer': 'excavator_dynamics.recording.recorder'}, 'ros_distro': distro,
        }
        # rosbag2 (Jazzy and later) takes the QoS format version from this record; JSON is valid YAML.
        self._writer.add_metadata('rosbag2', {'serialized_metadata': json.dumps(rosbag2_meta),
                                              'ROS_DISTRO': distro})
        meta = {'format_version': json.dumps(FORMAT_VERSION), 'node_name': json.dumps(self._node_name),
                'namespace': json.dumps(self._namespace)}
        meta.update({str(k): str(v) for k, v in info.items()})
        self._writer.add_metadata(RUN_INFO_NAME, meta)

    def _schema(self, msgtype: str) -> int:
        sid = self._schemas.get(msgtype)
        if sid is None:
            text, _ = self._ts.generate_msgdef(msgtype, ros_version=2)
            sid = self._writer.register_schema(name=msgtype, encoding='ros2msg', data=text.encode())
            self._schemas[msgtype] = sid
        return sid

    def _channel_for(self, name: str, msgtype: str, topic: Topic | None) -> int:
        cid = self._channels.get(name)
        if cid is None:
            if topic is None:
                topic = Topic(name, name, msgtype, Direction.RECORDED)
            qos = _offered_qos(topic.depth, topic.reliability, topic.durability)
            cid = self._writer.register_channel(
                topic=name, message_encoding='cdr', schema_id=self._schema(msgtype),
                metadata={'offered_qos_profiles': qos})
            self._channels[name] = cid
            self.counts[name] = 0
        return cid

    def _record(self, name: str, msgtype: str, t_ns: int, data: bytes) -> Record:
        """A message record of topic ``name`` (its channel made if new; takes its sequence number)."""
        cid = self._channels.get(name)
        if cid is None:
            cid = self._channel_for(name, msgtype, None)
        seq = self.counts[name]
        self.counts[name] = seq + 1
        return cid, seq, t_ns, data

    def _add(self, name: str, msgtype: str, t_ns: int, data: bytes) -> None:
        """Write a message: in rows mode a record between the block's rows, else to the open chunk now."""
        if self._rows is not None:
            self._rows.gaps[-1].append(self._record(name, msgtype, t_ns, data))
            return
        if self._description_pending:
            self._description_pending = False
            self._write_msg('robot_description', t_ns, self._factory.String(data=self._robot_description))
        cid, seq, _, _ = self._record(name, msgtype, t_ns, data)
        self._writer.add_message(cid, log_time=t_ns, data=data, publish_time=t_ns, sequence=seq)

    def _write_msg(self, key: str, t_ns: int, msg: Any) -> None:
        name, msgtype = self._key_names[key]
        self._add(name, msgtype, t_ns, bytes(self._ts.serialize_cdr(msg, msgtype)))

    def _write_extras(self, snap: Any, t_ns: int) -> None:
        """A snapshot's messages besides the encoder's: a hydraulic run's circuit topics."""
        for key, msg in self._factory.hydraulic(snap, t_ns).items():
            self._write_msg(key, t_ns, msg)

    def _write_snapshot(self, snap: Any, t_ns: int) -> None:
        """One snapshot, message by message (the first, or every one outside rows mode); enter rows mode
        once the encoder has learned every topic, if the lean chunk builder is in use."""
        self._write_batches()
        for key, data in self._encoder.encode(snap, t_ns, self._msgtypes):
            self._add(self._key_names[key][0], self._msgtypes[key], t_ns, data)
        if self._hydraulic:
            self._write_extras(snap, t_ns)
        if self._lean and self._encoder.complete:
            names = [self._key_names[key][0] for key, _, _ in self._encoder.spans]
            self._rows = SnapshotBlock(self._encoder, names, [self._channels[name] for name in names])

    def _write_block(self) -> None:
        """Rows mode: write the block of snapshots gathered so far and the records between them."""
        if self._rows is not None:
            self._rows.write(self._writer, self.counts)

    def _rows_cdr(self, labels: tuple[str, ...], values: list[float]) -> bytes:
        """CDR of a std_msgs/Float64MultiArray of rows of ``labels`` (``values`` row after row).

        rosbags serializes the first batch of each shape; its bytes up to the numbers (the last field, a
        float64 sequence, whose length is in those bytes) are kept, checked, and later batches of that shape
        are those bytes and their numbers.
        """
        key = (labels, len(values))
        head = self._rows_heads.get(key)
        if head is not None:
            return head + struct.pack(f'<{len(values)}d', *values)
        cols, rows = len(labels), len(values) // len(labels)
        dim = self._ts.types['std_msgs/msg/MultiArrayDimension']
        layout = self._ts.types['std_msgs/msg/MultiArrayLayout'](
            dim=[dim(label='command', size=rows, stride=rows * cols),
                 dim(label=','.join(labels), size=cols, stride=cols)], data_offset=0)
        msg = self._factory.Float64MultiArray(layout=layout, data=np.array(values, dtype=float))
        data = bytes(self._ts.serialize_cdr(msg, APPLIED_COMMANDS_MSGTYPE))
        head = data[:len(data) - 8 * len(values)]
        if head + struct.pack(f'<{len(values)}d', *values) == data and len(self._rows_heads) < 64:
            self._rows_heads[key] = head
        return data

    def _write_batches(self) -> None:
        """Write the applied commands and command events gathered since the last snapshot, one message each."""
        if self._applied:
            self._add(self._applied_topic, APPLIED_COMMANDS_MSGTYPE, self._applied_t_ns,
                      self._rows_cdr(APPLIED_COMMAND_LABELS, self._applied))
            self._applied = []
        if self._applied_valves:
            self._add(self._applied_valves_topic, APPLIED_COMMANDS_MSGTYPE, self._applied_valves_t_ns,
                      self._rows_cdr(APPLIED_VALVE_COMMAND_LABELS, self._applied_valves))
            self._applied_valves = []
        if self._events:
            text = json.dumps(self._events)
            self._add(self._events_topic, COMMAND_EVENTS_MSGTYPE, self._events_t_ns,
                            bytes(self._ts.serialize_cdr(self._factory.String(data=text),
                                                         COMMAND_EVENTS_MSGTYPE)))
            self._events = []
