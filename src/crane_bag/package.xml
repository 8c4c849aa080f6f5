<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>crane_bag</name>
  <version>0.1.0</version>
  <description>
    rosbag2-compatible bags (metadata.yaml version 9 and MCAP files with the ros2 profile)
    without rclpy: write, split, read, describe and recover after a crash.
  </description>
  <maintainer email="maintainers@users.noreply.overheadcrane.example">Crane maintainers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>ament_index_python</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <!-- PyPI only (rosdep has no key, nor a -pip one; pinned in requirements.txt): mcap zstandard lz4 -->

  <test_depend>python3-numpy</test_depend>
  <test_depend>python3-pytest</test_depend>
  <!-- PyPI only, for the tests (no rosdep key; pinned in requirements.txt): rosbags -->

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
