"""``seed_publisher``: replay a real motion clip as seed input, and optionally switch labels on a schedule.

Publishes the clip (default: pybullet's DeepMimic walk) at its own frame rate
as ``seed/pose_array`` (and/or ``seed/joint_states``), looping. A cyclic clip
keeps going: each new cycle starts where the last one ended (ground
translation and heading carried over), so a walk walks on instead of jumping
back. With ``control_labels`` it also publishes those labels on
``control_label``, one every ``control_period_s``.

    ros2 run motion_synth_node seed_publisher --ros-args -p label:=run
    python -m motion_synth_node.seed_publisher --ros-args -p clip:=/data/take.bvh
"""
from __future__ import annotations

import sys

import rclpy
from geometry_msgs.msg import PoseArray
from rclpy.exceptions import ParameterException
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.qos import QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState
from std_msgs.msg import String

from motion_synth_node import ros_convert
from motion_synth_node.data.timeline import ClipLoop  # noqa: F401 - used here and by callers of this module
from motion_synth_node.errors import MotionSynthError
from motion_synth_node.ros_startup import (
    help_requested,
    init_ros,
    print_help,
    warn_unknown_parameters,
)
from motion_synth_node.ros_startup import parameter_descriptor as _descriptor
from motion_synth_node.ros_teardown import EXIT_QUIET_WAIT_S, bounded_teardown, wait_for_quiet_graph
from motion_synth_node.shutdown_signal import ShutdownSignal

DEFAULT_LABEL = 'walk'


def find_clip(clip_path: str = '', label: str = DEFAULT_LABEL):
    """Return the clip at ``clip_path``, or (empty path) the first pybullet clip labelled ``label``."""
    from motion_synth_node.data import load_clip, pybullet_clip_paths
    from motion_synth_node.data.labels import label_from_path

    if clip_path:
        return load_clip(clip_path, label=label or None)
    label = label or DEFAULT_LABEL
    paths = pybullet_clip_paths()
    for path in paths:
        if label_from_path(path) == label:
            return load_clip(path)
    raise MotionSynthError(f'no pybullet clip labelled {label!r}; labels: '
                           f'{", ".join(sorted({label_from_path(path) for path in paths}))}')


# name -> (default, descriptor)
PARAMETERS = {
    'clip': ('', _descriptor('motion file to replay (DeepMimic .txt, .bvh, .csv/.npz); empty = the pybullet '
                             'clip of label')),
    'label': (DEFAULT_LABEL, _descriptor('which pybullet clip (when clip is empty), else the clip label')),
    'fps': (0.0, _descriptor("publish rate; the clip is resampled to it (real speed kept); 0 = the clip's "
                             'rate', low=0.0, high=1000.0)),
    'loop': (True, _descriptor('loop the clip')),
    'seed_duration_s': (0.0, _descriptor('stop publishing seeds after this many seconds (0 = never)',
                                         low=0.0, high=1e6)),
    'frame_id': ('world', _descriptor('header frame_id of the seeds')),
    'publish_pose_array': (True, _descriptor('publish seed/pose_array')),
    'publish_joint_states': (False, _descriptor('publish seed/joint_states')),
    'pose_array_topic': ('seed/pose_array', _descriptor('PoseArray topic')),
    'joint_states_topic': ('seed/joint_states', _descriptor('JointState topic')),
    'control_labels': ([''], _descriptor('labels to publish on control_label in turn (empty = none)')),
    'control_period_s': (5.0, _descriptor('seconds between control labels', low=0.1, high=1e6)),
    'control_topic': ('control_label', _descriptor('control label topic')),
    'min_subscribers': (1, _descriptor('start the clip (and the seed_duration_s clock) once this many '
                                       'subscribers listen (0 = at once); DDS drops what is published '
                                       'before a subscriber is matched', low=0, high=1000)),
}


