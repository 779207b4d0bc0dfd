"""launch_testing: launch/motion_synth.launch.py starts the node, which streams on its topics at 30 Hz.

Runs where launch_testing and launch_ros are installed (a ROS 2 install:
``colcon test`` or ``pytest`` with the launch_testing plugin); skips cleanly
elsewhere, e.g. in the pip-only virtual environment.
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
import numpy as np  # noqa: E402
import rclpy  # noqa: E402
from geometry_msgs.msg import PoseArray  # noqa: E402
from launch.actions import IncludeLaunchDescription  # noqa: E402
from launch.launch_description_sources import PythonLaunchDescriptionSource  # noqa: E402
from rclpy.qos import QoSProfile, ReliabilityPolicy  # noqa: E402
from sensor_msgs.msg import JointState  # noqa: E402
from trajectory_msgs.msg import JointTrajectory  # noqa: E402
from visualization_msgs.msg import MarkerArray  # noqa: E402

from launch import LaunchDescription  # noqa: E402
from motion_synth_node.skeleton_messages import stamp_to_seconds  # noqa: E402

LAUNCH_FILE = Path(__file__).resolve().parents[1] / 'launch' / 'motion_synth.launch.py'
NAMESPACE = 'launch_test'
# Set MOTION_SYNTH_TEST_CHECKPOINT=zero_velocity to try the plumbing without the shipped model.
CHECKPOINT = os.environ.get('MOTION_SYNTH_TEST_CHECKPOINT', '')
FPS = 30.0
TOPICS = {
    'synthesized/pose_array': PoseArray,
    'synthesized/joint_states': JointState,
    'synthesized/trajectory': JointTrajectory,
    'synthesized/markers': MarkerArray,
}


@pytest.mark.launch_test
def generate_test_description():
    include = IncludeLaunchDescription(
        PythonLaunchDescriptionSource(str(LAUNCH_FILE)),
        launch_arguments={'namespace': NAMESPACE, 'log_level': 'info', 'checkpoint': CHECKPOINT}.items())
    return LaunchDescription([include, launch_testing.actions.ReadyToTest()]), {}


class TestMotionSynthLaunch(unittest.TestCase):
    """The launched node streams every output topic in its namespace, on time."""

    @classmethod
    def setUpClass(cls):
        cls.context = rclpy.Context()
        rclpy.init(context=cls.context)
        cls.node = rclpy.create_node('launch_test_listener', context=cls.context)

    @classmethod
    def tearDownClass(cls):
        cls.node.destroy_node()
        rclpy.shutdown(context=cls.context)

    def _record(self, seconds_after_first, first_timeout=30.0):
        received = {topic: [] for topic in TOPICS}
        qos = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE)
        subscriptions = [
            self.node.create_subscription(kind, f'/{NAMESPACE}/{topic}',
                                          lambda message, topic=topic: received[topic].append(
                                              (time.monotonic(), message)), qos)
            for topic, kind in TOPICS.items()]
        executor = rclpy.executors.SingleThreadedExecutor(context=self.context)
        executor.add_node(self.node)
        deadline = time.monotonic() + first_timeout
        while not received['synthesized/pose_array'] and time.monotonic() < deadline:
            executor.spin_once(timeout_sec=0.1)
        self.assertTrue(received['synthesized/pose_array'], f'no frame within {first_timeout} s')
        start = time.monotonic()
        while time.monotonic() < start + seconds_after_first:
            executor.spin_once(timeout_sec=0.05)
        executor.remove_node(self.node)
        for subscription in subscriptions:
            self.node.destroy_subscription(subscription)
        return {topic: [(t, m) for t, m in messages if t >= start] for topic, messages in received.items()}

    def test_node_is_up_in_the_namespace(self, proc_output):
        deadline = time.monotonic() + 30.0
        names = []
        while time.monotonic() < deadline:
            names = self.node.get_node_names_and_namespaces()
            if ('motion_synth', f'/{NAMESPACE}') in names:
                break
            time.sleep(0.2)
        self.assertIn(('motion_synth', f'/{NAMESPACE}'), names)

    def test_topics_stream_at_the_configured_rate(self, proc_output):
        seconds = 3.0
        received = self._record(seconds)
        frames = received['synthesized/pose_array']
        self.assertGreaterEqual(len(frames), 0.8 * FPS * seconds)
        self.assertLessEqual(len(frames), 1.2 * FPS * seconds + 2)
        stamps = [stamp_to_seconds(m.header.stamp) for _, m in frames]
        # frame k stamped start + k / fps; a starved CPU may skip frames (k jumps), never off the grid
        steps = np.diff(stamps) * FPS
        np.testing.assert_allclose(steps, np.round(steps), atol=1e-4)
        self.assertTrue(np.all(np.round(steps) >= 1))
        self.assertGreaterEqual(float(np.mean(np.round(steps) == 1)), 0.9)
        joints = len(frames[0][1].poses)
        self.assertGreater(joints, 1)
        self.assertGreaterEqual(len(received['synthesized/joint_states']), 0.8 * FPS * seconds)
        self.assertEqual(len(received['synthesized/joint_states'][-1][1].name), 3 * joints)
        self.assertGreaterEqual(len(received['synthesized/markers']), 0.8 * FPS * seconds)
        trajectories = received['synthesized/trajectory']
        self.assertGreaterEqual(len(trajectories), 2)                  # one per 1 s horizon
        self.assertEqual(len(trajectories[-1][1].joint_names), 3 * joints)
        self.assertGreater(len(trajectories[-1][1].points), 1)


@launch_testing.post_shutdown_test()
class TestShutdown(unittest.TestCase):
    """The node exits cleanly when launch stops it (SIGINT)."""

    def test_exit_code(self, proc_info):
        launch_testing.asserts.assertExitCodes(proc_info, allowable_exit_codes=[0])
