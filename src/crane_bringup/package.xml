<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>crane_bringup</name>
  <version>0.1.0</version>
  <description>
    The command line of the crane stack: batch simulation of the core and, later, the
    orchestration of the node graph.
  </description>
  <maintainer email="maintainers@users.noreply.overheadcrane.example">Crane maintainers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>crane_bag</exec_depend>
  <exec_depend>crane_core</exec_depend>
  <exec_depend>crane_interfaces</exec_depend>
  <exec_depend>crane_ros</exec_depend>

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
