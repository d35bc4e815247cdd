"""What drives the simulator each batch of steps: the live command, else a fallback; and the divergence check.

ROS-free, so that the node stays a thin adapter and these rules are unit-tested on a bare Simulator:

- a live command (received, validated) applies from the next physics step and holds until the next one;
- ``command_timeout_s`` of sim time without one engages the fallback: ``hold`` (forces that hold the pose
  where the timeout struck) or ``zero`` (every force zero); so do the start and a reset;
- a hydraulic simulator (``actuation='hydraulic'``) takes spool commands; its fallback, under either policy,
  is every spool to neutral: the machine holds on its closed valves (with only leakage drift), as a real
  one does when the operator lets go of the levers;
- a state whose generalized speeds exceed the sanity bound, or that is not finite, has diverged.
"""
from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np

from ..conventions import TIMEOUT_POLICIES, FloatArray
from ..dynamics.kernel import njit
from .simulator import Simulator

#: ``on_applied(step, slew_torque_nm, cylinder_forces_n)``: told of every command handed to the simulator.
AppliedHook = Callable[[int, float, FloatArray], None]
#: ``on_valves_applied(step, spools)``: told of every spool command (slew, boom, arm, bucket) handed to it.
ValvesAppliedHook = Callable[[int, FloatArray], None]


