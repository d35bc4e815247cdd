"""`excavator bench --node`: the `excavator_sim` node in this process against the ROS-free simulator loop of the
same configuration."""
from __future__ import annotations

import os
import threading
import time

import numpy as np

from ..dynamics.model import load_model
from .dynamics import bench_pinocchio
from .timing import _load_average, _run_queue_wait_s


def bench_simulator_loop(*, foundation: str = 'deformable', soil_resistance: str = 'fee',
                         physics_rate_hz: float = 1000.0, publish_rate_hz: float = 250.0,
                         sim_seconds: float = 20.0, paced_wall_s: float = 3.0) -> dict[str, float]:
    """The ROS-free reference of the node's figures: the same simulation in a plain loop.

    The node's configuration without ROS: one ``Simulator.step(1)`` Python call a physics step, the hold
    policy (CommandPolicy, the node's no-commander path) before every publication period, and a
    ``snapshot()`` at every publication (what any consumer of the state needs). Run twice: as fast as
    possible for ``sim_seconds`` of sim time, then paced in real time for ``paced_wall_s`` (sleeping to the
    wall-clock time of each publication, as the node's physics thread does, but without ROS).

    Returns:
        ``cpu_per_sim_s`` (CPU s per sim s, as fast as possible: the reference of the node's ratios),
        ``wall_per_sim_s`` (wall s per sim s in that run: its real-time bound on the machine as loaded now),
        ``run_queue_share`` (the share of that wall time it waited for a core), ``paced_cpu_per_sim_s``
        (CPU s per sim s paced in real time: what waking 250 times a second costs without ROS).
    """
    from ..sim.command_policy import CommandPolicy
    from ..sim.simulator import Simulator
    from ..soil import load_soil

    model = load_model(foundation=foundation)
    soil = None if soil_resistance == 'none' else load_soil(model, overrides={'resistance': soil_resistance})
    sim = Simulator(model, rate_hz=physics_rate_hz, soil=soil)
    policy = CommandPolicy(sim)
    policy.engage_fallback()
    per_publish = max(1, round(physics_rate_hz / publish_rate_hz))
    period_s = per_publish / physics_rate_hz

    def run(periods: int, paced: bool) -> tuple[float, float, float]:
        cpu0, wait0, wall0 = time.thread_time(), _run_queue_wait_s(), time.perf_counter()
        for i in range(periods):
            if paced:
                delay = wall0 + (i + 1) * period_s - time.perf_counter()
                if delay > 0.0:
                    time.sleep(delay)
            policy.before_steps()
            for _ in range(per_publish):
                sim.step(1)
            sim.snapshot()
        sim_s = periods * period_s
        wall = time.perf_counter() - wall0
        return (time.thread_time() - cpu0) / sim_s, wall / sim_s, (_run_queue_wait_s() - wait0) / wall

    run(50, False)                                  # warm up
    cpu, wall, waited = run(int(sim_seconds / period_s), False)
    paced_cpu, _, _ = run(int(paced_wall_s / period_s), True)
    return {'cpu_per_sim_s': cpu, 'wall_per_sim_s': wall, 'run_queue_share': waited,
            'paced_cpu_per_sim_s': paced_cpu}


def _node_in_process(domain_id: int | None, overrides: list, **kwargs: object) -> tuple:
    """An ``excavator_sim`` node in this process (own context, loopback only), its executor spinning on a
    thread of its own, the physics thread not started. Returns (node, executor, spinner, context)."""
    import rclpy
    from rclpy.executors import SingleThreadedExecutor

    from ..ros.node import ExcavatorSimNode
    from ..ros.process import loopback_only

    if domain_id is None:
        domain_id = int(os.environ.get('ROS_DOMAIN_ID', '0') or 0)
    loopback_only()
    context = rclpy.context.Context()
    rclpy.init(context=context, domain_id=domain_id)
    node = ExcavatorSimNode(context=context, parameter_overrides=overrides, start_physics_thread=False,
                            **kwargs)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(node)
    spinner = threading.Thread(target=executor.spin, name='bench_executor', daemon=True)
    spinner.start()
    return node, executor, spinner, context


