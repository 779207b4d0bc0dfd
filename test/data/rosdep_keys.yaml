# rosdep rules of the keys package.xml uses, for ROS 2 Kilted on Ubuntu 24.04 (noble).
# Source: the ros/rosdistro repository at commit 8468e88ccd523427f9131e39d2af0938f1c298b2
# (committed 2026-08-22, read 2026-12-15): rosdep/base.yaml, rosdep/python.yaml and
# kilted/distribution.yaml. Each rule is what rosdep 0.27.0 printed for
#   rosdep resolve KEY --os=ubuntu:noble --rosdistro=kilted
# with its sources list and ROSDISTRO_INDEX_URL pointing at that commit's files; with the
# same set-up `rosdep install --simulate --from-paths src --ignore-src -y --os=ubuntu:noble
# --rosdistro=kilted` resolved every key of package.xml. test/test_package_xml.py checks
# package.xml against this file: add a key here only after resolving it the same way.
source:
  repository: ros/rosdistro
  commit: 8468e88ccd523427f9131e39d2af0938f1c298b2
  commit_date: '2026-08-22'
  read_on: '2026-12-15'
  os: ubuntu:noble
  rosdistro: kilted
  rosdep: 0.27.0
rules:
  ament_index_python: {apt: [ros-kilted-ament-index-python], from: 'kilted/distribution.yaml: ament_index 1.11.4-1'}
  builtin_interfaces: {apt: [ros-kilted-builtin-interfaces], from: 'kilted/distribution.yaml: rcl_interfaces 2.3.2-1'}
  diagnostic_msgs: {apt: [ros-kilted-diagnostic-msgs], from: 'kilted/distribution.yaml: common_interfaces 5.5.3-1'}
  geometry_msgs: {apt: [ros-kilted-geometry-msgs], from: 'kilted/distribution.yaml: common_interfaces 5.5.3-1'}
  launch: {apt: [ros-kilted-launch], from: 'kilted/distribution.yaml: launch 3.8.8-1'}
  launch_ros: {apt: [ros-kilted-launch-ros], from: 'kilted/distribution.yaml: launch_ros 0.28.6-1'}
  launch_testing: {apt: [ros-kilted-launch-testing], from: 'kilted/distribution.yaml: launch 3.8.8-1'}
  launch_testing_ros: {apt: [ros-kilted-launch-testing-ros], from: 'kilted/distribution.yaml: launch_ros 0.28.6-1'}
  lifecycle_msgs: {apt: [ros-kilted-lifecycle-msgs], from: 'kilted/distribution.yaml: rcl_interfaces 2.3.2-1'}
  python3-colcon-common-extensions: {apt: [python3-colcon-common-extensions], from: 'rosdep/python.yaml'}
  python3-matplotlib: {apt: [python3-matplotlib], from: 'rosdep/python.yaml'}
  python3-numpy: {apt: [python3-numpy], from: 'rosdep/python.yaml'}
  python3-pil: {apt: [python3-pil], from: 'rosdep/python.yaml'}
  python3-pybullet-pip: {pip: [pybullet], from: 'rosdep/python.yaml'}
  python3-pytest: {apt: [python3-pytest], from: 'rosdep/python.yaml'}
  python3-rosbags-pip: {pip: [rosbags], from: 'rosdep/python.yaml'}
  python3-ruff-pip: {pip: [ruff], from: 'rosdep/python.yaml'}
  python3-scipy: {apt: [python3-scipy], from: 'rosdep/python.yaml'}
  python3-setuptools: {apt: [python3-setuptools], from: 'rosdep/python.yaml'}
  python3-tensorboard-pip: {pip: [tensorboard], from: 'rosdep/python.yaml'}
  python3-torch: {apt: [python3-torch], from: 'rosdep/python.yaml'}
  python3-tqdm: {apt: [python3-tqdm], from: 'rosdep/python.yaml'}
  python3-yaml: {apt: [python3-yaml], from: 'rosdep/python.yaml'}
  rcl_interfaces: {apt: [ros-kilted-rcl-interfaces], from: 'kilted/distribution.yaml: rcl_interfaces 2.3.2-1'}
  rclpy: {apt: [ros-kilted-rclpy], from: 'kilted/distribution.yaml: rclpy 9.1.6-1'}
  rosgraph_msgs: {apt: [ros-kilted-rosgraph-msgs], from: 'kilted/distribution.yaml: rcl_interfaces 2.3.2-1'}
  sensor_msgs: {apt: [ros-kilted-sensor-msgs], from: 'kilted/distribution.yaml: common_interfaces 5.5.3-1'}
  std_msgs: {apt: [ros-kilted-std-msgs], from: 'kilted/distribution.yaml: common_interfaces 5.5.3-1'}
  trajectory_msgs: {apt: [ros-kilted-trajectory-msgs], from: 'kilted/distribution.yaml: common_interfaces 5.5.3-1'}
  visualization_msgs: {apt: [ros-kilted-visualization-msgs], from: 'kilted/distribution.yaml: common_interfaces 5.5.3-1'}
# Imported by the code, but no rosdep key exists at that commit under any name (searched
# rosdep/*.yaml for the package name): installed with pip, pinned in requirements.txt.
pip_only:
  safetensors: 'checkpoints and prepared datasets; no apt or pip rule'
  bvhio: 'BVH files (data/bvh.py); no rule, python3-bvhio-pip does not exist'
