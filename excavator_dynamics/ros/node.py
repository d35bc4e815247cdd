"""The ``excavator_sim`` node: a thin rclpy adapter over :class:`excavator_dynamics.sim.simulator.Simulator`.

Time and threads::

    executor thread (rclpy)            physics thread (excavator_dynamics.sim.pacing.PacingLoop)
    -----------------------            ------------------------------------------------------------
    ~/cylinder_forces, ~/slew_torque    sleeps to the wall-clock time of the next batch's last step
      -> validate, latch as pending      (sim time / real_time_factor); then, under the sim lock,
    ~/step, ~/reset, ~/pause,            for the batch (the steps up to the next publication):
    ~/record, parameter changes            the pending command (or the fallback, CommandPolicy),
      -> under the sim lock                sim.step(batch), divergence check, publish

When a command applies: a command received while the physics thread sleeps applies from the first step of
the next batch, which is the step right after the last published state (at 1 kHz physics and 250 Hz
publication, a batch is 4 steps). A command answering the state stamped T therefore applies from sim time T
if it arrives before the wall-clock time of T + one publication period, and one period later otherwise.
In lock-step (paused, ``~/step`` or :meth:`ExcavatorSimNode.step`) it applies from the next step.

Sim time: the stamp of every message and ``/clock`` is ``(steps since start) / physics_rate_hz``, in integer
nanoseconds. ``~/reset`` restores the initial state but sim time keeps counting (a reset takes one step of
sim time), so ``/clock`` strictly increases.
"""
from __future__ import annotations

import json
import threading
import traceback
from typing import Any

import numpy as np
import rclpy
from rcl_interfaces.msg import SetParametersResult
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import QoSProfile
from rclpy.serialization import serialize_message
from std_msgs.msg import String, UInt32
from std_srvs.srv import SetBool, Trigger

from excavator_dynamics.conventions import R_REP_PAPER, physics_clock
from excavator_dynamics.recording import topics as tp
from excavator_dynamics.recording.hooks import RecorderHooks
from excavator_dynamics.ros import parameters as prm
from excavator_dynamics.ros.command_inbox import COMMAND_QUEUE_DEPTH, CommandInbox
from excavator_dynamics.ros.parameter_service import ExplainingParameterService
from excavator_dynamics.ros.physics_thread import PhysicsThread
from excavator_dynamics.ros.publication import StatePublication, topic_qos, topic_type
from excavator_dynamics.ros.recording_hooks import NodeRecording, node_run_info, open_mcap_recorder
from excavator_dynamics.ros.shutdown import signals_deferred
from excavator_dynamics.ros.tf_publisher import make_tf_publisher
from excavator_dynamics.sim.command_policy import CommandPolicy
from excavator_dynamics.sim.pacing import PacingLoop, batch_steps
from excavator_dynamics.sim.stepping import SteppedSimulation

#: After this long in the constructor (s), the node says once that it is compiling its kernels.
COMPILE_NOTICE_AFTER_S = 2.0


#: The node's service queues: deep enough that a burst of requests waits for the executor instead of being
#: dropped (a caller must keep its own client queue that deep too: docs/node.md, *Calling the services in
#: bursts*).
SERVICE_QOS = QoSProfile(depth=1000)


