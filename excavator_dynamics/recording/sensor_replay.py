"""The sensor streams of a recording re-drawn (``bag.replay`` of a node with ``sensors: true``, docs/sensors.md).

A :class:`SensorReplay` is the recording's SensorSuite rebuilt from the run information (the merged
``sensors:`` section, ``initial_sensor_state``: its generators, biases and fix status when the recording
started, ``initial_sensor_step``: its step count then), recording the same states at the same steps of the
replay loop, with the fix status's run-time changes (``Recording.sensor_events``) applied at their steps.
:meth:`SensorReplay.compare` sets its samples against the recorded messages, field by field as the node's
messages carry them (msg_conversions/sensors.py).

Samples taken before the recording started but released inside it (within their latency) are in the file
and are not compared: they were drawn before the recorded random state, from states before the recorded
initial state. The comparison starts with the first sample taken after the recording's start (a stamp
after ``initial_sensor_step``'s). Samples taken near the end but not yet released when the recording
stopped are not in the file and not expected. No ROS import.
"""
from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from excavator_dynamics.recording import topics as topics_mod
from excavator_dynamics.recording.reader import NS_PER_S, deserialize, read
from excavator_dynamics.recording.recorder import typestore

__all__ = ['SensorReplay', 'has_sensors']


def has_sensors(run: Mapping[str, Any]) -> bool:
    """Whether a recording's run information lets its sensor streams be re-drawn."""
    return bool(run.get('sensors')) and run.get('initial_sensor_state') is not None and bool(run.get('sensor_topics'))


def _sample_fields(sample: Any) -> tuple[tuple[str, tuple[str, ...]], np.ndarray]:
    """A sample as its message carries it: (frame id, names) and the compared numbers."""
    kind = type(sample).__name__
    if kind == 'ImuSample':
        vec = [*sample.angular_velocity_rad_s, *sample.linear_acceleration_m_s2, sample.gyro_variance,
               sample.accel_variance]
    elif kind == 'HeadingSample':
        half = 0.5 * float(sample.yaw_rad)
        vec = [math.sin(half), math.cos(half), sample.variance_rad2]
    elif kind == 'FixSample':
        var = sample.variance_enu_m2 if sample.status >= 0 else (0.0, 0.0, 0.0)   # unknown: not carried
        vec = [sample.status, sample.latitude_deg, sample.longitude_deg, sample.altitude_m, *var]
    elif kind == 'ArraySample':
        return ('', tuple(sample.names)), np.asarray(sample.values, dtype=float)
    elif kind == 'PressureSample':
        vec = [sample.pressure_pa, sample.variance_pa2]
    else:
        raise TypeError(f'unknown sensor sample {kind}')
    return (sample.frame_id, ()), np.array([float(v) for v in vec])


def _message_fields(key: str, msg: Any) -> tuple[tuple[str, tuple[str, ...]], np.ndarray]:
    """A recorded sensor message's (frame id, names) and numbers, as :func:`_sample_fields` gives them."""
    frame = msg.header.frame_id
    if key.startswith('imu_'):
        w, f = msg.angular_velocity, msg.linear_acceleration
        vec = [w.x, w.y, w.z, f.x, f.y, f.z, msg.angular_velocity_covariance[0], msg.linear_acceleration_covariance[0]]
    elif key == 'gnss_heading':
        vec = [msg.orientation.z, msg.orientation.w, msg.orientation_covariance[8]]
    elif key.startswith('gnss_'):
        c = msg.position_covariance
        vec = [msg.status.status, msg.latitude, msg.longitude, msg.altitude, c[0], c[4], c[8]]
    elif key == 'sensor_pump_pressure':
        vec = [msg.fluid_pressure, msg.variance]
    else:
        return (frame, tuple(msg.name)), np.asarray(msg.position, dtype=float)
    return (frame, ()), np.array([float(v) for v in vec])


def _deviation(a: np.ndarray, b: np.ndarray) -> float:
    """Largest |a - b|; equal NaNs (no fix) agree, a NaN against a number is infinite."""
    if a.shape != b.shape:
        return math.inf
    na, nb = np.isnan(a), np.isnan(b)
    if np.any(na != nb):
        return math.inf
    d = np.abs(a[~na] - b[~nb])
    return float(np.max(d)) if d.size else 0.0


