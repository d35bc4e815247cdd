"""The excavator's model file (config/excavator.yaml): validated into :class:`ModelParameters`.

A bad file fails at load with one :class:`~excavator_dynamics.config.ConfigError` naming the field.
A model file may name another as its ``base:`` (a path relative to it) and give only what differs: its
mappings are merged into the base's, key by key, and every other value replaces the base's.
The packaged machines (:data:`MACHINE_FILES`) are chosen by a short name (docs/machines.md).
"""
from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ..config import ConfigError, Fields, config_dir, read_yaml
from ..conventions import BODY_NAMES, CYLINDER_JOINTS, MACHINE_NAMES, FloatArray

ANCHOR_NAMES = ('A1', 'A2', 'A3', 'A4', 'A5', 'A6', 'A7', 'A8')
#: The packaged model file of each machine name (conventions.MACHINE_NAMES), in the config folder.
MACHINE_FILES = {'paper': 'excavator.yaml', 'class20t': 'excavator_class20t.yaml'}


def check_inertia(fields: Fields, key: str) -> FloatArray:
    """An inertia tensor: symmetric, positive definite, principal moments obeying the triangle inequality."""
    inertia = fields.vector(key, (3, 3))
    if not np.allclose(inertia, inertia.T, rtol=0.0, atol=1e-9 * max(1.0, np.abs(inertia).max())):
        raise fields.fail(key, 'must be symmetric')
    moments = np.linalg.eigvalsh(inertia)
    if moments[0] <= 0.0:
        raise fields.fail(key, f'must be positive definite, principal moments {moments.round(6).tolist()}')
    if moments[2] > moments[0] + moments[1] + 1e-9 * moments[2]:
        raise fields.fail(key, f'principal moments {moments.round(6).tolist()} break the triangle '
                               'inequality (I3 <= I1 + I2)')
    return inertia


@dataclass(frozen=True)
class FoundationParameters:
    """The deformable soil foundation (Section 4; the paper does not print Pi and D)."""

    ground_height_m: float
    track_length_m: float               # the two track footprints (also what the URDF draws)
    track_width_m: float
    track_gauge_m: float                # centre to centre, along xi
    contact_points_m: FloatArray        # (N, 3), frame 0, relative to C0
    contact_stiffness_n_m: FloatArray   # (N,)
    contact_damping_n_s_m: FloatArray   # (N,)
    grip: FloatArray                    # (2,): the tracks' friction coefficient mu, its regularisation v_s (m/s)
    linear_stiffness: FloatArray        # (6,)
    linear_damping: FloatArray          # (6,)


@dataclass(frozen=True)
class ModelParameters:
    """Everything the dynamics need, in SI units and the paper's frames."""

    source: str
    gravity_m_s2: float
    mass_kg: FloatArray                 # (5,)
    inertia_kg_m2: FloatArray           # (5, 3, 3), centroidal, body frame
    ell_m: FloatArray                   # (5, 3): l0 = C0O1, l1..l3 = O_i O_{i+1}; row 4 unused (0)
    com_m: FloatArray                   # (5, 3): l_Ci = O_i C_i (row 0 is 0: C0 is frame 0's origin)
    tip_m: FloatArray                   # (3,) O4 K, bucket frame
    lip_radius_m: float                 # |O4 L|: L the bucket's lip (its cutting edge, not the teeth) on O4 K
    bucket_width_m: float
    theta_b_rad: float
    delta_rad: float
    anchors_m: FloatArray               # (8, 3): A1..A8 in their bodies' frames (A6 row unused)
    links_m: FloatArray                 # (2,): |A8 A6|, |A7 A6|
    linkage_branch: float
    stroke_m: FloatArray                # (3, 2)
    end_stop_stiffness_n_m: float
    end_stop_damping_n_s_m: float
    initial_joint_positions_rad: FloatArray   # (4,)
    foundation: FoundationParameters
    raw: dict[str, Any]


#: The properties of a foundation soil preset (``foundation.presets.<name>``) and of ``winkler`` itself.
SOIL_PROPERTIES = ('subgrade_modulus_n_m3', 'friction_coefficient')


def lobatto_points(n: int) -> tuple[FloatArray, FloatArray]:
    """Gauss-Lobatto nodes and weights on [-1, 1] (n >= 2): the first and last nodes on the ends, so a
    compression-only bed sampled there carries load out to the footprint's edges; exact for polynomials
    of degree 2n - 3."""
    inner = np.polynomial.legendre.Legendre.basis(n - 1).deriv().roots() if n > 2 else np.zeros(0)
    x = np.concatenate([[-1.0], np.sort(inner.real), [1.0]])
    p = np.polynomial.legendre.Legendre.basis(n - 1)(x)
    return x, 2.0 / (n * (n - 1) * p * p)


