"""The hydraulic circuit: flow continuity, the valve, the supply, reliefs, make-up, power, holding, stability."""
from __future__ import annotations

import copy
import math
from dataclasses import replace

import numpy as np
import pytest

from excavator_dynamics import ConfigError, Simulator, load_model
from excavator_dynamics.dynamics.model_file import load_parameters, parse_model
from excavator_dynamics.hydraulics import HydraulicCircuit, parse_hydraulics, stability_margin
from excavator_dynamics.hydraulics import kernel as hk

BOOM, ARM, BUCKET = 1, 2, 3


@pytest.fixture(scope='module')
def params(model):
    return parse_hydraulics(model.params)


def advance(circuit: HydraulicCircuit, x: np.ndarray, xd: np.ndarray, steps: int, dt: float = 1e-3) -> np.ndarray:
    """The circuit alone, its motion prescribed: `steps` steps; returns the pressures after each (steps, 10)."""
    out = np.empty((steps, hk.NODES))
    for i in range(steps):
        hk.pressure_step(dt, circuit.substeps, circuit.state, x, xd, *circuit.args, circuit.workspace)
        out[i] = circuit.p
    return out


def mid_strokes(params) -> np.ndarray:
    return np.r_[0.0, params.strokes_m[1:].mean(axis=1)]


def valve_flow(params, fn: int, u: float, dp: float, pump: int) -> float:
    """Q = C_d A(u) sqrt(2 dp / rho), the turbulent orifice from `pump` at the spool stroke u (the stroke-to-area
    table read by np.interp)."""
    opening = np.interp(abs(u), *params.area_curve)
    area = params.meter_in_area_m2[fn, pump, 0 if u > 0 else 1]
    return params.discharge_coefficient * opening * area * math.sqrt(2.0 * dp / params.density_kg_m3)


def load_sensed_flow(params, fn: int, u: float, extra_flow: float = 0.0) -> float:
    """The meter-in flow under load sensing, summed over the pumps that feed the function: each orifice at
    the margin less its regulator's droop eps * band, eps = that pump's delivery / its maximum (fixed point);
    `extra_flow` is what each pump delivers besides."""
    total = 0.0
    for pump in range(2):
        q = valve_flow(params, fn, u, params.load_sensing_margin_pa, pump)
        for _ in range(20):
            eps = (q + extra_flow) / params.pump_max_flow_m3_s
            q = valve_flow(params, fn, u, params.load_sensing_margin_pa - eps * params.regulator_band_pa, pump)
        total += q
    return total


def test_packaged_parameters_are_the_20_t_class(params):
    assert params.main_relief_pa == pytest.approx(35e6)
    assert 1.0e9 <= params.bulk_modulus_pa <= 1.4e9
    assert 2 * params.pump_max_flow_m3_s * 60e3 == pytest.approx(429.0)      # two pumps
    # boom: two 120 mm cylinders; arm 140 mm; bucket 120 mm (Cat 320)
    assert params.areas_m2[BOOM, 0] == pytest.approx(2 * math.pi / 4 * 0.120 ** 2)
    assert params.areas_m2[ARM, 0] == pytest.approx(math.pi / 4 * 0.140 ** 2)
    assert params.areas_m2[0, 0] * 26.8e6 == pytest.approx(74e3, rel=0.01)     # swing torque at swing relief
    # the steady swing at 11.2 rpm: the slew ring (Rothe Erde's formula) and the drive's speed losses, 5.4 kN m
    coulomb, _, _, viscous, _ = params.friction[0]
    assert coulomb + viscous * 11.2 * 2 * math.pi / 60 == pytest.approx(5.4e3, rel=0.02)


@pytest.mark.parametrize('fn, sign, pumps', [(BOOM, 1.0, (1, 2)), (BOOM, -1.0, (1,)), (ARM, 1.0, (1, 2)),
                                             (ARM, -1.0, (1, 2)), (BUCKET, 1.0, (1,)), (0, 1.0, (2,))])
