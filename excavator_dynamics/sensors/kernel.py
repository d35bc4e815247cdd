"""The sensors' compiled calls, one a sample time, each reading the state of its physics step from the
sensors' record (conventions.record_offsets), which the simulator's steps wrote. The IMU array's,
:func:`imu_measure`: every IMU's ideal angular rate and specific force from the recursive kinematics' terms,
then every gyroscope's and accelerometer's errors (:class:`~.noise.TriadBank`'s model, the same operations
in the same order), written into their messages' bytes as well: one call a sample time (after a sleep of the
physics thread each Python-level call costs tens of µs: docs/performance.md). :func:`antenna_enu`: the GNSS
antennas' positions. These check that the row is the step's and the state finite (a divergence gives no
samples). The IMUs' call also hands each message's bytes to a *sink*, a C function it is given the address of
(:func:`_call_sink`), so that a sample time is published from the call that measures it; the node gives it rcl's
``rcl_publish_serialized_message`` and its publishers (ros/publication.py), this layer knows only the call's
form. numba, compiled by ``excavator warm``'s ``sensors`` job; no ROS import."""
from __future__ import annotations

from collections.abc import Callable
from typing import Any, cast

import numpy as np
from llvmlite import ir
from numba import types
from numba.extending import intrinsic

from ..conventions import FloatArray
from ..dynamics.jit import njit
from ..dynamics.kernel import _kinematics_into, workspace_size
from ..dynamics.packing import unpack
from ..dynamics.views import keep_alive, window

#: the columns of :func:`imu_measure`'s ``consts`` (one row a triad)
TURN_ON, PHI, GM_DRIVE, RW_STEP, SIGMA_WHITE, RANGE, RESOLUTION, NOISE = 0, 3, 4, 5, 6, 7, 8, 9
CONST_COLUMNS = 10
#: the uint64 words of a sink's message: rcutils_uint8_array_t (= rcl_serialized_message_t): the bytes'
#: address, their length, the capacity, then the allocator (five pointers, unused by a publish)
SINK_MESSAGE_WORDS = 8


def _call_sink_typing(typingctx: Any, function: Any, context: Any, message: Any) -> tuple[Any, Any] | None:
    """:func:`_call_sink`'s typing and code: three 64-bit integers in, an int32 out."""
    if not all(isinstance(a, types.Integer) and getattr(a, 'bitwidth', 0) == 64 for a in (function, context, message)):
        return None
    sig = types.int32(function, context, message)

    def codegen(context_: Any, builder: Any, signature: Any, args: Any) -> Any:
        i64 = ir.IntType(64)
        callee = builder.inttoptr(args[0], ir.FunctionType(ir.IntType(32), [i64, i64, i64]).as_pointer())
        return builder.call(callee, [args[1], args[2], ir.Constant(i64, 0)])
    return sig, codegen


#: ``int32 function(context, message, 0)``, the C function at the address ``function`` (three 64-bit
#: arguments: rcl_publish_serialized_message(publisher, serialized message, allocation)'s form), in compiled code
_call_sink = cast(Callable[[int, int, int], int], intrinsic(_call_sink_typing))


def imu_constants(p: FloatArray, bodies: np.ndarray, r: FloatArray, r_sb: FloatArray, gravity: float,
                  matrix: FloatArray, consts: FloatArray, values_at: int, value_slots: np.ndarray,
                  stamp_slots: np.ndarray, sink_function: int = 0, sinks: tuple[tuple[int, int, int], ...] = ()
                  ) -> FloatArray:
    """m IMUs' constants in one array, :func:`imu_measure`'s ``imu``: the model's bound parameters ``p`` (its
    kinematics), then m, where a sample time's values go in its place of the buffer (``values_at``, float64s
    from the place's start; also at ``value_slots``, the C order of the (2m, 3) values, and its stamp at the
    uint32 ``stamp_slots``, m seconds then m nanoseconds: its messages' numbers, none without messages), each
    IMU's place ``r`` (m, 3) from its body's mass centre, ``r_sb`` (m, 3, 3) = R_BS^T, the 2m triads'
    ``matrix`` (2m, 3, 3) and ``consts`` (2m, :data:`CONST_COLUMNS`), each IMU's body and gravity, then the
    sinks: each message's (context, first byte, end) in the place and ``sink_function``'s address (none: no
    sink; the addresses' bits as float64s); the last number is where the IMUs' part starts (one array: numba
    checks and converts every array argument of a call from Python, tens of µs after the physics thread's
    sleep)."""
    m = len(bodies)
    addresses = np.array([sink_function, *(c for c, _, _ in sinks)], dtype=np.uint64).view(np.float64)
    part = np.concatenate([[m, values_at, np.size(value_slots), np.size(stamp_slots)], np.ravel(r), np.ravel(r_sb),
                           np.ravel(matrix), np.ravel(consts), np.asarray(bodies, dtype=float), [gravity],
                           np.ravel(value_slots), np.ravel(stamp_slots), [len(sinks)],
                           [x for _, start, end in sinks for x in (start, end)], addresses if sinks else []])
    return np.concatenate([p, part, [p.size]])


