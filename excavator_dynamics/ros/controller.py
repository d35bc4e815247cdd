"""The ``excavator_controller`` node: joint trajectories, position and velocity commands for ``excavator_sim``.

A thin adapter over the ROS-free :class:`~excavator_dynamics.sim.joint_controller.TrajectoryController`
(the follower of sim/trajectory.py and the law of sim/joint_controller.py). On every joint state of the sim
(keep-last 1: the freshest) it samples the reference at the state's stamp (sim time), runs the law and
publishes the command on the sim's command topics (forces and torque, or spools, by ``actuation``), and the
reference, the feedback and the error on ``~/state/*``.

    sub  <sim ns>/joint_states                sensor_msgs/JointState       the measured joints
    sub  /<sim>/bucket_tip_wrench             geometry_msgs/WrenchStamped  the digging force, fed forward (force)
    sub  ~/joint_trajectory                   trajectory_msgs/JointTrajectory
    sub  ~/joint_position_commands            std_msgs/Float64MultiArray   slew, boom, arm, bucket (rad)
    sub  ~/joint_velocity_commands            std_msgs/Float64MultiArray   slew, boom, arm, bucket (rad/s)
    sub  ~/joy                                sensor_msgs/Joy              teleoperation (sim/joystick.py)
    pub  /<sim>/cylinder_forces, /<sim>/slew_torque     (actuation force)
    pub  /<sim>/valve_commands                          (actuation hydraulic)
    pub  ~/state/reference, ~/state/feedback, ~/state/error   sensor_msgs/JointState, the joint state's stamp
    pub  ~/state/limits                       diagnostic_msgs/DiagnosticArray: per joint ok, saturated, stalled
    sub  /<sim>/cylinder_pressures            sensor_msgs/JointState (actuation hydraulic): the stall flags' relief
    pub  ~/status                             std_msgs/String (transient local): mode, last result, reason

Invalid trajectories and commands are refused with a one-line warning (throttled to one a second), counted
in ``rejected_count``; what the controller was doing goes on. The actuation (``auto``) and the command
limits (zeros) are read from the sim node's parameters at start-up; until they are known, nothing is
commanded. A Joy with the enable button held drives the machine in the ISO or SAE lever pattern
(sim/joystick.py): under hydraulic actuation its spools go to the valves directly, bypassing the law; under
force actuation its joint speeds feed the velocity-command path. Releasing the enable button, or
``joy_timeout_s`` of sim time without a Joy, is neutral (spools 0, the reference stopped), then the
controller holds.

Where control_msgs imports (no wheel on the pip path: tools/build_control_msgs.sh builds it), the node also
serves ``~/follow_joint_trajectory`` (control_msgs/action/FollowJointTrajectory), joint_trajectory_controller's
action: each goal's trajectory checked as ``~/joint_trajectory``'s (refused: aborted at once with
INVALID_JOINTS, OLD_HEADER_TIMESTAMP or INVALID_GOAL and the reason), its tolerances over the node's, feedback
(desired, actual, error) on every joint state, SUCCESSFUL or PATH_/GOAL_TOLERANCE_VIOLATED; a cancel holds
where the machine is (canceled); a new goal, ``~/joint_trajectory``, a command or the joystick preempts it
(aborted, INVALID_GOAL, ``preempted by ...``). The rules are ROS-free (sim/trajectory_action.py); the server's
callbacks are in a reentrant group, the execute callback a coroutine awaiting the outcome. Elsewhere the
node says in one line at start-up that there is no action.

    action ~/follow_joint_trajectory           control_msgs/action/FollowJointTrajectory (where it imports)
"""
from __future__ import annotations

import time
from typing import Any

import numpy as np
import rclpy
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import WrenchStamped
from rcl_interfaces.msg import ParameterDescriptor
from rclpy.callback_groups import ReentrantCallbackGroup
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from rclpy.task import Future
from sensor_msgs.msg import JointState, Joy
from std_msgs.msg import Float64MultiArray, String
from trajectory_msgs.msg import JointTrajectory as JointTrajectoryMsg

