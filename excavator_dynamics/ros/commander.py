"""Example commander node: drives the paper's digging cycle (Section 5) on the ``excavator_sim`` node.

Reference (rigid foundation, 0 <= t <= 3 s): q1 = 0, q2 = -0.1744, q3 = 0.436 (held),
q4 = 0.1744 t^3 - 0.7848 t^2 (rad).

Control, on every joint state received (``publish_rate_hz`` of the sim, in sim time):

    tau = ID(q_ref, qd_ref, qdd_ref; F_K) + Kp (q_ref - q) + Kd (qd_ref - qd)   # inverse dynamics + PD
    (slew_torque, cylinder_forces) = actuator_forces(q, tau)                    # joint torques -> actuators
    clipped to the sim's cylinder_force_limits_n and slew_torque_limit_nm        # never a dropped command

ID includes the measured digging force (``- J_K^T F_K``, one compiled call of the model for the inverse
dynamics and the Jacobian); the whole law is a handful of compiled calls, tens of microseconds a sample
(the summary prints the median and the largest, measured).

A model for users' controllers:

- it acts on the freshest state only: the joint-state subscription keeps the last sample (depth 1), so a
  controller that falls behind skips samples instead of working through a queue of old ones;
- it knows each sample's age: the wall time from its publication (the DDS source timestamp rclpy hands
  a two-argument callback) to the start of the control law (same machine; across machines it needs
  synchronised clocks); older than ``stale_after_s`` it is stale: counted, and said in a throttled
  warning (the command still goes out: it is the freshest state there is);
- it saturates its command to the limits the sim node accepts (read from the sim node's parameters with a
  parameter client, or given), instead of sending commands that would be dropped.

F_K is the latest ``~/bucket_tip_wrench`` of the sim (the digging resistance at K, bucket axes), turned to
world axes with the bucket's rotation from the commander's model at the measured q
(``tip_force_feedforward=False`` leaves it to the PD).

The law is :func:`excavator_dynamics.sim.control.feedforward_pd`, the one the offline scenarios use.
``ID`` is ``model.inverse_dynamics`` of the commander's own model (rigid foundation: on the deformable one
it is a model error that the PD absorbs); Kp = M_jj wn^2, Kd = 2 zeta wn M_jj with M_jj the diagonal of
the mass matrix at the start pose. The command is published on the sim's ``~/cylinder_forces`` and
``~/slew_torque`` and applies from the sim's next step. Time is the stamps' sim time from the first joint
state received.
"""
from __future__ import annotations

import sys
import time
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np
import rclpy
from geometry_msgs.msg import WrenchStamped
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from sensor_msgs.msg import JointState

import msg_conversions as mc
from excavator_dynamics.conventions import CYLINDER_NAMES, JOINT_NAMES, R_REP_PAPER
from excavator_dynamics.recording import topics as tp
from excavator_dynamics.ros.publication import topic_qos, topic_type
from excavator_dynamics.sim.control import digging_cycle_reference, feedforward_pd, pd_gains
from excavator_dynamics.sim.joint_controller import clip_to_limits
from excavator_dynamics.sim.paper import DURATION_S as PAPER_DURATION_S
from excavator_dynamics.sim.reference import JointReference

if TYPE_CHECKING:       # Kilted names the message-info dict's type; Jazzy passes the same dict untyped
    from rclpy.subscription import MessageInfo

#: The README's bound on every joint's tracking error over the digging cycle (rad).
DEFAULT_BOUND_RAD = 5e-3
#: How far (rad) the machine may be from the cycle's start pose when the commander begins.
START_TOLERANCE_RAD = 0.05
#: ... within this many joint states (the first ones may be from before the sim's reset).
START_SAMPLES = 50
#: The sim the paper's cycle runs against: with its digging force F_w(t) (the commander resets the sim to
#: the cycle's start pose itself).
SIM_FOR_THE_CYCLE = 'excavator_sim --ros-args -p soil_resistance:=paper'


