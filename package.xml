<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>excavator_dynamics</name>
  <version>0.1.0</version>
  <description>Hydraulic excavator simulator: Kane's equations of Salinic, Boskovic and Nikolic (2014) with
    hydraulic-cylinder forces, a deformable soil foundation and digging resistance, as a rclpy node that
    records its runs to MCAP.</description>
  <maintainer email="excavator-dynamics@users.noreply.github.com">excavator_dynamics developers</maintainer>
  <license>Apache-2.0</license>

  <!-- ROS packages: from the distribution in a colcon workspace (or the ros-* wheels of the ros / jazzy
       extras on a pip install). tf2_msgs is optional at run time: without it the node publishes no /tf. -->
  <exec_depend>rclpy</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>builtin_interfaces</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>nav_msgs</exec_depend>
  <exec_depend>std_srvs</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <exec_depend>trajectory_msgs</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>tf2_msgs</exec_depend>
  <exec_depend>launch</exec_depend>
  <exec_depend>launch_ros</exec_depend>
  <!-- launch/excavator_sim.launch.py starts RViz with rviz/excavator.rviz -->
  <exec_depend>rviz2</exec_depend>
  <!-- Python packages: rosdep keys of rosdistro's rosdep/python.yaml. mcap comes with mcap-ros2-support.
       Not in rosdep (install with pip for a colcon workspace, docs/install.md): foxglove-sdk (the view
       extra). -->
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-scipy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>python3-numba</exec_depend>
  <exec_depend>python3-rosbags-pip</exec_depend>
  <exec_depend>mcap-ros2-support</exec_depend>

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
