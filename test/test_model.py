"""The dynamics core against independent references: Pinocchio, scipy's rotations, finite differences,
energy, power and statics."""
from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from excavator_dynamics import load_model
from excavator_dynamics.conventions import JOINT_AXES
from excavator_dynamics.dynamics import kernel as k
from excavator_dynamics.dynamics.integrators import integrate, rk4
from excavator_dynamics.dynamics.model import ModelData, without_damping


@pytest.fixture(scope='module')
def rigid():
    return load_model()


@pytest.fixture(scope='module')
def deformable():
    return load_model(foundation='deformable')


def random_joints(model, rng, margin=0.02):
    lim = model.joint_limits_rad.copy()
    lim[0] = [-np.pi, np.pi]
    return rng.uniform(lim[:, 0] + margin, lim[:, 1] - margin)


def random_state(model, rng):
    q = model.state_from_joints(random_joints(model, rng)) if model.dof == 4 else None
    if q is None:
        q = np.concatenate([rng.normal(scale=[0.02, 0.02, 0.01, 0.02, 0.02, 0.05]), random_joints(model, rng)])
    return q, rng.normal(size=model.dof), rng.normal(size=model.dof)


def test_rigid_model_matches_pinocchio_on_the_exported_urdf(rigid):
    rng = np.random.default_rng(20140324)
    pin = pytest.importorskip('pinocchio')
    pm = pin.buildModelFromXML(rigid.to_urdf())
    data = pm.createData()
    assert pm.nv == 4
    for _ in range(120):
        q, qd, qdd = random_state(rigid, rng)
        qp = np.r_[np.cos(q[0]), np.sin(q[0]), q[1:]]      # the continuous slew joint is (cos, sin) in pin
        m_pin = pin.crba(pm, data, qp)
        m_pin = np.triu(m_pin) + np.triu(m_pin, 1).T
        m_ours = rigid.mass_matrix(q)
        np.testing.assert_allclose(m_ours, m_pin, rtol=0, atol=1e-9 * np.abs(m_pin).max())
        tau_pin = pin.rnea(pm, data, qp, qd, qdd)
        tau = rigid.inverse_dynamics(q, qd, qdd)
        np.testing.assert_allclose(tau, tau_pin, rtol=0, atol=1e-9 * np.abs(tau_pin).max())
        tau_in = rng.normal(scale=1e4, size=4)
        qdd_pin = pin.aba(pm, data, qp, qd, tau_in)
        np.testing.assert_allclose(rigid.forward_dynamics(q, qd, tau_in), qdd_pin, rtol=0,
                                   atol=1e-9 * np.abs(qdd_pin).max())


def test_bryant_matrix_is_scipys_xyz_intrinsic_rotation():
    rng = np.random.default_rng(20140325)
    for _ in range(50):
        phi = rng.uniform(-1.5, 1.5, size=3)
        np.testing.assert_allclose(k.bryant(phi), Rotation.from_euler('XYZ', phi).as_matrix(), atol=1e-14)


def test_chassis_angular_velocity_is_the_derivative_of_its_rotation(deformable):
    """eq. (35): ~omega_0^(0) = A^T dA/dt, checked by central differences of eq. (34)."""
    rng = np.random.default_rng(20140326)
    for _ in range(20):
        phi, phid = rng.uniform(-1, 1, 3), rng.normal(size=3)
        h = 1e-6
        a_dot = (k.bryant(phi + h * phid) - k.bryant(phi - h * phid)) / (2 * h)
        w = k.bryant(phi).T @ a_dot
        e_mat, _ = k.bryant_rate_matrix(phi, phid)
        np.testing.assert_allclose([w[2, 1], w[0, 2], w[1, 0]], e_mat @ phid, atol=1e-8)


def test_deformable_mass_matrix_matches_kinetic_energy_from_finite_differences(deformable):
    """Independent of the recursion: T = 1/2 sum m v_C^2 + 1/2 omega^T I omega from positions and
    rotations differentiated numerically, against 1/2 qd^T M qd."""
    rng = np.random.default_rng(20140327)
    m = deformable
    for _ in range(10):
        q, qd, _ = random_state(m, rng)
        h = 1e-6
        rot, _, r_c = m._kinematics(q)[:3]
        rot_p, _, rc_p = m._kinematics(q + h * qd)[:3]
        rot_m, _, rc_m = m._kinematics(q - h * qd)[:3]
        energy = 0.0
        for p in range(5):
            v = (rc_p[p] - rc_m[p]) / (2 * h)
            w_skew = rot[p].T @ (rot_p[p] - rot_m[p]) / (2 * h)
            w = np.array([w_skew[2, 1], w_skew[0, 2], w_skew[1, 0]])
            energy += 0.5 * m._mass[p] * v @ v + 0.5 * w @ m._inertia[p] @ w
        assert energy == pytest.approx(0.5 * qd @ m.mass_matrix(q) @ qd, rel=1e-7)


