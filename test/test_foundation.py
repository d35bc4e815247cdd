"""The deformable foundation (10 DOF) against independent references: Pinocchio with a free-flyer root in the
air, the gradient of the potential energy on the ground, the bed's own vibration formula, Coulomb's limit on
the grip and the statics of a rigid footprint."""
from __future__ import annotations

import copy
import math

import numpy as np
import pytest
import yaml

from excavator_dynamics import load_model
from excavator_dynamics.config import config_dir, read_yaml
from excavator_dynamics.conventions import R_REP_PAPER
from excavator_dynamics.dynamics import kernel as k
from excavator_dynamics.dynamics.integrators import integrate
from excavator_dynamics.dynamics.model import ExcavatorModel

PAYLOAD_CENTRE_M = np.array([0.0, 0.6, -0.25])     # config/soil.yaml's bucket.payload_centre_m


@pytest.fixture(scope='module')
def deformable():
    return load_model(foundation='deformable')


def model_with(tmp_path, edit) -> ExcavatorModel:
    """The packaged model file with `edit(data)` applied, on the deformable foundation."""
    data = copy.deepcopy(read_yaml(config_dir() / 'excavator.yaml'))
    edit(data)
    path = tmp_path / 'model.yaml'
    path.write_text(yaml.safe_dump(data))
    return load_model(path, foundation='deformable')


def random_joints(model, rng, margin=0.05):
    lim = model.joint_limits_rad.copy()
    lim[0] = [-np.pi, np.pi]
    return rng.uniform(lim[:, 0] + margin, lim[:, 1] - margin)


def potential_j(model, q) -> float:
    e = model.energy(q, np.zeros(model.dof))
    return e.gravity_j + e.soil_j + e.end_stop_j


def sinks_m(model, q) -> np.ndarray:
    """How deep each contact point of the foundation is below the ground (m; negative: lifted)."""
    f = model.params.foundation
    return f.ground_height_m - (q[2] + (k.bryant(q[3:6]) @ f.contact_points_m.T)[2])


def potential_gradient(model, q, step=1e-6, smooth_rtol=1e-8) -> tuple[np.ndarray, np.ndarray]:
    """Central differences of the potential energy, and a bound on their error per coordinate.

    Where the energy is smooth the error is O(step^2) plus rounding's eps |E| / step: both below
    ``smooth_rtol`` times the largest component here. A contact point of the compression-only bed that meets
    or leaves the ground within the step puts a kink into the second derivative of its energy 1/2 k s^2
    (s its sink, linear over the step: s = s0 + a t): the central difference is then off by
    k a^2 (step - |t0|)^2 / (4 step) <= k a^2 step / 4, t0 = -s0 / a where it crosses."""
    stiffness = model.params.foundation.contact_stiffness_n_m
    grad, bound = np.empty(model.dof), np.empty(model.dof)
    for i in range(model.dof):
        dq = np.zeros(model.dof)
        dq[i] = step
        grad[i] = (potential_j(model, q + dq) - potential_j(model, q - dq)) / (2 * step)
        s_plus, s_minus = sinks_m(model, q + dq), sinks_m(model, q - dq)
        crossing = (s_plus > 0) != (s_minus > 0)
        rate = (s_plus - s_minus) / (2 * step)
        bound[i] = np.sum(stiffness[crossing] * rate[crossing] ** 2) * step / 4
    return grad, bound + smooth_rtol * np.abs(grad).max()


