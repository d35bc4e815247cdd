"""Joint trajectories as every ROS 2 planner sends them (trajectory_msgs/JointTrajectory), without ROS.

A :class:`JointTrajectory` names some or all of the joints, in any order, and gives points: positions,
optionally velocities and accelerations, at times from its start. :func:`validate_trajectory` refuses a bad
one with a one-line reason (:class:`TrajectoryError`). :class:`TrajectoryFollower` turns the trajectories,
position commands and velocity commands it is given into the joint reference (q_ref, qd_ref, qdd_ref) at any
time, with the semantics of ros2_control's joint_trajectory_controller:

- **interpolation**, per segment, from the fields both its ends have: positions only: linear (velocity the
  slope, acceleration 0); positions and velocities: cubic Hermite; and accelerations: quintic (with zero
  velocities and accelerations at both ends, the minimum-jerk polynomial 10 s^3 - 15 s^4 + 6 s^5);
- **start**: the trajectory's ``start_time_s`` is its header stamp, 0 = "now" (the time it is submitted);
  until then the controller goes on as it was (holding, or the trajectory it is following), then the new
  trajectory replaces the rest of the current one: a joining segment runs from the state at that moment
  to the first point (if the first point lies later), so the controller starts from wherever the machine
  is. "That state" is the measured one when the controller holds (nothing running: it starts where the
  machine stands) and the reference's when it replaces a trajectory in flight (the reference stays
  continuous; the machine is within the tracking error of it). A start in the past samples the
  trajectory where it is by now (no joining segment for points already passed);
- **partial joint sets**: the joints a trajectory does not name hold the position they had when it started;
- **after the last point**: hold its positions (velocity, acceleration zero);
- **tolerances** (:class:`Tolerances`, each 0 = not checked): a path tolerance on |q_ref - q| while the
  trajectory runs, a goal tolerance on |q_end - q| after its end, reached within ``goal_time_s`` (0: no
  limit); a violation aborts the trajectory and holds the measured pose, with the reason;
- **an empty trajectory** (no points) stops: hold where the machine is.

Position commands (forward_command_controller convention: all four joints, slew, boom, arm, bucket) set the
reference to that pose at once (a step: the PD or the valves drive there); velocity commands move the
reference at those speeds from where it is, stopping each joint at its range, and hold after
``velocity_timeout_s`` without a new one. Times are seconds of sim time (the node uses the joint states'
stamps).
"""
from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from ..conventions import JOINT_NAMES, FloatArray
from ..errors import ExcavatorError
from .reference import JointReference


class TrajectoryError(ExcavatorError, ValueError):
    """A trajectory or command refused, with the one-line reason; ``kind`` says what is wrong, as
    FollowJointTrajectory's error codes do: ``joints`` (no, unknown or repeated joints), ``old`` (a start
    stamp with the trajectory's end in the past) or ``invalid`` (anything else)."""

    def __init__(self, message: str, kind: str = 'invalid') -> None:
        super().__init__(message)
        self.kind = kind


@dataclass(frozen=True)
class TrajectoryPoint:
    """One point: positions (rad, one per named joint), optionally velocities (rad/s) and accelerations
    (rad/s^2), at ``time_from_start_s`` after the trajectory's start."""

    time_from_start_s: float
    positions: tuple[float, ...]
    velocities: tuple[float, ...] = ()
    accelerations: tuple[float, ...] = ()

    def __post_init__(self) -> None:       # any sequence (a list, a numpy array) kept as a tuple of floats
        object.__setattr__(self, 'time_from_start_s', float(self.time_from_start_s))
        for name in ('positions', 'velocities', 'accelerations'):
            object.__setattr__(self, name, tuple(float(v) for v in getattr(self, name)))


@dataclass(frozen=True)
class JointTrajectory:
    """``joint_names`` (any subset of the joints, any order), ``points``, and the start time
    (``start_time_s``: the header stamp in s of sim time; 0 = when it is submitted)."""

    joint_names: tuple[str, ...]
    points: tuple[TrajectoryPoint, ...]
    start_time_s: float = 0.0

    @property
    def duration_s(self) -> float:
        """The last point's time from the start (0 without points)."""
        return self.points[-1].time_from_start_s if self.points else 0.0


