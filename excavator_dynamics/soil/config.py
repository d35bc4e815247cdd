"""The soil model's configuration: defaults, validation (one :class:`ConfigError` naming the field) and
the ``soil:`` section of a YAML file merged with what the machine's model file defines. No ROS import."""

from __future__ import annotations

import math
import os
from collections.abc import Mapping
from dataclasses import fields, replace
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from ..config import ConfigError, config_dir, read_yaml
from ..conventions import SOIL_RESISTANCES, FloatArray
from .resistance import GRAVITY_M_S2, PRESETS, SoilParameters

if TYPE_CHECKING:
    from ..dynamics.model import ExcavatorModel


DEFAULT_CONFIG: dict[str, Any] = {
    'resistance': 'fee',  # fee | paper | none
    'preset': 'loam',  # dry_sand | loam | clay
    'parameters': {},  # overrides of SoilParameters fields (SI, rad)
    'force_angle_rad': 0.1,  # δ of eq. (15), 0.1 ... 0.45
    'velocity_regularisation_m_s': 0.05,  # v0: below it the look-ahead leans towards the bottom b
    'depth_smoothing_m': 0.005,  # ε of the C1 depth ramp
    'rake_angle_min_rad': 0.1,  # McKyes' admissible range: factors grow without bound as α -> 0
    'rake_angle_max_rad': math.pi,  # and at most π − φ − δ_s − 2°
    'lookahead_m': None,  # default 2 x terrain resolution
    'gravity_m_s2': GRAVITY_M_S2,
    'paper_start_time_s': 0.0,  # t = 0 of the paper's F_w(t)
    'cutting': None,  # the edge cuts the terrain into the bucket; None: only with 'fee'
    'terrain': {
        'x_min_m': -10.0,
        'x_max_m': 10.0,
        'y_min_m': -10.0,
        'y_max_m': 10.0,
        'resolution_m': 0.05,
        'height_m': -0.5,  # = config/excavator.yaml's foundation.ground_height_m
    },
    'bucket': {
        'width_m': 1.0,
        'bottom_angle_rad': 1.9707963270,  # θb of eq. (15) (the machine's model file sets it)
        # b^(4), heel -> lip: the packaged bucket's bottom line 1.0 rad below -η4, near-tangent to the lip's
        # circle about O4, the lip leading when the bucket curls (q4 decreasing)
        'bottom_direction': [0.0, -0.5403023058681398, -0.8414709848078965],
        # f^(4): the face the cut soil slides up, from the lip into the bucket: the packaged bucket's chord from
        # K towards the soil's mass centre (payload_centre_m), the face of Reece's equation for a bucket
        'face_direction': [0.0, -0.70478192, 0.70942403],
        'floor_length_m': 1.0,  # the soil in the bucket bears on w x this: q = ρ g V / (w l) (Luengo et al.)
        'side_wall_length_m': 0.8,  # each side plate's length in the soil behind the edge
        'teeth_tip_area_m2': 0.015,  # blunt tips of the teeth (5 worn tips of 60 x 50 mm)
        'heaped_capacity_m3': 0.9,  # in-situ (bank) volume the bucket holds
        'payload_centre_m': [0.0, 0.6, -0.25],  # soil's mass centre, bucket frame, from O4
        'opening_normal': None,  # outward normal of the opening, bucket frame; default b
    },
    'dump': {
        'tilt_angle_rad': 1.75,  # soil leaves when the opening normal is this far from +z
        'ramp_rad': 0.1,  # the rate ramps in over this much more tilt
        'rate_m3_s': 0.5,  # full dumping rate
        'spread_radius_m': 0.5,  # dumped soil lands evenly on a disc of this radius under K
    },
}


def _merge(base: Mapping[str, Any], over: Mapping[str, Any], where: str) -> dict[str, Any]:
    out = dict(base)
    for key, value in over.items():
        name = f'{where}.{key}'
        if key not in base:
            raise ConfigError(f'{name}: unknown key (known: {", ".join(sorted(base))})')
        if isinstance(base[key], dict) and key != 'parameters':
            if not isinstance(value, Mapping):
                raise ConfigError(f'{name}: must be a mapping, got {value!r}')
            out[key] = _merge(base[key], value, name)
        else:
            out[key] = value
    return out


def _number(
    cfg: Mapping[str, Any],
    key: str,
    where: str,
    *,
    minimum: float | None = None,
    strict: bool = False,
    maximum: float | None = None,
) -> float:
    value = cfg[key]
    name = f'{where}.{key}'
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise ConfigError(f'{name}: must be a finite number, got {value!r}')
    value = float(value)
    if minimum is not None:
        if strict and not value > minimum:
            raise ConfigError(f'{name}: must be > {minimum:g}, got {value:g}')
        if not strict and value < minimum:
            raise ConfigError(f'{name}: must be >= {minimum:g}, got {value:g}')
    if maximum is not None and value > maximum:
        raise ConfigError(f'{name}: must be <= {maximum:g}, got {value:g}')
    return value


