"""The fixed-step simulator: holding, determinism, commands, snapshot frames."""
from __future__ import annotations

import dataclasses
import xml.etree.ElementTree as ET

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from excavator_dynamics import load_model
from excavator_dynamics.dynamics import kernel as k
from excavator_dynamics.dynamics.integrators import integrate
from excavator_dynamics.dynamics.urdf import R_REP_PAPER
from excavator_dynamics.sim.simulator import OUTPUT_FIELDS, Simulator, Snapshot
from excavator_dynamics.soil import load_soil


@pytest.fixture(scope='module', params=['rigid', 'deformable'])
def model(request):
    return load_model(foundation=request.param)


def test_starts_at_rest_and_holds_its_pose(model):
    sim = Simulator(model)
    q0 = sim.q.copy()
    sim.step(2000)
    assert np.abs(sim.q - q0).max() < 1e-6
    assert sim.time_s == pytest.approx(2.0)


def test_same_commands_give_bit_identical_states_in_batches_or_single_steps(model):
    a, b = Simulator(model), Simulator(model)
    forces = a.cylinder_forces_n * np.array([1.05, 0.97, 1.2])
    for sim in (a, b):
        sim.command(slew_torque_nm=2e3, cylinder_forces_n=forces)
    a.step(300)
    for _ in range(300):
        b.step()
    assert np.array_equal(a.q, b.q) and np.array_equal(a.qd, b.qd)


def test_fixed_steps_follow_the_offline_integrator(model):
    sim = Simulator(model)
    slew, forces = 3e3, sim.cylinder_forces_n * np.array([1.05, 0.97, 1.1])
    sim.command(slew_torque_nm=slew, cylinder_forces_n=forces)
    q0 = sim.q.copy()
    sim.step(500)
    _, qs, _ = integrate(model, q0, np.zeros(model.dof), (0.0, 0.5), lambda t, q, qd: (slew, forces, np.zeros(3)),
                         t_eval_s=np.array([0.5]), rtol=1e-11, atol=1e-11)
    assert np.abs(sim.q - qs[-1]).max() < 1e-7


def test_reset_restores_the_initial_state(model):
    sim = Simulator(model)
    q0 = sim.q.copy()
    sim.command(cylinder_forces_n=np.zeros(3))
    sim.step(200)
    assert np.abs(sim.q - q0).max() > 1e-3
    sim.reset()
    assert np.array_equal(sim.q, q0) and sim.step_count == 0 and not np.any(sim.qd)


def test_bad_command_shape_is_rejected(model):
    sim = Simulator(model)
    with pytest.raises(ValueError, match=r'cylinder_forces_n must have shape \(3,\)'):
        sim.command(cylinder_forces_n=np.zeros(2))


def test_snapshot_is_in_rep103_frames(model):
    sim = Simulator(model, initial_joint_positions=np.array([0.4, -0.17, 0.44, 0.0]))
    snap = sim.snapshot()
    tip_paper, _, rot = model.bucket_tip(sim.q, sim.qd)
    np.testing.assert_allclose(snap.tip_position_m, R_REP_PAPER @ tip_paper)
    # slewed by +0.4 rad about z: the tip is ahead (x > 0) and to the left (y > 0) of the machine
    assert snap.tip_position_m[0] > 4.0 and snap.tip_position_m[1] > 0.0
    r_rep = Rotation.from_quat(snap.tip_orientation_xyzw).as_matrix()
    np.testing.assert_allclose(r_rep, R_REP_PAPER @ rot @ R_REP_PAPER.T, atol=1e-12)
    np.testing.assert_allclose(snap.joint_positions_rad, [0.4, -0.17, 0.44, 0.0])
    tau = model.generalized_actuator_forces(sim.q, sim.slew_torque_nm, sim.cylinder_forces_n)
    np.testing.assert_allclose(snap.joint_efforts, tau[model.joint_index])
    np.testing.assert_allclose(snap.cylinder_lengths_m, model.cylinder_lengths(sim.q))
    np.testing.assert_allclose(np.linalg.norm(snap.base_orientation_xyzw), 1.0)


