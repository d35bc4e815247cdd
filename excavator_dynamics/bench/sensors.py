"""`excavator bench --node --sensors`: the sensor set's cost on the `excavator_sim` node (issue 24's measure),
two ways: one node switched between its sensors off and on (and where the cost goes) every 0.2 s, and the
physics thread's CPU batch by batch with them on, by the batch's place in the sensors' schedule."""
from __future__ import annotations

import math
import time
from collections.abc import Callable, Mapping
from typing import Any

import numpy as np

from .node import _close_node, _node_in_process, _node_overrides
from .timing import _load_average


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


#: the states :func:`bench_node_sensors` cycles through: the sensors off, their states recorded and their samples
#: computed but not published, on, and the floor (off, their bytes sent bare)
SENSOR_BENCH_KINDS = ('without', 'sampled', 'with', 'floor')


def _busy_classes(suite: Any, batch: int, step_ns: int) -> tuple[int, set[int]]:
    """The sensors' schedule by batch: (L, the batches' starts mod L that record a sample's state or release
    one), L the least common multiple of the batch and the groups' periods (a sample time's release: the batch
    of the first step ``latency_s`` after it)."""
    periods = [g.period for g in suite.groups]
    cycle = math.lcm(batch, *periods)
    busy = set()
    for g in suite.groups:
        latency = -(-g.latency_ns // step_ns)
        for s in range(0, cycle, g.period):
            busy |= {((step - 1) // batch * batch) % cycle for step in (s, s + latency)}
    return cycle, busy


def _batch_fraction(timed_batches: list[tuple[int, int]], busy: set[int], cycle: int, rate_hz: float,
                    share: float) -> tuple[float, float, float]:
    """(the clean batches' mean CPU s, the sensors' CPU s a second, their fraction of the node's CPU without
    them) of batches timed as (place in the schedule, thread CPU ns), the node at ``share`` cores."""
    by_class: dict[int, list[int]] = {}
    for c, ns in timed_batches:
        by_class.setdefault(c, []).append(ns)
    mean = {c: float(np.mean(v)) * 1e-9 for c, v in by_class.items()}
    clean = float(np.mean([m for c, m in mean.items() if c not in busy]))
    extra_s = sum(m - clean for c, m in mean.items() if c in busy)        # CPU s a cycle of sim time
    cpu_s = extra_s * rate_hz / cycle                                     # a sim s = a wall s in real time
    return clean, cpu_s, cpu_s / (share - cpu_s)


def _sensor_batches(node: Any, seconds: float, parts: int = 4) -> dict[str, float]:
    """The physics thread's CPU (``time.thread_time_ns``) of each batch over ``seconds`` of real time with the
    sensors on, by the batch's place in their schedule (:func:`_busy_classes`): the sensors' cost is what the
    batches that sample or release cost beyond those that do neither. Both kinds interleave at the
    publication rate, so the machine's drift, which swamps the switched measure's quartiles, cancels; what
    the sensors' code does to the clean batches after it (their caches) is not in it, nor other threads. The
    batches that also send ``~/terrain`` (once a ``terrain_period_s``, always in the same place of the
    schedule, one that records the GNSS's state) are left out: their cloud is not the sensors'. The same
    figure of each of ``parts`` equal spans of the run (``batch_sensors_fraction_min`` / ``_max``) tells
    how much the machine's spells move it within one run."""
    core, suite = node.core, node.sensors
    cycle, busy = _busy_classes(suite, core.steps_per_publish, core.time_ns(1))
    timed_batches: list[tuple[int, int]] = []
    batch = core._batch
    terrain = core.terrain_steps

    def timed(k: int) -> bool:
        start = core.total_steps
        t0 = time.thread_time_ns()
        ok = batch(k)
        if not terrain or (start + k) // terrain == start // terrain:     # not a batch that sends ~/terrain
            timed_batches.append((start % cycle, time.thread_time_ns() - t0))
        return bool(ok)
    with node._lock:
        core._batch = timed
    spans = []                              # (first batch, last batch, process CPU s, wall s) of each part
    for _ in range(parts):
        first, cpu0, wall0 = len(timed_batches), time.process_time(), time.perf_counter()
        time.sleep(seconds / parts)
        spans.append((first, len(timed_batches), time.process_time() - cpu0, time.perf_counter() - wall0))
    with node._lock:
        del core._batch
    rate = float(core.rate_hz)
    share = sum(cpu for *_, cpu, _ in spans) / sum(wall for *_, wall in spans)
    clean, cpu_s, fraction = _batch_fraction(timed_batches, busy, cycle, rate, share)
    each = [_batch_fraction(timed_batches[a:b], busy, cycle, rate, cpu / wall)[2] for a, b, cpu, wall in spans]
    return {'batch_clean_us': 1e6 * clean, 'batch_sensors_cpu_ms_s': 1e3 * cpu_s,
            'batch_sensors_fraction': fraction, 'batch_sensors_fraction_min': min(each),
            'batch_sensors_fraction_max': max(each), 'batch_parts': parts, 'batch_cpu_share': share,
            'batch_count': len(timed_batches), 'batch_seconds': seconds}


def bench_node_sensors(window_s: float = 0.2, cycles: int = 50, *, foundation: str = 'deformable',
                       soil_resistance: str = 'fee', domain_id: int | None = None,
                       batch_s: float = 20.0) -> dict[str, float]:
    """The sensor set's cost on the node (issue 24's measure): the CPU of ``excavator_sim`` in real time (1 kHz
    physics, 250 Hz publication, no subscriber, hold fallback) with ``sensors: true`` at the default rates of
    config/sensors.yaml (four IMUs, two GNSS antennas and the heading; the transducers only under hydraulic
    actuation) against the same node with its sensors switched off, and the floor of publishing them: the
    node with its sensors off sending the same topics' bytes (430 messages a second) with bare
    ``publish_raw`` calls from its physics thread (:func:`_bare_sensor_publishes`).

    One node, switched between the states of :data:`SENSOR_BENCH_KINDS` every ``window_s`` of wall time,
    under its lock, for ``cycles`` cycles (the order turning each cycle): the machine's speed, which drifts
    by tens of percent over seconds on this kind of machine, is alike for all within a cycle. "Off" detaches
    the suite from the simulation core (no state recorded, no sample computed or published); "sampled" tells
    where the cost goes. Each window's CPU is the process's
    (``time.process_time``, whatever thread). Returns ``cpu_share_<kind>`` (process CPU / wall over that
    kind's windows), ``<kind>_fraction`` and ``<kind>_median`` (against "without": the shares', the median of
    the cycles'), ``overhead_fraction`` (with / without - 1), ``overhead_median`` and ``overhead_p25`` /
    ``overhead_p75`` (of the cycles' ratios: the spread), ``publish_rate_hz_with`` and the settings.

    Then ``batch_s`` seconds with the sensors on, timed batch by batch (:func:`_sensor_batches`):
    ``batch_sensors_fraction`` (the sensors' physics-thread CPU over the node's CPU without it), its
    least and greatest over the run's four spans, with ``batch_sensors_cpu_ms_s`` and ``batch_clean_us``
    (a batch that neither samples nor releases).
    """
    from rclpy.parameter import Parameter

    from ..ros.process import freeze_gc

    base = _node_overrides(foundation, soil_resistance, 1000.0, 250.0)
    node, executor, spinner, context = _node_in_process(domain_id, base + [Parameter('sensors', value=True)],
                                                        namespace='bench_sensors')
    try:
        node.step(1000)                         # warm up (numba, DDS)
        suite, core = node.sensors, node.core
        sim = core.sim
        samples = [*suite.imus.sample(0, sim.q, sim.qd, np.zeros_like(sim.q)), *suite.gnss.sample(0, sim.q)]
        floor = _bare_sensor_publishes(node, node.publication.sensor_encoder.encode(samples))
        lock = node._lock
        samplers = {'with': suite, 'sampled': suite}
        publish, sinks = node.publication.sensors, suite.imus.sinks

        def switch(kind: str) -> None:
            with lock:
                core.sampler = samplers.get(kind)
                node.publication.sensors = publish if kind == 'with' else lambda samples, sent=None: None
                suite.imus.publish_through(*(sinks if kind == 'with' else (None,)))    # the IMUs publish themselves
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
        batches = _sensor_batches(node, batch_s)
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
            'load_average': _load_average(), **batches}


def format_sensor_bench(r: Mapping[str, float]) -> str:
    """Four lines for :func:`bench_node_sensors`'s result."""
    return (f'sensors on the node ({r["foundation"]} foundation, soil {r["soil_resistance"]}, 1 kHz physics, 250 Hz '
            f'publication, the default sensor rates, real time; one node switched off / on / floor every '
            f'{r["window_s"]:g} s, {r["cycles"]} cycles; load average {r["load_average"]:.2f}): CPU '
            f'{r["cpu_share_without"]:.3f} -> {r["cpu_share_with"]:.3f} cores, {100 * r["overhead_fraction"]:+.1f} % '
            f'(median of the cycles {100 * r["overhead_median"]:+.1f} %, quartiles {100 * r["overhead_p25"]:+.1f} / '
            f'{100 * r["overhead_p75"]:+.1f} %; target <= 10 %), {r["publish_rate_hz_with"]:.1f} Hz published with '
            f'them\n'
            f'  where it goes: recorded and computed but not published {100 * r["sampled_fraction"]:+.1f} % '
            f'(median {100 * r["sampled_median"]:+.1f} %)\n'
            f'  the floor: the node without sensors and 430 bare publish_raw calls a second of their bytes '
            f'{r["cpu_share_floor"]:.3f} cores, {100 * r["floor_fraction"]:+.1f} % (median of the cycles '
            f'{100 * r["floor_median"]:+.1f} %)\n'
            f'  batch by batch, {r["batch_seconds"]:g} s with them on ({r["batch_count"]} batches, the node at '
            f'{r["batch_cpu_share"]:.3f} cores): the batches that sample or release cost '
            f'{r["batch_sensors_cpu_ms_s"]:.2f} ms of the physics thread a second beyond those that do neither '
            f'({r["batch_clean_us"]:.0f} us each) = {100 * r["batch_sensors_fraction"]:+.1f} % of the node\'s '
            f'CPU without them (its {r["batch_parts"]} spans of {r["batch_seconds"] / r["batch_parts"]:g} s '
            f'{100 * r["batch_sensors_fraction_min"]:+.1f} to {100 * r["batch_sensors_fraction_max"]:+.1f} %; '
            f'target <= 10 %)')