def _close_node(node: object, executor: object, spinner: threading.Thread, context: object) -> None:
    import rclpy

    node.stop_physics()
    executor.shutdown()
    spinner.join(timeout=5.0)
    node.destroy_node()
    rclpy.try_shutdown(context=context)


def _node_overrides(foundation: str, soil_resistance: str, physics_rate_hz: float,
                    publish_rate_hz: float) -> list:
    from rclpy.parameter import Parameter

    return [Parameter('foundation', value=foundation), Parameter('soil_resistance', value=soil_resistance),
            Parameter('physics_rate_hz', value=float(physics_rate_hz)),
            Parameter('publish_rate_hz', value=float(publish_rate_hz)),
            Parameter('real_time_factor', value=1.0), Parameter('command_timeout_s', value=0.5)]


def bench_node(duration_s: float = 30.0, *, foundation: str = 'deformable', soil_resistance: str = 'fee',
               fast_duration_s: float = 5.0,
               physics_rate_hz: float = 1000.0, publish_rate_hz: float = 250.0,
               domain_id: int | None = None) -> dict[str, float]:
    """Measure the node: CPU share and step lateness in real time, then the top real-time factor.

    The node runs in this process, in its own context and domain, loopback only, with every topic published
    (the soil model gives ``~/terrain``) and no subscriber. With no commander connected it runs the hold
    policy, the costlier path. The defaults are the issue's targets: deformable foundation, soil on. Then
    the ROS-free loop of the same configuration (:func:`bench_simulator_loop`) runs, right after the
    node's as-fast-as-possible run, so that both see the machine loaded alike.

    Returns:
        ``cpu_share`` (process CPU time / wall time over the real-time run: 1.0 = one core),
        ``lateness_p50_ms``, ``lateness_p99_ms``, ``lateness_max_ms``, ``run_queue_ms_per_wake`` (the
        physics thread's mean wait for a core after a wake-up: the machine's share of the lateness),
        ``achieved_rtf_realtime``,
        ``max_rtf`` (sim time / wall time as fast as possible), ``max_rtf_run_queue_share`` (the share of
        that wall time the physics thread waited for a core), the loop's figures (``loop_*``), the ratios,
        ``pin_aba_us``, ``load_average`` (1-minute, at the start and the end) and the settings.
    """
    from rclpy.parameter import Parameter

    from ..ros.process import freeze_gc

    load_start = _load_average()
    node, executor, spinner, context = _node_in_process(
        domain_id, _node_overrides(foundation, soil_resistance, physics_rate_hz, publish_rate_hz))
    try:
        # Warm-up (numba, DDS), then real time.
        node.step(int(physics_rate_hz))
        freeze_gc()
        node.start_physics()
        physics_tid = next(t.native_id for t in threading.enumerate() if t.name == 'excavator_physics')
        time.sleep(1.0)
        node.pacing.clear_lateness()
        steps0, wall0, cpu0 = node.total_steps, time.perf_counter(), time.process_time()
        wait0 = _run_queue_wait_s(physics_tid)
        time.sleep(duration_s)
        steps1, wall1, cpu1 = node.total_steps, time.perf_counter(), time.process_time()
        wait1 = _run_queue_wait_s(physics_tid)
        late = node.lateness_s() * 1e3
        node.set_parameters([Parameter('real_time_factor', value=0.0)])
        time.sleep(0.5)
        steps2, wall2, cpu2 = node.total_steps, time.perf_counter(), time.process_time()
        wait2 = _run_queue_wait_s(physics_tid)
        time.sleep(fast_duration_s)
        steps3, wall3, cpu3 = node.total_steps, time.perf_counter(), time.process_time()
        wait3 = _run_queue_wait_s(physics_tid)
    finally:
        _close_node(node, executor, spinner, context)
    dt = 1.0 / physics_rate_hz
    loop = bench_simulator_loop(foundation=foundation, soil_resistance=soil_resistance,
                                physics_rate_hz=physics_rate_hz, publish_rate_hz=publish_rate_hz)
    reference = loop['cpu_per_sim_s']
    cpu_share = (cpu1 - cpu0) / (wall1 - wall0)
    achieved = (steps1 - steps0) * dt / (wall1 - wall0)
    max_rtf = (steps3 - steps2) * dt / (wall3 - wall2)
    return {
        'pin_aba_us': bench_pinocchio(load_model()) or float('nan'),
        'load_average_start': load_start,
        'load_average_end': _load_average(),
        'loop_cpu_per_sim_s': reference,
        'loop_wall_per_sim_s': loop['wall_per_sim_s'],
        'loop_run_queue_share': loop['run_queue_share'],
        'loop_paced_cpu_per_sim_s': loop['paced_cpu_per_sim_s'],
        'cpu_ratio': cpu_share / achieved / reference,
        'cpu_ratio_paced': cpu_share / achieved / loop['paced_cpu_per_sim_s'],
        'max_rtf_ratio': max_rtf * loop['wall_per_sim_s'],
        'max_rtf_ratio_cpu_bound': max_rtf * reference,
        'max_rtf_per_cpu': (steps3 - steps2) * dt / (cpu3 - cpu2),
        'max_rtf_run_queue_share': (wait3 - wait2) / (wall3 - wall2),
        'foundation': foundation,
        'soil_resistance': soil_resistance,
        'physics_rate_hz': physics_rate_hz,
        'publish_rate_hz': publish_rate_hz,
        'duration_s': duration_s,
        'cpu_share': cpu_share,
        'lateness_p50_ms': float(np.percentile(late, 50)) if late.size else float('nan'),
        'lateness_p99_ms': float(np.percentile(late, 99)) if late.size else float('nan'),
        'lateness_max_ms': float(late.max()) if late.size else float('nan'),
        'run_queue_ms_per_wake': (wait1 - wait0) * 1e3 / max(late.size, 1),
        'achieved_rtf_realtime': achieved,
        'max_rtf': max_rtf,
    }


