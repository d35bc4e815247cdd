"""Joystick teleoperation, ROS-free: two sticks (a sensor_msgs/Joy's axes and buttons) to the four
functions, in the lever patterns operators drive excavators with.

The patterns (as ISO 10968 and SAE J1177 are commonly described; the two standards define the operator
controls of earth-moving machinery, the lever directions below are those of their excavator/backhoe
patterns):

    stick, direction          ISO 10968 ("ISO", "excavator")   SAE J1177 ("SAE", "backhoe")
    left   forward / back     arm out / arm in                 boom down / boom up
    left   left / right       swing left / swing right         swing left / swing right
    right  forward / back     boom down / boom up              arm out / arm in
    right  left / right       bucket curl / bucket dump        bucket curl / bucket dump

The joints' signs (conventions.JOINT_AXES, docs/frames.md; checked on the packaged models in
test/test_joystick.py): +q1 swings left (counter-clockwise seen from above, REP 103's positive yaw), +q2
raises the boom, +q3 pulls the arm in (crowd: the bucket comes toward the cab), +q4 dumps the bucket (-q4
curls it, as the paper's digging cycle does). So, with the sticks in the ROS joy convention (pushed left
and pushed forward positive, as joy_node and game_controller_node publish them), ISO::

    slew = +left_x    boom = -right_y    arm = -left_y    bucket = -right_x        (SAE: boom -left_y, arm -right_y)

each in [-1, 1] after the deadband, in the direction of +q. A positive spool extends a cylinder (turns the
slew positive, docs/hydraulics.md); extending the boom and arm cylinders raises the boom and pulls the arm
in, extending the bucket cylinder curls the bucket (ds/dq4 < 0), so the spools are these values times
:data:`SPOOL_SIGNS` = (+1, +1, +1, -1): under hydraulic actuation the lever drives the spool, as on a real
machine. Under force actuation they are joint velocity commands, times ``max_speeds_rad_s``.

The axis defaults are those of an Xbox-style pad under ``joy_node`` (the Linux joystick driver): left stick
axes 0 (x) and 1 (y), right stick 3 (x) and 4 (y), LB button 4 (as teleop_twist_joy's xbox config).
``game_controller_node`` (SDL's mapping) puts the right stick on axes 2 and 3 and the left shoulder on
button 9. A stick in the deadband |x| <= d gives 0, beyond it (|x| - d) / (1 - d): continuous from 0 at the
edge to 1 at full travel. Without the enable (dead-man) button held, or ``timeout_s`` after the last Joy,
the output is neutral (zeros).
"""
from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from ..conventions import FloatArray
from ..errors import ExcavatorError

#: The lever patterns (the controller's ``joy_pattern``).
PATTERNS = ('iso', 'sae')
#: sign(ds/dq) per function (slew, boom, arm, bucket): the spool that moves each joint toward +q.
SPOOL_SIGNS = np.array([1.0, 1.0, 1.0, -1.0])
#: Default joint speeds at full lever under force actuation (rad/s): slew, boom, arm, bucket.
MAX_SPEEDS_RAD_S = (0.5, 0.3, 0.4, 0.6)


class JoystickError(ExcavatorError, ValueError):
    """A Joy message that cannot be read (too few axes or buttons, a non-finite axis)."""


def deadband(value: float, width: float) -> float:
    """``value`` (clipped to [-1, 1]) with the deadband ``width`` removed and the rest rescaled to [-1, 1]:
    0 for |value| <= width, sign(value) (|value| - width) / (1 - width) beyond (continuous at the edge)."""
    v = min(max(float(value), -1.0), 1.0)
    magnitude = abs(v) - width
    return 0.0 if magnitude <= 0.0 else math.copysign(magnitude / (1.0 - width), v)


def levers(left_x: float, left_y: float, right_x: float, right_y: float, pattern: str = 'iso') -> FloatArray:
    """The four functions' commands (slew, boom, arm, bucket; each in the direction of +q) for the sticks
    (ROS joy convention: left and forward positive) in ``pattern`` (module docstring)."""
    if pattern == 'iso':
        boom, arm = -right_y, -left_y
    elif pattern == 'sae':
        boom, arm = -left_y, -right_y
    else:
        raise ValueError(f'joystick pattern {pattern!r}: choose one of {", ".join(PATTERNS)}')
    return np.array([left_x, boom, arm, -right_x], dtype=float) + 0.0  # type: ignore[no-any-return]  # + 0.0: no -0.0


