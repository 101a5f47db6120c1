<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>volley_bringup</name>
  <version>0.1.0</version>
  <description>Cell orchestration: the volley command, parameter YAML and launch file of the volley cell.</description>
  <maintainer email="volley@example.org">Volley cell maintainers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>volley_description</exec_depend>
  <exec_depend>volley_sim</exec_depend>

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