def test_snapshot_of_a_moving_digging_machine_agrees_with_the_models_calls(model):
    """The snapshot's one compiled call against the model's public calls, field by field (REP 103)."""
    sim = _digging_simulator(model)
    sim.command(slew_torque_nm=3e3)
    sim.step(300)
    snap, q, qd = sim.snapshot(), sim.q, sim.qd
    assert np.abs(qd).max() > 0.01 and np.abs(sim._tip_force).max() > 100.0      # moving, cutting
    j, close = model.joint_index, lambda a, b: np.testing.assert_allclose(a, b, rtol=1e-12, atol=1e-9)
    m = sim.data.snapshot()                                                      # the payload is in it
    tip, tip_v, rot = m.bucket_tip(q, qd)
    s, sdot = m.cylinder_motion(q, qd)
    chassis = m.body_poses(q)[0]
    def rep(r):
        return Rotation.from_matrix(R_REP_PAPER @ r @ R_REP_PAPER.T).as_quat()
    assert np.array_equal(snap.joint_positions_rad, q[j]) and np.array_equal(snap.joint_velocities_rad_s, qd[j])
    close(snap.joint_efforts, m.generalized_actuator_forces(q, sim.slew_torque_nm, sim.cylinder_forces_n)[j])
    close(snap.cylinder_lengths_m, s)
    close(snap.cylinder_velocities_m_s, sdot)
    close(snap.cylinder_forces_n, sim.cylinder_forces_n)
    close(snap.base_position_m, R_REP_PAPER @ chassis.origin_m)
    for got, r in ((snap.base_orientation_xyzw, chassis.rotation), (snap.tip_orientation_xyzw, rot)):
        want = rep(r)
        close(got, want if want[3] >= 0 else -want)
    close(snap.tip_position_m, R_REP_PAPER @ tip)
    close(snap.tip_force_world_n, R_REP_PAPER @ sim._tip_force)
    close(snap.tip_force_bucket_n, R_REP_PAPER @ (rot.T @ sim._tip_force))
    if model.foundation == 'deformable':
        omega0 = k.bryant_rate_matrix(q[3:6], qd[3:6])[0] @ qd[3:6]
        close(snap.base_linear_velocity_m_s, R_REP_PAPER @ (chassis.rotation.T @ qd[0:3]))
        close(snap.base_angular_velocity_rad_s, R_REP_PAPER @ omega0)
        assert np.abs(snap.base_angular_velocity_rad_s).max() > 0.0
    else:
        assert not np.any(snap.base_linear_velocity_m_s) and not np.any(snap.base_angular_velocity_rad_s)
    assert snap.payload_mass_kg == sim.soil.payload_mass_kg > 0.0
    assert snap.cutting_depth_m == sim.soil.cutting_depth_m and snap.time_s == sim.time_s
    names = [f.name for f in dataclasses.fields(Snapshot)]       # snapshot() passes them in this order
    assert names[2:2 + len(OUTPUT_FIELDS)] == [name for name, _ in OUTPUT_FIELDS]


def test_urdf_has_the_models_tree_masses_and_rep103_axes(model):
    root = ET.fromstring(model.to_urdf())
    links = {l.get('name'): l for l in root.findall('link')}
    assert set(links) == {'base_link', 'chassis', 'platform', 'boom', 'arm', 'bucket', 'bucket_tip',
                          'base_footprint'}
    assert float(links['boom'].find('inertial/mass').get('value')) == pytest.approx(1566.0)
    joints = {j.get('name'): j for j in root.findall('joint')}
    axes = {n: joints[n].find('axis').get('xyz') for n in ('slew', 'boom', 'arm', 'bucket')}
    assert axes == {'slew': '0 0 1', 'boom': '0 -1 0', 'arm': '0 1 0', 'bucket': '0 -1 0'}
    assert joints['slew'].get('type') == 'continuous'
    lower = float(joints['bucket'].find('limit').get('lower'))
    assert lower == pytest.approx(model.joint_limits_rad[3, 0])
    # the boom's x forward in REP 103 = the paper's eta
    assert joints['arm'].find('origin').get('xyz') == '5.16 0 0'


def test_quaternions_agree_with_scipy():
    for _ in range(200):
        r = Rotation.random(random_state=np.random.default_rng(_))
        q = k.quaternion_xyzw(r.as_matrix())
        expected = r.as_quat()
        expected = expected if expected[3] >= 0 else -expected
        np.testing.assert_allclose(q, expected, atol=1e-12)