def _vector3(value: Any, name: str) -> FloatArray:
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise ConfigError(f'{name}: must be a list of 3 numbers, got {value!r}') from None
    if arr.shape != (3,) or not np.all(np.isfinite(arr)):
        raise ConfigError(f'{name}: must be a list of 3 numbers, got {value!r}')
    return arr


def _unit_vector(value: Any, name: str) -> FloatArray:
    vector = _vector3(value, name)
    norm = float(np.linalg.norm(vector))
    if norm < 1e-9:
        raise ConfigError(f'{name}: must not be zero, got {value!r}')
    return vector / norm


def soil_parameters_from_config(
    preset: Any, overrides: Any, *, where: str = 'soil'
) -> SoilParameters:
    """A preset with any of its fields overridden, validated.

    Raises:
        ConfigError: naming the field, e.g. ``soil.parameters.cohesion_pa: must be >= 0, got -3``.
    """
    if preset not in PRESETS:
        raise ConfigError(f'{where}.preset: must be one of {", ".join(PRESETS)}, got {preset!r}')
    if not isinstance(overrides, Mapping):
        raise ConfigError(f'{where}.parameters: must be a mapping, got {overrides!r}')
    names = [f.name for f in fields(SoilParameters)]
    for key in overrides:
        if key not in names:
            raise ConfigError(
                f'{where}.parameters.{key}: unknown soil parameter (known: {", ".join(names)})'
            )
    merged = {n: overrides.get(n, getattr(PRESETS[preset], n)) for n in names}
    w = f'{where}.parameters'
    for n in names:
        _number(merged, n, w)
    _number(merged, 'density_kg_m3', w, minimum=0.0, strict=True)
    for n in ('cohesion_pa', 'adhesion_pa', 'surcharge_pa'):
        _number(merged, n, w, minimum=0.0)
    _number(merged, 'friction_angle_rad', w, minimum=0.0, maximum=math.radians(60.0))
    _number(merged, 'soil_tool_friction_rad', w, minimum=0.0, maximum=math.radians(60.0))
    return replace(PRESETS[preset], **{n: float(merged[n]) for n in names})


