"""The ``excavator_sim`` process: its command line checked first, start-up errors in one line naming the
file and the field (exit code 2), a failure of the physics ending it with 1.

rcl parses ``--params-file`` itself, and a missing, binary or malformed file ends ``rclpy.init`` in a
multi-line RCLError that names neither the file's problem nor its line. :func:`check_params_files` reads
each file first with the package's YAML reader (:func:`excavator_dynamics.config.read_yaml`), so the user
gets ``FILE: not valid YAML: line 3, column 7: ...`` instead.
"""
from __future__ import annotations

import gc
import sys
from collections.abc import Sequence
from typing import Any

import rclpy
from rclpy._rclpy_pybind11 import RCLError
from rclpy.exceptions import ParameterException
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor

from excavator_dynamics.config import ConfigError, read_yaml
from excavator_dynamics.ros.node import ExcavatorSimNode
from excavator_dynamics.ros.process import freeze_gc, use_loopback_profile
from excavator_dynamics.ros.shutdown import ShutdownSignals, StartupInterrupted, from_interruption

__all__ = ['SHUTDOWN_CHECK_PERIOD_S', 'check_params_files', 'in_params_file', 'main', 'one_line', 'params_files']

#: The longest a shut-down context goes unnoticed by the spinning executor (s).
SHUTDOWN_CHECK_PERIOD_S = 0.1


def params_files(args: Sequence[str]) -> list[str]:
    """The files given with ``--params-file FILE`` in a command line."""
    return [args[i + 1] for i, arg in enumerate(args[:-1]) if arg == '--params-file']


def _check_entry(path: str, where: str, entry: Any) -> None:
    if not isinstance(entry, dict):
        raise ConfigError(f'{path}: {where}: must be a mapping holding ros__parameters, got {entry!r}')
    if 'ros__parameters' in entry:
        if not isinstance(entry['ros__parameters'], dict):
            raise ConfigError(f'{path}: {where}.ros__parameters: must be a mapping of parameter names '
                              f'to values, got {entry["ros__parameters"]!r}')
        return
    for key, value in entry.items():          # a namespace level: /ns: excavator_sim: ros__parameters
        _check_entry(path, f'{where}.{key}', value)


def check_params_files(args: Sequence[str]) -> None:
    """Raise :class:`ConfigError` naming the file (and the field) if a ``--params-file`` cannot be used."""
    for path in params_files(args):
        for node, entry in read_yaml(path).items():
            _check_entry(path, str(node), entry)


def in_params_file(message: str, args: Sequence[str]) -> str:
    """``message`` (``parameter NAME: ...``) prefixed with the ``--params-file`` that sets NAME, if one does."""
    name = message.split(':')[0].removeprefix('parameter ') if message.startswith('parameter ') else None
    for path in params_files(args) if name else ():
        if any(_sets(entry, name) for entry in read_yaml(path).values()):
            return f'{path}: {message}'
    return message


def _sets(entry: Any, name: str) -> bool:
    if not isinstance(entry, dict):
        return False
    if isinstance(entry.get('ros__parameters'), dict):
        return name in entry['ros__parameters']
    return any(_sets(value, name) for value in entry.values())


def one_line(exc: BaseException) -> str:
    """An error's message on one line, without rcl's source locations (``, at /path/file.c:123``)."""
    text = ' '.join(str(exc).split())
    return text.split(', at /')[0]


def main(args: list[str] | None = None) -> None:
    """Run the ``excavator_sim`` node until SIGINT or SIGTERM (``excavator_sim --ros-args --params-file ...``).

    A start-up error (a bad params file, parameter, model or soil file, or record_path) prints one line
    naming the file and the field and exits with 2; a failure of the physics exits with 1; a signal at any
    moment ends it with 0, its recording finished (:mod:`excavator_dynamics.ros.shutdown`).
    """
    signals = ShutdownSignals.install()   # before rclpy.init: rclpy's handlers call these after their shutdown
    node = None
    try:
        signals.interrupt_if_received()       # a signal during the imports
        try:
            check_params_files(sys.argv if args is None else args)
            use_loopback_profile()    # where the environment asks for loopback: every DDS socket on 127.0.0.1
            rclpy.init(args=args)     # rclpy's signal handlers turn SIGINT and SIGTERM into a shutdown
        except (ConfigError, RCLError) as exc:
            print(f'excavator_sim: {one_line(exc)}', file=sys.stderr)
            raise SystemExit(2) from None
        signals.interrupt_if_received()
        node = ExcavatorSimNode(start_physics_thread=False)
        signals.interrupt_if_received()       # a signal while the kernels loaded
        freeze_gc()             # its full collection holds the GIL for tens of ms: before the physics runs
        node.start_physics()
        executor = SingleThreadedExecutor()
        executor.add_node(node)
        # rclpy's signal handler wakes the executor before it shuts the context down: an executor that woke
        # in between waits again, for good (issue 19: the node missed 30 s under load). This timer wakes it
        # to see the shutdown; the wake-ups cost nothing measurable.
        node.create_timer(SHUTDOWN_CHECK_PERIOD_S, lambda: None)
        signals.started()
        executor.spin()
    except (StartupInterrupted, ExternalShutdownException):
        pass
    except (ValueError, ParameterException) as exc:   # a bad model, soil or parameter file: it names the field
        if not from_interruption(exc):
            print(f'excavator_sim: {in_params_file(one_line(exc), sys.argv if args is None else args)}',
                  file=sys.stderr)
            raise SystemExit(2) from None
    except Exception as exc:   # rclpy's RCLError when a signal shut the context down during start-up
        if rclpy.ok() and not from_interruption(exc):
            raise
    finally:
        signals.started()
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()    # a recording a signal left in the constructor: its recorder finishes it at exit
        signals.finished()
        gc.freeze()             # the exit's garbage collection then skips every object alive (1-3 s under load)
    if node is not None and node.physics_error is not None:
        raise SystemExit(1)


if __name__ == '__main__':
    main()
