"""Snapshots as rosbags message objects: the recorder's twin of ``msg_conversions``' rclpy builders.

:class:`MessageFactory` builds, from a :class:`~excavator_dynamics.sim.simulator.Snapshot`, the messages
the node publishes (stamped with the sim time the node gives them); :class:`TfChain` computes the ``/tf``
transforms robot_state_publisher would compute from the URDF. Serialization to CDR is
:mod:`excavator_dynamics.recording.cdr`.
"""
from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from collections.abc import Sequence
from typing import TYPE_CHECKING, Any, NamedTuple

import numpy as np
from rosbags.typesys import Stores, get_typestore

from excavator_dynamics.conventions import CHAMBER_NAMES, CYLINDER_NAMES, JOINT_NAMES

if TYPE_CHECKING:
    from rosbags.typesys.store import Typestore

__all__ = ['SENSOR_MSGTYPES', 'MessageFactory', 'TfChain', 'deserialize', 'sensor_message', 'snapshot_messages',
           'stamp_ns', 'typestore', 'urdf_link_parents']

NS_PER_S = 1_000_000_000
_ZERO36 = np.zeros(36)

_TYPESTORE: Typestore | None = None


def typestore() -> Typestore:
    """Return the shared rosbags typestore (ROS 2 Kilted definitions; has tf2_msgs/msg/TFMessage)."""
    global _TYPESTORE
    if _TYPESTORE is None:
        _TYPESTORE = get_typestore(Stores.ROS2_KILTED)
    return _TYPESTORE



def stamp_ns(time_s: float) -> int:
    """Return ``time_s`` as integer nanoseconds (the stamp of a snapshot taken at that sim time)."""
    return round(time_s * NS_PER_S)


def urdf_link_parents(urdf_xml: str) -> dict[str, str]:
    """Return ``{child_link: parent_link}`` from the joints of a URDF."""
    root = ET.fromstring(urdf_xml)
    out: dict[str, str] = {}
    for joint in root.iter('joint'):
        parent, child = joint.find('parent'), joint.find('child')
        if parent is not None and child is not None:
            out[child.get('link', '')] = parent.get('link', '')
    return out


