"""Sensor error models, ROS-free: an inertial triad's errors (white noise, bias instability as a first-order
Gauss-Markov process, bias random walk, turn-on bias, scale factor, misalignment, range, resolution) and a
scalar transducer's (white noise, range, resolution).

Every random source draws from a generator of its own (spawned from the sensor's seed), so a block of n
samples (:meth:`TriadErrors.apply` on (n, 3)) gives the same numbers as n calls of one sample, and the same
seed gives the same values.

Allan deviation of the models (IEEE Std 952-1997, Annex C): white noise of density N (unit/sqrt(Hz)) gives
sigma(tau) = N / sqrt(tau); a Gauss-Markov bias of stationary sigma_b and correlation time T_c peaks at
sigma(tau) = 0.4367 sigma_b at tau = 1.893 T_c (:data:`GM_PEAK_RATIO`, :data:`GM_PEAK_TAU`); a bias random walk
of K (unit/s/sqrt(Hz)) gives K sqrt(tau / 3). ``bias_instability`` is that peak, which is how MEMS datasheets
quote the in-run bias stability (the minimum of the measured Allan curve).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, fields
from typing import Any

import numpy as np

#: The peak of a first-order Gauss-Markov process's Allan deviation over its stationary sigma ...
GM_PEAK_RATIO = 0.6174
#: ... and where it is, in correlation times.
GM_PEAK_TAU = 1.8926


@dataclass(frozen=True)
class AxisErrors:
    """The error figures of one kind of inertial sensor (every axis of a triad alike), in its SI unit
    (rad/s for a gyroscope, m/s^2 for an accelerometer)."""

    noise_density: float = 0.0            # white noise, unit/sqrt(Hz)
    bias_instability: float = 0.0         # the Allan-deviation peak of the Gauss-Markov bias, unit
    bias_correlation_time_s: float = 100.0
    random_walk: float = 0.0              # bias random walk, unit/s/sqrt(Hz)
    turn_on_bias: float = 0.0             # sigma of the constant bias drawn from the seed, unit
    scale_factor: float = 0.0             # sigma of each axis's scale-factor error (fraction)
    misalignment_rad: float = 0.0         # sigma of each cross-axis (small-angle) term, rad
    range: float = math.inf               # the output saturates at +-range, unit
    resolution: float = 0.0               # the output's step (LSB), unit; 0 = none

    @classmethod
    def names(cls) -> tuple[str, ...]:
        return tuple(f.name for f in fields(cls))


def _generators(seed: np.random.SeedSequence, n: int) -> list[np.random.Generator]:
    return [np.random.Generator(np.random.PCG64(s)) for s in seed.spawn(n)]


class TriadErrors:
    """The errors of one triad (three orthogonal axes of one kind), with their state (the biases).

    Args:
        errors: the figures; ``noise=False`` gives the ideal sensor (only the range and the resolution).
        rate_hz: the sample rate (the white noise's sigma is ``noise_density * sqrt(rate_hz)``).
        seed: a SeedSequence of its own (the triad's).
    """

    def __init__(self, errors: AxisErrors, rate_hz: float, seed: np.random.SeedSequence, *, noise: bool = True
                 ) -> None:
        self.errors, self.noise = errors, bool(noise)
        self.dt_s = 1.0 / float(rate_hz)
        e = errors
        fixed, self._gm_rng, self._rw_rng, self._white_rng = _generators(seed, 4)
        self.sigma_white = e.noise_density * math.sqrt(rate_hz)
        self.phi = math.exp(-self.dt_s / e.bias_correlation_time_s)
        self.sigma_gm = e.bias_instability / GM_PEAK_RATIO
        self._gm_drive = self.sigma_gm * math.sqrt(1.0 - self.phi * self.phi)
        self._rw_step = e.random_walk * math.sqrt(self.dt_s)
        # the constant errors of this unit: drawn once from the seed
        draws = fixed.standard_normal(3 + 3 + 6 + 3)
        self.turn_on = e.turn_on_bias * draws[0:3]
        matrix = np.eye(3) + np.diag(e.scale_factor * draws[3:6])
        off = e.misalignment_rad * draws[6:12]
        matrix[0, 1], matrix[0, 2], matrix[1, 0], matrix[1, 2], matrix[2, 0], matrix[2, 1] = off
        self.matrix = matrix if self.noise else np.eye(3)
        self.bias_gm = self.sigma_gm * draws[12:15]      # the Gauss-Markov bias starts stationary
        self.bias_rw = np.zeros(3)

    def apply(self, true: np.ndarray) -> np.ndarray:
        """The measured values of (3,) or (n, 3) true values at consecutive samples; advances the biases."""
        x = np.asarray(true, dtype=float)
        single = x.ndim == 1
        x = x.reshape(-1, 3)
        if self.noise:
            n = x.shape[0]
            y = x @ self.matrix.T + self.turn_on
            drive = self._gm_rng.standard_normal((n, 3)) * self._gm_drive
            from scipy.signal import lfilter
            gm, _ = lfilter([1.0], [1.0, -self.phi], drive, axis=0, zi=(self.phi * self.bias_gm)[None, :])
            self.bias_gm = gm[-1].copy()
            rw = self.bias_rw + np.cumsum(self._rw_rng.standard_normal((n, 3)) * self._rw_step, axis=0)
            self.bias_rw = rw[-1].copy()
            y = y + gm + rw + self._white_rng.standard_normal((n, 3)) * self.sigma_white
        else:
            y = x.copy()
        y = quantise(np.clip(y, -self.errors.range, self.errors.range), self.errors.resolution)
        return y[0] if single else y

    def state(self) -> dict:
        """The triad's state (JSON-able): the generators and the biases (:meth:`set_state` restores it)."""
        return {'gm': self._gm_rng.bit_generator.state, 'rw': self._rw_rng.bit_generator.state,
                'white': self._white_rng.bit_generator.state, 'bias_gm': self.bias_gm.tolist(),
                'bias_rw': self.bias_rw.tolist()}

    def set_state(self, state: dict) -> None:
        self._gm_rng.bit_generator.state = state['gm']
        self._rw_rng.bit_generator.state = state['rw']
        self._white_rng.bit_generator.state = state['white']
        self.bias_gm = np.array(state['bias_gm'], dtype=float)
        self.bias_rw = np.array(state['bias_rw'], dtype=float)


def quantise(x: np.ndarray, step: float) -> np.ndarray:
    """x rounded to multiples of ``step`` (none for step 0)."""
    return np.round(x / step) * step if step > 0 else x


class TransducerErrors:
    """A scalar transducer (or several alike): white noise of ``sigma``, range [low, high], resolution."""

    def __init__(self, sigma: float, low: float, high: float, resolution: float, seed: np.random.SeedSequence,
                 *, noise: bool = True) -> None:
        self.sigma, self.low, self.high, self.resolution, self.noise = sigma, low, high, resolution, noise
        (self._rng,) = _generators(seed, 1)

    def apply(self, true: np.ndarray) -> np.ndarray:
        x = np.asarray(true, dtype=float)
        if self.noise and self.sigma > 0:
            x = x + self._rng.standard_normal(x.shape) * self.sigma
        return quantise(np.clip(x, self.low, self.high), self.resolution)

    def state(self) -> dict:
        return {'rng': self._rng.bit_generator.state}

    def set_state(self, state: dict) -> None:
        self._rng.bit_generator.state = state['rng']


def redrawn_state(state: Any, shape: tuple[int, ...]) -> Any:
    """A PCG64 bit generator's ``state`` after ``standard_normal(shape)`` from it: where a block of draws
    drawn from ``state`` stands after the samples of ``shape`` (a block's draws are those of one call a
    sample: ``standard_normal`` keeps no state beside the bit generator's)."""
    bits = np.random.PCG64()
    bits.state = state
    np.random.Generator(bits).standard_normal(shape)
    return bits.state


class NormalDraws:
    """One generator's standard normal draws, ``size`` floats a sample, drawn ``block`` samples at a time (one
    numpy call a block, where one a sample costs tens of µs after the physics thread's sleep:
    docs/performance.md); the same numbers as a call a sample. :meth:`state` is the generator's state at the
    samples taken, as if each had been drawn alone."""

    def __init__(self, rng: np.random.Generator, size: int, *, block: int = 100) -> None:
        self._rng, self.size, self.block = rng, int(size), int(block)
        self._rows: list[list[float]] = []
        self._used = 0
        self._block_state: Any = None      # the generator's state when the block was drawn

    def next(self) -> list[float]:
        """The next sample's ``size`` draws, as floats."""
        used = self._used
        if used == len(self._rows):
            self._block_state = self._rng.bit_generator.state
            self._rows = self._rng.standard_normal((self.block, self.size)).tolist()
            used = 0
        self._used = used + 1
        return self._rows[used]

    def state(self) -> Any:
        """The bit generator's state (JSON-able) at the samples taken."""
        if not self._rows:
            return self._rng.bit_generator.state
        return redrawn_state(self._block_state, (self._used, self.size))

    def set_state(self, state: Any) -> None:
        self._rng.bit_generator.state = state
        self._rows, self._used = [], 0


def _kernel_state(bias_gm: Any, bias_rw: Any, block: Any = ()) -> np.ndarray:
    """A :class:`TriadBank`'s :attr:`~TriadBank.kernel_state`: no draw taken of ``block``, the biases, the block."""
    return np.concatenate([[0.0], np.ravel(bias_gm), np.ravel(bias_rw), np.ravel(block)]).astype(float)


class TriadBank:
    """Several :class:`TriadErrors` (an IMU array's gyroscopes and accelerometers) as arrays, for one compiled
    call of them all a sample (:func:`excavator_dynamics.sensors.kernel.imu_measure`, the same model as
    :meth:`TriadErrors.apply` of one sample: its draws, its biases; the values equal within the rounding of
    the matrix product): the constants (:attr:`matrix`, :attr:`consts`) and, in one array the kernel reads
    and advances in place, :attr:`kernel_state`: the draws taken, the biases and the block of draws whose rows
    the kernel takes in turn (:meth:`refill` when it finds none left).

    The bank takes over the triads' generators and biases (use the bank, not the triads, from then on). Its
    draws come in blocks of ``block`` samples per generator (a block of draws is the same numbers as that many
    draws of one sample: ``standard_normal`` keeps no state of its own beside the bit generator's; a refill
    of the 3 x 2m generators after the physics thread's sleep: 1.7 ms for 1000 samples, once every 10 s at
    100 Hz, 1.7 µs a sample where 100 cost 0.4 ms, 4.2 µs a sample; measured 25 Dec 2026); :meth:`state`
    gives every generator's state at the samples taken so far, as each triad's :meth:`TriadErrors.state`
    would (the block re-drawn to there), and :meth:`set_state` restores it.
    """

    def __init__(self, triads: list[TriadErrors], *, block: int = 1000) -> None:
        self.triads = tuple(triads)
        self.block = int(block)
        t = self.triads
        col = np.array
        self.noise = col([x.noise for x in t], dtype=bool)[:, None]
        self.matrix = np.ascontiguousarray([x.matrix for x in t], dtype=float).reshape(-1, 3, 3)
        self.turn_on = col([x.turn_on for x in t], dtype=float).reshape(-1, 3)
        self.phi = col([x.phi for x in t], dtype=float)[:, None]
        self.gm_drive = col([x._gm_drive for x in t], dtype=float)[:, None]
        self.rw_step = col([x._rw_step for x in t], dtype=float)[:, None]
        self.sigma_white = col([x.sigma_white for x in t], dtype=float)[:, None]
        self.high = col([x.errors.range for x in t], dtype=float)[:, None]
        step = col([x.errors.resolution for x in t], dtype=float)[:, None]
        #: (m, 10): each triad's constants in the columns of sensors.kernel (TURN_ON ..., NOISE)
        self.consts = np.concatenate([self.turn_on, self.phi, self.gm_drive, self.rw_step, self.sigma_white,
                                      self.high, step, self.noise.astype(float)], axis=1)
        # the generators, by kind (Gauss-Markov drive, random walk, white noise), each (m,)
        self._rngs = tuple(tuple(getattr(x, name) for x in t) for name in ('_gm_rng', '_rw_rng', '_white_rng'))
        self._noisy = bool(self.noise.any())
        #: what the IMU kernel reads and advances: the draws taken of the block, the (2, m, 3) Gauss-Markov
        #: and random-walk biases, then the block, (3, m, 3) standard normal draws a sample (drive, walk, white
        #: noise; zeros without noise); none at first
        self.kernel_state = _kernel_state([x.bias_gm for x in t], [x.bias_rw for x in t])
        self._block_states: list[list[Any]] = []       # each generator's state when the block was drawn

    @property
    def used(self) -> int:
        """The samples taken of the block of draws."""
        return int(self.kernel_state[0])

    @property
    def bias(self) -> np.ndarray:
        """(2, m, 3): the Gauss-Markov and the random-walk biases (a view of :attr:`kernel_state`)."""
        return self.kernel_state[1:1 + 6 * len(self.triads)].reshape(2, -1, 3)

    @property
    def bias_gm(self) -> np.ndarray:
        return self.bias[0]

    @property
    def bias_rw(self) -> np.ndarray:
        return self.bias[1]

    def refill(self) -> None:
        """The next block of draws (every row of the last one taken): ``block`` samples' per generator."""
        n = self.block
        if self._noisy:
            self._block_states = [[g.bit_generator.state for g in kind] for kind in self._rngs]
            draws = [[g.standard_normal((n, 3)) for g in kind] for kind in self._rngs]
            block = np.stack([np.stack(kind, axis=1) for kind in draws], axis=1)
        else:                           # zeros
            block = np.zeros((n, 3, len(self.triads), 3))
        self.kernel_state = _kernel_state(self.bias_gm, self.bias_rw, block)

    def _generator_states(self) -> list[list[Any]]:
        """Each generator's state now (by kind, by triad): the block's start re-drawn to the samples used."""
        if not self._block_states:
            return [[g.bit_generator.state for g in kind] for kind in self._rngs]
        return [[redrawn_state(state, (self.used, 3)) for state in kind] for kind in self._block_states]

    def state(self) -> list[dict]:
        """Each triad's :meth:`TriadErrors.state` (JSON-able), in the bank's order."""
        gm, rw, white = self._generator_states()
        return [{'gm': gm[i], 'rw': rw[i], 'white': white[i], 'bias_gm': self.bias_gm[i].tolist(),
                 'bias_rw': self.bias_rw[i].tolist()} for i in range(len(self.triads))]

    def set_state(self, states: list[dict]) -> None:
        for i, s in enumerate(states):
            for kind, name in zip(self._rngs, ('gm', 'rw', 'white'), strict=True):
                kind[i].bit_generator.state = s[name]
        self.kernel_state = _kernel_state([s['bias_gm'] for s in states], [s['bias_rw'] for s in states])
        self._block_states = []
