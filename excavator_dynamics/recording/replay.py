"""Re-running a recording (:func:`replay`) and finishing one whose writer was killed (:func:`recover`)."""
from __future__ import annotations

import os
import sys
from collections import defaultdict
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from excavator_dynamics.recording.fields import HYDRAULIC_SIGNALS, HYDRAULIC_STATE_SIGNALS, SIGNALS, STATE_SIGNALS
from excavator_dynamics.recording.load import load
from excavator_dynamics.recording.reader import BagError, read_streaming
from excavator_dynamics.recording.recorder import RUN_INFO_NAME, typestore
from excavator_dynamics.recording.runs import make_simulator, recorded_model, reset_simulator
from excavator_dynamics.recording.sensor_replay import SensorReplay, has_sensors

__all__ = ['ReplayResult', 'recover', 'replay']


@dataclass
class ReplayResult:
    """Largest absolute deviation of each signal between the recording and its re-run; with sensors, of
    each sensor topic's samples (``sensor_deviation``, by topic key: 0 when exact, infinite when a sample is
    missing on either side)."""

    deviation: dict[str, float]
    rows: int
    steps: int
    sensor_deviation: dict[str, float] = field(default_factory=dict)
    sensor_samples: dict[str, int] = field(default_factory=dict)     # compared, per topic key
    sensor_missing: dict[str, int] = field(default_factory=dict)     # in one of the two only, per topic key
    sensor_skipped: int = 0     # recorded samples taken before the recording started: not compared

    @property
    def state_deviation(self) -> float:
        return max((self.deviation[k] for k in STATE_SIGNALS + HYDRAULIC_STATE_SIGNALS if k in self.deviation),
                   default=0.0)

    @property
    def sensor_max_deviation(self) -> float:
        """The largest of :attr:`sensor_deviation` (0 without sensors)."""
        return max(self.sensor_deviation.values(), default=0.0)

    def __str__(self) -> str:
        lines = [f'replayed {self.steps} steps, compared {self.rows} publications', 'largest |deviation|:']
        for k, v in self.deviation.items():
            lines.append(f'  {k:<28} {v:.3e}' + ('   (state)' if k in STATE_SIGNALS + HYDRAULIC_STATE_SIGNALS else ''))
        if self.sensor_deviation:
            lines.append(f'sensors re-drawn ({self.sensor_skipped} recorded samples from before the start not '
                         'compared), largest |deviation|:')
            for k, v in self.sensor_deviation.items():
                missing = self.sensor_missing.get(k, 0)
                lines.append(f'  {k:<28} {v:.3e}   ({self.sensor_samples.get(k, 0)} samples'
                             + (f', {missing} missing)' if missing else ')'))
        return '\n'.join(lines)


