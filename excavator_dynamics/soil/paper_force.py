"""The digging resistance of the paper's example (Section 5): F_w(t) of Fig. 7 along eq. (15).

It lives with the soil models because the soil's compiled step evaluates it (``soil_resistance: paper``);
:mod:`excavator_dynamics.sim.paper` uses it for the example's inverse dynamics.
"""
from __future__ import annotations

import numpy as np

from ..conventions import FloatArray
from ..dynamics.kernel import njit

#: Length of the paper's digging cycle (s).
DURATION_S = 3.0


@njit(cache=True)
def digging_force_n(t_s: float) -> float:
    """F_w(t) of the example, N (Fig. 7): 2.1812 t^3 - 18.097 t^2 + 35.9936 t kN on 0 <= t <= 3 s, zero
    outside. Compiled, so that the soil model's kernels use this one definition."""
    if t_s < 0.0 or t_s > DURATION_S:
        return 0.0
    return 1e3 * ((2.1812 * t_s - 18.097) * t_s + 35.9936) * t_s


def digging_resistance_n(magnitude_n: float, bucket_rotation: FloatArray, *, theta_b_rad: float,
                         delta_rad: float) -> FloatArray:
    """eq. (15): F_w^(4) = [0, -F_w cos(delta + theta_b), F_w sin(delta + theta_b)], rotated to the world."""
    a = delta_rad + theta_b_rad
    force: FloatArray = bucket_rotation @ np.array([0.0, -magnitude_n * np.cos(a), magnitude_n * np.sin(a)])
    return force
