"""The sensors on the node's simulation core, ROS-free: a :class:`~excavator_dynamics.sensors.SensorSuite`
sampled at its steps of a :class:`~excavator_dynamics.sim.stepping.SteppedSimulation` (the core splits its
batches there), stamped with the core's sim time (monotonic across resets), from the Simulator's state."""
from __future__ import annotations

from collections.abc import Sequence
from typing import TYPE_CHECKING, Any

from .stepping import SteppedSimulation

if TYPE_CHECKING:
    from ..sensors.suite import SensorSuite


class SuiteSampler:
    """The :class:`~excavator_dynamics.sim.stepping.Sampler` of a SensorSuite on a core."""

    def __init__(self, suite: SensorSuite, core: SteppedSimulation) -> None:
        self.suite, self.core = suite, core
        self.due = suite.due
        self.next_due = suite.next_due

    def sample(self, step: int) -> None:
        core = self.core
        self.suite.sample(step, core.time_ns(step), core.sim.sensor_inputs)

    def release(self, now_ns: int) -> Sequence[Any]:
        """The samples due for publication at ``now_ns`` (their latency passed)."""
        return self.suite.release(now_ns)


def attach_sensors(suite: SensorSuite, core: SteppedSimulation) -> SuiteSampler:
    """Sample ``suite`` on ``core``'s steps from now on; returns the sampler (its :meth:`~SuiteSampler.release`)."""
    sampler = SuiteSampler(suite, core)
    core.sampler = sampler
    return sampler
