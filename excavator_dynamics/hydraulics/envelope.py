"""The machine's envelope as a spec sheet gives it: working range (ISO 7135) and digging forces (ISO 6015).

In the working plane at slew 0 on the rigid foundation, heights from the ground (the model file's
``foundation.ground_height_m``), reaches from the slew axis:

- working range, at the bucket tip K (the teeth's tips, where ISO 7135 measures): maximum reach at ground
  level, maximum digging depth, maximum cutting height (K's highest point) and maximum dump height (the
  highest pose's lowest K over the bucket's range: the bucket turned to dump);
- digging forces at the bucket's lip L: ISO 6015:2006 (3.1) defines the tool force at "the bucket lip or
  cutting edge, but not at the tips of the teeth" (SAE J1179 takes the teeth's tips, hence its smaller
  figures). L lies on O4 K at ``bucket.lip_radius_m`` from O4 (default |O4 K|: the paper's K is the cutting
  edge's centre, as the soil model takes it);
- bucket digging force: the bucket cylinder at the working pressure (the main relief) on its cap side,
  rod side at tank, as the force at L tangent to the circle about the bucket pivot O4:
  F = F_cyl |ds/dq4| / |O4 L| (eq. (33) and the virtual work at L);
- arm crowd force: the arm cylinder the same way, tangent to the circle about the arm pivot O3 through L,
  the bucket placed for the largest radius |O3 L| (ISO 6015's position for the arm force):
  F = F_cyl |ds/dq3| / max |O3 L|.
Both cylinders extend to dig (crowd, curl) in this model; spec sheets quote the largest value over the
cylinder's stroke, and the curves over the stroke are returned as well (the other joints at the model
file's initial pose). The model file's optional ``published:`` section holds the figures of the machine's
class to print beside these (:func:`published`).
"""
from __future__ import annotations

import csv
import os
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from scipy.optimize import minimize

from ..config import Fields
from ..conventions import AnyArray, FloatArray
from ..dynamics.model import ExcavatorModel
from .circuit import function_levers
from .parameters import HydraulicParameters

ARM, BUCKET = 2, 3          # joint index (q3, q4) and function index alike


@dataclass(frozen=True)
class Envelope:
    """Working range (m) and digging forces (N) of one model; curves over the joint ranges."""

    max_reach_at_ground_m: float
    max_digging_depth_m: float
    max_cutting_height_m: float
    max_dump_height_m: float
    bucket_digging_force_n: float
    arm_crowd_force_n: float
    bucket_angle_rad: FloatArray       # q4 over its range
    bucket_force_n: FloatArray         # the bucket digging force at each q4
    arm_angle_rad: FloatArray          # q3 over its range
    arm_force_n: FloatArray            # the arm crowd force at each q3
    reach_points_m: FloatArray         # (n, 2) reachable K: reach, height above ground (a grid of poses)
    working_pressure_pa: float


def _tip(model: ExcavatorModel, q: FloatArray) -> tuple[float, float]:
    """K's reach from the slew axis and its height above ground at the joint pose q (slew 0)."""
    pos = model.bucket_tip(q, np.zeros(4))[0]
    return float(pos[1]), float(pos[2] - model.params.foundation.ground_height_m)


def _extreme(model: ExcavatorModel, objective: Callable[[FloatArray], float], starts: list[FloatArray],
             bounds: list[tuple[float, ...]], constraint: Callable[[FloatArray], float] | None = None) -> float:
    """The best of SLSQP runs from the grid's best poses (joint-limit bounds, optional equality)."""
    best = np.inf
    cons = [] if constraint is None else [{'type': 'eq', 'fun': constraint}]
    for x0 in starts:
        res = minimize(objective, x0, method='SLSQP', bounds=bounds, constraints=cons,
                       options={'ftol': 1e-10, 'maxiter': 200})
        if res.success and (constraint is None or abs(constraint(res.x)) < 1e-6):
            best = min(best, float(res.fun))
    return best