class CommandPolicy:
    """The command rules of the node, on one :class:`Simulator`.

    Args:
        sim: the simulator it commands (:meth:`attach` another after a rebuild).
        timeout_steps: physics steps without a live command before the fallback; 0 = never.
        timeout_policy: ``hold`` or ``zero``.
        hold_frequency_hz, hold_damping_ratio: the hold PD's natural frequency and damping ratio.
        on_applied: called with every command handed to the simulator (the recorder's hook), or None.
        on_valves_applied: the same for the spool commands of a hydraulic simulator, or None.
        slew_torque_limit_nm, cylinder_force_limits_n: the largest |torque| and |forces| the hold law may
            command (the node's own command limits); beyond them it is saturated (:attr:`hold_saturated`).
        on_hold_saturated: called once per latch when the hold law first needs more than the limits, with
            what it needed (slew torque, boom, arm, bucket forces), or None.
    """

    def __init__(self, sim: Simulator, *, timeout_steps: int = 0, timeout_policy: str = 'hold',
                 hold_frequency_hz: float = 2.0, hold_damping_ratio: float = 1.0,
                 on_applied: AppliedHook | None = None, on_valves_applied: ValvesAppliedHook | None = None,
                 slew_torque_limit_nm: float = math.inf, cylinder_force_limits_n: FloatArray | None = None,
                 on_hold_saturated: Callable[[FloatArray], None] | None = None) -> None:
        if timeout_policy not in TIMEOUT_POLICIES:
            raise ValueError(f'CommandPolicy: timeout_policy {timeout_policy!r} is not one of '
                             f'{", ".join(TIMEOUT_POLICIES)}')
        self.sim = sim
        self.timeout_steps = int(timeout_steps)
        self.timeout_policy = timeout_policy
        self.on_applied = on_applied
        self.on_valves_applied = on_valves_applied
        self.hold_wn = 2.0 * math.pi * hold_frequency_hz
        self.hold_zeta = float(hold_damping_ratio)
        self.fallback_active = False
        self.timeout_count = 0
        self.last_command_step = 0
        self._slew = 0.0
        self._cyl = np.zeros(3)
        self._hold_q = np.zeros(4)          # latched joint pose (rad)
        self._hold_kp = np.zeros(4)
        self._hold_kd = np.zeros(4)
        self._hold_slew0 = 0.0              # static forces at the latched pose
        self._hold_cyl0 = np.zeros(3)
        self._hold_inv_arm = np.zeros(3)    # 1 / (ds_i/dq_i+1) at the latched pose (1/m)
        self._hold_command = np.zeros(4)    # the hold law's last slew torque and cylinder forces
        self.hold_limits = np.r_[slew_torque_limit_nm, np.full(3, math.inf) if cylinder_force_limits_n is None
                                 else np.asarray(cylinder_force_limits_n, dtype=float)]
        """The largest |slew torque| (N m) and |cylinder forces| (N) the hold law commands (set it to change)."""
        self.hold_saturated = False         # since the last latch, the hold law needed more than hold_limits
        self.on_hold_saturated = on_hold_saturated

    def attach(self, sim: Simulator) -> None:
        """Command another simulator (the node rebuilds it when the initial pose changes)."""
        self.sim = sim

    # -- live commands --------------------------------------------------------------------------------
    def apply(self, slew_torque_nm: float | None, cylinder_forces_n: FloatArray | None,
              spools: FloatArray | None = None) -> None:
        """A live command: the given parts replace the last live command's; applies from the next step.

        ``spools`` (slew, boom, arm, bucket) is the command of a hydraulic simulator, the forces that of a
        force-driven one (the node refuses the other kind before it gets here).
        """
        if spools is not None:
            self._valves(np.asarray(spools, dtype=float))
            self.fallback_active = False
            self.last_command_step = self.sim.step_count
            return
        if cylinder_forces_n is not None:
            self._cyl = np.asarray(cylinder_forces_n, dtype=float)
        if slew_torque_nm is not None:
            self._slew = float(slew_torque_nm)
        self._command(self._slew, self._cyl)
        self.fallback_active = False
        self.last_command_step = self.sim.step_count

    def clear(self) -> None:
        """Forget the live command (a reset) and engage the fallback."""
        self._slew, self._cyl = 0.0, np.zeros(3)
        self.engage_fallback()

    def before_steps(self) -> bool:
        """Run the rules before the next steps; True if the command timeout struck just now."""
        if self.fallback_active:
            if self.timeout_policy == 'hold' and self.sim.hydraulics is None:
                self._apply_hold()
            return False
        if self.timeout_steps and self.sim.step_count - self.last_command_step >= self.timeout_steps:
            self.timeout_count += 1
            self.engage_fallback()
            return True
        return False

    # -- the fallback ---------------------------------------------------------------------------------
    def engage_fallback(self) -> None:
        """The no-live-command policy: at start, after a reset, and after a command timeout.

        ``hold``: latch the joint pose q* now; then before every batch of steps command the static forces
        that hold q* (``sim.holding_command()``, computed once at the latch) plus a PD on the joint error,
        tau = M_jj (wn^2 (q* - q) - 2 zeta wn qd), mapped to cylinder forces with the moment arms
        ds_i/dq_i+1 at q*. At rest at q* the PD term is zero and the static forces hold q* exactly.
        ``zero``: every force zero (the front sinks under gravity).
        A hydraulic simulator, under either: every spool neutral (closed valves hold the machine).
        """
        self.fallback_active = True
        if self.sim.hydraulics is not None:
            self._valves(np.zeros(4))
            return
        if self.timeout_policy == 'zero':
            self._command(0.0, np.zeros(3))
            return
        sim, model = self.sim, self.sim.model
        self._hold_q = np.array(sim.q[model.joint_index], dtype=float)
        slew0, cyl0 = sim.holding_command()
        self._hold_slew0 = float(slew0)
        self._hold_cyl0 = np.array(cyl0, dtype=float)
        self._hold_inv_arm = np.array(model.actuator_forces(sim.q, np.ones(4))[1], dtype=float)
        self.hold_saturated = False
        self.latch_gains()
        self._apply_hold()

    def set_timeout_policy(self, policy: str) -> None:
        self.timeout_policy = policy
        if self.fallback_active:
            self.engage_fallback()

    def set_hold_gains(self, *, frequency_hz: float | None = None, damping_ratio: float | None = None) -> None:
        if frequency_hz is not None:
            self.hold_wn = 2.0 * math.pi * frequency_hz
        if damping_ratio is not None:
            self.hold_zeta = float(damping_ratio)
        if self.fallback_active:
            self.latch_gains()

    def latch_gains(self) -> None:
        """kp = M_jj wn^2, kd = 2 zeta wn M_jj with M_jj the joint inertias at the current pose."""
        model = self.sim.model
        inertia = np.diag(model.mass_matrix(self.sim.q))[model.joint_index]
        self._hold_kp = inertia * self.hold_wn ** 2
        self._hold_kd = inertia * 2.0 * self.hold_zeta * self.hold_wn

    @property
    def held_pose(self) -> FloatArray | None:
        """The joint pose the hold policy holds (rad), or None while a live command drives the machine (and
        on a hydraulic simulator, where the closed valves hold it)."""
        return self._hold_q.copy() if (self.fallback_active and self.timeout_policy == 'hold'
                                       and self.sim.hydraulics is None) else None

    def _apply_hold(self) -> None:
        sim = self.sim
        hold = self._hold_command
        _hold_kernel(sim.q, sim.qd, self._hold_q, self._hold_kp, self._hold_kd, self._hold_slew0, self._hold_cyl0,
                     self._hold_inv_arm, hold)
        limits = self.hold_limits
        if np.any(np.abs(hold) > limits):           # saturate to the node's own command limits, and say so
            if not self.hold_saturated:
                self.hold_saturated = True
                if self.on_hold_saturated is not None:
                    self.on_hold_saturated(hold.copy())
            np.clip(hold, -limits, limits, out=hold)
        self._command(hold[0], hold[1:])

    def _command(self, slew_torque_nm: float, cylinder_forces_n: FloatArray) -> None:
        self.sim.command(slew_torque_nm=slew_torque_nm, cylinder_forces_n=cylinder_forces_n)
        if self.on_applied is not None:
            self.on_applied(self.sim.step_count, slew_torque_nm, cylinder_forces_n)


    def _valves(self, spools: FloatArray) -> None:
        self.sim.valve_command(spools)
        if self.on_valves_applied is not None:
            self.on_valves_applied(self.sim.step_count, spools)


