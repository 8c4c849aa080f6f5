<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>crane_bringup</name>
  <version>0.1.0</version>
  <description>
    The command line of the crane stack: the node graph's orchestration, the service, batch
    simulation, reproduction, benchmarks, bag tools, replay and reports.
  </description>
  <maintainer email="maintainers@users.noreply.overheadcrane.example">Crane maintainers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>crane_bag</exec_depend>
  <exec_depend>crane_core</exec_depend>
  <exec_depend>crane_interfaces</exec_depend>
  <exec_depend>crane_ros</exec_depend>
  <exec_depend>rclpy</exec_depend>
  <exec_depend>ament_index_python</exec_depend>
  <exec_depend>builtin_interfaces</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>trajectory_msgs</exec_depend>
  <exec_depend>python3-hypothesis</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-pydantic</exec_depend>
  <exec_depend>python3-scipy</exec_depend>
  <exec_depend>python3-tqdm</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <!-- PyPI only (rosdep has no key, nor a -pip one; pinned in requirements.txt): osqp clarabel -->
  <!-- PyPI only (no rosdep key found; Debian's python3-distributed lags; pinned in requirements.txt): distributed -->

  <test_depend>python3-pytest</test_depend>
  <!-- PyPI only, for the tests (no rosdep key; pinned in requirements.txt): rosbags -->

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
