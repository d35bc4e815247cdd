"""A recording as numpy arrays per signal (:func:`load`), and its table of topics (:func:`info`)."""
from __future__ import annotations

import json
import math
import os
from collections import defaultdict
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any, NamedTuple

import numpy as np

from excavator_dynamics.conventions import CYLINDER_NAMES, JOINT_NAMES
from excavator_dynamics.recording import topics as topics_mod
from excavator_dynamics.recording.reader import NS_PER_S, Columns, TopicData, columns, deserialize, read, run_info_of
from excavator_dynamics.recording.recorder import (
    APPLIED_COMMANDS_TOPIC,
    APPLIED_VALVE_COMMANDS_TOPIC,
    COMMAND_EVENTS_TOPIC,
    RESETS_TOPIC,
    SENSOR_EVENTS_TOPIC,
    typestore,
)

__all__ = ['BagInfo', 'CommandSeries', 'Recording', 'TopicInfo', 'bench_load', 'info', 'load']

#: Format version 1 carried ``~/valve_commands`` as boom, arm, bucket, slew: these columns give the
#: joints' order (conventions.VALVE_COMMAND_NAMES).
LEGACY_VALVE_ORDER = [3, 0, 1, 2]


class TopicInfo(NamedTuple):
    topic: str
    msgtype: str
    count: int
    rate_hz: float          # (count - 1) / (last - first log time); 0 for fewer than two messages
    first_s: float
    last_s: float


@dataclass
class BagInfo:
    """What ``excavator bag info`` prints."""

    path: str
    duration_s: float
    start_s: float
    end_s: float
    message_count: int
    finished: bool
    topics: list[TopicInfo]
    run_info: dict[str, Any]

    def __str__(self) -> str:
        lines = [f'{"file:":<17}{self.path}' + ('' if self.finished else '   (no summary: the writer was '
                                                                     'killed; read up to its last chunk)'),
                 f'{"duration:":<17}{self.duration_s:.6f} s  ({self.start_s:.6f} .. {self.end_s:.6f} s)',
                 f'{"messages:":<17}{self.message_count}']
        for key in ('scenario', 'foundation', 'rate_hz', 'publish_rate_hz'):
            if key in self.run_info:
                lines.append(f'{key + ":":<17}{self.run_info[key]}')
        width = max((len(t.topic) for t in self.topics), default=5)
        twidth = max((len(t.msgtype) for t in self.topics), default=4)
        lines.append(f'{"topic":<{width}}  {"type":<{twidth}}  {"count":>8}  {"rate_hz":>9}')
        for t in self.topics:
            lines.append(f'{t.topic:<{width}}  {t.msgtype:<{twidth}}  {t.count:>8}  {t.rate_hz:>9.3f}')
        return '\n'.join(lines)


def info(path: str | os.PathLike[str]) -> BagInfo:
    """Return the topics, types, counts, rates and duration of a recording (print it for the table)."""
    raw = read(path)
    times = {name: t.log_time_ns for name, t in raw.topics.items()}
    topics = []
    for topic, msgtype in sorted(raw.channels.items()):
        t = times.get(topic, [])
        span = (max(t) - min(t)) / NS_PER_S if len(t) > 1 else 0.0
        topics.append(TopicInfo(topic, msgtype, len(t), (len(t) - 1) / span if span > 0 else 0.0,
                                min(t, default=0) / NS_PER_S, max(t, default=0) / NS_PER_S))
    return BagInfo(str(path), (raw.end_ns - raw.start_ns) / NS_PER_S, raw.start_ns / NS_PER_S, raw.end_ns / NS_PER_S,
                   raw.message_count, raw.finished, topics, run_info_of(raw.metadata))


@dataclass
class CommandSeries:
    """Messages of one command topic as received (rows in receive order)."""

    topic: str
    time_s: np.ndarray                  # (m,) sim time at receipt (the message's log time)
    time_ns: np.ndarray                 # (m,) int64: the same in ns, exact
    values: np.ndarray                  # (m,) or (m, k): the data field
    effective_step: np.ndarray          # (m,) int64: step at which it took effect; -1 if never
    accepted: np.ndarray                # (m,) bool
    receive_wall_time_ns: np.ndarray    # (m,) int64; 0 if not recorded


