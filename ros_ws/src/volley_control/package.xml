<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>volley_control</name>
  <version>0.1.0</version>
  <description>The 1 kHz computed-torque + PD controller of the volley cell (ct_pd_controller).</description>
  <maintainer email="volley@example.org">Volley cell maintainers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>trajectory_msgs</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>volley_description</exec_depend>
  <exec_depend>volley_common</exec_depend>

  <exec_depend>pinocchio</exec_depend>
  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
