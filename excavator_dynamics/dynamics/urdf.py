"""URDF export of the serial tree chassis - platform - boom - arm - bucket, in REP 103 frames.

The paper's frames map to REP 103 by one constant rotation (docs/frames.md): x_rep = eta, y_rep = -xi,
z_rep = zeta. Each link frame sits at its joint O_i and is parallel to the paper's body frame mapped by
that rotation, so joint angles keep the paper's signs and values. `base_link` is at C0 (the chassis's mass
centre); `base_footprint` is fixed under it on the ground plane of the model file (ground_height_m);
`bucket_tip` is a fixed frame at K.

Every link is drawn (<visual>, and the same shape as <collision>) from the model file alone, no size of its
own (the hydraulic cylinders close kinematic loops, which URDF cannot express, so they are not drawn):

- chassis: the two tracks (foundation track length, width, gauge), bottom on the ground, as tall as the
  chassis's equivalent box; and that box itself at C0;
- platform: its equivalent box at C1;
- boom and arm: two bars O_i -> C_i -> O_i+1 (through the mass centre, so a banana boom looks like one),
  square in section with the side that gives the inertia about the bar's long axis (smallest moment);
- bucket: a box along O4 -> K, as wide as the cutting edge, half as deep as |O4 K|.

The equivalent box of a body is the solid box of its mass and principal moments (as RViz's inertia display
draws it): side_i = sqrt(6 (I_j + I_k - I_i) / m).
"""
from __future__ import annotations

import math
import os
from collections.abc import Sequence
from typing import TYPE_CHECKING
from xml.sax.saxutils import quoteattr

import numpy as np

from ..conventions import JOINT_AXES, JOINT_NAMES, R_REP_PAPER, FloatArray

if TYPE_CHECKING:
    from .model_file import ModelParameters

LINK_NAMES = ('base_link', 'platform', 'boom', 'arm', 'bucket')
#: The link that carries the chassis' inertia, fixed to the massless root ``base_link`` at its origin.
CHASSIS_LINK = 'chassis'
# Not modelled by the paper; URDF needs them on revolute joints. The node enforces its own command limits.
JOINT_EFFORT_LIMIT = 1.0e6
JOINT_VELOCITY_LIMIT = 2.0
#: name -> RGBA of the materials the links are drawn in.
MATERIALS = {'machine_yellow': '0.95 0.72 0.1 1', 'track_grey': '0.2 0.2 0.2 1', 'steel': '0.55 0.55 0.6 1'}
BUCKET_DEPTH_RATIO = 0.5   # the bucket box's depth over |O4 K| (a drawing choice: the paper gives no shell)


def _vec(v: FloatArray, digits: int = 12) -> str:
    return ' '.join(f'{x:.{digits}g}' for x in v)


def equivalent_box_m(mass_kg: float, inertia_kg_m2: FloatArray) -> FloatArray:
    """The sides (m, along the body frame's axes) of the solid box with this mass and centroidal inertia."""
    i = np.diag(inertia_kg_m2)
    # numpy's stubs: Any
    return np.sqrt(np.maximum(6.0 * (i.sum() - 2.0 * i) / mass_kg, 0.0))  # type: ignore[no-any-return]


def _shape(geometry: str, xyz: FloatArray, rpy: tuple[float, float, float], material: str) -> str:
    origin = f'<origin xyz="{_vec(xyz, 6)}" rpy="{_vec(np.array(rpy), 6)}"/>'
    return (f'    <visual>\n      {origin}\n      <geometry>{geometry}</geometry>\n'
            f'      <material name="{material}"/>\n    </visual>\n'
            f'    <collision>\n      {origin}\n      <geometry>{geometry}</geometry>\n    </collision>\n')


def _box(size_m: FloatArray, xyz: FloatArray, material: str, rpy: tuple[float, float, float] = (0, 0, 0)) -> str:
    return _shape(f'<box size="{_vec(size_m, 6)}"/>', xyz, rpy, material)


def _bar(a_rep: FloatArray, b_rep: FloatArray, width_m: float, height_m: float, material: str) -> str:
    """A box from a to b (REP 103 link frame): its x axis along b - a."""
    d = b_rep - a_rep
    yaw, pitch = math.atan2(d[1], d[0]), -math.atan2(d[2], math.hypot(d[0], d[1]))
    return _box(np.array([np.linalg.norm(d), width_m, height_m]), 0.5 * (a_rep + b_rep), material, (0.0, pitch, yaw))


def _link_shapes(p: ModelParameters) -> list[str]:
    """The <visual>/<collision> text of each link of LINK_NAMES (sizes from the model file, docstring above)."""
    rep = R_REP_PAPER
    f = p.foundation
    chassis_box = np.abs(rep) @ equivalent_box_m(p.mass_kg[0], p.inertia_kg_m2[0])
    track = np.array([f.track_length_m, f.track_width_m, chassis_box[2]])
    chassis = ''.join(_box(track, np.array([0.0, side * 0.5 * f.track_gauge_m, f.ground_height_m + 0.5 * track[2]]),
                           'track_grey') for side in (-1.0, 1.0))
    chassis += _box(chassis_box, np.zeros(3), 'machine_yellow')
    platform = _box(np.abs(rep) @ equivalent_box_m(p.mass_kg[1], p.inertia_kg_m2[1]), rep @ p.com_m[1],
                    'machine_yellow')
    bars = []
    for b in (2, 3):
        side = math.sqrt(6.0 * np.diag(p.inertia_kg_m2[b]).min() / p.mass_kg[b])   # I_long = m (2 s^2) / 12
        o, c, e = np.zeros(3), rep @ p.com_m[b], rep @ p.ell_m[b]
        bars.append(_bar(o, c, side, side, 'machine_yellow') + _bar(c, e, side, side, 'machine_yellow'))
    tip = rep @ p.tip_m
    bucket = _bar(np.zeros(3), tip, p.bucket_width_m, BUCKET_DEPTH_RATIO * float(np.linalg.norm(tip)), 'steel')
    return [chassis, platform, *bars, bucket]