def test_in_the_air_the_model_is_pinocchios_free_flyer_soil_included(deformable):
    """Chassis lifted clear of the ground at random positions, tilts and slews: M and h to 1e-9 against a
    Pinocchio model of the exported URDF with a free-flyer root (the foundation then exerts nothing: a grip
    acting at C0 at any height, the first defect of issue 10, fails this)."""
    pin = pytest.importorskip('pinocchio')
    pm = pin.buildModelFromXML(deformable.to_urdf(), pin.JointModelFreeFlyer())
    data = pm.createData()
    assert pm.nv == 10
    rng = np.random.default_rng(20261216)
    for _ in range(60):
        chi = np.r_[rng.uniform(-1, 1, 2), rng.uniform(1.5, 2.5), rng.uniform(-0.4, 0.4, 2), rng.uniform(-np.pi, np.pi)]
        q = np.r_[chi, random_joints(deformable, rng)]
        qd = rng.normal(size=10)
        rot0 = k.bryant(q[3:6])
        e_mat, edot_phid = k.bryant_rate_matrix(q[3:6], qd[3:6])
        quat = k.quaternion_xyzw(R_REP_PAPER @ rot0 @ R_REP_PAPER.T)
        qp = np.r_[R_REP_PAPER @ q[0:3], quat, np.cos(q[6]), np.sin(q[6]), q[7:]]
        # pin's free-flyer speeds are the base's linear and angular velocity in base_link: v = T qd
        t_map = np.zeros((10, 10))
        t_map[0:3, 0:3] = R_REP_PAPER @ rot0.T
        t_map[3:6, 3:6] = R_REP_PAPER @ e_mat
        t_map[6:, 6:] = np.eye(4)
        v = t_map @ qd
        omega = e_mat @ qd[3:6]
        t_dot_qd = np.r_[R_REP_PAPER @ -np.cross(omega, rot0.T @ qd[0:3]), R_REP_PAPER @ edot_phid, np.zeros(4)]
        m_pin = pin.crba(pm, data, qp)
        m_pin = np.triu(m_pin) + np.triu(m_pin, 1).T
        expected_m = t_map.T @ m_pin @ t_map
        expected_h = t_map.T @ (m_pin @ t_dot_qd + pin.nle(pm, data, qp, v))
        np.testing.assert_allclose(deformable.mass_matrix(q), expected_m, rtol=0, atol=1e-9 * np.abs(expected_m).max())
        np.testing.assert_allclose(deformable.bias_forces(q, qd), expected_h, rtol=0,
                                   atol=1e-9 * np.abs(expected_h).max())


def test_on_the_ground_h_at_rest_is_the_gradient_of_gravity_and_the_soil(tmp_path, seed=20261216):
    """At random tilted, slewed states on the Winkler bed (some points lifted), h(q, 0) against central
    differences of the potential energy (gravity + bed + end stops), within the differences' own error bound
    (:func:`potential_gradient`: a point meeting the ground within the step costs up to 7e-6 of |h|). The
    grip is friction, not a potential, so it is off here (mu = 0; the grip has tests of its own). A sign
    error in any component of gravity in the body frames shows here (issue 10: 1,170 N at slew 0.7, roll
    0.01; the bound stays below 10 N)."""
    def frictionless(data):
        data['foundation']['winkler']['friction_coefficient'] = 0.0
    m = model_with(tmp_path, frictionless)
    rng = np.random.default_rng(seed)
    lifted = 0
    for _ in range(25):
        q = m.state_from_joints(random_joints(m, rng))
        q[:6] += rng.normal(scale=[0.005, 0.005, 0.002, 0.004, 0.004, 0.01])
        lifted += int(np.sum(sinks_m(m, q) <= 0))
        h = m.bias_forces(q, np.zeros(10))
        grad, bound = potential_gradient(m, q)
        assert np.all(bound < 10.0), bound
        assert np.all(np.abs(h - grad) <= bound), (h - grad, bound)
    assert lifted > 0                                   # the compression-only bed was exercised


