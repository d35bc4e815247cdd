"""The soil in the bucket: one compiled step of the soil model (force, cutting into the bucket, dumping).

The bucket's state lives in one float64 array (indices ``_S_*`` below); the step reads the model's constants
from the resistance kernel's parameter array (:mod:`.resistance`). No ROS import.
"""

from __future__ import annotations

import math

from ..conventions import FloatArray
from ..dynamics.jit import njit
from .resistance import _CAP, _CUT, _OX, _OY, _OZ, _RAMP, _RATE, _SPREAD, _TILT, _W, _force_kernel
from .terrain import _cut_kernel, _deposit_kernel

# state of the bucket, updated by _advance_kernel and the coupled step: the payload and counters, the depth, the
# clock, whether the tip stuck in the last step, K and the force held over the last coupled step (its work is
# counted at the step's end, coupling._coupled_steps_kernel), the stuck tip's velocity error carried to the next
# step (stall._soil_rk4_step)
(_S_PAYLOAD, _S_DISSIPATED, _S_REMOVED, _S_DUMPED, _S_LOST, _S_DEPTH, _S_TIME, _S_STUCK, _S_KX, _S_KY, _S_KZ,
 _S_FX, _S_FY, _S_FZ, _S_EX, _S_EY, _S_EZ) = range(17)
_NSTATE = 17


@njit(cache=True)
def _advance_kernel(p: FloatArray, v: FloatArray, R: FloatArray, grid: FloatArray, prm: FloatArray, state: FloatArray,
                    dt_s: float, time_s: float, out: FloatArray) -> None:
    """One step of the soil with a kinematically driven tip: force and dissipation, cutting into the bucket,
    dumping out of it.

    ``time_s`` NaN: the model's own clock, advanced by dt_s.
    """
    if time_s != time_s:
        state[_S_TIME] += dt_s
    else:
        state[_S_TIME] = time_s
    depth = _force_kernel(p, v, R, grid, prm, state[_S_TIME], state[_S_PAYLOAD], out)
    state[_S_DISSIPATED] -= (out[0] * v[0] + out[1] * v[1] + out[2] * v[2]) * dt_s
    _bucket_step(p, R, grid, prm, state, dt_s, depth, out)


@njit(cache=True)
def _bucket_step(p: FloatArray, R: FloatArray, grid: FloatArray, prm: FloatArray, state: FloatArray, dt_s: float,
                 depth: float, out: FloatArray) -> None:
    """The force out[0:3] also in the bucket frame (out[3:6]), the depth recorded, then the edge at K = p cuts
    into the bucket or the bucket dumps."""
    for i in range(3):  # the same force in the bucket frame: A_{-1,4}^T F
        out[3 + i] = R[0, i] * out[0] + R[1, i] * out[1] + R[2, i] * out[2]
    state[_S_DEPTH] = depth
    payload = state[_S_PAYLOAD]
    room = prm[_CAP] - payload
    if depth > 0.0 and room > 0.0 and prm[_CUT] != 0.0:
        cut = _cut_kernel(p, R, grid, prm, prm[_W], room)
        state[_S_PAYLOAD] = payload + cut
        state[_S_REMOVED] += cut
    elif depth <= 0.0 and payload > 0.0:
        # the opening's outward normal o (bucket frame) in the world; its angle from straight up
        oz = R[2, 0] * prm[_OX] + R[2, 1] * prm[_OY] + R[2, 2] * prm[_OZ]
        tilt = math.acos(min(1.0, max(-1.0, oz)))
        excess = tilt - prm[_TILT]
        if excess > 0.0:
            vol = min(payload, prm[_RATE] * min(1.0, excess / prm[_RAMP]) * dt_s)
            if vol > 0.0:
                state[_S_PAYLOAD] = payload - vol
                landed = _deposit_kernel(grid, prm, p[0], p[1], prm[_SPREAD], vol)
                state[_S_DUMPED] += landed
                state[_S_LOST] += vol - landed