import msg_conversions as mc
from excavator_dynamics.conventions import ACTUATIONS, CHAMBER_NAMES, JOINT_NAMES
from excavator_dynamics.recording import topics as tp
from excavator_dynamics.ros.publication import topic_qos, topic_type
from excavator_dynamics.sim import trajectory_action as ta
from excavator_dynamics.sim.joint_controller import SPOOL_GAIN_PER_M, TrajectoryController
from excavator_dynamics.sim.joystick import MAX_SPEEDS_RAD_S, JoystickConfig, JoystickError, JoystickMapper
from excavator_dynamics.sim.trajectory import JointTrajectory, Tolerances, TrajectoryError, TrajectoryPoint
from msg_conversions.trajectory import duration_from_s, joint_trajectory_to_values, joint_values_msg, limits_msg

try:                                # no wheel on the pip path: tools/build_control_msgs.sh builds it
    from control_msgs.action import FollowJointTrajectory
    CONTROL_MSGS_ERROR = ''
except ImportError as exc:          # noqa: F841 - said at start-up
    FollowJointTrajectory = None
    CONTROL_MSGS_ERROR = str(exc) or type(exc).__name__

NODE_NAME = 'excavator_controller'
#: The joystick released under hydraulic actuation: neutral spools until every |qd| is below this (rad/s) ...
JOY_SETTLED_RAD_S = 0.01
#: ... or this long (s of sim time), then hold.
JOY_NEUTRAL_MAX_S = 1.0

#: (name, default, description); all fixed at start-up.
PARAMETERS: tuple[tuple[str, Any, str], ...] = (
    ('sim_node_name', tp.NODE_NAME, "the sim node's name (its ~/ command topics and parameters)"),
    ('actuation', 'auto', "auto (the sim node's parameter), force or hydraulic"),
    ('cylinder_force_limits_n', [0.0, 0.0, 0.0], "|force| limits per cylinder (N); zeros: the sim node's"),
    ('slew_torque_limit_nm', 0.0, "|slew torque| limit (N m); 0: the sim node's"),
    ('machine', 'paper', "the packaged model when model_file is empty (as the sim's)"),
    ('model_file', '', 'the model file (as the sim\'s); empty: the packaged one of machine'),
    ('foundation', 'rigid', 'rigid or deformable (as the sim\'s)'),
    ('frequency_hz', 3.0, "the PD's natural frequency (force)"),
    ('damping_ratio', 1.0, "the PD's damping ratio (force)"),
    ('spool_gain_per_m', SPOOL_GAIN_PER_M, 'spool travel per m of cylinder error (hydraulic)'),
    ('tip_force_feedforward', True, 'feed the measured digging force forward (force)'),
    ('path_tolerance_rad', [0.0, 0.0, 0.0, 0.0], 'per joint |q_ref - q| while a trajectory runs; 0: unchecked'),
    ('goal_tolerance_rad', [0.0, 0.0, 0.0, 0.0], "per joint |q_end - q| after the end; 0: unchecked"),
    ('goal_time_s', 0.0, 'time after the end to meet the goal tolerance; 0: no limit'),
    ('velocity_command_timeout_s', 0.5, 'hold after this much sim time without a velocity command; 0: never'),
    ('joy_pattern', 'iso', 'the ~/joy lever pattern: iso (ISO 10968, excavator) or sae (SAE J1177, backhoe)'),
    ('joy_axes', [0, 1, 3, 4], "~/joy's axes: left stick x, left stick y, right stick x, right stick y"),
    ('joy_axis_signs', [1.0, 1.0, 1.0, 1.0], 'each of those axes times 1 or -1 (left and forward positive)'),
    ('joy_deadband', 0.1, "the sticks' deadband, of full travel (rescaled: continuous at its edge)"),
    ('joy_enable_button', 4, "~/joy's enable (dead-man) button; released: neutral"),
    ('joy_timeout_s', 0.5, 'neutral after this much sim time without a Joy; 0: never'),
    ('joy_max_speeds_rad_s', list(MAX_SPEEDS_RAD_S), 'joint speeds at full lever (force actuation)'),
)