@dataclass(frozen=True)
class JoystickConfig:
    """The mapping's settings (the controller's ``joy_*`` parameters).

    Args:
        pattern: ``iso`` or ``sae``.
        axes: the Joy axes of the left stick's x and y and the right stick's x and y.
        axis_signs: each of those axes' factor (-1 where a driver reports right or back positive).
        deadband: the sticks' deadband, of full travel, in [0, 1).
        enable_button: the dead-man button's index in the Joy's buttons.
        timeout_s: neutral this long after the last Joy (0: never).
        max_speeds_rad_s: the joints' speeds at full lever (force actuation), slew, boom, arm, bucket.
    """

    pattern: str = 'iso'
    axes: tuple[int, int, int, int] = (0, 1, 3, 4)
    axis_signs: tuple[float, float, float, float] = (1.0, 1.0, 1.0, 1.0)
    deadband: float = 0.1
    enable_button: int = 4
    timeout_s: float = 0.5
    max_speeds_rad_s: tuple[float, float, float, float] = MAX_SPEEDS_RAD_S

    def __post_init__(self) -> None:
        for name in ('axes', 'axis_signs', 'max_speeds_rad_s'):
            object.__setattr__(self, name, tuple(getattr(self, name)))
        if self.pattern not in PATTERNS:
            raise ValueError(f'joy_pattern {self.pattern!r}: choose one of {", ".join(PATTERNS)}')
        if len(self.axes) != 4 or any(int(a) != a or a < 0 for a in self.axes):
            raise ValueError(f'joy_axes {list(self.axes)}: four indices >= 0 (left x, left y, right x, right y)')
        if len(self.axis_signs) != 4 or any(s not in (-1.0, 1.0) for s in self.axis_signs):
            raise ValueError(f'joy_axis_signs {list(self.axis_signs)}: four values, each 1 or -1')
        if not 0.0 <= self.deadband < 1.0:
            raise ValueError(f'joy_deadband {self.deadband!r}: in [0, 1)')
        if int(self.enable_button) != self.enable_button or self.enable_button < 0:
            raise ValueError(f'joy_enable_button {self.enable_button!r}: an index >= 0')
        if not (math.isfinite(self.timeout_s) and self.timeout_s >= 0.0):
            raise ValueError(f'joy_timeout_s {self.timeout_s!r}: >= 0 (0: never)')
        if len(self.max_speeds_rad_s) != 4 or not all(math.isfinite(v) and v > 0.0 for v in self.max_speeds_rad_s):
            raise ValueError(f'joy_max_speeds_rad_s {list(self.max_speeds_rad_s)}: four speeds > 0 (rad/s)')


@dataclass(frozen=True)
class JoystickCommand:
    """What the joystick commands now: ``active`` (enabled, and a Joy within the timeout), the levers
    (4,: slew, boom, arm, bucket, toward +q, in [-1, 1]), the spools (4,, in [-1, 1]) and the joint
    velocities (4,, rad/s); all zeros when not active, with ``reason`` why (``no Joy yet``, ``enable
    released``, ``no Joy for 0.5 s``)."""

    active: bool
    levers: FloatArray = field(default_factory=lambda: np.zeros(4))
    spools: FloatArray = field(default_factory=lambda: np.zeros(4))
    velocities_rad_s: FloatArray = field(default_factory=lambda: np.zeros(4))
    reason: str = ''


class JoystickMapper:
    """The latest Joy through the mapping of the module docstring, with the enable button and the timeout.

    ``take(axes, buttons, now_s)`` on every Joy (raises :class:`JoystickError`, and nothing changes, for a
    malformed one), ``command(now_s)`` whenever a command is due. Times are seconds of the caller's clock
    (the controller's: sim time).
    """

    def __init__(self, config: JoystickConfig | None = None) -> None:
        self.config = config or JoystickConfig()
        self._levers = np.zeros(4)
        self._enabled = False
        self._t_s: float | None = None

    def take(self, axes: Sequence[float], buttons: Sequence[int], now_s: float) -> None:
        c = self.config
        need = max(c.axes) + 1
        if len(axes) < need:
            raise JoystickError(f'{len(axes)} axes; the mapping reads axis {max(c.axes)} (joy_axes {list(c.axes)})')
        if len(buttons) <= c.enable_button:
            raise JoystickError(f'{len(buttons)} buttons; the enable button is {c.enable_button}')
        values = [float(axes[a]) * s for a, s in zip(c.axes, c.axis_signs, strict=True)]
        bad = [a for a, v in zip(c.axes, values, strict=True) if not math.isfinite(v)]
        if bad:
            raise JoystickError(f'axis {bad[0]} is {float(axes[bad[0]])!r}')
        left_x, left_y, right_x, right_y = (deadband(v, c.deadband) for v in values)
        self._levers = levers(left_x, left_y, right_x, right_y, pattern=c.pattern)
        self._enabled = bool(buttons[c.enable_button])
        self._t_s = float(now_s)

    def command(self, now_s: float) -> JoystickCommand:
        c = self.config
        if self._t_s is None:
            return JoystickCommand(False, reason='no Joy yet')
        if c.timeout_s > 0.0 and now_s - self._t_s > c.timeout_s:
            return JoystickCommand(False, reason=f'no Joy for {c.timeout_s:g} s')
        if not self._enabled:
            return JoystickCommand(False, reason='enable released')
        lev = self._levers.copy()
        return JoystickCommand(True, lev, lev * SPOOL_SIGNS, lev * np.asarray(c.max_speeds_rad_s))


__all__ = ['MAX_SPEEDS_RAD_S', 'PATTERNS', 'SPOOL_SIGNS', 'JoystickCommand', 'JoystickConfig', 'JoystickError',
           'JoystickMapper', 'deadband', 'levers']
