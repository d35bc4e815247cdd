"""Runs and their recordings: the run information a recording carries about its Simulator
(:func:`scenario_run_info`), the Simulator rebuilt from it (:func:`make_simulator`, for replay), and a
scenario run offline and recorded as the node records (:func:`simulate`, ``excavator simulate``).
"""
from __future__ import annotations

import json
import os
import sys
import tempfile
import time
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from excavator_dynamics.conventions import R_REP_PAPER, VALVE_COMMAND_NAMES
from excavator_dynamics.dynamics.model import ExcavatorModel, load_model
from excavator_dynamics.recording.recorder import Recorder, run_info, typestore
from excavator_dynamics.sim.control import feedforward_pd, pd_gains, spool_from_joint_error
from excavator_dynamics.sim.scenarios import Scenario, get_scenario
from excavator_dynamics.sim.simulator import Simulator
from excavator_dynamics.soil import SoilModel, load_soil

__all__ = ['INITIAL_STATE_KEYS', 'initial_state_info', 'make_simulator', 'recorded_model', 'scenario_run_info',
           'simulate']


def _model_text(model: ExcavatorModel) -> str | None:
    """The model file's text (recorded so that a replay needs no file), or None if it cannot be read."""
    src = model.params.source
    try:
        return Path(src).read_text() if src else None
    except OSError:
        return None


def scenario_run_info(sim: Simulator, model: ExcavatorModel, *, scenario: str | None = None,
                      publish_rate_hz: float, soil: Mapping[str, Any] | None = None,
                      **extra: Any) -> dict[str, str]:
    """The recorder's run information for a Simulator: what :func:`make_simulator` rebuilds it from.

    ``model`` is the model the Simulator was made from (its file and options); the payload is the
    Simulator's own (``sim.model``). Its state part is :func:`initial_state_info`'s.
    """
    if sim.hydraulics is not None:
        extra = {'actuation': sim.actuation, **extra}
    info = run_info(sim, model, scenario=scenario, publish_rate_hz=float(publish_rate_hz),
                    foundation=model.foundation, soil_foundation=model.soil_foundation,
                    model_source=model.params.source, model_yaml=_model_text(model),
                    soil=None if soil is None else dict(soil), **extra)
    return {**info, **initial_state_info(sim)}


def initial_state_info(sim: Simulator, *, time_s: float | None = None, sensors: Any = None,
                       total_steps: int | None = None) -> dict[str, str]:
    """The part of the run information that is the Simulator's state when a recording starts (keys
    :data:`INITIAL_STATE_KEYS`): its step count, the stamp of that state, q, qd, the held command, the
    payload and a hydraulic circuit's state (pressures, spools), so that a recording started mid-run
    replays exactly.

    Args:
        time_s: the stamp (s) of this state on the recording's clock; default the Simulator's own time.
            The node's stamps run on across resets while the Simulator's step count restarts, so it
            passes its own: ``bag.load`` numbers the published states ``initial_step + (stamp -
            initial_time_s) * rate``.
        sensors: the node's SensorSuite: its random state now (``initial_sensor_state``) and the step it
            counts from (``initial_sensor_step``, ``total_steps``), so that a replay re-draws the same noise.
    """
    info = {k: v for k, v in run_info(sim).items() if k in INITIAL_STATE_KEYS}
    if time_s is not None:
        info['initial_time_s'] = json.dumps(float(time_s))
    info['payload_mass_kg'] = json.dumps(float(sim.data.payload_mass_kg))
    info['payload_centre_m'] = json.dumps([float(v) for v in sim.data.payload_centre_m])
    if sim.hydraulics is not None:
        info['initial_hydraulic_state'] = json.dumps([float(v) for v in sim.hydraulics.state])
    if sensors is not None:
        step = int(sim.step_count if total_steps is None else total_steps)
        info['initial_sensor_state'] = json.dumps(sensors.state(step))
        info['initial_sensor_step'] = json.dumps(step)
    return info


#: The run information's keys that :func:`initial_state_info` gives (the rest describe the run, not its state).
INITIAL_STATE_KEYS = ('initial_step', 'initial_time_s', 'initial_q', 'initial_qd', 'initial_command',
                      'payload_mass_kg', 'payload_centre_m', 'initial_hydraulic_state', 'initial_sensor_state',
                      'initial_sensor_step')


