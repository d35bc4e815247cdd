"""`excavator bench --flood`: the node in real time under a flood of malformed commands from another process."""
from __future__ import annotations

import os
import time
from collections.abc import Mapping
from pathlib import Path

import numpy as np

from ..recording.hooks import RecorderHooks


def flood_commands(domain_id: int, *, rate_hz: float, duration_s: float, valid_period_s: float) -> None:
    """Publish malformed commands at ``rate_hz`` on each command topic, and a valid cylinder command every
    ``valid_period_s``; print ``valid <k> <wall ns>`` for each valid one (the flooder of :func:`bench_flood`,
    run in a process of its own)."""
    import rclpy
    from std_msgs.msg import Float64, Float64MultiArray

    from ..ros.process import loopback_only
    loopback_only(domain_id)
    rclpy.init()
    node = rclpy.create_node('flooder')
    cyl = node.create_publisher(Float64MultiArray, '/excavator_sim/cylinder_forces', 10)
    slew = node.create_publisher(Float64, '/excavator_sim/slew_torque', 10)
    # The valid commands come from a publisher of their own, as from a commander beside the flooder: a
    # reliable writer whose history (10) is full overwrites its unacknowledged samples, so the flood's own
    # writer loses messages when the node falls behind, and the node cannot see what was never delivered.
    valid = node.create_publisher(Float64MultiArray, '/excavator_sim/cylinder_forces', 10)
    while min(p.get_subscription_count() for p in (cyl, slew, valid)) == 0:
        time.sleep(0.01)
    time.sleep(0.5)
    bad_cyl = [Float64MultiArray(data=[1.0, 2.0]), Float64MultiArray(data=[float('nan'), 0.0, 0.0]),
               Float64MultiArray(data=[1.0e9, 0.0, 0.0]), Float64MultiArray(data=[0.0] * 40)]
    bad_slew = [Float64(data=float('nan')), Float64(data=1.0e12), Float64(data=float('inf'))]
    t0 = time.perf_counter()
    next_valid, sent, k = t0, 0, 0
    while (now := time.perf_counter()) - t0 < duration_s:
        due = int(rate_hz * (now - t0))
        while sent < due:
            cyl.publish(bad_cyl[sent % len(bad_cyl)])
            slew.publish(bad_slew[sent % len(bad_slew)])
            sent += 1
        if now >= next_valid:
            valid.publish(Float64MultiArray(data=[1.0e5 + k, -2.0e4, -500.0]))
            print(f'valid {k} {time.time_ns()}', flush=True)
            k += 1
            next_valid += valid_period_s
        time.sleep(0.0005)
    print(f'malformed {sent}', flush=True)
    node.destroy_node()
    rclpy.shutdown()


class _AppliedCommands(RecorderHooks):
    """A recorder hook that notes the wall time at which each flooder's valid command was applied."""

    def __init__(self) -> None:
        self.applied_ns: dict[int, int] = {}

    def record_applied_command(self, step: int, slew_torque_nm: float, cylinder_forces_n: np.ndarray, *,
                               time_ns: int) -> None:
        k = float(cylinder_forces_n[0]) - 1.0e5
        if 0.0 <= k < 1.0e6 and k == int(k) and int(k) not in self.applied_ns:
            self.applied_ns[int(k)] = time.time_ns()


