"""Integrators for the model: fixed-step RK4 for real time, scipy's solve_ivp for offline runs.

The state is ``(q, qd)``; the inputs are the slew torque (N m), the three cylinder forces (N, positive
extends) and the digging resistance at K (world frame, N).
"""
from __future__ import annotations

from collections.abc import Callable

import numpy as np
from scipy.integrate import solve_ivp

from ..conventions import FloatArray
from .model import ExcavatorModel

# (t_s, q, qd) -> (slew_torque_nm, cylinder_forces_n (3,), tip_force_n (3,))
Inputs = Callable[[float, FloatArray, FloatArray], tuple[float, FloatArray, FloatArray]]


def rk4(model: ExcavatorModel, q: FloatArray, qd: FloatArray, *, rate_hz: float, steps: int = 1,
        slew_torque_nm: float = 0.0, cylinder_forces_n: FloatArray | None = None,
        tip_force_n: FloatArray | None = None) -> tuple[FloatArray, FloatArray]:
    """`steps` classical Runge-Kutta steps of 1/rate_hz s with the inputs held constant over them.

    The whole loop runs compiled: one call costs one dispatch plus four dynamics evaluations a step.
    """
    actuators = np.zeros(4)
    actuators[0] = slew_torque_nm
    if cylinder_forces_n is not None:
        actuators[1:] = cylinder_forces_n
    tip = np.zeros(3) if tip_force_n is None else np.asarray(tip_force_n, dtype=float)
    return model.rk4(q, qd, 1.0 / rate_hz, steps, actuators, tip)


def integrate(model: ExcavatorModel, q0: FloatArray, qd0: FloatArray, t_span_s: tuple[float, float],
              inputs: Inputs, *, t_eval_s: FloatArray | None = None, method: str = 'DOP853',
              rtol: float = 1e-10, atol: float = 1e-12,
              max_step_s: float = np.inf) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Offline forward dynamics with scipy's solve_ivp. Returns (t (m,), q (m, n), qd (m, n)).

    Raises:
        RuntimeError: the integrator failed (its message is passed on).
    """
    n = model.dof

    def rhs(t: float, y: FloatArray) -> FloatArray:
        q, qd = y[:n], y[n:]
        slew, forces, tip = inputs(t, q, qd)
        return np.concatenate([qd, model.actuator_accelerations(q, qd, slew, forces, tip)])

    sol = solve_ivp(rhs, t_span_s, np.concatenate([q0, qd0]), method=method, rtol=rtol, atol=atol,
                    t_eval=t_eval_s, max_step=max_step_s)
    if not sol.success:
        raise RuntimeError(f'integrate: solve_ivp ({method}) failed at t = {sol.t[-1]:.6g} s: {sol.message}')
    return sol.t, sol.y[:n].T, sol.y[n:].T