def test_each_pump_feeds_its_valve_bank(params, fn, sign, pumps):
    """Full spool into a blocked function: the pumps that feed it that way (boom raise and the arm on both,
    confluence; boom lower and the bucket on pump 1, the swing on pump 2 [Cat320D]) rise to the port's
    pressure + margin (capped at the main relief; the swing's port relief holds its port at 26.8 MPa), the
    other stays at stand-by, tank + margin."""
    circuit = HydraulicCircuit(params)
    circuit.hold(np.zeros(4))
    circuit.u_cmd[fn] = circuit.pilot[fn] = circuit.u[fn] = sign
    advance(circuit, mid_strokes(params), np.zeros(4), 500)
    margin = params.load_sensing_margin_pa
    port = circuit.chamber_pressures_pa[fn, 0 if sign > 0 else 1]
    for k, p in enumerate(circuit.pump_pressures_pa, start=1):
        expected = min(params.main_relief_pa, port + margin) if k in pumps else params.tank_pressure_pa + margin
        assert p == pytest.approx(expected, rel=0.01), f'pump {k}'


def test_pressure_builds_against_a_blocked_cylinder_at_beta_over_v(params):
    circuit = HydraulicCircuit(params)
    circuit.hold(np.zeros(4))
    u = 0.2
    circuit.u_cmd[ARM] = circuit.pilot[ARM] = circuit.u[ARM] = u   # spool already there: no lag in the way
    x = mid_strokes(params)
    p = advance(circuit, x, np.zeros(4), 400)
    t = np.arange(1, 401) * 1e-3
    a = p[:, 2 * ARM]
    window = (a > 8e6) & (a < 18e6)
    assert window.sum() > 20
    slope = np.polyfit(t[window], a[window], 1)[0]
    v_a = params.dead_volumes_m3[ARM, 0] + params.areas_m2[ARM, 0] * (x[ARM] - params.strokes_m[ARM, 0])
    beta = params.bulk_modulus_pa
    # the pump also fills its own line, which rises with p_A: extra delivery V_P dp/dt / beta
    q = load_sensed_flow(params, ARM, u, extra_flow=params.pump_volume_m3 * slope / beta)
    assert slope == pytest.approx(beta / v_a * q, rel=0.01)
    assert np.all(np.diff(a) > 0)                       # monotone build-up, no ringing


@pytest.mark.parametrize('fn, u', [(BUCKET, 0.6), (BUCKET, -0.6), (ARM, -0.5)])
def test_a_spool_step_gives_the_steady_speed_q_over_a(model, params, fn, u):
    # not overrunning: the meter-in orifice at the load-sensing margin sets the flow (an overrunning load
    # is metered out instead). The boom's heavy inertia rings for long on the oil spring (docs/hydraulics.md)
    sim = Simulator(model, actuation='hydraulic')
    spools = np.zeros(4)
    spools[fn] = u
    sim.valve_command(spools)
    sim.step(1000)                                       # pilot stage, spool lag and pressures settled
    speed = sim.snapshot().cylinder_velocities_m_s[fn - 1]
    area = params.areas_m2[fn, 0 if u > 0 else 1]
    expected = math.copysign(load_sensed_flow(params, fn, u) / area, u)
    assert speed == pytest.approx(expected, rel=0.02)


def test_the_boom_rings_about_q_over_a_and_settles(model, params):
    # load sensing leaves the boom's heavy inertia little damping on its oil spring (docs/hydraulics.md)
    sim = Simulator(model, actuation='hydraulic')
    sim.valve_command([0.0, 0.5, 0.0, 0.0])
    lengths, speeds = [], []
    for _ in range(2500):
        sim.step(1)
        snap = sim.snapshot()
        lengths.append(snap.cylinder_lengths_m[0])
        speeds.append(snap.cylinder_velocities_m_s[0])
    lengths, speeds = np.array(lengths), np.array(speeds)
    expected = load_sensed_flow(params, BOOM, 0.5) / params.areas_m2[BOOM, 0]
    assert (lengths[1999] - lengths[999]) / 1.0 == pytest.approx(expected, rel=0.02)   # spool open by 1 s
    early, late = np.ptp(speeds[1000:1500]), np.ptp(speeds[2000:2500])
    assert late < 0.7 * early           # about 1.9 Hz, damping ratio about 0.05 (docs/hydraulics.md)