@dataclass(frozen=True)
class Tolerances:
    """Per joint (slew, boom, arm, bucket; rad): ``path_rad`` on |q_ref - q| while a trajectory runs,
    ``goal_rad`` on |q_end - q| after its end, to be met within ``goal_time_s`` of its end (0: no limit).
    A tolerance of 0 is not checked (as joint_trajectory_controller's)."""

    path_rad: tuple[float, ...] = (0.0, 0.0, 0.0, 0.0)
    goal_rad: tuple[float, ...] = (0.0, 0.0, 0.0, 0.0)
    goal_time_s: float = 0.0


def trajectory_from_reference(reference: JointReference, *, dt_s: float = 0.1,
                              start_time_s: float = 0.0) -> JointTrajectory:
    """A :class:`JointReference` sampled every ``dt_s`` over its duration, with positions, velocities and
    accelerations: quintic segments reproduce a polynomial reference of degree <= 5 exactly (the paper's
    digging cycle is cubic)."""
    n = max(1, math.ceil(reference.duration_s / dt_s - 1e-9))
    points = []
    for i in range(n + 1):
        t = min(i * dt_s, reference.duration_s)
        q, qd, qdd = reference(t)
        if i == n:              # the polynomial's own end values, not the hold after it
            q, qd, qdd = _reference_end(reference)
        points.append(TrajectoryPoint(t, tuple(q.tolist()), tuple(qd.tolist()), tuple(qdd.tolist())))
    return JointTrajectory(JOINT_NAMES, tuple(points), start_time_s)


def _reference_end(reference: JointReference) -> tuple[FloatArray, FloatArray, FloatArray]:
    c = reference.coefficient_matrix
    t = reference.duration_s
    powers = np.arange(c.shape[1])
    q = c @ t ** powers
    qd = c[:, 1:] @ (powers[1:] * t ** (powers[1:] - 1)) if c.shape[1] > 1 else np.zeros(4)
    qdd = c[:, 2:] @ (powers[2:] * (powers[2:] - 1) * t ** (powers[2:] - 2)) if c.shape[1] > 2 else np.zeros(4)
    return q, qd, qdd


def validate_trajectory(trajectory: JointTrajectory, *, limits_rad: FloatArray,
                        joint_names: Sequence[str] = JOINT_NAMES, now_s: float | None = None) -> None:
    """Refuse a trajectory that cannot be followed, with the first reason found, in one line.

    Args:
        trajectory: the trajectory.
        limits_rad: (4, 2) the joints' ranges (``model.joint_limits_rad``), in ``joint_names``' order.
        joint_names: the controller's joints.
        now_s: the time now; with it, a trajectory with a start time that ends before now is refused.

    Raises:
        TrajectoryError: unknown or repeated joints, no joints, times not increasing (or negative, or not
            finite), a point whose positions, velocities or accelerations do not match the joints, a NaN
            or infinite value, accelerations without velocities, a position outside the joint's range, a
            start time that is not finite or negative, or a trajectory that ends in the past.
    """
    names = tuple(trajectory.joint_names)
    known = tuple(joint_names)
    if not names:
        raise TrajectoryError('the trajectory names no joints', 'joints')
    for name in names:
        if name not in known:
            raise TrajectoryError(f'unknown joint {name!r} (the joints are {", ".join(known)})', 'joints')
        if names.count(name) > 1:
            raise TrajectoryError(f'joint {name!r} is named {names.count(name)} times', 'joints')
    start = trajectory.start_time_s
    if not (math.isfinite(start) and start >= 0.0):
        raise TrajectoryError(f'start time {start!r} s is not a finite time >= 0')
    k = len(names)
    previous = -math.inf
    for i, point in enumerate(trajectory.points):
        t = point.time_from_start_s
        if not math.isfinite(t) or t < 0.0:
            raise TrajectoryError(f'point {i}: time_from_start {t!r} s is not a finite time >= 0')
        if t <= previous:
            raise TrajectoryError(f'point {i}: time_from_start {t:g} s is not after point {i - 1}\'s '
                                  f'{previous:g} s (times must increase)')
        previous = t
        if len(point.positions) != k:
            raise TrajectoryError(f'point {i}: {len(point.positions)} positions for {k} joints')
        for field_name in ('velocities', 'accelerations'):
            n = len(getattr(point, field_name))
            if n not in (0, k):
                raise TrajectoryError(f'point {i}: {n} {field_name} for {k} joints (give {k} or none)')
        if point.accelerations and not point.velocities:
            raise TrajectoryError(f'point {i}: accelerations without velocities')
        for field_name in ('positions', 'velocities', 'accelerations'):
            for j, value in enumerate(getattr(point, field_name)):
                if not math.isfinite(value):
                    raise TrajectoryError(f'point {i}: {field_name}[{j}] ({names[j]}) is {value!r}')
        for j, value in enumerate(point.positions):
            lo, hi = limits_rad[known.index(names[j])]
            if not lo <= value <= hi:
                raise TrajectoryError(f'point {i}: {names[j]} position {value:.6g} rad is outside the '
                                      f'joint\'s range [{lo:.6g}, {hi:.6g}] rad')
    if now_s is not None and start > 0.0 and trajectory.points and start + previous < now_s:
        raise TrajectoryError(f'the trajectory starts at {start:.6g} s and ends at {start + previous:.6g} s, '
                              f'in the past (now {now_s:.6g} s)', 'old')


