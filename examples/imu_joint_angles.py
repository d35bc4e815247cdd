"""An example estimator, ROS-free: the boom, arm and bucket joint angles from the link IMUs by a
complementary filter, over the paper's digging cycle (Section 5, 3 s), against the ground truth.

    python examples/imu_joint_angles.py            # prints the RMS and the largest error per joint

Each link IMU sits on its link with the link frame's axes (rpy 0). The boom, arm and bucket all pitch about
axes parallel to the link frames' y (REP 103, left), and the slew adds nothing to a link's y rate, so a link's
pitch theta (about +y) has the gyro's y rate as its derivative, and the accelerometer's specific force gives
it where the link's own acceleration is small against gravity: f = R_y(theta)^T (0, 0, g), theta =
atan2(-f_x, f_z). The filter blends the two: theta <- a (theta + w_y dt) + (1 - a) theta_acc, a = T / (T + dt).
The gyros' biases
(the ADIS16470 class's turn-on bias is about 0.2 deg/s here) are their mean y rates over the REST_S at rest
before the cycle. The joints' axes in the URDF (boom -y, arm +y, bucket -y) give q2 = -theta_boom (the
platform is level on the rigid foundation), q3 = theta_arm - theta_boom, q4 = theta_arm - theta_bucket.
"""
from __future__ import annotations

import numpy as np

from excavator_dynamics import load_model
from excavator_dynamics.sensors import SensorInputs, SensorSuite, parse_sensors
from excavator_dynamics.sim import paper

RATE_HZ = 100.0
TIME_CONSTANT_S = 5.0          # the complementary filter's: gyro below it, accelerometer above
REST_S = 2.0                   # at rest in the start pose before the cycle: the filter settles on gravity


def estimate(seed: int = 0, *, noise: bool = True, time_constant_s: float = TIME_CONSTANT_S
             ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(time (n,), estimated q2..q4 (n, 3), true q2..q4 (n, 3)) over the paper's 3 s cycle at the IMU rate
    (after REST_S at rest in the start pose: the cycle starts with the bucket already accelerating)."""
    model = load_model()
    cfg = parse_sensors({'seed': seed, 'gnss': {'enabled': False},
                         'imu': {'noise': noise, 'rate_hz': RATE_HZ, 'latency_s': 0.0,
                                 'mounts': {'platform': {'enabled': False}}}}, model=model)
    suite = SensorSuite(cfg, model, physics_rate_hz=RATE_HZ)
    dt = 1.0 / RATE_HZ
    a = time_constant_s / (time_constant_s + dt)
    times = np.arange(-REST_S, 3.0 + 1e-9, dt)
    theta = None
    rest_rates: list[np.ndarray] = []
    bias = np.zeros(3)
    est, true = [], []
    for step, t in enumerate(times):
        q, qd, qdd = paper.trajectory(max(t, 0.0))
        if t < 0.0:
            qd, qdd = np.zeros(4), np.zeros(4)
        suite.record(step, SensorInputs(q, qd, qdd))
        samples = {s.key: s for group in suite.release(suite.stamp_ns(step)) for s in group}
        f = np.array([samples[k].linear_acceleration_m_s2 for k in ('imu_boom', 'imu_arm', 'imu_bucket')])
        w = np.array([samples[k].angular_velocity_rad_s[1] for k in ('imu_boom', 'imu_arm', 'imu_bucket')])
        from_acc = np.arctan2(-f[:, 0], f[:, 2])
        if t < 0.0:                 # at rest: the gyros' y rates are their biases
            rest_rates.append(w)
            bias = np.mean(rest_rates, axis=0)
        theta = from_acc if theta is None else a * (theta + (w - bias) * dt) + (1.0 - a) * from_acc
        boom, arm, bucket = theta
        est.append([-boom, arm - boom, arm - bucket])
        true.append(q[1:4])
    cycle = times >= 0.0
    return times[cycle], np.array(est)[cycle], np.array(true)[cycle]


def main() -> None:
    t, est, true = estimate()
    err = est - true
    for j, name in enumerate(('boom', 'arm', 'bucket')):
        print(f'{name:>6}: RMS error {np.degrees(np.sqrt(np.mean(err[:, j] ** 2))):.3f} deg, largest '
              f'{np.degrees(np.max(np.abs(err[:, j]))):.3f} deg')
    _, ideal, true = estimate(noise=False, time_constant_s=1e-9)
    print(f'accelerometer alone, no noise (the links\' own accelerations): largest error '
          f'{np.degrees(np.max(np.abs(ideal - true))):.3f} deg')


if __name__ == '__main__':
    main()