def test_the_pump_stays_within_its_flow_and_the_engine_power(params):
    circuit = HydraulicCircuit(params)
    circuit.hold(np.zeros(4))
    circuit.u_cmd[BOOM] = circuit.pilot[BOOM] = circuit.u[BOOM] = 1.0   # full spool into a blocked boom, raising:
    delivered = []                                                      # both pumps feed it (confluence)
    for _ in range(300):
        advance(circuit, mid_strokes(params), np.zeros(4), 1)
        f, power = circuit.rates(mid_strokes(params), np.zeros(4))
        delivered.append((*circuit.pump_pressures_pa, power[3]))
    p1, p2, q = np.array(delivered).T
    tank = params.tank_pressure_pa
    assert np.all(q <= 2 * params.pump_max_flow_m3_s * (1 + 1e-12))
    # total-power control: each pump's flow is at most P / (p_1 + p_2), so sum p_k Q_k <= P (pressures gauge)
    assert np.all(q / 2 * (p1 + p2) <= params.pump_max_power_w * (1 + 1e-9))
    limited = q / 2 * (p1 + p2) > 0.999 * params.pump_max_power_w   # the power limit engages on the way up
    assert limited.any() and (p1 + p2)[limited].min() > params.pump_max_power_w / params.pump_max_flow_m3_s * 0.99
    assert np.abs(p1 - p2).max() < 0.02 * p1.max() and p1.min() > tank  # both lines held at the same port


def test_a_spool_within_its_overlap_opens_nothing(model, params):
    sim = Simulator(model, actuation='hydraulic')
    overlap = params.area_curve[0, np.flatnonzero(params.area_curve[1] == 0.0)[-1]]
    sim.valve_command([0.0, 0.0, 0.0, 0.99 * overlap])
    sim.step(500)
    assert abs(sim.snapshot().cylinder_velocities_m_s[2]) < 1e-5
    assert sim.snapshot().pump_flow_m3_s < 1e-6


def test_the_main_relief_caps_a_stalled_cylinder(model, params):
    sim = Simulator(model, actuation='hydraulic')
    sim.valve_command([0.0, 0.0, 0.0, 1.0])             # bucket cylinder out into its end stop
    peak = 0.0
    for _ in range(300):
        sim.step(10)
        peak = max(peak, sim.snapshot().chamber_pressures_pa[BUCKET, 0])
    assert peak <= params.main_relief_pa * 1.005
    assert peak > params.main_relief_pa * 0.98           # it got there: the relief is what stopped it


def test_a_port_relief_caps_an_overrunning_load(params):
    circuit = HydraulicCircuit(params)
    circuit.hold(np.zeros(4))
    xd = np.zeros(4)
    xd[BOOM] = -0.02                                     # driven in against closed spools
    p = advance(circuit, mid_strokes(params), xd, 3000)
    a = p[:, 2 * BOOM]
    relief = params.port_relief_pa[BOOM]
    k = params.relief_gradient_m3_s_pa
    flow = params.areas_m2[BOOM, 0] * 0.02
    assert a.max() <= relief + flow / k * 1.001
    leak = params.port_leakage_m3_s_pa[BOOM] * (a[-1] - params.tank_pressure_pa)
    assert a[-1] == pytest.approx(relief + (flow - leak) / k, rel=1e-4)