class ExcavatorController(Node):
    """The trajectory controller node (module docstring).

    Args:
        node_name, namespace, context: as rclpy's Node.
        parameter_overrides, cli_args: as rclpy's Node (names of :data:`PARAMETERS`).
        model: the ExcavatorModel (default: from ``machine``, ``model_file``, ``foundation``).
    """

    def __init__(self, node_name: str = NODE_NAME, *, namespace: str | None = None,
                 context: rclpy.context.Context | None = None, parameter_overrides: list[Any] | None = None,
                 cli_args: list[str] | None = None, model: Any = None) -> None:
        super().__init__(node_name, namespace=namespace, context=context,
                         parameter_overrides=parameter_overrides, cli_args=cli_args)
        for name, default, description in PARAMETERS:
            self.declare_parameter(name, default, ParameterDescriptor(description=description, read_only=True))
        p = {name: self.get_parameter(name).value for name, _, _ in PARAMETERS}
        self.settings = p
        if p['actuation'] not in ('auto', *ACTUATIONS):
            raise ValueError(f'parameter actuation: {p["actuation"]!r}: choose auto, {", ".join(ACTUATIONS)}')
        if model is None:
            from excavator_dynamics.dynamics.model import load_model
            model = load_model(p['model_file'] or None, machine=None if p['model_file'] else p['machine'],
                               foundation=p['foundation'])
        self.model = model
        self.joystick = JoystickMapper(JoystickConfig(
            pattern=p['joy_pattern'], axes=tuple(p['joy_axes']), axis_signs=tuple(p['joy_axis_signs']),
            deadband=p['joy_deadband'], enable_button=p['joy_enable_button'], timeout_s=p['joy_timeout_s'],
            max_speeds_rad_s=tuple(p['joy_max_speeds_rad_s'])))
        self.joystick_engaged = False               # the Joy drives the machine now
        self._joy_neutral_since_s: float | None = None   # released (hydraulic): neutral since, until it stops
        self.sim_node_name = p['sim_node_name']
        ns = namespace or '/'
        self._ns = ns
        self.core: TrajectoryController | None = None
        self.rejected_count = 0
        self.accepted_count = 0                     # trajectories and commands taken
        self.command_count = 0                      # commands published to the sim
        self.last_reference: Any = None             # the latest Reference, and the error q_ref - q (4,)
        self.last_error_rad = np.full(4, np.nan)
        self.last_spools = np.zeros(4)              # the spools last sent (hydraulic)
        self.last_rejection = ''
        self._t_ns: int | None = None
        self._q: np.ndarray | None = None          # the latest measured joints
        self._deferred: JointTrajectoryMsg | None = None
        self._status_changes: tuple[int, bool] = (-1, False)
        self.status_line = ''                       # what ~/status said last
        self.tip_force_bucket_n = np.zeros(3)
        freshest = topic_qos('joint_states')
        freshest.depth = 1                          # act on the freshest state, never on a queue
        self._js_topic = tp.resolve('joint_states', node_name=self.sim_node_name, namespace=ns)
        self.create_subscription(JointState, self._js_topic, self.on_joint_state, freshest)
        wrench_qos = topic_qos('bucket_tip_wrench')
        wrench_qos.depth = 1
        self.create_subscription(WrenchStamped, self._sim_topic('bucket_tip_wrench'), self.on_tip_wrench,
                                 wrench_qos)
        commands = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
        self.create_subscription(JointTrajectoryMsg, '~/joint_trajectory', self.on_joint_trajectory, commands)
        self.create_subscription(Float64MultiArray, '~/joint_position_commands', self.on_position_command,
                                 commands)
        self.create_subscription(Float64MultiArray, '~/joint_velocity_commands', self.on_velocity_command,
                                 commands)
        self.create_subscription(Joy, '~/joy', self.on_joy,
                                 QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE))
        self.reference_pub = self.create_publisher(JointState, '~/state/reference', 10)
        self.feedback_pub = self.create_publisher(JointState, '~/state/feedback', 10)
        self.error_pub = self.create_publisher(JointState, '~/state/error', 10)
        self.limits_pub = self.create_publisher(DiagnosticArray, '~/state/limits', 10)
        self._limits_msg: DiagnosticArray | None = None
        self.last_saturated = np.zeros(4, dtype=bool)   # the latest limit flags per joint (~/state/limits)
        self.last_stalled = np.zeros(4, dtype=bool)
        self.chamber_pressures_pa: np.ndarray | None = None   # the sim's ~/cylinder_pressures (4, 2), hydraulic
        self.sample_cost_s: list[float] = []        # wall s each joint state took to answer (excavator demo)
        self.status_pub = self.create_publisher(
            String, '~/status', QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                                           durability=DurabilityPolicy.TRANSIENT_LOCAL))
        self._msgs = [JointState() for _ in range(3)]
        self._command_msg = Float64MultiArray()     # the forces' or the spools' message, filled in place
        self.command_pubs: dict[str, Any] = {}
        self._goal: _Goal | None = None             # the action goal being executed
        self.action_server: Any = None
        self.goal_outcomes: list[ta.GoalOutcome] = []   # every goal's end, in order
        if FollowJointTrajectory is None:
            self.get_logger().info(f'control_msgs is not installed ({CONTROL_MSGS_ERROR}): no '
                                   '~/follow_joint_trajectory action; send trajectory_msgs/JointTrajectory on '
                                   '~/joint_trajectory')
        else:
            from rclpy.action import ActionServer
            # reentrant: a goal's execute callback waits (a coroutine) while cancels and new goals come in
            self.action_server = ActionServer(
                self, FollowJointTrajectory, '~/follow_joint_trajectory', execute_callback=self._execute_goal,
                goal_callback=self._on_goal, cancel_callback=self._on_cancel,
                callback_group=ReentrantCallbackGroup())
        self._client: Any = None
        self._asked: Any = None
        limits_given = any(p['cylinder_force_limits_n']) and p['slew_torque_limit_nm'] > 0.0
        if p['actuation'] != 'auto' and (p['actuation'] == 'hydraulic' or limits_given):
            self.configure(p['actuation'], p['cylinder_force_limits_n'], p['slew_torque_limit_nm'])
        else:
            self._timer = self.create_timer(0.2, self._ask_sim)

    # ------------------------------------------------------------------ set-up
    def _sim_topic(self, key: str) -> str:
        return tp.resolve(tp.BY_KEY[key].name, node_name=self.sim_node_name, namespace=self._ns)

    def _ask_sim(self) -> None:
        """Ask the sim node for its actuation and limits (once its parameter service is there)."""
        from rclpy.parameter_client import AsyncParameterClient
        if self.core is not None or self._asked is not None:
            return
        if self._client is None:
            self._client = AsyncParameterClient(self, self.sim_node_name)
        if not self._client.services_are_ready():
            return
        names = ['actuation', 'cylinder_force_limits_n', 'slew_torque_limit_nm']
        self._asked = self._client.get_parameters(names)
        self._asked.add_done_callback(lambda future: self._on_sim_parameters(names, future))

    def _on_sim_parameters(self, names: list[str], future: Any) -> None:
        from rclpy.parameter import parameter_value_to_python
        try:
            values = dict(zip(names, (parameter_value_to_python(v) for v in future.result().values),
                              strict=True))
        except Exception as exc:           # noqa: BLE001 - said, and asked again
            self.get_logger().warning(f'reading the parameters of {self.sim_node_name} failed: {exc}; retrying')
            self._asked = None
            return
        p = self.settings
        actuation = values['actuation'] if p['actuation'] == 'auto' else p['actuation']
        limits = p['cylinder_force_limits_n'] if any(p['cylinder_force_limits_n']) else \
            values['cylinder_force_limits_n']
        slew = p['slew_torque_limit_nm'] if p['slew_torque_limit_nm'] > 0.0 else values['slew_torque_limit_nm']
        self.configure(actuation, limits, slew)

    def configure(self, actuation: str, cylinder_force_limits_n: Any, slew_torque_limit_nm: float) -> None:
        """Build the controller core for ``actuation`` and its command publishers."""
        p = self.settings
        tolerances = Tolerances(tuple(p['path_tolerance_rad']), tuple(p['goal_tolerance_rad']), p['goal_time_s'])
        self.core = TrajectoryController(
            self.model, actuation=actuation, tolerances=tolerances,
            velocity_timeout_s=p['velocity_command_timeout_s'], tip_force_feedforward=p['tip_force_feedforward'],
            frequency_hz=p['frequency_hz'], damping_ratio=p['damping_ratio'],
            spool_gain_per_m=p['spool_gain_per_m'], cylinder_force_limits_n=list(cylinder_force_limits_n),
            slew_torque_limit_nm=float(slew_torque_limit_nm))
        keys = ('valve_commands',) if actuation == 'hydraulic' else ('cylinder_forces', 'slew_torque')
        for key in keys:
            self.command_pubs[key] = self.create_publisher(topic_type(key), self._sim_topic(key), topic_qos(key))
        if actuation == 'hydraulic':                # the chambers at relief say a joint stalls
            pressures_qos = topic_qos('cylinder_pressures')
            pressures_qos.depth = 1
            self.create_subscription(JointState, self._sim_topic('cylinder_pressures'), self.on_pressures,
                                     pressures_qos)
        limits = '' if actuation == 'hydraulic' else (
            f' (limits {list(cylinder_force_limits_n)} N, {slew_torque_limit_nm:g} N m)')
        self.get_logger().info(f'commanding {self.sim_node_name} through {actuation} actuation{limits}')
        timer = getattr(self, '_timer', None)
        if timer is not None:
            timer.cancel()

    @property
    def joystick_neutral(self) -> bool:
        """Released under hydraulic actuation: neutral spools, the machine not yet stopped."""
        return self._joy_neutral_since_s is not None

    @property
    def connected(self) -> bool:
        """Configured, and the sim's joint states and command topics are matched."""
        return (self.core is not None and self.count_publishers(self._js_topic) > 0
                and all(pub.get_subscription_count() > 0 for pub in self.command_pubs.values()))

    @property
    def now_s(self) -> float | None:
        """The controller's time: the stamp of the latest joint state (s of sim time), or None."""
        return None if self._t_ns is None else self._t_ns * 1e-9

    # ------------------------------------------------------------------ inputs
    def _refuse(self, what: str, reason: str) -> None:
        self.rejected_count += 1
        self.last_rejection = reason
        mode = self.core.follower.status.mode if self.core is not None else 'not commanding yet'
        self.get_logger().warning(f'{what} refused: {reason} ({mode} goes on; {self.rejected_count} refused so far)',
                                  throttle_duration_sec=1.0)

    def on_joint_trajectory(self, msg: JointTrajectoryMsg) -> None:
        if self.core is None or self._t_ns is None:
            self._deferred = msg             # taken at the first joint state after the set-up
            return
        names, start_ns, points = joint_trajectory_to_values(msg)
        try:
            traj = JointTrajectory(names, tuple(TrajectoryPoint(*pt) for pt in points), start_ns * 1e-9)
            self.core.follower.submit(traj, self._t_ns * 1e-9)
        except TrajectoryError as exc:
            self._refuse('trajectory', str(exc))
            return
        self.accepted_count += 1
        self._end_goal(ta.preempted('by a trajectory on ~/joint_trajectory'))

    def on_position_command(self, msg: Float64MultiArray) -> None:
        self._command(msg, 'position command', 'command_positions')

    def on_velocity_command(self, msg: Float64MultiArray) -> None:
        self._command(msg, 'velocity command', 'command_velocities')

    def _command(self, msg: Float64MultiArray, what: str, method: str) -> None:
        if self.core is None or self._t_ns is None:
            self._refuse(what, 'no joint state of the sim yet')
            return
        try:
            getattr(self.core.follower, method)(list(msg.data), self._t_ns * 1e-9)
        except TrajectoryError as exc:
            self._refuse(what, str(exc).removeprefix(f'{what}: '))
            return
        self.accepted_count += 1
        self._end_goal(ta.preempted(f'by a {what}'))

    def on_joy(self, msg: Joy) -> None:
        """Take the sticks and the enable button (applied at the next joint state); its time is the
        controller's (the latest joint state's stamp), not the Joy's stamp (the joystick driver's clock)."""
        if self.core is None or self._t_ns is None:
            return                            # nothing to drive yet; joy drivers publish from the start
        try:
            self.joystick.take(msg.axes, msg.buttons, self._t_ns * 1e-9)
        except JoystickError as exc:
            self._refuse('Joy', str(exc))
            return
        self.accepted_count += 1

    def _joystick_spools(self, t_s: float, q: np.ndarray, qd: np.ndarray) -> np.ndarray | None:
        """Apply the joystick before the law: the spools that replace the law's command (hydraulic), or None.

        Released under hydraulic actuation, the valves stay neutral until the machine has stopped (every
        |qd| below JOY_SETTLED_RAD_S, at most JOY_NEUTRAL_MAX_S): then the law holds where it stopped (the
        boom coasts on after its spool closes; held at the release, the law would pull it back)."""
        assert self.core is not None
        follower, hydraulic = self.core.follower, self.core.actuation == 'hydraulic'
        jc = self.joystick.command(t_s)
        if jc.active:
            if not self.joystick_engaged:
                self.joystick_engaged = True
                self._joy_neutral_since_s = None
                if hydraulic:                  # ends any trajectory; the law's command is not sent
                    follower.hold(q, reason='by the joystick')
                self.get_logger().info(f'at {t_s:.3f} s: joystick engaged ({self.joystick.config.pattern} pattern)')
            if hydraulic:
                return jc.spools
            follower.command_velocities(jc.velocities_rad_s, t_s)
            return None
        if self.joystick_engaged:
            self.joystick_engaged = False
            self.get_logger().info(f'at {t_s:.3f} s: joystick released ({jc.reason}): neutral, then holding')
            if not hydraulic:
                follower.hold(reason='by the joystick')   # the reference stops where it is
                return None
            self._joy_neutral_since_s = t_s
        if self._joy_neutral_since_s is not None:
            if np.all(np.abs(qd) < JOY_SETTLED_RAD_S) or t_s - self._joy_neutral_since_s >= JOY_NEUTRAL_MAX_S:
                self._joy_neutral_since_s = None
                follower.hold(q, reason='by the joystick')
                return None
            return np.zeros(4)
        return None

    def on_tip_wrench(self, msg: WrenchStamped) -> None:
        self.tip_force_bucket_n = mc.wrench_to_arrays(msg)[0]

    def on_pressures(self, msg: JointState) -> None:
        """The sim's chamber pressures (Pa), a and b of each function, for the stall flags."""
        try:
            p, _, _ = mc.joint_state_to_arrays(msg, CHAMBER_NAMES)
        except KeyError as exc:
            self._refuse('cylinder pressures', f'no chamber {exc}')
            return
        self.chamber_pressures_pa = p.reshape(4, 2)

    def on_joint_state(self, msg: JointState) -> None:
        if self.core is None:
            return
        start = time.perf_counter()
        try:
            q, qd, _ = mc.joint_state_to_arrays(msg, JOINT_NAMES)
        except KeyError as exc:
            self._refuse('joint state', f'no joint {exc}')
            return
        self._t_ns = mc.ns_from_stamp(msg.header.stamp)
        if self._deferred is not None:
            deferred, self._deferred = self._deferred, None
            self.on_joint_trajectory(deferred)
        t_s = self._t_ns * 1e-9
        joy_spools = self._joystick_spools(t_s, q, qd)
        if joy_spools is None:
            cmd, ref = self.core.update(t_s, q, qd, tip_force_bucket_n=self.tip_force_bucket_n)
            spools = cmd.spools
        else:                                       # the joystick's (or neutral) spools, the law bypassed
            cmd, ref, spools = None, self.core.follower.sample(t_s, q, qd), joy_spools
        self.last_reference = ref
        self.last_error_rad = ref.positions_rad - q
        if self.core.actuation == 'hydraulic':
            self.last_spools = np.asarray(spools, dtype=float).copy()
            self.command_pubs['valve_commands'].publish(mc.valve_commands_msg(spools, msg=self._command_msg))
        else:
            assert cmd is not None
            self.command_pubs['cylinder_forces'].publish(mc.cylinder_forces_msg(cmd.cylinder_forces_n,
                                                                                msg=self._command_msg))
            self.command_pubs['slew_torque'].publish(mc.slew_torque_msg(cmd.slew_torque_nm))
        self.command_count += 1
        if cmd is not None and cmd.saturated:
            self.get_logger().warning(f'command saturated ({self.core.saturated_count} so far)',
                                      throttle_duration_sec=1.0)
        # the state topics at the control rate, built only for a subscriber (the demo has none: ~100 µs saved)
        reference, feedback, error = self._msgs
        if self.reference_pub.get_subscription_count():
            self.reference_pub.publish(joint_values_msg(JOINT_NAMES, self._t_ns, ref.positions_rad,
                                                        ref.velocities_rad_s, msg=reference))
        if self.feedback_pub.get_subscription_count():
            self.feedback_pub.publish(joint_values_msg(JOINT_NAMES, self._t_ns, q, qd, msg=feedback))
        if self.error_pub.get_subscription_count():
            self.error_pub.publish(joint_values_msg(JOINT_NAMES, self._t_ns, ref.positions_rad - q,
                                                    ref.velocities_rad_s - qd, msg=error))
        saturated = np.zeros(4, dtype=bool) if cmd is None else cmd.saturated_joints
        stalled = (self.core.stalled(qd, cmd, self.chamber_pressures_pa) if cmd is not None else
                   np.zeros(4, dtype=bool))
        self.last_saturated, self.last_stalled = saturated, stalled
        if self.limits_pub.get_subscription_count():
            self._limits_msg = limits_msg(JOINT_NAMES, self._t_ns, saturated, stalled,
                                          hardware_id=self.sim_node_name, msg=self._limits_msg)
            self.limits_pub.publish(self._limits_msg)
        self._q = q
        if self._goal is not None:
            self._goal_update(msg, ref, q, qd)
        status = self.core.follower.status
        text = (f'joystick ({self.settings["joy_pattern"]} pattern) drives; ' if self.joystick_engaged else '') \
            + status.line()
        if (status.changes, self.joystick_engaged) != self._status_changes:
            self._status_changes = (status.changes, self.joystick_engaged)
            self.status_line = text
            self.status_pub.publish(mc.string_msg(text))
            line = f'at {t_s:.3f} s: {text}'
            if status.result == 'aborted':       # two call sites: rclpy refuses two severities at one
                self.get_logger().warning(line)
            else:
                self.get_logger().info(line)
        self.sample_cost_s.append(time.perf_counter() - start)

    # ------------------------------------------------------------------ ~/follow_joint_trajectory
    def _on_goal(self, goal_request: Any) -> Any:
        """Accept every goal once the controller commands (its trajectory is checked when it executes, so a
        refused one ends with its error code and reason); before that, reject (as JTC when inactive)."""
        from rclpy.action import GoalResponse
        if self.core is None or self._t_ns is None:
            self.get_logger().warning('FollowJointTrajectory goal rejected: not commanding yet (no joint state '
                                      'of the sim, or its parameters not read)')
            return GoalResponse.REJECT
        return GoalResponse.ACCEPT

    def _on_cancel(self, goal_handle: Any) -> Any:
        """Cancel the executing goal: hold where the machine is (JTC's set_hold_position); accepted always."""
        from rclpy.action import CancelResponse
        goal = self._goal
        if goal is not None and goal.handle is goal_handle and self.core is not None:
            self._goal = None                       # before the hold: it is no preemption
            self.core.follower.hold(self._q, reason='by a cancel request')
            self._resolve(goal, ta.canceled())
        return CancelResponse.ACCEPT

    async def _execute_goal(self, goal_handle: Any) -> Any:
        """Check and submit the goal's trajectory (a refused one preempts nothing), end the goal before it
        (preempted), then wait (a coroutine: the executor goes on) until the joint states decide it."""
        outcome = self._start_goal(goal_handle)
        if outcome is None:
            goal = self._goal
            assert goal is not None
            outcome = await goal.future
        result = FollowJointTrajectory.Result(error_code=outcome.error_code, error_string=outcome.error_string)
        if outcome.state == 'succeeded':
            goal_handle.succeed()
        elif outcome.state == 'canceled' and goal_handle.is_cancel_requested:
            goal_handle.canceled()
        else:
            goal_handle.abort()
        self.goal_outcomes.append(outcome)
        line = f'FollowJointTrajectory goal {outcome.state} ({outcome.error_code}): {outcome.error_string}'
        if outcome.state == 'aborted':
            self.get_logger().warning(line)
        else:
            self.get_logger().info(line)
        return result

    def _start_goal(self, goal_handle: Any) -> ta.GoalOutcome | None:
        goal = goal_handle.request
        if self.core is None or self._t_ns is None:
            return ta.GoalOutcome('aborted', ta.INVALID_GOAL, 'not commanding yet')
        if goal.multi_dof_trajectory.joint_names or goal.multi_dof_trajectory.points:
            return ta.GoalOutcome('aborted', ta.INVALID_GOAL, 'multi_dof_trajectory is not supported (the '
                                  'joints are single-DOF)')
        names, start_ns, points = joint_trajectory_to_values(goal.trajectory)
        if not points:
            return ta.GoalOutcome('aborted', ta.INVALID_GOAL, 'the trajectory has no points')

        def values(tolerances: Any) -> list[ta.JointToleranceValues]:
            return [ta.JointToleranceValues(t.name, t.position, t.velocity, t.acceleration) for t in tolerances]
        d = goal.goal_time_tolerance
        tolerances, warnings = ta.goal_tolerances(self.core.follower.tolerances, values(goal.path_tolerance),
                                                  values(goal.goal_tolerance), d.sec + d.nanosec * 1e-9)
        if goal.component_path_tolerance or goal.component_goal_tolerance:
            warnings.append('component tolerances are not checked (single-DOF joints)')
        follower = self.core.follower
        try:                                        # checked as ~/joint_trajectory's; refused: nothing changes
            traj = JointTrajectory(names, tuple(TrajectoryPoint(*pt) for pt in points), start_ns * 1e-9)
            follower.submit(traj, self._t_ns * 1e-9, tolerances=tolerances)
        except TrajectoryError as exc:
            self._refuse('FollowJointTrajectory goal', str(exc))
            return ta.refused(exc)
        for line in warnings:
            self.get_logger().warning(f'FollowJointTrajectory goal: {line}')
        self.accepted_count += 1
        self._end_goal(ta.preempted('by a new goal'))
        self._goal = _Goal(goal_handle, follower.submitted, Future())
        return None

    def _end_goal(self, outcome: ta.GoalOutcome) -> None:
        goal, self._goal = self._goal, None
        if goal is not None:
            self._resolve(goal, outcome)

    @staticmethod
    def _resolve(goal: _Goal, outcome: ta.GoalOutcome) -> None:
        if not goal.future.done():
            goal.future.set_result(outcome)

    def _goal_update(self, msg: JointState, ref: Any, q: np.ndarray, qd: np.ndarray) -> None:
        """Each joint state while a goal executes: its outcome when the follower has decided it (or it was
        ended by the joystick, an empty trajectory ...), else the feedback."""
        goal = self._goal
        assert goal is not None and self.core is not None
        status = self.core.follower.status
        if status.trajectory == goal.trajectory:
            outcome = ta.follower_outcome(status.result, status.reason, status.violated)
            if outcome is not None:
                self._end_goal(outcome)
                return
        fb = goal.feedback
        fb.header.stamp = msg.header.stamp
        if not fb.joint_names:
            fb.joint_names = list(JOINT_NAMES)
        fb.desired.positions = ref.positions_rad.tolist()
        fb.desired.velocities = ref.velocities_rad_s.tolist()
        fb.desired.accelerations = ref.accelerations_rad_s2.tolist()
        fb.actual.positions = q.tolist()
        fb.actual.velocities = qd.tolist()
        fb.error.positions = (ref.positions_rad - q).tolist()
        fb.error.velocities = (ref.velocities_rad_s - qd).tolist()
        since = self.core.follower.following_since_s
        if since is not None:                       # as joint_trajectory_controller: the time on the trajectory
            elapsed = duration_from_s(max(0.0, mc.ns_from_stamp(msg.header.stamp) * 1e-9 - since))
            fb.desired.time_from_start = fb.actual.time_from_start = fb.error.time_from_start = elapsed
        goal.handle.publish_feedback(fb)
        goal.feedback_count += 1


class _Goal:
    """An executing goal: its handle, the follower's number of its trajectory, the future its outcome
    resolves, the feedback message (reused)."""

    def __init__(self, handle: Any, trajectory: int, future: Any) -> None:
        self.handle = handle
        self.trajectory = trajectory
        self.future = future
        self.feedback = FollowJointTrajectory.Feedback()
        self.feedback_count = 0


def main(args: list[str] | None = None) -> None:
    """Run the controller against a running ``excavator_sim`` until Ctrl-C."""
    from excavator_dynamics.ros.process import use_loopback_profile
    use_loopback_profile()      # where the environment asks for loopback: every DDS socket on 127.0.0.1
    rclpy.init(args=args)
    node = None
    try:
        node = ExcavatorController()
        executor = SingleThreadedExecutor()
        executor.add_node(node)
        executor.spin()
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()


if __name__ == '__main__':
    main()