def test_settling_decays_at_the_beds_damping_ratio(tmp_path):
    """Heave of a machine whose mass centre sits over the footprint's centre (platform centred, a weightless
    front): a one-degree-of-freedom oscillator on the bed, K = k_s A, C = c_s A, so the log decrement gives
    zeta = C / (2 sqrt(K m)) and the period 2 pi / (sqrt(K / m) sqrt(1 - zeta^2))."""
    def centred(data):
        bodies = data['bodies']
        bodies['platform']['com_m'] = [0.0, 0.0, -0.5]
        for name in ('boom', 'arm', 'bucket'):
            bodies[name]['mass_kg'] = 1e-3
            bodies[name]['inertia_kg_m2'] = (np.array(bodies[name]['inertia_kg_m2']) * 1e-6).tolist()
    m = model_with(tmp_path, centred)
    f = m.params.foundation
    stiffness, damping, mass = f.contact_stiffness_n_m.sum(), f.contact_damping_n_s_m.sum(), m.params.mass_kg.sum()
    zeta = damping / (2 * math.sqrt(stiffness * mass))
    period = 2 * math.pi / (math.sqrt(stiffness / mass) * math.sqrt(1 - zeta**2))
    q0 = m.state_from_joints()
    slew, forces = m.static_actuator_forces(q0)
    start = q0.copy()
    start[2] -= 2e-3
    times = np.linspace(0.0, 3 * period, 6001)
    _, qs, _ = integrate(m, start, np.zeros(10), (0.0, times[-1]), lambda t, q, qd: (slew, forces, np.zeros(3)),
                         t_eval_s=times, rtol=1e-11, atol=1e-13)
    x = qs[:, 2] - q0[2]
    peaks = [i for i in range(1, len(x) - 1) if x[i] > x[i - 1] and x[i] >= x[i + 1]]
    assert len(peaks) >= 2
    decrement = math.log(x[peaks[0]] / x[peaks[1]])
    assert decrement / math.sqrt(4 * math.pi**2 + decrement**2) == pytest.approx(zeta, rel=0.01)
    assert times[peaks[1]] - times[peaks[0]] == pytest.approx(period, rel=0.01)
    assert 0.05 < zeta < 0.5                            # an underdamped bed, as the model file says


def test_grip_is_coulomb_friction_on_each_points_normal_load(deformable):
    """The tracks' grip acts at the contact points in contact only, within mu times each point's normal load
    (mu N itself once sliding faster than 2 v_s), against the point's horizontal velocity: it only ever
    dissipates. Below 2 v_s it follows the documented mollifier mu N (2u - u^2), u = |v| / (2 v_s)."""
    m = deformable
    f = m.params.foundation
    mu, v_s = f.grip
    q0 = m.state_from_joints()
    sliding = creeping = 0
    rng = np.random.default_rng(40)
    for trial in range(40):
        q = q0.copy()
        q[3:6] += rng.normal(scale=[0.003, 0.003, 0.05])
        qd = np.zeros(10)
        qd[:6] = rng.normal(scale=[1.0, 1.0, 0.05, 0.05, 0.05, 0.3]) * (1.0 if trial % 2 else 0.02)
        rot0 = k.bryant(q[3:6])
        e_mat = k.bryant_rate_matrix(q[3:6], qd[3:6])[0]
        for one, r in enumerate(f.contact_points_m):   # one point at a time: its own normal and grip force
            args = (f.contact_points_m[one:one + 1], f.contact_stiffness_n_m[one:one + 1],
                    f.contact_damping_n_s_m[one:one + 1], f.ground_height_m, f.grip, f.linear_stiffness,
                    f.linear_damping)
            gen = k.soil_foundation_forces(q, qd, k.WINKLER, rot0, *args)[0]
            velocity = qd[0:3] + rot0 @ np.cross(e_mat @ qd[3:6], r)
            grip = gen[0:2]
            assert np.hypot(*grip) <= mu * gen[2] * (1 + 1e-12)
            assert grip @ velocity[:2] <= 0.0
            u = np.hypot(*velocity[:2]) / (2 * v_s)
            if gen[2] > 0.0:
                sliding += u > 10
                creeping += u < 1
                share = 2 * u - u * u if u < 1 else 1.0
                assert np.hypot(*grip) == pytest.approx(mu * gen[2] * share, rel=1e-12)
                if u > 1e-6:
                    np.testing.assert_allclose(grip / np.hypot(*grip), -velocity[:2] / np.hypot(*velocity[:2]),
                                               atol=1e-12)
            if q[2] + (rot0 @ r)[2] > f.ground_height_m:
                assert not gen.any()                    # a lifted point exerts nothing
    assert sliding > 0 and creeping > 0


def _rigid_tipping_payload_kg(model, joints, axis, edge_m):
    """The payload at which the machine on a rigid footprint tips about the edge line `axis` = `edge_m`."""
    q = np.r_[np.zeros(6), joints]
    rot, origins, r_c = model._kinematics(q)[:3]
    payload = (origins[4] + rot[4] @ PAYLOAD_CENTRE_M)[axis]
    return float(np.sum(model.params.mass_kg * (r_c[:, axis] - edge_m)) / (edge_m - payload))