def test_the_make_up_valves_feed_at_their_gradient_and_no_chamber_goes_below_vapour(model, params):
    circuit = HydraulicCircuit(params)
    circuit.hold(np.zeros(4))
    tank, crack, k_mu = params.tank_pressure_pa, params.makeup_cracking_pa, params.makeup_gradient_m3_s_pa
    vapour = params.vapour_pressure_pa
    xd = np.zeros(4)
    xd[ARM] = 0.05                          # pulled out against closed spools: the rod side is squeezed, the
    p = advance(circuit, mid_strokes(params), xd, 1000)   # cap side fed by its make-up valve
    cap = p[-1, 2 * ARM]
    q = params.areas_m2[ARM, 0] * xd[ARM]   # by hand: K (p_T - p_crack - p) = A v less the leaks into the chamber
    leaks = (params.port_leakage_m3_s_pa[ARM] * (tank - cap)
             + params.internal_leakage_m3_s_pa[ARM] * (p[-1, 2 * ARM + 1] - cap))
    assert cap == pytest.approx(tank - crack - (q - leaks) / k_mu, abs=2e3)
    assert vapour < cap < tank - crack
    circuit.hold(np.zeros(4))
    xd = np.array([2.0, 0.3, -0.6, 0.3])    # faster than the make-up valves can feed: cavities
    p = advance(circuit, mid_strokes(params), xd, 500)
    assert p.min() >= vapour and np.isclose(p[-1, :8], vapour).sum() == 4
    sim = Simulator(model, actuation='hydraulic')        # the boom let down by its weight, spools wide open
    sim.valve_command([1.0, -1.0, -1.0, 1.0])
    low = np.inf
    for _ in range(150):
        sim.step(10)
        low = min(low, sim.snapshot().chamber_pressures_pa.min())
    assert low >= vapour


@pytest.mark.parametrize('motion', ['arm_in', 'boom_down', 'bucket_dump'])
def test_an_overrunning_load_is_held_at_the_flow_supplied(model, params, motion):
    """Full lever with the weight pulling the same way: the meter-out orifice holds the load, so the cylinder
    moves at the flow the pumps deliver over the inlet area (no regeneration: the outlet's oil goes to tank),
    within 10 %, the inlet side above vapour pressure (with ideal make-up valves the arm ran in at 2.3x)."""
    from excavator_dynamics.hydraulics.parameters import FUNCTION_NAMES
    from excavator_dynamics.sim.cycle_times import checks

    check = checks(model)[motion]           # the service manuals' start poses (sim/cycle_times.py)
    fn, sign, q0 = FUNCTION_NAMES.index(check.function), check.lever, check.pose.copy()
    if motion == 'bucket_dump':
        q0[1:3] = 0.6, checks(model)['arm_out'].pose[2]   # boom up, the arm curled in: the bucket's weight dumps it
    sim = Simulator(model, actuation='hydraulic', initial_joint_positions=q0)
    spools = np.zeros(4)
    spools[fn] = sign
    sim.valve_command(spools)
    inlet, outlet = (0, 1) if sign > 0 else (1, 0)
    sim.step(500)                                   # the pilot stage and the spool open (~0.3 s)
    s0, flows, overrun, low = sim.snapshot().cylinder_lengths_m[fn - 1], [], [], np.inf
    for _ in range(40):
        sim.step(10)
        snap = sim.snapshot()
        flows.append(snap.pump_flow_m3_s)
        p = snap.chamber_pressures_pa[fn]
        overrun.append(p[outlet] * params.areas_m2[fn, outlet] > p[inlet] * params.areas_m2[fn, inlet])
        low = min(low, p[inlet])
    speed = abs(snap.cylinder_lengths_m[fn - 1] - s0) / 0.4
    supplied = np.mean(flows) / params.areas_m2[fn, inlet]
    print(f'{motion}: {speed:.3f} m/s, supplied {supplied:.3f} m/s, overrunning {np.mean(overrun):.0%} of the '
          f'window, inlet >= {low / 1e6:.2f} MPa')
    assert np.mean(overrun) > 0.9                   # the weight drives it: the outlet side carries the load
    assert speed == pytest.approx(supplied, rel=0.10)
    assert low > params.vapour_pressure_pa


@pytest.mark.parametrize('fn, sign', [(BOOM, 1.0), (BOOM, -1.0), (ARM, 1.0), (ARM, -1.0),
                                      (BUCKET, 1.0), (BUCKET, -1.0)])
