<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>synchro_ros</name>
  <version>0.1.0</version>
  <description>Digital twin of a gearbox synchronizer: a ROS 2 node, an offline simulator, MCAP recording and replay.</description>
  <maintainer email="synchro_ros@example.com">synchro_ros maintainers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>std_srvs</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <exec_depend>lifecycle_msgs</exec_depend>
  <!-- launch/synchro_twin.launch.py only (ros2 launch); not on PyPI, not needed otherwise. -->
  <exec_depend>launch</exec_depend>
  <exec_depend>launch_ros</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>builtin_interfaces</exec_depend>
  <exec_depend>ament_index_python</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-numba</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <!-- mcap (session files, with zstandard and lz4 for chunk compression) has no rosdep
       key: pip install mcap (requirements.txt). -->
  <exec_depend>python3-zstandard</exec_depend>
  <exec_depend>python3-lz4</exec_depend>

  <test_depend>ament_flake8</test_depend>
  <test_depend>ament_pep257</test_depend>
  <test_depend>python3-pytest</test_depend>
  <!-- synchro_fit's least squares; benchmarks/ compare the model with scipy's solve_ivp. -->
  <exec_depend>python3-scipy</exec_depend>
  <test_depend>python3-matplotlib</test_depend>
  <!-- The independent readers rosbags and mcap-ros2-support, and pytest-timeout, have no
       rosdep keys: pip install -r requirements-dev.txt. -->

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
