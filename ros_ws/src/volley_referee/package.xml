<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>volley_referee</name>
  <version>0.1.0</version>
  <description>The referee of the volley cell: contacts from the ground truth, the rally rules, the hit reports and the audit of the commanded torques against the planner's certified bounds; referee node.</description>
  <maintainer email="volley@example.org">Volley cell maintainers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>volley_description</exec_depend>
  <exec_depend>volley_common</exec_depend>
  <exec_depend>rclpy</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>nav_msgs</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>trajectory_msgs</exec_depend>

  <test_depend>python3-pytest</test_depend>
  <test_depend>volley_sim</test_depend>
  <test_depend>volley_planner</test_depend>
  <test_depend>volley_perception</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