def test_a_full_lever_start_does_not_slam_the_relief(model, params, fn, sign):
    """From the ready-to-dig pose, a lever thrown to its end: the pilot stage and the spool's lag open the
    valve over ~0.3 s, so the chambers stay below 90 % of the main relief (a spool that followed the lever
    at once drove boom-down, arm-out and dump to 34.8-35 MPa within 50 ms)."""
    sim = Simulator(model, actuation='hydraulic')
    spools = np.zeros(4)
    spools[fn] = sign
    sim.valve_command(spools)
    peak = 0.0
    for _ in range(60):
        sim.step(10)
        peak = max(peak, sim.snapshot().chamber_pressures_pa[fn].max())
    assert peak < 0.9 * params.main_relief_pa


def test_power_balance(params):
    rng = np.random.default_rng(7)
    circuit = HydraulicCircuit(params)
    for trial in range(200):
        circuit.p[:] = rng.uniform(params.tank_pressure_pa, 38e6, hk.NODES)
        if trial % 4 == 0:                                              # a make-up valve at work ...
            circuit.p[rng.integers(0, 8)] = rng.uniform(params.vapour_pressure_pa, params.tank_pressure_pa)
        if trial % 4 == 1:                                              # ... a chamber cavitating
            circuit.p[rng.integers(0, 8)] = params.vapour_pressure_pa
        circuit.u[:] = rng.uniform(-1.0, 1.0, 4)
        x = mid_strokes(params) + rng.uniform(-0.3, 0.3, 4)
        xd = rng.uniform(-0.4, 0.4, 4)
        b = circuit.power_balance(x, xd)
        terms = np.abs([b.pump_w, b.mechanical_w, b.throttling_w, b.compression_w])
        assert b.throttling_w >= 0.0
        assert b.pump_w == pytest.approx(b.mechanical_w + b.throttling_w + b.compression_w,
                                         abs=1e-6 * terms.max())


def test_neutral_spools_hold_a_loaded_boom_with_only_leakage_drift(params):
    model = load_model().with_payload(1500.0, np.array([0.0, 0.5, -0.2]))
    sim = Simulator(model, actuation='hydraulic')
    sim.step(2000)
    s0 = sim.snapshot()
    span_s = 10.0
    sim.step(round(span_s * 1000))
    s1 = sim.snapshot()
    tank, beta = params.tank_pressure_pa, params.bulk_modulus_pa
    # each loaded chamber empties through the spool's clearance and across the piston; its oil's
    # compression as the load shifts is the only other volume (continuity, trapezoid over the span)
    for c, fn in enumerate((BOOM, ARM, BUCKET)):
        ends = []
        for snap in (s0, s1):
            p = snap.chamber_pressures_pa[fn]
            side = 0 if p[0] > p[1] else 1
            leak = (params.port_leakage_m3_s_pa[fn] * (p[side] - tank)
                    + params.internal_leakage_m3_s_pa[fn] * (p[side] - p[1 - side]))
            stroke = snap.cylinder_lengths_m[c] - params.strokes_m[fn, 0] if side == 0 else \
                params.strokes_m[fn, 1] - snap.cylinder_lengths_m[c]
            volume = params.dead_volumes_m3[fn, side] + params.areas_m2[fn, side] * stroke
            ends.append((side, leak, volume, p[side]))
        side = ends[0][0]
        assert ends[1][0] == side
        out = (0.5 * (ends[0][1] + ends[1][1]) * span_s
               + 0.5 * (ends[0][2] + ends[1][2]) * (ends[1][3] - ends[0][3]) / beta)
        expected = out / params.areas_m2[fn, side] * (-1.0 if side == 0 else 1.0)
        moved = s1.cylinder_lengths_m[c] - s0.cylinder_lengths_m[c]
        assert moved == pytest.approx(expected, rel=0.02)
    assert s1.chamber_pressures_pa[BOOM, 0] > 5e6            # the boom hangs on its cap side
    boom_drift_mm_min = (s1.cylinder_lengths_m[0] - s0.cylinder_lengths_m[0]) / span_s * 60e3
    assert -1.0 < boom_drift_mm_min < 0.0                    # sinking, under 1 mm/min
    assert np.abs(s1.joint_velocities_rad_s).max() < 1e-4