def _digging_simulator(model):
    """A Simulator with its bucket 0.1 m deep in the packaged soil, curling it (so it fills)."""
    q0 = model.state_from_joints()
    tip_z = model.bucket_tip(q0, np.zeros(model.dof))[0][2]
    sim = Simulator(model, soil=load_soil(model, overrides={'terrain': {'height_m': tip_z + 0.1}}))
    slew, hold = sim.holding_command()
    sim.command(slew_torque_nm=slew, cylinder_forces_n=hold + np.array([0.0, 0.0, 30e3]))
    return sim


def _free_simulator(model):
    sim = Simulator(model)
    sim.command(cylinder_forces_n=sim.cylinder_forces_n * np.array([1.05, 0.97, 1.2]))
    return sim


def _run(sims, steps=400):
    """Step the Simulators in turn, one step each; their states after every step."""
    out = [[] for _ in sims]
    for _ in range(steps):
        for sim, states in zip(sims, out, strict=True):
            sim.step()
            states.append((sim.q.copy(), sim.qd.copy(), sim.data.payload_mass_kg))
    return out


@pytest.mark.parametrize('batch', [4, 7])
def test_soil_steps_in_one_compiled_call_equal_single_steps(model, batch):
    """Digging (the payload re-forms the bucket's inertia inside a batch): batches of steps in one compiled
    call give the single steps' states, resistance, payload, bucket inertia and terrain to the last bit."""
    single, batched = _digging_simulator(model), _digging_simulator(model)
    for _ in range(392 // batch):
        for _ in range(batch):
            single.step(1)
        batched.step(batch)
        assert np.array_equal(single.q, batched.q) and np.array_equal(single.qd, batched.qd)
        assert np.array_equal(single._tip_force, batched._tip_force)
        assert single.data.payload_mass_kg == batched.data.payload_mass_kg
    assert single.data.payload_mass_kg > 1.0          # the bucket filled: its mass changed many times
    assert np.array_equal(single.data.loaded.bound_parameters, batched.data.loaded.bound_parameters)
    assert np.array_equal(single.soil.terrain.heights, batched.soil.terrain.heights)
    assert single.soil.payload_mass_kg == batched.soil.payload_mass_kg
    snap_a, snap_b = single.snapshot(), batched.snapshot()
    for name in ('joint_positions_rad', 'tip_force_world_n', 'joint_efforts', 'tip_position_m'):
        assert np.array_equal(getattr(snap_a, name), getattr(snap_b, name)), name


def test_the_paper_force_keeps_its_clock_across_batches(model):
    """The ``paper`` resistance is a function of sim time: a batch's steps each see their own time."""
    sims = [Simulator(model, soil=load_soil(model, overrides={'resistance': 'paper'})) for _ in range(2)]
    for _ in range(150):
        sims[0].step(1)
    for _ in range(50):
        sims[1].step(3)
    assert sims[0].step_count == sims[1].step_count == 150
    assert np.any(sims[0]._tip_force)
    assert np.array_equal(sims[0]._tip_force, sims[1]._tip_force)
    assert np.array_equal(sims[0].q, sims[1].q) and np.array_equal(sims[0].qd, sims[1].qd)


def test_two_simulators_on_one_model_do_not_disturb_each_other(model):
    """One digging (its payload changes the bucket's mass), one in free air: each steps as it does alone."""
    (dig_alone,) = _run([_digging_simulator(model)])
    (free_alone,) = _run([_free_simulator(model)])
    dig_together, free_together = _run([_digging_simulator(model), _free_simulator(model)])
    assert dig_alone[-1][2] > 1.0            # the bucket took in soil: its mass changed during the run
    assert model.payload_mass_kg == 0.0 and not np.any(model.payload_centre_m)   # the model given: untouched
    for alone, together in ((dig_alone, dig_together), (free_alone, free_together)):
        for (q_a, qd_a, m_a), (q_t, qd_t, m_t) in zip(alone, together, strict=True):
            assert np.array_equal(q_a, q_t) and np.array_equal(qd_a, qd_t) and m_a == m_t
