"""The sensors' samples (excavator_dynamics.sensors: ImuSample, FixSample, HeadingSample, ArraySample,
PressureSample; read by their fields, not imported) as ROS messages.

- IMU: ``sensor_msgs/Imu`` with the orientation unset (``orientation_covariance[0] = -1``, REP 145), the
  angular rate and the specific force in the sensor's frame, their white-noise variances on the diagonals.
- GNSS antenna: ``sensor_msgs/NavSatFix``, covariance diagonal (ENU, m^2) known; without a fix status -1,
  NaN position, covariance type unknown.
- Dual-antenna heading: ``sensor_msgs/Imu`` with only the orientation (yaw about ENU's up, counter-clockwise
  from east; roll and pitch not measured: variance 1e6), rate and acceleration unset (``[0] = -1``), as
  GNSS receiver drivers publish a heading.
- Pressures, strokes: ``sensor_msgs/JointState`` positions; the pump: ``sensor_msgs/FluidPressure`` (Pa).
"""
from __future__ import annotations

import math
from typing import Any

from sensor_msgs.msg import FluidPressure, Imu, JointState, NavSatFix, NavSatStatus

from msg_conversions.stamps import stamp_from_ns

UNMEASURED_VARIANCE = 1.0e6


def _diag(v: float) -> list[float]:
    return [v, 0.0, 0.0, 0.0, v, 0.0, 0.0, 0.0, v]


def _unset() -> list[float]:
    return [-1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]


def imu_msg(sample: Any, msg: Imu | None = None) -> Imu:
    """The IMU sample's message; ``msg``: one made by an earlier call for the same IMU, filled in place (its
    frame, unset orientation and covariances are that IMU's: only the stamp and the values change)."""
    if msg is None:
        msg = Imu()
        msg.header.frame_id = sample.frame_id
        msg.orientation.w = 0.0
        msg.orientation_covariance = _unset()
        msg.angular_velocity_covariance = _diag(float(sample.gyro_variance))
        msg.linear_acceleration_covariance = _diag(float(sample.accel_variance))
    stamp_from_ns(sample.stamp_ns, msg=msg.header.stamp)
    w, f = sample.angular_velocity_rad_s.tolist(), sample.linear_acceleration_m_s2.tolist()
    av, la = msg.angular_velocity, msg.linear_acceleration
    av.x, av.y, av.z = w
    la.x, la.y, la.z = f
    return msg


def nav_sat_fix_msg(sample: Any) -> NavSatFix:
    msg = NavSatFix()
    stamp_from_ns(sample.stamp_ns, msg=msg.header.stamp)
    msg.header.frame_id = sample.frame_id
    msg.status.status = int(sample.status)
    msg.status.service = NavSatStatus.SERVICE_GPS | NavSatStatus.SERVICE_GALILEO
    msg.latitude, msg.longitude, msg.altitude = (float(sample.latitude_deg), float(sample.longitude_deg),
                                                 float(sample.altitude_m))
    var = sample.variance_enu_m2
    if sample.status >= 0:
        msg.position_covariance = [float(var[0]), 0.0, 0.0, 0.0, float(var[1]), 0.0, 0.0, 0.0, float(var[2])]
        msg.position_covariance_type = NavSatFix.COVARIANCE_TYPE_DIAGONAL_KNOWN
    else:
        msg.position_covariance_type = NavSatFix.COVARIANCE_TYPE_UNKNOWN
    return msg


def heading_msg(sample: Any) -> Imu:
    msg = Imu()
    stamp_from_ns(sample.stamp_ns, msg=msg.header.stamp)
    msg.header.frame_id = sample.frame_id
    half = 0.5 * float(sample.yaw_rad)
    msg.orientation.z, msg.orientation.w = math.sin(half), math.cos(half)
    msg.orientation_covariance = [UNMEASURED_VARIANCE, 0.0, 0.0, 0.0, UNMEASURED_VARIANCE, 0.0, 0.0, 0.0,
                                  float(sample.variance_rad2)]
    msg.angular_velocity_covariance = _unset()
    msg.linear_acceleration_covariance = _unset()
    return msg


def array_msg(sample: Any) -> JointState:
    msg = JointState()
    stamp_from_ns(sample.stamp_ns, msg=msg.header.stamp)
    msg.name = list(sample.names)
    msg.position = [float(v) for v in sample.values]
    return msg


def fluid_pressure_msg(sample: Any) -> FluidPressure:
    msg = FluidPressure()
    stamp_from_ns(sample.stamp_ns, msg=msg.header.stamp)
    msg.header.frame_id = sample.frame_id
    msg.fluid_pressure = float(sample.pressure_pa)
    msg.variance = float(sample.variance_pa2)
    return msg


_BUILDERS = {'ImuSample': imu_msg, 'FixSample': nav_sat_fix_msg, 'HeadingSample': heading_msg,
             'ArraySample': array_msg, 'PressureSample': fluid_pressure_msg}


def sensor_msg(sample: Any, reuse: dict[str, Any] | None = None) -> Any:
    """The message of any sensor sample (by its type's name). ``reuse``: the IMUs' messages by topic key, kept
    and filled in place from the second sample on (what a publisher that serializes at once may do)."""
    if reuse is None or type(sample).__name__ != 'ImuSample':
        return _BUILDERS[type(sample).__name__](sample)
    msg = reuse[sample.key] = imu_msg(sample, reuse.get(sample.key))
    return msg