def test_stable_at_1_khz_with_the_smallest_volumes(model, params):
    small = replace(params, dead_volumes_m3=np.full((4, 2), 1e-4))        # 0.1 L: a 2 m, 8 mm hose
    margin = stability_margin(model, small, model.state_from_joints())
    assert margin['spring_margin'] > 1.0 and margin['friction_margin'] > 1.0
    sim = Simulator(model, actuation='hydraulic', hydraulics=small)
    sim.valve_command([1.0, 1.0, -1.0, 1.0])
    sim.step(300)
    sim.valve_command(np.zeros(4))                        # slammed shut while moving: pressure peaks, ringing
    sim.step(300)
    late = []
    for _ in range(20):
        sim.step(50)
        late.append(np.abs(sim.qd).max())
    assert sim.is_finite()
    assert sim.hydraulics.p.max() <= params.port_relief_pa.max() * 1.1
    # decaying, not growing: the ringing's last 250 ms below a quarter of its first (measured 0.15 of it)
    assert max(late[-5:]) < 0.25 * max(late[:5]), late


def test_volumes_too_small_for_the_step_are_refused(model, params):
    tiny = replace(params, dead_volumes_m3=np.full((4, 2), 1e-5))
    with pytest.raises(ConfigError, match='hydraulics: unstable at 1000 Hz'):
        Simulator(model, actuation='hydraulic', hydraulics=tiny)
    Simulator(model, actuation='hydraulic', hydraulics=tiny, rate_hz=5000.0)   # a finer step holds them


def test_the_soil_loads_the_bucket_cylinder(params):
    from excavator_dynamics.soil import load_soil

    model = load_model()
    tip_z = model.bucket_tip(model.state_from_joints(), np.zeros(4))[0][2]
    cap = {}
    for name, soil in (('air', None), ('soil', load_soil(model, overrides={'terrain': {'height_m': tip_z + 0.5}}))):
        sim = Simulator(model, actuation='hydraulic', soil=soil)
        sim.valve_command([0.0, 0.0, 0.0, 0.6])          # curl through the ground
        sim.step(600)
        snap = sim.snapshot()
        assert sim.is_finite()
        cap[name] = snap.chamber_pressures_pa[BUCKET, 0]
        if soil is not None:
            assert snap.payload_mass_kg > 0.0 and np.linalg.norm(snap.tip_force_world_n) > 1e3
    assert cap['soil'] > cap['air'] + 2e6


def test_bad_valve_commands_are_rejected(model):
    sim = Simulator(model, actuation='hydraulic')
    with pytest.raises(ValueError, match='needs 4 spool positions'):
        sim.valve_command([0.0, 0.1])
    with pytest.raises(ValueError, match='bad: arm = nan'):
        sim.valve_command([0.0, 0.0, float('nan'), 0.0])
    with pytest.raises(ValueError, match=r'in \[-1, 1\]; bad: bucket = 1.5'):
        sim.valve_command([0.0, 0.0, 0.0, 1.5])
    with pytest.raises(ValueError, match='use valve_command|valve_command\\(\\)'):
        sim.command(cylinder_forces_n=np.zeros(3))
    with pytest.raises(ValueError, match='force-driven'):
        Simulator(model).valve_command(np.zeros(4))
    with pytest.raises(ValueError, match='actuation must be one of force, hydraulic'):
        Simulator(model, actuation='pneumatic')


