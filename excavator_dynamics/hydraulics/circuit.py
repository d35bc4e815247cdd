"""The hydraulic circuit in front of the actuator forces: spool commands in, chamber pressures and forces out.

    levers (4,) --pilot lag--> --spool lag--> spools u --area curve--> orifices --> chamber pressures
    p_a, p_b --> F = p_a A_a - p_b A_b - friction; two load-sensing pumps, reliefs, make-up valves, leakage

The circuit (kernel.py) is one main control valve with a four-way spool per function (slew, boom, arm,
bucket; u in [-1, 1], u > 0 opens P -> a and b -> T) and its meter-out orifices, fed by two load-sensing
pumps through their valve banks (each function's meter-in areas from each pump: confluence where both feed
it) under a total-power limit, port relief valves, make-up valves of finite capacity (the chambers cavitate
at vapour pressure beyond it) and laminar leakage.
:class:`HydraulicCircuit` holds its state; the Simulator steps it (``Simulator(model, actuation='hydraulic')``).
"""
from __future__ import annotations

from typing import NamedTuple

import numpy as np
import scipy.linalg

from ..config import ConfigError
from ..conventions import JOINT_AXES, FloatArray
from ..dynamics.model import ExcavatorModel
from . import kernel as hk
from .parameters import FUNCTION_NAMES, HydraulicParameters


class PowerBalance(NamedTuple):
    """The circuit's powers at one state (W, pressures against the tank's); pump = the other three."""

    pump_w: float
    mechanical_w: float
    throttling_w: float       # every orifice, leak, relief and make-up valve, and the work lost to cavities
    compression_w: float      # the rate of the compressive energy stored in the oil, sum V (p - p_T) dp/dt / beta