class TfChain(NamedTuple):
    """The transforms /tf carries, from the URDF: odom -> base_link, then one per URDF joint.

    A revolute / continuous joint named like a model joint turns by that joint angle about its axis (its
    rpy must be zero, as :mod:`excavator_dynamics.dynamics.urdf` writes); any other joint is fixed at its
    origin, turned by its rpy (the sensors' mounts).
    """

    parents: tuple[str, ...]
    children: tuple[str, ...]
    origins_m: np.ndarray           # (k, 3) joint origins in the parent link
    axes: np.ndarray                # (k, 3) unit axes (zero for fixed joints)
    joint_index: np.ndarray         # (k,) int: index into the joint angles, -1 for fixed joints
    fixed_xyzw: np.ndarray | None = None    # (k, 4) the fixed joints' rotations (rpy), identity elsewhere

    @classmethod
    def from_urdf(cls, urdf_xml: str, joint_names: Sequence[str], *, odom_frame: str = 'odom',
                  base_frame: str = 'base_link') -> TfChain:
        parents, children, origins, axes, index = [odom_frame], [base_frame], [np.zeros(3)], [np.zeros(3)], [-1]
        turns = [np.array([0.0, 0.0, 0.0, 1.0])]
        for joint in ET.fromstring(urdf_xml).iter('joint'):
            parent, child, origin = joint.find('parent'), joint.find('child'), joint.find('origin')
            if parent is None or child is None:
                continue
            xyz = np.zeros(3) if origin is None else np.array([float(v) for v in
                                                                 origin.get('xyz', '0 0 0').split()])
            rpy = '0 0 0' if origin is None else origin.get('rpy', '0 0 0')
            name, kind = joint.get('name', ''), joint.get('type', 'fixed')
            moving = kind in ('revolute', 'continuous') and name in joint_names
            if moving and any(float(v) != 0.0 for v in rpy.split()):
                raise ValueError(f'URDF joint {joint.get("name")!r}: rpy must be 0 for /tf (got {rpy!r})')
            turns.append(_rpy_xyzw(*(float(v) for v in rpy.split())))
            axis_el = joint.find('axis')
            axis = np.array([float(v) for v in (axis_el.get('xyz', '1 0 0') if axis_el is not None
                                                else '1 0 0').split()])
            parents.append(parent.get('link', ''))
            children.append(child.get('link', ''))
            origins.append(xyz)
            axes.append(axis / np.linalg.norm(axis) if moving else np.zeros(3))
            index.append(list(joint_names).index(name) if moving else -1)
        return cls(tuple(parents), tuple(children), np.array(origins), np.array(axes),
                   np.array(index, dtype=np.int64), np.array(turns))

    def values(self, joint_positions_rad: np.ndarray, base_position_m: np.ndarray,
               base_orientation_xyzw: np.ndarray) -> np.ndarray:
        """Return (k, 7) rows ``[x, y, z, qx, qy, qz, qw]`` of each transform, parent to child; given (n, ·)
        arrays (n snapshots), (n, k, 7)."""
        q = np.asarray(joint_positions_rad, dtype=float)
        out = np.zeros((*q.shape[:-1], len(self.children), 7))
        out[..., :3] = self.origins_m
        out[..., 6] = 1.0
        if self.fixed_xyzw is not None:
            out[..., :, 3:] = self.fixed_xyzw
        out[..., 0, :3] = base_position_m
        out[..., 0, 3:] = base_orientation_xyzw
        moving = self.joint_index >= 0
        half = 0.5 * q[..., self.joint_index[moving]]
        out[..., moving, 3:6] = self.axes[moving] * np.sin(half)[..., None]
        out[..., moving, 6] = np.cos(half)
        return out



def _rpy_xyzw(roll: float, pitch: float, yaw: float) -> np.ndarray:
    """URDF's rpy (R = Rz(yaw) Ry(pitch) Rx(roll)) as a quaternion (x, y, z, w)."""
    cr, sr = np.cos(0.5 * roll), np.sin(0.5 * roll)
    cp, sp = np.cos(0.5 * pitch), np.sin(0.5 * pitch)
    cy, sy = np.cos(0.5 * yaw), np.sin(0.5 * yaw)
    return np.array([sr * cp * cy - cr * sp * sy, cr * sp * cy + sr * cp * sy, cr * cp * sy - sr * sp * cy,
                     cr * cp * cy + sr * sp * sy])


