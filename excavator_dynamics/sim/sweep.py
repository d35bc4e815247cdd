"""`excavator sweep SPEC.yaml`: a grid or a random sample over model, soil and control parameters.

Each case builds its model (the model file with the case's values set), its soil and the example control
law (:class:`~excavator_dynamics.sim.rollout.PDLaw` on the scenario's reference), rolls its initial states
out in one :func:`~excavator_dynamics.sim.rollout.rollout` and reduces them to one row each. The rows form
one table (CSV, or Parquet with pyarrow) with a plot of every result against every swept parameter.

The cases run in this process by default (a pool of threads: the rollouts release the GIL) or, with the
``dask`` extra, as tasks of a Dask cluster (``dask.distributed``: an existing scheduler's address, or a
LocalCluster on loopback). Dask rather than Ray: it is pure Python and pip-installable on its own, a local
cluster starts in about a second with no daemons of its own, its ``Client.map`` of plain functions over
picklable arguments is all a sweep needs, and the same ``scheduler`` address reaches an SSH, Kubernetes,
HPC-queue (dask-jobqueue) or cloud cluster.

Spec (docs/sweep.md)::

    sweep:
      scenario: digging_cycle          # the reference and its settings from config/scenarios.yaml
      duration_s: 3.0                  # default: the scenario's
      foundation: rigid                # default: the scenario's
      soil: {resistance: fee}          # soil overrides (load_soil); absent or null: the scenario's soil
      surface_above_tip_m: 0.1         # optional: the terrain's surface this far above K at the start pose
      initial_offsets_rad: [[0, 0, 0, 0]]   # joint offsets from the reference's start, one rollout each
      grid:                            # every combination of these values ...
        model.bodies.bucket.width_m: [0.8, 1.0, 1.2]
        soil.preset: [loam, clay]
        control.frequency_hz: [2.0, 3.0]
      random:                          # ... or `count` random cases
        count: 8
        seed: 1
        parameters:
          model.cylinders.anchors_m.A1: {uniform: [[0, 0.0, -0.75], [0, 0.05, -0.65]]}
          soil.preset: {choice: [loam, clay, dry_sand]}

Parameter names: ``model.<field of the model file>``, ``soil.<field of the soil section>``,
``control.frequency_hz | damping_ratio | every_steps``.
"""
from __future__ import annotations

import copy
import csv
import itertools
from collections.abc import Mapping, Sequence
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path
from typing import Any, cast

import numpy as np

from ..config import ConfigError, config_dir, read_yaml

SECTIONS = ('model', 'soil', 'control')
CONTROL_KEYS = ('frequency_hz', 'damping_ratio', 'every_steps')


def _set(tree: dict[str, Any], dotted: str, value: Any) -> None:
    """Set ``a.b.c`` in a nested dict (creating mappings on the way)."""
    keys = dotted.split('.')
    for key in keys[:-1]:
        tree = tree.setdefault(key, {})
    tree[keys[-1]] = value


def _plain(value: Any) -> Any:
    return value.tolist() if isinstance(value, np.ndarray) else value


def expand_cases(spec: Mapping[str, Any], where: str = 'sweep') -> list[dict[str, Any]]:
    """The cases of a spec: one dict of parameter name -> value each (grid or random sample)."""
    grid, random = spec.get('grid'), spec.get('random')
    if (grid is None) == (random is None):
        raise ConfigError(f'{where}: give exactly one of grid and random')
    names = list((grid or (random or {}).get('parameters') or {}).keys())
    for name in names:
        section = name.split('.', 1)[0]
        if section not in SECTIONS or '.' not in name:
            raise ConfigError(f'{where}: parameter {name!r}: must start with one of '
                              f'{", ".join(s + "." for s in SECTIONS)}')
        if section == 'control' and name.split('.', 1)[1] not in CONTROL_KEYS:
            raise ConfigError(f'{where}: parameter {name!r}: control takes {", ".join(CONTROL_KEYS)}')
    if grid is not None:
        values = []
        for name in names:
            if not isinstance(grid[name], Sequence) or isinstance(grid[name], str) or not grid[name]:
                raise ConfigError(f'{where}.grid.{name}: must be a non-empty list of values')
            values.append(list(grid[name]))
        return [dict(zip(names, combo)) for combo in itertools.product(*values)]
    assert random is not None                             # exactly one of grid and random (checked above)
    count = random.get('count')
    if not isinstance(count, int) or count < 1:
        raise ConfigError(f'{where}.random.count: must be an integer >= 1, got {count!r}')
    rng = np.random.default_rng(random.get('seed', 0))
    draws: dict[str, list[Any]] = {}
    for name in names:
        rule = random['parameters'][name]
        if isinstance(rule, Mapping) and 'uniform' in rule and len(rule['uniform']) == 2:
            lo, hi = (np.asarray(v, dtype=float) for v in rule['uniform'])
            draws[name] = [_plain(lo + (hi - lo) * rng.random(lo.shape)) if lo.ndim else
                           float(lo + (hi - lo) * rng.random()) for _ in range(count)]
        elif isinstance(rule, Mapping) and isinstance(rule.get('choice'), Sequence) and rule['choice']:
            draws[name] = [rule['choice'][int(i)] for i in rng.integers(0, len(rule['choice']), count)]
        else:
            raise ConfigError(f'{where}.random.parameters.{name}: must be {{uniform: [low, high]}} or '
                              '{choice: [values]}')
    return [{name: draws[name][i] for name in names} for i in range(count)]


