"""The model file: the packaged default reproduces the paper's Section 5 data; bad files fail clearly."""
from __future__ import annotations

import copy
import re
from pathlib import Path

import numpy as np
import pytest
import yaml

from excavator_dynamics import ConfigError, load_model
from excavator_dynamics.config import config_dir, read_yaml

PAPER = {'p1': 0.7, 'p2': 2.71, 'p3': 2.8, 'p4': 0.77, 'p5': 1.93, 'p6': 0.5, 'p7': 0.365, 'p8': 0.378,
         'p9': 0.5, 'delta1': 1.423, 'delta2': 0.0, 'delta3': 0.1222, 'gamma3_plus_gamma4': 0.1047 + 1.92}


@pytest.fixture(scope='module')
def default_data():
    return read_yaml(config_dir() / 'excavator.yaml')


def write(tmp_path: Path, data: dict) -> Path:
    path = tmp_path / 'model.yaml'
    path.write_text(yaml.safe_dump(data))
    return path


def test_default_model_carries_the_papers_section_5_values():
    model = load_model()
    derived = model.linkage_parameters()
    for name, value in PAPER.items():
        assert derived[name] == pytest.approx(value, abs=1e-8), name
    p = model.params
    np.testing.assert_allclose(p.mass_kg[2:], [1566.0, 735.0, 432.0])
    np.testing.assert_allclose(p.inertia_kg_m2[2:, 0, 0], [14250.6, 727.7, 224.6])
    np.testing.assert_allclose(np.linalg.norm(p.ell_m[1:4], axis=1), [0.05, 5.16, 2.59])
    np.testing.assert_allclose(np.linalg.norm(p.com_m[2:], axis=1), [2.71, 0.64, 0.65], atol=1e-8)
    assert np.linalg.norm(p.tip_m) == pytest.approx(1.33, abs=1e-8)
    # the angles of l_Ci from eta_i
    for i, angle in ((2, 0.2566), (3, 0.3316), (4, 0.3944)):
        c = p.com_m[i]
        assert np.arccos(c[1] / np.linalg.norm(c)) == pytest.approx(angle, abs=1e-8)


def test_the_papers_example_stays_inside_the_joint_ranges():
    lim = load_model().joint_limits_rad
    assert lim[1, 0] < -0.1744 < lim[1, 1] and lim[2, 0] < 0.436 < lim[2, 1]
    assert lim[3, 0] < 0.1744 * 27 - 0.7848 * 9 < 0.0 < lim[3, 1]


@pytest.mark.parametrize('path, value, message', [
    (('bodies', 'boom', 'mass_kg'), -3.0, 'bodies.boom.mass_kg: must be > 0, got -3.0'),
    (('bodies', 'arm', 'mass_kg'), 'heavy', "bodies.arm.mass_kg: must be a finite number, got 'heavy'"),
    (('bodies', 'bucket', 'inertia_kg_m2'), [[1.0, 0, 0], [0, 1.0, 0], [0, 0, 3.0]], 'triangle inequality'),
    (('bodies', 'bucket', 'inertia_kg_m2'), [[1.0, 2.0, 0], [2.0, 1.0, 0], [0, 0, 1.0]], 'positive definite'),
    (('bodies', 'platform', 'inertia_kg_m2'), [[1.0, 0.5, 0], [0, 1.0, 0], [0, 0, 1.0]], 'symmetric'),
    (('bodies', 'boom', 'com_m'), [0.0, 1.0], 'bodies.boom.com_m: must have shape (3,)'),
    (('cylinders', 'stroke_m', 'arm'), [3.0, 2.0], 'cylinders.stroke_m.arm: must be [min, max]'),
    (('cylinders', 'linkage_branch'), 0, 'cylinders.linkage_branch: must be 1 or -1'),
    (('foundation', 'winkler', 'soil'), 'peat', 'foundation.winkler.soil: must be one of'),
    (('foundation', 'linear', 'damping'), [1.0, 1, 1, 1, 1, -1], 'foundation.linear.damping: must be >= 0'),
])
def test_bad_fields_fail_with_a_message_naming_them(tmp_path, default_data, path, value, message):
    data = copy.deepcopy(default_data)
    node = data
    for key in path[:-1]:
        node = node[key]
    node[path[-1]] = value
    with pytest.raises(ConfigError, match=re.escape(message)):
        load_model(write(tmp_path, data))


def test_missing_field_is_named(tmp_path, default_data):
    data = copy.deepcopy(default_data)
    del data['bodies']['arm']['ell_m']
    with pytest.raises(ConfigError, match=r'model.yaml: bodies.arm.ell_m: missing'):
        load_model(write(tmp_path, data))


def test_infeasible_geometry_fails(tmp_path, default_data):
    data = copy.deepcopy(default_data)
    data['cylinders']['bucket_link_m'] = 0.05       # the four-bar cannot close
    with pytest.raises(ConfigError, match='four-bar'):
        load_model(write(tmp_path, data))
    data = copy.deepcopy(default_data)
    data['cylinders']['stroke_m']['arm'] = [1.9, 3.45]  # the arm could pass its singular position q3 = 0
    with pytest.raises(ConfigError, match='arm cylinder passes a singular position'):
        load_model(write(tmp_path, data))
    data = copy.deepcopy(default_data)
    data['initial_joint_positions_rad'] = [0.0, 1.4, 0.436, 0.0]
    with pytest.raises(ConfigError, match=r'initial_joint_positions_rad\[1\].*outside cylinders.stroke_m.boom'):
        load_model(write(tmp_path, data))