def _stands(model, joints, chi):
    """Static equilibrium of the chassis in z, phi1, phi2 (Newton warm-started at chi (3,); at rest the soil's
    forces are vertical, so x, y and the yaw stay 0), or None once it tips."""
    def residual(c):
        return model.bias_forces(np.r_[0.0, 0.0, c, 0.0, joints], np.zeros(10))[2:5]
    g = residual(chi)
    for _ in range(60):
        jac = np.empty((3, 3))
        for i in range(3):
            d = np.zeros(3)
            d[i] = 1e-8
            jac[:, i] = (residual(chi + d) - residual(chi - d)) / 2e-8
        step, a = np.linalg.solve(jac, -g), 1.0
        while a > 1e-4 and np.linalg.norm(residual(chi + a * step)) >= np.linalg.norm(g):
            a /= 2
        chi = chi + a * step
        g = residual(chi)
        if np.abs(g).max() < 1e-3:                     # N, at the precision of a 1e10 N/m^3 bed
            return chi
        if np.abs(chi[1:]).max() > 0.2:
            return None
    return None


@pytest.mark.parametrize('slew_rad, axis, edge_name', [(math.pi / 2, 0, 'side'), (0.0, 1, 'front')])
def test_tipping_payload_matches_the_rigid_footprints_statics(tmp_path, slew_rad, axis, edge_name):
    """On a stiff bed (k_s = 1e10 N/m^3, next to rigid) the payload in the bucket at which the machine tips
    over the side or the front is the rigid footprint's, to 2 %: the bed carries load out to the tracks'
    edges (issue 10: with Gauss points it lifted 16-18 % early)."""
    def stiff(data):
        data['foundation']['winkler']['subgrade_modulus_n_m3'] = 1e10
    m = model_with(tmp_path, stiff)
    f = m.params.foundation
    edge = (f.contact_points_m[:, axis].min() if edge_name == 'side' else f.contact_points_m[:, axis].max())
    joints = np.array([slew_rad, 0.3, 1.0, -0.4])
    rigid = _rigid_tipping_payload_kg(m, joints, axis, edge)
    assert 2000 < rigid < 8000
    chi = m.state_from_joints(joints)[2:5]
    for fraction in np.linspace(0.5, 0.98, 25):
        chi = _stands(m.with_payload(fraction * rigid, PAYLOAD_CENTRE_M), joints, chi)
        assert chi is not None, f'tipped at {fraction:.2f} of the rigid footprint\'s payload'
    assert _stands(m.with_payload(1.02 * rigid, PAYLOAD_CENTRE_M), joints, chi) is None


def test_the_beds_stiffness_and_roll_and_pitch_moments_are_the_continuous_beds(deformable):
    """Issue 20: the points across each track integrate x^2 over its width exactly (Simpson's rule on the
    edges and the middle), so the total stiffness, the roll stiffness sum k x^2 and the pitch stiffness sum k y^2
    are the continuous Winkler bed's: k_s A, k_s A (g^2/4 + w^2/12), k_s A l^2/12 per track (with two points on
    the edges, a trapezoid rule, sum k x^2 was 1.7316e8 against 1.6517e8)."""
    f = deformable.params.foundation
    data = read_yaml(config_dir() / 'excavator.yaml')['foundation']
    k_s = data['presets'][data['winkler']['soil']]['subgrade_modulus_n_m3']
    length, width, gauge = f.track_length_m, f.track_width_m, f.track_gauge_m
    area = 2 * length * width
    x, y, k = f.contact_points_m[:, 0], f.contact_points_m[:, 1], f.contact_stiffness_n_m
    assert k.sum() == pytest.approx(k_s * area, rel=1e-12)
    assert (k * x**2).sum() == pytest.approx(k_s * area * (gauge**2 / 4 + width**2 / 12), rel=1e-12)
    assert (k * x**2).sum() == pytest.approx(1.6517e8, rel=1e-4)
    assert (k * y**2).sum() == pytest.approx(k_s * area * length**2 / 12, rel=1e-12)
    assert np.abs(x).max() == pytest.approx(gauge / 2 + width / 2) and np.abs(y).max() == pytest.approx(length / 2)
