"""The joint ranges the cylinders' strokes allow, checked free of singular positions, and the end stops there.

Computed once per model from its parameters (ExcavatorModel's constructor); a model file whose linkage
cannot reach its initial pose, is not bounded by its strokes or passes a singular position fails here with a
ConfigError naming the file and the field.
"""
from __future__ import annotations

import functools

import numpy as np
from scipy.optimize import brentq

from ..config import ConfigError
from ..conventions import CYLINDER_JOINTS, JOINT_AXES, JOINT_NAMES, FloatArray
from . import kernel as k
from .model_file import ModelParameters

MIN_TRANSMISSION_SINE = 0.1     # the four-bar's transmission angle stays within [5.7 deg, 174.3 deg]
MIN_LEVER_M = 0.02              # |ds/dq| at least this over a cylinder's joint range


def joint_limits(p: ModelParameters) -> FloatArray:
    """Joint ranges (4, 2) rad the stroke limits allow, checked free of singular positions (raises ConfigError)."""
    where = p.source
    limits = np.array([[-np.inf, np.inf]] * 4)
    grid = np.linspace(-np.pi, np.pi, 3601)
    q_ref = p.initial_joint_positions_rad
    for c, name in enumerate(CYLINDER_JOINTS):
        j = c + 1

        def terms(angle: float) -> tuple[float, float, float]:
            qj = q_ref.copy()
            qj[j] = angle
            s, ds, sin_t = k.cylinders(qj, p.anchors_m, p.links_m, p.linkage_branch, p.ell_m, JOINT_AXES)
            return s[c], ds[c], sin_t

        # the grid's points evaluated outward from the initial pose to the first one past each stroke limit
        # (the whole grid, 3 x 3601 calls, was a fifth of the node's start-up)
        at = functools.cache(lambda i: terms(float(grid[i])))
        lo, hi = p.stroke_m[c]

        def inside(i: int) -> bool:
            s = at(i)[0]
            return bool(np.isfinite(s) and lo <= s <= hi)

        i0 = int(np.argmin(np.abs(grid - q_ref[j])))
        if c == 2 and not np.isfinite(at(i0)[0]):
            raise ConfigError(f'{where}: cylinders: the bucket four-bar does not close at the initial pose '
                              '(check anchors_m.A7, A8, side_link_m, bucket_link_m)')
        if not inside(i0):
            raise ConfigError(f'{where}: initial_joint_positions_rad[{j}]: {q_ref[j]} gives a {name} '
                              f'cylinder length {terms(q_ref[j])[0]:.4f} m outside cylinders.stroke_m.'
                              f'{name} {p.stroke_m[c].tolist()}')
        a, b = i0, i0
        while a > 0 and inside(a - 1):
            a -= 1
        while b < len(grid) - 1 and inside(b + 1):
            b += 1
        if a == 0 or b == len(grid) - 1:
            raise ConfigError(f'{where}: cylinders.stroke_m.{name}: the stroke range does not bound '
                              f'the {JOINT_NAMES[j]} joint within [-pi, pi]')
        vals = np.array([at(i) for i in range(max(a - 1, 0), min(b + 2, len(grid)))])
        if c == 2:
            links = vals[:, 2]
            if not np.all(np.isfinite(links)) or np.min(np.abs(links)) < MIN_TRANSMISSION_SINE \
                    or np.ptp(np.sign(links)) != 0:
                raise ConfigError(f'{where}: cylinders: the bucket four-bar does not close on one branch '
                                  f'with a transmission angle sine >= {MIN_TRANSMISSION_SINE} over the '
                                  'bucket stroke range (check anchors_m.A7, A8, side_link_m, '
                                  'bucket_link_m, linkage_branch)')
        lever = vals[:, 1]
        if np.min(np.abs(lever)) < MIN_LEVER_M or np.ptp(np.sign(lever)) != 0:
            raise ConfigError(f'{where}: cylinders.anchors_m: the {name} cylinder passes a singular '
                              f'position (ds/dq = 0) within its stroke range')
        for side, idx, target in ((0, a, lo if lever[0] > 0 else hi), (1, b, hi if lever[0] > 0 else lo)):
            g0, g1 = (grid[idx - 1], grid[idx]) if side == 0 else (grid[idx], grid[idx + 1])
            limits[j, side] = brentq(lambda x: terms(x)[0] - target, g0, g1, xtol=1e-12)
    return limits


def end_stops(p: ModelParameters, limits_rad: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray]:
    """The end stops on the joints at the joint limits `limits_rad` (4, 2) (from :func:`joint_limits`): the
    joint angles at the stroke limits and the cylinder's stiffness (N/m) and damping (N s/m) mapped through
    (ds/dq)^2 there (N m/rad, N m s/rad)."""
    stop_q = limits_rad[1:].copy()
    lever2 = np.empty((3, 2))
    for c in range(3):
        for side in range(2):
            qj = p.initial_joint_positions_rad.copy()
            qj[c + 1] = stop_q[c, side]
            ds = k.cylinders(qj, p.anchors_m, p.links_m, p.linkage_branch, p.ell_m, JOINT_AXES)[1]
            lever2[c, side] = ds[c] ** 2
    return stop_q, p.end_stop_stiffness_n_m * lever2, p.end_stop_damping_n_s_m * lever2
