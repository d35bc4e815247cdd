"""The bucket stalls (issue 20): the digging resistance as a set-valued force, through the Simulator, in both
actuations, against a hand calculation of the bucket cylinder at relief; and the soil never gives energy."""
from __future__ import annotations

import numpy as np
import pytest

from excavator_dynamics.hydraulics import parse_hydraulics
from excavator_dynamics.sim import paper
from excavator_dynamics.sim.simulator import Simulator
from excavator_dynamics.soil import load_soil
from excavator_dynamics.soil.stall import REDO_M_S

DEPTH_M = 0.5          # K this far below a flat surface
POSE_T_S = 1.3         # the paper's curl at 1.3 s: the README's digging table's pose
DT_S = 1e-3            # the Simulator's step


def curl_state(model):
    """The pose, K, A_-1,4 and the direction K moves in when the bucket curls alone (q4 decreasing)."""
    q = paper.trajectory(POSE_T_S)[0]
    pos, _, rot = model.bucket_tip(q, np.zeros(4))
    tangent = -model.tip_jacobian(q)[:, 3]
    return q, pos, rot, tangent / np.linalg.norm(tangent)


def relief_curl_force_n(model, q) -> float:
    """Hand calculation: the tangential force at K that the bucket cylinder at the main relief (cap side, rod
    side at tank) and the bucket's weight exert about O4, (-(F ds/dq4) + Q_g4) / |O4 K| (eqs. (13), (33)),
    Q_g4 = -dV/dq4 of the bucket's weight, by central differences of the potential energy."""
    hp = parse_hydraulics(model.params)
    a_cap, a_rod = hp.areas_m2[3]
    push = hp.main_relief_pa * a_cap - hp.tank_pressure_pa * a_rod
    ds = model.cylinder_jacobian(q)[2, 3]
    assert ds < 0.0                                             # extending the cylinder curls (q4 decreasing)
    e = np.array([0.0, 0.0, 0.0, 1e-6])
    q_g4 = -(model.energy(q + e, np.zeros(4)).gravity_j - model.energy(q - e, np.zeros(4)).gravity_j) / 2e-6
    radius = np.linalg.norm(model.bucket_tip(q, np.zeros(4))[0] - model.body_poses(q)[4].origin_m)
    return (-push * ds - q_g4) / radius


def soil_at(model, resistance_n: float, **overrides):
    """Clay whose resistance to the curl at DEPTH_M is `resistance_n` (its cohesion solved for: F_w is affine in
    it), with the surface DEPTH_M above K."""
    q, pos, rot, tangent = curl_state(model)

    def build(cohesion_pa: float):
        return load_soil(model, overrides={'preset': 'clay', 'parameters': {'cohesion_pa': cohesion_pa},
                                           'terrain': {'height_m': float(pos[2] + DEPTH_M)}, **overrides})

    f0, f1 = (np.linalg.norm(build(c).resistance_force_n(0.0, pos, tangent, rot)) for c in (0.0, 1e5))
    soil = build((resistance_n - f0) / (f1 - f0) * 1e5)
    assert np.linalg.norm(soil.resistance_force_n(0.0, pos, tangent, rot)) == pytest.approx(resistance_n, rel=1e-9)
    return soil