def working_range(model: ExcavatorModel, *, grid: int = 25) -> tuple[dict[str, float], FloatArray]:
    """ISO 7135's four figures (m) and the grid of reachable K positions (reach, height)."""
    if model.dof != 4:
        raise ValueError('working_range: needs the rigid-foundation model (4 DOF)')
    lim = model.joint_limits_rad
    axes = [np.linspace(lim[j, 0], lim[j, 1], grid) for j in (1, 2, 3)]
    poses = np.array(np.meshgrid(*axes, indexing='ij')).reshape(3, -1).T
    pts = np.array([_tip(model, np.r_[0.0, p]) for p in poses])
    bounds = [tuple(lim[j]) for j in (1, 2, 3)]

    def tip(x: FloatArray) -> tuple[float, float]:
        return _tip(model, np.r_[0.0, x])

    def starts(order: AnyArray) -> list[FloatArray]:
        return [poses[i] for i in order[:3]]

    near_ground = np.argsort(np.where(np.abs(pts[:, 1]) < 0.3, -pts[:, 0], np.inf))
    reach = -_extreme(model, lambda x: -tip(x)[0], starts(near_ground), bounds, lambda x: tip(x)[1])
    depth = -_extreme(model, lambda x: tip(x)[1], starts(np.argsort(pts[:, 1])), bounds)
    height = -_extreme(model, lambda x: -tip(x)[1], starts(np.argsort(-pts[:, 1])), bounds)
    bucket = np.linspace(lim[3, 0], lim[3, 1], 61)

    def dumped(x: FloatArray) -> float:              # K as low as the bucket turns at the pose x = (q2, q3)
        x = np.clip(x, [b[0] for b in bounds[:2]], [b[1] for b in bounds[:2]])
        return min(_tip(model, np.r_[0.0, x, a])[1] for a in bucket)

    lowest = pts[:, 1].reshape(grid * grid, grid).min(axis=1)
    start = poses[::grid][int(np.argmax(lowest)), :2]
    dump = -float(minimize(lambda x: -dumped(x), start, method='Nelder-Mead',
                           options={'xatol': 1e-4, 'fatol': 1e-5}).fun)
    return ({'max_reach_at_ground_m': reach, 'max_digging_depth_m': depth, 'max_cutting_height_m': height,
             'max_dump_height_m': dump}, pts)


def digging_forces(model: ExcavatorModel, params: HydraulicParameters, *, samples: int = 201
                   ) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
    """The bucket digging force over q4 and the arm crowd force over q3 at the main relief pressure (N)."""
    lim = model.joint_limits_rad
    pressure, tank = params.main_relief_pa, params.tank_pressure_pa
    push = pressure * params.areas_m2[:, 0] - tank * params.areas_m2[:, 1]     # cap side at relief
    q0 = model.params.initial_joint_positions_rad
    q4 = np.linspace(lim[BUCKET, 0], lim[BUCKET, 1], samples)
    q3 = np.linspace(lim[ARM, 0], lim[ARM, 1], samples)
    o4l = model.params.lip_radius_m
    lip = o4l / float(np.linalg.norm(model.params.tip_m))      # L = O4 + lip (K - O4)
    bucket = np.array([push[BUCKET] * abs(function_levers(model, np.r_[q0[:3], a])[BUCKET]) / o4l for a in q4])

    def o3l(q: FloatArray) -> float:
        poses = model.body_poses(q)
        o4 = poses[4].origin_m
        return float(np.linalg.norm(o4 + lip * (model.bucket_tip(q, np.zeros(4))[0] - o4) - poses[3].origin_m))

    radius = max(o3l(np.r_[q0[:3], a]) for a in q4)
    arm = np.array([push[ARM] * abs(function_levers(model, np.r_[q0[:2], a, q0[3]])[ARM]) / radius for a in q3])
    return q4, bucket, q3, arm


