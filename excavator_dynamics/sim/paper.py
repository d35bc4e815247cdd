"""The paper's numerical example (Section 5): a 3 s digging cycle on the rigid foundation.

q1 = 0, q2 = -0.1744 rad and q3 = 0.436 rad held, q4 = 0.1744 t^3 - 0.7848 t^2 rad, and the digging
resistance F_w = 2.1812 t^3 - 18.097 t^2 + 35.9936 t kN at K along eq. (15). Inverse dynamics give the
cylinder forces and the slew torque that realise it (the paper's Figs. 8-10).
"""
from __future__ import annotations

import csv
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..conventions import FloatArray
from ..dynamics.model import ExcavatorModel
from ..soil.paper_force import DURATION_S, digging_force_n, digging_resistance_n
from .reference import JointReference

__all__ = ['DURATION_S', 'REFERENCE', 'PaperResult', 'actuator_forces_at', 'digging_force_n',
           'digging_resistance_n', 'paper_tip_force_n', 'plot', 'run', 'trajectory', 'write_csv']

Q2_RAD = -0.1744
Q3_RAD = 0.436


# q1 = 0, q2 and q3 held, q4 = 0.1744 t^3 - 0.7848 t^2 (coefficients of t^0, t^1, ...)
REFERENCE = JointReference(((0.0,), (Q2_RAD,), (Q3_RAD,), (0.0, 0.0, -0.7848, 0.1744)), DURATION_S)


def trajectory(t_s: float) -> tuple[FloatArray, FloatArray, FloatArray]:
    """The prescribed joint motion: q, qd, qdd (4,) at time t_s (held after 3 s)."""
    return REFERENCE(t_s)


@dataclass(frozen=True)
class PaperResult:
    """The example's inverse dynamics, sampled: times (m,), q4 (m,), F_w (m,), cylinder forces (m, 3) and
    the slew torque (m,), in SI units."""

    time_s: FloatArray
    q4_rad: FloatArray
    digging_force_n: FloatArray
    cylinder_forces_n: FloatArray
    slew_torque_nm: FloatArray


def paper_tip_force_n(model: ExcavatorModel, t_s: float, q: FloatArray, qd: FloatArray) -> FloatArray:
    """The example's digging resistance at K for the state (q, qd) at time t_s, world frame (N)."""
    rot = model.bucket_tip(q, qd)[2]
    return digging_resistance_n(digging_force_n(t_s), rot, theta_b_rad=model.params.theta_b_rad,
                                delta_rad=model.params.delta_rad)


def actuator_forces_at(model: ExcavatorModel, t_s: float) -> tuple[float, FloatArray]:
    """The slew torque (N m) and cylinder forces (N) that realise the example at time t_s."""
    if model.foundation != 'rigid':
        raise ValueError('the paper example is defined on the rigid foundation')
    q, qd, qdd = trajectory(t_s)
    tau = model.inverse_dynamics(q, qd, qdd, tip_force_n=paper_tip_force_n(model, t_s, q, qd))
    return model.actuator_forces(q, tau)


def run(model: ExcavatorModel, *, samples: int = 301) -> PaperResult:
    """The example's cylinder forces and slew torque over 0-3 s."""
    times = np.linspace(0.0, DURATION_S, samples)
    forces = np.empty((samples, 3))
    slew = np.empty(samples)
    for i, t in enumerate(times):
        slew[i], forces[i] = actuator_forces_at(model, t)
    return PaperResult(time_s=times, q4_rad=np.array([trajectory(t)[0][3] for t in times]),
                       digging_force_n=np.array([digging_force_n(t) for t in times]),
                       cylinder_forces_n=forces, slew_torque_nm=slew)


def write_csv(result: PaperResult, path: str | Path) -> None:
    """One row per sample: t_s, q4_rad, fw_kn, hc1_kn, hc2_kn, hc3_kn, slew_torque_knm."""
    with open(path, 'w', newline='') as fh:
        out = csv.writer(fh)
        out.writerow(['t_s', 'q4_rad', 'fw_kn', 'hc1_kn', 'hc2_kn', 'hc3_kn', 'slew_torque_knm'])
        for i, t in enumerate(result.time_s):
            out.writerow([f'{t:.6g}', f'{result.q4_rad[i]:.9g}', f'{result.digging_force_n[i] / 1e3:.9g}',
                          *(f'{f / 1e3:.9g}' for f in result.cylinder_forces_n[i]),
                          f'{result.slew_torque_nm[i] / 1e3:.9g}'])


def plot(result: PaperResult, path: str | Path) -> None:
    """Figs. 7-10 of the paper as one PNG (needs matplotlib: pip install excavator_dynamics[plot])."""
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(2, 2, figsize=(10, 7), sharex=True)
    panels = [(result.digging_force_n, 'Fig. 7: $F_w$ (kN)'),
              (result.cylinder_forces_n[:, 0], 'Fig. 8: HC1 $F^{hc}_{2,1(u)}$ (kN)'),
              (result.cylinder_forces_n[:, 1], 'Fig. 9: HC2 $F^{hc}_{4,3(u)}$ (kN)'),
              (result.cylinder_forces_n[:, 2], 'Fig. 10: HC3 $F^{hc}_{6,5(u)}$ (kN)')]
    for ax, (values, title) in zip(axes.flat, panels):
        ax.plot(result.time_s, values / 1e3)
        ax.axhline(0.0, color='0.6', lw=0.8)
        ax.set_title(title)
        ax.grid(True, alpha=0.3)
    for ax in axes[1]:
        ax.set_xlabel('time (s)')
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
