"""The sensors of one machine and their schedule, ROS-free: :class:`SensorSuite`.

Each group (the IMUs, the GNSS receiver, the hydraulic transducers) samples every ``period`` physics steps
(its ``rate_hz`` in whole steps of the physics rate) at the state of that step, stamped with that step's sim
time; a sample is released ``latency_s`` later (:meth:`release` at a publication hands out those due).
The caller steps the simulation to each :meth:`next_due` step (the node's ``SteppedSimulation`` splits its
batches there) and calls :meth:`sample` with the state's inputs; a publication at or after
:attr:`next_release_ns` takes the samples due (:meth:`release`). Deterministic: one seed, the same values; the
suite's whole random state is :meth:`state` (JSON-able) and :meth:`set_state`.
"""
from __future__ import annotations

import math
from collections import deque
from collections.abc import Callable, Sequence
from typing import Any, NamedTuple

import numpy as np

from ..config import ConfigError
from ..conventions import SensorInputs
from .config import SensorConfig
from .gnss import GnssReceiver
from .imu import ImuArray
from .transducers import HydraulicTransducers

_NEVER = 1 << 62        # a step or a time that never comes


def period_steps(rate_hz: float, physics_rate_hz: float, field: str) -> int:
    """A sensor rate as whole physics steps; ConfigError naming the field if it is not a whole number."""
    ratio = physics_rate_hz / rate_hz
    n = round(ratio)
    if n < 1 or abs(ratio - n) > 1e-9 * ratio:
        raise ConfigError(f'{field}: physics_rate_hz / rate_hz = {physics_rate_hz:g} / {rate_hz:g} must be a '
                          'whole number (a sample every N physics steps)')
    return n


class _Group(NamedTuple):
    name: str
    period: int
    latency_ns: int
    sample: Callable[[int, SensorInputs], Sequence[Any] | None]       # None: the state is not finite