@pytest.mark.parametrize('ratio, stalls', [(1.1, True), (0.9, False)])
def test_hydraulic_curl_stalls_at_relief_exactly_when_the_hand_calculation_says(model, ratio, stalls):
    """Full curl lever, boom and arm on closed spools, K 0.5 m deep. Resistance 10 % above what the bucket
    cylinder can push at the main relief: the bucket stops (tip <= 1 mm/s once settled), the cap side rises to
    relief, and the soil's force is exactly what holds the cylinder's push (virtual work on q4). 10 % below:
    it keeps curling, against the full resistance."""
    q, pos, rot, tangent = curl_state(model)
    limit = relief_curl_force_n(model, q)
    soil = soil_at(model, ratio * limit, cutting=False)
    sim = Simulator(model, soil=soil, actuation='hydraulic', initial_joint_positions=q)
    sim.valve_command(np.array([0.0, 0.0, 0.0, 1.0]))
    relief = sim.hydraulics.params.main_relief_pa
    speeds = []
    cosines = []                                   # -F.V / |F||V| of each sliding step in the soil
    for _ in range(1500):
        sim.step()
        tip_v = sim.model.bucket_tip(sim.q, sim.qd)[1]
        speeds.append(np.linalg.norm(tip_v))
        f = soil.tip_force_world_n
        if not soil.tip_stuck and np.linalg.norm(f) > 0.0 and speeds[-1] > 1e-3:
            cosines.append(-(f @ tip_v) / np.linalg.norm(f) / speeds[-1])
    snap = sim.snapshot()
    force = soil.tip_force_world_n
    if stalls:
        assert max(speeds[-500:]) <= 1e-3 and soil.tip_stuck
        assert np.linalg.norm(sim.model.bucket_tip(sim.q, sim.qd)[0] - pos) < 0.01
        assert snap.chamber_pressures_pa[3, 0] >= 0.98 * relief           # the cap side at relief
        # the soil holds what the cylinder and the bucket's weight push on q4, and no more than it can
        generalized = sim.model.generalized_actuator_forces(sim.q, sim.slew_torque_nm, sim.cylinder_forces_n)
        jk = sim.model.tip_jacobian(sim.q)
        e = np.array([0.0, 0.0, 0.0, 1e-6])
        q_g4 = -(sim.model.energy(sim.q + e, np.zeros(4)).gravity_j
                 - sim.model.energy(sim.q - e, np.zeros(4)).gravity_j) / 2e-6
        assert jk[:, 3] @ force == pytest.approx(-(generalized[3] + q_g4), rel=0.01)
        assert np.linalg.norm(force) <= ratio * limit * (1 + 1e-9)
    else:
        assert min(speeds[-500:]) > 0.05 and not soil.tip_stuck
        assert sim.q[3] < q[3] - 0.3                                       # curled on, out of the soil
        assert len(cosines) > 300                                          # sliding in it for 0.3 s and more
        np.testing.assert_allclose(cosines, np.cos(model.params.delta_rad), atol=0.01)   # against F_w, δ off -V_K


def stall_command(model, sim, q, limit: float) -> tuple[float, np.ndarray]:
    """The bucket cylinder at its relief force, the boom and arm cylinders at the forces that hold the pose
    against gravity and the soil's holding force at stall, F0 = -limit t^ (eqs. (13), (17), (33)): with
    the boom's and the arm's forces of the pose without the soil the stuck K's force would turn the machine
    about K, which is no test of the bucket's stall (and no cylinder on a closed spool allows)."""
    hp = parse_hydraulics(model.params)
    push = hp.main_relief_pa * hp.areas_m2[3, 0] - hp.tank_pressure_pa * hp.areas_m2[3, 1]
    slew, hold = sim.holding_command()
    jk, ds = model.tip_jacobian(q), model.cylinder_jacobian(q)
    f0 = -limit * curl_state(model)[3]
    return slew, np.r_[hold[0] - jk[:, 1] @ f0 / ds[0, 1], hold[1] - jk[:, 2] @ f0 / ds[1, 2], push]


