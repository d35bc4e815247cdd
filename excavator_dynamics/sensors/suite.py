"""The sensors of one machine and their schedule, ROS-free: :class:`SensorSuite`.

Each group (the IMUs, the GNSS receiver, the hydraulic transducers) samples every ``period`` physics steps
(its ``rate_hz`` in whole steps of the physics rate) at the state of that step, stamped with that step's sim
time; a sample is released ``latency_s`` later, at the first publication then (:meth:`release`).

The states come from the suite's record, :attr:`ring` (conventions.record_offsets): the simulator's steps
write the state of each step that is a multiple of :attr:`period` into it (``Simulator.step``: in the
soil's compiled steps, with no Python at the sample's step), or :meth:`record` does, from a given state. A
group computes its samples from those rows when they are released, in the order they were taken, so that a
sample time costs one Python call in all, where the node publishes it; what changes the samples to come
(:meth:`set_fix_status`) or reads the random state (:meth:`state`) first computes the samples recorded up to
its step (:meth:`flush`). Deterministic: one seed, the same values; the suite's whole random state is
:meth:`state` (JSON-able) and :meth:`set_state`.
"""
from __future__ import annotations

import math
from collections import deque
from collections.abc import Callable, Sequence
from functools import partial
from typing import Any

import numpy as np

from ..config import ConfigError
from ..conventions import SensorInputs, physics_clock, record_offsets, record_row, record_width, write_record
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


_Take = Callable[[int, np.ndarray, int, int], Sequence[Any] | None]


class _Group:
    """One group's schedule: its next sample time (the step, the time it is due for release)."""

    __slots__ = ('ahead', 'latency_ns', 'next_release_ns', 'next_step', 'period', 'take')

    def __init__(self, period: int, latency_ns: int, take: _Take, ahead: _Take | None = None) -> None:
        #: take(stamp ns, ring, period, step): the group's samples of a recorded step (None: not taken) at
        #: their release; ``ahead`` the same before it (:meth:`SensorSuite.flush`: nothing sent to a sink)
        self.period, self.latency_ns, self.take = period, latency_ns, take
        self.ahead = take if ahead is None else ahead
        self.next_step = 0
        self.next_release_ns = latency_ns