@pytest.mark.parametrize('soil_foundation', ['winkler', 'linear'])
def test_deformable_model_without_damping_conserves_energy(soil_foundation):
    """No inputs: the front falls onto its end stops and the chassis rocks on the soil; 5 s, tight tolerances."""
    m = without_damping(load_model(foundation='deformable', soil_foundation=soil_foundation))
    q0 = m.state_from_joints()
    none = lambda t, q, qd: (0.0, np.zeros(3), np.zeros(3))  # noqa: E731
    _, qs, qds = integrate(m, q0, np.zeros(10), (0.0, 5.0), none, t_eval_s=np.linspace(0, 5, 201),
                           rtol=1e-12, atol=1e-12)
    energies = [m.energy(q, qd) for q, qd in zip(qs, qds)]
    total = np.array([e.total_j for e in energies])
    assert max(e.kinetic_j for e in energies) > 1e4          # it really moved
    assert max(e.end_stop_j for e in energies) > 1e3          # and hit the stops
    assert np.abs(total - total[0]).max() <= 1e-8 * abs(total[0])


def test_deformable_model_with_damping_never_gains_energy(deformable):
    q0 = deformable.state_from_joints()
    none = lambda t, q, qd: (0.0, np.zeros(3), np.zeros(3))  # noqa: E731
    _, qs, qds = integrate(deformable, q0, np.zeros(10), (0.0, 2.0), none, t_eval_s=np.linspace(0, 2, 401),
                           rtol=1e-11, atol=1e-11)
    total = np.array([deformable.energy(q, qd).total_j for q, qd in zip(qs, qds)])
    assert total[-1] < total[0] - 1e3
    assert np.all(np.diff(total) <= 1e-9 * abs(total[0]))


def test_cylinder_jacobian_matches_central_differences(deformable):
    rng = np.random.default_rng(20140330)
    for _ in range(50):
        q, _, _ = random_state(deformable, rng)
        jac = deformable.cylinder_jacobian(q)
        h = 1e-6
        numeric = np.empty((3, 10))
        for i in range(10):
            dq = np.zeros(10)
            dq[i] = h
            numeric[:, i] = (deformable.cylinder_lengths(q + dq) - deformable.cylinder_lengths(q - dq)) / (2 * h)
        np.testing.assert_allclose(jac, numeric, rtol=0, atol=1e-7)


def test_cylinder_motion_is_the_lengths_and_their_rate(deformable):
    rng = np.random.default_rng(20140331)
    for _ in range(20):
        q, qd, _ = random_state(deformable, rng)
        s, s_dot = deformable.cylinder_motion(q, qd)
        np.testing.assert_array_equal(s, deformable.cylinder_lengths(q))
        np.testing.assert_allclose(s_dot, deformable.cylinder_jacobian(q) @ qd, rtol=1e-14, atol=1e-15)


def test_the_model_is_immutable_and_a_payload_makes_a_new_one(rigid):
    q = rigid.state_from_joints()
    loaded = rigid.with_payload(800.0, np.array([0.0, 0.7, 0.1]))
    assert rigid.payload_mass_kg == 0.0 and not np.any(rigid.payload_centre_m)
    assert loaded.payload_mass_kg == 800.0 and list(loaded.payload_centre_m) == [0.0, 0.7, 0.1]
    np.testing.assert_array_equal(rigid.mass_matrix(q), load_model().mass_matrix(q))
    assert not np.allclose(loaded.mass_matrix(q), rigid.mass_matrix(q))
    for name, value in (('foundation', 'deformable'), ('payload_mass_kg', 1.0), ('params', None)):
        with pytest.raises(AttributeError, match=f"immutable: cannot set '{name}'"):
            setattr(rigid, name, value)
    for array in (rigid.joint_limits_rad, loaded.payload_centre_m):
        with pytest.raises(ValueError, match='read-only'):
            array[0] = 0.0
    with pytest.raises(ValueError, match='mass_kg must be finite'):
        rigid.with_payload(-1.0)
    with pytest.raises(ValueError, match='centre_m must be 3 finite numbers'):
        rigid.with_payload(1.0, [0.0, 1.0])


