"""Joint reference trajectories: polynomials in time, as the paper's example prescribes its motion."""
from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np

from ..conventions import FloatArray
from ..dynamics.kernel import njit


@njit(cache=True, nogil=True)
def evaluate_reference(coefficients: FloatArray, duration_s: float, t_s: float, q: FloatArray, qd: FloatArray,
                       qdd: FloatArray) -> None:
    """q_ref, qd_ref, qdd_ref (rad, rad/s, rad/s^2) at t_s into q, qd, qdd (4,), from the coefficient
    matrix (4, degree + 1) of t^0, t^1, ...; held (qd = qdd = 0) before 0 and after duration_s."""
    t = min(max(t_s, 0.0), duration_s)
    hold = t_s > duration_s or t_s < 0.0
    for j in range(4):
        a = 0.0
        b = 0.0
        c = 0.0
        for i in range(coefficients.shape[1]):
            a += coefficients[j, i] * t ** i
            if not hold and i >= 1:
                b += i * coefficients[j, i] * t ** (i - 1)
            if not hold and i >= 2:
                c += i * (i - 1) * coefficients[j, i] * t ** (i - 2)
        q[j] = a
        qd[j] = b
        qdd[j] = c


@dataclass(frozen=True)
class JointReference:
    """Joint targets as polynomials in t (coefficients of t^0, t^1, ...; rad) on 0 <= t <= ``duration_s``,
    with the polynomial's own derivatives up to and including its end; held at rest (qd = qdd = 0) after it
    and at its start before t = 0."""

    coefficients: tuple[tuple[float, ...], ...]     # one tuple per joint: slew, boom, arm, bucket
    duration_s: float

    @cached_property
    def coefficient_matrix(self) -> FloatArray:
        """The coefficients as a (4, degree + 1) array, zero-padded (what the compiled kernels take)."""
        width = max(len(c) for c in self.coefficients)
        out = np.zeros((4, width))
        for j, c in enumerate(self.coefficients):
            out[j, :len(c)] = c
        return out

    def __call__(self, t_s: float) -> tuple[FloatArray, FloatArray, FloatArray]:
        """Return (q_ref rad, qd_ref rad/s, qdd_ref rad/s^2) at time ``t_s``, each (4,)."""
        q, qd, qdd = np.empty(4), np.empty(4), np.empty(4)
        evaluate_reference(self.coefficient_matrix, float(self.duration_s), float(t_s), q, qd, qdd)
        return q, qd, qdd