@dataclass
class Recording:
    """A recording as numpy arrays: one row per publication (SI units, REP 103 frames)."""

    path: str
    info: dict[str, Any]
    joint_names: tuple[str, ...]
    cylinder_names: tuple[str, ...]
    time_s: np.ndarray                      # (n,) joint_states stamps (s)
    time_ns: np.ndarray                     # (n,) int64: the same, exact
    step: np.ndarray                        # (n,) int64 physics step of each row (from time and dt)
    q: np.ndarray                           # (n, 4) joint positions (rad)
    qd: np.ndarray                          # (n, 4) joint velocities (rad/s)
    effort: np.ndarray                      # (n, 4) generalized actuator forces (N m)
    cylinder_s_m: np.ndarray                # (n, 3) cylinder lengths
    cylinder_sdot_m_s: np.ndarray           # (n, 3)
    cylinder_force_n: np.ndarray            # (n, 3) positive extends
    base_position_m: np.ndarray             # (n, 3) base_link in odom
    base_orientation_xyzw: np.ndarray       # (n, 4)
    base_linear_velocity_m_s: np.ndarray    # (n, 3) in base_link
    base_angular_velocity_rad_s: np.ndarray  # (n, 3) in base_link
    tip_position_m: np.ndarray              # (n, 3) K in odom
    tip_orientation_xyzw: np.ndarray        # (n, 4)
    tip_force_n: np.ndarray                 # (n, 3) digging resistance at K, bucket_tip frame
    payload_mass_kg: np.ndarray             # (n,)
    cutting_depth_m: np.ndarray             # (n,)
    commands: dict[str, CommandSeries]      # by topic key: 'cylinder_forces', 'slew_torque', 'valve_commands'
                                            # (slew, boom, arm, bucket, whatever the file's version), 'step'
    applied_step: np.ndarray                # (k,) int64 step at which each applied command took effect
    applied_slew_torque_nm: np.ndarray      # (k,)
    applied_cylinder_forces_n: np.ndarray   # (k, 3)
    # a hydraulic run's (empty otherwise): the circuit's topics per publication, and the spools applied
    cylinder_pressures_pa: np.ndarray = field(default_factory=lambda: np.zeros((0, 8)))  # (n, 8) CHAMBER_NAMES
    pump_pressure_pa: np.ndarray = field(default_factory=lambda: np.zeros(0))           # (n,)
    pump_flow_m3_s: np.ndarray = field(default_factory=lambda: np.zeros(0))             # (n,)
    applied_valve_step: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=np.int64))  # (j,)
    applied_spools: np.ndarray = field(default_factory=lambda: np.zeros((0, 4)))        # (j, 4) slew, boom, arm, bucket
    times_s: dict[str, np.ndarray] = field(default_factory=dict)   # per topic key: its own stamps
    terrain_time_s: np.ndarray = field(default_factory=lambda: np.zeros(0))  # (k,) stamps of ~/terrain
    terrain_points_m: list[np.ndarray] = field(default_factory=list)         # k clouds (N, 3) float32, odom
    finished: bool = True
    # the sensor topics of a node with `sensors: true` (docs/sensors.md), by topic key: numpy arrays per
    # field in stamp (sample-time) order: 'time_s', 'time_ns' and, by kind, 'angular_velocity_rad_s',
    # 'linear_acceleration_m_s2' (n, 3) (IMU); 'latitude_deg', 'longitude_deg', 'altitude_m', 'status',
    # 'variance_enu_m2' (n, 3) (GNSS fix); 'yaw_rad', 'variance_rad2' (heading); 'values' (n, k) (pressures,
    # strokes); 'pressure_pa' (pump)
    sensors: dict[str, dict[str, np.ndarray]] = field(default_factory=dict)
    # the sensors' run-time changes (``~/recorder/sensor_events``), in file order: dicts with ``step`` (the
    # sensors' step count when set: samples after it have the change) and e.g. ``gnss_fix_status``
    sensor_events: list[dict[str, Any]] = field(default_factory=list)
    # the node's ``~/reset`` calls while it recorded (``~/recorder/resets``), in file order: dicts with ``step``
    # (the reset state's on the recording's step axis) and ``initial_q`` (what it reset to)
    resets: list[dict[str, Any]] = field(default_factory=list)

    def __len__(self) -> int:
        return len(self.time_s)



