"""launch_testing: launch/demo.launch.py starts the node and the seed publisher; labels switch on schedule.

Skips cleanly where launch_testing / launch_ros are not installed (the pip venv).
"""
import os
import time
import unittest
from pathlib import Path

import pytest

pytest.importorskip('launch_testing')
pytest.importorskip('launch_ros')

import launch_testing.actions  # noqa: E402
import launch_testing.asserts  # noqa: E402
import rclpy  # noqa: E402
import rclpy.executors  # noqa: E402
from geometry_msgs.msg import PoseArray  # noqa: E402
from launch.actions import IncludeLaunchDescription  # noqa: E402
from launch.launch_description_sources import PythonLaunchDescriptionSource  # noqa: E402
from rclpy.qos import QoSProfile, ReliabilityPolicy  # noqa: E402
from std_msgs.msg import String  # noqa: E402
from visualization_msgs.msg import MarkerArray  # noqa: E402

from launch import LaunchDescription  # noqa: E402

LAUNCH_FILE = Path(__file__).resolve().parents[1] / 'launch' / 'demo.launch.py'
NAMESPACE = 'demo_launch_test'
CHECKPOINT = os.environ.get('MOTION_SYNTH_TEST_CHECKPOINT', '')


@pytest.mark.launch_test
def generate_test_description():
    include = IncludeLaunchDescription(
        PythonLaunchDescriptionSource(str(LAUNCH_FILE)),
        launch_arguments={'namespace': NAMESPACE, 'rviz': 'false', 'checkpoint': CHECKPOINT,
                          'seed_duration_s': '2.0', 'labels': '[run, walk]', 'label_period_s': '2.5'}.items())
    return LaunchDescription([include, launch_testing.actions.ReadyToTest()]), {}


class TestDemoLaunch(unittest.TestCase):
    """Seeds flow, the node streams, the seed publisher switches labels."""

    def test_seeds_output_and_labels(self, proc_output):
        context = rclpy.Context()
        rclpy.init(context=context)
        node = rclpy.create_node('demo_launch_listener', context=context)
        seeds, frames, labels, markers = [], [], [], []
        node.create_subscription(PoseArray, f'/{NAMESPACE}/seed/pose_array', seeds.append,
                                 QoSProfile(depth=50, reliability=ReliabilityPolicy.BEST_EFFORT))
        reliable = QoSProfile(depth=50, reliability=ReliabilityPolicy.RELIABLE)
        node.create_subscription(PoseArray, f'/{NAMESPACE}/synthesized/pose_array', frames.append, reliable)
        node.create_subscription(MarkerArray, f'/{NAMESPACE}/synthesized/markers', markers.append, reliable)
        node.create_subscription(String, f'/{NAMESPACE}/control_label', labels.append, 10)
        executor = rclpy.executors.SingleThreadedExecutor(context=context)
        executor.add_node(node)
        try:
            deadline = time.monotonic() + 60.0
            while time.monotonic() < deadline and not ({'run', 'walk'} <= {m.data for m in labels}
                                                       and 'run' in {m.markers[2].text for m in markers}
                                                       and len(frames) > 90):
                executor.spin_once(timeout_sec=0.05)
        finally:
            node.destroy_node()
            rclpy.shutdown(context=context)
        self.assertGreater(len(seeds), 10, 'the seed publisher published no seeds')
        self.assertGreater(len(frames), 90, 'the node did not stream')
        self.assertLessEqual({'run', 'walk'}, {m.data for m in labels})
        self.assertIn('run', {m.markers[2].text for m in markers})


@launch_testing.post_shutdown_test()
class TestShutdown(unittest.TestCase):
    """Both processes exit cleanly."""

    def test_exit_codes(self, proc_info):
        launch_testing.asserts.assertExitCodes(proc_info, allowable_exit_codes=[0])
