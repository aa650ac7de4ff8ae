<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>kideepc_ros</name>
  <version>0.3.7</version>
  <description>Kinematics-Informed Data-Enabled Predictive Control (KiDeePC) for mobile robots:
    a CasADi controller node, a simulated UGV, MCAP recording and analysis, with conventional
    DeePC and model-based NMPC for comparison.</description>
  <maintainer email="maintainers@users.noreply.github.com">kideepc_ros maintainers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>nav_msgs</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>builtin_interfaces</exec_depend>
  <exec_depend>rmw_fastrtps_cpp</exec_depend>
  <exec_depend>ament_index_python</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>
  <exec_depend>python3-tqdm</exec_depend>
  <!-- Not packaged by rosdep on Jazzy: installed with pip (see README). -->
  <!-- casadi, numba, mujoco, mcap, mcap-ros2-support, rosbags -->

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
