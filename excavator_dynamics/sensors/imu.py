"""IMUs fixed on the links: the specific force and the angular rate at the sensor's frame, from the
model's kinematics (:meth:`ExcavatorModel.point_motions`), through the errors of :mod:`.noise`. No ROS import.

The sensor frame S sits on body p at ``xyz_m``, turned by ``rpy_rad``, both in the body's URDF link frame L
(REP 103). L is the paper's body frame mapped by R_rep_paper (docs/frames.md), so the rotation paper body
frame <- S is ``R_BS = R_REP_PAPER^T R(rpy)``. What an ideal IMU measures, in S:

    angular rate     w_S = R_BS^T w_B                     (w_B: the body's angular velocity, body frame)
    specific force   f_S = R_BS^T R_WB^T (a_W - g_W)      (a_W: the point's acceleration, g_W = (0, 0, -g))
"""
from __future__ import annotations

from typing import NamedTuple

import numpy as np

from ..conventions import R_REP_PAPER
from .config import ImuConfig, ImuMount
from .noise import TriadBank, TriadErrors


def rpy_matrix(rpy: np.ndarray) -> np.ndarray:
    """URDF's fixed-axis roll, pitch, yaw: R = Rz(yaw) Ry(pitch) Rx(roll)."""
    r, p, y = (float(v) for v in rpy)
    cr, sr, cp, sp, cy, sy = np.cos(r), np.sin(r), np.cos(p), np.sin(p), np.cos(y), np.sin(y)
    return np.array([[cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
                     [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
                     [-sp, cp * sr, cp * cr]])


class ImuSample(NamedTuple):
    """One IMU's measurement in its frame: stamped at the state it was taken from."""

    key: str                        # the topic key (recording/topics.py)
    stamp_ns: int
    frame_id: str
    angular_velocity_rad_s: np.ndarray      # (3,)
    linear_acceleration_m_s2: np.ndarray    # (3,) specific force
    gyro_variance: float                    # (rad/s)^2 per axis: the white noise's at the rate
    accel_variance: float


def _negative_skew(v: np.ndarray) -> np.ndarray:
    """The matrix of x -> x cross v (= -[v]x x)."""
    return np.array([[0.0, v[2], -v[1]], [-v[2], 0.0, v[0]], [v[1], -v[0], 0.0]])


class ImuArray:
    """The IMUs of an :class:`ImuConfig`, on one model: their ideal values and their measurements.

    A sample time costs one kinematics call and a few numpy operations on the (m, 3) arrays of all the
    IMUs (:meth:`ideal`), and one :class:`~.noise.TriadBank` call for all their gyroscopes and
    accelerometers, whatever the number of IMUs.
    """

    def __init__(self, config: ImuConfig, model, seed: np.random.SeedSequence) -> None:
        self.config = config
        self.model = model
        self.mounts: tuple[ImuMount, ...] = config.mounts
        self.bodies = np.array([m.body_index for m in self.mounts], dtype=np.int64)
        self.r_bs = np.array([R_REP_PAPER.T @ rpy_matrix(m.rpy_rad) for m in self.mounts]).reshape(-1, 3, 3)
        self.points = np.array([R_REP_PAPER.T @ m.xyz_m for m in self.mounts]).reshape(-1, 3)
        self.gravity = np.array([0.0, 0.0, -model.params.gravity_m_s2])
        seeds = seed.spawn(len(self.mounts))
        errors = [tuple(TriadErrors(e, config.rate_hz, s, noise=config.noise) for e, s in
                        zip((config.gyro, config.accel), ss.spawn(2), strict=True))
                  for ss in seeds]
        m = len(self.mounts)
        #: the gyroscopes (rows 0..m-1) and the accelerometers (m..2m-1), their errors in one bank
        self.bank = TriadBank([g for g, _ in errors] + [a for _, a in errors])
        self.keys = tuple(f'imu_{mo.body}' for mo in self.mounts)
        self.gyro_variance = errors[0][0].sigma_white ** 2 if m else 0.0
        self.accel_variance = errors[0][1].sigma_white ** 2 if m else 0.0
        # what ideal() needs of the mounts, once: the point from the body's mass centre C_p (C0 for the
        # chassis), x -> x cross r as matrices, R_BS^T for the rates and the forces stacked
        self._r = self.points - model.mass_centres_m[self.bodies]
        self._cross_r = np.array([_negative_skew(v) for v in self._r]).reshape(-1, 3, 3)
        r_sb = np.ascontiguousarray(np.transpose(self.r_bs, (0, 2, 1)))
        self._r_sb2 = np.concatenate((r_sb, r_sb))
        self._g = float(model.params.gravity_m_s2)

    def sensor_pose(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Each sensor frame's rotation (m, 3, 3; S -> world) and origin (m, 3) in the paper's world frame,
        from the body poses alone (no velocities): what the finite-difference test differentiates."""
        poses = self.model.body_poses(q)
        rot = np.array([poses[b].rotation @ r for b, r in zip(self.bodies, self.r_bs, strict=True)])
        pos = np.array([poses[b].origin_m + poses[b].rotation @ p for b, p in zip(self.bodies, self.points,
                                                                                   strict=True)])
        return rot.reshape(-1, 3, 3), pos.reshape(-1, 3)

    def ideal_stacked(self, q: np.ndarray, qd: np.ndarray, qdd: np.ndarray) -> np.ndarray:
        """(2m, 3): the angular rates (rows 0..m-1) and the specific forces (m..2m-1) in each sensor frame,
        without errors, from the recursive kinematics as :meth:`ExcavatorModel.point_motions` has them, in
        the body frame: ``a_S = a_C + eps x r + omega x (omega x r)``, ``f_B = a_S - R_WB^T g_W``."""
        rot, _, _, omega, jw, jv, eps_b, acc_b = self.model.kinematics_terms(q, qd)
        b, r = self.bodies, self._r
        w = omega[b]
        eps = jw[b] @ qdd + eps_b[b]
        a = jv[b] @ qdd + acc_b[b]
        # omega x (omega x r) = omega (omega . r) - r |omega|^2; g_W = (0, 0, -g): -R^T g_W is g times R's last row
        f = (a + (self._cross_r @ eps[:, :, None])[:, :, 0] + w * (w * r).sum(1)[:, None]
             - r * (w * w).sum(1)[:, None] + self._g * rot[b, 2, :])
        return (self._r_sb2 @ np.concatenate((w, f))[:, :, None])[:, :, 0]

    def ideal(self, q: np.ndarray, qd: np.ndarray, qdd: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(angular rate (m, 3), specific force (m, 3)) in each sensor frame, without errors."""
        both = self.ideal_stacked(np.asarray(q, dtype=float), np.asarray(qd, dtype=float),
                                  np.asarray(qdd, dtype=float))
        m = len(self.mounts)
        return both[:m], both[m:]

    def sample(self, stamp_ns: int, q: np.ndarray, qd: np.ndarray, qdd: np.ndarray) -> list[ImuSample]:
        measured = self.bank.apply(self.ideal_stacked(q, qd, qdd))
        m = len(self.mounts)
        gv, av = self.gyro_variance, self.accel_variance
        return [ImuSample(key, stamp_ns, mount.frame_id, measured[j], measured[m + j], gv, av)
                for j, (key, mount) in enumerate(zip(self.keys, self.mounts, strict=True))]

    def state(self) -> list:
        """[[gyro state, accel state]] per IMU: each a :meth:`TriadErrors.state`."""
        states = self.bank.state()
        m = len(self.mounts)
        return [[states[j], states[m + j]] for j in range(m)]

    def set_state(self, state: list) -> None:
        self.bank.set_state([g for g, _ in state] + [a for _, a in state])
