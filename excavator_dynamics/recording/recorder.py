"""Record a run to one MCAP file that every ROS 2 tool opens, written off the physics path.

The producer (the physics loop, the node) only enqueues; a background thread wakes once a flush period
(``flush_period_s``, 0.5 s by default; at once for the first snapshot, to learn its encoding), writes
everything queued and closes the chunk (:class:`~excavator_dynamics.recording.writer.RunFile`; the file's
layout is described there and in docs/recording.md). Waking seldom is what keeps it cheap: on this machine
kind a wake-up costs more than the work of a publication (cold caches), so a wake-up's snapshots are
encoded and laid out as MCAP records at once. Messages are serialized with rosbags' typestore
(``Stores.ROS2_KILTED``; after the first snapshot only the numbers are patched into rosbags' bytes, see
:mod:`excavator_dynamics.recording.cdr`) and written with the ``mcap`` library. The chunk is handed to the
OS at every wake-up, so a SIGKILLed writer leaves a file readable up to its last chunk: at most about one
flush period (plus the time to write it) is lost.

Failures never reach the producer: if writing fails (a full disk, a lost device), the writer thread
reports the error once (``on_error``, default: the ``logging`` module at ERROR), stops recording,
closes the file (readable up to its last complete chunk) and keeps the error in :attr:`Recorder.error`;
later calls of the producer are ignored. An existing file is never overwritten: a taken name gets a
number (``run.mcap``, ``run_1.mcap``, ``run_2.mcap``, ...).
"""
from __future__ import annotations

import atexit
import collections
import itertools
import json
import logging
import os
import signal
import threading
import time
import weakref
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import IO, Any

import numpy as np

from excavator_dynamics.conventions import CYLINDER_NAMES, JOINT_NAMES
from excavator_dynamics.errors import ExcavatorError
from excavator_dynamics.recording import topics as topics_mod
from excavator_dynamics.recording.cdr import CdrLayout, SnapshotEncoder
from excavator_dynamics.recording.hooks import RecorderHooks
from excavator_dynamics.recording.messages import (
    MessageFactory,
    TfChain,
    snapshot_messages,
    typestore,
    urdf_link_parents,
)
from excavator_dynamics.recording.writer import (
    APPLIED_COMMAND_LABELS,
    APPLIED_COMMANDS_MSGTYPE,
    APPLIED_COMMANDS_TOPIC,
    APPLIED_VALVE_COMMAND_LABELS,
    APPLIED_VALVE_COMMANDS_TOPIC,
    COMMAND_EVENTS_MSGTYPE,
    COMMAND_EVENTS_TOPIC,
    COMPRESSIONS,
    FORMAT_VERSION,
    RESETS_MSGTYPE,
    RESETS_TOPIC,
    RUN_INFO_NAME,
    SENSOR_EVENTS_MSGTYPE,
    SENSOR_EVENTS_TOPIC,
    Item,
    RunFile,
    rosbags_qos,
)

__all__ = [
    'APPLIED_COMMANDS_MSGTYPE',
    'APPLIED_COMMANDS_TOPIC',
    'APPLIED_COMMAND_LABELS',
    'APPLIED_VALVE_COMMANDS_TOPIC',
    'APPLIED_VALVE_COMMAND_LABELS',
    'COMMAND_EVENTS_MSGTYPE',
    'COMMAND_EVENTS_TOPIC',
    'FORMAT_VERSION',
    'RESETS_MSGTYPE',
    'RESETS_TOPIC',
    'RUN_INFO_NAME',
    'SENSOR_EVENTS_MSGTYPE',
    'SENSOR_EVENTS_TOPIC',
    'CdrLayout',
    'Recorder',
    'RecorderError',
    'TfChain',
    'default_recording_name',
    'finish_on_signals',
    'open_new_file',
    'rosbags_qos',
    'run_info',
    'snapshot_messages',
    'typestore',
    'urdf_link_parents',
]