def run_case(spec: Mapping[str, Any], case: Mapping[str, Any], index: int = 0,
             threads: int = 1) -> list[dict[str, Any]]:
    """One case: build model, soil and law with the case's values, roll out, one row per initial state.

    A plain function of picklable arguments, so that a Dask worker runs it as it is.
    """
    from ..dynamics.model import ExcavatorModel
    from ..dynamics.model_file import parse_model, read_model
    from ..soil import load_soil
    from .rollout import PDLaw, rollout
    from .scenarios import get_scenario

    where = f'sweep case {index}'
    sc = get_scenario(spec.get('scenario', 'digging_cycle'), spec.get('scenarios_file'))
    model_path = Path(spec.get('model_file') or sc.model_file or config_dir() / 'excavator.yaml')
    data = copy.deepcopy(read_model(model_path))
    # a scenario's soil section is a mapping read from YAML: a dict
    soil_cfg = cast('dict[str, Any] | None', copy.deepcopy(spec['soil'] if 'soil' in spec else sc.soil))
    control = {'frequency_hz': sc.frequency_hz, 'damping_ratio': sc.damping_ratio,
               'every_steps': sc.steps_per(sc.control_rate_hz, 'control_rate_hz')}
    for name, value in case.items():
        section, field = name.split('.', 1)
        if section == 'model':
            _set(data, field, value)
        elif section == 'soil':
            soil_cfg = {} if soil_cfg is None else soil_cfg
            _set(soil_cfg, field, value)
        else:
            control[field] = value
    foundation = spec.get('foundation', sc.foundation)
    model = ExcavatorModel(parse_model(data, f'{model_path} ({where})'), foundation=foundation,
                           soil_foundation=spec.get('soil_foundation', sc.soil_foundation))
    law = PDLaw.example(model, sc.reference, every_steps=int(control['every_steps']),
                        frequency_hz=float(control['frequency_hz']), damping_ratio=float(control['damping_ratio']))
    q_ref0 = sc.reference.coefficient_matrix[:, 0]
    offsets = np.atleast_2d(np.asarray(spec.get('initial_offsets_rad', [[0.0] * 4]), dtype=float))
    q0 = np.array([model.state_from_joints(q_ref0 + d) for d in offsets])
    soil = None
    if soil_cfg is not None:
        if spec.get('surface_above_tip_m') is not None:
            tip_z = float(model.bucket_tip(q0[0], np.zeros(model.dof))[0][2])
            _set(soil_cfg, 'terrain.height_m', tip_z + float(spec['surface_above_tip_m']))
        soil = load_soil(model, overrides=soil_cfg)
    duration = float(spec.get('duration_s', sc.duration_s))
    steps = round(duration * sc.rate_hz)
    res = rollout(model, q0, steps=steps, rate_hz=sc.rate_hz, controller=law, soil=soil, threads=threads)
    tip_force_n, payload_kg = res.tip_force_n, res.payload_mass_kg      # None without soil
    times = np.arange(steps + 1) / sc.rate_hz
    q_ref = np.array([sc.reference(t)[0] for t in times])
    j = model.joint_index
    rows = []
    for i in range(len(q0)):
        err = res.q[i, :, j] - q_ref
        tip = model.bucket_tip(res.q[i, -1], res.qd[i, -1])[0]
        row: dict[str, Any] = {'case': index, 'initial_state': i}
        row.update({name: (value if np.isscalar(value) else str(_plain(value))) for name, value in case.items()})
        row.update({
            'finite': bool(np.all(np.isfinite(res.q[i]))),
            'rms_tracking_error_rad': float(np.sqrt(np.mean(err ** 2))),
            'max_tracking_error_rad': float(np.max(np.abs(err))),
            'max_slew_torque_nm': float(np.max(np.abs(res.actuators[i, :, 0]))),
            'max_boom_force_n': float(np.max(np.abs(res.actuators[i, :, 1]))),
            'max_arm_force_n': float(np.max(np.abs(res.actuators[i, :, 2]))),
            'max_bucket_force_n': float(np.max(np.abs(res.actuators[i, :, 3]))),
            'final_tip_y_m': float(tip[1]), 'final_tip_z_m': float(tip[2]),
            'peak_tip_force_n': (float(np.max(np.linalg.norm(tip_force_n[i], axis=1)))
                                 if soil and tip_force_n is not None else 0.0),
            'final_payload_kg': float(payload_kg[i, -1]) if soil and payload_kg is not None else 0.0,
        })
        rows.append(row)
    return rows