class MessageFactory:
    """Snapshot -> rosbags message objects (the rosbags twin of msg_conversions' rclpy builders)."""

    def __init__(self, ts: Typestore, joint_names: Sequence[str], cylinder_names: Sequence[str]) -> None:
        t = ts.types
        self.ts = ts
        self.Time = t['builtin_interfaces/msg/Time']
        self.Header = t['std_msgs/msg/Header']
        self.JointState = t['sensor_msgs/msg/JointState']
        self.Odometry = t['nav_msgs/msg/Odometry']
        self.PoseWC = t['geometry_msgs/msg/PoseWithCovariance']
        self.TwistWC = t['geometry_msgs/msg/TwistWithCovariance']
        self.Pose = t['geometry_msgs/msg/Pose']
        self.Twist = t['geometry_msgs/msg/Twist']
        self.Point = t['geometry_msgs/msg/Point']
        self.Quaternion = t['geometry_msgs/msg/Quaternion']
        self.Vector3 = t['geometry_msgs/msg/Vector3']
        self.Wrench = t['geometry_msgs/msg/Wrench']
        self.WrenchStamped = t['geometry_msgs/msg/WrenchStamped']
        self.PoseStamped = t['geometry_msgs/msg/PoseStamped']
        self.Float64 = t['std_msgs/msg/Float64']
        self.String = t['std_msgs/msg/String']
        self.Float64MultiArray = t['std_msgs/msg/Float64MultiArray']
        self.Clock = t['rosgraph_msgs/msg/Clock']
        self.TFMessage = t['tf2_msgs/msg/TFMessage']
        self.TransformStamped = t['geometry_msgs/msg/TransformStamped']
        self.Transform = t['geometry_msgs/msg/Transform']
        self.PointCloud2 = t['sensor_msgs/msg/PointCloud2']
        self.PointField = t['sensor_msgs/msg/PointField']
        self.joint_names = list(joint_names)
        self.cylinder_names = list(cylinder_names)

    def stamp(self, t_ns: int) -> Any:
        sec, nsec = divmod(t_ns, NS_PER_S)
        return self.Time(sec=sec, nanosec=nsec)

    def header(self, t_ns: int, frame_id: str) -> Any:
        return self.Header(stamp=self.stamp(t_ns), frame_id=frame_id)

    def vec(self, v: Sequence[float]) -> Any:
        return self.Vector3(x=float(v[0]), y=float(v[1]), z=float(v[2]))

    def quat(self, q: Sequence[float]) -> Any:
        return self.Quaternion(x=float(q[0]), y=float(q[1]), z=float(q[2]), w=float(q[3]))

    def pose(self, p: Sequence[float], q: Sequence[float]) -> Any:
        return self.Pose(position=self.Point(x=float(p[0]), y=float(p[1]), z=float(p[2])),
                         orientation=self.quat(q))

    def joint_state(self, t_ns: int, names: list[str], pos: np.ndarray, vel: np.ndarray,
                    eff: np.ndarray) -> Any:
        return self.JointState(header=self.header(t_ns, ''), name=names,
                               position=np.array(pos, dtype=np.float64),
                               velocity=np.array(vel, dtype=np.float64),
                               effort=np.array(eff, dtype=np.float64))

    def hydraulic(self, snap: Any, t_ns: int) -> dict[str, Any]:
        """Return ``{topic key: message}`` of the hydraulic circuit's topics for ``snap``."""
        none = np.zeros(0)
        return {'cylinder_pressures': self.joint_state(t_ns, list(CHAMBER_NAMES),
                                                       np.ravel(snap.chamber_pressures_pa), none, none),
                'pump_pressure': self.Float64(data=float(snap.pump_pressure_pa)),
                'pump_flow': self.Float64(data=float(snap.pump_flow_m3_s))}

    SNAPSHOT_KEYS = ('clock', 'joint_states', 'cylinder_states', 'base_odom', 'bucket_tip_wrench',
                     'bucket_tip_pose', 'payload_mass', 'cutting_depth')

    def snapshot(self, snap: Any, t_ns: int) -> dict[str, Any]:
        """Return ``{topic key: message}`` for everything the node publishes for ``snap``."""
        odom = self.Odometry(
            header=self.header(t_ns, 'odom'), child_frame_id='base_link',
            pose=self.PoseWC(pose=self.pose(snap.base_position_m, snap.base_orientation_xyzw),
                             covariance=_ZERO36.copy()),
            twist=self.TwistWC(twist=self.Twist(linear=self.vec(snap.base_linear_velocity_m_s),
                                                angular=self.vec(snap.base_angular_velocity_rad_s)),
                               covariance=_ZERO36.copy()))
        return {
            'clock': self.Clock(clock=self.stamp(t_ns)),
            'joint_states': self.joint_state(t_ns, self.joint_names, snap.joint_positions_rad,
                                             snap.joint_velocities_rad_s, snap.joint_efforts),
            'cylinder_states': self.joint_state(t_ns, self.cylinder_names, snap.cylinder_lengths_m,
                                                snap.cylinder_velocities_m_s, snap.cylinder_forces_n),
            'base_odom': odom,
            'bucket_tip_wrench': self.WrenchStamped(
                header=self.header(t_ns, 'bucket_tip'),
                wrench=self.Wrench(force=self.vec(snap.tip_force_bucket_n), torque=self.vec((0, 0, 0)))),
            'bucket_tip_pose': self.PoseStamped(
                header=self.header(t_ns, 'odom'),
                pose=self.pose(snap.tip_position_m, snap.tip_orientation_xyzw)),
            'payload_mass': self.Float64(data=float(snap.payload_mass_kg)),
            'cutting_depth': self.Float64(data=float(snap.cutting_depth_m)),
        }

    def tf(self, t_ns: int, chain: TfChain, values: np.ndarray) -> Any:
        """Return a TFMessage of ``chain`` with rows ``values`` (k, 7) from :meth:`TfChain.values`."""
        return self.TFMessage(transforms=[
            self.TransformStamped(
                header=self.Header(stamp=self.stamp(t_ns), frame_id=parent), child_frame_id=child,
                transform=self.Transform(translation=self.vec(row[:3]), rotation=self.quat(row[3:])))
            for parent, child, row in zip(chain.parents, chain.children, values, strict=True)])

    def terrain(self, t_ns: int, points_m: np.ndarray, frame_id: str = 'odom') -> Any:
        """Return a PointCloud2 (x, y, z float32) of terrain surface points in ``frame_id`` (m)."""
        pts = np.ascontiguousarray(points_m, dtype=np.float32).reshape(-1, 3)
        fields = [self.PointField(name=n, offset=4 * i, datatype=7, count=1)  # 7 = FLOAT32
                  for i, n in enumerate('xyz')]
        return self.PointCloud2(
            header=self.header(t_ns, frame_id), height=1, width=len(pts), fields=fields,
            is_bigendian=False, point_step=12, row_step=12 * len(pts),
            data=np.frombuffer(pts.tobytes(), dtype=np.uint8), is_dense=True)


