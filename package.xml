<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>pneumatic_twins</name>
  <version>0.1.0</version>
  <description>Digital twins of two pneumatic systems as ROS 2 nodes: the Aeromovel people mover
    (Porto Alegre test line) and a jet-engine compressor anti-stall valve system; rosbag2 MCAP
    recording, and an embedded runtime (pneumatic-twins run) for machines without ROS 2.</description>
  <maintainer email="pneumatic-twins@example.org">pneumatic_twins developers</maintainer>
  <license>Apache-2.0</license>

  <!-- ROS 2 packages used by the rclpy backend, the messages and the launch files -->
  <exec_depend>rclpy</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <exec_depend>builtin_interfaces</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>launch</exec_depend>
  <exec_depend>launch_ros</exec_depend>
  <exec_depend>ament_index_python</exec_depend>

  <!-- Python libraries, by their rosdep keys (ros/rosdistro rosdep/python.yaml) -->
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-scipy</exec_depend>
  <exec_depend>python3-numba</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>
  <!-- the synoptic page's server (twin_runtime.views; the Foxglove view's foxglove-sdk is a pip
       extra, `views`, with no rosdep key) -->
  <exec_depend>python3-websockets</exec_depend>
  <!-- pip-installed keys: mcap-ros2-support pulls in the mcap writer library (no key of its own) -->
  <exec_depend>mcap-ros2-support</exec_depend>
  <exec_depend>python-control-pip</exec_depend>

  <test_depend>python3-pytest</test_depend>
  <test_depend>python3-catkin-pkg</test_depend>
  <test_depend>python3-rosbags-pip</test_depend>
  <test_depend>python3-hypothesis</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