@pytest.mark.parametrize('ratio, stalls', [(1.1, True), (0.9, False)])
def test_force_driven_curl_sticks_below_the_resistance_and_slides_above(model, ratio, stalls):
    """The same with cylinder forces (:func:`stall_command`): resistance 10 % above the hand calculation the
    tip sticks from the first step and the soil holds exactly F0, |F0| the hand calculation's; 10 % below
    it slides."""
    q, pos, rot, tangent = curl_state(model)
    limit = relief_curl_force_n(model, q)
    soil = soil_at(model, ratio * limit, cutting=False)
    sim = Simulator(model, soil=soil, initial_joint_positions=q)
    slew, forces = stall_command(model, sim, q, limit)
    sim.command(slew_torque_nm=slew, cylinder_forces_n=forces)
    speeds = []
    for _ in range(300):
        sim.step()
        speeds.append(np.linalg.norm(sim.model.bucket_tip(sim.q, sim.qd)[1]))
    if stalls:
        assert max(speeds) <= 1e-6 and soil.tip_stuck
        np.testing.assert_allclose(soil.tip_force_world_n, -limit * tangent, rtol=1e-6, atol=1e-6 * limit)
        assert np.abs(sim.qd).max() < 1e-6                                 # the machine at rest too
    else:
        assert speeds[-1] > 0.1 and not soil.tip_stuck


def test_the_soil_never_gives_energy_through_stick_and_slip(model):
    """A bucket cylinder force swinging above and below the resistance (stick, slip, stick): the machine's
    energy never exceeds what the actuators put in less what the soil took (its work is F . dK over each step,
    F held: exact), and the soil's take falls only by a stuck tip's drift within a step."""
    q, pos, rot, tangent = curl_state(model)
    limit = relief_curl_force_n(model, q)
    soil = soil_at(model, limit, cutting=False)
    sim = Simulator(model, soil=soil, initial_joint_positions=q)
    slew, forces = stall_command(model, sim, q, limit)
    energy0 = sim.model.energy(sim.q, sim.qd).total_j
    work, taken, stuck, held = 0.0, [0.0], [], []
    for i in range(900):
        f = np.r_[forces[:2], forces[2] * (1.0 + 0.15 * np.sin(2 * np.pi * i / 300))]
        sim.command(slew_torque_nm=slew, cylinder_forces_n=f)
        q_before, s_before = sim.q.copy(), sim.model.cylinder_lengths(sim.q)
        sim.step()
        work += f @ (sim.model.cylinder_lengths(sim.q) - s_before) + slew * (sim.q[0] - q_before[0])
        taken.append(soil.dissipated_energy_j)
        stuck.append(soil.tip_stuck)
        held.append(np.linalg.norm(soil.tip_force_world_n))
        gained = sim.model.energy(sim.q, sim.qd).total_j - energy0 - work + soil.dissipated_energy_j
        assert gained <= 1e-6 * max(1.0, abs(work)), f'step {i}: {gained} J gained'
    assert any(stuck) and not all(stuck)                      # it stuck and it slid
    # the soil's take falls only where a stuck tip drifts by the step's error (ending within REDO_M_S of its
    # target: its force's work on that drift is at most |F| dt REDO_M_S), never by more
    falls = np.diff(taken)
    assert np.all(falls >= -np.array(held) * DT_S * REDO_M_S) and np.all(np.array(stuck)[falls < 0.0])
    assert taken[-1] > 0.0 and -falls[falls < 0.0].sum() < 1e-6 * taken[-1]


#: The README's soil table: its rows (preset and overrides), depths and fills (m³ of soil in the bucket).
TABLE_ROWS = {'dry sand': ('dry_sand', {}), 'loam': ('loam', {}), 'clay (c 30 kPa)': ('clay', {}),
              'clay (c 60 kPa)': ('clay', {'cohesion_pa': 60000.0})}
TABLE_DEPTHS_M = (0.1, 0.2, 0.3, 0.4, 0.5, 0.6)
TABLE_FILLS_M3 = (0.0, 0.9)