@njit(cache=True)
def _hold_kernel(q: FloatArray, qd: FloatArray, hold_q: FloatArray, kp: FloatArray, kd: FloatArray, slew0: float,
                 cyl0: FloatArray, inv_arm: FloatArray, out: FloatArray) -> None:
    """The hold law (:meth:`CommandPolicy.engage_fallback`) in one compiled call: tau = kp (q* - q) - kd qd on
    the joints (the last four coordinates), out = (slew0 + tau_1, cyl0_i + tau_i+1 / (ds_i/dq_i+1))."""
    j0 = q.shape[0] - 4
    out[0] = slew0 + (kp[0] * (hold_q[0] - q[j0]) - kd[0] * qd[j0])
    for i in range(3):
        tau = kp[i + 1] * (hold_q[i + 1] - q[j0 + i + 1]) - kd[i + 1] * qd[j0 + i + 1]
        out[i + 1] = cyl0[i] + tau * inv_arm[i]


@njit(cache=True)
def _speed2(q: FloatArray, qd: FloatArray) -> float:
    """|qd|^2, or NaN if q or qd is not finite."""
    speed2 = 0.0
    for i in range(qd.shape[0]):
        if not (math.isfinite(q[i]) and math.isfinite(qd[i])):
            return math.nan
        speed2 += qd[i] * qd[i]
    return speed2


def divergence(sim: Simulator, speed_limit: float) -> float | None:
    """|qd| if the state has diverged (|qd| > ``speed_limit`` or a non-finite q or qd), else None."""
    speed2 = _speed2(sim.q, sim.qd)     # NaN fails the comparison
    if speed2 <= speed_limit * speed_limit:
        return None
    return math.sqrt(speed2) if math.isfinite(speed2) else speed2
