"""The ``sensors:`` section (``config/sensors.yaml``, the node's ``sensors_file``): defaults, presets of
named sensor classes with their datasheet figures, and validation into :class:`SensorConfig` (one
:class:`ConfigError` naming the file and the field). No ROS import.

Frames: a mount's ``xyz_m`` and ``rpy_rad`` are in the URDF link frame of its body (REP 103: at slew 0 x
forward, y left, z up; docs/frames.md), as a URDF fixed joint's origin is; ``xyz_m: null`` puts the sensor at
the body's mass centre (the model file's, without payload).
"""
from __future__ import annotations

import copy
import math
import os
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ..config import ConfigError, Fields, config_dir, read_yaml
from .noise import AxisErrors

DEG = math.pi / 180.0
G0 = 9.80665

#: The bodies an IMU may sit on (the URDF link names; ``platform`` is the upper carriage, with the cab).
IMU_BODIES = ('platform', 'boom', 'arm', 'bucket')
BODY_INDEX = {'chassis': 0, 'platform': 1, 'boom': 2, 'arm': 3, 'bucket': 4}
GNSS_ANTENNAS = ('antenna1', 'antenna2')

#: Named IMU classes: the gyroscope's and the accelerometer's figures in SI (AxisErrors), and where they are
#: from. Each figure is either the datasheet's or marked as assumed in ``notes``.
IMU_PRESETS: dict[str, dict[str, Any]] = {
    'adis16470': {
        'source': 'Analog Devices ADIS16470 data sheet, Rev. C (2019), Features and Table 1',
        'gyro': AxisErrors(
            noise_density=0.008 * DEG,           # 0.008 deg/s/sqrt(Hz) rms rate noise density (Features)
            bias_instability=8.0 * DEG / 3600.0,  # 8 deg/h in-run bias stability (Features)
            bias_correlation_time_s=100.0,       # assumed: the data sheet gives the Allan curve, not a time
            random_walk=0.0,
            turn_on_bias=0.2 * DEG,              # assumed residual after the factory calibration
            scale_factor=0.001,                  # assumed 0.1 % residual sensitivity error
            misalignment_rad=0.05 * DEG,         # assumed residual axis misalignment
            range=2000.0 * DEG,                  # +-2000 deg/s dynamic range (Features)
            resolution=0.0),                     # 32-bit outputs: no visible step
        'accel': AxisErrors(
            noise_density=0.037 / 60.0,          # 0.037 m/s/sqrt(h) velocity random walk (Table 1)
            bias_instability=13e-6 * G0,         # 13 micro-g in-run bias stability (Features)
            bias_correlation_time_s=100.0,       # assumed, as the gyroscope's
            random_walk=0.0,
            turn_on_bias=5e-3 * G0,              # assumed 5 mg residual
            scale_factor=0.001,                  # assumed
            misalignment_rad=0.05 * DEG,         # assumed
            range=40.0 * G0,                     # +-40 g dynamic range (Features)
            resolution=0.0),
        'notes': 'figures marked assumed are of the class, not quoted from the data sheet',
    },
    'ideal': {'source': 'no errors', 'gyro': AxisErrors(), 'accel': AxisErrors(), 'notes': ''},
}

#: RTK receiver classes (per antenna, 1 sigma, m): u-blox ZED-F9P data sheet (UBX-17051259): RTK
#: 0.01 m + 1 ppm CEP horizontal; the vertical and the float figures are assumed (about 2x and 30x).
GNSS_NOISE_DEFAULT = {'fix': {'horizontal_m': 0.01, 'vertical_m': 0.02},
                      'float': {'horizontal_m': 0.3, 'vertical_m': 0.5}}

DEFAULT_CONFIG: dict[str, Any] = {
    'seed': 0,
    'imu': {
        'enabled': True, 'class': 'adis16470', 'noise': True, 'rate_hz': 100.0, 'latency_s': 0.002,
        'gyro': {}, 'accel': {},                # overrides of the class's figures (AxisErrors fields, SI)
        'mounts': {body: {'enabled': True, 'xyz_m': None, 'rpy_rad': [0.0, 0.0, 0.0]} for body in IMU_BODIES},
    },
    'gnss': {
        'enabled': True, 'noise': True, 'rate_hz': 10.0, 'latency_s': 0.05,
        'datum': {'latitude_deg': 47.3769, 'longitude_deg': 8.5417, 'altitude_m': 408.0, 'odom_yaw_deg': 0.0},
        'antennas': {'antenna1': [-1.2, 0.9, 2.2], 'antenna2': [-1.2, -0.9, 2.2]},   # platform link frame
        'noise_sigma': copy.deepcopy(GNSS_NOISE_DEFAULT),
    },
    'hydraulic': {
        'enabled': True, 'noise': True, 'rate_hz': 100.0, 'latency_s': 0.001,
        # a 0-400 bar industrial transducer, 0.25 % FS class, 12-bit output
        'pressure': {'range_pa': [0.0, 4.0e7], 'noise_pa': 2.0e4, 'resolution_pa': 4.0e7 / 4096},
        'pump_pressure': True,
        'strokes': {'enabled': False, 'noise_m': 5.0e-5, 'resolution_m': 1.0e-5},
    },
}


