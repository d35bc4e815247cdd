# Parameters of the excavator_sim node, at their defaults: a parameter file to start from.
#   excavator_sim --ros-args --params-file config/excavator_sim.yaml
# Installed under share/excavator_dynamics/config/ (colcon and pip alike). What each one means, its range
# and whether it can change at run time: docs/node.md (generated from the node's own table,
# excavator_dynamics/ros/parameter_table.py), or `ros2 param describe /excavator_sim <name>`.
/**/excavator_sim:
  ros__parameters:
    model_file: ""
    machine: "paper"
    foundation: "rigid"
    soil_foundation: "winkler"
    soil_resistance: "fee"
    actuation: "force"
    soil_file: ""
    record_path: ""
    physics_rate_hz: 1000.0
    publish_rate_hz: 250.0
    real_time_factor: 1.0
    start_paused: false
    initial_joint_positions: [.nan, .nan, .nan, .nan]
    cylinder_force_limits_n: [1000000.0, 1000000.0, 1000000.0]
    slew_torque_limit_nm: 500000.0
    command_timeout_s: 0.5
    command_timeout_policy: "hold"
    hold_frequency_hz: 2.0
    hold_damping_ratio: 1.0
    divergence_speed_limit: 50.0
    divergence_policy: "reset"
    terrain_period_s: 1.0
    terrain_stride: 4
    odom_frame_id: "odom"
    base_frame_id: "base_link"
    tip_frame_id: "bucket_tip"
    sensors: false
    sensors_file: ""
    gnss_fix_status: "fix"
    clock_topic: "/clock"
