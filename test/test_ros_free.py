"""ROS at the edges: the skeleton, data, models, synthesizer, metrics and training code import no ROS."""
import json
import pkgutil
import subprocess
import sys

import motion_synth_node

#: the ROS 2 edge (docs/node.md); every other module of the package must import without ROS
ROS_EDGE = {'motion_synth_node.node', 'motion_synth_node.node_parameters', 'motion_synth_node.ros_convert',
            'motion_synth_node.ros_startup', 'motion_synth_node.seed_publisher'}
ROS_PACKAGES = ('rclpy', 'rosidl_runtime_py', 'std_msgs', 'sensor_msgs', 'geometry_msgs',
                'trajectory_msgs', 'visualization_msgs', 'diagnostic_msgs', 'rcl_interfaces')


def test_the_core_modules_import_no_ros():
    modules = sorted(info.name for info in pkgutil.walk_packages(motion_synth_node.__path__,
                                                                 'motion_synth_node.')
                     if info.name not in ROS_EDGE)
    assert {'motion_synth_node.synthesizer', 'motion_synth_node.seed_buffer', 'motion_synth_node.playback',
            'motion_synth_node.models.generator', 'motion_synth_node.evaluation.metrics'} <= set(modules)
    script = (f'import importlib, json, sys\nfor name in {modules!r}:\n    importlib.import_module(name)\n'
              f'print(json.dumps(sorted(name for name in sys.modules\n'
              f'                        if name.split(".")[0] in {ROS_PACKAGES!r})))')
    result = subprocess.run([sys.executable, '-c', script], capture_output=True, text=True, timeout=120)
    assert result.returncode == 0, result.stderr[-2000:]
    assert json.loads(result.stdout.strip().splitlines()[-1]) == []


def test_the_node_is_where_ros_comes_in():
    """The check above can fail: importing the node does load rclpy."""
    script = 'import sys, motion_synth_node.node; print("rclpy" in sys.modules)'
    result = subprocess.run([sys.executable, '-c', script], capture_output=True, text=True, timeout=120)
    assert result.returncode == 0, result.stderr[-2000:]
    assert result.stdout.strip().splitlines()[-1] == 'True'
