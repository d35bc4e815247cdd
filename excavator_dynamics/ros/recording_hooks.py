"""The ``excavator_sim`` node's recorder slot (:class:`NodeRecording`), and the MCAP recorder it opens for
``record_path`` and ``~/record`` (:func:`open_mcap_recorder`). The recorders themselves are
:mod:`excavator_dynamics.recording`; the hooks the node calls, :class:`~excavator_dynamics.recording.hooks.
RecorderHooks`."""
from __future__ import annotations

import json
import threading
from collections.abc import Callable
from typing import Any

from excavator_dynamics.recording.hooks import RecorderHooks

__all__ = ['NodeRecording', 'node_run_info', 'open_mcap_recorder']


class NodeRecording:
    """The node's current recorder, if any, and the hooks its parts call through it.

    The recording's step axis is the Simulator's step count when it starts, then the node's steps: a
    ``~/reset`` restarts the Simulator's count, so the applied commands after it are numbered on by the
    steps the resets added (``step_offset``), and each reset is recorded (:meth:`record_reset`).

    Args:
        lock: the node's simulator lock (a recorder is swapped under it, between two batches).
        time_ns: the node's sim time (ns), the stamp of the applied commands.
        log_info: where "recording finished" is said.
        step_offset: the node's steps before its Simulator's last reset (``SteppedSimulation.step_offset``).
    """

    def __init__(self, lock: threading.RLock, time_ns: Callable[[], int], log_info: Callable[[str], None],
                 step_offset: Callable[[], int]) -> None:
        self._lock = lock
        self._time_ns = time_ns
        self._log_info = log_info
        self._step_offset = step_offset
        self._start_offset = 0                  # step_offset when the recording started
        self.recorder: RecorderHooks | None = None
        """The recorder the node calls now (None: not recording)."""
        self.command_recorder: RecorderHooks | None = None
        """The recorder if it records the command messages (its own ``record_command``): only then does the
        inbox keep each message's bytes and stamps for it (a flood costs less without)."""

    def set(self, recorder: RecorderHooks | None) -> None:
        """Set (or clear, with None) the recorder; the one it replaces is not closed (:meth:`stop` does)."""
        if recorder is not None and not isinstance(recorder, RecorderHooks):
            raise TypeError(f'recorder: expected a RecorderHooks (excavator_dynamics.recording.hooks), got '
                            f'{type(recorder).__name__}')
        with self._lock:
            self.recorder = recorder
            self._start_offset = self._step_offset()
            self.command_recorder = recorder if recorder is not None and _overrides(recorder, 'record_command') \
                else None

    def on_applied(self, step: int, slew_torque_nm: float, cylinder_forces_n: Any) -> None:
        """The command policy's hook: the forces handed to the Simulator at ``step`` (physics thread)."""
        recorder = self.recorder
        if recorder is not None:
            recorder.record_applied_command(self._axis(step), slew_torque_nm, cylinder_forces_n,
                                            time_ns=self._time_ns())

    def on_valves_applied(self, step: int, spools: Any) -> None:
        """The command policy's hook: the spool positions handed to the Simulator at ``step``."""
        recorder = self.recorder
        if recorder is not None:
            recorder.record_applied_valve_command(self._axis(step), spools, time_ns=self._time_ns())

    def _axis(self, sim_step: int) -> int:
        """The Simulator's step count as a step of the recording's axis (across the resets since its start)."""
        return sim_step + self._step_offset() - self._start_offset

    def record_reset(self, initial_q: Any) -> None:
        """The node's Simulator has just been reset to ``initial_q`` (its step count 0): into the recording, if
        any, on ``~/recorder/resets`` (the node's lock held)."""
        recorder = self.recorder
        if recorder is None:
            return
        from rclpy.serialization import serialize_message
        from std_msgs.msg import String

        from excavator_dynamics.recording.writer import RESETS_MSGTYPE, RESETS_TOPIC
        data = json.dumps({'step': self._axis(0), 'initial_q': [float(v) for v in initial_q]})
        recorder.record_raw(RESETS_TOPIC, RESETS_MSGTYPE, self._time_ns(), serialize_message(String(data=data)))

    def stop(self) -> str:
        """Finish the recording, if any (its ``close``); return why it failed, or ''."""
        with self._lock:
            recorder = self.recorder
            self.set(None)
        if recorder is None:
            return ''
        recorder.close()
        if recorder.error is None:
            if recorder.path is not None:
                self._log_info(f'recording finished: {recorder.path}')
            return ''
        return str(recorder.error)

    @property
    def error(self) -> str:
        """Why the current recording stopped, if writing it failed; else ''."""
        recorder = self.recorder
        return '' if recorder is None or recorder.error is None else str(recorder.error)


def open_mcap_recorder(path: str, *, sim: Any, model: Any, node_name: str, namespace: str,
                       publish_rate_hz: float, on_error: Callable[[BaseException], None],
                       published: Any, robot_description: str | None = None, sensors: Any = None) -> RecorderHooks:
    """A new MCAP recorder (excavator_dynamics.recording.recorder) of the node's run: its file created, its
    header and schemas written, the run's description (everything but the state it starts from, which the
    node adds under its lock) in its metadata. A taken name gets a number (``run.mcap``, ``run_1.mcap``).

    Raises:
        RecorderError: the file cannot be created (the message names it).
    """
    from excavator_dynamics.recording.recorder import Recorder

    return Recorder(path, model=model, node_name=node_name, robot_description=robot_description,
                    info=node_run_info(sim, model, publish_rate_hz=publish_rate_hz, sensors=sensors),
                    namespace=namespace, on_error=on_error, published=published)


def node_run_info(sim: Any, model: Any, *, publish_rate_hz: float, sensors: Any = None) -> dict[str, str]:
    """The node's run as its recordings describe it (``excavator_dynamics`` metadata): the model, the rates,
    the soil's configuration, the sensors' section and topics; everything but the state it starts from
    (``runs.initial_state_info``, taken under the node's lock when recording starts)."""
    from excavator_dynamics.recording.runs import INITIAL_STATE_KEYS, scenario_run_info

    soil = sim.soil
    info = scenario_run_info(sim, model, publish_rate_hz=publish_rate_hz,
                             soil=None if soil is None else soil.config)
    if sensors is not None:          # what the sensors are: the merged sensors: section and their topics
        info['sensors'] = json.dumps(sensors.config.raw)
        info['sensor_topics'] = json.dumps(list(sensors.keys))
    return {k: v for k, v in info.items() if k not in INITIAL_STATE_KEYS}


def _overrides(recorder: RecorderHooks, hook: str) -> bool:
    """Whether the recorder's class has its own `hook` (not the no-op of RecorderHooks)."""
    return getattr(type(recorder), hook) is not getattr(RecorderHooks, hook)