def envelope(model: ExcavatorModel, params: HydraulicParameters) -> Envelope:
    """Working range and digging forces of the model with its hydraulics."""
    figures, pts = working_range(model)
    q4, bucket, q3, arm = digging_forces(model, params)
    return Envelope(**figures, bucket_digging_force_n=float(bucket.max()), arm_crowd_force_n=float(arm.max()),
                    bucket_angle_rad=q4, bucket_force_n=bucket, arm_angle_rad=q3, arm_force_n=arm,
                    reach_points_m=pts, working_pressure_pa=params.main_relief_pa)


#: The envelope's spec-sheet figures (the Envelope fields a ``published:`` section may give): label, unit, scale.
FIGURES = {
    'max_reach_at_ground_m': ('maximum reach at ground level', 'm', 1.0),
    'max_digging_depth_m': ('maximum digging depth', 'm', 1.0),
    'max_cutting_height_m': ('maximum cutting height', 'm', 1.0),
    'max_dump_height_m': ('maximum dump height', 'm', 1.0),
    'bucket_digging_force_n': ('bucket digging force', 'kN', 1e-3),
    'arm_crowd_force_n': ('arm crowd force', 'kN', 1e-3),
}
#: The cycle-time checks (excavator_dynamics.sim.cycle_times.CYCLES) a ``published.cycle_times_s`` may give.
CYCLE_LABELS = {'boom_up': 'boom up', 'boom_down': 'boom down', 'arm_in': 'arm in', 'arm_out': 'arm out',
                'bucket_curl': 'bucket curl', 'bucket_dump': 'bucket dump', 'swing_180': 'swing 180 deg from rest'}


def _low_high(f: Fields, key: str) -> tuple[float, float]:
    """A published value: a number, or [low, high] when the sources give a range."""
    value = f.raw(key)
    if isinstance(value, list):
        pair = f.vector(key, (2,))
        if not 0.0 < pair[0] <= pair[1]:
            raise f.fail(key, f'must be [low, high] with 0 < low <= high, got {pair.tolist()}')
        return float(pair[0]), float(pair[1])
    number = f.number(key, low=0.0)
    return number, number


def published(model: ExcavatorModel) -> dict[str, tuple[float, float]]:
    """The model file's ``published:`` section (empty without one): each figure of :data:`FIGURES` and each
    check of ``cycle_times_s`` (:data:`CYCLE_LABELS`) it gives, as (low, high) in SI units."""
    top = Fields(model.params.raw, model.params.source)
    if not top.has('published'):
        return {}
    f = top.sub('published')
    out = {key: _low_high(f, key) for key in FIGURES if f.has(key)}
    if f.has('cycle_times_s'):
        c = f.sub('cycle_times_s')
        out.update({key: _low_high(c, key) for key in CYCLE_LABELS if c.has(key)})
    return out


def within(value: float, bounds: tuple[float, float], tolerance: float) -> bool:
    """Whether ``value`` lies within [low (1 - tolerance), high (1 + tolerance)]."""
    return bounds[0] * (1.0 - tolerance) <= value <= bounds[1] * (1.0 + tolerance)


def _line(label: str, unit: str, value: float, ref: tuple[float, float] | None) -> str:
    text = f'  {label:32s}{value:7.2f} {unit:2s}'
    if ref is None:
        return text
    shown = f'{ref[0]:.2f}' if ref[0] == ref[1] else f'{ref[0]:.2f}-{ref[1]:.2f}'
    ratio = value / ref[0] if ref[0] == ref[1] else value / (0.5 * (ref[0] + ref[1]))
    return f'{text} {shown:>11s} {unit:2s}  x{ratio:5.2f}'