def test_model_data_holds_the_payload_beside_the_model(rigid):
    """ModelData (MuJoCo's MjData beside MjModel): the payload changes it, never the model."""
    q = rigid.state_from_joints()
    data = ModelData(rigid)
    data.set_payload(800.0, np.array([0.0, 0.7, 0.1]))
    expected = rigid.with_payload(800.0, np.array([0.0, 0.7, 0.1])).mass_matrix(q)
    np.testing.assert_array_equal(data.loaded.mass_matrix(q), expected)
    np.testing.assert_array_equal(data.snapshot().mass_matrix(q), expected)
    np.testing.assert_array_equal(rigid.mass_matrix(q), load_model().mass_matrix(q))
    snap = data.snapshot()
    data.set_payload(0.0)
    np.testing.assert_array_equal(snap.mass_matrix(q), expected)                 # a snapshot keeps its payload
    np.testing.assert_allclose(data.loaded.mass_matrix(q), rigid.mass_matrix(q), rtol=1e-12)


def test_cylinder_power_equals_generalized_power(deformable):
    """Virtual work (32): sum F s_dot = tau . q_dot."""
    rng = np.random.default_rng(20140333)
    for _ in range(50):
        q, qd, _ = random_state(deformable, rng)
        forces, slew = rng.normal(scale=1e5, size=3), rng.normal(scale=1e4)
        tau = deformable.generalized_actuator_forces(q, slew, forces)
        s_dot = deformable.cylinder_jacobian(q) @ qd
        assert tau @ qd == pytest.approx(forces @ s_dot + slew * qd[6], rel=1e-12, abs=1e-6)


def test_tip_jacobian_matches_finite_differences_of_the_tip_position(deformable):
    rng = np.random.default_rng(20140334)
    for _ in range(20):
        q, qd, _ = random_state(deformable, rng)
        h = 1e-6
        v_num = (deformable.bucket_tip(q + h * qd, qd)[0] - deformable.bucket_tip(q - h * qd, qd)[0]) / (2 * h)
        np.testing.assert_allclose(deformable.bucket_tip(q, qd)[1], v_num, atol=1e-7)
        np.testing.assert_allclose(deformable.tip_jacobian(q) @ qd, v_num, atol=1e-7)


def test_tip_force_enters_as_its_virtual_work(rigid):
    """eq. (17): a force at K is equivalent to tau = J_K^T F."""
    rng = np.random.default_rng(20140335)
    for _ in range(20):
        q, qd, _ = random_state(rigid, rng)
        force = rng.normal(scale=2e4, size=3)
        tau = rng.normal(scale=1e4, size=4)
        a = rigid.forward_dynamics(q, qd, tau, tip_force_n=force)
        b = rigid.forward_dynamics(q, qd, tau + rigid.tip_jacobian(q).T @ force)
        np.testing.assert_allclose(a, b, rtol=1e-12, atol=1e-9)


@pytest.mark.parametrize('foundation', ['rigid', 'deformable'])
def test_static_forces_balance_the_gradient_of_the_potential_energy(foundation):
    """Statics by virtual work, independent of the equations of motion: the holding slew torque and
    cylinder forces, mapped through ds/dq (checked against finite differences above), equal dV/dq of the
    potential energy (gravity + soil + end stops) by central differences; on the deformable foundation the
    chassis rows vanish, so state_from_joints is a rest state of the potential."""
    rng = np.random.default_rng(20140336)
    model = load_model(foundation=foundation)
    n = model.dof

    def potential(q):
        e = model.energy(q, np.zeros(n))
        return e.gravity_j + e.soil_j + e.end_stop_j

    for _ in range(15):
        q = model.state_from_joints(random_joints(model, rng, margin=0.05))
        slew, forces = model.static_actuator_forces(q)
        tau = model.generalized_actuator_forces(q, slew, forces)
        grad = np.array([(potential(q + dq) - potential(q - dq)) / 2e-6 for dq in np.eye(n) * 1e-6])
        np.testing.assert_allclose(tau, grad, rtol=0, atol=1e-7 * np.abs(grad).max() + 1e-3)
        assert np.abs(forces).max() > 1e3                  # the cylinders really carry the front


