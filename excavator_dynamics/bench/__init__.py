"""`excavator bench`: the speed of the dynamics, the soil model, recording and the node, printed.

Benchmarks, never timed tests. Everything that starts ROS keeps DDS on loopback in its own domain.
"""
from __future__ import annotations

from ..conventions import FOUNDATIONS
from ..dynamics.model import load_model
from .control import bench_control, format_control_bench
from .dynamics import (
    bench_hydraulics,
    bench_pinocchio,
    bench_soil_coupling,
    call_timers,
    dynamics_table,
    format_hydraulics_bench,
    format_table,
    mujoco_timers,
    pinocchio_timer,
    rollout_timer,
    step_timers,
)
from .flood import bench_flood, flood_commands, format_flood_bench
from .node import bench_node, bench_simulator_loop, format_node_bench
from .recording import bench_node_recording, bench_recording, format_recording_bench
from .sensors import bench_node_sensors, format_sensor_bench

__all__ = ['bench_control', 'bench_flood', 'bench_hydraulics', 'bench_node', 'bench_node_recording',
           'bench_node_sensors', 'bench_pinocchio', 'bench_recording', 'bench_simulator_loop',
           'bench_soil_coupling', 'call_timers', 'dynamics_table', 'flood_commands', 'format_control_bench',
           'format_flood_bench', 'format_hydraulics_bench', 'format_node_bench', 'format_recording_bench',
           'format_sensor_bench', 'format_table', 'main', 'mujoco_timers', 'pinocchio_timer',
           'rollout_timer', 'step_timers']


def main(*, rate_hz: float = 1000.0, threads: int = 2) -> None:
    """Print the dynamics table (with pin.aba and MuJoCo measured in the same run when installed), the soil
    coupling, the hydraulics, the control laws and the recording benchmarks."""
    print(f'excavator bench: one process, RK4 at {rate_hz:g} Hz, best of repeated runs; references: '
          'pin.aba (per-call costs), MuJoCo RK4 mj_step (RK4 steps), mujoco.rollout (rollouts)')
    rows = dynamics_table(rate_hz=rate_hz, threads=threads)
    print(format_table(rows))
    eval_us = next(r[1] for r in rows if r[0].startswith('deformable: compiled evaluation'))
    soil = bench_soil_coupling(load_model(foundation='deformable'))
    print(f'  soil model (FEE, digging 0.1 m deep, default terrain), deformable: simulator step '
          f'{soil["step_us"]:6.2f} -> {soil["step_with_soil_us"]:6.2f} us: +{soil["soil_us"]:5.2f} us a step, '
          f'{100 * soil["soil_us"] / soil["step_us"]:4.1f} % of the step; per evaluation (the force is held over '
          f'the step\'s four) {soil["soil_us"] / 4:4.2f} us = {100 * soil["soil_us"] / (4 * eval_us):4.1f} % of one')
    for foundation in FOUNDATIONS:
        print(format_hydraulics_bench(bench_hydraulics(load_model(foundation=foundation)), foundation))
    print(format_control_bench(bench_control()))
    print(format_recording_bench(bench_recording()))