def replay(path: str | os.PathLike[str], *, verbose: bool = False) -> ReplayResult:
    """Re-run a recording from its initial state with its applied commands (forces, or under hydraulic
    actuation the spools) at their steps.

    Returns:
        The largest deviation of each signal (state signals are exact, 1e-12, for any recording made
        from a deterministic Simulator); for a node's recording with sensors, each sensor topic's, its
        samples re-drawn from the recorded sensors' configuration and random state at the start, with the
        recorded run-time changes of ``gnss_fix_status`` (exact: 0), compared from the first sample taken
        after the recording started (docs/sensors.md).

    Raises:
        BagError: the recording has no run information or no applied commands channel.
    """
    rec = load(path)
    run = rec.info
    if 'initial_q' not in run:
        raise BagError(f'{path}: no initial state recorded (metadata {RUN_INFO_NAME!r}); cannot replay')
    sim = make_simulator(run)
    signals = SIGNALS + (HYDRAULIC_SIGNALS if sim.hydraulics is not None else ())
    if sim.hydraulics is not None:
        order = np.argsort(rec.applied_valve_step, kind='stable')
        cmd_steps, spools = rec.applied_valve_step[order], rec.applied_spools[order]

        def apply(i: int) -> None:
            sim.valve_command(spools[i].copy())
    else:
        order = np.argsort(rec.applied_step, kind='stable')
        cmd_steps = rec.applied_step[order]
        cmd_slew = rec.applied_slew_torque_nm[order]
        cmd_cyl = rec.applied_cylinder_forces_n[order]

        def apply(i: int) -> None:
            sim.command(slew_torque_nm=float(cmd_slew[i]), cylinder_forces_n=cmd_cyl[i].copy())
    got: dict[str, list[np.ndarray]] = defaultdict(list)
    ci = 0
    ncmd = len(cmd_steps)
    start = sim.step_count
    # the recording's step axis is the Simulator's count plus the steps before its last reset: a node's
    # ~/reset (~/recorder/resets) restarts the count at the reset state's step
    resets = sorted((int(e['step']), e['initial_q']) for e in rec.resets if int(e['step']) > start)
    ri, offset = 0, 0

    def now() -> int:
        return sim.step_count + offset
    rows = [i for i in range(len(rec)) if rec.step[i] >= start]
    sensors = None
    if has_sensors(run):
        gaps = np.diff(np.asarray(rec.step, dtype=np.int64))
        sensors = SensorReplay(run, recorded_model(run), initial_step=start, hydraulic=sim.hydraulics is not None,
                               batch=int(gaps.max()) if gaps.size else 1, events=rec.sensor_events, where=str(path))
    if verbose:
        print(f'replaying {len(rows)} publications, {ncmd} commands, {len(resets)} resets', file=sys.stderr)
    for i in rows:
        target = int(rec.step[i])
        # Commands apply from their step on; a snapshot at step k is taken after the step into k and
        # before commands given at k (the recorder's order: node and simulate both publish, then command).
        while now() < target:
            while ci < ncmd and cmd_steps[ci] <= now():
                apply(ci)
                ci += 1
            if ri < len(resets) and resets[ri][0] == now() + 1:    # the node reset instead of stepping
                sim = reset_simulator(run, resets[ri][1])
                offset, ri = resets[ri][0], ri + 1
                continue
            nxt = target if ci >= ncmd else min(target, int(cmd_steps[ci]))
            if ri < len(resets):
                nxt = min(nxt, resets[ri][0] - 1)
            if sensors is not None:
                sensors.step(sim, max(1, nxt - now()), now())
            else:
                sim.step(max(1, nxt - now()))
        if sensors is not None:
            sensors.release(int(rec.time_ns[i]), now())
        snap = sim.snapshot()
        for s in signals:
            got[s.recording].append(np.ravel(getattr(snap, s.snapshot)).astype(float))
    dev: dict[str, float] = {}
    sel = np.asarray(rows, dtype=np.int64)
    for key in (s.recording for s in signals):
        recorded = np.asarray(getattr(rec, key), dtype=float)
        if len(recorded) != len(rec) or not got[key]:
            continue
        diff = np.abs(np.array(got[key]).reshape(recorded[sel].shape) - recorded[sel])
        dev[key] = float(np.max(diff)) if diff.size else 0.0
    result = ReplayResult(dev, len(rows), int(now() - start))
    if sensors is not None:
        (result.sensor_deviation, result.sensor_samples, result.sensor_missing,
         result.sensor_skipped) = sensors.compare(path, run)
    return result


#: The first bytes of every MCAP file (the MCAP specification, "Magic").
MCAP_MAGIC = b'\x89MCAP0\r\n'


def recover(path: str | os.PathLike[str], out_path: str | os.PathLike[str]) -> int:
    """Rewrite a file whose writer was killed (no summary) into a finished one; return the messages kept."""
    from mcap.writer import Writer

    with open(path, 'rb') as f:
        if f.read(len(MCAP_MAGIC)) != MCAP_MAGIC:
            raise BagError(f'{path}: not an MCAP file (it does not begin with the MCAP magic): nothing to recover')
    raw = read_streaming(Path(path), None)
    if not raw.channels:
        raise BagError(f'{path}: no channel in the readable part of the file: nothing to recover')
    ts = typestore()
    with open(out_path, 'wb') as f:
        w = Writer(f)
        w.start(profile='ros2', library='excavator_dynamics bag recover')
        for name, meta in raw.metadata.items():
            w.add_metadata(name, meta)
        schema_ids: dict[str, int] = {}
        chan_ids: dict[str, int] = {}
        for topic, msgtype in raw.channels.items():
            if msgtype not in schema_ids:
                text, _ = ts.generate_msgdef(msgtype, ros_version=2)
                schema_ids[msgtype] = w.register_schema(msgtype, 'ros2msg', text.encode())
            chan_ids[topic] = w.register_channel(topic, 'cdr', schema_ids[msgtype],
                                                 {'offered_qos_profiles': raw.qos.get(topic, '')})
        rows = sorted(((log_time, topic, data) for topic, t in raw.topics.items()
                       for log_time, data in zip(t.log_time_ns, t.data, strict=True)), key=lambda r: r[0])
        for log_time, topic, data in rows:
            w.add_message(chan_ids[topic], log_time=log_time, data=bytes(data), publish_time=log_time)
        w.finish()
    return len(rows)


