"""The ``excavator_sim`` node's parameters on the node: their declaration (with descriptors), their checks,
and applying a change. The table itself (name, default, description, constraints, what a run-time change
sets) is data without ROS, :mod:`excavator_dynamics.ros.parameter_table`, from which docs/node.md's table
is generated; its names are re-exported here.
"""
from __future__ import annotations

import math
from typing import Any

import numpy as np
from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor
from rclpy.exceptions import InvalidParameterTypeException, InvalidParameterValueException, InvalidTopicNameException
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.validate_topic_name import validate_topic_name

from excavator_dynamics.ros.parameter_service import TYPE_NAMES
from excavator_dynamics.ros.parameter_table import (  # noqa: F401  (the table, ROS-free, re-exported)
    PARAMETER_SPECS,
    PARAMETERS,
    Apply,
    NodeSettings,
    ParamSpec,
    RunTime,
    period_in_steps,
    steps_per_publish,
)


def declare(node: Node) -> dict[str, Any]:
    """Declare every parameter on ``node`` (with its description and constraints); return their values.

    The node must be made with ``automatically_declare_parameters_from_overrides=True``: every override
    (``-p``, a params file, ``parameter_overrides``) is then a parameter of the type it was given, which is
    how the given values are known here (rclpy's public API has no other way); each is declared again with
    its descriptor, and an override of a parameter the node does not have (a typo in a params file) is
    warned about by name and undeclared.

    Raises:
        ValueError: a value is not acceptable (the message names the parameter and says why).
    """
    given = node.get_parameters_by_prefix('')
    rclpys_own = {name for name in given if node.describe_parameter(name).read_only}   # start_type_description_service
    for name in sorted(set(given) - set(PARAMETER_SPECS) - rclpys_own - {'use_sim_time'}):
        node.get_logger().warning(f'unknown parameter {name!r} ignored (the parameters: docs/node.md)')
        node.undeclare_parameter(name)
    for spec in PARAMETERS:
        d = ParameterDescriptor(description=spec.description, read_only=spec.read_only)
        if spec.range is not None and isinstance(spec.default, int):
            d.integer_range = [IntegerRange(from_value=spec.range[0], to_value=spec.range[1], step=1)]
        elif spec.range is not None:
            d.floating_point_range = [FloatingPointRange(from_value=spec.range[0], to_value=spec.range[1])]
        if spec.choices is not None:
            d.additional_constraints = 'one of: ' + ', '.join(spec.choices)
        if spec.name in given:           # declared again, with its descriptor: rclpy applies the override
            node.undeclare_parameter(spec.name)
        try:
            node.declare_parameter(spec.name, spec.default, d)
        except InvalidParameterTypeException:
            expected = TYPE_NAMES[Parameter.Type.from_parameter_value(spec.default)]
            raise ValueError(f'parameter {spec.name}: expected {expected}, got {TYPE_NAMES[given[spec.name].type_]} '
                             f'{given[spec.name].value!r}') from None
        except InvalidParameterValueException:
            raise ValueError(f'parameter {spec.name}: {given[spec.name].value!r} is outside [{spec.range[0]:g}, '
                             f'{spec.range[1]:g}]') from None
    values = current(node)
    for name, value in {**values, 'use_sim_time': node.get_parameter('use_sim_time').value}.items():
        reason = check(name, value, values)
        if reason:
            raise ValueError(f'parameter {name}: {reason}')
    return values


def current(node: Node) -> dict[str, Any]:
    """The node's parameter values by name."""
    return {spec.name: node.get_parameter(spec.name).value for spec in PARAMETERS}


def refusal(now: dict[str, Any], changes: dict[str, Any], joint_limits_rad: np.ndarray,
            joint_names: tuple[str, ...]) -> str:
    """Why a set of parameter changes to the values ``now`` is refused (empty if it is accepted)."""
    proposed = {**now, **changes}
    for name, value in changes.items():          # (a read-only one rclpy refuses before: parameter_service)
        reason = check(name, value, proposed)
        if reason:
            return f'{name}: {reason}'
        if name == 'initial_joint_positions':
            reason = pose_refusal(value, joint_limits_rad, joint_names)
            if reason:
                return reason
    return ''


def pose_refusal(q_rad: Any, joint_limits_rad: np.ndarray, joint_names: tuple[str, ...]) -> str:
    """Why ``initial_joint_positions`` is refused by the model's joint ranges (the ones its cylinder strokes
    allow, :func:`excavator_dynamics.dynamics.limits.joint_limits`), or '' (4 NaN: the model's own pose)."""
    q = np.asarray(q_rad, dtype=float)
    if np.all(np.isnan(q)):
        return ''
    for i, (v, (lo, hi)) in enumerate(zip(q, joint_limits_rad)):
        if not lo <= v <= hi:
            return (f'initial_joint_positions[{i}] ({joint_names[i]}) = {v:.9g} rad is outside the joint\'s '
                    f'range [{lo:.9g}, {hi:.9g}] '
                    'rad that the cylinder strokes of the model allow')
    return ''


def check(name: str, value: Any, p: dict[str, Any]) -> str:
    """Return why ``value`` is not acceptable for parameter ``name`` (empty if it is)."""
    if name == 'use_sim_time' and value:
        return 'must be false: this node is the clock (it publishes /clock)'
    spec = PARAMETER_SPECS.get(name)
    if spec is None:
        return ''
    if name.endswith('_frame_id') and not str(value).strip():
        return 'must name a frame, got an empty string'
    if spec.choices is not None and value not in spec.choices:
        return f'{value!r} is not one of {", ".join(spec.choices)}'
    if name == 'machine' and value != spec.default and p['model_file']:
        return f'{value!r} and model_file {p["model_file"]!r} both name a model: give one of them'
    if name == 'publish_rate_hz':          # the one that must divide (physics_rate_hz is fixed at start-up)
        physics, publish = p['physics_rate_hz'], value
        ratio = physics / publish
        if publish > physics or abs(ratio - round(ratio)) > 1e-9 * ratio:
            return (f'physics_rate_hz / publish_rate_hz = {physics:g} / {publish:g} must be a whole '
                    'number (a publication every N physics steps)')
    if name == 'initial_joint_positions':
        if len(value) != 4 or not (all(math.isfinite(v) for v in value) or all(math.isnan(v) for v in value)):
            return f'needs 4 finite values (slew, boom, arm, bucket; rad) or 4 NaN, got {list(value)}'
    if name == 'clock_topic' and value:
        try:
            validate_topic_name(value)
        except InvalidTopicNameException as exc:
            return f'{value!r} is not a topic name: {str(exc).splitlines()[0]}'
    if name == 'cylinder_force_limits_n':
        if len(value) != 3 or not all(math.isfinite(v) and v >= 0 for v in value):
            return f'needs 3 finite values >= 0 (boom, arm, bucket; N), got {list(value)}'
    return ''


def apply_changes(run_time: RunTime, now: dict[str, Any], changes: dict[str, Any]) -> None:
    """Apply accepted run-time changes (:func:`refusal` said none): each parameter's ``apply`` on the node's
    components. The caller holds the node's lock."""
    p = {**now, **changes}
    for name, value in changes.items():
        spec = PARAMETER_SPECS.get(name)
        if spec is not None and spec.apply is not None:
            spec.apply(run_time, value, p)
