"""SIGINT and SIGTERM in the ``excavator_sim`` process: a signal at any moment ends it within a few seconds,
exit code 0, and never leaves a recording unfinished.

:class:`ShutdownSignals` installs Python handlers for both signals before ``rclpy.init``, whose own
handlers (installed there) call them after shutting the ROS context down:

- in start-up (loading or compiling the kernels takes seconds to minutes) the first signal raises
  :class:`StartupInterrupted` in the main thread, which ends start-up at once; not inside
  :func:`signals_deferred` (creating a recording), where it waits for the block's end, so a file once
  created always gets its summary (the recorder finishes it at interpreter exit at the latest);
- once the node spins, a signal ends the spin through rclpy's shutdown only: no exception in the middle of
  a callback;
- every later signal is ignored: a second Ctrl-C, or a SIGTERM while the interpreter exits (issue 23:
  SIGINT then SIGTERM 20-100 ms apart ended the process with -15), cannot cut the finishing.
"""
from __future__ import annotations

import signal
from collections.abc import Iterator
from contextlib import contextmanager
from types import FrameType

__all__ = ['ShutdownSignals', 'StartupInterrupted', 'from_interruption', 'signals_deferred']

_installed: ShutdownSignals | None = None


class StartupInterrupted(BaseException):
    """SIGINT or SIGTERM during start-up (a BaseException, like KeyboardInterrupt: no ``except Exception``
    on the way turns it into an error)."""

    def __init__(self, signum: int) -> None:
        super().__init__(f'{signal.Signals(signum).name} during start-up')
        self.signum = signum


def from_interruption(exc: BaseException) -> bool:
    """Whether ``exc`` is a :class:`StartupInterrupted` or was raised because of one (its ``__cause__`` or
    ``__context__`` chain holds one): an extension module whose initialisation the signal's exception cut
    turns it into ``ImportError: initialization failed`` (CI, stop 27: scipy.optimize's HiGHS module under a
    SIGINT 0.89 s after the start ended the process with a traceback and exit code 1)."""
    seen: set[int] = set()
    link: BaseException | None = exc
    while link is not None and id(link) not in seen:
        if isinstance(link, StartupInterrupted):
            return True
        seen.add(id(link))
        link = link.__cause__ or link.__context__
    return False


class ShutdownSignals:
    """The process's SIGINT and SIGTERM handlers (create one, in the main thread, before ``rclpy.init``)."""

    def __init__(self) -> None:
        global _installed
        self.received: int | None = None
        """The first signal received, if any."""
        self._starting = True
        self._deferred = 0
        self._pending = False
        for signum in (signal.SIGINT, signal.SIGTERM):
            signal.signal(signum, self._on_signal)
        _installed = self

    @classmethod
    def install(cls) -> ShutdownSignals:
        """The process's handlers: those installed already (``excavator_sim`` installs them before its heavy
        imports), else new ones."""
        return _installed if _installed is not None else cls()

    def interrupt_if_received(self) -> None:
        """Raise :class:`StartupInterrupted` if a signal came: start-up's checkpoints call this, since the
        exception the handler raised may have been swallowed by a library's bare ``except`` (issue 19: a
        SIGINT 0.33 s after the start, during the imports, was lost and the node ran on)."""
        if self.received is not None:
            raise StartupInterrupted(self.received)

    def started(self) -> None:
        """Start-up is over (the node spins, or the process is finishing): signals no longer raise."""
        self._starting = False

    def finished(self) -> None:
        """Everything is finished: ignore the signals from now on. (The interpreter's exit gives every signal
        with a Python handler back to the default handler, which a SIGTERM then meets: exit -15.)"""
        self._starting = False
        for signum in (signal.SIGINT, signal.SIGTERM):
            signal.signal(signum, signal.SIG_IGN)

    def _on_signal(self, signum: int, _frame: FrameType | None) -> None:
        if self.received is None:
            self.received = signum
        if self._starting:
            self._starting = False          # at most one exception, ever
            if self._deferred:
                self._pending = True
            else:
                raise StartupInterrupted(signum)


@contextmanager
def signals_deferred() -> Iterator[None]:
    """Hold a start-up signal's :class:`StartupInterrupted` back until the block is done (nothing to hold
    where no :class:`ShutdownSignals` is installed, e.g. a node in a test harness)."""
    signals = _installed
    if signals is None:
        yield
        return
    signals._deferred += 1
    try:
        yield
    finally:
        signals._deferred -= 1
        if signals._pending and not signals._deferred:
            signals._pending = False
            raise StartupInterrupted(signals.received or signal.SIGINT)
