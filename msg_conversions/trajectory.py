"""trajectory_msgs/JointTrajectory <-> plain values, and the controller's state as JointState messages (its
limit flags as a diagnostic_msgs/DiagnosticArray).

Imported as ``msg_conversions.trajectory`` (not from the package: the sim node needs no trajectory_msgs).
The trajectory is read as it is, without checks (the controller's core, sim/trajectory.py, validates it
and says why it refuses one): every point's fields as tuples, whatever their lengths.
"""
from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from builtin_interfaces.msg import Duration
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from sensor_msgs.msg import JointState
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

from msg_conversions.stamps import ns_from_stamp, stamp_from_ns

#: A point as plain values: (time_from_start s, positions, velocities, accelerations); empty = not given.
PointValues = tuple[float, tuple[float, ...], tuple[float, ...], tuple[float, ...]]


def joint_trajectory_to_values(msg: JointTrajectory) -> tuple[tuple[str, ...], int, list[PointValues]]:
    """Return (joint names, header stamp ns (0 = now), points) of a JointTrajectory."""
    points = [(pt.time_from_start.sec + pt.time_from_start.nanosec * 1e-9, tuple(pt.positions),
               tuple(pt.velocities), tuple(pt.accelerations)) for pt in msg.points]
    return tuple(msg.joint_names), ns_from_stamp(msg.header.stamp), points


def duration_from_s(t_s: float) -> Duration:
    """A builtin_interfaces/Duration of ``t_s`` seconds (>= 0)."""
    sec = int(np.floor(t_s))
    return Duration(sec=sec, nanosec=min(999_999_999, round((t_s - sec) * 1e9)))


def joint_trajectory_msg(joint_names: Sequence[str], points: Sequence[PointValues], *,
                         start_ns: int = 0) -> JointTrajectory:
    """Build a JointTrajectory: ``points`` as (time_from_start s, positions, velocities, accelerations),
    the last two possibly empty; ``start_ns`` the header stamp (0 = start on receipt)."""
    msg = JointTrajectory()
    stamp_from_ns(start_ns, msg=msg.header.stamp)
    msg.joint_names = list(joint_names)
    for t_s, pos, vel, acc in points:
        pt = JointTrajectoryPoint()
        pt.time_from_start = duration_from_s(t_s)
        pt.positions = [float(v) for v in pos]
        pt.velocities = [float(v) for v in vel]
        pt.accelerations = [float(v) for v in acc]
        msg.points.append(pt)
    return msg


def joint_values_msg(names: Sequence[str], time_ns: int, positions: np.ndarray, velocities: np.ndarray, *,
                     msg: JointState | None = None) -> JointState:
    """A JointState of the given values (the controller's reference, feedback or error): position, velocity,
    effort empty; ``msg`` filled in place if given."""
    msg = JointState() if msg is None else msg
    stamp_from_ns(time_ns, msg=msg.header.stamp)
    if list(msg.name) != list(names):
        msg.name = list(names)
    msg.position = np.asarray(positions, dtype=float).tolist()
    msg.velocity = np.asarray(velocities, dtype=float).tolist()
    msg.effort = []
    return msg


#: ``~/state/limits``' status name and its per-joint values.
LIMITS_STATUS_NAME = 'excavator_controller: limits'
LIMIT_VALUES = ('ok', 'saturated', 'stalled')


def limits_msg(joint_names: Sequence[str], time_ns: int, saturated: Sequence[bool], stalled: Sequence[bool], *,
               hardware_id: str = '', msg: DiagnosticArray | None = None) -> DiagnosticArray:
    """The controller's limit flags (``~/state/limits``) as diagnostic_msgs/DiagnosticArray, stamped: one status
    whose value per joint (key = joint name) is ``stalled`` (its drive at its limit and not moving),
    ``saturated`` (its command clipped to its limit) or ``ok``; level WARN when any is not ok, the message
    naming them. ``msg`` (one made by this function) is filled in place."""
    if msg is None:
        msg = DiagnosticArray()
        msg.status = [DiagnosticStatus(name=LIMITS_STATUS_NAME, hardware_id=hardware_id,
                                       values=[KeyValue(key=name, value='ok') for name in joint_names])]
    stamp_from_ns(time_ns, msg=msg.header.stamp)
    status = msg.status[0]
    flagged = []
    for kv, sat, stall in zip(status.values, saturated, stalled, strict=True):
        kv.value = 'stalled' if stall else 'saturated' if sat else 'ok'
        if kv.value != 'ok':
            flagged.append(f'{kv.key} {kv.value}')
    status.level = DiagnosticStatus.WARN if flagged else DiagnosticStatus.OK
    status.message = ', '.join(flagged) if flagged else 'within limits'
    return msg


def limits_from_msg(msg: DiagnosticArray) -> dict[str, str]:
    """``~/state/limits``' values: joint name -> ``ok``, ``saturated`` or ``stalled``."""
    return {kv.key: kv.value for kv in msg.status[0].values}
