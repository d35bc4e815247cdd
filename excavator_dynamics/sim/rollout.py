"""Batched rollouts: N initial states x T steps in one compiled call per thread, parallel over the cores.

Each rollout is exactly what a :class:`~excavator_dynamics.sim.simulator.Simulator` does when it is built at
the rollout's initial state and stepped T times (``sim.command(...)``, ``sim.step(1)``): the same compiled
RK4 step, the same soil step, the same payload update of the bucket's inertia, the same control law, so
its states equal the Simulator's to the last bit. The cases run in a pool of threads, each on a slice of
them in one compiled call that releases the GIL; a case's arithmetic never depends on the others or on
the number of threads, so the result is deterministic.

Usage::

    from excavator_dynamics.sim.rollout import rollout, PDLaw
    result = rollout(model, q0, qd0, steps=3000, controller=PDLaw.example(model))       # (N, n) states
    result.q.shape                                                                       # (N, T + 1, n)
"""
from __future__ import annotations

import os
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..conventions import FloatArray
from ..dynamics import kernel as k
from ..dynamics.model import ExcavatorModel
from ..dynamics.packing import KernelArgs, unpack
from ..dynamics.views import assign, keep_alive
from ..soil.coupling import _coupled_steps_kernel
from ..soil.payload import _NSTATE, _S_PAYLOAD
from ..soil.resistance import _force_kernel
from .control import feedforward_pd_kernel, pd_gains
from .reference import JointReference


@dataclass(frozen=True)
class PDLaw:
    """The example control law (:func:`~excavator_dynamics.sim.control.feedforward_pd`) as a rollout's
    controller: recomputed from the state every ``every_steps`` steps (step 0 included), held between, on
    the model as given (it does not see the payload, as ``excavator simulate`` and the commander do not).

    kp_nm_rad, kd_nm_s_rad: (4,) for every case or (N, 4), one row a case.
    """

    reference: JointReference
    kp_nm_rad: FloatArray
    kd_nm_s_rad: FloatArray
    every_steps: int = 4

    @classmethod
    def example(cls, model: ExcavatorModel, reference: JointReference | None = None, *, every_steps: int = 4,
                frequency_hz: float = 3.0, damping_ratio: float = 1.0) -> PDLaw:
        """The law with :func:`~excavator_dynamics.sim.control.pd_gains` (default: the paper's digging cycle)."""
        from .control import digging_cycle_reference
        ref = digging_cycle_reference() if reference is None else reference
        kp, kd = pd_gains(model, ref, frequency_hz=frequency_hz, damping_ratio=damping_ratio)
        return cls(ref, kp, kd, every_steps)


@dataclass(frozen=True)
class RolloutResult:
    """States at steps 0..T of each case; with soil, the resistance at K and the payload too."""

    q: FloatArray                           # (N, T + 1, n)
    qd: FloatArray                          # (N, T + 1, n)
    actuators: FloatArray                   # (N, T, 4) the command applied over each step
    tip_force_n: FloatArray | None          # (N, T + 1, 3) world frame: [t + 1] held over step t ([0] zero)
    payload_mass_kg: FloatArray | None      # (N, T + 1)