class SensorReplay:
    """The recorded SensorSuite, rebuilt at the recording's start, stepped by a replay.

    Args:
        run: the run information (``sensors``, ``sensor_topics``, ``initial_sensor_state``,
            ``initial_sensor_step``, ``rate_hz``).
        model: the model the node's suite had (the recorded model, without payload).
        initial_step: the replayed Simulator's step count at the start (``initial_step``).
        hydraulic: the Simulator has the hydraulic circuit.
        events: the recording's sensor events (:attr:`Recording.sensor_events`).
        where: names the recording in a configuration error.
    """

    def __init__(self, run: Mapping[str, Any], model: Any, *, initial_step: int, hydraulic: bool, batch: int,
                 events: Sequence[Mapping[str, Any]] = (), where: str = 'recording') -> None:
        from excavator_dynamics.sensors import SensorSuite, parse_sensors
        config = parse_sensors(run['sensors'], where=f'{where}: sensors', model=model)
        self.suite = SensorSuite(config, model, physics_rate_hz=float(run['rate_hz']), hydraulic=hydraulic)
        self.suite.set_state(run['initial_sensor_state'])
        self.start = int(run.get('initial_sensor_step', initial_step))
        self.offset = self.start - int(initial_step)        # the sensors count across resets
        self.suite.attach(self.start, batch)
        self.keys = tuple(run['sensor_topics'])
        self.events = sorted((dict(e) for e in events), key=lambda e: int(e['step']))
        self._next_event = 0
        self.released: list[Any] = []

    def step(self, sim: Any, n: int, step: int) -> None:
        """``n`` steps of the Simulator from ``step`` (the recording's axis), the sensors' states recorded."""
        suite = self.suite
        sim.step(n, suite.ring, suite.period, step + self.offset)

    def release(self, now_ns: int, step: int) -> None:
        """A publication at ``now_ns``, step ``step`` (the recording's axis): the run-time changes made before
        it applied (each from the samples after its step, as the node did), then the samples whose latency has
        passed were published (and recorded)."""
        total = step + self.offset
        while self._next_event < len(self.events) and int(self.events[self._next_event]['step']) < total:
            event = self.events[self._next_event]
            if event.get('gnss_fix_status') is not None:
                self.suite.set_fix_status(event['gnss_fix_status'], int(event['step']))
            self._next_event += 1
        self.released.extend(s for samples in self.suite.release(now_ns) for s in samples)

    def compare(self, path: Any, run: Mapping[str, Any]) -> tuple[dict[str, float], dict[str, int], dict[str, int],
                                                                 int]:
        """The replayed samples against the recorded messages of each sensor topic.

        Returns:
            (largest deviation per topic key, 0 when exact and infinite when a sample is missing on either
            side or its frame differs; samples compared per key; samples missing per key; recorded samples
            from before the recording's start, not compared).
        """
        node, ns = run.get('node_name', topics_mod.NODE_NAME), run.get('namespace', '/')
        names = {topics_mod.resolve(topics_mod.BY_KEY[k].name, node_name=node, namespace=ns): k for k in self.keys}
        raw = read(path, topics=set(names))
        ts = typestore()
        start_ns = self.suite.stamp_ns(self.start)
        recorded: dict[str, dict[int, Any]] = {k: {} for k in self.keys}
        skipped = 0
        for name, t in raw.topics.items():
            key = names[name]
            for data in t.data:
                msg = deserialize(ts, data, t.msgtype)
                stamp = int(msg.header.stamp.sec) * NS_PER_S + int(msg.header.stamp.nanosec)
                if stamp <= start_ns:
                    skipped += 1            # taken before the recording started
                    continue
                recorded[key][stamp] = _message_fields(key, msg)
        replayed: dict[str, dict[int, Any]] = {k: {} for k in self.keys}
        for s in self.released:
            if s.key in replayed:
                replayed[s.key][int(s.stamp_ns)] = _sample_fields(s)
        deviation: dict[str, float] = {}
        compared: dict[str, int] = {}
        missing: dict[str, int] = {}
        for key in self.keys:
            got, want = replayed[key], recorded[key]
            common = sorted(set(got) & set(want))
            missing[key] = len(set(got) ^ set(want))
            compared[key] = len(common)
            dev = math.inf if missing[key] else 0.0
            for stamp in common:
                (frame_a, a), (frame_b, b) = got[stamp], want[stamp]
                dev = max(dev, math.inf if frame_a != frame_b else _deviation(a, b))
            deviation[key] = dev
        return deviation, compared, missing, skipped