def _inertial(mass: float, com_paper: FloatArray, inertia_paper: FloatArray) -> str:
    c = R_REP_PAPER @ com_paper
    i = R_REP_PAPER @ inertia_paper @ R_REP_PAPER.T
    return (f'    <inertial>\n      <origin xyz="{_vec(c)}" rpy="0 0 0"/>\n      <mass value="{mass:.12g}"/>\n'
            f'      <inertia ixx="{i[0, 0]:.12g}" ixy="{i[0, 1]:.12g}" ixz="{i[0, 2]:.12g}" '
            f'iyy="{i[1, 1]:.12g}" iyz="{i[1, 2]:.12g}" izz="{i[2, 2]:.12g}"/>\n    </inertial>\n')


def _fixed(name: str, parent: str, child: str, xyz: FloatArray, rpy: FloatArray | None = None) -> str:
    turn = '0 0 0' if rpy is None or not np.any(rpy) else _vec(np.asarray(rpy, dtype=float))
    return (f'  <link name="{child}"/>\n  <joint name="{name}" type="fixed">\n    <parent link="{parent}"/>\n'
            f'    <child link="{child}"/>\n    <origin xyz="{_vec(xyz)}" rpy="{turn}"/>\n  </joint>\n')


def model_to_urdf(p: ModelParameters, mass: FloatArray, com: FloatArray, inertia: FloatArray,
                  joint_limits_rad: FloatArray, *, robot_name: str = 'excavator',
                  extra_frames: Sequence[tuple[str, str, FloatArray, FloatArray]] = ()) -> str:
    """A model as a URDF string: masses, centroidal inertias, joint axes, stroke-derived limits, shapes.

    Args:
        p: the model's parameters (``ExcavatorModel.params``).
        mass, com, inertia: each body's mass (kg), centre of mass (m) and centroidal inertia (kg m^2), as the
            model holds them (its payload included).
        joint_limits_rad: (4, 2), the joints' ranges.
        extra_frames: more fixed frames (the sensors' mounts): (child link, parent link, xyz (m), rpy (rad)),
            in the parent link's frame; each a fixed joint ``<child>_joint``.

    The text depends on the model file's contents and name only, not on where it is installed.
    """
    source = os.path.basename(p.source).replace('--', '-')
    parts = [f'<?xml version="1.0"?>\n<robot name={quoteattr(robot_name)}>\n',
             f'  <!-- generated by excavator_dynamics from its model file {source} -->\n']
    parts += [f'  <material name="{name}"><color rgba="{rgba}"/></material>\n' for name, rgba in MATERIALS.items()]
    # The root is massless (KDL's and robot_state_publisher's convention); the chassis' inertia is on a child
    # fixed at the root's origin.
    for b, (link, shapes) in enumerate(zip(LINK_NAMES, _link_shapes(p), strict=True)):
        inertial = '' if b == 0 else _inertial(mass[b], com[b], inertia[b])
        parts.append(f'  <link name="{link}">\n' + inertial + shapes + '  </link>\n')
    parts.append(f'  <link name="{CHASSIS_LINK}">\n' + _inertial(mass[0], com[0], inertia[0]) + '  </link>\n'
                 f'  <joint name="{CHASSIS_LINK}_joint" type="fixed">\n    <parent link="{LINK_NAMES[0]}"/>\n'
                 f'    <child link="{CHASSIS_LINK}"/>\n    <origin xyz="0 0 0" rpy="0 0 0"/>\n  </joint>\n')
    for i, joint in enumerate(JOINT_NAMES, start=1):
        origin = R_REP_PAPER @ p.ell_m[i - 1]
        axis = R_REP_PAPER @ JOINT_AXES[i]
        lo, hi = joint_limits_rad[i - 1]
        kind = 'continuous' if not np.isfinite(lo) else 'revolute'
        limit = (f'    <limit effort="{JOINT_EFFORT_LIMIT:g}" velocity="{JOINT_VELOCITY_LIMIT:g}"'
                 + (f' lower="{lo:.12g}" upper="{hi:.12g}"' if kind == 'revolute' else '') + '/>\n')
        parts.append(f'  <joint name="{joint}" type="{kind}">\n    <parent link="{LINK_NAMES[i - 1]}"/>\n'
                     f'    <child link="{LINK_NAMES[i]}"/>\n    <origin xyz="{_vec(origin)}" rpy="0 0 0"/>\n'
                     f'    <axis xyz="{_vec(axis)}"/>\n' + limit + '  </joint>\n')
    parts.append(_fixed('bucket_tip_joint', 'bucket', 'bucket_tip', R_REP_PAPER @ p.tip_m))
    parts.append(_fixed('base_footprint_joint', 'base_link', 'base_footprint',
                        np.array([0.0, 0.0, p.foundation.ground_height_m])))
    for child, parent, xyz, rpy in extra_frames:
        parts.append(_fixed(f'{child}_joint', parent, child, np.asarray(xyz, dtype=float), rpy))
    parts.append('</robot>\n')
    return ''.join(parts)