def recorded_model(info: Mapping[str, Any]) -> ExcavatorModel:
    """The model of a recording: its model file's recorded text (else its path) and options (without payload)."""
    options = {key: info[key] for key in ('foundation', 'soil_foundation') if key in info}
    text = info.get('model_yaml')
    if not text:
        return load_model(info.get('model_source'), **options)
    name = os.path.basename(str(info.get('model_source') or '')) or 'excavator.yaml'
    with tempfile.TemporaryDirectory(prefix='excavator_model_') as folder:   # under the file's own name: the
        path = os.path.join(folder, name)                                   # URDF's comment names it
        with open(path, 'w') as f:
            f.write(text)
        return load_model(path, **options)


def reset_simulator(info: Mapping[str, Any], initial_q: Any) -> Simulator:
    """The Simulator of a recording at rest at ``initial_q`` (the generalized coordinates), as a node's
    ``~/reset`` leaves it: its soil as configured, holding the pose (what replay continues from after a reset
    recorded on ``~/recorder/resets``, and where :func:`make_simulator` starts)."""
    model = recorded_model(info)
    if info.get('payload_mass_kg'):
        model = model.with_payload(float(info['payload_mass_kg']), np.asarray(info.get('payload_centre_m', [0, 0, 0])))
    soil = None if info.get('soil') is None else SoilModel(info['soil'])
    return Simulator(model, rate_hz=float(info['rate_hz']),
                     initial_joint_positions=np.asarray(initial_q, dtype=float)[model.joint_index],
                     soil=soil, actuation=info.get('actuation', 'force'))


def make_simulator(info: Mapping[str, Any]) -> Simulator:
    """Rebuild the Simulator a recording was made with, at its initial state (for replay).

    ``info`` is the decoded ``excavator_dynamics`` metadata: model file text (or path), foundation,
    rate, initial q and qd, payload, soil (its complete, recorded configuration), actuation and the
    circuit's state (pressures, spools; the hydraulic parameters are the recorded model file's).
    """
    q0 = np.asarray(info['initial_q'], dtype=float)
    sim = reset_simulator(info, q0)
    qd0 = np.asarray(info.get('initial_qd', np.zeros(sim.model.dof)), dtype=float)
    if not (np.array_equal(sim.q, q0) and np.array_equal(sim.qd, qd0)):
        sim.set_state(q0, qd0)                              # a recording started mid-run
    if int(info.get('initial_step', 0)):
        sim.step_count = int(info['initial_step'])        # ... on the same clock
    held = info.get('initial_command')
    if sim.hydraulics is not None:
        sim.hydraulics.state[:] = np.asarray(info['initial_hydraulic_state'], dtype=float)
    elif held:
        sim.command(slew_torque_nm=float(held['slew_torque_nm']),
                    cylinder_forces_n=np.asarray(held['cylinder_forces_n'], dtype=float))
    return sim


class _Progress:
    """A one-line progress bar on a terminal (stderr)."""

    def __init__(self, total: int, enabled: bool, label: str) -> None:
        self.total, self.enabled, self.label = max(total, 1), enabled, label
        self.last = -1.0
        self.t0 = time.perf_counter()

    def update(self, done: int, sim_time_s: float) -> None:
        if not self.enabled:
            return
        now = time.perf_counter()
        if now - self.last < 0.1 and done < self.total:
            return
        self.last = now
        frac = done / self.total
        bar = '#' * int(30 * frac)
        rtf = sim_time_s / max(now - self.t0, 1e-9)
        sys.stderr.write(f'\r{self.label} [{bar:<30}] {100 * frac:5.1f}%  t = {sim_time_s:7.3f} s  '
                         f'x{rtf:5.1f} real time')
        if done >= self.total:
            sys.stderr.write('\n')
        sys.stderr.flush()