class HydraulicCircuit:
    """State and commands of the circuit; the kernels do the stepping.

    Attributes:
        p: (10,) pressures (Pa, gauge): slew a, b, boom a, b, arm a, b, bucket a, b, pump lines 1 and 2.
        u: (4,) spool positions; pilot: (4,) their pilot stage (as the spool travel it asks for);
        u_cmd: (4,) the levers' commands.
    """

    def __init__(self, params: HydraulicParameters) -> None:
        self.params = params
        sc = np.zeros(hk.N_SCALARS)
        sc[hk.BETA] = params.bulk_modulus_pa
        sc[hk.RHO] = params.density_kg_m3
        sc[hk.DPT] = params.transition_pressure_pa
        sc[hk.TANK] = params.tank_pressure_pa
        sc[hk.QMAX] = params.pump_max_flow_m3_s
        sc[hk.PMAX] = params.pump_max_power_w
        sc[hk.MARGIN] = params.load_sensing_margin_pa
        sc[hk.BAND] = params.regulator_band_pa
        sc[hk.VPUMP] = params.pump_volume_m3
        sc[hk.MAIN] = params.main_relief_pa
        sc[hk.KREL] = params.relief_gradient_m3_s_pa
        sc[hk.CD] = params.discharge_coefficient
        sc[hk.TAU] = params.spool_time_constant_s
        sc[hk.TAU_PILOT] = params.pilot_time_constant_s
        sc[hk.P_VAPOUR] = params.vapour_pressure_pa
        sc[hk.MU_CRACK] = params.makeup_cracking_pa
        sc[hk.MU_GRADIENT] = params.makeup_gradient_m3_s_pa
        n = params.area_curve.shape[1]
        sc[hk.N_CURVE] = n
        sc[hk.CURVE_S:hk.CURVE_S + n], sc[hk.CURVE_A:hk.CURVE_A + n] = params.area_curve
        p = params
        fp = np.zeros((4, hk.N_COLUMNS))
        fp[:, hk.A_A:hk.A_B + 1] = p.areas_m2
        fp[:, hk.SWEPT] = p.swept
        fp[:, hk.DEAD_A:hk.DEAD_B + 1] = p.dead_volumes_m3
        fp[:, hk.S_MIN:hk.S_MAX + 1] = p.strokes_m
        fp[:, hk.A_IN1_A:hk.A_IN1_B + 1] = p.meter_in_area_m2[:, 0]
        fp[:, hk.A_IN2_A:hk.A_IN2_B + 1] = p.meter_in_area_m2[:, 1]
        fp[:, hk.A_OUT_A:hk.A_OUT_B + 1] = p.meter_out_area_m2
        fp[:, hk.RELIEF] = p.port_relief_pa
        fp[:, hk.LEAK] = p.port_leakage_m3_s_pa
        fp[:, hk.LEAK_INT] = p.internal_leakage_m3_s_pa
        fp[:, hk.F_COULOMB:hk.V_SMOOTH + 1] = p.friction
        self.args = (sc, fp)
        self.substeps = p.pressure_substeps
        self.state = np.zeros(hk.N_STATE)
        self.p = self.state[:hk.NODES]                  # views into the state the kernels advance
        self.p[:] = p.tank_pressure_pa
        self.u = self.state[hk.U0:hk.PILOT0]
        self.pilot = self.state[hk.PILOT0:hk.UCMD0]
        self.u_cmd = self.state[hk.UCMD0:]
        self.workspace = hk.workspace()

    # -- commands and state ----------------------------------------------------------------------------
    def command(self, spools: FloatArray) -> None:
        """Set the levers (4,): slew, boom, arm, bucket in [-1, 1], held until the next one; the spools
        follow through the pilot stage and their own lag.

        Raises:
            ValueError: wrong length, a non-finite value or one outside [-1, 1] (the message says which).
        """
        u = np.asarray(spools, dtype=float)
        if u.shape != (4,):
            raise ValueError(f'valve_command: needs 4 spool positions ({", ".join(FUNCTION_NAMES)}), '
                             f'got shape {u.shape}')
        bad = [FUNCTION_NAMES[i] for i in range(4) if not (np.isfinite(u[i]) and abs(u[i]) <= 1.0)]
        if bad:
            raise ValueError('valve_command: spool positions must be finite and in [-1, 1]; bad: '
                             + ', '.join(f'{n} = {u[FUNCTION_NAMES.index(n)]}' for n in bad))
        self.u_cmd[:] = u

    def hold(self, forces: FloatArray) -> None:
        """Spools neutral, pump at stand-by, each function's chambers at the pressures that give `forces`
        (4,: slew N m, cylinders N) with the lower one at tank pressure: the machine at rest on closed valves."""
        p = self.params
        tank = p.tank_pressure_pa
        self.u[:] = 0.0
        self.pilot[:] = 0.0
        self.u_cmd[:] = 0.0
        for f in range(4):
            a_a, a_b = p.areas_m2[f]
            if forces[f] >= (a_a - a_b) * tank:
                self.p[2 * f], self.p[2 * f + 1] = (forces[f] + tank * a_b) / a_a, tank
            else:
                self.p[2 * f], self.p[2 * f + 1] = tank, (tank * a_a - forces[f]) / a_b
        self.p[hk.PUMP:] = tank + p.load_sensing_margin_pa

    def forces(self, xd: FloatArray) -> FloatArray:
        """The actuator forces (4,) at the current pressures and the speeds xd (4,: rad/s, m/s)."""
        out = np.empty(4)
        hk.actuator_forces(self.p, np.asarray(xd, dtype=float), self.args[1], out)
        return out

    @staticmethod
    def geometry(model: ExcavatorModel) -> tuple[FloatArray, FloatArray, float, FloatArray, FloatArray]:
        """The model's cylinder geometry for the kernels (anchors, links, branch, ell, joint axes)."""
        m = model.params
        return m.anchors_m, m.links_m, m.linkage_branch, m.ell_m, JOINT_AXES

    def update(self, q: FloatArray, qd: FloatArray, dt_s: float, actuators: FloatArray,
               model: ExcavatorModel) -> None:
        """Advance spools and pressures over dt_s at the state (q, qd); write the forces into `actuators`."""
        # mypy lines up only one *-expanded tuple of a call: the second (the geometry) it checks at the first's place
        hk.hydraulic_update(q, qd, dt_s, self.substeps, self.state, actuators, *self.args,
                            self.workspace, *self.geometry(model))  # type: ignore[arg-type]

    # -- the model's rates, for analysis and tests ----------------------------------------------------------
    def volumes(self, x: FloatArray) -> FloatArray:
        """(10,) node volumes (m^3) at the strokes x (4,: slew angle rad, cylinder lengths m)."""
        vol = np.empty(hk.NODES)
        hk.volumes(np.asarray(x, dtype=float), *self.args, vol)
        return vol

    def rates(self, x: FloatArray, xd: FloatArray) -> tuple[FloatArray, FloatArray]:
        """dp/dt (10,) and the powers [pump, losses, mechanical (W), pump flow (m^3/s)] at the current
        pressures and spools, strokes x and speeds xd (4,)."""
        f, jac, power, o = np.empty(hk.NODES), np.empty((hk.NODES, hk.NODES)), np.empty(4), np.empty(4)
        hk.openings(self.u, self.args[0], o)
        hk.rates(self.p, o, np.asarray(xd, dtype=float), self.params.bulk_modulus_pa / self.volumes(x),
                 *self.args, f, jac, power, True)
        return f, power

    def power_balance(self, x: FloatArray, xd: FloatArray) -> PowerBalance:
        """Pump power against mechanical power, throttling losses and the rate of compressive energy."""
        f, power = self.rates(x, xd)
        stored = float(np.sum(self.volumes(x) * (self.p - self.params.tank_pressure_pa) * f)
                       / self.params.bulk_modulus_pa)
        return PowerBalance(float(power[0]), float(power[2]), float(power[1]), stored)

    @property
    def chamber_pressures_pa(self) -> FloatArray:
        """(4, 2) chambers a, b of slew, boom, arm, bucket (Pa)."""
        return self.p[:8].reshape(4, 2).copy()  # type: ignore[no-any-return]  # numpy's stubs: Any

    @property
    def pump_pressure_pa(self) -> float:
        """The higher of the two pump lines' pressures (Pa): what ``~/pump_pressure`` carries."""
        return float(self.p[hk.PUMP:].max())

    @property
    def pump_pressures_pa(self) -> FloatArray:
        """(2,) pump lines 1 and 2 (Pa)."""
        return self.p[hk.PUMP:].copy()  # type: ignore[no-any-return]  # numpy's stubs: Any

    def pump_flow_m3_s(self) -> float:
        """The pumps' delivery, both together, at the current pressures and spools (m^3/s)."""
        return float(self.rates(np.zeros(4), np.zeros(4))[1][3])


