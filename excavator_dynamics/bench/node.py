"""`excavator bench --node`: the `excavator_sim` node in this process against the ROS-free simulator loop of the
same configuration."""
from __future__ import annotations

import os
import threading
import time
from collections.abc import Callable, Mapping
from typing import Any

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


def _bare_sensor_publishes(node: object, datas: list[tuple[str, bytes]]) -> Callable[[bool], None]:
    """Publishers of the sensor topics on ``node`` and a switch: while on, each of its publications also
    sends the sensor topics' bytes ``datas`` (CDR, by topic key) with bare ``publish_raw`` calls at the
    default rates: the IMUs' four when the step count passes a multiple of 10 (100 Hz at 1 kHz), the GNSS
    topics' when it passes a multiple of 100 (10 Hz). The floor of publishing the sensors, from the physics
    thread at the moments the node publishes them, without sampling or encoding."""
    from ..recording import topics as tp
    from ..ros.publication import topic_qos, topic_type

    raw = {key: node.create_publisher(topic_type(key), tp.BY_KEY[key].name,  # type: ignore[attr-defined]
                                      topic_qos(key)).handle.publish_raw for key, _ in datas}
    imu = [(raw[k], d) for k, d in datas if k.startswith('imu_')]
    gnss = [(raw[k], d) for k, d in datas if k.startswith('gnss_')]
    core = node.core  # type: ignore[attr-defined]
    publish = core._publish
    last = [core.total_steps]
    on = [False]

    def publish_with_sensors() -> None:
        publish()
        now, before = core.total_steps, last[0]
        last[0] = now
        if not on[0]:
            return
        if now // 10 != before // 10:
            for send, data in imu:
                send(data)
        if now // 100 != before // 100:
            for send, data in gnss:
                send(data)
    core._publish = publish_with_sensors

    def switch(value: bool) -> None:
        on[0] = value
    return switch


#: the states :func:`bench_node_sensors` cycles through: the sensors off, only the batch split at their
#: steps, sampled but not published, on, and the floor (off, their bytes sent bare)
SENSOR_BENCH_KINDS = ('without', 'split', 'sampled', 'with', 'floor')


class _SplitOnly:
    """A sampler due where the sensors are, sampling nothing: the batch split alone."""

    def __init__(self, suite: Any) -> None:
        self.next_due = suite.next_due

    def sample(self, step: int, stamp_ns: int, inputs: Any) -> int:
        return 0


