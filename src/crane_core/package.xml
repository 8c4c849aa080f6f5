<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>crane_core</name>
  <version>0.1.0</version>
  <description>
    The overhead crane of the energy- and swing-optimal MPC paper, without ROS: nonlinear
    plant with friction and disturbances, linear prediction model, metrics and the batch
    closed-loop simulator.
  </description>
  <maintainer email="maintainers@users.noreply.overheadcrane.example">Crane maintainers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-pydantic</exec_depend>
  <exec_depend>python3-scipy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <!-- PyPI only (rosdep has no key, nor a -pip one; pinned in requirements.txt): osqp daqp -->

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