@pytest.mark.parametrize('path, value, message', [
    (('cylinders', 'arm', 'rod_mm'), 150.0, 'hydraulics.cylinders.arm.rod_mm: must be < bore_mm'),
    (('oil', 'bulk_modulus_pa'), -1.0, 'hydraulics.oil.bulk_modulus_pa: must be > 0'),
    (('supply', 'main_relief_pa'), 1.0e6, 'hydraulics.supply.main_relief_pa: must be >'),
    (('valve', 'area_curve', 'area'), [0.0, 0.2, 0.1, 0.5, 1.0], 'hydraulics.valve.area_curve.area: must rise'),
    (('oil', 'vapour_pressure_pa'), -2.0e5, 'hydraulics.oil.vapour_pressure_pa: must be > -101325'),
    (('cylinders', 'arm', 'meter_in_area_mm2', 'pump_2'), [100.0], 'arm.meter_in_area_mm2.pump_2: must have shape'),
    (('cylinders', 'boom', 'meter_out_area_mm2'), [-1.0, 140.0], 'boom.meter_out_area_mm2: must be >= 0'),
    (('supply', 'makeup_cracking_pa'), 5.0e5, 'hydraulics.supply.makeup_cracking_pa: must leave'),
    (('cylinders', 'boom', 'friction', 'static_n'), 10.0, 'friction.static_n: must be >= coulomb_n'),
    (('slew_motor', 'port_relief_pa'), 'high', 'hydraulics.slew_motor.port_relief_pa: must be a finite number'),
    (('cylinders', 'bucket', 'dead_volume_a_m3'), None, 'hydraulics.cylinders.bucket.dead_volume_a_m3: missing'),
])
def test_bad_hydraulic_parameters_name_the_field(path, value, message):
    base = load_parameters()
    raw = copy.deepcopy(base.raw)
    node = raw['hydraulics']
    for key in path[:-1]:
        node = node[key]
    if value is None:
        del node[path[-1]]
    else:
        node[path[-1]] = value
    with pytest.raises(ConfigError, match=message.replace('(', r'\(')) as err:
        parse_hydraulics(parse_model(raw, 'bad.yaml'))
    assert str(err.value).startswith('bad.yaml: ')


def test_hydraulic_steps_are_deterministic_and_the_snapshot_carries_the_circuit(model):
    a, b = Simulator(model, actuation='hydraulic'), Simulator(model, actuation='hydraulic')
    for sim in (a, b):
        sim.valve_command([0.3, 0.5, -0.4, 0.6])
    a.step(300)
    for _ in range(300):
        b.step()
    assert np.array_equal(a.q, b.q) and np.array_equal(a.hydraulics.state, b.hydraulics.state)
    s = a.snapshot()
    assert s.chamber_pressures_pa.shape == (4, 2) and s.pump_pressure_pa > s.chamber_pressures_pa.max()
    # the pilot stage and the spool's lag in series: a unit step gives 1 - (tp e^(-t/tp) - ts e^(-t/ts)) / (tp - ts)
    tp, ts = a.hydraulics.params.pilot_time_constant_s, a.hydraulics.params.spool_time_constant_s
    step = 1 - (tp * math.exp(-0.3 / tp) - ts * math.exp(-0.3 / ts)) / (tp - ts)
    assert s.pump_flow_m3_s > 0.0 and s.spool_positions[1] == pytest.approx(0.5 * step, rel=1e-12)
    a.reset()
    assert np.array_equal(a.q, a.initial_q) and not np.any(a.hydraulics.u)
    force = Simulator(model).snapshot()
    assert not np.any(force.chamber_pressures_pa) and force.pump_flow_m3_s == 0.0


def test_the_digging_cycle_runs_through_the_valves(tmp_path):
    from excavator_dynamics import bag
    from excavator_dynamics.recording.runs import simulate
    from excavator_dynamics.sim.control import digging_cycle_reference

    out = simulate('digging_cycle_hydraulic', tmp_path / 'hyd.mcap', progress=False)
    rec = bag.load(out)
    assert rec.time_s[-1] == pytest.approx(4.0) and rec.info['actuation'] == 'hydraulic'
    q_ref = np.array([digging_cycle_reference()(t)[0] for t in rec.time_s])
    err = np.abs(rec.q - q_ref)
    assert err[:, 1].max() < 0.005 and err[:, 2].max() < 0.02       # boom and arm held, within mm
    assert err[-1, 3] < 0.02                                          # the bucket catches up at the end
    assert err[:, 3].max() > 0.05     # on the way it falls behind: the paper's curl is faster than the valve allows
    # the circuit's topics and the spools are recorded: the run replays exactly
    assert rec.cylinder_pressures_pa.shape == (len(rec), 8) and rec.pump_pressure_pa.shape == (len(rec),)
    print('peak chamber pressure (MPa):', rec.cylinder_pressures_pa.max() / 1e6)
    assert 5e6 < rec.cylinder_pressures_pa.max() < 35e6
    assert len(rec.applied_valve_step) == len(rec.commands['valve_commands'].values) == 4000 // 4
    np.testing.assert_array_equal(rec.applied_spools, rec.commands['valve_commands'].values)   # one order
    result = bag.replay(out)
    assert max(result.deviation.values()) == 0.0, str(result)