def segment_coefficients(p0: FloatArray, v0: FloatArray, a0: FloatArray, p1: FloatArray, v1: FloatArray,
                         a1: FloatArray, duration_s: float, kind: str) -> FloatArray:
    """The polynomial (coefficients of tau^0 .. tau^5, one row per joint) from (p0, v0, a0) at tau = 0 to
    (p1, v1, a1) at tau = ``duration_s``: ``linear`` (p only), ``cubic`` (Hermite: p, v) or ``quintic``
    (p, v, a); the values the kind does not use are ignored."""
    T = float(duration_s)
    c = np.zeros((len(p0), 6))
    c[:, 0] = p0
    if kind == 'linear':
        c[:, 1] = (p1 - p0) / T
    elif kind == 'cubic':
        c[:, 1] = v0
        c[:, 2] = (3.0 * (p1 - p0) / T - 2.0 * v0 - v1) / T
        c[:, 3] = (2.0 * (p0 - p1) / T + v0 + v1) / T ** 2
    elif kind == 'quintic':
        d = p1 - p0
        c[:, 1] = v0
        c[:, 2] = a0 / 2.0
        c[:, 3] = (20.0 * d - (8.0 * v1 + 12.0 * v0) * T - (3.0 * a0 - a1) * T ** 2) / (2.0 * T ** 3)
        c[:, 4] = (-30.0 * d + (14.0 * v1 + 16.0 * v0) * T + (3.0 * a0 - 2.0 * a1) * T ** 2) / (2.0 * T ** 4)
        c[:, 5] = (12.0 * d - 6.0 * (v1 + v0) * T + (a1 - a0) * T ** 2) / (2.0 * T ** 5)
    else:
        raise ValueError(f'unknown segment kind {kind!r}: linear, cubic or quintic')
    return c


_POWERS = np.arange(6)


def evaluate_polynomial(c: FloatArray, tau: float) -> tuple[FloatArray, FloatArray, FloatArray]:
    """(p, v, a) of the polynomials ``c`` (rows of tau^0 .. tau^5) at tau."""
    tp = tau ** _POWERS
    p = c @ tp
    v = c[:, 1:] @ (_POWERS[1:] * tp[:-1])
    a = c[:, 2:] @ (_POWERS[2:] * (_POWERS[2:] - 1) * tp[:-2])
    return p, v, a


@dataclass(frozen=True)
class Reference:
    """The joint reference at a time: positions (rad), velocities (rad/s), accelerations (rad/s^2), (4,)."""

    positions_rad: FloatArray
    velocities_rad_s: FloatArray
    accelerations_rad_s2: FloatArray