def load(path: str | os.PathLike[str]) -> Recording:
    """Read a recording into numpy arrays per signal (see :class:`Recording`).

    Rows are in stamp order per topic. A file whose writer was killed is read up to its last chunk
    (``Recording.finished`` is False).

    Raises:
        BagError: the file is missing or not a ros2 MCAP file.
    """
    raw0 = read(path, topics=())          # channels and metadata only
    run = run_info_of(raw0.metadata)
    node = run.get('node_name', topics_mod.NODE_NAME)
    ns = run.get('namespace', '/')

    def name(n: str) -> str:
        return topics_mod.resolve(n, node_name=node, namespace=ns)

    keys = {name(t.name): t.key for t in topics_mod.TOPICS if t.key not in ('tf', 'robot_description', 'clock')}
    events_topic, applied_topic = name(COMMAND_EVENTS_TOPIC), name(APPLIED_COMMANDS_TOPIC)
    valves_topic, sensor_events_topic = name(APPLIED_VALVE_COMMANDS_TOPIC), name(SENSOR_EVENTS_TOPIC)
    resets_topic = name(RESETS_TOPIC)
    wanted = set(keys) | {events_topic, applied_topic, valves_topic, sensor_events_topic, resets_topic}
    raw = read(path, topics=wanted)
    ts = typestore()

    def deser(data: bytes | memoryview, msgtype: str) -> Any:
        return deserialize(ts, data, msgtype)

    by_key = {keys[name]: t for name, t in raw.topics.items() if name in keys}
    events: list[dict[str, Any]] = []
    applied: list[np.ndarray] = []
    if events_topic in raw.topics:
        t = raw.topics[events_topic]
        for data in t.data:
            batch = json.loads(deser(data, t.msgtype).data)
            events.extend(batch if isinstance(batch, list) else [batch])
    if applied_topic in raw.topics:
        t = raw.topics[applied_topic]
        applied = [np.asarray(deser(data, t.msgtype).data, dtype=float).reshape(-1, 5) for data in t.data]
    valves = [np.asarray(deser(data, raw.topics[valves_topic].msgtype).data, dtype=float).reshape(-1, 5)
              for data in raw.topics[valves_topic].data] if valves_topic in raw.topics else []

    sensor_events: list[dict[str, Any]] = []
    if sensor_events_topic in raw.topics:
        t = raw.topics[sensor_events_topic]
        sensor_events = [json.loads(deser(data, t.msgtype).data) for data in t.data]
    resets: list[dict[str, Any]] = []
    if resets_topic in raw.topics:
        t = raw.topics[resets_topic]
        resets = [json.loads(deser(data, t.msgtype).data) for data in t.data]

    times: dict[str, np.ndarray] = {}
    times_ns: dict[str, np.ndarray] = {}

    def topic(key: str) -> Columns | None:
        t = by_key.get(key)
        c = None if t is None else columns(t.msgtype, t.data)
        if c is None:
            times_ns[key] = np.zeros(0, dtype=np.int64)
        else:
            if 'header.stamp.sec' in c.cols:
                stamps = (c.cols['header.stamp.sec'].astype(np.int64) * NS_PER_S
                          + c.cols['header.stamp.nanosec'].astype(np.int64))
            else:
                stamps = np.array(t.log_time_ns, dtype=np.int64)
            order = np.argsort(stamps, kind='stable')
            if np.any(order != np.arange(len(order))):
                c = Columns(c.first, {k: v[order] for k, v in c.cols.items()}, c.n)
            times_ns[key] = stamps[order]
        times[key] = times_ns[key] / NS_PER_S
        return c

    def stack(c: Columns | None, paths: Sequence[str]) -> np.ndarray:
        if c is None:
            return np.zeros((0, len(paths)))
        return np.column_stack([c.cols[p] for p in paths]).astype(float, copy=False)

    js = topic('joint_states')
    joint_names = tuple(js.first.name) if js else tuple(run.get('joint_names', JOINT_NAMES))
    cs = topic('cylinder_states')
    # As recorded: files from before the cylinders were renamed carry 'boom', 'arm', 'bucket' (conventions.py).
    cylinder_names = tuple(cs.first.name) if cs else tuple(run.get('cylinder_names', CYLINDER_NAMES))
    nj, nc = range(len(joint_names)), range(len(cylinder_names))
    odom, wrench, pose = topic('base_odom'), topic('bucket_tip_wrench'), topic('bucket_tip_pose')
    payload, depth = topic('payload_mass'), topic('cutting_depth')
    pressures, pump_p, pump_q = topic('cylinder_pressures'), topic('pump_pressure'), topic('pump_flow')

    def xyz(prefix: str) -> list[str]:
        return [f'{prefix}.{a}' for a in 'xyz']

    def xyzw(prefix: str) -> list[str]:
        return [f'{prefix}.{a}' for a in 'xyzw']

    time_s = times['joint_states']
    dt = run.get('dt_s') or (1.0 / run['rate_hz'] if run.get('rate_hz') else None)
    if dt:
        step0, t0 = int(run.get('initial_step', 0)), float(run.get('initial_time_s', 0.0))
        step = step0 + np.rint((time_s - t0) / dt).astype(np.int64)
    else:
        step = np.full(len(time_s), -1, dtype=np.int64)

    commands: dict[str, CommandSeries] = {}
    ev_by_topic: dict[str, dict[int, dict[str, Any]]] = defaultdict(dict)
    for e in events:
        ev_by_topic[e['topic']][int(e['index'])] = e
    for t in topics_mod.TOPICS:
        if t.direction is not topics_mod.Direction.COMMAND:
            continue
        tname = name(t.name)
        if tname not in raw.channels:
            continue
        commands[t.key] = _command_series(tname, by_key.get(t.key), ev_by_topic.get(tname, {}))
    valve_cmds = commands.get('valve_commands')
    if valve_cmds is not None and int(run.get('format_version', 1)) < 2 and valve_cmds.values.shape[1:] == (4,):
        valve_cmds.values = valve_cmds.values[:, LEGACY_VALVE_ORDER]

    app = np.concatenate(applied) if applied else np.zeros((0, 5))
    val = np.concatenate(valves) if valves else np.zeros((0, 5))
    terrain_t: list[int] = []
    terrain_pts: list[np.ndarray] = []
    if 'terrain' in by_key:
        t = by_key['terrain']
        for data in t.data:
            cloud = deser(data, t.msgtype)
            terrain_t.append(int(cloud.header.stamp.sec) * NS_PER_S + int(cloud.header.stamp.nanosec))
            terrain_pts.append(np.frombuffer(cloud.data.tobytes(), dtype='<f4').reshape(-1, 3))
    sensors = {key: _sensor_arrays(key, c, times_ns[key]) for key in topics_mod.SENSOR_KEYS
               for c in [topic(key)] if c is not None}
    for key, arrays in sensors.items():       # NavSatStatus's int8 is not a column: from each message
        if 'latitude_deg' in arrays:
            t = by_key[key]
            status = np.array([deser(d, t.msgtype).status.status for d in t.data], dtype=np.int64)
            stamps = np.array([int(m.header.stamp.sec) * NS_PER_S + int(m.header.stamp.nanosec)
                               for m in (deser(d, t.msgtype) for d in t.data)], dtype=np.int64)
            arrays['status'] = status[np.argsort(stamps, kind='stable')]
    return Recording(
        path=str(path), info=run, joint_names=joint_names, cylinder_names=cylinder_names,
        time_s=time_s, time_ns=times_ns['joint_states'], step=step,
        q=stack(js, [f'position.{i}' for i in nj]), qd=stack(js, [f'velocity.{i}' for i in nj]),
        effort=stack(js, [f'effort.{i}' for i in nj]),
        cylinder_s_m=stack(cs, [f'position.{i}' for i in nc]),
        cylinder_sdot_m_s=stack(cs, [f'velocity.{i}' for i in nc]),
        cylinder_force_n=stack(cs, [f'effort.{i}' for i in nc]),
        base_position_m=stack(odom, xyz('pose.pose.position')),
        base_orientation_xyzw=stack(odom, xyzw('pose.pose.orientation')),
        base_linear_velocity_m_s=stack(odom, xyz('twist.twist.linear')),
        base_angular_velocity_rad_s=stack(odom, xyz('twist.twist.angular')),
        tip_position_m=stack(pose, xyz('pose.position')),
        tip_orientation_xyzw=stack(pose, xyzw('pose.orientation')),
        tip_force_n=stack(wrench, xyz('wrench.force')),
        payload_mass_kg=stack(payload, ['data'])[:, 0].copy(),
        cutting_depth_m=stack(depth, ['data'])[:, 0].copy(),
        commands=commands,
        applied_step=app[:, 0].astype(np.int64), applied_slew_torque_nm=app[:, 1].copy(),
        applied_cylinder_forces_n=app[:, 2:5].copy(),
        cylinder_pressures_pa=stack(pressures, [f'position.{i}' for i in range(8)]),
        pump_pressure_pa=stack(pump_p, ['data'])[:, 0].copy(), pump_flow_m3_s=stack(pump_q, ['data'])[:, 0].copy(),
        applied_valve_step=val[:, 0].astype(np.int64), applied_spools=val[:, 1:5].copy(),
        times_s=times, terrain_time_s=np.array(terrain_t, dtype=np.int64) / NS_PER_S, terrain_points_m=terrain_pts,
        finished=raw.finished, sensors=sensors, sensor_events=sensor_events, resets=resets,
    )