def test_deformable_rest_state_sinks_by_the_weight_over_the_bed_stiffness(deformable):
    q = deformable.state_from_joints()
    f = deformable.params.foundation
    weight = deformable.params.mass_kg.sum() * deformable.params.gravity_m_s2
    sink_mean = f.ground_height_m - np.mean([(k.bryant(q[3:6]) @ r)[2] + q[2] for r in f.contact_points_m])
    assert sink_mean == pytest.approx(weight / f.contact_stiffness_n_m.sum(), rel=1e-3)
    assert 1e-3 < sink_mean < 1e-2                             # a few mm on medium-dense sand


def test_payload_adds_its_weight_to_the_holding_forces():
    model = load_model()
    q = model.state_from_joints()
    _, empty = model.static_actuator_forces(q)
    _, full = model.with_payload(800.0, np.array([0.0, 0.7, 0.1])).static_actuator_forces(q)
    torque = model.generalized_actuator_forces(q, 0.0, full - empty)
    # the extra joint torques balance the payload's weight through the Jacobian of its point
    centre_world_jac = np.empty((3, 4))
    h = 1e-6
    for i in range(4):
        dq = np.zeros(4)
        dq[i] = h
        pp, pm = model.body_poses(q + dq)[4], model.body_poses(q - dq)[4]
        centre_world_jac[:, i] = ((pp.origin_m + pp.rotation @ [0, 0.7, 0.1])
                                  - (pm.origin_m + pm.rotation @ [0, 0.7, 0.1])) / (2 * h)
    expected = -centre_world_jac.T @ np.array([0.0, 0.0, -800.0 * model.params.gravity_m_s2])
    np.testing.assert_allclose(torque[1:], expected[1:], rtol=1e-6)
    np.testing.assert_array_equal(model.static_actuator_forces(q)[1], empty)      # the model itself: unchanged
    np.testing.assert_allclose(model.with_payload(800.0).with_payload(0.0).static_actuator_forces(q)[1], empty,
                               rtol=1e-12)


def test_rk4_converges_at_fourth_order(rigid):
    q0 = rigid.state_from_joints()
    slew, forces = rigid.static_actuator_forces(q0)
    forces = forces * np.array([1.1, 0.9, 1.2])
    ref_t, ref_q, _ = integrate(rigid, q0, np.zeros(4), (0.0, 0.5), lambda t, q, qd: (slew, forces, np.zeros(3)),
                                t_eval_s=np.array([0.5]), rtol=1e-12, atol=1e-12)
    errors = []
    for rate in (200.0, 400.0):
        q, _ = rk4(rigid, q0, np.zeros(4), rate_hz=rate, steps=int(0.5 * rate), slew_torque_nm=slew,
                   cylinder_forces_n=forces)
        errors.append(np.abs(q - ref_q[-1]).max())
    assert errors[1] < 1e-8
    assert errors[0] / errors[1] == pytest.approx(16.0, rel=0.25)


@pytest.mark.parametrize('foundation', ['rigid', 'deformable'])
def test_rk4_into_outputs_and_in_place_equal_new_arrays(foundation):
    """``out=`` (and stepping q, qd in place, as mj_step steps its MjData) gives the new-array result to the
    bit; outputs or inputs of the wrong length are refused, not read past."""
    rng = np.random.default_rng(20140340)
    m = load_model(foundation=foundation)
    q, qd, _ = random_state(m, rng)
    act, tip = np.r_[1e4, 2e5, -1e5, 5e4], np.array([2e3, -1e3, 5e3])
    q1, qd1 = m.rk4(q, qd, 1e-3, 7, act, tip)
    out = np.full(m.dof, np.nan), np.full(m.dof, np.nan)
    assert m.rk4(q, qd, 1e-3, 7, act, tip, out=out) is out
    assert np.array_equal(out[0], q1) and np.array_equal(out[1], qd1)
    y, v = q.copy(), qd.copy()
    for _ in range(7):
        m.rk4(y, v, 1e-3, 1, act, tip, out=(y, v))
    assert np.array_equal(y, q1) and np.array_equal(v, qd1)
    with pytest.raises(ValueError, match='wrong length'):
        m.rk4(q, qd, 1e-3, 1, act, tip, out=(np.empty(m.dof), np.empty(m.dof - 1)))
    with pytest.raises(ValueError, match='wrong length'):
        m.rk4(q, qd[:-1], 1e-3, 1, act, tip)
    with pytest.raises(ValueError, match='4 entries'):
        m.rk4(q, qd, 1e-3, 1, act[:3], tip)