@dataclass
class FollowerStatus:
    """What the follower does (``mode``: holding, waiting, following, position, velocity) and the outcome of
    the last trajectory (``result``: '', succeeded, aborted, replaced, stopped) with its reason;
    ``trajectory``: which one (the number :meth:`TrajectoryFollower.submit` returned), ``violated``: the
    tolerance an abort violated (``path`` or ``goal``). ``changes`` counts the changes (the node publishes
    the status on each)."""

    mode: str = 'holding'
    result: str = ''
    reason: str = ''
    changes: int = 0
    trajectory: int = 0
    violated: str = ''

    def line(self) -> str:
        """One line: the mode, and the last result with its reason."""
        out = self.mode
        if self.result:
            out += f'; last trajectory {self.result}'
        if self.reason:
            out += f': {self.reason}'
        return out


@dataclass
class _Active:
    """A trajectory being followed: knots (m + 1,) in absolute s, coefficients (m, 4, 6)."""

    knots: FloatArray
    coefficients: FloatArray
    end: FloatArray                      # the last point's positions (4,), held after the end
    joints: FloatArray                   # (4,) bool: named by the trajectory
    start_s: float
    end_s: float
    tolerances: Tolerances
    ident: int = 0
    segment: int = 0


@dataclass
class _Pending:
    trajectory: JointTrajectory
    start_s: float
    tolerances: Tolerances
    ident: int


