"""BackgroundNode's spin thread serves its node until close: an entity destroyed under the executor
(rclpy raises InvalidHandle while building its wait set) or a callback's error does not end it."""
import time

import pytest

from motion_synth_node.ros_client import BackgroundNode


@pytest.fixture
def background():
    node = BackgroundNode('motion_synth_ros_client_test')
    yield node
    node.close()


def _ticks_within(ticks, seconds):
    since = len(ticks)
    time.sleep(seconds)
    return len(ticks) - since


def test_an_entity_destroyed_under_the_executor_does_not_stop_the_spin_thread(background, capfd):
    from std_msgs.msg import String

    ticks = []
    background.node.create_timer(0.02, lambda: ticks.append(time.monotonic()))
    assert _ticks_within(ticks, 0.3) >= 5
    publisher = background.node.create_publisher(String, 'ros_client_test', 10)
    handler = publisher.event_handlers[0]     # a QoS event handler: one of the node's waitables
    # the state a lifecycle transition on another thread leaves mid-spin: the handle destroyed while
    # the executor still lists the waitable (every spin raises InvalidHandle until it is removed)
    handler.destroy()
    cpu, wall = time.process_time(), time.monotonic()
    time.sleep(2.0)
    cpu, wall = time.process_time() - cpu, time.monotonic() - wall
    background.node.destroy_publisher(publisher)     # removes the handler from the node's waitables
    assert background._thread.is_alive()
    assert _ticks_within(ticks, 0.5) >= 8
    assert cpu < 0.5 * wall, (cpu, wall)             # failing spins wait between tries, no busy loop
    log = capfd.readouterr().err
    assert 'the executor has not built its wait set for 1 s: an entity of the node was destroyed' in log, log


def test_a_callback_error_is_reported_and_the_node_keeps_being_served(background, capfd):
    calls, ticks = [], []

    def fails_once():
        calls.append(1)
        if len(calls) == 1:
            raise ValueError('a peer sent something odd')

    background.node.create_timer(0.02, fails_once)
    background.node.create_timer(0.02, lambda: ticks.append(1))
    deadline = time.monotonic() + 5.0
    while len(calls) < 2 and time.monotonic() < deadline:
        time.sleep(0.02)
    assert len(calls) >= 2 and background._thread.is_alive()
    assert _ticks_within(ticks, 0.3) >= 5
    log = capfd.readouterr().err
    assert 'a callback raised' in log and 'ValueError: a peer sent something odd' in log, log


def test_invalid_handle_raised_by_a_callback_is_reported_as_a_callback_error(background, capfd):
    from rclpy.exceptions import InvalidHandle
    from std_msgs.msg import String

    publisher = background.node.create_publisher(String, 'ros_client_gone', 10)
    background.node.destroy_publisher(publisher)
    calls = []

    def publishes_on_a_destroyed_publisher():
        calls.append(1)
        publisher.publish(String(data='x'))          # InvalidHandle from the callback, not the wait set

    background.node.create_timer(0.05, publishes_on_a_destroyed_publisher)
    deadline = time.monotonic() + 5.0
    while len(calls) < 2 and time.monotonic() < deadline:
        time.sleep(0.02)
    assert len(calls) >= 2
    log = capfd.readouterr().err
    assert 'a callback raised' in log and InvalidHandle.__name__ in log, log
