"""IMUs fixed on the links: the specific force and the angular rate at the sensor's frame, from the
model's recursive kinematics (those of :meth:`ExcavatorModel.point_motions`), through the errors of
:mod:`.noise`; all the IMUs of a sample time in one compiled call (:mod:`.kernel`). No ROS import.

The sensor frame S sits on body p at ``xyz_m``, turned by ``rpy_rad``, both in the body's URDF link frame L
(REP 103). L is the paper's body frame mapped by R_rep_paper (docs/frames.md), so the rotation paper body
frame <- S is ``R_BS = R_REP_PAPER^T R(rpy)``. What an ideal IMU measures, in S:

    angular rate     w_S = R_BS^T w_B                     (w_B: the body's angular velocity, body frame)
    specific force   f_S = R_BS^T R_WB^T (a_W - g_W)      (a_W: the point's acceleration, g_W = (0, 0, -g))

(computed in the body frame: R_WB^T a_W is the point's acceleration a_B of the partial-velocity forms).
"""
from __future__ import annotations

from collections.abc import Sequence
from typing import NamedTuple

import numpy as np

from ..conventions import R_REP_PAPER, given_record
from .config import ImuConfig, ImuMount
from .kernel import imu_constants, imu_measure
from .messages import MessageLayout, SampleTime, message_chunk
from .noise import TriadBank, TriadErrors

_IDEAL = np.full(1, -1.0)                   # the kernel's errors of ideal values: no draw taken, none to take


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


class ImuSamples(SampleTime):
    """One sample time of an :class:`ImuArray`: each IMU's :class:`ImuSample`, made when read from the
    (2m, 3) ``values`` (rows 0..m-1 the angular rates, m..2m-1 the specific forces) that the compiled call
    wrote; of an array that knows its messages (:meth:`ImuArray.write_messages`), ``messages``: each IMU's
    message bytes, which that call wrote too (a :class:`~.messages.SampleTime`), and sent to their sinks
    (``published``) if the array has them (:meth:`ImuArray.publish_through`)."""

    __slots__ = ('array', 'values')

    def __init__(self, array: ImuArray, stamp_ns: int, values: np.ndarray,
                 messages: tuple[memoryview, ...] | None = None) -> None:
        super().__init__(array.keys, stamp_ns, messages)
        self.array, self.values = array, values

    def _sample(self, i: int) -> ImuSample:
        a, m = self.array, len(self.keys)
        return ImuSample(a.keys[i], self.stamp_ns, a.frames[i], self.values[i], self.values[m + i], a.gyro_variance,
                         a.accel_variance)