def bench_node_sensors(window_s: float = 0.2, cycles: int = 50, *, foundation: str = 'deformable',
                       soil_resistance: str = 'fee', domain_id: int | None = None) -> dict[str, float]:
    """The sensor set's cost on the node (issue 24's measure): the CPU of ``excavator_sim`` in real time (1 kHz
    physics, 250 Hz publication, no subscriber, hold fallback) with ``sensors: true`` at the default rates of
    config/sensors.yaml (four IMUs, two GNSS antennas and the heading; the transducers only under hydraulic
    actuation) against the same node with its sensors switched off, and the floor of publishing them: the
    node with its sensors off sending the same topics' bytes (430 messages a second) with bare
    ``publish_raw`` calls from its physics thread (:func:`_bare_sensor_publishes`).

    One node, switched between the states of :data:`SENSOR_BENCH_KINDS` every ``window_s`` of wall time,
    under its lock, for ``cycles`` cycles (the order turning each cycle): the machine's speed, which drifts
    by tens of percent over seconds on this kind of machine, is alike for all within a cycle. "Off" detaches
    the suite from the simulation core (no batch split at the sensors' steps, no sampling, no sensor
    publication); "split" and "sampled" tell where the cost goes. Each window's CPU is the process's
    (``time.process_time``, whatever thread). Returns ``cpu_share_<kind>`` (process CPU / wall over that
    kind's windows), ``<kind>_fraction`` and ``<kind>_median`` (against "without": the shares', the median of
    the cycles'), ``overhead_fraction`` (with / without - 1), ``overhead_median`` and ``overhead_p25`` /
    ``overhead_p75`` (of the cycles' ratios: the spread), ``publish_rate_hz_with`` and the settings.
    """
    from rclpy.parameter import Parameter

    from ..ros.process import freeze_gc

    base = _node_overrides(foundation, soil_resistance, 1000.0, 250.0)
    node, executor, spinner, context = _node_in_process(domain_id, base + [Parameter('sensors', value=True)],
                                                        namespace='bench_sensors')
    try:
        node.step(1000)                         # warm up (numba, DDS)
        suite, core = node.sensors, node.core
        inputs = core.sim.sensor_inputs()
        samples = [*suite.imus.sample_inputs(0, inputs), *suite.gnss.sample(0, inputs.q)]
        floor = _bare_sensor_publishes(node, node.publication.sensor_encoder.encode(samples))
        lock = node._lock

        samplers = {'with': suite, 'split': _SplitOnly(suite), 'sampled': suite}
        publish = node.publication.sensors

        def switch(kind: str) -> None:
            with lock:
                core.sampler = samplers.get(kind)
                node.publication.sensors = publish if kind == 'with' else lambda samples, sent=None: None
                floor(kind == 'floor')

        switch('without')
        node.start_physics()
        freeze_gc()
        time.sleep(0.5)
        cpu = {kind: [] for kind in SENSOR_BENCH_KINDS}
        wall = {kind: [] for kind in SENSOR_BENCH_KINDS}
        published = {kind: 0 for kind in SENSOR_BENCH_KINDS}
        for i in range(cycles):
            order = SENSOR_BENCH_KINDS[i % len(SENSOR_BENCH_KINDS):] + SENSOR_BENCH_KINDS[:i % len(SENSOR_BENCH_KINDS)]
            for kind in (order if i % 2 == 0 else order[::-1]):
                switch(kind)
                n0, wall0, cpu0 = node.publish_count, time.perf_counter(), time.process_time()
                time.sleep(window_s)
                n1, wall1, cpu1 = node.publish_count, time.perf_counter(), time.process_time()
                cpu[kind].append(cpu1 - cpu0)
                wall[kind].append(wall1 - wall0)
                published[kind] += n1 - n0
        switch('with')
        stalled = [kind for kind in SENSOR_BENCH_KINDS if not published[kind]]
        if stalled:
            raise RuntimeError(f'bench_node_sensors: the node published nothing in the states {stalled} (its '
                               'physics thread stopped? see its log above)')
    finally:
        _close_node(node, executor, spinner, context)
    share = {kind: sum(cpu[kind]) / sum(wall[kind]) for kind in SENSOR_BENCH_KINDS}
    per_cycle = {kind: np.array(cpu[kind]) / np.array(wall[kind]) for kind in SENSOR_BENCH_KINDS}
    ratio = per_cycle['with'] / per_cycle['without'] - 1.0
    return {**{f'cpu_share_{kind}': share[kind] for kind in SENSOR_BENCH_KINDS},
            **{f'{kind}_fraction': share[kind] / share['without'] - 1.0 for kind in SENSOR_BENCH_KINDS[1:]},
            **{f'{kind}_median': float(np.median(per_cycle[kind] / per_cycle['without'] - 1.0))
               for kind in SENSOR_BENCH_KINDS[1:]},
            'overhead_fraction': share['with'] / share['without'] - 1.0,
            'overhead_median': float(np.median(ratio)),
            'overhead_p25': float(np.percentile(ratio, 25)), 'overhead_p75': float(np.percentile(ratio, 75)),
            'publish_rate_hz_with': published['with'] / sum(wall['with']),
            'window_s': window_s, 'cycles': cycles, 'foundation': foundation, 'soil_resistance': soil_resistance,
            'load_average': _load_average()}


def format_sensor_bench(r: Mapping[str, float]) -> str:
    """Two lines for :func:`bench_node_sensors`'s result."""
    return (f'sensors on the node ({r["foundation"]} foundation, soil {r["soil_resistance"]}, 1 kHz physics, 250 Hz '
            f'publication, the default sensor rates, real time; one node switched off / on / floor every '
            f'{r["window_s"]:g} s, {r["cycles"]} cycles; load average {r["load_average"]:.2f}): CPU '
            f'{r["cpu_share_without"]:.3f} -> {r["cpu_share_with"]:.3f} cores, {100 * r["overhead_fraction"]:+.1f} % '
            f'(median of the cycles {100 * r["overhead_median"]:+.1f} %, quartiles {100 * r["overhead_p25"]:+.1f} / '
            f'{100 * r["overhead_p75"]:+.1f} %; target <= 10 %), {r["publish_rate_hz_with"]:.1f} Hz published with '
            f'them\n'
            f'  where it goes: the batch split alone {100 * r["split_fraction"]:+.1f} % (median '
            f'{100 * r["split_median"]:+.1f} %), sampled but not published {100 * r["sampled_fraction"]:+.1f} % '
            f'(median {100 * r["sampled_median"]:+.1f} %)\n'
            f'  the floor: the node without sensors and 430 bare publish_raw calls a second of their bytes '
            f'{r["cpu_share_floor"]:.3f} cores, {100 * r["floor_fraction"]:+.1f} % (median of the cycles '
            f'{100 * r["floor_median"]:+.1f} %)')
