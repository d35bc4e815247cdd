"""The README's main job: the sim node driving the paper's digging cycle, sent as one JointTrajectory to
``excavator_controller`` (:func:`run_trajectory_demo`), or through the example commander (:func:`run_demo`).

The nodes run in this process, in an rclpy context and ROS domain of their own, with DDS on loopback
only, and talk through DDS exactly as two processes would. Each node has an executor of its own on a
thread of its own: the sim's executor (command subscriptions, services, parameters) on a background
thread, the commander's on the main thread, and the sim's physics on its pacing thread. Why: in one shared
executor the commander's callback queues behind the sim's command and service callbacks, so on a slow or
loaded machine it answers late and from stale states, and the loop diverges; with its own executor (and
keep-last-1 on the joint states) it answers the freshest state as soon as it arrives. The commander or
the controller as a process of its own (``excavator_commander`` or ``excavator_controller`` against
``excavator_sim``) works the same way.

``excavator demo`` (cli.py) calls :func:`run_trajectory_demo` (``--commander``: :func:`run_demo`); it prints the
summary and exits 0 when every joint tracked within the bound, else one line saying what exceeded it, and exits
1.
"""
from __future__ import annotations

import os
import threading
import time
from collections.abc import Iterator
from contextlib import contextmanager
from typing import Any

from excavator_dynamics.ros.commander import DEFAULT_BOUND_RAD, PAPER_DURATION_S, CycleSummary, DiggingCommander
from excavator_dynamics.ros.node import ExcavatorSimNode
from excavator_dynamics.ros.process import freeze_gc, loopback_only
from excavator_dynamics.sim.paper import trajectory

#: The demo's bound under hydraulic actuation (rad): the paper's 3 s cycle asks the bucket cylinder for more flow
#: than its valve passes at full opening, so the bucket lags (0.63 rad measured lock-step, test_controller;
#: the boom and the arm within 2.5e-3 rad); the same cycle slowed to 6 s tracks within 0.1 rad (docs/node.md).
HYDRAULIC_BOUND_RAD = 0.7


def bound_for(actuation: str) -> float:
    """The demo's default bound on every joint's max tracking error (rad) under ``actuation``."""
    return HYDRAULIC_BOUND_RAD if actuation == 'hydraulic' else DEFAULT_BOUND_RAD


def _default_domain_id() -> int:
    env = os.environ.get('ROS_DOMAIN_ID', '')
    return int(env) if env.isdigit() else 20 + os.getpid() % 20


@contextmanager
def _sim_and_executor(domain_id: int | None, overrides: dict[str, Any],
                      recorder: Any = None) -> Iterator[tuple[Any, Any, Any, list[Any]]]:
    """The demo's rclpy context (its own domain, DDS on loopback), the sim node (paused) spinning in an
    executor on a thread of its own, and an executor for the main thread: yields (context, sim, executor,
    nodes); every node appended to ``nodes`` is destroyed with the sim, and the context shut down, at the end."""
    import rclpy
    from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor

    from excavator_dynamics.ros.harness import _to_parameter

    loopback_only()
    context = rclpy.context.Context()
    rclpy.init(context=context, domain_id=_default_domain_id() if domain_id is None else domain_id)
    sim_executor = SingleThreadedExecutor(context=context)
    executor = SingleThreadedExecutor(context=context)
    sim = spinner = None
    nodes: list[Any] = []

    def spin_sim() -> None:
        try:
            sim_executor.spin()
        except ExternalShutdownException:
            pass

    try:
        sim = ExcavatorSimNode(context=context, recorder=recorder,
                               parameter_overrides=[_to_parameter(k, v) for k, v in
                                                    {**overrides, 'start_paused': True}.items()])
        sim_executor.add_node(sim)
        spinner = threading.Thread(target=spin_sim, name='excavator_sim_executor', daemon=True)
        spinner.start()
        yield context, sim, executor, nodes
    finally:
        if sim is not None:
            sim.stop_physics()
        executor.shutdown()
        sim_executor.shutdown()
        if spinner is not None:
            spinner.join(timeout=5.0)
        for node in (sim, *nodes):
            if node is not None:
                node.destroy_node()
        rclpy.try_shutdown(context=context)