def load_spec(path: str | Path) -> dict[str, Any]:
    """The ``sweep:`` section of a spec file (ConfigError names the file and the field)."""
    data = read_yaml(path)
    spec = data.get('sweep')
    if not isinstance(spec, Mapping):
        raise ConfigError(f'{path}: needs a mapping "sweep:"')
    expand_cases(spec, f'{path}: sweep')
    return dict(spec)


def run_sweep(spec: Mapping[str, Any], *, engine: str = 'local', threads: int | None = None,
              scheduler: str | None = None, workers: int = 2) -> list[dict[str, Any]]:
    """All cases of `spec`, rows in case order (the same table whatever the engine).

    Args:
        engine: 'local' (a pool of `threads` threads in this process) or 'dask' (``scheduler``: the address
            of a running scheduler; None: a LocalCluster of `workers` single-threaded processes on loopback).
    """
    from .rollout import default_threads

    cases = expand_cases(spec)
    if engine == 'local':
        with ThreadPoolExecutor(threads or default_threads()) as pool:
            parts = list(pool.map(lambda ic: run_case(spec, ic[1], ic[0]), enumerate(cases)))
    elif engine == 'dask':
        try:
            from dask.distributed import Client, LocalCluster
        except ImportError:
            raise ConfigError('sweep: the dask engine needs the extra: pip install excavator_dynamics[dask]') from None
        cluster = None if scheduler else LocalCluster(n_workers=workers, threads_per_worker=1, processes=True,
                                                       host='127.0.0.1', dashboard_address=None)
        try:
            with Client(scheduler or cluster) as client:
                futures = client.map(run_case, [dict(spec)] * len(cases), cases, range(len(cases)), pure=False)
                parts = client.gather(futures)
        finally:
            if cluster is not None:
                cluster.close()
    else:
        raise ConfigError(f'sweep: engine must be local or dask, got {engine!r}')
    return [row for part in parts for row in part]


def write_table(rows: Sequence[Mapping[str, Any]], path: str | Path) -> Path:
    """The rows as one table: Parquet for a .parquet path (needs pyarrow), CSV otherwise."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    if path.suffix == '.parquet':
        import pyarrow as pa
        import pyarrow.parquet as pq
        pq.write_table(pa.Table.from_pylist(list(rows)), path)
        return path
    with path.open('w', newline='') as f:
        writer = csv.DictWriter(f, fieldnames=list(rows[0].keys()))
        writer.writeheader()
        writer.writerows(rows)
    return path


RESULTS = ('rms_tracking_error_rad', 'max_boom_force_n', 'max_arm_force_n', 'max_bucket_force_n',
           'peak_tip_force_n', 'final_payload_kg')


def plot(rows: Sequence[Mapping[str, Any]], parameters: Sequence[str], path: str | Path) -> Path:
    """One panel per (result, swept parameter): the result against the parameter's value (needs matplotlib)."""
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(len(RESULTS), len(parameters), squeeze=False,
                             figsize=(3.2 * len(parameters), 2.2 * len(RESULTS)))
    for c, name in enumerate(parameters):
        labels = [str(r[name]) for r in rows]
        numeric = all(isinstance(r[name], (int, float)) for r in rows)
        ticks = sorted(set(labels))
        x = [float(r[name]) for r in rows] if numeric else [ticks.index(v) for v in labels]
        for r_i, result in enumerate(RESULTS):
            ax = axes[r_i, c]
            ax.plot(x, [r[result] for r in rows], 'o', ms=3)
            if not numeric:
                ax.set_xticks(range(len(ticks)), [t if len(t) < 14 else t[:12] + '..' for t in ticks],
                              fontsize=6, rotation=20)
            if r_i == len(RESULTS) - 1:
                ax.set_xlabel(name, fontsize=7)
            if c == 0:
                ax.set_ylabel(result, fontsize=7)
            ax.tick_params(labelsize=6)
    fig.tight_layout()
    path = Path(path)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