def test_unreadable_and_malformed_files(tmp_path):
    with pytest.raises(ConfigError, match='cannot read'):
        load_model(tmp_path / 'absent.yaml')
    bad = tmp_path / 'bad.yaml'
    bad.write_text('bodies: [unclosed\n')
    with pytest.raises(ConfigError, match='not valid YAML'):
        load_model(bad)
    bad.write_text('- a list\n')
    with pytest.raises(ConfigError, match='mapping at the top level'):
        load_model(bad)


def test_bad_foundation_name():
    with pytest.raises(ConfigError, match="foundation: must be one of rigid, deformable, got 'soft'"):
        load_model(foundation='soft')


def _box_moments(mass_kg: float, a_m: float, b_m: float, c_m: float) -> np.ndarray:
    """Principal moments of a solid box a (xi) x b (eta) x c (zeta) about its centre."""
    return mass_kg / 12.0 * np.array([b_m**2 + c_m**2, a_m**2 + c_m**2, a_m**2 + b_m**2])


def test_every_body_inertia_is_the_shape_the_model_file_documents():
    """Each inertia against the box or section its comment in config/excavator.yaml names (issue 10: the
    chassis had I_xi and I_eta swapped, its pitch inertia 2.4 times too small)."""
    text = (config_dir() / 'excavator.yaml').read_text()
    p = load_model().params
    for body in range(5):
        assert np.count_nonzero(p.inertia_kg_m2[body] - np.diag(np.diag(p.inertia_kg_m2[body]))) == 0
    moments = np.array([np.diag(i) for i in p.inertia_kg_m2])
    boxes = re.findall(r'solid box ([\d.]+) \(xi\) x ([\d.]+) \(eta\) x ([\d.]+) \(zeta\) m', text)
    assert len(boxes) == 2                              # chassis and platform
    for body, dims in enumerate(boxes):
        np.testing.assert_allclose(moments[body], _box_moments(p.mass_kg[body], *map(float, dims)), rtol=1e-4)
    sections = re.findall(r'section ([\d.]+) \(xi\) x ([\d.]+) \(zeta\) m', text)
    assert len(sections) == 2                           # boom and arm: beams along eta, the paper's I_xi
    for body, (a, c) in zip((2, 3), sections):
        a, c, m = float(a), float(c), p.mass_kg[body]
        np.testing.assert_allclose(moments[body, 1:],
                                   [m * (a * a + c * c) / 12, moments[body, 0] - m * (c * c - a * a) / 12],
                                   rtol=1e-3)
    # bucket: a box as wide as the cutting edge whose square eta-zeta section gives the paper's I_xi
    m, width = p.mass_kg[4], p.bucket_width_m
    side = np.sqrt(6.0 * moments[4, 0] / m)
    np.testing.assert_allclose(moments[4], _box_moments(m, width, side, side), rtol=1e-3)
    # C0 is the chassis box's centre, and the box rests on the ground (issue 10, item 7)
    assert p.foundation.ground_height_m == pytest.approx(-0.5 * float(boxes[0][2]))


def test_the_papers_boom_inertia_is_flagged_as_no_mass_within_the_boom_can_give_it(tmp_path, default_data):
    """Issue 20: I_C2xi2 = 14,250.6 kg m^2 on 1566 kg is a radius of gyration of 3.02 m about C2, more than the
    2.71 m from C2 to the boom's farther joint O2 (I <= m R^2 for mass within R). The default keeps the paper's
    value; the check names the boom only, and a boom of the same mass as a uniform rod O2 O3 passes."""
    from excavator_dynamics.dynamics.model_file import implausible_inertias

    p = load_model().params
    gyration = np.sqrt(p.inertia_kg_m2[2, 0, 0] / p.mass_kg[2])
    assert gyration == pytest.approx(3.017, abs=1e-3)
    assert np.linalg.norm(p.com_m[2]) == pytest.approx(2.71, abs=1e-6)      # C2 to O2, the farther joint
    assert np.linalg.norm(p.ell_m[2] - p.com_m[2]) < 2.71                   # C2 to O3
    messages = implausible_inertias(p)
    assert len(messages) == 1 and messages[0].startswith('bodies.boom.inertia_kg_m2: radius of gyration about '
                                                         'xi 3.02 m exceeds the body\'s extent from its mass '
                                                         'centre, 2.71 m')
    data = copy.deepcopy(default_data)
    rod = 1566.0 * 5.16**2 / 12                                          # a uniform rod as long as O2 O3
    data['bodies']['boom']['inertia_kg_m2'] = [[rod, 0.0, 0.0], [0.0, 79.6, 0.0], [0.0, 0.0, rod - 14.4]]
    assert implausible_inertias(load_model(write(tmp_path, data)).params) == []
