"""The one description of the simulator's topics and message types.

The node creates its publishers and subscriptions from it, the recorder writes its channels from it, the
bag tools read files by it, and the docs build renders the topic tables of docs/node.md and docs/sensors.md
from it (docs/hooks/tables.py). Names are as resolved for a node called ``excavator_sim`` in the root
namespace; :func:`resolve` maps them to another node name or namespace.
"""
from __future__ import annotations

from enum import Enum
from typing import NamedTuple


class Direction(Enum):
    """Whether the node publishes a topic, subscribes to it, or only the recorder writes it."""

    PUBLISHED = 'published'
    COMMAND = 'command'
    RECORDED = 'recorded'


class Reliability(Enum):
    RELIABLE = 'reliable'
    BEST_EFFORT = 'best_effort'


class Durability(Enum):
    VOLATILE = 'volatile'
    TRANSIENT_LOCAL = 'transient_local'


class Topic(NamedTuple):
    """One topic: its name relative to the node (``~/x``), to the namespace (``x``) or absolute (``/x``)."""

    key: str
    name: str
    msgtype: str
    direction: Direction
    reliability: Reliability = Reliability.RELIABLE
    durability: Durability = Durability.VOLATILE
    depth: int = 10
    actuation: str | None = None    # 'force' or 'hydraulic': a topic of that actuation only; None: both
    sensor: bool = False            # a sensor topic (docs/sensors.md): only with the node's `sensors: true`
    description: str = ''           # what it carries (units, frames, when): the docs' topic tables


NODE_NAME = 'excavator_sim'