class SensorSuite:
    """The configured sensors on ``model``, sampled on the physics steps of ``physics_rate_hz``.

    Args:
        config: the parsed ``sensors:`` section.
        model: the ExcavatorModel (its kinematics, which no payload changes: the Simulator's model).
        physics_rate_hz: the physics rate (each sensor's rate must divide it); the stamps are its steps' sim
            times in whole nanoseconds, as the node's clock (the rate as a fraction of denominator <= 1000).
        hydraulic: the simulator has the hydraulic circuit (the transducers need it).
        fix_status: the GNSS fix status at start (fix, float, none).
    """

    def __init__(self, config: SensorConfig, model: Any, *, physics_rate_hz: float, hydraulic: bool = False,
                 fix_status: str = 'fix') -> None:
        self.config = config
        self.model = model
        self.physics_rate_hz = float(physics_rate_hz)
        rate = physics_clock(physics_rate_hz)
        self._ns_num, self._ns_den = 1_000_000_000 * rate.denominator, rate.numerator
        root = np.random.SeedSequence(config.seed)
        imu_seed, gnss_seed, hyd_seed = root.spawn(3)
        self.imus = self.gnss = self.transducers = None
        groups = []
        c = config
        if c.imu.enabled and c.imu.mounts:
            self.imus = imus = ImuArray(c.imu, model, imu_seed)
            groups.append(_Group(period_steps(c.imu.rate_hz, physics_rate_hz,
                                                     f'{c.source}: sensors.imu.rate_hz'),
                                 round(c.imu.latency_s * 1e9), imus.take, partial(imus.take, send=False)))
        if c.gnss.enabled:
            gnss = self.gnss = GnssReceiver(c.gnss, model, gnss_seed, fix_status=fix_status)
            groups.append(_Group(period_steps(c.gnss.rate_hz, physics_rate_hz,
                                                      f'{c.source}: sensors.gnss.rate_hz'),
                                 round(c.gnss.latency_s * 1e9), gnss.take))
        if c.hydraulic.enabled and hydraulic:
            self.transducers = HydraulicTransducers(c.hydraulic, hyd_seed)
            groups.append(_Group(period_steps(c.hydraulic.rate_hz, physics_rate_hz,
                                                           f'{c.source}: sensors.hydraulic.rate_hz'),
                                 round(c.hydraulic.latency_s * 1e9), self._take_hydraulic))
        self.groups: tuple[_Group, ...] = tuple(groups)
        #: the record's period: the steps every group samples at are multiples of it (0: no group)
        self.period = math.gcd(*(g.period for g in groups)) if groups else 0
        #: the sensors' record (conventions.record_offsets), sized by :meth:`attach`
        self.ring = np.empty((0, record_width(model.dof)))
        self._reserve(1)
        #: (release time ns, a group's samples) computed ahead of their release (:meth:`flush`), in release order
        self._pending: deque[tuple[int, Sequence[Any]]] = deque()
        #: the first sample time's release time ns: a publication checks it alone
        self.next_release_ns = _NEVER
        self._update_next()
        self.dropped_count = 0          # the groups' sample times not taken: a state not finite, a step not recorded

    def stamp_ns(self, step: int) -> int:
        """The sim time of physics step ``step``, whole nanoseconds (as the node's clock)."""
        return step * self._ns_num // self._ns_den

    @property
    def keys(self) -> tuple[str, ...]:
        """The topic keys (recording/topics.py) this suite publishes."""
        keys: list[str] = []
        if self.imus is not None:
            keys += self.imus.keys
        if self.gnss is not None:
            keys += self.gnss.sample_keys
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

    # -- the record and the schedule -----------------------------------------------------------------
    def _reserve(self, batch: int) -> None:
        """A record that holds every row not yet released: a sample's latency and two batches of steps."""
        if not self.period:
            return
        longest = max(-(-g.latency_ns * self._ns_den // self._ns_num) for g in self.groups)
        rows = max(8, (longest + 2 * batch) // self.period + 4)
        if rows > self.ring.shape[0]:
            self.ring = np.full((rows, self.ring.shape[1]), -1.0)       # step -1: no row recorded

    def attach(self, step: int, batch: int) -> None:
        """A simulation records into :attr:`ring` from ``step`` on, in batches of up to ``batch`` steps
        (``SteppedSimulation.sampler``): each group's next sample is its first step after ``step``."""
        self._reserve(batch)
        for g in self.groups:
            g.next_step = (step // g.period + 1) * g.period
            g.next_release_ns = self.stamp_ns(g.next_step) + g.latency_ns
        self._update_next()

    def detach(self) -> None:
        """No simulation records into :attr:`ring` any more: no sample time is released from it (those
        computed ahead still are) until :meth:`attach`."""
        for g in self.groups:
            g.next_release_ns = _NEVER
        self._update_next()

    def due(self, step: int) -> bool:
        """Whether a group samples at ``step``."""
        return any(step % g.period == 0 for g in self.groups)

    def record(self, step: int, inputs: SensorInputs) -> None:
        """Record a given state as physics step ``step`` (offline: what the simulator's steps write), if a
        group samples there; its samples are computed when released. Rows are reused after the record's
        length (:attr:`ring`): release them in time."""
        if self.due(step):
            write_record(record_row(self.ring, self.period, step), step, inputs)

    def _take_hydraulic(self, stamp_ns: int, ring: np.ndarray, period: int, step: int) -> list[Any] | None:
        row = record_row(ring, period, step)
        n = self.model.dof
        at_q, at_qd, _, chambers, pump, lengths = record_offsets(n)
        if row[0] != step or not math.isfinite(float(row[at_q:at_qd + n].sum() + row[chambers:pump + 1].sum())):
            return None
        assert self.transducers is not None
        return self.transducers.sample(stamp_ns, row[chambers:chambers + 8].reshape(4, 2), float(row[pump]),
                                       row[lengths:lengths + 3].copy())

    def _update_next(self) -> None:
        best = self._pending[0][0] if self._pending else _NEVER
        for g in self.groups:           # a loop: a generator's min costs twice as much after a sleep
            if g.next_release_ns < best:
                best = g.next_release_ns
        self.next_release_ns = best

    def release(self, now_ns: int, last_step: int = _NEVER, *, timed: bool = False) -> list[Any]:
        """The sample times whose latency has passed at ``now_ns``, each one group's samples (the IMUs': an
        :class:`~.imu.ImuSamples`), oldest first within a group, computed now from their recorded rows (a row
        that holds another step or a state not finite gives none, counted in :attr:`dropped_count`).

        ``last_step`` and ``timed`` are :meth:`flush`'s: only the sample times taken up to that step, each as
        (its release time ns, its samples), the ones computed ahead left for the caller to keep."""
        out: list[Any] = []
        pending = self._pending
        if not timed:
            while pending and pending[0][0] <= now_ns:
                out.append(pending.popleft()[1])
        best = pending[0][0] if pending else _NEVER
        ring, period, num, den = self.ring, self.period, self._ns_num, self._ns_den
        for g in self.groups:           # one loop for the schedule and the next release (a call costs µs here)
            release = g.next_release_ns
            if release <= now_ns:
                step, latency, take = g.next_step, g.latency_ns, g.ahead if timed else g.take
                while release <= now_ns and step <= last_step:
                    samples = take(release - latency, ring, period, step)
                    if samples is None:
                        self.dropped_count += 1
                    else:
                        out.append((release, samples) if timed else samples)
                    step += g.period
                    release = step * num // den + latency
                g.next_step, g.next_release_ns = step, release
            if release < best:
                best = release
        self.next_release_ns = best
        return out

    def flush(self, step: int) -> None:
        """Compute every sample time recorded up to ``step`` now (they are released at their times)."""
        ahead = self.release(_NEVER, step, timed=True)
        self._pending = deque(sorted([*self._pending, *ahead], key=lambda item: item[0]))    # stable
        self._update_next()

    def set_fix_status(self, status: str, step: int) -> None:
        """The GNSS fix status of the samples after physics step ``step`` (those up to it are computed first)."""
        self.flush(step)
        if self.gnss is not None:
            self.gnss.set_fix_status(status)

    # -- the random state (replay) -----------------------------------------------------------------------
    def state(self, step: int) -> dict:
        """Everything random about the suite after the samples up to physics step ``step`` (computed first):
        generators, biases, the fix status; JSON-able."""
        self.flush(step)
        return {'imu': None if self.imus is None else self.imus.state(),
                'gnss': None if self.gnss is None else self.gnss.state(),
                'hydraulic': None if self.transducers is None else self.transducers.state()}

    def set_state(self, state: dict) -> None:
        for part, obj in (('imu', self.imus), ('gnss', self.gnss), ('hydraulic', self.transducers)):
            if obj is not None and state.get(part) is not None:
                obj.set_state(state[part])