@dataclass(frozen=True)
class ImuMount:
    body: str
    body_index: int
    xyz_m: np.ndarray       # (3,) URDF link frame of the body
    rpy_rad: np.ndarray     # (3,) URDF roll, pitch, yaw of the sensor frame in the link frame

    @property
    def frame_id(self) -> str:
        return f'imu_{self.body}'


@dataclass(frozen=True)
class ImuConfig:
    enabled: bool
    preset: str
    noise: bool
    rate_hz: float
    latency_s: float
    gyro: AxisErrors
    accel: AxisErrors
    mounts: tuple[ImuMount, ...]


@dataclass(frozen=True)
class GnssConfig:
    enabled: bool
    noise: bool
    rate_hz: float
    latency_s: float
    latitude_deg: float
    longitude_deg: float
    altitude_m: float
    odom_yaw_deg: float     # the azimuth of odom's x axis, counter-clockwise from east (0: odom = ENU)
    antennas: tuple[tuple[str, np.ndarray], ...]     # name, (3,) in the platform link frame
    sigma_m: dict[str, tuple[float, float]]          # fix status -> (horizontal, vertical) 1 sigma per axis


@dataclass(frozen=True)
class HydraulicSensorConfig:
    enabled: bool
    noise: bool
    rate_hz: float
    latency_s: float
    pressure_range_pa: tuple[float, float]
    pressure_noise_pa: float
    pressure_resolution_pa: float
    pump_pressure: bool
    strokes: bool
    stroke_noise_m: float
    stroke_resolution_m: float


@dataclass(frozen=True)
class SensorConfig:
    source: str
    seed: int
    imu: ImuConfig
    gnss: GnssConfig
    hydraulic: HydraulicSensorConfig
    raw: dict[str, Any]     # the merged section as given (what the run info stores)


def _merge(base: Mapping[str, Any], over: Mapping[str, Any], where: str, prefix: str,
           open_keys: tuple[str, ...] = ('gyro', 'accel')) -> dict[str, Any]:
    out = copy.deepcopy(dict(base))
    for key, value in over.items():
        if key not in base and prefix.rstrip('.').split('.')[-1] not in open_keys:
            raise ConfigError(f'{where}: {prefix}{key}: unknown key (known: {", ".join(sorted(base))})')
        if isinstance(base.get(key), Mapping) and base.get(key) and isinstance(value, Mapping):
            out[key] = _merge(base[key], value, where, f'{prefix}{key}.')
        else:
            out[key] = copy.deepcopy(value)
    return out


def _flag(f: Fields, key: str) -> bool:
    value = f.raw(key)
    if not isinstance(value, bool):
        raise f.fail(key, f'must be true or false, got {value!r}')
    return value


def _axis(f: Fields, preset: AxisErrors, key: str) -> AxisErrors:
    given = f.raw(key)
    if not isinstance(given, Mapping):
        raise f.fail(key, f'must be a mapping of {", ".join(AxisErrors.names())}, got {given!r}')
    sub = f.sub(key) if given else None
    values = {}
    for name in AxisErrors.names():
        if name in given:
            assert sub is not None                      # given names it: not empty
            values[name] = sub.number(name, low=0.0, strict=name in ('bias_correlation_time_s', 'range'))
        else:
            values[name] = getattr(preset, name)
    unknown = set(given) - set(AxisErrors.names())
    if unknown:
        raise f.fail(f'{key}.{sorted(unknown)[0]}', f'unknown figure (known: {", ".join(AxisErrors.names())})')
    return AxisErrors(**values)


def _rate(f: Fields) -> tuple[float, float]:
    return f.number('rate_hz', low=0.0, high=10000.0), f.number('latency_s', low=0.0, high=10.0, strict=False)