@k.njit(cache=True, nogil=True)
def _rollout_kernel(first: int, last: int, q0: FloatArray, qd0: FloatArray, steps: int, dt_s: float,
                    commands: FloatArray, law: bool, ref_coefficients: FloatArray, ref_duration_s: float,
                    kp: FloatArray, kd: FloatArray, every: int, soil_on: bool, grids: FloatArray, prm: FloatArray,
                    density: float, payload_centre: FloatArray, base: tuple[float, FloatArray, FloatArray],
                    args: KernelArgs, bound: FloatArray,
                    out_q: FloatArray, out_qd: FloatArray, out_act: FloatArray, out_tip: FloatArray,
                    out_payload: FloatArray) -> None:
    """Cases first..last-1 of a rollout (see :func:`rollout`): the Simulator's step, case by case."""
    base_mass, base_com, base_inertia = base[0], base[1], base[2]
    no_record = np.zeros((1, 1))                      # no sensors' record (period 0)
    for i in range(first, last):
        case_bound = bound.copy()                     # the case's own masses and inertias
        case = unpack(case_bound)
        mass, inertia, com = case[2], case[3], case[5]
        q = q0[i].copy()
        qd = qd0[i].copy()
        act = np.zeros(4)
        tip = np.zeros(3)
        no_force = np.zeros(3)
        state = np.zeros(_NSTATE)
        out = np.zeros(6)
        payload_model = 0.0
        grid = grids[i if grids.shape[0] > 1 else 0]
        if soil_on:                                   # Simulator.reset: the empty bucket, the force at rest
            k.add_point_mass(mass, com, inertia, 4, base_mass, base_com, base_inertia, 0.0, payload_centre)
            p, v, r = k.tip_state(q, qd, args[0], args[4], com, args[6], args[7])
            _force_kernel(p, v, r, grid, prm, 0.0, state[_S_PAYLOAD], tip)
        assign(out_q[i, 0], q)
        assign(out_qd[i, 0], qd)
        assign(out_tip[i, 0], tip)
        out_payload[i, 0] = 0.0
        ci = i if commands.shape[0] > 1 else 0
        ki = i if kp.shape[0] > 1 else 0
        for t in range(steps):
            if law and t % every == 0:
                feedforward_pd_kernel(t * dt_s, q, qd, ref_coefficients, ref_duration_s, kp[ki], kd[ki], no_force,
                                      act, bound)        # the controller's model: the payload unseen
            elif not law:
                assign(act, commands[ci, t if commands.shape[1] > 1 else 0])
            if soil_on:
                q, qd, payload_model = _coupled_steps_kernel(q, qd, dt_s, 1, t, act, tip, grid, prm, state, out,
                                                             case_bound, density, payload_centre, base,
                                                             payload_model, no_record, 0, 0)
                out_payload[i, t + 1] = state[_S_PAYLOAD] * density
            else:
                q, qd = k.rk4_steps(case_bound, q, qd, dt_s, 1, act, tip)
            assign(out_q[i, t + 1], q)
            assign(out_qd[i, t + 1], qd)
            assign(out_act[i, t], act)
            assign(out_tip[i, t + 1], tip)
        keep_alive(case_bound)


def default_threads() -> int:
    """The cores this process may run on."""
    return len(os.sched_getaffinity(0)) if hasattr(os, 'sched_getaffinity') else (os.cpu_count() or 1)