def format_node_bench(result: dict[str, float]) -> str:
    """A human-readable summary of :func:`bench_node`'s result."""
    r = result
    return (f'node benchmark ({r["foundation"]} foundation, soil {r["soil_resistance"]}, '
            f'{r["physics_rate_hz"]:g} Hz physics, '
            f'{r["publish_rate_hz"]:g} Hz publishing, {r["duration_s"]:g} s real time); '
            f'this machine: pin.aba {r["pin_aba_us"]:.2f} µs, load average {r["load_average_start"]:.2f} '
            f'-> {r["load_average_end"]:.2f}\n'
            f'  ROS-free Simulator loop (same config) {1e3 * r["loop_cpu_per_sim_s"]:.1f} ms CPU per sim s '
            f'(real-time bound {1 / r["loop_cpu_per_sim_s"]:.1f} x per CPU s, {1 / r["loop_wall_per_sim_s"]:.1f} x '
            f'in wall time, {100 * r["loop_run_queue_share"]:.0f} % of it waiting for a core); paced in real '
            f'time {1e3 * r["loop_paced_cpu_per_sim_s"]:.1f} ms CPU per sim s\n'
            f'  CPU share            {100 * r["cpu_share"]:.1f} % of one core = {r["cpu_ratio"]:.2f} x the '
            f'ROS-free loop per sim s (target <= 2.5); {r["cpu_ratio_paced"]:.2f} x the loop paced in real time\n'
            f'  batch lateness       p50 {r["lateness_p50_ms"]:.3f} ms, p99 {r["lateness_p99_ms"]:.3f} ms, '
            f'max {r["lateness_max_ms"]:.3f} ms (targets p99 <= 1, max <= 5 idle); the physics thread waited '
            f'{r["run_queue_ms_per_wake"]:.3f} ms a wake-up on average for a core\n'
            f'  real-time factor     {r["achieved_rtf_realtime"]:.4f} achieved at 1.0\n'
            f'  as fast as possible  {r["max_rtf"]:.2f} x real time = {r["max_rtf_ratio"]:.2f} x the ROS-free '
            f'loop\'s rate in wall time (target >= 0.6; {r["max_rtf_ratio_cpu_bound"]:.2f} x its CPU bound, the '
            f'physics thread waiting for a core {100 * r["max_rtf_run_queue_share"]:.0f} % of the time); per CPU '
            f'second {r["max_rtf_per_cpu"]:.2f} x = {r["max_rtf_per_cpu"] * r["loop_cpu_per_sim_s"]:.2f} x')
