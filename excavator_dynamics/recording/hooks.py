"""What a node hands its recorder: :class:`RecorderHooks`, every hook a no-op.

The ``excavator_sim`` node calls these on the recorder it is given (``recorder=``, :meth:`set_recorder`,
``record_path``, ``~/record``). A recorder overrides the hooks it records and inherits the others, so the
node calls each hook without asking whether the recorder has it. :class:`~excavator_dynamics.recording.
recorder.Recorder` (the MCAP recorder) overrides them all. The hooks run on the node's physics or executor
thread: they must only queue. No ROS import.
"""
from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

__all__ = ['RecorderHooks']


class RecorderHooks:
    """The hooks the node calls on its recorder; each does nothing here."""

    path: Path | None = None
    """The file written, if the recorder writes one (the node's log lines and ``~/record`` name it)."""

    @property
    def error(self) -> BaseException | None:
        """Why recording stopped, if writing failed; None while it works."""
        return None

    def write(self, time_ns: int, snapshot: Any) -> None:
        """A published ``snapshot`` (a :class:`~excavator_dynamics.sim.simulator.Snapshot`), stamped
        ``time_ns`` (sim time, ns): called at every publication."""

    def record_applied_command(self, step: int, slew_torque_nm: float,
                               cylinder_forces_n: Sequence[float] | np.ndarray, *, time_ns: int) -> None:
        """The command handed to the Simulator when its step count was ``step`` (received, hold or zero
        fallback): what a replay applies."""

    def record_applied_valve_command(self, step: int, spools: Sequence[float] | np.ndarray, *,
                                     time_ns: int) -> None:
        """The spool positions (slew, boom, arm, bucket) handed to the Simulator at ``step``."""

    def record_command(self, topic: str, msgtype: str, data: bytes, *, receive_time_ns: int,
                       effective_step: int | None, receive_wall_time_ns: int | None = None,
                       accepted: bool | None = None, note: str = '') -> None:
        """A message on a command topic as received (CDR bytes), with the step it applied from, or None and
        the reason it did not (superseded, dropped, cleared)."""

    def record_terrain(self, time_ns: int, points_m: np.ndarray, *, frame_id: str = 'odom') -> None:
        """The soil's terrain surface, (N, 3) points in ``frame_id`` (m)."""

    def record_raw(self, topic: str, msgtype: str, t_ns: int, data: bytes) -> None:
        """One message already in CDR on ``topic`` (a key of topics.py or a name), logged at ``t_ns``
        (e.g. rclpy's ``serialize_message``, whose padding is not zeroed)."""

    def record_cdr(self, topic: str, msgtype: str, t_ns: int, data: bytes) -> None:
        """One message in canonical CDR (rosbags' serialization: its padding zeroed), logged at ``t_ns``: the
        sensors' messages, the bytes the node published (docs/sensors.md). Here: :meth:`record_raw`'s."""
        self.record_raw(topic, msgtype, t_ns, data)

    def record_value(self, topic: str, t_ns: int, value: float) -> None:
        """One number on a topic (e.g. ``real_time_factor``)."""

    def set_run_info(self, info: Mapping[str, str]) -> None:
        """Run information: the node gives the state a recording starts from (``runs.initial_state_info``:
        the step, q, qd, the held command, the circuit's and the sensors' state) when it sets the recorder."""

    def close(self) -> None:
        """Finish: called when the node stops recording with this recorder."""