class ExcavatorSimNode(Node):
    """The simulator node. See docs/node.md for topics, services and parameters.

    Args:
        node_name: the node's name (``excavator_sim``).
        namespace: the node's namespace.
        context: the rclpy context (default: the global one).
        parameter_overrides: parameters to set at declaration, as for ``rclpy.node.Node``.
        recorder: a :class:`~excavator_dynamics.recording.hooks.RecorderHooks` whose hooks the node calls
            (``write`` at every publication, the applied and received commands, the terrain, ...).
        start_physics_thread: False leaves stepping to :meth:`step` until :meth:`start_physics`.
        cli_args: ROS command-line arguments (``--ros-args ...``).
    """

    _physics: PhysicsThread | None = None          # until the constructor has made them (a failed start)
    recording: NodeRecording | None = None

    def __init__(self, node_name: str = tp.NODE_NAME, *, namespace: str | None = None,
                 context: rclpy.context.Context | None = None,
                 parameter_overrides: list[Parameter] | None = None, recorder: RecorderHooks | None = None,
                 start_physics_thread: bool = True, cli_args: list[str] | None = None) -> None:
        super().__init__(node_name, namespace=namespace, context=context, cli_args=cli_args,
                         parameter_overrides=parameter_overrides, start_parameter_services=False,
                         automatically_declare_parameters_from_overrides=True)   # parameters.declare
        self._parameter_service = ExplainingParameterService(self)
        p = prm.declare(self)
        notice = threading.Timer(COMPILE_NOTICE_AFTER_S, lambda: self.get_logger().info(
            'compiling the numba kernels of this configuration (its first start: about 30-60 s, up to 2 min on '
            'a slower machine of this kind; then about 3 s; `make setup` compiles the defaults\' ahead, '
            '`excavator warm` every configuration\'s)'))
        notice.daemon = True
        notice.start()
        try:
            from excavator_dynamics.dynamics.model import load_model
            self.model = load_model(p['model_file'] or None, machine=None if p['model_file'] else p['machine'],
                                    foundation=p['foundation'], soil_foundation=p['soil_foundation'])
            self._rate = physics_clock(p['physics_rate_hz'])
            self._soil = _make_soil(self.model, p['soil_resistance'], p['soil_file'])
            initial_q_rad = [float(v) for v in p['initial_joint_positions']]
            reason = prm.pose_refusal(initial_q_rad, self.model.joint_limits_rad, tuple(self.model.joint_names))
            if reason:
                raise ValueError(f'parameter {reason}')
            self._actuation = p['actuation']
            frames = {k: p[k] for k in ('odom_frame_id', 'base_frame_id', 'tip_frame_id')}
            self.settings = prm.NodeSettings(initial_q_rad=initial_q_rad, terrain_stride=int(p['terrain_stride']),
                                             frames=frames, gnss_fix_status=p['gnss_fix_status'])
            """The node's own run-time settings (parameters.NodeSettings)."""
            sim = self._make_sim()
            self.sensors = _make_sensors(p, self.model, float(self._rate))
            """The SensorSuite with ``sensors: true`` (docs/sensors.md), else None."""
        finally:
            notice.cancel()

        self._lock = threading.RLock()       # guards the simulator
        self.physics_error: BaseException | None = None
        """What ended the physics thread, if it failed (the node then shuts its context down)."""
        self._resume_on_reset = False        # a divergence under `pause` paused a running node: reset runs it
        self.recording = NodeRecording(self._lock, lambda: self.sim_time_ns, self.get_logger().info,
                                       lambda: self.core.step_offset)
        self.inbox = CommandInbox(self.get_logger(), lambda: self.sim_time_ns, self.recording,
                                  cylinder_force_limits_n=p['cylinder_force_limits_n'],
                                  slew_torque_limit_nm=p['slew_torque_limit_nm'], actuation=p['actuation'])
        self.policy = CommandPolicy(
            sim, timeout_steps=prm.period_in_steps(p['command_timeout_s'], float(self._rate)),
            timeout_policy=p['command_timeout_policy'], hold_frequency_hz=p['hold_frequency_hz'],
            hold_damping_ratio=p['hold_damping_ratio'], on_applied=self.recording.on_applied,
            on_valves_applied=self.recording.on_valves_applied, slew_torque_limit_nm=p['slew_torque_limit_nm'],
            cylinder_force_limits_n=p['cylinder_force_limits_n'], on_hold_saturated=self._on_hold_saturated)
        self.core = SteppedSimulation(
            sim, self.policy, rate_hz=self._rate,
            steps_per_publish=prm.steps_per_publish(p['publish_rate_hz'], p['physics_rate_hz']),
            pending=self.inbox.take, publish=self._publish_state, publish_terrain=self._publish_terrain,
            on_timeout=self._on_timeout, on_divergence=self._on_divergence,
            speed_limit=float(p['divergence_speed_limit']), divergence_policy=p['divergence_policy'],
            terrain_steps=prm.period_in_steps(p['terrain_period_s'], float(self._rate)))
        self.pacing = PacingLoop(
            dt_s=1.0 / float(self._rate), batch_steps=batch_steps(self.steps_per_publish, 1.0 / float(self._rate)),
            total_steps=lambda: self.total_steps, advance=self._advance,
            real_time_factor=p['real_time_factor'], on_report=self._on_rtf_report,
            on_behind=self._on_behind, lockstep=self._step_slice)
        """The physics thread's pacing loop (its lateness record, its achieved real-time factor)."""
        self.pacing.paused = bool(p['start_paused'])
        self._physics = PhysicsThread(self.pacing.run, self.pacing.wake, self._on_physics_failure)
        self.core.sampler = self.sensors        # sampled at its steps, released at the publications
        self._run_time = prm.RunTime(core=self.core, pacing=self.pacing, policy=self.policy, inbox=self.inbox,
                                     settings=self.settings, rate_hz=float(self._rate), sensors=self.sensors)
        self.requested_steps = 0
        """Steps ``~/step`` asked for that the physics thread has not done yet (a pause or a reset ends them)."""
        self.set_recorder(recorder)

        self.publication = StatePublication(self, joint_names=tuple(self.model.joint_names),
                                            cylinder_names=tuple(self.model.cylinder_names),
                                            frames=self.settings.frames, terrain=self._soil is not None,
                                            clock_topic=p['clock_topic'], actuation=p['actuation'])
        if self.sensors is not None:
            self.publication.add_sensors(self, self.sensors)
        for key, callback in (('cylinder_forces', self.inbox.on_cylinder_forces),
                              ('slew_torque', self.inbox.on_slew_torque),
                              ('valve_commands', self.inbox.on_valve_commands), ('step', self.on_step)):
            qos = topic_qos(key)
            qos.depth = max(qos.depth, COMMAND_QUEUE_DEPTH)
            self.inbox.subscriptions[key] = self.create_subscription(   # commands as CDR bytes: see on_*
                topic_type(key), tp.BY_KEY[key].name, callback, qos, raw=key != 'step')
        self.create_service(Trigger, '~/reset', self._on_reset, qos_profile=SERVICE_QOS)
        self.create_service(SetBool, '~/pause', self._on_pause, qos_profile=SERVICE_QOS)
        self.create_service(SetBool, '~/record', self._on_record, qos_profile=SERVICE_QOS)
        if p['record_path']:
            from excavator_dynamics.recording.recorder import RecorderError
            try:
                self.start_recording(p['record_path'])
            except RecorderError as exc:
                raise ValueError(f'parameter record_path: {exc}') from None
        self.add_on_set_parameters_callback(self._on_set_parameters)

        urdf = self.urdf
        self.publication.robot_description(urdf)
        self._tf = make_tf_publisher(self, urdf, tuple(self.model.joint_names),
                                     time_ns=self.sim_time_ns, odom_frame=self.settings.frames['odom_frame_id'],
                                     base_frame=self.settings.frames['base_frame_id'])
        with self._lock:
            self.policy.engage_fallback()
            self._publish_state()
            self._publish_terrain()

        if start_physics_thread:
            self.start_physics()
        self.get_logger().info(
            f'{p["foundation"]} foundation, physics {float(self._rate):g} Hz, publishing '
            f'{float(self._rate) / self.steps_per_publish:g} Hz, real_time_factor {p["real_time_factor"]:g}, '
            f'{p["actuation"]} actuation{", paused" if self.paused else ""}')

    @property
    def urdf(self) -> str:
        """The robot description: the model's URDF, with the sensors' mounts as fixed frames."""
        return self.model.to_urdf(extra_frames=() if self.sensors is None else tuple(self.sensors.urdf_frames()))

    @property
    def frames(self) -> dict[str, str]:
        """The frame ids the messages carry (run-time parameters)."""
        return self.settings.frames

    def _on_set_parameters(self, parameters: list[Parameter]) -> SetParametersResult:
        """Refuse a change with its reason, or apply each under the lock (its ParamSpec's ``apply``)."""
        changes = {q.name: q.value for q in parameters}
        now = prm.current(self)
        reason = prm.refusal(now, changes, self.model.joint_limits_rad, tuple(self.model.joint_names))
        if reason:
            return SetParametersResult(successful=False, reason=reason)
        with self._lock:
            prm.apply_changes(self._run_time, now, changes)
            if 'gnss_fix_status' in changes:
                self._record_sensor_event(gnss_fix_status=changes['gnss_fix_status'])
        return SetParametersResult(successful=True)

    def _record_sensor_event(self, **event: Any) -> None:
        """A run-time change of the sensors into the recording, if any (lock held): a std_msgs/String of JSON
        on ``~/recorder/sensor_events`` with the sensors' step count now (samples after it have the change),
        which ``bag.replay`` applies at that step (docs/sensors.md)."""
        recorder = self.recording.recorder
        if recorder is None or self.sensors is None:
            return
        from excavator_dynamics.recording.writer import SENSOR_EVENTS_MSGTYPE, SENSOR_EVENTS_TOPIC
        data = json.dumps({'step': int(self.total_steps), **event})
        recorder.record_raw(SENSOR_EVENTS_TOPIC, SENSOR_EVENTS_MSGTYPE, self.sim_time_ns,
                            serialize_message(String(data=data)))

    # ------------------------------------------------------------------ commands (executor thread)
    @property
    def accepted_command_count(self) -> int:
        return self.inbox.accepted_count

    @property
    def rejected_command_count(self) -> int:
        return self.inbox.rejected_count

    def on_step(self, msg: UInt32) -> None:
        """``~/step``: advance N physics steps while paused, on the physics thread in slices of a batch (so
        services and signals get through between them; ``~/pause`` or ``~/reset`` ends the request)."""
        raw = self.inbox.raw(msg)
        if not self.paused:
            if self.inbox.may_warn('step'):
                self.get_logger().warning('~/step ignored: the simulation is running (pause it first)')
            self.inbox.log('step', raw, None, 'ignored: not paused')
            return
        self.inbox.log('step', raw, self.core.sim.step_count)
        with self._lock:
            self.requested_steps += int(msg.data)
        self.pacing.wake()

    def _step_slice(self) -> bool:
        """The physics thread's share of ``~/step``: one batch of the steps asked for, under the lock; after
        the last, the state is published if that step is not a publication step. False if none are asked."""
        with self._lock:
            n = min(self.requested_steps, self.pacing.batch_steps)
            if n <= 0 or not self.paused:
                return False
            done = self.core.steps(n, self.pacing.batch_steps)
            self.requested_steps = self.requested_steps - n if done == n else 0     # a divergence ends it
            if not self.requested_steps and not self.core.diverged and self.total_steps % self.steps_per_publish:
                self._publish_state()
            return True

    # ------------------------------------------------------------------ services
    def _on_reset(self, request: Trigger.Request, response: Trigger.Response) -> Trigger.Response:
        self.reset()
        response.success = True
        response.message = f'reset to the initial state at sim time {self.sim_time_ns * 1e-9:.6f} s'
        return response

    def _on_pause(self, request: SetBool.Request, response: SetBool.Response) -> SetBool.Response:
        self.pause(bool(request.data))
        response.success = True
        response.message = f'{"paused" if request.data else "running"} at sim time {self.sim_time_ns * 1e-9:.6f} s'
        return response

    # ------------------------------------------------------------------ public control
    @property
    def simulator(self) -> Any:
        """The :class:`Simulator` (hold :attr:`lock` while touching it from another thread)."""
        return self.core.sim

    @property
    def lock(self) -> threading.RLock:
        """The lock that guards the simulator."""
        return self._lock

    @property
    def paused(self) -> bool:
        return self.pacing.paused

    @property
    def diverged(self) -> bool:
        """True after a divergence under the ``pause`` policy, until :meth:`reset`."""
        return self.core.diverged

    @property
    def divergence_count(self) -> int:
        return self.core.divergence_count

    @property
    def held_pose(self) -> np.ndarray | None:
        """The joint pose the hold policy is holding (rad), or None while a live command drives the node."""
        return self.policy.held_pose

    @property
    def timeout_count(self) -> int:
        return self.policy.timeout_count

    @property
    def publish_count(self) -> int:
        return self.publication.count

    @property
    def achieved_real_time_factor(self) -> float:
        return self.pacing.achieved_real_time_factor

    @property
    def steps_per_publish(self) -> int:
        return self.core.steps_per_publish

    @property
    def total_steps(self) -> int:
        """Physics steps since start, across resets (sim time = total_steps / physics_rate_hz)."""
        return self.core.total_steps

    @property
    def sim_time_ns(self) -> int:
        """The published sim time (ns): monotonic across resets."""
        return self.core.time_ns()

    @property
    def physics_rate_hz(self) -> float:
        return float(self._rate)

    def lateness_s(self) -> np.ndarray:
        """How late each batch of physics steps started in real-time mode (s), oldest first."""
        return self.pacing.lateness_s()

    def start_physics(self) -> None:
        """Start the physics thread (done by the constructor unless ``start_physics_thread=False``)."""
        assert self._physics is not None, 'the node was not constructed'
        self._physics.start()

    def stop_physics(self) -> None:
        """Stop the physics thread (idempotent); :meth:`destroy_node` does it too."""
        if self._physics is not None:
            self._physics.stop()

    def destroy_node(self) -> None:
        """Stop the physics, destroy the ROS entities, then finish the recording (its log lines then go to
        the console only: after a shutdown the context can no longer publish them on /rosout)."""
        self.stop_physics()
        super().destroy_node()
        self.stop_recording()

    def pause(self, paused: bool = True) -> None:
        """Pause or resume the physics; either ends the steps ``~/step`` asked for."""
        with self._lock:
            self.requested_steps = 0
            self.pacing.set_paused(paused)

    def step(self, n: int = 1) -> None:
        """Advance ``n`` physics steps now, publishing at the usual publication steps and after the last.

        Meant for a paused node (deterministic lock-step); on a running node the steps add to the paced ones.
        """
        with self._lock:
            self.core.steps(n, self.pacing.batch_steps)
            if n and not self.core.diverged and self.total_steps % self.steps_per_publish:
                self._publish_state()

    def reset(self) -> None:
        """Back to the initial state (``initial_joint_positions``), commands cleared, fallback engaged."""
        with self._lock:
            self.requested_steps = 0
            self.inbox.clear('cleared by ~/reset')
            if self.core.diverged and self._resume_on_reset:
                self.pacing.set_paused(False)
            self.core.reset(self._make_sim() if self.settings.initial_q_rad != self._sim_initial_q else None)
            self.recording.record_reset(self.simulator.q)
            self.pacing.anchor()
            self._publish_state()
            self._publish_terrain()
        self.pacing.wake()

    # ------------------------------------------------------------------ recording
    def set_recorder(self, recorder: RecorderHooks | None) -> None:
        """Set (or clear, with None) the recorder: the node calls its hooks (:class:`RecorderHooks`), the first
        ``set_run_info`` with the run as the node's own recordings describe it and the state it starts from
        (what a replay re-runs from, the sensors' random state included)."""
        from excavator_dynamics.recording.runs import initial_state_info
        with self._lock:
            if recorder is not None:
                recorder.set_run_info({
                    **node_run_info(self.simulator, self.model, sensors=self.sensors,
                                    publish_rate_hz=self.physics_rate_hz / self.steps_per_publish),
                    **initial_state_info(self.simulator, time_s=self.sim_time_ns * 1e-9, sensors=self.sensors,
                                         total_steps=self.total_steps)})
            self.recording.set(recorder)

    def start_recording(self, path: str) -> str:
        """Record to the MCAP file `path` from the next publication; returns the path written (a taken name
        gets a number: ``run.mcap``, ``run_1.mcap``, ...). If writing fails later (a full disk), the recorder
        logs it once at ERROR, stops recording and the node keeps simulating; ``~/record`` reports it.

        Raises:
            RecorderError: the file cannot be created (the message names it).
        """
        self.stop_recording()
        from excavator_dynamics.recording.runs import initial_state_info
        # The file is created and its header and schemas written off the lock, so the physics runs on
        # meanwhile; the state the recording starts from is taken under it, just before the first snapshot.
        # A file once created is the recorder's to finish: no signal cuts in between.
        with signals_deferred():
            recorder = open_mcap_recorder(path, sim=self.simulator, model=self.model, node_name=self.get_name(),
                                          namespace=self.get_namespace(),
                                          publish_rate_hz=self.physics_rate_hz / self.steps_per_publish,
                                          on_error=lambda error: self.get_logger().error(str(error)),
                                          published=self.publication.encoder, robot_description=self.urdf,
                                          sensors=self.sensors)
            with self._lock:
                recorder.set_run_info(initial_state_info(self.simulator, time_s=self.sim_time_ns * 1e-9,
                                                         sensors=self.sensors, total_steps=self.total_steps))
                self.recording.set(recorder)
                if self._soil is not None:
                    recorder.record_terrain(self.sim_time_ns, self.terrain_points(),
                                            frame_id=self.settings.frames['odom_frame_id'])
        self.get_logger().info(f'recording to {recorder.path}')
        return str(recorder.path)

    def stop_recording(self) -> str:
        """Finish the recording, if any (summary written, file closed); return why it failed, or ''."""
        return '' if self.recording is None else self.recording.stop()

    @property
    def recording_error(self) -> str:
        """Why the current recording stopped, if writing it failed; else ''."""
        return self.recording.error

    def _on_record(self, request: SetBool.Request, response: SetBool.Response) -> SetBool.Response:
        """``~/record``: true starts a new recording to ``record_path`` (numbered if taken) or a timestamped
        file, false finishes it; the answer names the file, or says why the last recording failed."""
        from excavator_dynamics.recording.recorder import RecorderError, default_recording_name
        current = self.recording.recorder
        finished = None if current is None else current.path
        failed = self.stop_recording()
        response.success = not failed
        response.message = failed or (f'recording finished: {finished}' if finished else 'not recording')
        if request.data:
            try:
                path = self.start_recording(self.get_parameter('record_path').value or default_recording_name())
                response.success = True
                response.message = f'recording to {path}' + (f' (the previous recording: {failed})' if failed else '')
            except RecorderError as exc:
                response.success, response.message = False, f'not recording: {exc}'
        return response

    # ------------------------------------------------------------------ the physics thread's events
    def _advance(self, n: int) -> int:
        """The pacing loop's batch: ``n`` steps now, unless paused meanwhile."""
        with self._lock:
            return 0 if self.paused else self.core.steps(n, self.pacing.batch_steps)

    def _on_physics_failure(self, exc: BaseException) -> None:
        if not self.context.ok():   # rclpy's RCLError once the context is gone: publishing is over
            return
        self.physics_error = exc
        self.get_logger().fatal(
            f'the physics thread failed at sim time {self.sim_time_ns * 1e-9:.6f} s: {exc!r}; shutting '
            f'down\n{"".join(traceback.format_exception(exc))}')
        self.context.try_shutdown()

    def _live_logger(self) -> Any:
        """The logger, or None once the context is shut down (a Ctrl-C): a line logged then would fail to
        reach /rosout and print an rcl error instead."""
        return self.get_logger() if self.context.ok() else None

    def _on_timeout(self) -> None:
        logger = self._live_logger()
        if logger is not None:
            logger.warning(
                f'no command for {self.policy.timeout_steps / self.physics_rate_hz:g} s of sim time: '
                f'{"neutral spools" if self.simulator.hydraulics is not None else self.policy.timeout_policy} '
                'until the next one', throttle_duration_sec=1.0)

    def _on_hold_saturated(self, needed: Any) -> None:
        """The hold law needs more than the node's command limits: it is saturated to them; said once a latch."""
        logger = self._live_logger()
        if logger is not None:
            limits = self.policy.hold_limits
            logger.warning(
                f'the hold fallback needs slew torque {needed[0]:.6g} N m, cylinder forces '
                f'{", ".join(f"{v:.6g}" for v in needed[1:])} N to hold the pose, beyond the limits '
                f'(slew_torque_limit_nm {limits[0]:g}, cylinder_force_limits_n {limits[1:].tolist()}): '
                'saturated to them, the pose may sag')

    def _on_divergence(self, speed: float) -> None:
        policy = self.core.divergence_policy
        logger = self._live_logger()
        if logger is not None:
            logger.error(
                f'the state diverged at sim time {self.sim_time_ns * 1e-9:.6f} s (|qd| {speed:.3g} > '
                f'{self.core.speed_limit:g}, or non-finite): nothing published from it; policy {policy!r} '
                f'({self.divergence_count} so far)', throttle_duration_sec=1.0)
        if policy == 'pause':
            self._resume_on_reset = not self.paused     # a lock-step (paused) client stays paused
            self.pacing.set_paused(True)
        else:
            self.reset()

    def _on_rtf_report(self, achieved: float) -> None:
        self.publication.real_time_factor(achieved)
        recorder = self.recording.recorder
        if recorder is not None:
            recorder.record_value('real_time_factor', self.sim_time_ns, achieved)
        asked = self.pacing.real_time_factor
        logger = self._live_logger()
        if logger is not None and asked > 0 and achieved < 0.95 * asked:
            logger.warning(f'real_time_factor {achieved:.3f} achieved of {asked:g} asked: the machine cannot '
                           'keep up', throttle_duration_sec=5.0)

    def _on_behind(self, behind_s: float) -> None:
        logger = self._live_logger()
        if logger is not None:
            logger.warning(f'{behind_s:.3f} s behind the wall clock: not catching up (real-time factor '
                           'drops)', throttle_duration_sec=5.0)

    # ------------------------------------------------------------------ publication (lock held)
    def _publish_state(self) -> None:
        t = self.sim_time_ns
        snap = self.core.sim.snapshot()
        self.publication.state(snap, t)
        if self._tf is not None:
            self._tf.publish(snap, t)
        recorder = self.recording.recorder
        if recorder is not None:
            recorder.write(t, snap)
        sensors = self.sensors
        if sensors is not None and sensors.next_release_ns <= t:       # a sample is due (one int compared)
            if recorder is None:
                self.publication.sensors(sensors.release(t))
                return

            def record(key: str, data: bytes) -> None:
                recorder.record_cdr(key, tp.BY_KEY[key].msgtype, t, data)
            self.publication.sensors(sensors.release(t), record)

    def _publish_terrain(self) -> None:
        """The soil model's terrain surface as a PointCloud2 in ``odom`` (REP 103), if there is a soil model."""
        if self._soil is None:
            return
        rep = self.terrain_points()
        self.publication.terrain(rep, self.sim_time_ns)
        recorder = self.recording.recorder
        if recorder is not None:
            recorder.record_terrain(self.sim_time_ns, rep, frame_id=self.settings.frames['odom_frame_id'])

    def terrain_points(self) -> np.ndarray:
        """The terrain surface as (N, 3) float32 points in REP 103 ``odom`` (docs/frames.md)."""
        return self._soil.terrain.points(stride=self.settings.terrain_stride) @ R_REP_PAPER.T.astype(np.float32)

    def _make_sim(self) -> Any:
        from excavator_dynamics.sim.simulator import Simulator
        self._sim_initial_q = list(self.settings.initial_q_rad)
        q0 = np.array(self._sim_initial_q, dtype=float)
        if np.all(np.isnan(q0)):
            q0 = self.model.params.initial_joint_positions_rad
        return Simulator(self.model, rate_hz=float(self._rate), initial_joint_positions=q0, soil=self._soil,
                         actuation=self._actuation)


def _make_sensors(p: dict[str, Any], model: Any, physics_rate_hz: float) -> Any:
    """The SensorSuite of parameters ``sensors``, ``sensors_file``, ``gnss_fix_status``, or None."""
    if not p['sensors']:
        return None
    from excavator_dynamics.sensors import SensorSuite, load_sensors
    return SensorSuite(load_sensors(p['sensors_file'] or None, model=model), model, physics_rate_hz=physics_rate_hz,
                       hydraulic=p['actuation'] == 'hydraulic', fix_status=p['gnss_fix_status'])


def _make_soil(model: Any, resistance: str, path: str) -> Any:
    """The soil model of parameter ``soil_resistance`` (None for ``none``), from ``soil_file`` or the default."""
    if resistance == 'none':
        return None
    from excavator_dynamics.soil import load_soil
    return load_soil(model, path or None, overrides={'resistance': resistance})
