<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>volley_planner</name>
  <version>0.1.0</version>
  <description>Pure numpy planning library of the volley cell (spline deformation, feasibility bounds, dynamics, motion database) and its nodes.</description>
  <maintainer email="volley@example.org">Volley cell maintainers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-scipy</exec_depend>
  <exec_depend>volley_description</exec_depend>
  <exec_depend>volley_common</exec_depend>
  <exec_depend>volley_perception</exec_depend>
  <exec_depend>rclpy</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>nav_msgs</exec_depend>
  <exec_depend>trajectory_msgs</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <!-- build_motion_database only: CasADi (with IPOPT) from PyPI, pinned in requirements.txt -->

  <test_depend>python3-pytest</test_depend>
  <test_depend>python3-hypothesis</test_depend>
  <test_depend>pinocchio</test_depend>
  <test_depend>volley_control</test_depend>
  <test_depend>python3-matplotlib</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