def _foundation(f: Fields) -> FoundationParameters:
    ground = f.number('ground_height_m', low=None)
    w = f.sub('winkler')
    presets = f.sub('presets')
    name = w.choice('soil', list(presets._data))
    preset = presets.sub(name)
    k_s, mu = (w.number(key, low=0.0, strict=key != 'friction_coefficient') if w.has(key)
               else preset.number(key, low=0.0, strict=key != 'friction_coefficient') for key in SOIL_PROPERTIES)
    c_s = w.number('damping_n_s_m3', low=0.0, strict=False)
    v_s = w.number('grip_regularisation_m_s', low=0.0)
    length = w.number('track_length_m', low=0.0)
    width = w.number('track_width_m', low=0.0)
    gauge = w.number('track_gauge_m', low=width)
    n_along = int(w.number('points_along', low=1.0, high=64))
    n_across = int(w.number('points_across', low=1.0, high=16))
    xa, wa = lobatto_points(n_along)
    xc, wc = lobatto_points(n_across)
    points, areas = [], []
    for side in (-0.5, 0.5):
        for i in range(n_along):
            for j in range(n_across):
                points.append((side * gauge + 0.5 * width * xc[j], 0.5 * length * xa[i], ground))
                areas.append(0.25 * length * width * wa[i] * wc[j])
    area = np.array(areas)
    lin = f.sub('linear')
    lin_k = lin.vector('stiffness', (6,))
    lin_c = lin.vector('damping', (6,))
    for key, arr in (('stiffness', lin_k), ('damping', lin_c)):
        if np.any(arr < 0):
            raise lin.fail(key, f'must be >= 0, got {arr.tolist()}')
    return FoundationParameters(
        ground_height_m=ground,
        track_length_m=length,
        track_width_m=width,
        track_gauge_m=gauge,
        contact_points_m=np.array(points),
        contact_stiffness_n_m=k_s * area,
        contact_damping_n_s_m=c_s * area,
        grip=np.array([mu, v_s]),
        linear_stiffness=lin_k,
        linear_damping=lin_c,
    )


def parse_model(data: dict[str, Any], where: str) -> ModelParameters:
    """Validate a model mapping into :class:`ModelParameters` (geometry is checked by the model)."""
    top = Fields(data, where)
    bodies = top.sub('bodies')
    mass, inertia = np.zeros(5), np.zeros((5, 3, 3))
    ell, com = np.zeros((5, 3)), np.zeros((5, 3))
    for p, name in enumerate(BODY_NAMES):
        b = bodies.sub(name)
        mass[p] = b.number('mass_kg', low=0.0)
        inertia[p] = check_inertia(b, 'inertia_kg_m2')
        if name != 'bucket':
            ell[p] = b.vector('ell_m', (3,))
        if name != 'chassis':
            com[p] = b.vector('com_m', (3,))
    bucket = bodies.sub('bucket')
    tip = bucket.vector('tip_m', (3,))
    tip_radius = float(np.linalg.norm(tip))
    lip = bucket.number('lip_radius_m', low=0.0, high=tip_radius, default=tip_radius)
    cyl = top.sub('cylinders')
    anchors_f = cyl.sub('anchors_m')
    anchors = np.zeros((8, 3))
    for k, name in enumerate(ANCHOR_NAMES):
        if name != 'A6':
            anchors[k] = anchors_f.vector(name, (3,))
    branch = cyl.number('linkage_branch', low=None)
    if branch not in (-1.0, 1.0):
        raise cyl.fail('linkage_branch', f'must be 1 or -1, got {branch}')
    stroke_f = cyl.sub('stroke_m')
    stroke = np.zeros((3, 2))
    for c, name in enumerate(CYLINDER_JOINTS):
        stroke[c] = stroke_f.vector(name, (2,))
        if not 0.0 < stroke[c, 0] < stroke[c, 1]:
            raise stroke_f.fail(name, f'must be [min, max] with 0 < min < max, got {stroke[c].tolist()}')
    stop = cyl.sub('end_stop')
    return ModelParameters(
        source=where,
        gravity_m_s2=top.number('gravity_m_s2', low=0.0, strict=False),
        mass_kg=mass, inertia_kg_m2=inertia, ell_m=ell, com_m=com,
        tip_m=tip,
        lip_radius_m=lip,
        bucket_width_m=bucket.number('width_m', low=0.0),
        theta_b_rad=bucket.number('theta_b_rad', low=-np.pi, high=np.pi),
        delta_rad=bucket.number('delta_rad', low=-np.pi, high=np.pi),
        anchors_m=anchors,
        links_m=np.array([cyl.number('side_link_m', low=0.0), cyl.number('bucket_link_m', low=0.0)]),
        linkage_branch=branch,
        stroke_m=stroke,
        end_stop_stiffness_n_m=stop.number('stiffness_n_m', low=0.0),
        end_stop_damping_n_s_m=stop.number('damping_n_s_m', low=0.0, strict=False),
        initial_joint_positions_rad=top.vector('initial_joint_positions_rad', (4,)),
        foundation=_foundation(top.sub('foundation')),
        raw=data,
    )