def _sensor_arrays(key: str, c: Columns, time_ns: np.ndarray) -> dict[str, np.ndarray]:
    """A sensor topic's columns as the arrays of :attr:`Recording.sensors`."""
    cols = c.cols

    def xyz(prefix: str) -> np.ndarray:
        return np.column_stack([cols[f'{prefix}.{a}'] for a in 'xyz']).astype(float)

    out: dict[str, np.ndarray] = {'time_ns': time_ns, 'time_s': time_ns / NS_PER_S}
    if key.startswith('imu_'):
        out['angular_velocity_rad_s'] = xyz('angular_velocity')
        out['linear_acceleration_m_s2'] = xyz('linear_acceleration')
    elif key == 'gnss_heading':
        z, w = cols['orientation.z'].astype(float), cols['orientation.w'].astype(float)
        out['yaw_rad'] = 2.0 * np.arctan2(z, w)
        out['variance_rad2'] = cols['orientation_covariance.8'].astype(float)
    elif key.startswith('gnss_'):
        out['latitude_deg'], out['longitude_deg'], out['altitude_m'] = (
            cols['latitude'].astype(float), cols['longitude'].astype(float), cols['altitude'].astype(float))
        out['variance_enu_m2'] = np.column_stack([cols[f'position_covariance.{i}'] for i in (0, 4, 8)]).astype(float)
    elif key == 'sensor_pump_pressure':
        out['pressure_pa'] = cols['fluid_pressure'].astype(float)
    else:
        n = len(c.first.position)
        out['values'] = np.column_stack([cols[f'position.{i}'] for i in range(n)]).astype(float)
        out['names'] = np.array(list(c.first.name))
    return out