def run_demo(*, real_time_factor: float = 1.0, foundation: str = 'rigid', soil_resistance: str = 'paper',
             duration_s: float = PAPER_DURATION_S,
             domain_id: int | None = None, parameters: dict[str, Any] | None = None,
             recorder: Any = None, timeout_s: float = 120.0, print_summary: bool = True,
             lockstep: bool | None = None, frequency_hz: float = 3.0,
             bound_rad: float = DEFAULT_BOUND_RAD) -> CycleSummary:
    """Run the digging cycle once and return (and print) the commander's summary.

    Args:
        real_time_factor: the sim's pacing (1.0 real time; 0 as fast as possible, which runs lock-step).
        foundation: ``rigid`` (the paper's example) or ``deformable``.
        soil_resistance: the digging resistance at K: ``paper`` (the F_w(t) of Section 5, as in the
            paper's example), ``fee`` (Reece/McKyes on a terrain) or ``none``.
        duration_s: length of the cycle in sim time (the paper's 3 s).
        domain_id: ROS domain id ($ROS_DOMAIN_ID, else one in 20-39 from the process id).
        parameters: more sim-node parameter overrides (docs/node.md).
        recorder: passed to the sim node (a ``RecorderHooks``), e.g. an MCAP recorder.
        timeout_s: give up after this much wall time.
        print_summary: print the summary table.
        lockstep: the sim stays paused and advances one publication period at a time, after the
            commander has answered the last joint state (default: when ``real_time_factor`` is 0: a
            closed loop through DDS cannot keep up with a free-running sim). Exact and load-independent.
        frequency_hz: the commander's PD natural frequency.
        bound_rad: the bound on every joint's max error for the verdict.

    Raises:
        TimeoutError: the cycle did not finish within ``timeout_s``.
    """
    overrides = {'foundation': foundation, 'soil_resistance': soil_resistance,
                 'initial_joint_positions': [float(v) for v in trajectory(0.0)[0]],
                 'real_time_factor': float(real_time_factor), **(parameters or {})}
    if lockstep is None:
        lockstep = real_time_factor == 0.0
    with _sim_and_executor(domain_id, overrides, recorder) as (context, sim, executor, nodes):
        commander = DiggingCommander(
            context=context, duration_s=duration_s, frequency_hz=frequency_hz, bound_rad=bound_rad,
            cylinder_force_limits_n=sim.get_parameter('cylinder_force_limits_n').value,
            slew_torque_limit_nm=sim.get_parameter('slew_torque_limit_nm').value,
            lockstep=lockstep)
        nodes.append(commander)
        executor.add_node(commander)
        freeze_gc()
        deadline = time.monotonic() + timeout_s
        while not commander.connected:
            executor.spin_once(timeout_sec=0.01)
            if time.monotonic() > deadline:
                raise TimeoutError('the commander did not connect to the sim node')
        if not lockstep:
            sim.pause(False)
        while not commander.done:
            if lockstep:
                answered = sim.accepted_command_count + 2      # the cylinder forces and the slew torque
                sim.step(sim.steps_per_publish)
                while sim.accepted_command_count < answered and not commander.done:
                    executor.spin_once(timeout_sec=0.005)
                    if time.monotonic() > deadline:
                        break
            else:
                executor.spin_once(timeout_sec=0.1)
            if time.monotonic() > deadline:
                raise TimeoutError(f'the digging cycle did not finish within {timeout_s:g} s')
        summary = commander.summary()
        summary.dropped_commands = sim.rejected_command_count
    if print_summary:
        print(summary.format() if summary.within_bound else summary.verdict())
    return summary


if __name__ == '__main__':
    raise SystemExit(0 if run_demo().within_bound else 1)


