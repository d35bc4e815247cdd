"""Cycle times at full lever, no load, through the hydraulic circuit: the service manuals' cylinder-speed checks.

Each check runs the public :class:`~excavator_dynamics.sim.simulator.Simulator` with ``actuation='hydraulic'``
on the rigid foundation, from rest in the pose of Caterpillar's "Cylinder Speed - Check" (Testing and
Adjusting manuals of the 312F, 320/323 and 323F; the same procedure throughout), one spool at full lever:

- boom up / down: arm and bucket cylinders fully retracted (arm out, bucket open), the bucket tip on the
  ground; up until the boom cylinder is fully extended, down from there until the tip is back on the ground;
- arm in / out: the boom level (O2 O3 horizontal, q2 = 0), the bucket cylinder fully extended (curled); the
  arm cylinder from fully retracted to fully extended (in) and back (out);
- bucket curl / dump: the boom level, the arm vertical (q3 = pi/2 at q2 = 0); the bucket cylinder from fully
  retracted to fully extended (curl) and back (dump);
- swing 180 deg from rest: the boom level, the arm vertical, the bucket curled (our pose: the manuals'
  figure is not given in words); until the slew has turned pi.

"Fully" is within :data:`END_TOLERANCE_M` of the stroke's end: the manuals leave out the cushion at the end.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.optimize import brentq

from ..conventions import FloatArray
from ..dynamics.model import ExcavatorModel
from ..hydraulics.parameters import FUNCTION_NAMES
from .simulator import Simulator

#: The last part of a stroke the times leave out (a cylinder's end cushion).
END_TOLERANCE_M = 0.01
#: The checks, in the order printed.
CYCLES = ('boom_up', 'boom_down', 'arm_in', 'arm_out', 'bucket_curl', 'bucket_dump', 'swing_180')
BOOM, ARM, BUCKET = 0, 1, 2     # cylinder index (joint index - 1)


@dataclass(frozen=True)
class Check:
    pose: FloatArray        # (4,) joint positions at the start, rad
    function: str           # the spool at full lever (hydraulics.parameters.FUNCTION_NAMES)
    lever: float            # +1 or -1
    cylinder: int           # the cylinder whose length ends the check; -1: the slew
    target: float           # the cylinder length (m) or the slew angle turned (rad) that ends it


def _retracted(model: ExcavatorModel, q: FloatArray, c: int) -> float:
    """The joint angle of cylinder c's joint at which that cylinder is fully retracted (q otherwise as given)."""
    lim = model.joint_limits_rad[c + 1]
    lengths = []
    for angle in lim:
        qq = q.copy()
        qq[c + 1] = angle
        lengths.append(model.cylinder_lengths(qq)[c])
    return float(lim[int(np.argmin(lengths))])


def _extended(model: ExcavatorModel, q: FloatArray, c: int) -> float:
    lim = model.joint_limits_rad[c + 1]
    r = _retracted(model, q, c)
    return float(lim[1] if r == lim[0] else lim[0])


def checks(model: ExcavatorModel) -> dict[str, Check]:
    """Every check's start pose, spool, lever and end (see the module's docstring), keyed as :data:`CYCLES`."""
    strokes = model.params.stroke_m
    lo, hi = strokes[:, 0] + END_TOLERANCE_M, strokes[:, 1] - END_TOLERANCE_M
    ground = model.params.foundation.ground_height_m
    # boom: arm and bucket retracted, the tip on the ground
    q = np.zeros(4)
    q[2] = _retracted(model, q, ARM)
    q[3] = _retracted(model, q, BUCKET)
    lim = model.joint_limits_rad[1]

    def tip_height(angle: float) -> float:
        return float(model.bucket_tip(np.r_[q[:1], angle, q[2:]], np.zeros(4))[0][2] - ground)

    q_ground = q.copy()
    q_ground[1] = brentq(tip_height, lim[0], lim[1], xtol=1e-10)
    q_up = q_ground.copy()
    q_up[1] = _extended(model, q_up, BOOM)
    s_ground = float(model.cylinder_lengths(q_ground)[BOOM])
    # arm: boom level, bucket curled
    q_arm = np.zeros(4)
    q_arm[3] = _extended(model, q_arm, BUCKET)
    q_arm_out = q_arm.copy()
    q_arm_out[2] = _retracted(model, q_arm, ARM)
    q_arm_in = q_arm.copy()
    q_arm_in[2] = _extended(model, q_arm, ARM)
    # bucket: boom level, arm vertical
    q_bucket = np.array([0.0, 0.0, np.pi / 2, 0.0])
    q_open = q_bucket.copy()
    q_open[3] = _retracted(model, q_bucket, BUCKET)
    q_curled = q_bucket.copy()
    q_curled[3] = _extended(model, q_bucket, BUCKET)
    return {
        'boom_up': Check(q_ground, 'boom', 1.0, BOOM, hi[BOOM]),
        'boom_down': Check(q_up, 'boom', -1.0, BOOM, s_ground),
        'arm_in': Check(q_arm_out, 'arm', 1.0, ARM, hi[ARM]),
        'arm_out': Check(q_arm_in, 'arm', -1.0, ARM, lo[ARM]),
        'bucket_curl': Check(q_open, 'bucket', 1.0, BUCKET, hi[BUCKET]),
        'bucket_dump': Check(q_curled, 'bucket', -1.0, BUCKET, lo[BUCKET]),
        'swing_180': Check(q_curled, 'slew', 1.0, -1, np.pi),
    }


def cycle_time(model: ExcavatorModel, name: str, *, rate_hz: float = 1000.0, timeout_s: float = 20.0) -> float:
    """One check's time (s) at full lever from rest: see the module's docstring for the poses.

    Raises:
        ValueError: an unknown check, or the motion did not end within ``timeout_s`` of sim time.
    """
    if name not in CYCLES:
        raise ValueError(f'cycle_time: name must be one of {", ".join(CYCLES)}, got {name!r}')
    if model.dof != 4:
        raise ValueError('cycle_time: needs the rigid-foundation model (4 DOF)')
    check = checks(model)[name]
    sim = Simulator(model, rate_hz=rate_hz, initial_joint_positions=check.pose, actuation='hydraulic')
    spools = np.zeros(4)
    spools[FUNCTION_NAMES.index(check.function)] = check.lever     # the Simulator's spool order
    sim.valve_command(spools)
    q0 = sim.q.copy()
    for step in range(1, int(round(timeout_s * rate_hz)) + 1):
        sim.step()
        if check.cylinder < 0:
            done = sim.q[0] - q0[0] >= check.target
        else:
            s = model.cylinder_lengths(sim.q)[check.cylinder]
            done = s >= check.target if check.lever > 0 else s <= check.target
        if done:
            return step / rate_hz
    raise ValueError(f'cycle_time: {name} did not end within {timeout_s} s of sim time at full lever')


def cycle_times(model: ExcavatorModel, *, rate_hz: float = 1000.0) -> dict[str, float]:
    """Every check's time (s), in the order of :data:`CYCLES`."""
    return {name: cycle_time(model, name, rate_hz=rate_hz) for name in CYCLES}
