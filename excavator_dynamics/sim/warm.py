"""Compile (or load from numba's cache) the kernels a run calls, as jobs that worker processes share out.

A job is a name from :func:`job_names`: ``terms/<foundation>`` (the model's terms, ``kernel._terms_4`` or
``_terms_10``, which every other kernel links in), ``control`` (the example commander's law,
excavator_controller's two laws and the model calls they make), ``sensors`` (the IMUs' kernel, ``sensors:
true``) or ``<resistance>/<actuation>`` (a Simulator's
step and snapshot with that soil resistance and actuation, and the node's hold law and divergence check on it,
on both foundations). Only the terms depend on the foundation: every other kernel dispatches on the number of
coordinates at run time and links both terms, so it compiles once for both. Jobs run in separate processes
(:func:`warm`), so the two cores compile at once; each writes its kernels to numba's cache, which every later
process loads. A job starts once the jobs whose kernels it links in are cached (:func:`_prerequisites`), so
that no two processes compile the same code. :data:`DEMO` is what ``make setup`` compiles (``excavator warm
--demo``): ``excavator demo``'s kernels and those of ``excavator_sim`` with its defaults; ``make test``
compiles the rest, and any other configuration compiles on first use with a notice.
"""
from __future__ import annotations

import multiprocessing
import time
from collections.abc import Callable, Sequence
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait

import numpy as np

from ..conventions import ACTUATIONS, FOUNDATIONS, SOIL_RESISTANCES

#: The step jobs start in the order of SOIL_RESISTANCES (without soil first, whose step every other links in,
#: then the first resistance, whose coupled step the others link in), each in the order of ACTUATIONS
#: (measured, 24 Dec, after the terms: none/force 10 s alone; fee/force 17.7 s alone, 7.7 s after it;
#: none/hydraulic 22.8 s alone, 11 s after it).
assert SOIL_RESISTANCES[0] == 'none' and ACTUATIONS[0] == 'force'


def job_names(resistances: Sequence[str] = SOIL_RESISTANCES, actuations: Sequence[str] = ACTUATIONS,
              foundations: Sequence[str] = FOUNDATIONS) -> list[str]:
    """The jobs that compile every kernel of these configurations: the terms of each foundation, the
    control laws, then the steps (in the order of SOIL_RESISTANCES, then of ACTUATIONS)."""
    steps = [f'{r}/{a}' for r in SOIL_RESISTANCES if r in resistances for a in ACTUATIONS if a in actuations]
    return [f'terms/{f}' for f in foundations] + ['control', 'sensors'] + steps


#: ``excavator demo`` (rigid, the paper's resistance, force actuation, the controller) and ``excavator_sim``'s
#: defaults (config/excavator_sim.yaml: rigid, fee, force): what ``make setup`` compiles. With the 10-DOF
#: terms too: the forward dynamics dispatches on n at run time, so every step links both terms.
#: Not the sensors' kernels (``sensors: false`` by default; they compile on first use: the sensors job took 5.9 s
#: after the demo's terms, control and none/force jobs, 25 Dec, 4.5 s before it linked the forward dynamics).
DEMO = [name for name in job_names(('fee', 'paper'), ('force',), FOUNDATIONS) if name != 'sensors']


def _prerequisites(name: str, names: Sequence[str]) -> set[str]:
    """The jobs before `name` in `names` whose kernels job `name` links in, to be cached before it starts:
    every terms job (a step links both terms); for a step job ``R/A``, the steps before it that share its
    actuation's step (``none/A``), the force-driven step of its resistance (``R/force``), the plain step
    (``none/force``) and its soil's coupled step (the first resistance's: ``fee/A``)."""
    if name.startswith('terms/'):
        return set()
    before = set(names[:list(names).index(name)]) if name in names else set(names)
    terms = {job for job in before if job.startswith('terms/')}
    if name in ('control', 'sensors'):
        return terms
    resistance, _, actuation = name.partition('/')
    shared = {f'none/{actuation}', f'{resistance}/force', 'none/force'}
    if resistance != 'none':
        shared.add(f'{SOIL_RESISTANCES[1]}/{actuation}')
    return terms | (shared & before)


