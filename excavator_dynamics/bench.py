"""`excavator bench`: the speed of the dynamics, printed (a benchmark, never a timed test)."""
from __future__ import annotations

import time
from typing import Callable

import numpy as np

from . import _kernel as k
from .integrators import rk4
from .model import ExcavatorModel, load_model


def _best_us(fn: Callable[[], object], count: int, repeats: int = 5) -> float:
    """The best of `repeats` means over `count` calls, in microseconds per call."""
    best = np.inf
    for _ in range(repeats):
        t0 = time.perf_counter()
        for _ in range(count):
            fn()
        best = min(best, (time.perf_counter() - t0) / count)
    return best * 1e6


def _state(model: ExcavatorModel) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    q = model.state_from_joints()
    qd = np.zeros(model.dof)
    qd[model.joint_index] = [0.1, -0.2, 0.3, -0.4]
    slew, forces = model.static_actuator_forces(q)
    return q, qd, np.r_[slew, forces]


def bench_model(model: ExcavatorModel, *, rate_hz: float = 1000.0, seconds: float = 2.0) -> dict[str, float]:
    """µs per dynamics evaluation (compiled loop and one Python call), µs per RK4 step, real-time factor."""
    q, qd, act = _state(model)
    tip = np.zeros(3)
    count = 20000
    k.repeat_accelerations(10, q, qd, act, tip, *model._args)
    t0 = time.perf_counter()
    k.repeat_accelerations(count, q, qd, act, tip, *model._args)
    eval_us = (time.perf_counter() - t0) / count * 1e6
    call_us = _best_us(lambda: k.accelerations(q, qd, act, tip, *model._args), 5000)
    steps = int(seconds * rate_hz)
    rk4(model, q, qd, rate_hz=rate_hz, steps=1)
    step_us = _best_us(lambda: rk4(model, q, qd, rate_hz=rate_hz, steps=1, slew_torque_nm=act[0],
                                   cylinder_forces_n=act[1:]), steps, repeats=3)
    return {'eval_us': eval_us, 'eval_call_us': call_us, 'step_us': step_us,
            'real_time_factor': 1e6 / (step_us * rate_hz)}


def bench_pinocchio(model: ExcavatorModel) -> float | None:
    """µs per pin.aba on the exported URDF (rigid tree), or None without pinocchio."""
    try:
        import pinocchio as pin
    except ImportError:
        return None
    pm = pin.buildModelFromXML(model.to_urdf())
    data = pm.createData()
    q, qd, _ = _state(model)
    joints = q[model.joint_index]
    qp = np.r_[np.cos(joints[0]), np.sin(joints[0]), joints[1:]]
    tau = np.zeros(4)
    v = qd[model.joint_index]
    return _best_us(lambda: pin.aba(pm, data, qp, v, tau), 20000)


def main(*, rate_hz: float = 1000.0) -> None:
    """Print the benchmark table for the rigid and the deformable model."""
    print(f'excavator bench: one process, RK4 at {rate_hz:g} Hz, best of repeated runs')
    pin_us = bench_pinocchio(load_model())
    for foundation in ('rigid', 'deformable'):
        r = bench_model(load_model(foundation=foundation), rate_hz=rate_hz)
        print(f'  {foundation:10s} dof {4 if foundation == "rigid" else 10:2d}: '
              f'evaluation {r["eval_us"]:6.2f} µs compiled ({r["eval_call_us"]:5.2f} µs as one Python call), '
              f'RK4 step {r["step_us"]:6.2f} µs, real-time factor {r["real_time_factor"]:6.1f}x')
        if foundation == 'rigid' and pin_us is not None:
            print(f'  pinocchio aba on the exported URDF: {pin_us:5.2f} µs per call; '
                  f'our compiled evaluation / aba = {r["eval_us"] / pin_us:4.2f}, '
                  f'one Python call / aba = {r["eval_call_us"] / pin_us:4.2f}')