@njit(cache=True)
def imu_measure(ring: FloatArray, period: int, step: int, imu: FloatArray, state: FloatArray, buffer: FloatArray,
                offset: int, stamp_ns: int, send: bool) -> int:
    """m IMUs' measurements of the recorded physics step ``step``: the (2m, 3) values (rows 0..m-1 the angular
    rates, m..2m-1 the specific forces, each in its sensor frame) written into the float64 ``buffer`` at the
    place that starts at ``offset`` (and into its messages' bytes there, stamped ``stamp_ns``: the places of
    :func:`imu_constants`).

    The state is the sensors' record's row of ``step`` in ``ring`` (conventions.record_offsets: q, qd, qdd;
    row (step // period) % rows); the recursive kinematics are those of the model's bound parameters that
    ``imu`` starts with (:meth:`ExcavatorModel.point_motions`'). ``imu``: the constants
    (:func:`imu_constants`): IMU j on body ``bodies[j]`` at ``r[j]`` from the body's mass centre, ``r_sb[j]``
    = R_BS^T; f_B = a_C + eps x r + omega (omega . r) - r |omega|^2 + g (R_WB's last row). ``state`` (a
    :class:`~.noise.TriadBank`'s): the draws taken k, the (2, 2m, 3) Gauss-Markov and random-walk biases,
    advanced in place, then the block of draws, (3, 2m, 3) a sample: the drive, the walk and the white noise.
    With k >= 0, each row's triad errors (``matrix``, ``consts``: :data:`TURN_ON` ..., the biases, the
    block's row k, k counted on): y = M x + turn-on + biases + white, clipped to +-range, rounded to the
    resolution; a row without noise only clipped and rounded; k < 0: the ideal values. With ``send`` and
    sinks in ``imu``, each message's bytes then go to its sink (:func:`_call_sink`: the function's address, the
    message's context, a :data:`SINK_MESSAGE_WORDS` struct of the bytes' address and length). Returns 0 when
    measured (and sent); 1, with nothing measured or advanced, if the row holds another step (not recorded) or
    q, qd or qdd is not finite (a divergence); 2, with nothing done, if the block has no draw left (refill it,
    call again); 3 + j if message j's sink returned non-zero (measured, and the messages before it sent).
    """
    c = int(imu[imu.shape[0] - 1])
    m = int(imu[c])
    k = int(state[0])
    if k >= 0 and 1 + 12 * m + 18 * m * (k + 1) > state.shape[0]:
        return 2
    n, at = _row_at(ring, period, step)
    if at < 0:
        return 1
    q, qd, qdd = window(ring, at + 1, (n,)), window(ring, at + 1 + n, (n,)), window(ring, at + 1 + 2 * n, (n,))
    if not (_finite(q) and _finite(qd) and _finite(qdd)):
        return 1
    values_at, value_slots, stamp_slots = int(imu[c + 1]), int(imu[c + 2]), int(imu[c + 3])
    c += 4
    r, r_sb = window(imu, c, (m, 3)), window(imu, c + 3 * m, (m, 3, 3))
    matrix, consts = window(imu, c + 12 * m, (2 * m, 3, 3)), window(imu, c + 30 * m, (2 * m, CONST_COLUMNS))
    bodies = window(imu, c + 50 * m, (m,))
    gravity = imu[c + 51 * m]
    slots = c + 51 * m + 1
    args = unpack(imu)
    ws = np.empty(workspace_size(n))
    _kinematics_into(q, qd, args[0], args[4], args[5], args[6], ws)
    out = window(buffer, offset + values_at, (2 * m, 3))
    _ideal_into(ws, qdd, bodies, r, r_sb, gravity, out)
    if k >= 0:
        bias = window(state, 1, (2, 2 * m, 3))
        _errors_into(matrix, consts, bias, window(state, 1 + 12 * m + 18 * m * k, (3, 2 * m, 3)), out)
        state[0] = k + 1
    values = window(buffer, offset + values_at, (6 * m,))
    for i in range(value_slots):
        buffer[offset + int(imu[slots + i])] = values[i]
    if stamp_slots:
        u4 = buffer.view(np.uint32)
        sec, nsec = stamp_ns // 1_000_000_000, stamp_ns % 1_000_000_000
        at_stamps = slots + value_slots
        for j in range(stamp_slots // 2):
            u4[2 * offset + int(imu[at_stamps + j])] = sec
            u4[2 * offset + int(imu[at_stamps + stamp_slots // 2 + j])] = nsec
    at_sinks = slots + value_slots + stamp_slots
    sinks = int(imu[at_sinks])
    if send and sinks:
        words = imu.view(np.uint64)
        at_addresses = at_sinks + 1 + 2 * sinks
        message = np.zeros(SINK_MESSAGE_WORDS, dtype=np.uint64)
        place = buffer.ctypes.data + 8 * offset
        for j in range(sinks):
            start, end = int(imu[at_sinks + 1 + 2 * j]), int(imu[at_sinks + 2 + 2 * j])
            message[0] = place + start
            message[1] = message[2] = end - start
            if _call_sink(words[at_addresses], words[at_addresses + 1 + j], message.ctypes.data) != 0:
                keep_alive(buffer)
                keep_alive(message)
                return 3 + j
        keep_alive(message)             # its address went to the sinks: alive up to here, as the buffer
    keep_alive(ring)
    keep_alive(imu)
    keep_alive(state)
    keep_alive(buffer)
    return 0


@njit(cache=True)
def antenna_enu(ring: FloatArray, period: int, step: int, p: FloatArray, points: FloatArray,
                enu_from_paper: FloatArray, out: FloatArray) -> bool:
    """The GNSS antennas' phase centres in the datum's ENU into ``out`` (a, 3) at the recorded physics step
    ``step`` (:func:`imu_measure`'s record): ``points`` (a, 3) in the platform's frame, placed by its pose from
    the recursive kinematics of ``p`` (O1 and R_W1, as :meth:`ExcavatorModel.body_poses`), turned by
    ``enu_from_paper``. False if the row holds another step or q or qd is not finite."""
    n, at = _row_at(ring, period, step)
    if at < 0:
        return False
    q, qd = window(ring, at + 1, (n,)), window(ring, at + 1 + n, (n,))
    if not (_finite(q) and _finite(qd)):
        return False
    args = unpack(p)
    ws = np.empty(workspace_size(n))
    _kinematics_into(q, qd, args[0], args[4], args[5], args[6], ws)
    rot = ws[9:18].reshape((3, 3))          # body 1's rotation and origin in _kin_views' layout
    origin = ws[93:96]
    world = np.empty(3)
    for j in range(points.shape[0]):
        for i in range(3):
            world[i] = origin[i] + rot[i, 0] * points[j, 0] + rot[i, 1] * points[j, 1] + rot[i, 2] * points[j, 2]
        for i in range(3):
            e = enu_from_paper
            out[j, i] = e[i, 0] * world[0] + e[i, 1] * world[1] + e[i, 2] * world[2]
    keep_alive(ring)
    return True


@njit(cache=True, inline='always')
def _row_at(ring: FloatArray, period: int, step: int) -> tuple[int, int]:
    """(n, the flat offset of step ``step``'s row in the sensors' record), the offset -1 if the row holds
    another step (a row of conventions.record_width(n) = 13 + 3n numbers, conventions.record_offsets)."""
    width = ring.shape[1]
    i = (step // period) % ring.shape[0]
    return (width - 13) // 3, i * width if ring[i, 0] == step else -1


@njit(cache=True, inline='always')
def _finite(x: FloatArray) -> bool:
    for i in range(x.shape[0]):
        if not np.isfinite(x[i]):
            return False
    return True


@njit(cache=True, inline='always')
def _ideal_into(ws: FloatArray, qdd: FloatArray, bodies: np.ndarray, r: FloatArray, r_sb: FloatArray,
                gravity: float, out: FloatArray) -> None:
    """The ideal rates and specific forces (see :func:`imu_measure`) from the kinematics in ``ws``."""
    n = qdd.shape[0]
    rot = ws[0:45].reshape((5, 3, 3))
    omega = ws[120:135].reshape((5, 3))
    eps_b = ws[135:150].reshape((5, 3))
    acc_b = ws[150:165].reshape((5, 3))
    jw = ws[165:165 + 15 * n].reshape((5, 3, n))
    jv = ws[165 + 15 * n:165 + 30 * n].reshape((5, 3, n))
    m = bodies.shape[0]
    eps = np.empty(3)
    f = np.empty(3)
    for j in range(m):
        b = int(bodies[j])
        for i in range(3):
            e = 0.0
            a = 0.0
            for c in range(n):
                e += jw[b, i, c] * qdd[c]
                a += jv[b, i, c] * qdd[c]
            eps[i] = e + eps_b[b, i]
            f[i] = a + acc_b[b, i]
        w0, w1, w2 = omega[b, 0], omega[b, 1], omega[b, 2]
        r0, r1, r2 = r[j, 0], r[j, 1], r[j, 2]
        wr = w0 * r0 + w1 * r1 + w2 * r2
        ww = w0 * w0 + w1 * w1 + w2 * w2
        f[0] = f[0] + (eps[1] * r2 - eps[2] * r1) + w0 * wr - r0 * ww + gravity * rot[b, 2, 0]
        f[1] = f[1] + (eps[2] * r0 - eps[0] * r2) + w1 * wr - r1 * ww + gravity * rot[b, 2, 1]
        f[2] = f[2] + (eps[0] * r1 - eps[1] * r0) + w2 * wr - r2 * ww + gravity * rot[b, 2, 2]
        for i in range(3):
            out[j, i] = r_sb[j, i, 0] * w0 + r_sb[j, i, 1] * w1 + r_sb[j, i, 2] * w2
            out[m + j, i] = r_sb[j, i, 0] * f[0] + r_sb[j, i, 1] * f[1] + r_sb[j, i, 2] * f[2]


@njit(cache=True, inline='always')
def _errors_into(matrix: FloatArray, consts: FloatArray, bias: FloatArray, draws: FloatArray,
                 out: FloatArray) -> None:
    """Every row's triad errors (see :func:`imu_measure`), in place."""
    x = np.empty(3)
    for k in range(out.shape[0]):
        for i in range(3):
            x[i] = out[k, i]
        noisy = consts[k, NOISE] != 0.0
        hi = consts[k, RANGE]
        step = consts[k, RESOLUTION]
        for i in range(3):
            y = x[i]
            if noisy:
                y = matrix[k, i, 0] * x[0] + matrix[k, i, 1] * x[1] + matrix[k, i, 2] * x[2]
                gm = consts[k, PHI] * bias[0, k, i] + draws[0, k, i] * consts[k, GM_DRIVE]
                rw = bias[1, k, i] + draws[1, k, i] * consts[k, RW_STEP]
                bias[0, k, i] = gm
                bias[1, k, i] = rw
                y = y + consts[k, TURN_ON + i] + gm + rw + draws[2, k, i] * consts[k, SIGMA_WHITE]
            if y > hi:                  # np.clip's: a NaN stays NaN
                y = hi
            elif y < -hi:
                y = -hi
            if step > 0.0:
                y = np.rint(y / step) * step
            out[k, i] = y