@dataclass
class CycleSummary:
    """What a run of the digging cycle achieved."""

    duration_s: float = 0.0                      # sim time covered by the samples
    samples: int = 0
    joint_names: tuple[str, ...] = JOINT_NAMES
    rms_error_rad: np.ndarray = field(default_factory=lambda: np.full(4, np.nan))
    max_error_rad: np.ndarray = field(default_factory=lambda: np.full(4, np.nan))
    mean_cylinder_forces_n: np.ndarray = field(default_factory=lambda: np.full(3, np.nan))
    peak_cylinder_forces_n: np.ndarray = field(default_factory=lambda: np.full(3, np.nan))
    mean_slew_torque_nm: float = float('nan')
    wall_s: float = float('nan')
    real_time_factor: float = float('nan')      # sim s per wall s: slope of stamps over receipt times
    bound_rad: float = DEFAULT_BOUND_RAD         # the bound on every joint's max error
    saturated: int = 0                           # samples whose command was clipped to the node's limits
    stale: int = 0                               # samples older than stale_after_s when they arrived
    max_age_s: float = float('nan')              # the oldest sample's age (wall s; NaN in lock-step)
    command_us_median: float = float('nan')      # the control law's cost per sample (wall µs)
    command_us_max: float = float('nan')
    dropped_commands: int = 0                    # commands the sim node dropped (the demo fills it in)

    @property
    def within_bound(self) -> bool:
        """Every joint's max error is within the bound (and there were samples)."""
        return bool(self.samples > 0 and np.all(self.max_error_rad <= self.bound_rad))

    def verdict(self) -> str:
        """One line: what failed, or that the cycle tracked within its bound."""
        if self.samples == 0:
            return 'digging cycle FAILED: no joint state answered'
        worst = int(np.nanargmax(self.max_error_rad))
        what = (f'max joint error {self.max_error_rad[worst]:.3g} rad ({self.joint_names[worst]}) '
                f'{"within" if self.within_bound else "exceeds"} the bound {self.bound_rad:g} rad')
        if self.within_bound:
            return f'digging cycle tracked: {what}'
        return (f'digging cycle FAILED: {what} ({self.samples} samples, {self.stale} stale, {self.saturated} '
                f'saturated, real-time factor {self.real_time_factor:.2f})')

    def format(self) -> str:
        """A human-readable table."""
        lines = [f'digging cycle: {self.duration_s:.3f} s of sim time in {self.wall_s:.3f} s of wall time '
                 f'(real-time factor {self.real_time_factor:.3f}), {self.samples} samples',
                 '  joint    RMS error (rad)  max error (rad)']
        for i, name in enumerate(self.joint_names):
            lines.append(f'  {name:<8} {self.rms_error_rad[i]:15.3e}  {self.max_error_rad[i]:15.3e}')
        lines.append('  cylinder         mean force (kN)  peak |force| (kN)')
        for i, name in enumerate(CYLINDER_NAMES):
            lines.append(f'  {name:<16} {self.mean_cylinder_forces_n[i] / 1e3:15.2f}  '
                         f'{self.peak_cylinder_forces_n[i] / 1e3:17.2f}')
        lines.append(f'  slew torque, mean {self.mean_slew_torque_nm / 1e3:.3f} kN m')
        lines.append(f'  commander: {self.command_us_median:.0f} µs per sample (median; max '
                     f'{self.command_us_max:.0f}), {self.stale} stale samples (oldest {1e3 * self.max_age_s:.1f} ms '
                     f'old), {self.saturated} saturated commands')
        lines.append(f'  {self.verdict()}')
        return '\n'.join(lines)

    def as_dict(self) -> dict[str, Any]:
        return {k: (v.tolist() if isinstance(v, np.ndarray) else v) for k, v in self.__dict__.items()}


