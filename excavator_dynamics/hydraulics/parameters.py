"""The ``hydraulics:`` section of the model file, validated into :class:`HydraulicParameters`.

A bad field fails with one :class:`~excavator_dynamics.config.ConfigError` naming the file and the field,
e.g. ``config/excavator.yaml: hydraulics.cylinders.arm.rod_mm: must be < bore_mm (140), got 150.0``.
Units are in the field names; the sources of the packaged values are beside them in the YAML file.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..config import Fields
from ..conventions import CYLINDER_JOINTS, FloatArray
from ..dynamics.model_file import ModelParameters
from .kernel import CURVE_POINTS

#: The valve's functions in the order of the spool commands: the slew motor, then the three cylinders.
FUNCTION_NAMES = ('slew', 'boom', 'arm', 'bucket')


@dataclass(frozen=True)
class HydraulicParameters:
    """The circuit in SI units. Per function f (slew, boom, arm, bucket): chamber a is the side that turns
    the joint positive for the slew and the cap (piston) side for a cylinder; chamber b the other."""

    source: str
    bulk_modulus_pa: float
    density_kg_m3: float
    transition_pressure_pa: float        # the orifice law's smooth square root below about this Δp
    vapour_pressure_pa: float            # gauge: the lowest a chamber goes (it cavitates there)
    tank_pressure_pa: float
    makeup_cracking_pa: float            # a make-up valve opens this far below tank pressure ...
    makeup_gradient_m3_s_pa: float       # ... and passes this much more per Pa below that
    pump_max_flow_m3_s: float            # each of the two pumps
    pump_max_power_w: float              # both together: Q_k <= P / (p_1 + p_2) (total-power control)
    load_sensing_margin_pa: float
    regulator_band_pa: float
    pump_volume_m3: float
    main_relief_pa: float
    relief_gradient_m3_s_pa: float
    discharge_coefficient: float
    spool_time_constant_s: float         # the main spool's own lag behind its pilot pressure
    pilot_time_constant_s: float         # the pilot stage's lag behind the lever (the soft start)
    area_curve: FloatArray               # (2, n): spool stroke |u| -> fraction of the full-spool areas open
    areas_m2: FloatArray                 # (4, 2): a, b; the slew's: motor displacement x gear ratio (m^3/rad)
    swept: FloatArray                    # (4,) 1 for a cylinder (volumes follow the stroke), 0 for the motor
    dead_volumes_m3: FloatArray          # (4, 2): hoses, valve ports and the cylinder's end volumes
    strokes_m: FloatArray                # (4, 2): cylinder lengths at the end stops (the model file's)
    meter_in_area_m2: FloatArray         # (4, 2, 2) function, pump 1 / 2, P -> a (u > 0) / P -> b (u < 0);
                                         # spool fully open; 0: that pump does not feed it that way
    meter_out_area_m2: FloatArray        # (4, 2) a -> T (u < 0), b -> T (u > 0), spool fully open
    port_relief_pa: FloatArray           # (4,)
    port_leakage_m3_s_pa: FloatArray     # (4,) each closed work port to tank (spool clearance)
    internal_leakage_m3_s_pa: FloatArray  # (4,) a <-> b across the piston (motor: across the rotating group)
    friction: FloatArray                 # (4, 5): coulomb, static, stribeck speed, viscous, smoothing speed
    pressure_substeps: int


def _positive(f: Fields, key: str, *, high: float | None = None) -> float:
    return f.number(key, low=0.0, high=high)


def _friction(f: Fields, torque: bool) -> FloatArray:
    """Coulomb, static (Stribeck peak), Stribeck speed, viscous, smoothing speed; N and m/s, or N m and rad/s."""
    force, viscous, speed = ('nm', 'nm_s_rad', 'rad_s') if torque else ('n', 'n_s_m', 'm_s')
    coulomb = f.number(f'coulomb_{force}', low=0.0, strict=False)
    static = f.number(f'static_{force}', low=0.0, strict=False)
    if static < coulomb:
        raise f.fail(f'static_{force}', f'must be >= coulomb_{force} ({coulomb:g}), got {static:g}')
    return np.array([coulomb, static, _positive(f, f'stribeck_speed_{speed}'),
                     f.number(f'viscous_{viscous}', low=0.0, strict=False), _positive(f, f'smoothing_speed_{speed}')])


def _areas(f: Fields, key: str, shape: tuple[int, ...]) -> FloatArray:
    """Valve areas in mm^2 (>= 0) as m^2."""
    arr = f.vector(key, shape)
    if np.any(arr < 0.0):
        raise f.fail(key, f'must be >= 0, got {arr.tolist()}')
    return arr * 1e-6  # type: ignore[no-any-return]  # numpy's stubs: Any


def _area_curve(f: Fields) -> FloatArray:
    """The spool's stroke-to-area table (2, n): strokes rising from 0 to 1, areas from 0 to 1, never falling."""
    c = f.sub('area_curve')
    raw = c.raw('stroke')
    n = len(raw) if isinstance(raw, list) else 0
    if not 2 <= n <= CURVE_POINTS:
        raise c.fail('stroke', f'needs 2 to {CURVE_POINTS} points, got {raw!r}')
    stroke, area = c.vector('stroke', (n,)), c.vector('area', (n,))
    if stroke[0] != 0.0 or stroke[-1] != 1.0 or np.any(np.diff(stroke) <= 0.0):
        raise c.fail('stroke', f'must rise from 0 to 1, got {stroke.tolist()}')
    if area[0] != 0.0 or area[-1] != 1.0 or np.any(np.diff(area) < 0.0):
        raise c.fail('area', f'must rise (or stay) from 0 to 1, got {area.tolist()}')
    return np.array([stroke, area])