def run_job(name: str) -> float:
    """Compile the kernels of job `name` (see the module's docstring) in this process; returns its seconds."""
    from ..dynamics import kernel as k
    from ..dynamics.model import load_model
    from ..soil import load_soil
    from .command_policy import CommandPolicy, divergence
    from .control import feedforward_pd
    from .joint_controller import TrajectoryController
    from .simulator import Simulator

    if name not in job_names():
        raise ValueError(f'warm: unknown job {name!r}: expected terms/FOUNDATION, control, sensors or '
                         'RESISTANCE/ACTUATION '
                         f'with foundation one of {FOUNDATIONS}, resistance one of {SOIL_RESISTANCES} and '
                         f'actuation one of {ACTUATIONS}')
    t0 = time.perf_counter()
    if name.startswith('terms/'):                         # the terms of one n only, as the kernels call them
        model = load_model(foundation=name.partition('/')[2])
        q = model.state_from_joints()
        n = q.shape[0]
        terms = k._terms_10 if n == 10 else k._terms_4
        terms(q, np.zeros(n), model.bound_parameters, np.empty(k.workspace_size(n)), np.empty((n, n)),
              np.empty(n), np.empty((3, n)), np.empty(3))
        return time.perf_counter() - t0
    for foundation in FOUNDATIONS:                        # the same kernels: the second costs a few types
        model = load_model(foundation=foundation)
        q = model.state_from_joints()
        qd = np.zeros_like(q)
        if name == 'sensors':                              # the sensors' kernels and the kinematics they read
            from ..conventions import record_width
            from ..dynamics import bound
            from ..sensors import parse_sensors
            from ..sensors.imu import ImuArray
            from ..sensors.kernel import antenna_enu
            from ..sensors.messages import MessageLayout
            imus = ImuArray(parse_sensors({}, model=model).imu, model, np.random.SeedSequence(0))
            imus.sample(0, q, qd, qd)
            m = len(imus.mounts)          # writing into its messages' bytes (CDR)
            imus.write_messages(MessageLayout(bytes(48 * m), np.arange(6 * m), np.arange(6 * m, 8 * m).reshape(2, m),
                                              tuple((0, 8) for _ in range(m))))
            imus.sample(0, q, qd, qd)
            ring = np.zeros((1, record_width(q.shape[0])))
            bound.record_state(model.bound_parameters, q, qd, np.zeros(4), np.zeros(3), ring, 1, 0)
            antenna_enu(ring, 1, 0, model.bound_parameters, np.zeros((2, 3)), np.eye(3),
                        np.empty((2, 3)))       # the GNSS's (without pyproj, which it calls)
            continue
        if name == 'control':
            model.inverse_dynamics(q, qd, qd, tip_force_n=np.zeros(3))
            model.bucket_tip(q, qd)
            feedforward_pd(model, 0.0, q, qd)              # the commander's law
            for actuation in ACTUATIONS:                   # excavator_controller's laws
                TrajectoryController(model, actuation=actuation).update(0.0, q[model.joint_index],
                                                                        qd[model.joint_index])
            continue
        resistance, _, actuation = name.partition('/')
        soil = None if resistance == 'none' else load_soil(model, overrides={'resistance': resistance})
        sim = Simulator(model, soil=soil, actuation=actuation)   # compiles the step's kernels
        sim.step(2)
        sim.snapshot()
        CommandPolicy(sim).engage_fallback()              # the node's hold law
        divergence(sim, 1.0)
    return time.perf_counter() - t0


def warm(names: Sequence[str], *, workers: int = 2,
         progress: Callable[[int, int, str, float], None] | None = None) -> float:
    """Run the jobs `names` on `workers` processes; ``progress(done, total, what, elapsed_s)`` is called
    about once a second and after each job (what: the jobs still compiling). Returns the wall seconds."""
    t0 = time.perf_counter()
    total = len(names)
    waiting = {name: _prerequisites(name, names) for name in names}
    context = multiprocessing.get_context('spawn')       # a clean interpreter: no fork of threads or numba state
    with ProcessPoolExecutor(max_workers=max(1, workers), mp_context=context) as pool:
        pending: dict[Future[float], str] = {}
        done = 0

        def submit_ready() -> None:
            ready = [name for name, before in waiting.items() if not before]     # in the order of `names`
            pending.update({pool.submit(run_job, name): name for name in ready})
            for name in ready:
                del waiting[name]

        submit_ready()
        while pending:
            finished, _ = wait(pending, timeout=1.0, return_when=FIRST_COMPLETED)
            for future in finished:
                future.result()                          # a job's error ends the warm with it
                done += 1
                name = pending.pop(future)
                for before in waiting.values():          # its kernels are cached: who waited for them may go
                    before.discard(name)
            submit_ready()
            if progress is not None:
                running = ', '.join(list(pending.values())[:workers]) or 'done'   # submitted first, run first
                progress(done, total, running, time.perf_counter() - t0)
    return time.perf_counter() - t0
