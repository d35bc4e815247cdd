"""The node's simulation core without ROS: the Simulator, its command policy, sim time across resets, and
the rules of a batch of steps (the pending command or the fallback, the steps, the divergence check, the
publication points). The node wraps it in a lock and wires its hooks to publishers and the logger.
"""
from __future__ import annotations

from collections.abc import Callable
from fractions import Fraction
from typing import Protocol

from ..conventions import DIVERGENCE_POLICIES, FloatArray
from .command_policy import CommandPolicy, divergence
from .simulator import Simulator

#: ``pending(step)``: the received (slew torque, cylinder forces, spools) to apply from ``step``, each None if
#: not received (:meth:`CommandPolicy.apply`'s arguments), or None.
Pending = Callable[[int], 'tuple[float | None, FloatArray | None, FloatArray | None] | None']


class Sampler(Protocol):
    """What the sensors read of the simulation (a :class:`~excavator_dynamics.sensors.SensorSuite`): a
    record of the state at each physics step that is a multiple of :attr:`period` (counted across resets, as
    :attr:`SteppedSimulation.total_steps`), which the simulator's steps write into :attr:`ring`
    (conventions.record_offsets); the sampler computes its samples from it when they are released."""

    ring: FloatArray
    period: int

    def attach(self, step: int, batch: int) -> None: ...
    def detach(self) -> None: ...


class SteppedSimulation:
    """A Simulator stepped in batches under the node's command rules.

    Args:
        sim: the simulator.
        policy: its command policy (live command, timeout, hold or zero).
        rate_hz: the physics rate as an exact fraction (stamps are whole nanoseconds from it).
        steps_per_publish: physics steps per publication.
        pending: returns the received command to apply, or None (see :data:`Pending`).
        publish: called at every publication point, after the steps.
        publish_terrain: called when a terrain period of sim time has passed (``terrain_steps``).
        on_timeout, on_divergence: told of a command timeout, and of a divergence (with |qd|).
        speed_limit: the divergence bound on |qd|; ``divergence_policy``: ``reset`` or ``pause``.
        sampler: the sensors (:class:`Sampler`, the node's SensorSuite), or None: a batch's steps write the
            states it records (told the steps from now and the batch when set, and when replaced). Settable at
            any time.
    """

    def __init__(self, sim: Simulator, policy: CommandPolicy, *, rate_hz: Fraction, steps_per_publish: int,
                 pending: Pending, publish: Callable[[], None], publish_terrain: Callable[[], None],
                 on_timeout: Callable[[], None], on_divergence: Callable[[float], None],
                 speed_limit: float, divergence_policy: str = 'reset', terrain_steps: int = 0,
                 sampler: Sampler | None = None) -> None:
        if divergence_policy not in DIVERGENCE_POLICIES:
            raise ValueError(f'SteppedSimulation: divergence_policy {divergence_policy!r} is not one of '
                             f'{", ".join(DIVERGENCE_POLICIES)}')
        self.sim, self.policy, self.rate_hz = sim, policy, rate_hz
        # ns per step = 1e9 / rate_hz as two ints: an exact stamp without Fraction's Python properties
        self._ns_num, self._ns_den = 1_000_000_000 * rate_hz.denominator, rate_hz.numerator
        self.steps_per_publish = steps_per_publish
        self.terrain_steps = terrain_steps
        self.speed_limit = speed_limit
        self.divergence_policy = divergence_policy
        self.step_offset = 0          # sim steps before the last reset: keeps /clock monotonic
        self.diverged = False         # under the pause policy, until reset()
        self.divergence_count = 0
        self._pending, self._publish, self._publish_terrain = pending, publish, publish_terrain
        self._on_timeout, self._on_divergence = on_timeout, on_divergence
        self._sampler: Sampler | None = None
        self.sampler = sampler

    @property
    def sampler(self) -> Sampler | None:
        return self._sampler

    @sampler.setter
    def sampler(self, sampler: Sampler | None) -> None:
        old = self._sampler
        if old is not None and old is not sampler:
            old.detach()
        self._sampler = sampler
        if sampler is not None:
            sampler.attach(self.total_steps, self.steps_per_publish)

    @property
    def total_steps(self) -> int:
        """Physics steps since start, across resets (sim time = total_steps / physics_rate_hz)."""
        return self.step_offset + self.sim.step_count

    def time_ns(self, steps: int | None = None) -> int:
        """The stamp of ``steps`` (default: now), whole nanoseconds of sim time."""
        if steps is None:
            steps = self.step_offset + self.sim.step_count
        return steps * self._ns_num // self._ns_den

    def steps(self, n: int, batch: int) -> int:
        """``n`` physics steps in batches that end on multiples of ``batch``; returns the steps done (fewer
        if the state diverged)."""
        done = 0
        while done < n and not self.diverged:
            k = min(n - done, batch - self.total_steps % batch)
            if not self._batch(k):
                break
            done += k
        return done

    def reset(self, sim: Simulator | None = None) -> None:
        """Back to the initial state (or onto ``sim``, a rebuilt simulator); fallback engaged.

        One step of sim time passes in a reset, so the reset state gets a stamp of its own and the stamps
        strictly increase.
        """
        self.step_offset += self.sim.step_count + 1
        if sim is not None:
            self.sim = sim
            self.policy.attach(sim)
        else:
            self.sim.reset()
        self.diverged = False
        self.policy.clear()

    def _batch(self, k: int) -> bool:
        """``k`` steps with one command: the received one, else the policy's; False if it diverged."""
        received = self._pending(self.sim.step_count)
        if received is not None:
            self.policy.apply(*received)
        if self.policy.before_steps():
            self._on_timeout()
        before = self.total_steps
        sampler = self._sampler
        if sampler is None:
            self.sim.step(k)
        else:                           # the same steps, the same bits, the sensors' states recorded
            self.sim.step(k, sampler.ring, sampler.period, before)
        speed = divergence(self.sim, self.speed_limit)
        if speed is not None:
            self.divergence_count += 1
            if self.divergence_policy == 'pause':
                self.diverged = True
            self._on_divergence(speed)
            return False
        after = self.total_steps
        if after % self.steps_per_publish == 0:
            self._publish()
        if self.terrain_steps and after // self.terrain_steps != before // self.terrain_steps:
            self._publish_terrain()
        return True
