"""Real ROS 2 inside pytest: two rclpy nodes exchange a sensor_msgs/JointState over DDS."""
import os
import subprocess
import sys
import time
from pathlib import Path

import rclpy
from rclpy.executors import SingleThreadedExecutor
from sensor_msgs.msg import JointState


def test_two_nodes_exchange_joint_state():
    context = rclpy.Context()
    rclpy.init(context=context)
    try:
        talker = rclpy.create_node('smoke_talker', context=context)
        listener = rclpy.create_node('smoke_listener', context=context)
        received = []
        listener.create_subscription(JointState, 'smoke/joint_states', received.append, 10)
        publisher = talker.create_publisher(JointState, 'smoke/joint_states', 10)
        executor = SingleThreadedExecutor(context=context)
        executor.add_node(talker)
        executor.add_node(listener)

        message = JointState(name=['pelvis/x', 'pelvis/y', 'pelvis/z'], position=[0.1, -0.2, 0.9])
        deadline = time.monotonic() + 10.0  # DDS discovery can take a few seconds
        while not received and time.monotonic() < deadline:
            message.header.stamp = talker.get_clock().now().to_msg()
            publisher.publish(message)
            executor.spin_once(timeout_sec=0.1)
        assert received, 'no JointState arrived within 10 s'
        assert list(received[0].name) == ['pelvis/x', 'pelvis/y', 'pelvis/z']
        assert list(received[0].position) == [0.1, -0.2, 0.9]
        executor.shutdown()
        talker.destroy_node()
        listener.destroy_node()
    finally:
        rclpy.shutdown(context=context)


def test_runs_are_isolated():
    # another run on this machine (a process importing conftest): localhost discovery, another domain,
    # and the lock of this run's domain is held, so no later run can take it
    other_run = ('import fcntl, os, sys; sys.path.insert(0, sys.argv[1]); import conftest; '
                 "lock = open(os.path.join(os.environ.get('TMPDIR', '/tmp'), "
                 "f'motion_synth_ros_domain_{sys.argv[2]}.lock'), 'a')\n"
                 'try:\n    fcntl.flock(lock, fcntl.LOCK_EX | fcntl.LOCK_NB); held = 0\n'
                 'except OSError:\n    held = 1\n'
                 "print(os.environ['ROS_DOMAIN_ID'], os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'], held)")
    mine = os.environ['ROS_DOMAIN_ID']
    result = subprocess.run([sys.executable, '-c', other_run, str(Path(__file__).parent), mine],
                            capture_output=True, text=True, check=True, timeout=60)
    domain, discovery, held = result.stdout.split()
    assert os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] == 'LOCALHOST' and discovery == 'LOCALHOST'
    assert domain != mine and 1 <= int(domain) <= 101 and held == '1', result.stdout