def simulate(scenario: str | Scenario, out_path: str | os.PathLike[str], progress: bool | None = None, *,
             scenarios_path: str | os.PathLike[str] | None = None, duration_s: float | None = None,
             record_tf: bool = True, **recorder_options: Any) -> Path:
    """Run ``scenario`` on the Simulator (no ROS graph) and record it in the node's MCAP layout.

    Per physics step k (as the node does): publish the snapshot when k is a multiple of the publication
    period (k = 0 included), then, when k is a multiple of the control period, compute the command from
    the state at k, hand it to the Simulator (it acts from step k on) and record it as received on the
    command topics and as applied; then step.

    Args:
        scenario: a name in the scenarios file or a :class:`Scenario`.
        out_path: the .mcap file (a taken name gets a number: the path written is returned).
        progress: a progress bar on stderr (default: when stderr is a terminal).
        scenarios_path: another scenarios file.
        duration_s: override the scenario's duration.
        record_tf: write /tf.
        **recorder_options: passed to :class:`~excavator_dynamics.recording.recorder.Recorder`.
    """
    sc = get_scenario(scenario, scenarios_path) if isinstance(scenario, str) else scenario
    duration = sc.duration_s if duration_s is None else float(duration_s)
    pub_every = sc.steps_per(sc.publish_rate_hz, 'publish_rate_hz')
    ctl_every = sc.steps_per(sc.control_rate_hz, 'control_rate_hz')
    model = load_model(sc.model_file, foundation=sc.foundation, soil_foundation=sc.soil_foundation)
    q_init = np.array([c[0] for c in sc.reference.coefficients])
    soil = None if sc.soil is None else load_soil(model, overrides=sc.soil)
    sim = Simulator(model, rate_hz=sc.rate_hz, initial_joint_positions=q_init, soil=soil, actuation=sc.actuation)
    info = scenario_run_info(sim, model, scenario=sc.name, publish_rate_hz=sc.publish_rate_hz,
                             soil=None if soil is None else soil.config,
                             control_rate_hz=sc.control_rate_hz, duration_s=duration)
    ts = typestore()
    f64 = ts.types['std_msgs/msg/Float64']
    f64ma = ts.types['std_msgs/msg/Float64MultiArray']
    layout = ts.types['std_msgs/msg/MultiArrayLayout'](
        dim=[ts.types['std_msgs/msg/MultiArrayDimension'](label='cylinder', size=3, stride=3)], data_offset=0)
    valve_layout = ts.types['std_msgs/msg/MultiArrayLayout'](
        dim=[ts.types['std_msgs/msg/MultiArrayDimension'](label=','.join(VALVE_COMMAND_NAMES), size=4, stride=4)],
        data_offset=0)
    t_cyl, t_slew = 'std_msgs/msg/Float64MultiArray', 'std_msgs/msg/Float64'
    total = round(duration * sc.rate_hz)
    bar = _Progress(total, sys.stderr.isatty() if progress is None else progress, sc.name)
    rate_num = sc.rate_hz

    def t_ns(step: int) -> int:
        return round(step * 1_000_000_000 / rate_num)

    gains = pd_gains(model, sc.reference, frequency_hz=sc.frequency_hz, damping_ratio=sc.damping_ratio)
    rec = Recorder(out_path, model=model, info=info, tf=record_tf, **recorder_options)
    terrain_every = round(sc.terrain_period_s * sc.rate_hz) if sc.terrain_period_s > 0 else 0

    def record_terrain(k: int) -> None:
        rec.record_terrain(t_ns(k), soil.terrain.points(stride=sc.terrain_stride) @ R_REP_PAPER.T)  # to odom

    try:
        for k in range(total + 1):
            if soil is not None and (k == 0 or (terrain_every and k % terrain_every == 0)):
                record_terrain(k)
            if k % pub_every == 0:
                rec.write(t_ns(k), sim.snapshot())
            if k == total:
                break
            if k % ctl_every == 0 and sim.hydraulics is not None:
                # through the valves: the spools from the joint error, recorded as ~/valve_commands
                # would carry them (slew, boom, arm, bucket), and as applied
                spools = spool_from_joint_error(sim.model, sim.hydraulics.params, sim.time_s, sim.q,
                                                reference=sc.reference, gain_per_m=sc.spool_gain_per_m)
                valves = f64ma(layout=valve_layout, data=spools.copy())
                rec.record_command('valve_commands', t_cyl, bytes(ts.serialize_cdr(valves, t_cyl)),
                                   receive_time_ns=t_ns(k), effective_step=sim.step_count, receive_wall_time_ns=0)
                sim.valve_command(spools)
                rec.record_applied_valve_command(sim.step_count, spools, time_ns=t_ns(k))
            elif k % ctl_every == 0:
                slew, cyl = feedforward_pd(model, sim.time_s, sim.q, sim.qd, reference=sc.reference,
                                           gains=gains)
                now = t_ns(k)
                rec.record_command('cylinder_forces', t_cyl,
                                   bytes(ts.serialize_cdr(f64ma(layout=layout, data=cyl.copy()), t_cyl)),
                                   receive_time_ns=now, effective_step=sim.step_count, receive_wall_time_ns=0)
                rec.record_command('slew_torque', t_slew, bytes(ts.serialize_cdr(f64(data=slew), t_slew)),
                                   receive_time_ns=now, effective_step=sim.step_count, receive_wall_time_ns=0)
                sim.command(slew_torque_nm=slew, cylinder_forces_n=cyl)
                rec.record_applied_command(sim.step_count, slew, cyl, time_ns=now)
            sim.step(1)
            bar.update(k + 1, sim.time_s)
    finally:
        rec.close()
    if rec.error is not None:
        raise rec.error
    return rec.path