def rollout(model: ExcavatorModel, q0: FloatArray, qd0: FloatArray | None = None, *, steps: int,
            rate_hz: float = 1000.0, actuators: FloatArray | None = None, controller: PDLaw | None = None,
            soil: Any = None, threads: int | None = None) -> RolloutResult:
    """Roll N initial states T steps forward, each as a Simulator at that state would step.

    Args:
        model: the model; left unchanged (each case works on its own copy of the bucket's inertia).
        q0, qd0: (N, n) or (n,) generalized coordinates and speeds (qd0 default zero).
        steps: T, the physics steps (each one RK4 step of 1/rate_hz s).
        actuators: (slew torque N m, three cylinder forces N) applied over each step: (4,), (T, 4) or
            (N, T, 4); or `controller` instead.
        controller: a :class:`PDLaw` evaluated on each case's own state.
        soil: a SoilModel (its configuration; its own state is not touched): each case digs its own copy
            of the terrain, flat as after ``soil.reset()``; the force at K starts at the initial state's.
        threads: worker threads (default: the cores available); the result does not depend on it.

    Returns:
        :class:`RolloutResult`; tip force and payload only with soil.
    """
    q0 = np.atleast_2d(np.asarray(q0, dtype=float))
    n_cases, n = q0.shape
    qd0 = np.zeros_like(q0) if qd0 is None else np.broadcast_to(np.asarray(qd0, dtype=float), q0.shape).copy()
    if n != model.dof:
        raise ValueError(f'rollout: q0 must have {model.dof} columns for the {model.foundation} model, got {n}')
    if (actuators is None) == (controller is None):
        raise ValueError('rollout: give exactly one of actuators and controller')
    if steps < 0 or not rate_hz > 0:
        raise ValueError(f'rollout: steps must be >= 0 and rate_hz > 0, got {steps}, {rate_hz}')
    if controller is not None:
        commands = np.zeros((1, 1, 4))
        kp = np.atleast_2d(np.asarray(controller.kp_nm_rad, dtype=float))
        kd = np.atleast_2d(np.asarray(controller.kd_nm_s_rad, dtype=float))
        ref, every = controller.reference, int(controller.every_steps)
        if every < 1 or kp.shape[1] != 4 or kd.shape != kp.shape or kp.shape[0] not in (1, n_cases):
            raise ValueError('rollout: controller gains must be (4,) or (N, 4) and every_steps >= 1')
        coefficients, duration = ref.coefficient_matrix, float(ref.duration_s)
    else:
        if actuators is None:
            raise ValueError('rollout: give actuators or a controller')
        commands = np.asarray(actuators, dtype=float)
        commands = commands.reshape((1, 1, 4) if commands.ndim == 1 else
                                    (1,) + commands.shape if commands.ndim == 2 else commands.shape)
        if commands.shape[2] != 4 or commands.shape[0] not in (1, n_cases) or commands.shape[1] not in (1, steps):
            raise ValueError(f'rollout: actuators must be (4,), ({steps}, 4) or ({n_cases}, {steps}, 4), '
                             f'got {np.shape(actuators)}')
        kp = kd = np.zeros((1, 4))
        coefficients, duration, every = np.zeros((4, 1)), 0.0, 1
    p = model.params
    base = (float(p.mass_kg[4]), p.com_m[4].copy(), p.inertia_kg_m2[4].copy())
    if soil is not None:
        heights = soil.terrain.heights
        grids = np.full((n_cases,) + heights.shape, soil.terrain.base_height_m)
        prm, density, centre = soil._prm, float(soil.soil.density_kg_m3), np.asarray(soil.payload_centre_m, float)
    else:     # read-only as the soil's: without soil the kernel compiled a second time (6.7 s, issue 19)
        grids, prm, density, centre = np.zeros((1, 2, 2)), np.zeros(1), 0.0, np.zeros(3)
        prm.setflags(write=False)
        centre.setflags(write=False)
    out_q = np.empty((n_cases, steps + 1, n))
    out_qd = np.empty((n_cases, steps + 1, n))
    out_act = np.empty((n_cases, steps, 4))
    out_tip = np.zeros((n_cases, steps + 1, 3))
    out_payload = np.zeros((n_cases, steps + 1))
    dt_s = 1.0 / float(rate_hz)
    args = model.kernel_args

    def run(first: int, last: int) -> None:
        _rollout_kernel(first, last, q0, qd0, steps, dt_s, commands, controller is not None, coefficients,
                        duration, kp, kd, every, soil is not None, grids, prm, density, centre, base, args,
                        model.bound_parameters, out_q, out_qd, out_act, out_tip, out_payload)

    workers = max(1, min(default_threads() if threads is None else int(threads), n_cases))
    bounds = np.linspace(0, n_cases, workers + 1).round().astype(int)
    if workers == 1:
        run(0, n_cases)
    else:
        with ThreadPoolExecutor(workers) as pool:
            for f in [pool.submit(run, int(a), int(b)) for a, b in zip(bounds[:-1], bounds[1:])]:
                f.result()
    return RolloutResult(out_q, out_qd, out_act, out_tip if soil is not None else None,
                         out_payload if soil is not None else None)