class SensorSuite:
    """The configured sensors on ``model``, sampled on the physics steps of ``physics_rate_hz``.

    Args:
        config: the parsed ``sensors:`` section.
        model: the ExcavatorModel (its kinematics, which no payload changes: the Simulator's model).
        physics_rate_hz: the physics rate (each sensor's rate must divide it).
        hydraulic: the simulator has the hydraulic circuit (the transducers need it).
        fix_status: the GNSS fix status at start (fix, float, none).
    """

    def __init__(self, config: SensorConfig, model: Any, *, physics_rate_hz: float, hydraulic: bool = False,
                 fix_status: str = 'fix') -> None:
        self.config = config
        self.model = model
        self.physics_rate_hz = float(physics_rate_hz)
        root = np.random.SeedSequence(config.seed)
        imu_seed, gnss_seed, hyd_seed = root.spawn(3)
        self.imus = self.gnss = self.transducers = None
        groups = []
        c = config
        if c.imu.enabled and c.imu.mounts:
            self.imus = imus = ImuArray(c.imu, model, imu_seed)
            groups.append(_Group('imu', period_steps(c.imu.rate_hz, physics_rate_hz,
                                                     f'{c.source}: sensors.imu.rate_hz'),
                                 round(c.imu.latency_s * 1e9), imus.sample_inputs))
        if c.gnss.enabled:
            gnss = self.gnss = GnssReceiver(c.gnss, model, gnss_seed, fix_status=fix_status)
            groups.append(_Group('gnss', period_steps(c.gnss.rate_hz, physics_rate_hz,
                                                      f'{c.source}: sensors.gnss.rate_hz'),
                                 round(c.gnss.latency_s * 1e9), lambda t, x: gnss.sample(t, x.q)))
        if c.hydraulic.enabled and hydraulic:
            transducers = self.transducers = HydraulicTransducers(c.hydraulic, hyd_seed)

            def sample_hydraulic(t: int, x: SensorInputs) -> list[Any] | None:
                if x.chamber_pressures_pa is None or x.cylinder_lengths_m is None:
                    raise ValueError('hydraulic sensors: the inputs carry no chamber pressures or cylinder lengths')
                if not math.isfinite(x.q @ x.qd + x.chamber_pressures_pa.sum() + x.pump_pressure_pa):
                    return None
                return transducers.sample(t, x.chamber_pressures_pa, x.pump_pressure_pa, x.cylinder_lengths_m)
            groups.append(_Group('hydraulic', period_steps(c.hydraulic.rate_hz, physics_rate_hz,
                                                           f'{c.source}: sensors.hydraulic.rate_hz'),
                                 round(c.hydraulic.latency_s * 1e9), sample_hydraulic))
        self.groups: tuple[_Group, ...] = tuple(groups)
        #: (release time ns, a group's samples), in release order
        self._pending: deque[tuple[int, Sequence[Any]]] = deque()
        #: the first pending sample's release time ns (a large number if none): a publication checks it alone
        self.next_release_ns = _NEVER
        self.sample_count = 0
        self.dropped_count = 0

    @property
    def keys(self) -> tuple[str, ...]:
        """The topic keys (recording/topics.py) this suite publishes."""
        keys: list[str] = []
        if self.imus is not None:
            keys += self.imus.keys
        if self.gnss is not None:
            keys += [*self.gnss.keys, 'gnss_heading']
        if self.transducers is not None:
            keys.append('sensor_chamber_pressures')
            if self.config.hydraulic.pump_pressure:
                keys.append('sensor_pump_pressure')
            if self.config.hydraulic.strokes:
                keys.append('sensor_cylinder_strokes')
        return tuple(keys)

    def urdf_frames(self) -> list[tuple[str, str, np.ndarray, np.ndarray]]:
        """The sensor frames as URDF fixed joints: (child frame, parent link, xyz, rpy) in the link frame."""
        frames = []
        if self.imus is not None:
            frames += [(m.frame_id, m.body, m.xyz_m, m.rpy_rad) for m in self.imus.mounts]
        if self.gnss is not None:
            frames += [(f'gnss_{name}', 'platform', xyz, np.zeros(3)) for name, xyz in self.config.gnss.antennas]
        return frames

    # -- the schedule --------------------------------------------------------------------------------
    def due(self, step: int) -> bool:
        return any(step % g.period == 0 for g in self.groups)

    def next_due(self, step: int) -> int:
        """The first step after ``step`` at which a group samples (a large number if none ever does)."""
        best = _NEVER
        for g in self.groups:           # a loop: a generator's min costs twice as much after a sleep
            nxt = (step // g.period + 1) * g.period
            if nxt < best:
                best = nxt
        return best

    def sample(self, step: int, stamp_ns: int, inputs: Callable[[], SensorInputs]) -> int:
        """Sample the groups due at ``step`` (``inputs()`` is called once, if any is); returns how many
        samples were taken. A state that is not finite (a divergence) gives none: a group's sample is None
        then (each checks what it reads, in its compiled call)."""
        x = None
        n = 0
        pending = self._pending
        mark = len(pending)
        unordered = False
        for g in self.groups:
            if step % g.period:
                continue
            if x is None:
                x = inputs()
            samples = g.sample(stamp_ns, x)
            if samples is None:                     # not finite: none of this step's samples
                while len(pending) > mark:
                    pending.pop()
                self.dropped_count += 1
                return 0
            release = stamp_ns + g.latency_ns
            if pending and pending[-1][0] > release:
                unordered = True
            pending.append((release, samples))          # a group's samples leave together
            n += len(samples)
        if unordered:           # a stable sort: samples released at the same time keep their order
            self._pending = pending = deque(sorted(pending, key=lambda item: item[0]))
        if pending:
            self.next_release_ns = pending[0][0]
        self.sample_count += n
        return n

    def release(self, now_ns: int) -> Sequence[Any]:
        """The samples whose latency has passed at ``now_ns``, oldest release first (one group's sample time
        alone: that group's own sequence, e.g. an :class:`~.imu.ImuSamples`)."""
        pending = self._pending
        if not pending or pending[0][0] > now_ns:
            return []
        first = pending.popleft()[1]
        out: Sequence[Any] = first
        if pending and pending[0][0] <= now_ns:
            out = list(first)
            while pending and pending[0][0] <= now_ns:
                out.extend(pending.popleft()[1])
        self.next_release_ns = pending[0][0] if pending else _NEVER
        return out

    def set_fix_status(self, status: str) -> None:
        if self.gnss is not None:
            self.gnss.set_fix_status(status)

    # -- the random state (replay) -----------------------------------------------------------------------
    def state(self) -> dict:
        """Everything random about the suite now (generators, biases, the fix status), JSON-able."""
        return {'imu': None if self.imus is None else self.imus.state(),
                'gnss': None if self.gnss is None else self.gnss.state(),
                'hydraulic': None if self.transducers is None else self.transducers.state()}

    def set_state(self, state: dict) -> None:
        for part, obj in (('imu', self.imus), ('gnss', self.gnss), ('hydraulic', self.transducers)):
            if obj is not None and state.get(part) is not None:
                obj.set_state(state[part])