class ImuArray:
    """The IMUs of an :class:`ImuConfig`, on one model: their ideal values and their measurements.

    A sample time costs one compiled call (:func:`.kernel.imu_measure`: the kinematics, the values, their
    messages' bytes) for all the IMUs, their gyroscopes' and accelerometers' errors included (a
    :class:`~.noise.TriadBank`'s model, its draws and state), whatever the number of IMUs.
    """

    def __init__(self, config: ImuConfig, model, seed: np.random.SeedSequence) -> None:
        self.config = config
        self.model = model
        self.mounts: tuple[ImuMount, ...] = config.mounts
        self.bodies = np.array([m.body_index for m in self.mounts], dtype=np.int64)
        self.r_bs = np.array([R_REP_PAPER.T @ rpy_matrix(m.rpy_rad) for m in self.mounts]).reshape(-1, 3, 3)
        self.points = np.array([R_REP_PAPER.T @ m.xyz_m for m in self.mounts]).reshape(-1, 3)
        seeds = seed.spawn(len(self.mounts))
        errors = [tuple(TriadErrors(e, config.rate_hz, s, noise=config.noise) for e, s in
                        zip((config.gyro, config.accel), ss.spawn(2), strict=True))
                  for ss in seeds]
        m = len(self.mounts)
        #: the gyroscopes (rows 0..m-1) and the accelerometers (m..2m-1), their errors in one bank
        self.bank = TriadBank([g for g, _ in errors] + [a for _, a in errors])
        self.keys = tuple(f'imu_{mo.body}' for mo in self.mounts)
        self.frames = tuple(mo.frame_id for mo in self.mounts)
        self.gyro_variance = errors[0][0].sigma_white ** 2 if m else 0.0
        self.accel_variance = errors[0][1].sigma_white ** 2 if m else 0.0
        #: (a C function's address, a context per IMU) that each message goes to (:meth:`publish_through`)
        self._sinks: tuple[int, tuple[int, ...]] | None = None
        self.write_messages(None)

    def publish_through(self, function_address: int | None, contexts: Sequence[int] = ()) -> None:
        """From now on, have the compiled call that measures a sample time at its release (:meth:`take`) hand
        each IMU's message bytes to ``int32 function(contexts[i], message, 0)`` (:func:`.kernel.imu_measure`'s
        sinks: the node's publishers through rcl), once the array writes its messages (:meth:`write_messages`);
        None: no more."""
        if function_address is not None and len(contexts) != len(self.mounts):
            raise ValueError(f'ImuArray.publish_through: {len(contexts)} contexts for {len(self.mounts)} IMUs')
        self._sinks = None if function_address is None else (int(function_address), tuple(map(int, contexts)))
        self.write_messages(self._messages)

    @property
    def sinks(self) -> tuple[int, tuple[int, ...]] | None:
        """(the function's address, the contexts) of :meth:`publish_through`, or None."""
        return self._sinks

    def write_messages(self, messages: MessageLayout | None) -> None:
        """From now on, write each sample time (:meth:`take`) into a copy of ``messages``' template as well, in
        the same compiled call (:attr:`ImuSamples.messages`; the numbers' slots in the C order of the (2m, 3)
        values), and hand them to the sinks (:meth:`publish_through`); None: no more."""
        self._messages = messages
        sinks = self._sinks if messages is not None else None
        #: whether :meth:`take` sends its messages to sinks (both set: one load in the hot path)
        self._sending = sinks is not None
        #: where a sample time's values start in its place (float64s): after its messages' bytes
        self._values_at = at = 0 if messages is None else len(messages.template) // 8
        none = np.zeros(0, dtype=np.int64)
        # what the kernel needs of the model and the mounts, once: its kinematics (no payload changes them),
        # the point from the body's mass centre C_p (C0 for the chassis), R_BS^T, the triads' constants and
        # where a sample time goes in its place
        self._imu = imu_constants(self.model.bound_parameters, self.bodies,
                                  self.points - self.model.mass_centres_m[self.bodies],
                                  np.transpose(self.r_bs, (0, 2, 1)), float(self.model.params.gravity_m_s2),
                                  self.bank.matrix, self.bank.consts, at,
                                  none if messages is None else messages.f8_dst,
                                  none if messages is None else messages.stamp_dst,
                                  0 if sinks is None else sinks[0],
                                  () if sinks is None or messages is None else
                                  tuple((c, a, b) for c, (a, b) in zip(sinks[1], messages.spans, strict=True)))
        #: the next sample times' places, popped from the end: (the buffer's float64 view, the place's offset,
        #: the sample time that reads it)
        self._rows: list[tuple[np.ndarray, int, ImuSamples]] = []

    def _chunk(self) -> list[tuple[np.ndarray, int, ImuSamples]]:
        """The next sample times' places (:attr:`_rows`): the messages' bytes (:meth:`write_messages`) and the
        values after them, allocated at once and never reused (so a sample's values and bytes stay its own),
        each with the :class:`ImuSamples` that reads them: a list's pop where a np.empty costs 15 µs after the
        physics thread's sleep (docs/performance.md)."""
        m, at = len(self.mounts), self._values_at
        return [(f8, offset, ImuSamples(self, 0, f8[offset + at:offset + at + 6 * m].reshape(2 * m, 3), views))
                for f8, offset, views in message_chunk(self._messages, 6 * m)]

    def sensor_pose(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Each sensor frame's rotation (m, 3, 3; S -> world) and origin (m, 3) in the paper's world frame,
        from the body poses alone (no velocities): what the finite-difference test differentiates."""
        poses = self.model.body_poses(q)
        rot = np.array([poses[b].rotation @ r for b, r in zip(self.bodies, self.r_bs, strict=True)])
        pos = np.array([poses[b].origin_m + poses[b].rotation @ p for b, p in zip(self.bodies, self.points,
                                                                                   strict=True)])
        return rot.reshape(-1, 3, 3), pos.reshape(-1, 3)

    def take(self, stamp_ns: int, ring: np.ndarray, period: int, step: int, *, errors: bool = True,
             send: bool = True) -> ImuSamples | None:
        """Every IMU's measurement at the recorded physics step ``step`` (the sensors' record ``ring`` of
        ``period``: the suite's), stamped ``stamp_ns``, in one compiled call (:func:`.kernel.imu_measure`),
        which writes the messages' bytes too once :meth:`write_messages` told it where, and with ``send`` hands
        them to the sinks (:meth:`publish_through`; the samples' ``published``); with ``errors``, their errors
        advance. None, with nothing advanced, if the row holds another step or its state is not finite;
        RuntimeError, naming the topic, if a sink returned non-zero."""
        rows = self._rows
        if not rows:
            rows = self._rows = self._chunk()
        place = rows.pop()
        f8, offset, samples = place
        bank = self.bank
        state = bank.kernel_state if errors else _IDEAL
        send = send and self._sending
        taken = imu_measure(ring, period, step, self._imu, state, f8, offset, stamp_ns, send)
        if taken == 2:                  # the block's draws all taken: the next block
            bank.refill()
            taken = imu_measure(ring, period, step, self._imu, bank.kernel_state, f8, offset, stamp_ns, send)
        if taken == 1:
            rows.append(place)          # unused: the next sample time's
            return None
        if taken:
            raise RuntimeError(f'ImuArray.take: the sink of {self.keys[taken - 3]} returned an error (step {step})')
        samples.stamp_ns, samples.published = stamp_ns, send
        return samples

    def ideal(self, q: np.ndarray, qd: np.ndarray, qdd: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(angular rate (m, 3), specific force (m, 3)) in each sensor frame, without errors."""
        samples = self.take(0, given_record(q, qd, qdd), 1, 0, errors=False, send=False)
        if samples is None:
            raise ValueError('ImuArray.ideal: the state (q, qd, qdd) is not finite')
        m = len(self.mounts)
        return samples.values[:m], samples.values[m:]

    def sample(self, stamp_ns: int, q: np.ndarray, qd: np.ndarray, qdd: np.ndarray) -> ImuSamples | None:
        """Every IMU's measurement at the given state (q, qd, qdd), stamped ``stamp_ns`` (:meth:`take`)."""
        return self.take(stamp_ns, given_record(q, qd, qdd), 1, 0, send=False)

    def state(self) -> list:
        """[[gyro state, accel state]] per IMU: each a :meth:`TriadErrors.state`."""
        states = self.bank.state()
        m = len(self.mounts)
        return [[states[j], states[m + j]] for j in range(m)]

    def set_state(self, state: list) -> None:
        self.bank.set_state([g for g, _ in state] + [a for _, a in state])