class SeedPublisher(Node):
    """Replays a clip as seed skeletons; optionally cycles control labels."""

    def __init__(self, node_name: str = 'seed_publisher', **kwargs):
        super().__init__(node_name, **kwargs)
        try:
            self._set_up()
        except BaseException:                # a bad clip or value: no half-built node left for exit
            wait_for_quiet_graph(self, timeout_s=EXIT_QUIET_WAIT_S)
            with bounded_teardown('seed_publisher'):
                self.destroy_node()
            raise

    def _set_up(self):
        for name, (default, descriptor) in PARAMETERS.items():
            self.declare_parameter(name, default, descriptor)
        value = {name: self.get_parameter(name).value for name in PARAMETERS}
        self.clip = find_clip(value['clip'], value['label'])
        if value['fps'] and abs(value['fps'] - self.clip.fps) > 1e-6:
            from motion_synth_node.data.timeline import resample

            self.clip = resample(self.clip, value['fps'])
        self.frames = ClipLoop(self.clip, loop=value['loop'])
        self.frame_id = value['frame_id']
        self.seed_duration_s = value['seed_duration_s']
        self.joint_names = ros_convert.joint_state_names(self.clip.skeleton)
        qos = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
        self.pose_publisher = (self.create_publisher(PoseArray, value['pose_array_topic'], qos)
                               if value['publish_pose_array'] else None)
        self.joint_publisher = (self.create_publisher(JointState, value['joint_states_topic'], qos)
                                if value['publish_joint_states'] else None)
        self.published = 0
        self.min_subscribers = value['min_subscribers']
        self._start = None                       # when the first seed went out
        fps = self.clip.fps
        self.seed_timer = self.create_timer(1.0 / fps, self._publish_seed)
        self.control_labels = [label for label in value['control_labels'] if label]
        self._control_index = 0
        if self.control_labels:
            self.control_publisher = self.create_publisher(String, value['control_topic'], 10)
            self.control_timer = self.create_timer(value['control_period_s'], self._publish_control)
        self.get_logger().info(
            f'replaying {self.clip.source} ({self.clip.label}, {self.clip.num_frames} frames, '
            f'published at {fps:g} Hz'
            + (f', for {self.seed_duration_s:g} s' if self.seed_duration_s else '') + ')'
            + (f'; labels {", ".join(self.control_labels)} every {value["control_period_s"]:g} s'
               if self.control_labels else ''))

    def _subscribers(self) -> int:
        return min(publisher.get_subscription_count()
                   for publisher in (self.pose_publisher, self.joint_publisher) if publisher is not None)

    def _publish_seed(self):
        now = self.get_clock().now()
        if self._start is None:
            if (self.pose_publisher or self.joint_publisher) and self._subscribers() < self.min_subscribers:
                self.get_logger().info(f'waiting for {self.min_subscribers} subscriber(s)', once=True)
                return
            self._start = now
        if self.seed_duration_s and (now - self._start).nanoseconds * 1e-9 > self.seed_duration_s:
            self.get_logger().info(f'seed duration over after {self.published} frames; seeds stop')
            self.seed_timer.cancel()
            return
        frame = self.frames.next()
        if self.frames.finished:
            self.seed_timer.cancel()
            self.get_logger().info('clip finished')
            return
        stamp = now.to_msg()
        if self.pose_publisher is not None:
            self.pose_publisher.publish(ros_convert.positions_to_pose_array(frame, stamp, self.frame_id))
        if self.joint_publisher is not None:
            self.joint_publisher.publish(
                ros_convert.positions_to_joint_state(frame, self.joint_names, stamp, self.frame_id))
        self.published += 1

    def _publish_control(self):
        if self.control_publisher.get_subscription_count() < min(self.min_subscribers, 1):
            return                                  # nobody listens yet: the schedule waits
        label = self.control_labels[self._control_index % len(self.control_labels)]
        self._control_index += 1
        self.control_publisher.publish(String(data=label))
        self.get_logger().info(f'control label -> {label}')


def main(argv=None) -> int:
    """Run the seed publisher until SIGINT/SIGTERM."""
    argv = list(argv if argv is not None else sys.argv)
    if help_requested(argv):
        print_help('seed_publisher', __doc__.split('\n\n')[0], PARAMETERS, 'docs/node.md, The seed publisher')
        return 0
    stop = ShutdownSignal()    # Ctrl-C under ros2 launch arrives twice: one clean shutdown
    if not init_ros(argv, 'seed_publisher'):
        return 1
    node = None
    code = 0
    try:
        try:
            node = SeedPublisher()
        except ParameterException as error:   # a start-up value rclpy refuses when declared (range, type)
            print(f'seed_publisher: error: invalid parameter: {error}', file=sys.stderr)
            return 1
        warn_unknown_parameters(node, 'docs/node.md, The seed publisher')
        executor = SingleThreadedExecutor()
        executor.add_node(node)
        while rclpy.ok() and not stop.requested:
            executor.spin_once(timeout_sec=0.1)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except MotionSynthError as error:
        print(f'seed_publisher: error: {error}', file=sys.stderr)
        code = 1
    finally:
        if node is not None:
            wait_for_quiet_graph(node, timeout_s=EXIT_QUIET_WAIT_S)
        with bounded_teardown('seed_publisher'):  # Fast DDS can deadlock here for good (ros_teardown)
            if node is not None:
                node.destroy_node()
            rclpy.try_shutdown()
    return code


if __name__ == '__main__':
    sys.exit(main())