_LOG = logging.getLogger(__name__)
_STOP = object()
_APPLIED = int(Item.APPLIED)     # the producer's most frequent items: plain ints
_SNAPSHOT = int(Item.SNAPSHOT)


class RecorderError(ExcavatorError, RuntimeError):
    """The recorder cannot write: a bad path or argument, closed, or writing the file failed."""


def run_info(sim: Any = None, model: Any = None, **extra: Any) -> dict[str, str]:
    """Return the run information the recorder stores (all values JSON text), taken from a Simulator.

    Args:
        sim: the Simulator whose current state is the recording's initial state (optional).
        model: its model (optional; ``sim.model`` if the Simulator has one).
        **extra: more JSON-serializable entries, e.g. ``scenario='digging_cycle'``,
            ``model_path='...'``, ``foundation='rigid'``, ``publish_rate_hz=250.0``.
    """
    info: dict[str, Any] = {'format_version': FORMAT_VERSION}
    if model is None and sim is not None:
        model = getattr(sim, 'model', None)
    if model is not None:
        info['dof'] = int(model.dof)
        info['joint_names'] = list(model.joint_names)
        info['cylinder_names'] = list(getattr(model, 'cylinder_names', CYLINDER_NAMES))
    if sim is not None:
        info['rate_hz'] = float(1.0 / sim.dt_s) if getattr(sim, 'dt_s', None) else None
        info['dt_s'] = float(sim.dt_s)
        info['initial_step'] = int(sim.step_count)
        info['initial_time_s'] = float(sim.time_s)
        info['initial_q'] = [float(v) for v in np.asarray(sim.q)]
        info['initial_qd'] = [float(v) for v in np.asarray(sim.qd)]
        if hasattr(sim, 'slew_torque_nm') and hasattr(sim, 'cylinder_forces_n'):
            info['initial_command'] = {'slew_torque_nm': float(sim.slew_torque_nm),
                                       'cylinder_forces_n': [float(v) for v in sim.cylinder_forces_n]}
    info.update(extra)
    return {k: json.dumps(v) for k, v in info.items()}



def default_recording_name(now_s: float | None = None) -> str:
    """A recording's default file name: ``excavator_<UTC date>_<time>_<milliseconds>.mcap`` (with
    :func:`open_new_file`'s numbering, names are unique even for several recordings in a millisecond)."""
    now_s = time.time() if now_s is None else now_s
    return time.strftime('excavator_%Y%m%d_%H%M%S', time.gmtime(now_s)) + f'_{int(now_s * 1000) % 1000:03d}.mcap'


def open_new_file(path: str | os.PathLike[str]) -> tuple[Path, IO[bytes]]:
    """Create and open a new file at ``path``, or, if that exists, at ``<stem>_1<suffix>``,
    ``<stem>_2<suffix>``, ...: never overwrite. Parent directories are created.

    Returns:
        The path actually created and the file, open for binary writing.

    Raises:
        RecorderError: ``path`` is a directory, or the file cannot be created (the message names it).
    """
    path = Path(path)
    if path.is_dir():
        raise RecorderError(f'{path}: is a directory; give the recording a file name (e.g. {path / "run.mcap"})')
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        for k in itertools.count():
            candidate = path if k == 0 else path.with_name(f'{path.stem}_{k}{path.suffix}')
            try:
                return candidate, open(candidate, 'xb')  # noqa: SIM115 (the recorder closes it)
            except FileExistsError:
                continue
    except OSError as exc:
        raise RecorderError(f'{exc.filename or path}: cannot create the recording: {exc.strerror or exc}') from exc
    raise AssertionError('unreachable')


def _discard(path: Path, stream: IO[bytes]) -> None:
    """Close and delete a recording that could not even be started (a full disk): closing flushes the
    buffered header, which fails again, and no empty or partial file is left behind."""
    try:
        stream.close()
    except OSError:
        pass
    try:
        path.unlink()
    except OSError:
        pass