TOPICS: tuple[Topic, ...] = (
    Topic('joint_states', 'joint_states', 'sensor_msgs/msg/JointState', Direction.PUBLISHED,
          description='`slew, boom, arm, bucket`: position (rad), velocity (rad/s), effort = generalized actuator '
                      'force on the joint (N·m)'),
    Topic('cylinder_states', '~/cylinder_states', 'sensor_msgs/msg/JointState', Direction.PUBLISHED,
          description='cylinders `boom_cylinder, arm_cylinder, bucket_cylinder` (HC1..HC3; recordings before the '
                      'rename name them `boom, arm, bucket`): position = length (m), velocity (m/s), effort = '
                      'commanded force (N)'),
    Topic('base_odom', '~/base_odom', 'nav_msgs/msg/Odometry', Direction.PUBLISHED,
          description='chassis pose in `odom`, twist in `base_link`; constant on the rigid foundation'),
    Topic('bucket_tip_wrench', '~/bucket_tip_wrench', 'geometry_msgs/msg/WrenchStamped', Direction.PUBLISHED,
          description='digging resistance on the bucket at K, frame `bucket_tip` (at K, bucket axes), torque 0'),
    Topic('bucket_tip_pose', '~/bucket_tip_pose', 'geometry_msgs/msg/PoseStamped', Direction.PUBLISHED,
          description="K and the bucket's orientation in `odom`"),
    Topic('payload_mass', '~/payload_mass', 'std_msgs/msg/Float64', Direction.PUBLISHED,
          description='soil in the bucket (kg)'),
    Topic('cutting_depth', '~/cutting_depth', 'std_msgs/msg/Float64', Direction.PUBLISHED,
          description='depth of the cutting edge below the terrain (m)'),
    Topic('terrain', '~/terrain', 'sensor_msgs/msg/PointCloud2', Direction.PUBLISHED,
          durability=Durability.TRANSIENT_LOCAL, depth=1,
          description='with a soil model only: the terrain surface (x, y, z float32 in `odom`), at start, after a '
                      'reset and every `terrain_period_s`'),
    Topic('real_time_factor', '~/real_time_factor', 'std_msgs/msg/Float64', Direction.PUBLISHED, depth=1,
          description='achieved sim s per wall s, once per wall second while running'),
    Topic('clock', '/clock', 'rosgraph_msgs/msg/Clock', Direction.PUBLISHED, depth=1,
          description='sim time, with every publication and after every `~/step`; `clock_topic` moves it under the '
                      'namespace or turns it off'),
    Topic('robot_description', 'robot_description', 'std_msgs/msg/String', Direction.PUBLISHED,
          durability=Durability.TRANSIENT_LOCAL, depth=1,
          description='the URDF (`model.to_urdf()`), once at start-up; the same text on every install'),
    Topic('cylinder_pressures', '~/cylinder_pressures', 'sensor_msgs/msg/JointState', Direction.PUBLISHED,
          actuation='hydraulic',
          description='`slew_motor_a, slew_motor_b, boom_cylinder_a, boom_cylinder_b, arm_cylinder_a, …, '
                      'bucket_cylinder_b` (a = cap side / motor port a, b = rod side): position = chamber pressure '
                      '(Pa, gauge); velocity, effort empty'),
    Topic('pump_pressure', '~/pump_pressure', 'std_msgs/msg/Float64', Direction.PUBLISHED, actuation='hydraulic',
          description="the higher of the two pump lines' pressures (Pa)"),
    Topic('pump_flow', '~/pump_flow', 'std_msgs/msg/Float64', Direction.PUBLISHED, actuation='hydraulic',
          description="the two pumps' delivery (m³/s)"),
    Topic('cylinder_forces', '~/cylinder_forces', 'std_msgs/msg/Float64MultiArray', Direction.COMMAND,
          actuation='force',
          description='boom, arm, bucket cylinder force (N, positive extends); exactly 3 values; refused, with a '
                      'throttled warning, under `actuation: hydraulic`'),
    Topic('slew_torque', '~/slew_torque', 'std_msgs/msg/Float64', Direction.COMMAND, actuation='force',
          description='slew drive torque (N·m, about z up); refused under `actuation: hydraulic`'),
    Topic('valve_commands', '~/valve_commands', 'std_msgs/msg/Float64MultiArray', Direction.COMMAND,
          actuation='hydraulic',
          description="slew, boom, arm, bucket spool positions (the joints' order) in [−1, 1] (> 0 extends / turns "
                      'positive, 0 neutral); exactly 4 values; refused, with a throttled warning, under '
                      '`actuation: force`'),
    Topic('step', '~/step', 'std_msgs/msg/UInt32', Direction.COMMAND,
          description='while paused: advance N physics steps now (lock-step, deterministic)'),
    Topic('tf', '/tf', 'tf2_msgs/msg/TFMessage', Direction.RECORDED, depth=100,
          description='`odom → base_link` and the four joints, with every publication: recorded always, published '
                      'where tf2_msgs is installed'),
    # the sensors (excavator_dynamics.sensors, docs/sensors.md): what a machine-control system sees
    *(Topic(f'imu_{body}', f'~/sensors/imu/{body}', 'sensor_msgs/msg/Imu', Direction.PUBLISHED, depth=100,
            sensor=True,
            description=f'angular rate (rad/s) and specific force (m/s², acceleration minus gravity: +9.81 up at '
                        f'rest) in the sensor frame `imu_{body}`; orientation unset (`orientation_covariance[0] = '
                        f"-1`, REP 145); the white noise's variance on the covariance diagonals")
      for body in ('platform', 'boom', 'arm', 'bucket')),
    *(Topic(f'gnss_{name}', f'~/sensors/gnss/{name}/fix', 'sensor_msgs/msg/NavSatFix', Direction.PUBLISHED,
            sensor=True,
            description=f"the antenna's phase centre (WGS84 latitude, longitude, ellipsoidal height), frame "
                        f'`gnss_{name}`; status 2 (GBAS: RTK fix or float) with the ENU covariance diagonal known, '
                        f'or -1 without a fix (NaN position, covariance unknown)')
      for name in ('antenna1', 'antenna2')),
    Topic('gnss_heading', '~/sensors/gnss/heading', 'sensor_msgs/msg/Imu', Direction.PUBLISHED, sensor=True,
          description="the dual-antenna heading: orientation = yaw about ENU's up of the platform's x axis "
                      '(counter-clockwise from east, REP 103), its variance in `orientation_covariance[8]`, roll '
                      'and pitch not measured (variance 1e6), rate and acceleration unset (`[0] = -1`), as GNSS '
                      'receiver drivers publish a heading; none without a fix'),
    Topic('sensor_chamber_pressures', '~/sensors/chamber_pressures', 'sensor_msgs/msg/JointState',
          Direction.PUBLISHED, depth=100, actuation='hydraulic', sensor=True,
          description='the 8 chamber pressures (Pa, gauge; names as `~/cylinder_pressures`) through 0–400 bar '
                      'transducers'),
    Topic('sensor_pump_pressure', '~/sensors/pump_pressure', 'sensor_msgs/msg/FluidPressure', Direction.PUBLISHED,
          depth=100, actuation='hydraulic', sensor=True, description='the pump pressure (Pa)'),
    Topic('sensor_cylinder_strokes', '~/sensors/cylinder_strokes', 'sensor_msgs/msg/JointState',
          Direction.PUBLISHED, depth=100, actuation='hydraulic', sensor=True,
          description="with `strokes.enabled`: the cylinders' pin-to-pin lengths (m)"),
)

BY_KEY: dict[str, Topic] = {t.key: t for t in TOPICS}


def of_actuation(actuation: str, *, sensors: bool = False) -> tuple[Topic, ...]:
    """The topics a node (or recording) with that actuation has: the common ones and its own; the sensor
    topics only with ``sensors``."""
    return tuple(t for t in TOPICS if t.actuation in (None, actuation) and (sensors or not t.sensor))


#: The sensor topics' keys.
SENSOR_KEYS: tuple[str, ...] = tuple(t.key for t in TOPICS if t.sensor)


def resolve(name: str, *, node_name: str = NODE_NAME, namespace: str = '/') -> str:
    """Return the fully qualified topic name, as ROS 2 resolves it for that node and namespace."""
    ns = '/' + namespace.strip('/') if namespace.strip('/') else ''
    if name.startswith('/'):
        return name
    if name.startswith('~/'):
        return f'{ns}/{node_name}/{name[2:]}'
    return f'{ns}/{name}'