def bench_flood(duration_s: float = 20.0, *, rate_hz: float = 5600.0, valid_period_s: float = 0.2,
                within_s: float = 0.2, domain_id: int | None = None, cpu_load: int = 0) -> dict[str, float]:
    """The node in real time (default parameters) under a flood of malformed commands from another process:
    ``rate_hz`` messages/s on each of ``~/cylinder_forces`` and ``~/slew_torque`` (wrong lengths, NaN,
    beyond the limits), with a valid cylinder command every ``valid_period_s``; and ``cpu_load`` CPU-bound
    processes beside them (a busy loop each), as other work on the machine.

    Returns:
        ``publish_rate_hz`` (state publications per wall second during the flood; 250 asked),
        ``valid_sent``, ``valid_accepted`` (the valid commands the node took and accepted: none drowned in
        the flood; a command superseded by the next one before a physics step, as when the machine starves
        the physics thread for a valid period, counts), ``valid_applied`` (within ``within_s`` of wall time of
        being sent), ``applied_fraction``, ``malformed_sent``, ``rejected`` (counted by the node),
        ``cpu_share`` of the node's process,
        ``real_time_factor`` (achieved during the flood), ``cpu_load``, ``load_average`` (1 min, at the end).
    """
    import subprocess
    import sys
    import threading

    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.parameter import Parameter

    from ..ros.node import ExcavatorSimNode
    from ..ros.process import freeze_gc, loopback_only

    if domain_id is None:
        domain_id = int(os.environ.get('ROS_DOMAIN_ID', '0') or 0)
    loopback_only()
    context = rclpy.context.Context()
    rclpy.init(context=context, domain_id=domain_id)
    applied = _AppliedCommands()
    node = ExcavatorSimNode(context=context, parameter_overrides=[Parameter('command_timeout_s', value=0.0)],
                            recorder=applied)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(node)
    spinner = threading.Thread(target=executor.spin, daemon=True)
    spinner.start()
    freeze_gc()
    code = (f'from excavator_dynamics.bench.flood import flood_commands; flood_commands({domain_id}, '
            f'rate_hz={rate_hz}, duration_s={duration_s}, valid_period_s={valid_period_s})')
    flooder = subprocess.Popen([sys.executable, '-c', code], stdout=subprocess.PIPE, text=True,
                               env={**os.environ, 'PYTHONPATH': str(Path(__file__).resolve().parents[2])})
    burners = [subprocess.Popen([sys.executable, '-c', 'while True: pass']) for _ in range(cpu_load)]
    sent: dict[int, int] = {}
    malformed = 0
    try:
        assert flooder.stdout is not None
        line = flooder.stdout.readline()            # the first valid command: the flood has begun
        pubs0, rejected0, wall0, cpu0 = node.publish_count, node.rejected_command_count, time.perf_counter(), \
            time.process_time()
        steps0, taken0, inbox_cpu0 = node.total_steps, _taken(node), node.inbox.cpu_s
        while line:
            kind, *rest = line.split()
            if kind == 'valid':
                sent[int(rest[0])] = int(rest[1])
            elif kind == 'malformed':
                malformed = int(rest[0])
                break
            line = flooder.stdout.readline()
        pubs1, rejected1, wall1, cpu1 = node.publish_count, node.rejected_command_count, time.perf_counter(), \
            time.process_time()
        steps1, taken1, inbox_cpu1 = node.total_steps, _taken(node), node.inbox.cpu_s
        flooder.wait(timeout=30)
        time.sleep(min(within_s, 0.5))            # the last valid command: applied, or not
    finally:
        for burner in burners:
            burner.kill()
        if flooder.poll() is None:
            flooder.kill()
        node.stop_physics()
        executor.shutdown()
        spinner.join(timeout=5.0)
        node.destroy_node()
        rclpy.try_shutdown(context=context)
    ok = sum(1 for k, t in sent.items() if k in applied.applied_ns and applied.applied_ns[k] - t <= within_s * 1e9)
    return {
        'rate_hz': rate_hz, 'duration_s': duration_s,
        'publish_rate_hz': (pubs1 - pubs0) / (wall1 - wall0),
        'valid_sent': len(sent), 'valid_accepted': node.accepted_command_count, 'valid_applied': ok,
        'applied_fraction': ok / max(1, len(sent)),
        'malformed_sent': 2 * malformed, 'rejected': rejected1 - rejected0,
        'cpu_share': (cpu1 - cpu0) / (wall1 - wall0),
        'real_time_factor': (steps1 - steps0) / node.physics_rate_hz / (wall1 - wall0),
        'command_cpu_us': 1e6 * (inbox_cpu1 - inbox_cpu0) / max(1, taken1 - taken0),
        'cpu_load': cpu_load, 'load_average': os.getloadavg()[0],
    }


def _taken(node: object) -> int:
    return node.accepted_command_count + node.rejected_command_count


def format_flood_bench(result: Mapping[str, float]) -> str:
    """A human-readable summary of :func:`bench_flood`'s result."""
    r = result
    return (f'flood of {r["rate_hz"]:.0f} malformed msgs/s on each command topic for {r["duration_s"]:.0f} s: '
            f'publication {r["publish_rate_hz"]:.1f} Hz (250 asked); valid commands applied within 0.2 s: '
            f'{r["valid_applied"]:.0f} / {r["valid_sent"]:.0f} ({100 * r["applied_fraction"]:.0f} %), accepted '
            f'{r["valid_accepted"]:.0f}; '
            f'{r["rejected"]:.0f} of {r["malformed_sent"]:.0f} malformed rejected by the node (the rest were '
            f'dropped on the way), {r["command_cpu_us"]:.1f} us of CPU a command taken; node process CPU '
            f'{r["cpu_share"]:.2f} cores; real-time factor '
            f'{r["real_time_factor"]:.3f}; {r["cpu_load"]:.0f} CPU-bound processes beside, load average '
            f'{r["load_average"]:.1f} on {os.cpu_count()} cores')
