"""Pacing fixed physics steps against the wall clock, in batches: ROS-free, so it is tested on its own.

The loop wakes once per batch (the steps up to the next publication), at the wall-clock time of the batch's
last step, ``anchor + (step - anchor_step) * dt / real_time_factor``, and advances the whole batch in one
call. A state stamped T is thus computed and published at wall time T (real_time_factor 1), and a command
received while the loop sleeps applies from the first step of the next batch: the step after the last
published state. One wake-up per batch instead of one per step is what keeps the loop cheap in Python.
"""
from __future__ import annotations

import threading
import time
from collections.abc import Callable

import numpy as np

from ..conventions import FloatArray

#: The longest batch of physics steps between two wake-ups of the physics thread (s of sim time).
MAX_BATCH_S = 0.01


def batch_steps(steps_per_publish: int, dt_s: float) -> int:
    """The physics steps per wake-up: the largest divisor of the publication period within MAX_BATCH_S."""
    return max(d for d in range(1, steps_per_publish + 1)
               if steps_per_publish % d == 0 and (d == 1 or d * dt_s <= MAX_BATCH_S + 1e-12))


class PacingLoop:
    """Runs ``advance(n)`` in batches of sim time paced against the wall clock.

    Args:
        dt_s: one physics step (s of sim time).
        batch_steps: the steps advanced per wake-up (a divisor of the publication period, in steps).
        total_steps: returns the steps done so far (sim time = total_steps * dt_s).
        advance: does ``n`` steps now (the caller locks and publishes); returns the steps it did.
        real_time_factor: sim seconds per wall second; 0 = as fast as possible.
        on_report: called about once a second with the achieved real-time factor.
        on_behind: called with the lag (s) when the loop is further behind than ``max_behind_s`` and
            gives up catching up (it re-anchors; the achieved factor shows the loss).
        lockstep: while paused, called in a loop: does one slice of the steps asked for in lock-step (the
            node's ``~/step``) and returns True, or returns False if none are asked for (the loop then waits
            for :meth:`wake`).
        max_behind_s: the lag beyond which it stops catching up. Behind, the loop catches up one batch a
            wake-up, letting the other threads in between; it never runs more than this ahead of the
            wall-clock rate its controllers see, which keeps a closed loop through DDS stable on a loaded
            machine (its delay in sim time stays bounded) at the price of a real-time factor below 1.
    """

    def __init__(self, *, dt_s: float, batch_steps: int, total_steps: Callable[[], int],
                 advance: Callable[[int], int], real_time_factor: float = 1.0,
                 on_report: Callable[[float], None] | None = None,
                 on_behind: Callable[[float], None] | None = None,
                 lockstep: Callable[[], bool] | None = None, max_behind_s: float = 0.02) -> None:
        if batch_steps < 1:
            raise ValueError(f'PacingLoop: batch_steps must be >= 1, got {batch_steps}')
        self.dt_s = float(dt_s)
        self.batch_steps = int(batch_steps)
        self.real_time_factor = float(real_time_factor)
        self.max_behind_s = float(max_behind_s)
        self.paused = False
        self.achieved_real_time_factor = float('nan')
        self._total_steps = total_steps
        self._advance = advance
        self._on_report = on_report
        self._on_behind = on_behind
        self._lockstep = lockstep
        self._wake = threading.Event()
        self._lateness_s = np.zeros(1 << 16)   # ring buffer of wake-up lateness (s), real-time mode
        self._lateness_n = 0
        self.anchor()

    # -- control (any thread) -------------------------------------------------------------------------
    def anchor(self, *, restart_report: bool = True) -> None:
        """Restart the wall-clock schedule from now (after a pause, a reset, a new real-time factor).

        ``restart_report=False`` (falling behind) keeps the achieved-factor window, so the loss shows.
        """
        self._anchor_wall = time.perf_counter()
        self._anchor_step = self._total_steps()
        if restart_report:
            self._report_wall = self._anchor_wall
            self._report_step = self._anchor_step

    def set_real_time_factor(self, real_time_factor: float) -> None:
        self.real_time_factor = float(real_time_factor)
        self.anchor()

    def set_paused(self, paused: bool) -> None:
        self.paused = paused
        self.anchor()
        self._wake.set()

    def wake(self) -> None:
        """End a paused wait now (a stop, a reset, steps asked for)."""
        self._wake.set()

    def lateness_s(self) -> FloatArray:
        """The wake-up lateness (s) in real-time mode, oldest first (at most 65536 samples): how late
        after its due wall-clock time each batch started."""
        n = min(self._lateness_n, self._lateness_s.size)
        i = self._lateness_n % self._lateness_s.size
        buf = self._lateness_s
        return np.concatenate([buf[i:], buf[:i]])[-n:] if n else np.zeros(0)

    def clear_lateness(self) -> None:
        self._lateness_n = 0

    # -- the loop (one thread) ------------------------------------------------------------------------
    def run(self, stop: threading.Event) -> None:
        """Pace until ``stop`` is set."""
        self.anchor()
        perf_counter, sleep = time.perf_counter, time.sleep
        buf, size = self._lateness_s, self._lateness_s.size
        while not stop.is_set():
            if self.paused:
                if self._lockstep is not None and self._lockstep():
                    continue
                self._wake.wait(0.1)
                self._wake.clear()
                continue
            rtf = self.real_time_factor
            batch = self.batch_steps
            if rtf == 0.0:
                # No sleep(0): on a loaded machine it yields the core to other processes (~0.1 ms). Other
                # threads still get the GIL within the interpreter's switch interval.
                self._advance(batch)
                self._report(perf_counter())
                continue
            wall_per_step = self.dt_s / rtf
            steps = self._total_steps()
            target = steps + batch - steps % batch          # the next batch boundary
            due = self._anchor_wall + (target - self._anchor_step) * wall_per_step
            now = perf_counter()
            if due > now:
                sleep(due - now)
                now = perf_counter()
            behind = now - due
            if behind > self.max_behind_s:
                if self._on_behind is not None:
                    self._on_behind(behind)
                self.anchor(restart_report=False)
            if self.paused or self.real_time_factor != rtf:
                continue
            buf[self._lateness_n % size] = behind
            self._lateness_n += 1
            self._advance(target - steps)
            if behind > batch * wall_per_step:
                sleep(0)    # catching up, one batch a wake-up: let the executors take commands in between
            self._report(now)

    def _report(self, now: float) -> None:
        elapsed = now - self._report_wall
        if elapsed < 1.0:
            return
        steps = self._total_steps()
        self.achieved_real_time_factor = (steps - self._report_step) * self.dt_s / elapsed
        self._report_wall, self._report_step = now, steps
        if self._on_report is not None:
            self._on_report(self.achieved_real_time_factor)