def dig_cell(model, preset: str, parameters: dict, depth_m: float, fill_m3: float) -> dict:
    """One cell of the README's table, dynamically: the curl pose, K depth_m below a flat surface (not cut),
    fill_m3 of soil in the bucket, hydraulic, the bucket spool full open and boom and arm closed, 0.5 s from
    rest. Returns the resistance at rest (static), whether it stalled (stuck at the end, <= 1 mm/s over the
    last 0.1 s), the speed and force over its second 50 ms sliding in the soil (means) or, stalled, the settled
    speed and the holding force, and the cap side's pressure at the end."""
    q, pos, rot, tangent = curl_state(model)
    soil = load_soil(model, overrides={'preset': preset, 'parameters': parameters, 'cutting': False,
                                       'terrain': {'height_m': float(pos[2] + depth_m)}})
    sim = Simulator(model, soil=soil, actuation='hydraulic', initial_joint_positions=q)
    soil._state[0] = fill_m3                                           # the soil in the bucket (payload)
    sim.data.set_payload(soil.payload_mass_kg, soil.payload_centre_m)
    slew, forces = sim.holding_command()                               # the chambers at the pressures that
    sim.hydraulics.hold(np.r_[slew, forces])                           # hold the pose with the payload (as
    sim._actuators[:] = sim.hydraulics.forces(np.zeros(4))             # Simulator.reset does without it)
    static = float(np.linalg.norm(soil.resistance_force_n(0.0, pos, tangent, rot)))
    sim.valve_command(np.array([0.0, 0.0, 0.0, 1.0]))
    speeds, sliding = [], []
    for _ in range(500):
        sim.step()
        speeds.append(float(np.linalg.norm(sim.model.bucket_tip(sim.q, sim.qd)[1])))
        force = float(np.linalg.norm(soil.tip_force_world_n))
        if force > 0.0 and not soil.tip_stuck:
            sliding.append((speeds[-1], force))
    stalled = soil.tip_stuck and max(speeds[-100:]) <= 1e-3
    speed, force = ((max(speeds[-100:]), float(np.linalg.norm(soil.tip_force_world_n))) if stalled
                    else tuple(np.mean(sliding[50:100], axis=0)))
    return {'static_n': static, 'limit_n': relief_curl_force_n(sim.model, q), 'stalled': stalled, 'speed_m_s': speed,
            'force_n': force,
            'cap_pa': float(sim.snapshot().chamber_pressures_pa[3, 0])}


def test_the_readmes_soil_table_dynamically(model):
    """Every cell of the README's table driven as in :func:`dig_cell`: it stalls exactly where the resistance
    exceeds the hand calculation's curl force with the cell's payload (cells within 10 % of it not judged: F_w
    follows the rake angle of the way the tip is pushed), stalled at <= 1 mm/s with
    the cap side at relief and the soil holding no more than its resistance; else it slides in the soil
    (against the full F_w where it is, which the depth and the rake angle of its actual travel set, not the
    resistance at rest). Prints the table (pytest -s) that the README shows."""
    relief = parse_hydraulics(model.params).main_relief_pa
    lines = []
    for name, (preset, parameters) in TABLE_ROWS.items():
        cells = []
        for depth in TABLE_DEPTHS_M:
            pair = []
            for fill in TABLE_FILLS_M3:
                c = dig_cell(model, preset, parameters, depth, fill)
                limit = c['limit_n']                                   # the payload's weight in it
                if c['static_n'] > 1.1 * limit:
                    assert c['stalled'] and c['cap_pa'] >= 0.98 * relief, (name, depth, fill, c)
                    assert c['force_n'] <= c['static_n'] * (1 + 1e-9)
                elif c['static_n'] < 0.9 * limit:
                    assert not c['stalled'] and c['speed_m_s'] > 0.01 and c['force_n'] > 0.0, (name, depth, fill, c)
                pair.append(f"{c['static_n'] / 1e3:.0f}: " + ('stall' if c['stalled'] else
                                                               f"{c['speed_m_s']:.2f} m/s {c['force_n'] / 1e3:.0f}"))
            cells.append(' / '.join(pair))
        lines.append(f'| {name} | ' + ' | '.join(cells) + ' |')
    empty = dig_cell(model, 'loam', {}, 0.1, 0.0)['limit_n']
    lines.append(f"curl force at relief (hand calculation), empty / full: {empty / 1e3:.1f} / "
                 f"{c['limit_n'] / 1e3:.1f} kN")
    print('\n'.join(lines))
