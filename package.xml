<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>motion_synth_node</name>
  <version>0.1.0</version>
  <description>Real-time human motion synthesis for ROS 2 with an Attention WGAN-GP (Malek-Podjaski and Deligianni, SSCI 2023): data layer, training, evaluation and a lifecycle node.</description>
  <maintainer email="dev@motion-synth.local">motion_synth_node developers</maintainer>
  <license>Apache-2.0</license>

  <!-- Every key below resolves in rosdep for Kilted on Ubuntu 24.04 (noble):
       test/data/rosdep_keys.yaml records each rule and where it came from, and
       test/test_package_xml.py checks every key against it. ament_python
       packages name their build type in <export>, not as a buildtool_depend. -->
  <build_depend>python3-setuptools</build_depend>

  <!-- ROS run dependencies. rviz2 is not one: only demo.launch.py uses it, and
       only when installed (rviz:=false skips it); install ros-kilted-rviz2 for it. -->
  <exec_depend>rclpy</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>visualization_msgs</exec_depend>
  <exec_depend>trajectory_msgs</exec_depend>
  <exec_depend>lifecycle_msgs</exec_depend>
  <exec_depend>builtin_interfaces</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <exec_depend>ament_index_python</exec_depend>
  <exec_depend>launch</exec_depend>
  <exec_depend>launch_ros</exec_depend>

  <!-- Python run dependencies (rosdep keys: apt packages, or pip for the -pip keys) -->
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-scipy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>python3-tqdm</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>
  <exec_depend>python3-pil</exec_depend>
  <exec_depend>python3-torch</exec_depend>
  <exec_depend>python3-rosbags-pip</exec_depend>
  <exec_depend>python3-pybullet-pip</exec_depend>
  <exec_depend>python3-tensorboard-pip</exec_depend>
  <!-- pip-only, no rosdep key exists: safetensors (checkpoints) and bvhio (BVH
       files). Install them with pip (pins: requirements.txt), see README. -->

  <!-- test dependencies -->
  <test_depend>python3-pytest</test_depend>
  <test_depend>python3-ruff-pip</test_depend>
  <test_depend>python3-colcon-common-extensions</test_depend>
  <test_depend>launch_testing</test_depend>
  <test_depend>launch_testing_ros</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