def run_trajectory_demo(*, real_time_factor: float = 1.0, foundation: str = 'rigid',
                        soil_resistance: str = 'paper', actuation: str = 'force', domain_id: int | None = None,
                        timeout_s: float = 120.0, print_summary: bool = True, lockstep: bool | None = None,
                        bound_rad: float | None = None) -> CycleSummary:
    """``excavator demo``: the digging cycle sent as one trajectory_msgs/JointTrajectory to the
    ``excavator_controller`` node (ros/controller.py) instead of the example commander; the summary from the
    controller's error on every joint state until the trajectory ends (its result in the log).

    Args: as :func:`run_demo`; ``actuation``: the sim's (``force`` or ``hydraulic``; the controller reads it);
    ``bound_rad`` None: :func:`bound_for` the actuation.
    """
    import numpy as np
    import rclpy
    from trajectory_msgs.msg import JointTrajectory as JointTrajectoryMsg

    from excavator_dynamics.ros.controller import ExcavatorController
    from excavator_dynamics.sim.paper import REFERENCE
    from excavator_dynamics.sim.trajectory import trajectory_from_reference
    from msg_conversions.trajectory import joint_trajectory_msg

    lockstep = real_time_factor == 0.0 if lockstep is None else lockstep
    errors: list[np.ndarray] = []
    times: list[float] = []
    overrides = {'foundation': foundation, 'soil_resistance': soil_resistance, 'actuation': actuation,
                 'initial_joint_positions': [float(v) for v in trajectory(0.0)[0]],
                 'real_time_factor': float(real_time_factor)}
    with _sim_and_executor(domain_id, overrides) as (context, sim, executor, nodes):
        ctl = ExcavatorController(context=context)
        nodes.append(ctl)
        planner = rclpy.create_node('excavator_demo_planner', context=context)
        nodes.append(planner)
        pub = planner.create_publisher(JointTrajectoryMsg, '/excavator_controller/joint_trajectory', 10)
        executor.add_node(ctl)
        executor.add_node(planner)
        freeze_gc()
        wall0 = time.monotonic()
        deadline = wall0 + timeout_s

        def spin_until(condition: Any, what: str) -> None:
            while not condition():
                executor.spin_once(timeout_sec=0.005)
                if time.monotonic() > deadline:
                    raise TimeoutError(f'{what} within {timeout_s:g} s')

        spin_until(lambda: ctl.connected and pub.get_subscription_count() > 0,
                   'the controller did not connect to the sim node')
        traj = trajectory_from_reference(REFERENCE)
        pub.publish(joint_trajectory_msg(traj.joint_names, [(p.time_from_start_s, p.positions, p.velocities,
                                                             p.accelerations) for p in traj.points]))
        if not lockstep:
            sim.pause(False)
        per_answer = 1 if actuation == 'hydraulic' else 2
        seen = ctl.command_count
        started = False
        while True:
            if lockstep:
                taken = sim.accepted_command_count + sim.rejected_command_count
                sim.step(sim.steps_per_publish)
                spin_until(lambda: ctl.command_count > seen and
                           sim.accepted_command_count + sim.rejected_command_count >= taken + per_answer,
                           'the controller did not answer')
            else:
                spin_until(lambda: ctl.command_count > seen, 'no joint state answered')
            seen = ctl.command_count
            status = ctl.core.follower.status
            started = started or status.mode == 'following'
            if started:
                errors.append(np.abs(ctl.last_error_rad))
                times.append(ctl.now_s)
            if started and status.mode != 'following':
                break
        summary = CycleSummary(bound_rad=bound_for(actuation) if bound_rad is None else bound_rad,
                               saturated=ctl.core.saturated_count,
                               dropped_commands=sim.rejected_command_count)
        err = np.array(errors)
        summary.samples = len(err)
        summary.duration_s = times[-1] - times[0]
        summary.rms_error_rad = np.sqrt(np.mean(err ** 2, axis=0))
        summary.max_error_rad = err.max(axis=0)
        summary.wall_s = time.monotonic() - wall0
        summary.real_time_factor = summary.duration_s / summary.wall_s
        result = status.line()
    if print_summary:
        print(f'excavator_controller: {result}')
        lines = summary.format().splitlines()      # the joints' errors (the forces are the controller's own)
        cost_us = np.array(ctl.sample_cost_s) * 1e6
        cost = (f'  excavator_controller: {np.median(cost_us):.0f} µs per sample (median, the whole callback; '
                f'slowest {cost_us.max() / 1e3:.2f} ms)')
        print('\n'.join(lines[:6] + [cost] + lines[-1:]) if summary.within_bound else summary.verdict())
    return summary