def snapshot_messages(snapshot: Any, *, joint_names: Sequence[str] = JOINT_NAMES,
                      cylinder_names: Sequence[str] = CYLINDER_NAMES) -> dict[str, Any]:
    """Return ``{topic key: rosbags message}`` for a Snapshot (what the recorder writes, without /tf)."""
    factory = MessageFactory(typestore(), joint_names, cylinder_names)
    return factory.snapshot(snapshot, stamp_ns(snapshot.time_s))


def deserialize(ts: Any, data: bytes | memoryview, msgtype: str) -> Any:
    """rosbags' ``deserialize_cdr``, tolerating trailing bytes after the message.

    ``rclpy.serialization.serialize_message`` (and so a raw subscription's bytes) can end a message with an
    empty sequence in 8 uninitialised bytes, which rosbags rejects as a size mismatch; the fields decode
    the same without them.
    """
    try:
        return ts.deserialize_cdr(data, msgtype)
    except Exception as exc:
        if 'size mismatch' not in str(exc):
            raise
        msgdef = ts.get_msgdef(msgtype)
        func = msgdef.deserialize_cdr_le if bytes(data[1:2]) == b'\x01' else msgdef.deserialize_cdr_be
        return func(memoryview(data)[4:], 0, msgdef.cls, ts)[0]


#: sensor_msgs/NavSatStatus.SERVICE_GPS | SERVICE_GALILEO, NavSatFix.COVARIANCE_TYPE_DIAGONAL_KNOWN, _UNKNOWN
_GNSS_SERVICE, _COVARIANCE_DIAGONAL_KNOWN, _COVARIANCE_UNKNOWN = 1 | 8, 2, 0
#: the heading's roll and pitch variance (not measured), as msg_conversions.sensors has it
UNMEASURED_VARIANCE = 1.0e6

#: the message type of each sensor sample kind (excavator_dynamics.sensors, by its class's name)
SENSOR_MSGTYPES = {'ImuSample': 'sensor_msgs/msg/Imu', 'HeadingSample': 'sensor_msgs/msg/Imu',
                   'FixSample': 'sensor_msgs/msg/NavSatFix', 'ArraySample': 'sensor_msgs/msg/JointState',
                   'PressureSample': 'sensor_msgs/msg/FluidPressure'}