class TrajectoryFollower:
    """The joint reference from trajectories, position and velocity commands (see the module docstring).

    Args:
        limits_rad: (4, 2) the joints' ranges (``model.joint_limits_rad``).
        tolerances: path and goal tolerances (default: none checked).
        velocity_timeout_s: hold after this long without a velocity command (0: never).
        joint_names: the joints, in the order of every array here.
    """

    def __init__(self, limits_rad: FloatArray, *, tolerances: Tolerances | None = None,
                 velocity_timeout_s: float = 0.5, joint_names: Sequence[str] = JOINT_NAMES) -> None:
        self.limits_rad = np.asarray(limits_rad, dtype=float).reshape(4, 2)
        self.tolerances = tolerances or Tolerances()
        self.velocity_timeout_s = float(velocity_timeout_s)
        self.joint_names = tuple(joint_names)
        self.status = FollowerStatus()
        self._hold: FloatArray | None = None         # the held pose (4,), or None before the first sample
        self._active: _Active | None = None
        self._pending: _Pending | None = None
        self._position: FloatArray | None = None      # position command
        self._velocity: FloatArray | None = None      # velocity command
        self._velocity_anchor = np.zeros(4)
        self._velocity_t_s = 0.0
        self._last: Reference | None = None
        self._stop_requested = False
        self.submitted = 0                            # trajectories taken (with points): the last one's number

    # ------------------------------------------------------------------ inputs
    def submit(self, trajectory: JointTrajectory, now_s: float, *, tolerances: Tolerances | None = None) -> float:
        """Take a trajectory (validated: :class:`TrajectoryError` with the reason, and nothing changes);
        it starts at its ``start_time_s``, or at ``now_s`` when that is 0. A later submission replaces one
        that has not started yet (its result: replaced). ``tolerances``: this trajectory's (None: the
        follower's). Returns its start time (s); ``submitted`` is then its number (``status.trajectory``
        names it in its result)."""
        validate_trajectory(trajectory, limits_rad=self.limits_rad, joint_names=self.joint_names, now_s=now_s)
        start = trajectory.start_time_s if trajectory.start_time_s > 0.0 else float(now_s)
        if not trajectory.points:                 # an empty trajectory: stop, hold where the machine is
            self._drop_pending('by an empty trajectory')
            self._stop_requested = True
            return start
        self._drop_pending('by a new trajectory')
        self.submitted += 1
        self._pending = _Pending(trajectory, start, tolerances or self.tolerances, self.submitted)
        if self._active is None and self._position is None and self._velocity is None:
            self._set_status('waiting')
        return start

    def command_positions(self, positions_rad: Sequence[float], now_s: float) -> None:
        """Hold this pose (4 values, slew, boom, arm, bucket) from now: ends any trajectory or velocity
        command. Raises :class:`TrajectoryError` (nothing changes) for a wrong length, a non-finite value
        or a position outside its joint's range."""
        q = self._four(positions_rad, 'position command')
        for j, value in enumerate(q):
            lo, hi = self.limits_rad[j]
            if not lo <= value <= hi:
                raise TrajectoryError(f'position command: {self.joint_names[j]} {value:.6g} rad is outside the '
                                      f'joint\'s range [{lo:.6g}, {hi:.6g}] rad')
        self._end_trajectory('replaced', 'by a position command')
        self._drop_pending('by a position command')
        self._velocity = None
        self._position = q
        self._set_status('position')

    def command_velocities(self, velocities_rad_s: Sequence[float], now_s: float) -> None:
        """Move the reference at these speeds (4 values) from where it is now; each joint stops at its
        range; after ``velocity_timeout_s`` without a new command, hold. Raises :class:`TrajectoryError`
        for a wrong length or a non-finite value."""
        v = self._four(velocities_rad_s, 'velocity command')
        anchor = self._last.positions_rad.copy() if self._last is not None else self._hold
        self._end_trajectory('replaced', 'by a velocity command')
        self._drop_pending('by a velocity command')
        self._position = None
        if anchor is not None:
            if self._velocity is not None:        # continue from where the moving reference is now
                anchor = self._velocity_positions(now_s)
            self._velocity_anchor = np.asarray(anchor, dtype=float).copy()
        self._velocity = v
        self._velocity_t_s = float(now_s)
        self._set_status('velocity')

    def hold(self, positions_rad: Sequence[float] | None = None, *, reason: str = '') -> None:
        """Hold from now: at these positions (4 values), or (None) where the reference is (it stays
        continuous; before the first sample, where the machine is then). Ends any trajectory (``stopped``,
        with ``reason``), pending trajectory, position or velocity command (the joystick's release)."""
        p = None if positions_rad is None else self._four(positions_rad, 'hold')
        self._end_trajectory('stopped', reason)
        self._drop_pending(reason, 'stopped')
        self._position = self._velocity = None
        if p is None and self._last is not None:
            p = self._last.positions_rad
        if p is not None:
            self._hold_at(p)

    def _four(self, values: Sequence[float], what: str) -> FloatArray:
        v = np.asarray(values, dtype=float).ravel()
        if v.shape != (4,):
            raise TrajectoryError(f'{what}: {v.size} values for the 4 joints ({", ".join(self.joint_names)})')
        bad = np.flatnonzero(~np.isfinite(v))
        if bad.size:
            raise TrajectoryError(f'{what}: {self.joint_names[bad[0]]} is {float(v[bad[0]])!r}')
        return v

    # ------------------------------------------------------------------ output
    @property
    def following_since_s(self) -> float | None:
        """The start (s of sim time) of the trajectory being followed, its joining segment's included; None
        when none is."""
        return None if self._active is None else self._active.start_s

    def sample(self, t_s: float, q: FloatArray, qd: FloatArray) -> Reference:
        """The reference at time ``t_s`` given the measured joint positions and velocities (4,) (to start
        trajectories from, to hold, and for the tolerances)."""
        q = np.asarray(q, dtype=float)
        qd = np.asarray(qd, dtype=float)
        if self._hold is None:
            self._hold = q.copy()
        if self._stop_requested:
            self._stop_requested = False
            self._end_trajectory('stopped', 'by an empty trajectory')
            self._position = self._velocity = None
            self._hold_at(q)
        if self._pending is not None and t_s >= self._pending.start_s:
            self._activate(t_s, q, qd)
        if self._active is not None:
            ref = self._follow(t_s, q)
        elif self._position is not None:
            ref = Reference(self._position.copy(), np.zeros(4), np.zeros(4))
        elif self._velocity is not None:
            ref = self._velocity_reference(t_s)
        else:
            ref = Reference(self._hold.copy(), np.zeros(4), np.zeros(4))
        self._last = ref
        return ref

    # ------------------------------------------------------------------ internals
    def _set_status(self, mode: str, result: str | None = None, reason: str | None = None,
                    trajectory: int | None = None, violated: str = '') -> None:
        s = self.status
        if result is None:
            new = (mode, s.result, s.reason, s.trajectory, s.violated)
        else:
            new = (mode, result, s.reason if reason is None else reason,
                   s.trajectory if trajectory is None else trajectory, violated)
        if new != (s.mode, s.result, s.reason, s.trajectory, s.violated):
            s.mode, s.result, s.reason, s.trajectory, s.violated = new
            s.changes += 1

    def _drop_pending(self, reason: str, result: str = 'replaced') -> None:
        """A trajectory that has not started yet ends here (replaced or stopped, with ``reason``)."""
        pending, self._pending = self._pending, None
        if pending is not None:
            mode = self.status.mode if self.status.mode != 'waiting' else 'holding'
            self._set_status(mode, result, reason, pending.ident)

    def _hold_at(self, q: FloatArray) -> None:
        self._hold = np.asarray(q, dtype=float).copy()
        self._set_status('holding')

    def _end_trajectory(self, result: str, reason: str) -> None:
        if self._active is not None:
            ident, self._active = self._active.ident, None
            self._set_status(self.status.mode, result, reason, ident)

    def _activate(self, t_s: float, q: FloatArray, qd: FloatArray) -> None:
        pending, self._pending = self._pending, None
        assert pending is not None
        traj = pending.trajectory
        replacing = self._active is not None
        replaced = self._active.ident if self._active is not None else 0
        if replacing:                                     # the reference's state: it stays continuous
            r = self._reference_at(t_s)
            p, v, a = r.positions_rad, r.velocities_rad_s, r.accelerations_rad_s2
        elif self._velocity is not None:
            r = self._velocity_reference(t_s)
            p, v, a = r.positions_rad, r.velocities_rad_s, r.accelerations_rad_s2
        elif self._position is not None:
            p, v, a = self._position.copy(), np.zeros(4), np.zeros(4)
        else:                                             # holding: from where the machine is
            p, v, a = q.copy(), qd.copy(), np.zeros(4)
        self._active = None
        self._position = self._velocity = None
        index = [self.joint_names.index(n) for n in traj.joint_names]
        named = np.zeros(4, dtype=bool)
        named[index] = True
        v = np.where(named, v, 0.0)                       # the others hold where they were, at rest
        a = np.where(named, a, 0.0)
        zeros = np.zeros(4)

        def full(values: tuple[float, ...], fill: FloatArray) -> FloatArray:
            out = fill.copy()
            if values:
                out[index] = values
            return out  # type: ignore[no-any-return]  # numpy's stubs: Any

        knots = [t_s]
        coefs = []
        prev_p, prev_v, prev_a, prev_has_v, prev_has_a = p, v, a, True, True   # the state has v and a
        for point in traj.points:
            t1 = pending.start_s + point.time_from_start_s
            p1, v1, a1 = full(point.positions, p), full(point.velocities, zeros), full(point.accelerations, zeros)
            has_v, has_a = bool(point.velocities), bool(point.accelerations)
            if t1 > knots[-1]:
                kind = 'quintic' if has_a and prev_has_a else 'cubic' if has_v and prev_has_v else 'linear'
                coefs.append(segment_coefficients(prev_p, prev_v, prev_a, p1, v1, a1, t1 - knots[-1], kind))
                knots.append(t1)
            else:                                          # passed by now: the next segment starts from it
                knots[-1] = t1
            prev_p, prev_v, prev_a, prev_has_v, prev_has_a = p1, v1, a1, has_v, has_a
        end = prev_p.copy()
        if not coefs:                                      # every point lies in the past: hold the last
            coefs.append(segment_coefficients(end, zeros, zeros, end, zeros, zeros, 1.0, 'linear'))
            knots = [knots[-1], knots[-1]]            # its end: when the goal time runs from
        self._active = _Active(np.asarray(knots, dtype=float), np.stack(coefs), end, named, pending.start_s,
                               float(knots[-1]), pending.tolerances, pending.ident)
        if replacing:
            self._set_status('following', 'replaced', 'by a new trajectory', replaced)
        else:
            self._set_status('following', '', '', pending.ident)

    def _reference_at(self, t_s: float) -> Reference:
        act = self._active
        assert act is not None
        if t_s >= act.end_s:
            return Reference(act.end.copy(), np.zeros(4), np.zeros(4))
        k = int(np.searchsorted(act.knots, t_s, side='right')) - 1
        k = min(max(k, 0), len(act.coefficients) - 1)
        p, v, a = evaluate_polynomial(act.coefficients[k], t_s - act.knots[k])
        return Reference(p, v, a)

    def _follow(self, t_s: float, q: FloatArray) -> Reference:
        act = self._active
        assert act is not None
        ref = self._reference_at(t_s)
        tol = act.tolerances
        if t_s < act.end_s:
            path = np.asarray(tol.path_rad, dtype=float)
            err = np.abs(ref.positions_rad - q)
            bad = np.flatnonzero((path > 0.0) & (err > path))
            if bad.size:
                j = int(bad[0])
                return self._abort(q, f'path tolerance: {self.joint_names[j]} error {err[j]:.3g} rad > '
                                      f'{path[j]:g} rad at t = {t_s:.3f} s', 'path')
            return ref
        goal = np.asarray(tol.goal_rad, dtype=float)
        err = np.abs(act.end - q)
        bad = np.flatnonzero((goal > 0.0) & (err > goal))
        if not bad.size:
            self._active = None
            self._hold = act.end.copy()
            self._set_status('holding', 'succeeded', '', act.ident)
            return Reference(act.end.copy(), np.zeros(4), np.zeros(4))
        if tol.goal_time_s > 0.0 and t_s > act.end_s + tol.goal_time_s:
            j = int(bad[0])
            return self._abort(q, f'goal tolerance: {self.joint_names[j]} error {err[j]:.3g} rad > {goal[j]:g} '
                                  f'rad {t_s - act.end_s:.3f} s after the end (goal_time {tol.goal_time_s:g} s)',
                               'goal')
        return ref

    def _abort(self, q: FloatArray, reason: str, violated: str) -> Reference:
        """End the trajectory, aborted for ``reason``, holding q; returns the hold's reference."""
        assert self._active is not None
        ident, self._active = self._active.ident, None
        hold = np.asarray(q, dtype=float).copy()
        self._hold = hold
        self._set_status('holding', 'aborted', reason, ident, violated)
        return Reference(hold.copy(), np.zeros(4), np.zeros(4))

    def _velocity_positions(self, t_s: float) -> FloatArray:
        assert self._velocity is not None
        p = self._velocity_anchor + self._velocity * max(0.0, t_s - self._velocity_t_s)
        return np.clip(p, self.limits_rad[:, 0], self.limits_rad[:, 1])

    def _velocity_reference(self, t_s: float) -> Reference:
        assert self._velocity is not None
        if self.velocity_timeout_s > 0.0 and t_s - self._velocity_t_s > self.velocity_timeout_s:
            self._hold = self._velocity_positions(self._velocity_t_s + self.velocity_timeout_s)
            self._velocity = None
            self._set_status('holding')
            return Reference(self._hold.copy(), np.zeros(4), np.zeros(4))
        p = self._velocity_positions(t_s)
        at_limit = (p <= self.limits_rad[:, 0]) | (p >= self.limits_rad[:, 1])
        return Reference(p, np.where(at_limit, 0.0, self._velocity), np.zeros(4))


__all__ = ['FollowerStatus', 'JointTrajectory', 'Reference', 'Tolerances', 'TrajectoryError',
           'TrajectoryFollower', 'TrajectoryPoint', 'evaluate_polynomial', 'segment_coefficients',
           'trajectory_from_reference', 'validate_trajectory']