def summary(env: Envelope, ref: dict[str, tuple[float, float]] | None = None,
            cycle_times_s: dict[str, float] | None = None) -> str:
    """The spec-sheet lines; with ``ref`` (:func:`published`) the published figure and the ratio beside each
    (to the middle of a range), with ``cycle_times_s`` the cycle times as well."""
    ref = {} if ref is None else {k: (v[0] * FIGURES[k][2], v[1] * FIGURES[k][2]) if k in FIGURES else v
                                  for k, v in ref.items()}
    lines = ['working range (ISO 7135), bucket tip, slew axis and ground as reference:']
    if ref:
        lines.append(f'  {"":32s}  model      published   ratio')
    for key in list(FIGURES)[:4]:
        label, unit, scale = FIGURES[key]
        lines.append(_line(label, unit, getattr(env, key) * scale, ref.get(key)))
    lines.append(f'digging forces (ISO 6015, at the lip) at {env.working_pressure_pa / 1e6:.1f} MPa, largest '
                 f'over the stroke (smallest: bucket {env.bucket_force_n.min() / 1e3:.1f}, arm '
                 f'{env.arm_force_n.min() / 1e3:.1f} kN):')
    for key in list(FIGURES)[4:]:
        label, unit, scale = FIGURES[key]
        lines.append(_line(label, unit, getattr(env, key) * scale, ref.get(key)))
    if cycle_times_s is not None:
        lines.append('cycle times at full lever, no load (hydraulic actuation, the Simulator):')
        lines += [_line(CYCLE_LABELS[k], 's', t, ref.get(k)) for k, t in cycle_times_s.items()]
    return '\n'.join(lines)


def write_csv(env: Envelope, path: str | os.PathLike[str]) -> None:
    """The force curves: q4, bucket force, q3, arm force (rad, N)."""
    with open(path, 'w', newline='') as f:
        w = csv.writer(f)
        w.writerow(['bucket_angle_rad', 'bucket_digging_force_n', 'arm_angle_rad', 'arm_crowd_force_n'])
        w.writerows(zip(env.bucket_angle_rad, env.bucket_force_n, env.arm_angle_rad, env.arm_force_n))


def plot(env: Envelope, path: str | os.PathLike[str]) -> None:
    """The working range diagram and the force curves (needs matplotlib, the ``plot`` extra)."""
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt

    fig, (ax0, ax1) = plt.subplots(1, 2, figsize=(12, 5))
    pts = env.reach_points_m
    ax0.plot(pts[:, 0], pts[:, 1], '.', ms=1, color='0.7', label='bucket tip, grid of poses')
    ax0.axhline(0.0, color='saddlebrown', lw=1)
    ax0.plot([env.max_reach_at_ground_m], [0.0], 'o', label=f'reach at ground {env.max_reach_at_ground_m:.2f} m')
    ax0.axhline(-env.max_digging_depth_m, ls='--', color='C1', label=f'digging depth {env.max_digging_depth_m:.2f} m')
    ax0.axhline(env.max_cutting_height_m, ls='--', color='C2', label=f'cutting height {env.max_cutting_height_m:.2f} m')
    ax0.axhline(env.max_dump_height_m, ls=':', color='C3', label=f'dump height {env.max_dump_height_m:.2f} m')
    ax0.set(xlabel='reach from the slew axis (m)', ylabel='height above ground (m)', title='working range (ISO 7135)',
            aspect='equal')
    ax0.legend(fontsize=8, loc='lower left')
    ax1.plot(np.degrees(env.bucket_angle_rad), env.bucket_force_n / 1e3, label='bucket digging force, over q4')
    ax1.plot(np.degrees(env.arm_angle_rad), env.arm_force_n / 1e3, label='arm crowd force, over q3')
    ax1.axhspan(130, 160, color='C0', alpha=0.1, label='20 t class, bucket 130-160 kN')
    ax1.axhspan(95, 115, color='C1', alpha=0.1, label='20 t class, arm 95-115 kN')
    ax1.set(xlabel='joint angle (deg)', ylabel='force at the bucket tip (kN)',
            title=f'digging forces (ISO 6015) at {env.working_pressure_pa / 1e6:.0f} MPa')
    ax1.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(Path(path), dpi=120)
    plt.close(fig)