def _describe(exc: BaseException) -> str:
    if isinstance(exc, OSError) and exc.strerror:
        return f'{exc.strerror} (errno {exc.errno})'
    return f'{type(exc).__name__}: {exc}'


class Recorder(RecorderHooks):
    """Write a run to one MCAP file from a background thread (every hook of :class:`RecorderHooks`).

    The producer calls :meth:`write` (the node's hook), :meth:`record_applied_command`,
    :meth:`record_command`, :meth:`record_terrain`, ... which only enqueue; :meth:`close` drains the queue
    and writes the summary (also called at interpreter exit). None of them raises because writing failed:
    see :attr:`error`.

    Args:
        path: the .mcap file to write. Parent directories are created; if the file exists, the next free
            ``<stem>_N<suffix>`` is used (:attr:`path` is the file written).
        model: the ExcavatorModel: joint and cylinder names, and ``model.to_urdf()`` for the robot
            description and ``/tf`` (optional).
        robot_description: URDF text; written once on ``robot_description`` (default ``model.to_urdf()``
            when a model is given; pass ``''`` for none).
        info: the run information (:func:`run_info`), stored as the ``excavator_dynamics`` metadata.
        node_name, namespace: used to resolve the topic names as the node does.
        flush_period_s: the writer's period: the longest wall time a queued message waits before its chunk
            is handed to the OS (bounds the loss on SIGKILL).
        chunk_size_bytes: a chunk is also closed when it grows beyond this.
        compression: ``'lz4'`` (default: the cheapest in CPU here), ``'zstd'`` (about 10 % smaller) or ``'none'``.
        tf: write ``/tf`` for each snapshot (needs a robot description: its joints give the tree).
        lean_chunks: build chunks with a faster equivalent of mcap's ChunkBuilder and lay out a wake-up's
            snapshots as records at once (used only if it writes identical bytes with the installed mcap).
        on_error: called once, on the writer thread, with the :class:`RecorderError` when writing fails
            (default: logged at ERROR with the ``logging`` module).
        published: the encoder of the node's published topics (``StatePublication.encoder``): :meth:`write`
            takes each snapshot's numbers from its :attr:`SnapshotEncoder.last_vector` when that is the
            same snapshot, instead of the writer gathering them again (optional).

    Raises:
        RecorderError: a bad argument, or the file cannot be created (the message names it).
    """

    def __init__(self, path: str | os.PathLike[str], *, model: Any = None,
                 robot_description: str | None = None, info: Mapping[str, str] | None = None,
                 node_name: str = topics_mod.NODE_NAME, namespace: str = '/',
                 flush_period_s: float = 0.5, chunk_size_bytes: int = 512 * 1024,
                 compression: str = 'lz4', tf: bool = True, lean_chunks: bool = True,
                 on_error: Callable[[RecorderError], None] | None = None,
                 published: SnapshotEncoder | None = None) -> None:
        if flush_period_s <= 0.0:
            raise RecorderError(f'flush_period_s must be > 0, got {flush_period_s}')
        if compression not in COMPRESSIONS:
            raise RecorderError(f"compression must be 'zstd', 'lz4' or 'none', got {compression!r}")
        self._flush_period_s = float(flush_period_s)
        ts = typestore()
        if robot_description is None and model is not None and hasattr(model, 'to_urdf'):
            robot_description = model.to_urdf()
        robot_description = robot_description or ''
        joint_names = tuple(getattr(model, 'joint_names', JOINT_NAMES))
        cylinder_names = tuple(getattr(model, 'cylinder_names', CYLINDER_NAMES))
        self._factory = MessageFactory(ts, joint_names, cylinder_names)
        try:
            chain = TfChain.from_urdf(robot_description, joint_names) if tf and robot_description else None
        except ValueError as exc:
            raise RecorderError(f'robot description: {exc}') from exc
        self.path, stream = open_new_file(path)
        try:
            self._file = RunFile(stream, name=self.path.name, ts=ts, factory=self._factory,
                                 encoder=SnapshotEncoder(ts, self._factory, chain),
                                 robot_description=robot_description, info=info or {}, node_name=node_name,
                                 namespace=namespace, chunk_size_bytes=chunk_size_bytes,
                                 compression=compression, lean_chunks=lean_chunks)
        except OSError as exc:
            _discard(self.path, stream)
            raise RecorderError(f'{self.path}: cannot write the recording: {_describe(exc)}') from exc

        self._published = published
        self._on_error = on_error or (lambda err: _LOG.error('%s', err))
        self._queue: collections.deque[Any] = collections.deque()   # append and popleft are thread-safe
        self._wake = threading.Event()
        self._first_snapshot = True
        self._writer_cpu_s: float | None = None      # set when the writer thread ends
        self._error: RecorderError | None = None
        self._closed = False
        self._close_lock = threading.Lock()
        self._thread = threading.Thread(target=self._run, name=f'Recorder({self.path.name})', daemon=True)
        self._thread.start()
        self_ref = weakref.ref(self)
        self._atexit: Callable[[], None] = lambda: (r := self_ref()) is not None and r.close()
        atexit.register(self._atexit)

    # ---- producer side (cheap: enqueue only) ----
    def record_snapshot(self, snapshot: Any) -> None:
        """Queue a Snapshot (immutable, not copied): all published topics and ``/tf``, stamped
        ``round(snapshot.time_s * 1e9)``; :meth:`write` takes the node's exact stamp instead."""
        self._put((_SNAPSHOT, snapshot, None, None))

    def write(self, time_ns: int, snapshot: Any) -> None:
        """The node's recorder hook: queue ``snapshot`` published at ``time_ns`` (sim time, ns)."""
        last = None if self._published is None else self._published.last_vector
        self._put((_SNAPSHOT, snapshot, int(time_ns), last[1] if last is not None and last[0] is snapshot else None))

    def record_applied_command(self, step: int, slew_torque_nm: float,
                               cylinder_forces_n: Sequence[float] | np.ndarray, *,
                               time_ns: int) -> None:
        """Queue the command handed to the Simulator (``sim.command``) when its step count was ``step``.

        This is what :func:`excavator_dynamics.bag.replay` applies: call it after every ``sim.command``
        (received commands, hold / timeout fallbacks, scenario controllers alike).
        """
        forces = cylinder_forces_n.tolist() if isinstance(cylinder_forces_n, np.ndarray) else list(cylinder_forces_n)
        self._put((_APPLIED, int(time_ns), (step, slew_torque_nm, *forces)))     # numbers, packed as float64

    def record_applied_valve_command(self, step: int, spools: Sequence[float] | np.ndarray, *,
                                     time_ns: int) -> None:
        """Queue the spool command (4,: slew, boom, arm, bucket) handed to the Simulator
        (``sim.valve_command``) when its step count was ``step``: what replay applies to a hydraulic run."""
        self._put((Item.APPLIED_VALVES, int(time_ns), [float(step), *(float(u) for u in spools)]))

    def record_command(self, topic: str, msgtype: str, data: bytes, *, receive_time_ns: int,
                       effective_step: int | None, receive_wall_time_ns: int | None = None,
                       accepted: bool | None = None, note: str = '') -> None:
        """Queue a command as received (raw CDR) and its sidecar event.

        Args:
            topic: the command topic (key of topics.py, ``~/name`` or absolute name).
            msgtype: its message type, e.g. ``std_msgs/msg/Float64MultiArray``.
            data: the CDR bytes as received (``raw=True`` subscription) or serialized.
            receive_time_ns: sim time at receipt (ns): the log time of the message.
            effective_step: ``sim.step_count`` when the command was handed to the Simulator (it acts on
                the integration from that step to the next); None if it was dropped.
            receive_wall_time_ns: wall-clock time at receipt (ns), default now.
            accepted: whether the node applied it (default ``effective_step is not None``).
            note: why it was dropped, if it was.
        """
        wall = time.time_ns() if receive_wall_time_ns is None else int(receive_wall_time_ns)
        self._put((Item.RAW, self._file.resolve(topic), msgtype, int(receive_time_ns), bytes(data),
                   {'effective_step': None if effective_step is None else int(effective_step),
                    'receive_wall_time_ns': wall,
                    'accepted': (effective_step is not None) if accepted is None else bool(accepted),
                    'note': note}))

    def record_value(self, topic: str, t_ns: int, value: float) -> None:
        """Queue a std_msgs/Float64 the node publishes outside the snapshot (e.g. ``real_time_factor``)."""
        self._put((Item.MSG, self._file.resolve(topic), 'std_msgs/msg/Float64', int(t_ns),
                   self._factory.Float64(data=float(value))))

    def write_raw(self, topic: str, msgtype: str, t_ns: int, data: bytes) -> None:
        """Queue one message already in CDR (no sidecar event)."""
        self._put((Item.RAW, self._file.resolve(topic), msgtype, int(t_ns), bytes(data), None))

    def record_raw(self, topic: str, msgtype: str, t_ns: int, data: bytes) -> None:
        """The node's hook for messages it serialized itself (the sensors'), queued as bytes and written
        re-encoded in the writer thread, their padding zeroed: the same message gives the same bytes
        (rclpy's ``serialize_message`` leaves CDR's alignment padding uninitialised). The values are the
        same; :meth:`write_raw` keeps the bytes as given."""
        self._put((Item.MSG, self._file.resolve(topic), msgtype, int(t_ns), ('cdr', bytes(data))))

    def record_cdr(self, topic: str, msgtype: str, t_ns: int, data: bytes) -> None:
        """The node's hook for messages in canonical CDR (the sensors', from their encoder): written as given
        (:meth:`write_raw`), not re-encoded."""
        self.write_raw(topic, msgtype, t_ns, data)

    def write_message(self, topic: str, msgtype: str, t_ns: int, msg: Any) -> None:
        """Queue a rosbags message object (serialized in the writer thread)."""
        self._put((Item.MSG, self._file.resolve(topic), msgtype, int(t_ns), msg))

    def record_terrain(self, time_ns: int, points_m: np.ndarray, *, frame_id: str = 'odom') -> None:
        """Queue the terrain surface as a PointCloud2 of (N, 3) points (m, REP 103 ``odom``) at ``time_ns``."""
        pts = np.array(points_m, dtype=np.float32).reshape(-1, 3)
        self._put((Item.MSG, self._file.resolve('terrain'), 'sensor_msgs/msg/PointCloud2', int(time_ns),
                   ('terrain', pts, frame_id)))

    def set_run_info(self, info: Mapping[str, str]) -> None:
        """Queue (more) run information (:func:`run_info` / ``scenarios.scenario_run_info``), e.g. when
        the Simulator exists only after the recorder: written as another ``excavator_dynamics`` metadata
        record; readers merge the records in file order (later keys win)."""
        self._put((Item.INFO, {str(k): str(v) for k, v in info.items()}))
        self._wake.set()

    def flush(self) -> None:
        """Ask the writer thread to close the open chunk now (returns at once)."""
        self._put((Item.FLUSH,))
        self._wake.set()

    @property
    def backlog(self) -> int:
        """Items queued and not yet written (approximate)."""
        return len(self._queue)

    @property
    def writer_cpu_s(self) -> float:
        """CPU time the writer thread has used (s): so far while it runs, all of it once it ended (:meth:`close`)."""
        if self._writer_cpu_s is None:
            try:
                return time.clock_gettime(time.pthread_getcpuclockid(self._thread.ident))
            except (OSError, AttributeError):  # it ended meanwhile, or no per-thread clock here
                pass
        return self._writer_cpu_s or 0.0

    @property
    def closed(self) -> bool:
        return self._closed

    @property
    def error(self) -> RecorderError | None:
        """Why recording stopped, if writing failed (the cause is its ``__cause__``); else None."""
        return self._error

    def close(self, timeout_s: float | None = None) -> None:
        """Write everything queued, then the summary, and close the file. Idempotent; never raises
        because writing failed (see :attr:`error`)."""
        with self._close_lock:
            if self._closed:
                return
            self._closed = True
            atexit.unregister(self._atexit)
            self._queue.append(_STOP)
            self._wake.set()
            self._thread.join(timeout_s)

    def __enter__(self) -> Recorder:  # noqa: PYI034
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def counts(self) -> dict[str, int]:
        """Messages written so far per topic (exact after close)."""
        return dict(self._file.counts)

    # ---- internals ----
    def _put(self, item: tuple[Any, ...]) -> None:
        if self._closed:
            raise RecorderError(f'recorder for {self.path} is closed')
        if self._error is None:          # after a failure the producer's calls are ignored
            self._queue.append(item)
            if self._first_snapshot and item[0] == _SNAPSHOT:   # the writer learns its encoding at once
                self._first_snapshot = False
                self._wake.set()

    def _fail(self, exc: BaseException) -> None:
        """Stop recording after a failed write: report once, keep the error, close what can be closed."""
        self._error = RecorderError(f'recording to {self.path} failed: {_describe(exc)}; recording stopped, '
                                    'the file is readable up to its last complete chunk')
        self._error.__cause__ = exc
        try:
            self._file.close()
        except Exception:  # noqa: BLE001, S110 (the same failure again: the file ends where it ended)
            pass
        try:
            self._on_error(self._error)
        except Exception:  # noqa: BLE001 (a failing callback must not hide the error: it is kept)
            _LOG.exception('recorder on_error callback failed')

    def _run(self) -> None:
        """Writer thread: wake once a flush period, write everything queued, close the chunk.

        Waking on a period (rather than on every item) keeps the producer's enqueue free of thread switches
        and pays a wake-up's cost once for a flush period's publications.
        Any failure ends the recording (:meth:`_fail`), never the producer.
        """
        cpu0 = time.thread_time()
        try:
            self._write_until_stopped()
            self._file.finish()
            self._file.close()
        except BaseException as exc:  # noqa: BLE001 (reported through on_error and Recorder.error)
            self._fail(exc)
        finally:
            self._writer_cpu_s = time.thread_time() - cpu0

    def _write_until_stopped(self) -> None:
        take = self._queue.popleft
        while True:
            self._wake.wait(self._flush_period_s)
            self._wake.clear()
            items = [take() for _ in range(len(self._queue))]
            stop = self._closed and _STOP in items          # close() queued it last: write what came before
            if stop:
                items = items[:items.index(_STOP)]
            if items:
                self._file.write(items)      # a wake-up's snapshots are encoded and laid out at once
                self._file.flush()           # close the chunk and hand it to the OS: survives SIGKILL
            if stop:
                return


def finish_on_signals(recorder: Recorder,
                      signals: Sequence[int] = (signal.SIGTERM, signal.SIGINT)) -> None:
    """Make SIGTERM / SIGINT finish ``recorder`` and exit with 128 + the signal's number (for scripts
    with no rclpy signal handling).

    Call from the main thread. The handler closes the recorder (summary written) on a thread of its own,
    never inside the handler, which may have interrupted the recorder itself (a queue put holding its
    lock), then ends the process with ``os._exit``; it raises SystemExit in the main thread so the script
    stops producing and its ``finally`` blocks run meanwhile. The exit does not depend on that unwinding:
    a signal that lands inside compiled code can turn the SystemExit into a SystemError.
    """
    atexit.register(recorder.close)      # idempotent; a normal exit finishes the file too

    def handler(signum: int, _frame: object) -> None:
        def finish() -> None:
            recorder.close()
            os._exit(128 + signum)
        threading.Thread(target=finish, name='recorder_finish').start()
        raise SystemExit(128 + signum)
    for sig in signals:
        signal.signal(sig, handler)