def _command_series(tname: str, msgs: TopicData | None, events: dict[int, dict[str, Any]]
                    ) -> CommandSeries:
    """One command topic in receive order, with its events (effective step, acceptance, wall time)."""
    n = 0 if msgs is None else len(msgs.data)
    eff = np.full(n, -1, dtype=np.int64)
    acc = np.zeros(n, dtype=bool)
    wall = np.zeros(n, dtype=np.int64)
    for i in range(n):
        e = events.get(i)
        if e is not None:
            eff[i] = -1 if e.get('effective_step') is None else int(e['effective_step'])
            acc[i] = bool(e.get('accepted', False))
            wall[i] = int(e.get('receive_wall_time_ns', 0))
    c = None if msgs is None else columns(msgs.msgtype, msgs.data)
    if c is None:
        arr = np.zeros(0)
    else:
        data = sorted((p for p in c.cols if p == 'data' or p.startswith('data.')),
                      key=lambda p: -1 if p == 'data' else int(p.split('.')[1]))
        arr = c.cols['data'].astype(float) if data == ['data'] else \
            np.column_stack([c.cols[p] for p in data]).astype(float) if data else np.zeros((n, 0))
    t_ns = np.array([] if msgs is None else msgs.log_time_ns, dtype=np.int64)
    return CommandSeries(tname, t_ns / NS_PER_S, t_ns, arr, eff, acc, wall)



def bench_load(path: str | os.PathLike[str], *, repeats: int = 1) -> float:
    """Return the best wall time (s) of ``load(path)`` over ``repeats``."""
    import time
    best = math.inf
    for _ in range(repeats):
        t0 = time.perf_counter()
        load(path)
        best = min(best, time.perf_counter() - t0)
    return best


