"""Sim time <-> builtin_interfaces/Time and rosgraph_msgs/Clock.

Stamps are built from integer nanoseconds so that a stamp is exact and a time series of stamps is strictly
monotonic whenever the sim's step count is.
"""
from __future__ import annotations

from builtin_interfaces.msg import Time
from rosgraph_msgs.msg import Clock

_NS_PER_S = 1_000_000_000


def stamp_from_ns(time_ns: int, *, msg: Time | None = None) -> Time:
    """Return a ``builtin_interfaces/Time`` for ``time_ns`` nanoseconds (>= 0)."""
    if time_ns < 0:
        raise ValueError(f'time_ns must be >= 0 (ROS Time is unsigned), got {time_ns}')
    msg = Time() if msg is None else msg
    msg.sec, msg.nanosec = divmod(int(time_ns), _NS_PER_S)
    return msg


def stamp_from_s(time_s: float, *, msg: Time | None = None) -> Time:
    """Return a ``builtin_interfaces/Time`` for ``time_s`` seconds, rounded to the nearest nanosecond."""
    return stamp_from_ns(round(time_s * _NS_PER_S), msg=msg)


def ns_from_stamp(stamp: Time) -> int:
    """Return the stamp in integer nanoseconds."""
    return stamp.sec * _NS_PER_S + stamp.nanosec


def s_from_stamp(stamp: Time) -> float:
    """Return the stamp in seconds."""
    return stamp.sec + stamp.nanosec * 1e-9


def clock_msg(time_ns: int, *, msg: Clock | None = None) -> Clock:
    """Return a ``rosgraph_msgs/Clock`` at ``time_ns`` nanoseconds of sim time."""
    msg = Clock() if msg is None else msg
    stamp_from_ns(time_ns, msg=msg.clock)
    return msg