def test_the_1_khz_step_follows_a_stiff_reference_integration(model, params):
    """The same equations (HydraulicCircuit.rates, the model's forward dynamics) by scipy's Radau to 1e-7."""
    from scipy.integrate import solve_ivp

    from excavator_dynamics.conventions import JOINT_AXES

    spools = np.array([0.0, 0.0, -0.5, 0.6])
    sim = Simulator(model, actuation='hydraulic')
    ref = HydraulicCircuit(params)
    ref.state[:] = sim.hydraulics.state
    m = model.params
    tau, tau_pilot = params.spool_time_constant_s, params.pilot_time_constant_s

    def rhs(t, y):
        q, qd = y[:4], y[4:8]
        ref.p[:], ref.u[:] = y[8:18], y[18:22]
        x, xd = hk.strokes_and_speeds(q, qd, m.anchors_m, m.links_m, m.linkage_branch, m.ell_m, JOINT_AXES)
        dp = ref.rates(x, xd)[0]
        act = ref.forces(xd)
        return np.r_[qd, model.actuator_accelerations(q, qd, act[0], act[1:], np.zeros(3)), dp,
                     (y[22:26] - y[18:22]) / tau, (spools - y[22:26]) / tau_pilot]

    y0 = np.r_[sim.q, sim.qd, sim.hydraulics.p, sim.hydraulics.u, sim.hydraulics.pilot]
    sol = solve_ivp(rhs, (0.0, 0.3), y0, method='Radau', rtol=1e-7,
                    atol=np.r_[np.full(8, 1e-9), np.full(10, 10.0), np.full(8, 1e-9)])
    assert sol.success
    sim.valve_command(spools)
    sim.step(300)
    lengths = model.cylinder_lengths(sim.q) - model.cylinder_lengths(sol.y[:4, -1])
    assert np.abs(lengths).max() < 1e-3                                       # m, over 0.1 m of motion
    assert np.abs(sim.hydraulics.p - sol.y[8:18, -1]).max() < 0.05e6         # Pa


def test_a_scenario_names_a_bad_actuation(tmp_path):
    from excavator_dynamics.sim.scenarios import ScenarioError, load_scenarios

    path = tmp_path / 'scenarios.yaml'
    path.write_text('scenarios:\n  s:\n    duration_s: 1.0\n    actuation: pneumatic\n'
                    '    reference_rad: {slew: [0.0], boom: [0.0], arm: [0.5], bucket: [0.0]}\n')
    with pytest.raises(ScenarioError, match=r'scenarios\.s\.actuation: must be one of force, hydraulic'):
        load_scenarios(path)


def test_the_snapshot_forces_are_the_pressures_on_the_areas_less_friction(model, params):
    sim = Simulator(model, actuation='hydraulic')
    sim.valve_command([0.5, 0.4, -0.4, 0.6])
    sim.step(250)
    before = sim.snapshot()
    sim.step(1)        # the step's forces: the pressures updated at its start, friction at its start speeds
    p = sim.hydraulics.chamber_pressures_pa
    snap = sim.snapshot()
    fr = params.friction
    speed = np.r_[before.joint_velocities_rad_s[0], before.cylinder_velocities_m_s]
    stribeck = fr[:, 0] + (fr[:, 1] - fr[:, 0]) * np.exp(-(speed / fr[:, 2]) ** 2)
    friction = stribeck * np.tanh(speed / fr[:, 4]) + fr[:, 3] * speed
    expected = p[:, 0] * params.areas_m2[:, 0] - p[:, 1] * params.areas_m2[:, 1] - friction
    np.testing.assert_allclose(snap.cylinder_forces_n, expected[1:], rtol=1e-12, atol=1e-6)
    assert snap.joint_efforts[0] == pytest.approx(expected[0], rel=1e-12)
