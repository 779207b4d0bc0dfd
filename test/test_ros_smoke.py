"""Real ROS 2 inside pytest: two rclpy nodes exchange a sensor_msgs/JointState over DDS."""
import time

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
    import os
    assert os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] == 'LOCALHOST'
    assert 1 <= int(os.environ['ROS_DOMAIN_ID']) <= 101