class DiggingCommander(Node):
    """Inverse-dynamics feed-forward + PD on the joint error, along the paper's digging cycle.

    Args:
        node_name: the node's name.
        sim_node_name: the sim node's name (its ``~/`` command topics are addressed by it).
        namespace: the namespace of both nodes.
        context: the rclpy context.
        model: the model for the feed-forward (default: ``load_model()``, rigid foundation).
        duration_s: length of the cycle (s of sim time); the commander stops commanding after it.
        frequency_hz, damping_ratio: the PD's natural frequency and damping ratio.
        reference: the joint targets (default: the paper's digging cycle).
        tip_force_feedforward: add the measured digging force at K to the feed-forward.
        cylinder_force_limits_n, slew_torque_limit_nm: the sim node's command limits; None = read them
            from the sim node's parameters (:meth:`read_sim_parameters`).
        lockstep: the sim waits for each answer (the demo's lock-step): samples have no meaningful age.
        stale_after_s: a sample older than this (wall s since its publication) is stale.
        bound_rad: the bound on every joint's max tracking error, for the summary's verdict.
    """

    def __init__(self, node_name: str = 'excavator_commander', *, sim_node_name: str = tp.NODE_NAME,
                 namespace: str | None = None, context: rclpy.context.Context | None = None,
                 model: Any = None, duration_s: float = PAPER_DURATION_S, frequency_hz: float = 3.0,
                 damping_ratio: float = 1.0, reference: JointReference | None = None,
                 tip_force_feedforward: bool = True, cylinder_force_limits_n: Any = None,
                 slew_torque_limit_nm: float | None = None, lockstep: bool = False,
                 stale_after_s: float = 0.01, bound_rad: float = DEFAULT_BOUND_RAD) -> None:
        super().__init__(node_name, namespace=namespace, context=context)
        if model is None:
            from excavator_dynamics.dynamics.model import load_model
            model = load_model()
        self.model = model
        self.duration_s = float(duration_s)
        self.reference = digging_cycle_reference() if reference is None else reference
        self.gains = pd_gains(model, self.reference, frequency_hz=frequency_hz, damping_ratio=damping_ratio)
        q0 = model.state_from_joints()          # the law's kernels loaded now, not at the first sample (their
        feedforward_pd(model, 0.0, q0, np.zeros_like(q0), reference=self.reference, gains=self.gains,
                       tip_force_n=np.zeros(3))            # load took 20 ms there: five samples late)
        model.bucket_tip(q0, np.zeros_like(q0))
        self.cylinder_force_limits_n = None if cylinder_force_limits_n is None else np.asarray(
            cylinder_force_limits_n, dtype=float)
        self.slew_torque_limit_nm = slew_torque_limit_nm
        self.lockstep = lockstep
        self.stale_after_s = float(stale_after_s)
        # the verdict's bound, settable as a parameter (``--ros-args -p bound_rad:=0.01``) for a loaded machine
        self.bound_rad = float(self.declare_parameter('bound_rad', float(bound_rad)).value)
        self.sim_node_name = sim_node_name
        ns = namespace or '/'
        self._names = tuple(model.joint_names)
        self._js_topic = tp.resolve('joint_states', node_name=sim_node_name, namespace=ns)
        self._sim_prefix = tp.resolve('~/', node_name=sim_node_name, namespace=ns).rstrip('/')   # its ~/
        freshest = topic_qos('joint_states')
        freshest.depth = 1                      # keep-last 1: act on the freshest state, never on a queue
        self.create_subscription(JointState, self._js_topic, self.on_joint_state, freshest)
        self.cylinder_forces_pub = self.create_publisher(
            topic_type('cylinder_forces'),
            tp.resolve(tp.BY_KEY['cylinder_forces'].name, node_name=sim_node_name, namespace=ns),
            topic_qos('cylinder_forces'))
        self.slew_torque_pub = self.create_publisher(
            topic_type('slew_torque'),
            tp.resolve(tp.BY_KEY['slew_torque'].name, node_name=sim_node_name, namespace=ns),
            topic_qos('slew_torque'))
        self._cyl_msg = mc.cylinder_forces_msg(np.zeros(3))
        self.tip_force_bucket_n = np.zeros(3)     # REP 103 axes of the bucket link, at K
        if tip_force_feedforward:
            key = 'bucket_tip_wrench'
            qos = topic_qos(key)
            qos.depth = 1
            self.create_subscription(
                WrenchStamped, tp.resolve(tp.BY_KEY[key].name, node_name=sim_node_name, namespace=ns),
                self.on_tip_wrench, qos)
        self.t0_ns: int | None = None
        self.done = False
        self._wall0 = 0.0
        self._wall1 = 0.0
        self._t_s: list[float] = []
        self._wall_s: list[float] = []
        self._err: list[np.ndarray] = []
        self._cyl: list[np.ndarray] = []
        self._slew: list[float] = []
        self._cost_s: list[float] = []
        self.saturated_count = 0
        self.stale_count = 0
        self.max_age_s = float('nan')
        self.refusal = ''
        self._off_start = 0                   # joint states seen off the cycle's start
        """Why the cycle was not run ('' if it was): the machine was not where the cycle starts."""

    def _full(self, q_joints: np.ndarray) -> np.ndarray:
        if self.model.dof == 4:
            return q_joints
        q = np.zeros(self.model.dof)
        q[self.model.joint_index] = q_joints
        return q

    @property
    def connected(self) -> bool:
        """True once the sim's joint states and command topics are matched."""
        return (self.cylinder_forces_pub.get_subscription_count() > 0
                and self.slew_torque_pub.get_subscription_count() > 0
                and self.count_publishers(self._js_topic) > 0)

    def read_sim_parameters(self, executor: Any, *, timeout_s: float = 10.0) -> None:
        """Read the command limits that were not given from the sim node's parameters
        (``cylinder_force_limits_n``, ``slew_torque_limit_nm``).

        Raises:
            TimeoutError: the sim node's parameter service did not answer within ``timeout_s``.
        """
        from rclpy.parameter_client import AsyncParameterClient

        client = AsyncParameterClient(self, self.sim_node_name)
        if not client.wait_for_services(timeout_sec=timeout_s):
            raise TimeoutError(f'no parameter service of {self.sim_node_name} within {timeout_s:g} s')
        names = ['cylinder_force_limits_n', 'slew_torque_limit_nm', 'soil_resistance']
        future = client.get_parameters(names)
        executor.spin_until_future_complete(future, timeout_sec=timeout_s)
        if not future.done():
            raise TimeoutError(f'{self.sim_node_name} did not give its parameters within {timeout_s:g} s')
        from rclpy.parameter import parameter_value_to_python
        values = dict(zip(names, (parameter_value_to_python(v) for v in future.result().values), strict=True))
        if self.cylinder_force_limits_n is None:
            self.cylinder_force_limits_n = np.asarray(values['cylinder_force_limits_n'], dtype=float)
        if self.slew_torque_limit_nm is None:
            self.slew_torque_limit_nm = float(values['slew_torque_limit_nm'])
        if values['soil_resistance'] != 'paper':    # the cycle's F_w(t): with a terrain the bucket starts in it
            self.refusal = (f'the sim runs soil_resistance {values["soil_resistance"]!r}, the cycle needs the '
                            f'paper\'s digging force: start it with {SIM_FOR_THE_CYCLE}')
            self.done = True

    def reset_sim_to_the_cycles_start(self, executor: Any, *, timeout_s: float = 10.0) -> None:
        """Put the sim where the cycle starts: its ``initial_joint_positions`` to the reference's start pose,
        then ``~/reset`` (which also restarts the paper's F_w(t)), so the cycle runs against a sim at its
        defaults but for the digging force.

        Raises:
            TimeoutError: the sim node did not answer within ``timeout_s``.
        """
        from rclpy.parameter import Parameter
        from rclpy.parameter_client import AsyncParameterClient
        from std_srvs.srv import Trigger

        pose = [float(v) for v in self.reference(0.0)[0]]
        future = AsyncParameterClient(self, self.sim_node_name).set_parameters(
            [Parameter('initial_joint_positions', value=pose)])
        executor.spin_until_future_complete(future, timeout_sec=timeout_s)
        if not future.done() or not future.result().results[0].successful:
            raise TimeoutError(f'{self.sim_node_name} did not take initial_joint_positions {pose} within '
                               f'{timeout_s:g} s')
        reset = self.create_client(Trigger, f'{self._sim_prefix}/reset')
        if not reset.wait_for_service(timeout_sec=timeout_s):
            raise TimeoutError(f'no {self._sim_prefix}/reset within {timeout_s:g} s')
        answer = reset.call_async(Trigger.Request())
        executor.spin_until_future_complete(answer, timeout_sec=timeout_s)
        if not answer.done():
            raise TimeoutError(f'{self._sim_prefix}/reset did not answer within {timeout_s:g} s')

    def on_tip_wrench(self, msg: WrenchStamped) -> None:
        self.tip_force_bucket_n = mc.wrench_to_arrays(msg)[0]

    def tip_force_world_n(self, q_full: np.ndarray, qd_full: np.ndarray) -> np.ndarray:
        """The measured digging force in the paper's world frame Oxyz (N)."""
        rotation = self.model.bucket_tip(q_full, qd_full)[2]             # bucket -> world, paper frames
        return rotation @ (R_REP_PAPER.T @ self.tip_force_bucket_n)

    def command_for(self, t_s: float, q: np.ndarray, qd: np.ndarray) -> tuple[float, np.ndarray, np.ndarray]:
        """The control law: (slew_torque_nm, cylinder_forces_n, joint error) at ``t_s`` from the state,
        saturated to the sim node's limits."""
        q_full, qd_full = self._full(q), self._full(qd)
        force = self.tip_force_world_n(q_full, qd_full) if self.tip_force_bucket_n.any() else None
        slew, cyl = feedforward_pd(self.model, t_s, q_full, qd_full, reference=self.reference,
                                   gains=self.gains, tip_force_n=force)
        slew, cyl = self.saturate(slew, cyl)
        return slew, cyl, self.reference(t_s)[0] - q

    def saturate(self, slew_torque_nm: float, cylinder_forces_n: np.ndarray) -> tuple[float, np.ndarray]:
        """Clip a command to the sim node's limits (counted in :attr:`saturated_count`)."""
        slew, cyl, saturated = clip_to_limits(slew_torque_nm, cylinder_forces_n, self.cylinder_force_limits_n,
                                              self.slew_torque_limit_nm)
        clipped = bool(saturated.any())
        if clipped:
            self.saturated_count += 1
            self.get_logger().warning(f'command saturated to the sim node\'s limits ({self.saturated_count} '
                                      'so far)', throttle_duration_sec=1.0)
        return slew, cyl

    def note_age(self, age_s: float) -> None:
        """Keep a sample's age (wall s since its publication); count and say it if it is stale."""
        if not self.max_age_s >= age_s:
            self.max_age_s = age_s
        if age_s > self.stale_after_s:
            self.stale_count += 1
            self.get_logger().warning(
                f'stale joint state: published {1e3 * age_s:.1f} ms before the law ran (> '
                f'{1e3 * self.stale_after_s:g} ms; {self.stale_count} so far)', throttle_duration_sec=1.0)

    def on_joint_state(self, msg: JointState, info: MessageInfo) -> None:
        if self.done:
            return
        start = time.perf_counter()
        if not self.lockstep:
            self.note_age((time.time_ns() - info['source_timestamp']) * 1e-9)
        t_ns = mc.ns_from_stamp(msg.header.stamp)
        if self.t0_ns is None:
            self.t0_ns = t_ns
            self._wall0 = start
        t_s = (t_ns - self.t0_ns) * 1e-9
        q, qd, _ = mc.joint_state_to_arrays(msg, self._names)
        if not self._t_s:                     # the cycle starts at its reference's pose, or not at all
            off = np.abs(self.reference(0.0)[0] - q)
            if off.max() > START_TOLERANCE_RAD:
                self.t0_ns = None             # (a state from before the sim's reset: wait for the next)
                self._off_start += 1
                if self._off_start >= START_SAMPLES:
                    j = int(np.argmax(off))
                    self.refusal = (f'the machine is {off[j]:.3g} rad off the cycle\'s start at '
                                    f'{self._names[j]} after {START_SAMPLES} joint states')
                    self.done = True
                return
        slew, cyl, err = self.command_for(t_s, q, qd)
        self._t_s.append(t_s)
        self._wall_s.append(start - self._wall0)
        self._err.append(err)
        if t_s >= self.duration_s:
            self.done = True
            self._wall1 = time.perf_counter()
            self.get_logger().info(f'digging cycle done at sim time {t_ns * 1e-9:.3f} s')
            return
        self.cylinder_forces_pub.publish(mc.cylinder_forces_msg(cyl, msg=self._cyl_msg))
        self.slew_torque_pub.publish(mc.slew_torque_msg(slew))
        self._cyl.append(cyl)
        self._slew.append(slew)
        self._cost_s.append(time.perf_counter() - start)

    def summary(self) -> CycleSummary:
        """The summary of the samples so far."""
        s = CycleSummary(joint_names=self._names, bound_rad=self.bound_rad, saturated=self.saturated_count,
                         stale=self.stale_count, max_age_s=self.max_age_s)
        if not self._err:
            return s
        err = np.abs(np.array(self._err))
        s.samples = len(self._err)
        s.duration_s = self._t_s[-1]
        s.rms_error_rad = np.sqrt(np.mean(err ** 2, axis=0))
        s.max_error_rad = err.max(axis=0)
        if self._cyl:
            cyl = np.array(self._cyl)
            s.mean_cylinder_forces_n = cyl.mean(axis=0)
            s.peak_cylinder_forces_n = np.abs(cyl).max(axis=0)
            s.mean_slew_torque_nm = float(np.mean(self._slew))
            s.command_us_median = float(np.median(self._cost_s)) * 1e6
            s.command_us_max = float(np.max(self._cost_s)) * 1e6
        wall1 = self._wall1 if self.done else time.perf_counter()
        s.wall_s = wall1 - self._wall0
        # The slope of sim time over receipt time: insensitive to the first message's delivery delay.
        if len(self._t_s) > 2 and self._wall_s[-1] > self._wall_s[0]:
            s.real_time_factor = float(np.polyfit(self._wall_s, self._t_s, 1)[0])
        return s


def main(args: list[str] | None = None) -> None:
    """Run the commander against a running ``excavator_sim``; print the summary when the cycle is done
    (only the one-line verdict, and exit 1, when a joint's error exceeded the bound)."""
    from excavator_dynamics.ros.process import use_loopback_profile
    use_loopback_profile()      # where the environment asks for loopback: every DDS socket on 127.0.0.1
    rclpy.init(args=args)
    node = None
    try:
        node = DiggingCommander()
        executor = SingleThreadedExecutor()
        executor.add_node(node)
        node.read_sim_parameters(executor)
        if not node.refusal:
            node.reset_sim_to_the_cycles_start(executor)
        while rclpy.ok() and not node.done:
            executor.spin_once(timeout_sec=0.1)
        if node.refusal:
            print(f'excavator_commander: {node.refusal}', file=sys.stderr)
            raise SystemExit(2)
        summary = node.summary()
        print(summary.format() if summary.within_bound else summary.verdict())
        if not summary.within_bound:
            raise SystemExit(1)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()


if __name__ == '__main__':
    main()