class SoilSettings:
    """A ``soil:`` section, validated: every value the soil model is built from, in SI units and rad."""

    def __init__(self, config: Mapping[str, Any] | None = None, *, where: str = 'soil') -> None:
        """Args:
            config: the ``soil:`` section (keys as in :data:`DEFAULT_CONFIG`; any omitted key takes its
                default).
            where: the section's name, used in error messages.

        Raises:
            ConfigError: on an unknown key or an invalid value; the message names the field.
        """
        if config is None:
            config = {}
        if not isinstance(config, Mapping):
            raise ConfigError(f'{where}: must be a mapping, got {config!r}')
        cfg = _merge(DEFAULT_CONFIG, config, where)
        self.config = cfg
        if cfg['resistance'] not in SOIL_RESISTANCES:
            raise ConfigError(
                f'{where}.resistance: must be one of {", ".join(SOIL_RESISTANCES)}, '
                f'got {cfg["resistance"]!r}'
            )
        self.resistance: str = cfg['resistance']
        cutting = cfg['cutting']
        if cutting is None:
            cutting = self.resistance == 'fee'
        elif not isinstance(cutting, bool):
            raise ConfigError(f'{where}.cutting: must be true, false or null, got {cutting!r}')
        self.cutting: bool = cutting
        self.soil = soil_parameters_from_config(cfg['preset'], cfg['parameters'], where=where)
        self.force_angle_rad = _number(
            cfg, 'force_angle_rad', where, minimum=0.0, maximum=math.pi / 2
        )
        self.velocity_regularisation_m_s = _number(cfg, 'velocity_regularisation_m_s', where, minimum=0.0,
                                                   strict=True)
        self.depth_smoothing_m = _number(cfg, 'depth_smoothing_m', where, minimum=0.0, strict=True)
        self.rake_angle_min_rad = _number(cfg, 'rake_angle_min_rad', where, minimum=0.0, strict=True,
                                          maximum=math.pi / 2)
        self.rake_angle_max_rad = _number(cfg, 'rake_angle_max_rad', where, minimum=self.rake_angle_min_rad,
                                          strict=True, maximum=math.pi)
        self.gravity_m_s2 = _number(cfg, 'gravity_m_s2', where, minimum=0.0)
        self.paper_start_time_s = _number(cfg, 'paper_start_time_s', where)

        t = cfg['terrain']
        tw = f'{where}.terrain'
        for key in ('x_min_m', 'x_max_m', 'y_min_m', 'y_max_m', 'height_m'):
            _number(t, key, tw)
        res = _number(t, 'resolution_m', tw, minimum=0.0, strict=True)
        if not t['x_max_m'] > t['x_min_m']:
            raise ConfigError(
                f'{tw}.x_max_m: must be > x_min_m ({t["x_min_m"]}), got {t["x_max_m"]}'
            )
        if not t['y_max_m'] > t['y_min_m']:
            raise ConfigError(
                f'{tw}.y_max_m: must be > y_min_m ({t["y_min_m"]}), got {t["y_max_m"]}'
            )
        cells = ((t['x_max_m'] - t['x_min_m']) / res + 1) * (
            (t['y_max_m'] - t['y_min_m']) / res + 1
        )
        if cells > 5e7:
            raise ConfigError(f'{tw}.resolution_m: {res:g} m gives {cells:.3g} nodes (max 5e7)')
        self.terrain_extent = {
            k: float(t[k]) for k in ('x_min_m', 'x_max_m', 'y_min_m', 'y_max_m', 'resolution_m', 'height_m')
        }
        if cfg['lookahead_m'] is None:
            self.lookahead_m = 2.0 * res
        else:
            self.lookahead_m = _number(cfg, 'lookahead_m', where, minimum=0.0)

        b = cfg['bucket']
        bw = f'{where}.bucket'
        self.width_m = _number(b, 'width_m', bw, minimum=0.0, strict=True)
        self.bottom_angle_rad = _number(
            b, 'bottom_angle_rad', bw, minimum=-math.pi, maximum=math.pi
        )
        self.heaped_capacity_m3 = _number(b, 'heaped_capacity_m3', bw, minimum=0.0)
        self.payload_centre_m = _vector3(b['payload_centre_m'], f'{bw}.payload_centre_m')
        self.payload_centre_m.setflags(write=False)
        self.bottom_direction = _unit_vector(b['bottom_direction'], f'{bw}.bottom_direction')
        self.face_direction = _unit_vector(b['face_direction'], f'{bw}.face_direction')
        self.floor_length_m = _number(b, 'floor_length_m', bw, minimum=0.0, strict=True)
        self.side_wall_length_m = _number(b, 'side_wall_length_m', bw, minimum=0.0)
        self.teeth_tip_area_m2 = _number(b, 'teeth_tip_area_m2', bw, minimum=0.0)
        if b['opening_normal'] is None:
            self.opening_normal = self.bottom_direction.copy()
        else:
            self.opening_normal = _unit_vector(b['opening_normal'], f'{bw}.opening_normal')

        d = cfg['dump']
        dw = f'{where}.dump'
        self.dump_tilt_angle_rad = _number(d, 'tilt_angle_rad', dw, minimum=0.0, maximum=math.pi)
        self.dump_ramp_rad = _number(d, 'ramp_rad', dw, minimum=0.0, strict=True)
        self.dump_rate_m3_s = _number(d, 'rate_m3_s', dw, minimum=0.0)
        self.dump_spread_radius_m = _number(d, 'spread_radius_m', dw, minimum=0.0)


def soil_section(model: ExcavatorModel, path: str | os.PathLike[str] | None = None, *,
                 overrides: Mapping[str, Any] | None = None) -> tuple[dict[str, Any], Path]:
    """The ``soil:`` section of a YAML file (None: the packaged ``config/soil.yaml``) over what the machine
    defines (the bucket's width and θb, the paper's δ, gravity, the terrain's height
    ``foundation.ground_height_m``), with `overrides` merged over both; and the file's path.

    Raises:
        ConfigError: naming the file and the field.
    """
    p = Path(path) if path is not None else config_dir() / 'soil.yaml'
    data = read_yaml(p)
    if 'soil' not in data:
        raise ConfigError(f'{p}: no soil: section (a soil file describes the soil under a top-level soil: key; '
                          'docs/soil.md)')
    section = data['soil']
    if not isinstance(section, Mapping):
        raise ConfigError(f'{p}: soil: must be a mapping, got {section!r}')
    params = model.params
    from_model = {
        'force_angle_rad': params.delta_rad,
        'gravity_m_s2': params.gravity_m_s2,
        'terrain': {'height_m': params.foundation.ground_height_m},
        'bucket': {'width_m': params.bucket_width_m, 'bottom_angle_rad': params.theta_b_rad},
    }
    return _deep_update(_deep_update(from_model, section), overrides or {}), p


def _deep_update(base: Mapping[str, Any], over: Mapping[str, Any]) -> dict[str, Any]:
    out = dict(base)
    for key, value in over.items():
        if isinstance(value, Mapping) and isinstance(out.get(key), Mapping):
            out[key] = _deep_update(out[key], value)
        else:
            out[key] = value
    return out