def spool_for_area(params: HydraulicParameters, fraction: FloatArray) -> FloatArray:
    """The spool stroke (>= 0) that opens `fraction` (in [0, 1]) of a valve's full-spool areas: the inverse of
    the stroke-to-area table on its rising part (the overlap compensated)."""
    stroke, area = params.area_curve
    start = int(np.flatnonzero(area == 0.0)[-1])
    # numpy's stubs: Any
    return np.interp(np.clip(fraction, 0.0, 1.0), area[start:], stroke[start:])  # type: ignore[no-any-return]


def function_levers(model: ExcavatorModel, q: FloatArray) -> FloatArray:
    """(4,) d(stroke)/d(joint) per function at q: 1 for the slew (its motor turns with q1, through the gear
    ratio in its area), ds_i/dq_i+1 (m/rad) for the cylinders (eq. (32))."""
    jac = model.cylinder_jacobian(np.asarray(q, dtype=float))[:, model.joint_index]
    return np.r_[1.0, jac[0, 1], jac[1, 2], jac[2, 3]]  # type: ignore[no-any-return]  # numpy's stubs: Any (np.r_)


def stability_margin(model: ExcavatorModel, params: HydraulicParameters, q: FloatArray, *,
                     rate_hz: float = 1000.0) -> dict[str, float]:
    """How far the 1 kHz step is from the stability limits of the coupled step, at the pose q with the
    smallest chamber volumes (dead volumes only: both pistons at their stiffest end, a bound).

    The pressures are implicit, the motion explicit over a step, which for the oil spring k_h =
    beta (A_a^2 / V_a + A_b^2 / V_b) on the joints' inertia is symplectic Euler: stable for omega dt < 2.
    The friction is explicit too: stable for c dt / m < 2, c its steepest slope (F_s / v_t + b).

    Returns:
        ``omega_max_rad_s`` (the highest hydraulic natural frequency, from the generalized eigenvalues of
        the oil springs on the mass matrix), ``spring_margin`` = 2 / (omega_max dt), ``friction_margin``
        = 2 / (max eig(M^-1 C) dt).
    """
    dt = 1.0 / rate_hz
    beta = params.bulk_modulus_pa
    ds = function_levers(model, q)
    areas, dead = params.areas_m2, params.dead_volumes_m3
    k_oil = beta * (areas[:, 0] ** 2 / dead[:, 0] + areas[:, 1] ** 2 / dead[:, 1]) * ds ** 2
    fr = params.friction
    c_fric = (fr[:, 1] / fr[:, 4] + fr[:, 3]) * ds ** 2
    m_mat = model.mass_matrix(q)
    j = model.joint_index
    out = {}
    for name, diag in (('spring', k_oil), ('friction', c_fric)):
        stiff = np.zeros((model.dof, model.dof))
        stiff[j, j] = np.diag(diag)
        top = float(np.max(scipy.linalg.eigh(stiff, m_mat, eigvals_only=True)))
        out[name] = top
    omega = float(np.sqrt(out['spring']))
    return {'omega_max_rad_s': omega, 'spring_margin': 2.0 / (omega * dt),
            'friction_margin': 2.0 / (out['friction'] * dt)}


def require_stable(model: ExcavatorModel, params: HydraulicParameters, q: FloatArray, *, rate_hz: float) -> None:
    """Raise ConfigError if the circuit's step at rate_hz is unstable at the pose q (a margin below 1)."""
    margin = stability_margin(model, params, q, rate_hz=rate_hz)
    if min(margin['spring_margin'], margin['friction_margin']) < 1.0:
        raise ConfigError(f'{params.source}: hydraulics: unstable at {rate_hz:g} Hz: the oil springs at the '
                          f'dead volumes reach {margin["omega_max_rad_s"]:.0f} rad/s (margin '
                          f'{margin["spring_margin"]:.2f}), the friction slopes margin '
                          f'{margin["friction_margin"]:.2f}; '
                          'both need >= 1: larger dead_volume_*_m3 or smoothing_speed_*, or a higher rate_hz')
