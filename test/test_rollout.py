"""Batched rollouts: equal to separate Simulator runs to the last bit, independent of the thread count."""
from __future__ import annotations

import numpy as np
import pytest

from excavator_dynamics import load_model
from excavator_dynamics.sim.control import feedforward_pd
from excavator_dynamics.sim.rollout import PDLaw, rollout
from excavator_dynamics.sim.simulator import Simulator
from excavator_dynamics.soil import load_soil

STEPS = 400
OFFSETS = (np.zeros(4), np.array([0.05, 0.02, -0.03, 0.04]), np.array([-0.1, -0.04, 0.05, -0.06]))


@pytest.fixture(scope='module', params=['rigid', 'deformable'])
def model(request):
    return load_model(foundation=request.param)


def _start_joints(law: PDLaw) -> list[np.ndarray]:
    q_ref = np.array([c[0] for c in law.reference.coefficients])
    return [q_ref + d for d in OFFSETS]


def _digging_soil(model):
    """The packaged soil with its surface 0.1 m above the tip at the reference's start pose: it cuts."""
    sim = Simulator(model, initial_joint_positions=_start_joints(PDLaw.example(model))[0])
    return load_soil(model, overrides={'terrain': {'height_m': float(model.bucket_tip(sim.q, sim.qd)[0][2]) + 0.1}})


@pytest.mark.parametrize('with_soil', [False, True], ids=['free air', 'digging'])
def test_rollout_under_the_example_law_equals_separate_simulator_runs(model, with_soil):
    law = PDLaw.example(model)
    soil = _digging_soil(model) if with_soil else None
    sims = [Simulator(model, initial_joint_positions=j, soil=_digging_soil(model) if with_soil else None)
            for j in _start_joints(law)]
    q0 = np.array([s.q for s in sims])
    payload_before = model.payload_mass_kg
    result = rollout(model, q0, steps=STEPS, controller=law, soil=soil, threads=2)
    assert model.payload_mass_kg == payload_before            # the model is left as it was
    for i, sim in enumerate(sims):
        sim.reset()
        for t in range(STEPS):
            if t % law.every_steps == 0:
                slew, cyl = feedforward_pd(model, sim.time_s, sim.q, sim.qd, reference=law.reference,
                                           gains=(law.kp_nm_rad, law.kd_nm_s_rad))
                sim.command(slew_torque_nm=slew, cylinder_forces_n=cyl)
            sim.step(1)
            assert np.array_equal(result.q[i, t + 1], sim.q) and np.array_equal(result.qd[i, t + 1], sim.qd), \
                f'case {i} differs at step {t + 1}'
            assert np.array_equal(result.actuators[i, t, 1:], sim.cylinder_forces_n)
        if with_soil:
            assert np.array_equal(result.tip_force_n[i, -1], sim.soil.tip_force_world_n)
            assert result.payload_mass_kg[i, -1] == sim.soil.payload_mass_kg
    if with_soil:
        assert result.payload_mass_kg[:, -1].min() > 1.0          # every case has cut soil into the bucket
    # whatever the threads, the same bits
    again = rollout(model, q0, steps=STEPS, controller=law, soil=soil, threads=1)
    assert np.array_equal(again.q, result.q) and np.array_equal(again.qd, result.qd)


def test_rollout_of_command_arrays_equals_simulator_runs(model):
    sim0 = Simulator(model)
    rng = np.random.default_rng(7)
    hold = np.r_[sim0.slew_torque_nm, sim0.cylinder_forces_n]
    commands = hold * (1.0 + 0.05 * rng.standard_normal((2, 50, 4)))
    qd0 = np.zeros((2, model.dof))
    qd0[:, model.joint_index] = rng.standard_normal((2, 4)) * 0.1
    q0 = np.tile(sim0.q, (2, 1))
    result = rollout(model, q0, qd0, steps=50, actuators=commands)
    for i in range(2):
        sim = Simulator(model)
        sim.set_state(q0[i], qd0[i])
        for t in range(50):
            sim.command(slew_torque_nm=commands[i, t, 0], cylinder_forces_n=commands[i, t, 1:])
            sim.step(1)
        assert np.array_equal(result.q[i, -1], sim.q) and np.array_equal(result.qd[i, -1], sim.qd)
    assert result.tip_force_n is None and result.payload_mass_kg is None


def test_rollout_rejects_bad_inputs(model):
    q0 = model.state_from_joints()
    with pytest.raises(ValueError, match='exactly one'):
        rollout(model, q0, steps=3)
    with pytest.raises(ValueError, match='actuators must be'):
        rollout(model, q0, steps=3, actuators=np.zeros((2, 4)))
    with pytest.raises(ValueError, match='columns'):
        rollout(model, np.zeros(model.dof + 1), steps=3, actuators=np.zeros(4))


def test_rollouts_with_and_without_soil_share_one_compiled_kernel():
    """Without soil the rollout passed writable stand-ins where the soil's arrays are read-only: a second
    specialisation of the rollout kernel and of every soil kernel it links in (26 s of compiling for
    docs/sweep.md's example, issue 19). Both now dispatch to the one the Simulator's soil types compile."""
    from excavator_dynamics.sim.rollout import _rollout_kernel
    model = load_model()
    q0 = model.state_from_joints()[None, :]
    rollout(model, q0, steps=2, controller=PDLaw.example(model))
    rollout(model, q0, steps=2, controller=PDLaw.example(model), soil=load_soil(model))
    assert len(_rollout_kernel.signatures) == 1, _rollout_kernel.signatures