def parse_sensors(section: Mapping[str, Any] | None, *, where: str = 'sensors', model: Any = None) -> SensorConfig:
    """Validate a ``sensors:`` section (merged over :data:`DEFAULT_CONFIG`) into a :class:`SensorConfig`.

    Args:
        model: the ExcavatorModel, for the mounts left at ``xyz_m: null`` (its bodies' mass centres).
    Raises:
        ConfigError: an unknown key or a bad value; the message names ``where`` and the field.
    """
    if section is None:
        section = {}
    if not isinstance(section, Mapping):
        raise ConfigError(f'{where}: sensors: must be a mapping, got {section!r}')
    merged = _merge(DEFAULT_CONFIG, section, where, 'sensors.')
    top = Fields(merged, where, 'sensors.')
    seed = top.raw('seed')
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise top.fail('seed', f'must be a whole number >= 0, got {seed!r}')

    f = top.sub('imu')
    preset_name = f.choice('class', tuple(IMU_PRESETS))
    preset = IMU_PRESETS[preset_name]
    mounts = []
    mf = f.sub('mounts')
    for body in IMU_BODIES:
        b = mf.sub(body)
        if not _flag(b, 'enabled'):
            continue
        if b.raw('xyz_m') is None:
            if model is None:
                raise b.fail('xyz_m', 'null (the mass centre) needs the model')
            from ..conventions import R_REP_PAPER
            xyz = R_REP_PAPER @ model.params.com_m[BODY_INDEX[body]]
        else:
            xyz = b.vector('xyz_m', (3,))
        mounts.append(ImuMount(body, BODY_INDEX[body], np.asarray(xyz, dtype=float), b.vector('rpy_rad', (3,))))
    imu = ImuConfig(_flag(f, 'enabled'), preset_name, _flag(f, 'noise'), *_rate(f),
                    _axis(f, preset['gyro'], 'gyro'), _axis(f, preset['accel'], 'accel'), tuple(mounts))

    g = top.sub('gnss')
    d = g.sub('datum')
    a = g.sub('antennas')
    antennas = tuple((name, a.vector(name, (3,))) for name in GNSS_ANTENNAS)
    if np.linalg.norm((antennas[1][1] - antennas[0][1])[:2]) < 0.1:
        raise a.fail('antenna2', 'must be at least 0.1 m from antenna1 horizontally (the heading\'s baseline)')
    ns = g.sub('noise_sigma')
    sigma = {}
    for status in ('fix', 'float'):
        s = ns.sub(status)
        sigma[status] = (s.number('horizontal_m', low=0.0, strict=False), s.number('vertical_m', low=0.0, strict=False))
    gnss = GnssConfig(_flag(g, 'enabled'), _flag(g, 'noise'), *_rate(g),
                      d.number('latitude_deg', low=-90.0, high=90.0, strict=False),
                      d.number('longitude_deg', low=-180.0, high=180.0, strict=False),
                      d.number('altitude_m', low=-1000.0, high=1.0e5, strict=False),
                      d.number('odom_yaw_deg', low=-360.0, high=360.0, strict=False), antennas, sigma)

    h = top.sub('hydraulic')
    p = h.sub('pressure')
    low, high = p.vector('range_pa', (2,))
    if not high > low:
        raise p.fail('range_pa', f'must be [low, high] with high > low, got {[low, high]}')
    s = h.sub('strokes')
    hydraulic = HydraulicSensorConfig(
        _flag(h, 'enabled'), _flag(h, 'noise'), *_rate(h), (float(low), float(high)),
        p.number('noise_pa', low=0.0, strict=False), p.number('resolution_pa', low=0.0, strict=False),
        _flag(h, 'pump_pressure'), _flag(s, 'enabled'), s.number('noise_m', low=0.0, strict=False),
        s.number('resolution_m', low=0.0, strict=False))
    return SensorConfig(where, seed, imu, gnss, hydraulic, merged)


def default_sensors_file() -> Path:
    return config_dir() / 'sensors.yaml'


def load_sensors(path: str | os.PathLike[str] | None = None, *, model: Any = None,
                 overrides: Mapping[str, Any] | None = None) -> SensorConfig:
    """The ``sensors:`` section of a YAML file (None: the packaged ``config/sensors.yaml``), with
    ``overrides`` merged over it (a nested mapping of the same keys)."""
    p = Path(path) if path else default_sensors_file()
    data = read_yaml(p)
    if 'sensors' not in data:
        raise ConfigError(f'{p}: sensors: missing (the file needs a sensors: section)')
    section = data['sensors'] or {}
    if not isinstance(section, Mapping):
        raise ConfigError(f'{p}: sensors: must be a mapping, got {section!r}')
    if overrides:
        section = _merge(_merge(DEFAULT_CONFIG, section, str(p), 'sensors.'), overrides, str(p), 'sensors.')
    return parse_sensors(section, where=str(p), model=model)