@pytest.mark.parametrize('foundation', ['rigid', 'deformable'])
def test_the_dynamics_refuse_vectors_of_the_wrong_length(foundation):
    """A tau, qdd or qd with fewer entries than coordinates (the four joints' on the deformable foundation's
    ten) is refused, not read past: the forward dynamics returned whatever lay beyond it (nan, 1e211)."""
    m = load_model(foundation=foundation)
    q, qd = m.state_from_joints(), np.zeros(m.dof)
    short = np.ones(m.dof - 1)
    for call in (lambda: m.forward_dynamics(q, qd, short), lambda: m.inverse_dynamics(q, qd, short),
                 lambda: m.forward_dynamics(q, qd[:-1], np.ones(m.dof)), lambda: m.bias_forces(q, qd[:-1])):
        with pytest.raises(ValueError, match='one entry per generalized coordinate'):
            call()
    with pytest.raises(ValueError, match='tip_force must have 3 entries'):
        m.forward_dynamics(q, qd, np.ones(m.dof), tip_force_n=np.zeros(2))


def test_end_stops_stop_the_motion(rigid):
    """Cylinders slammed out and in with 1.5-3 times their holding forces: every joint stays within its
    stroke-derived range but for the stiff contact's overtravel (a few cm of stroke at full-speed impact),
    far from the singular positions beyond, and the arm and bucket come to rest against their stops."""
    q, qd = rigid.state_from_joints(), np.zeros(4)
    stroke = rigid.params.stroke_m
    limits = rigid.joint_limits_rad[1:]
    for forces in ([3e5, 1.5e5, 1e5], [-3e5, -1.5e5, -1e5], [3e5, 1.5e5, 1e5]):
        for _ in range(200):
            q, qd = rk4(rigid, q, qd, rate_hz=1000.0, steps=10, cylinder_forces_n=np.array(forces))
            s = rigid.cylinder_lengths(q)
            assert np.all(s <= stroke[:, 1] + 0.04) and np.all(s >= stroke[:, 0] - 0.04)
            assert np.all(q[1:] >= limits[:, 0] - 0.1) and np.all(q[1:] <= limits[:, 1] + 0.1)
    s = rigid.cylinder_lengths(q)
    np.testing.assert_allclose(s[1:], stroke[1:, 1], atol=0.003)
    assert np.abs(qd[2:]).max() < 1e-3


@pytest.mark.parametrize('foundation', ['rigid', 'deformable'])
def test_each_public_call_equals_the_kernels_it_binds(foundation):
    """The one-dispatch calls on the bound parameters give what the kernels give on the model's arrays."""
    rng = np.random.default_rng(20140342)
    m = load_model(foundation=foundation)
    for _ in range(5):
        q, qd, _ = random_state(m, rng)
        qdd, tip = rng.standard_normal(m.dof), rng.standard_normal(3) * 1e3
        m_mat, f, jk, ds = k.dynamics_terms(q, qd, m.bound_parameters)
        assert np.array_equal(m.mass_matrix(q), m_mat) and np.array_equal(m.tip_jacobian(q), jk)
        assert np.array_equal(m.bias_forces(q, qd), -f)
        np.testing.assert_allclose(m.inverse_dynamics(q, qd, qdd, tip_force_n=tip), m_mat @ qdd - f - jk.T @ tip,
                                   rtol=1e-12, atol=1e-6)
        np.testing.assert_allclose(m.forward_dynamics(q, qd, qdd, tip_force_n=tip),
                                   np.linalg.solve(m_mat, f + qdd + jk.T @ tip), rtol=1e-9, atol=1e-9)
        s, ds_k, _ = k.cylinders(np.ascontiguousarray(q[m.joint_index]), m.params.anchors_m, m.params.links_m,
                                 m.params.linkage_branch, m.params.ell_m, JOINT_AXES)
        assert np.array_equal(m.cylinder_lengths(q), s) and np.array_equal(ds, ds_k)
        assert np.array_equal(m.cylinder_jacobian(q)[:, m.dof - 3:], np.diag(ds))
        for a, b in zip(m.bucket_tip(q, qd), k.tip_state(q, qd, m._mode, m.params.ell_m, m._com, JOINT_AXES,
                                                        m.params.tip_m)):
            assert np.array_equal(a, b)
    with pytest.raises(ValueError, match='wrong length'):
        m.mass_matrix(np.zeros(m.dof + 1))