def sensor_message(ts: Typestore, sample: Any) -> Any:
    """A sensor sample (excavator_dynamics.sensors: ImuSample, FixSample, HeadingSample, ArraySample,
    PressureSample; read by their fields) as a rosbags message: the twin of msg_conversions.sensors'
    rclpy builders, field for field (what :class:`~excavator_dynamics.recording.cdr.SensorEncoder` learns its
    templates from)."""
    t = ts.types
    kind = type(sample).__name__
    sec, nsec = divmod(int(sample.stamp_ns), NS_PER_S)
    header = t['std_msgs/msg/Header'](stamp=t['builtin_interfaces/msg/Time'](sec=sec, nanosec=nsec),
                                      frame_id=getattr(sample, 'frame_id', ''))
    vec, quat = t['geometry_msgs/msg/Vector3'], t['geometry_msgs/msg/Quaternion']

    def f8(values: Sequence[float]) -> np.ndarray:
        return np.array([float(v) for v in values], dtype=np.float64)

    def diag(v: float) -> np.ndarray:
        return f8([v, 0, 0, 0, v, 0, 0, 0, v])

    unset = f8([-1, 0, 0, 0, 0, 0, 0, 0, 0])
    if kind == 'ImuSample':
        w, f = (np.asarray(x, dtype=float).tolist() for x in (sample.angular_velocity_rad_s,
                                                              sample.linear_acceleration_m_s2))
        return t['sensor_msgs/msg/Imu'](
            header=header, orientation=quat(x=0.0, y=0.0, z=0.0, w=0.0), orientation_covariance=unset,
            angular_velocity=vec(x=w[0], y=w[1], z=w[2]),
            angular_velocity_covariance=diag(float(sample.gyro_variance)),
            linear_acceleration=vec(x=f[0], y=f[1], z=f[2]),
            linear_acceleration_covariance=diag(float(sample.accel_variance)))
    if kind == 'HeadingSample':
        half = 0.5 * float(sample.yaw_rad)
        return t['sensor_msgs/msg/Imu'](
            header=header, orientation=quat(x=0.0, y=0.0, z=math.sin(half), w=math.cos(half)),
            orientation_covariance=f8([UNMEASURED_VARIANCE, 0, 0, 0, UNMEASURED_VARIANCE, 0, 0, 0,
                                       float(sample.variance_rad2)]),
            angular_velocity=vec(x=0.0, y=0.0, z=0.0), angular_velocity_covariance=unset.copy(),
            linear_acceleration=vec(x=0.0, y=0.0, z=0.0), linear_acceleration_covariance=unset.copy())
    if kind == 'FixSample':
        known = sample.status >= 0
        var = sample.variance_enu_m2
        return t['sensor_msgs/msg/NavSatFix'](
            header=header, status=t['sensor_msgs/msg/NavSatStatus'](status=int(sample.status),
                                                                      service=_GNSS_SERVICE),
            latitude=float(sample.latitude_deg), longitude=float(sample.longitude_deg),
            altitude=float(sample.altitude_m),
            position_covariance=(f8([var[0], 0, 0, 0, var[1], 0, 0, 0, var[2]]) if known else np.zeros(9)),
            position_covariance_type=_COVARIANCE_DIAGONAL_KNOWN if known else _COVARIANCE_UNKNOWN)
    if kind == 'ArraySample':
        return t['sensor_msgs/msg/JointState'](header=header, name=list(sample.names), position=f8(sample.values),
                                               velocity=np.zeros(0), effort=np.zeros(0))
    if kind == 'PressureSample':
        return t['sensor_msgs/msg/FluidPressure'](header=header, fluid_pressure=float(sample.pressure_pa),
                                                  variance=float(sample.variance_pa2))
    raise TypeError(f'unknown sensor sample {kind}')
