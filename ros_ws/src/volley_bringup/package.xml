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
  <exec_depend>volley_common</exec_depend>
  <exec_depend>volley_sim</exec_depend>
  <exec_depend>volley_referee</exec_depend>
  <!-- bag_recorder / bag_player (issue #6) -->
  <exec_depend>ament_index_python</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>visualization_msgs</exec_depend>
  <exec_depend>nav_msgs</exec_depend>
  <exec_depend>trajectory_msgs</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>builtin_interfaces</exec_depend>
  <exec_depend>volley_planner</exec_depend>
  <exec_depend>volley_control</exec_depend>
  <exec_depend>volley_perception</exec_depend>
  <!-- pip: rosbags, mcap, zstandard, matplotlib, imageio-ffmpeg, pillow (requirements.txt) -->
  <!-- rosbags==0.11.9 and mcap==1.6.0 come from pip (requirements.txt); rosdep has no key for them -->

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