def _valve_port(f: Fields, row: int, out: dict[str, FloatArray]) -> None:
    feeds = f.sub('meter_in_area_mm2')
    out['meter_in'][row] = [_areas(feeds, f'pump_{k + 1}', (2,)) for k in range(2)]
    if not np.any(out['meter_in'][row]):
        raise feeds.fail('pump_1', 'no pump feeds this function (every meter-in area is 0)')
    out['meter_out'][row] = _areas(f, 'meter_out_area_mm2', (2,))
    out['relief'][row] = _positive(f, 'port_relief_pa')
    out['port_leak'][row] = f.number('port_leakage_m3_s_pa', low=0.0, strict=False)
    out['internal_leak'][row] = f.number('internal_leakage_m3_s_pa', low=0.0, strict=False)


def parse_hydraulics(model: ModelParameters) -> HydraulicParameters:
    """Validate the ``hydraulics:`` section of a model file (its strokes come from ``cylinders.stroke_m``).

    Raises:
        ConfigError: a missing or bad field, named with its dotted path.
    """
    h = Fields(model.raw, model.source).sub('hydraulics')
    oil, supply, valve = h.sub('oil'), h.sub('supply'), h.sub('valve')
    rows: dict[str, FloatArray] = {k: np.zeros(4) for k in ('relief', 'port_leak', 'internal_leak')}
    rows['meter_in'], rows['meter_out'] = np.zeros((4, 2, 2)), np.zeros((4, 2))
    areas, dead, strokes, friction = np.zeros((4, 2)), np.zeros((4, 2)), np.zeros((4, 2)), np.zeros((4, 5))
    swept = np.array([0.0, 1.0, 1.0, 1.0])
    slew = h.sub('slew_motor')
    displacement = _positive(slew, 'displacement_cm3_rev') * 1e-6 / (2.0 * math.pi)
    areas[0] = displacement * _positive(slew, 'gear_ratio')
    dead[0] = [_positive(slew, 'volume_a_m3'), _positive(slew, 'volume_b_m3')]
    friction[0] = _friction(slew.sub('friction'), torque=True)
    _valve_port(slew, 0, rows)
    cylinders = h.sub('cylinders')
    for c, name in enumerate(CYLINDER_JOINTS):
        f = cylinders.sub(name)
        count = f.number('count', low=0.0)
        if count != int(count):
            raise f.fail('count', f'must be a whole number, got {count}')
        bore = _positive(f, 'bore_mm')
        rod = _positive(f, 'rod_mm')
        if rod >= bore:
            raise f.fail('rod_mm', f'must be < bore_mm ({bore:g}), got {rod:g}')
        cap = count * math.pi / 4.0 * (bore * 1e-3) ** 2
        areas[c + 1] = [cap, cap - count * math.pi / 4.0 * (rod * 1e-3) ** 2]
        dead[c + 1] = [_positive(f, 'dead_volume_a_m3'), _positive(f, 'dead_volume_b_m3')]
        strokes[c + 1] = model.stroke_m[c]
        friction[c + 1] = _friction(f.sub('friction'), torque=False)
        _valve_port(f, c + 1, rows)
    tank = supply.number('tank_pressure_pa', low=0.0, strict=False)
    vapour = oil.number('vapour_pressure_pa', low=-1.01325e5, high=0.0)
    cracking = supply.number('makeup_cracking_pa', low=0.0, strict=False)
    if tank - cracking <= vapour:
        raise supply.fail('makeup_cracking_pa', f'must leave the make-up valves open above the vapour pressure '
                                                f'(tank_pressure_pa - this > {vapour:g}), got {cracking:g}')
    margin = _positive(supply, 'load_sensing_margin_pa')
    main = supply.number('main_relief_pa', low=tank + margin)
    for f_name, row in zip(FUNCTION_NAMES, range(4)):
        if rows['relief'][row] <= tank:
            where = h.sub('slew_motor') if row == 0 else cylinders.sub(f_name)
            raise where.fail('port_relief_pa', f'must be > supply.tank_pressure_pa ({tank:g}), '
                                               f'got {rows["relief"][row]:g}')
    substeps = h.number('pressure_substeps', low=0.0, high=64)
    if substeps != int(substeps):
        raise h.fail('pressure_substeps', f'must be a whole number, got {substeps}')
    return HydraulicParameters(
        source=model.source,
        bulk_modulus_pa=_positive(oil, 'bulk_modulus_pa'),
        density_kg_m3=_positive(oil, 'density_kg_m3'),
        transition_pressure_pa=_positive(oil, 'transition_pressure_pa'),
        vapour_pressure_pa=vapour,
        tank_pressure_pa=tank,
        makeup_cracking_pa=cracking,
        makeup_gradient_m3_s_pa=_positive(supply, 'makeup_gradient_m3_s_pa'),
        pump_max_flow_m3_s=_positive(supply, 'pump_max_flow_m3_s'),
        pump_max_power_w=_positive(supply, 'pump_max_power_w'),
        load_sensing_margin_pa=margin,
        regulator_band_pa=_positive(supply, 'regulator_band_pa'),
        pump_volume_m3=_positive(supply, 'pump_volume_m3'),
        main_relief_pa=main,
        relief_gradient_m3_s_pa=_positive(supply, 'relief_gradient_m3_s_pa'),
        discharge_coefficient=_positive(valve, 'discharge_coefficient', high=1.0),
        spool_time_constant_s=_positive(valve, 'spool_time_constant_s'),
        pilot_time_constant_s=_positive(valve, 'pilot_time_constant_s'),
        area_curve=_area_curve(valve),
        areas_m2=areas, swept=swept, dead_volumes_m3=dead, strokes_m=strokes,
        meter_in_area_m2=rows['meter_in'], meter_out_area_m2=rows['meter_out'],
        port_relief_pa=rows['relief'], port_leakage_m3_s_pa=rows['port_leak'],
        internal_leakage_m3_s_pa=rows['internal_leak'], friction=friction,
        pressure_substeps=int(substeps),
    )
