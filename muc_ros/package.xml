<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>muc_ros</name>
  <version>0.1.0</version>
  <description>
    Expressive 3D human body (SMPL-X) from several uncalibrated cameras: per-camera single-view
    encoders fused by the MUC joint and surface reweighting networks (AAAI 2025).
  </description>
  <maintainer email="muc-ros@example.org">muc_ros developers</maintainer>
  <license>Apache-2.0</license>

  <!-- ROS packages the code imports (rosdep keys = package names) -->
  <depend>rclpy</depend>
  <exec_depend>ament_index_python</exec_depend>
  <depend>rcl_interfaces</depend>
  <depend>builtin_interfaces</depend>
  <depend>std_msgs</depend>
  <depend>sensor_msgs</depend>
  <depend>geometry_msgs</depend>
  <depend>visualization_msgs</depend>
  <depend>diagnostic_msgs</depend>
  <depend>rosgraph_msgs</depend>
  <depend>tf2_msgs</depend>
  <depend>hri_msgs</depend>
  <depend>muc_msgs</depend>
  <!-- launch/muc.launch.py -->
  <exec_depend>launch</exec_depend>
  <exec_depend>launch_ros</exec_depend>

  <!-- Python libraries (keys from rosdistro's rosdep/python.yaml; exact versions in requirements/*.txt).
       mcap has no rosdep key: mcap-ros2-support's pip rule brings it; zstandard comes with mcap. -->
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>python3-torch</exec_depend>
  <exec_depend>python3-opencv</exec_depend>
  <exec_depend>python3-tqdm</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>
  <exec_depend>python3-pil</exec_depend>
  <exec_depend>python3-rosbags-pip</exec_depend>
  <exec_depend>mcap-ros2-support</exec_depend>
  <!-- optional: MediaPipe for the landmarks encoder backend, installed only with MUC_ROS_LANDMARKS=1
       (MUC_ROS_LANDMARKS=1 rosdep install ..., see the README); everything else runs without it -->
  <exec_depend condition="$MUC_ROS_LANDMARKS == 1">python3-mediapipe-pip</exec_depend>

  <test_depend>python3-pytest</test_depend>
  <test_depend>python3-pytest-timeout</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