#: Each moving body's points in the model file (its joint, the next joint, its anchors, K): rows of ell_m
#: (the next joint), of anchors_m, and 'tip' for K, by body index (2 boom, 3 arm, 4 bucket).
_BODY_POINTS = {2: ('ell', 'A2', 'A3'), 3: ('ell', 'A4', 'A5', 'A8'), 4: ('tip', 'A7')}


def implausible_inertias(params: ModelParameters) -> list[str]:
    """The moving bodies whose centroidal moment about xi (the working plane's normal) no mass within the body
    can give: a body of mass m whose mass lies within a distance R of its centre C in the plane has I <= m R^2,
    so its radius of gyration sqrt(I/m) cannot exceed R. R is taken as the farthest of the body's points in the
    model file (its joint, the next joint, its cylinder anchors, K) from C, a lower bound of its true extent.
    Returns one line per body that breaks it (empty: all plausible). The packaged boom does (the paper's
    I_C2xi2 = 14,250.6 kg m^2: 3.02 m against 2.71 m to O2), kept as the paper gives it (issue 20)."""
    out = []
    for body, names in _BODY_POINTS.items():
        pts = [np.zeros(3)]
        for name in names:
            pts.append(params.ell_m[body] if name == 'ell' else params.tip_m if name == 'tip'
                       else params.anchors_m[ANCHOR_NAMES.index(name)])
        rel = np.array(pts) - params.com_m[body]
        extent = float(np.hypot(rel[:, 1], rel[:, 2]).max())
        gyration = float(np.sqrt(params.inertia_kg_m2[body, 0, 0] / params.mass_kg[body]))
        if gyration > extent:
            out.append(f'bodies.{BODY_NAMES[body]}.inertia_kg_m2: radius of gyration about xi {gyration:.2f} m '
                       f'exceeds the body\'s extent from its mass centre, {extent:.2f} m: no mass within the body '
                       'gives it')
    return out


def model_path(path: str | os.PathLike[str] | None = None, machine: str | None = None) -> Path:
    """The model file to load: ``path``, or the packaged file of the machine named (default ``paper``)."""
    if path is not None and machine is not None:
        raise ConfigError(f'give a model file or a machine, not both (model file {path}, machine {machine!r})')
    if path is not None:
        return Path(path)
    name = 'paper' if machine is None else machine
    if name not in MACHINE_NAMES:
        raise ConfigError(f'machine: must be one of {", ".join(MACHINE_NAMES)}, got {name!r}')
    return config_dir() / MACHINE_FILES[name]


def _merged(base: Any, over: Any) -> Any:
    """``over`` merged into ``base``: mappings key by key, every other value replaced."""
    if not (isinstance(base, dict) and isinstance(over, dict)):
        return over
    return {**base, **{key: _merged(base.get(key), value) for key, value in over.items()}}


def read_model(path: str | os.PathLike[str], _seen: tuple[Path, ...] = ()) -> dict[str, Any]:
    """A model file's mapping with its ``base:`` chain merged in (the key itself removed)."""
    p = Path(path)
    data = read_yaml(p)
    if 'base' not in data:
        return data
    base = data.pop('base')
    if not isinstance(base, str):
        raise ConfigError(f'{p}: base: must be a file name (relative to {p.parent}), got {base!r}')
    base_path = (p.parent / base).resolve()
    if base_path in _seen or base_path == p.resolve():
        raise ConfigError(f'{p}: base: {base} leads back to {base_path} (a cycle)')
    # read_model's YAML data
    return _merged(read_model(base_path, (*_seen, p.resolve())), data)  # type: ignore[no-any-return]


def load_parameters(path: str | os.PathLike[str] | None = None, *, machine: str | None = None
                    ) -> ModelParameters:
    """Read and validate a model file, or the packaged file of ``machine`` (default: ``paper``,
    ``config/excavator.yaml``)."""
    p = model_path(path, machine)
    return parse_model(read_model(p), str(p))
