"""Replay a bag into the node and record what it does, in one command: play + node + record.

    ros2 launch motion_synth_node replay.launch.py bag:=walk_bag
    ros2 launch motion_synth_node replay.launch.py bag:=session_bag out:=replayed_bag rate:=2.0
    motion-synth bag eval replayed_bag          # then score it

``motion-synth bag play --clock`` publishes the bag (its seed topics by
default) with /clock, the node runs on that clock (``use_sim_time``), and
``motion-synth bag record`` writes the seed, control and output topics to
``out`` (mcap; it also opens in Foxglove). Playing waits for the node and the
recorder to subscribe; when the bag ends, everything shuts down (the
recorder closes its bag on SIGINT, as ``ros2 launch`` stops it).
"""
from launch.actions import (
    DeclareLaunchArgument,
    EmitEvent,
    IncludeLaunchDescription,
    OpaqueFunction,
    RegisterEventHandler,
)
from launch.event_handlers import OnProcessExit
from launch.events import Shutdown
from launch.launch_description_sources import PythonLaunchDescriptionSource
from launch.substitutions import LaunchConfiguration, PathJoinSubstitution
from launch_ros.actions import Node
from launch_ros.substitutions import FindPackageShare

from launch import LaunchDescription

PACKAGE = 'motion_synth_node'
# topic -> type: given to the recorder, so it subscribes at once (no waiting for publishers)
RECORDED = {
    'seed/pose_array': 'geometry_msgs/msg/PoseArray',
    'seed/joint_states': 'sensor_msgs/msg/JointState',
    'control_label': 'std_msgs/msg/String',
    'control_vector': 'std_msgs/msg/Float32MultiArray',
    'synthesized/pose_array': 'geometry_msgs/msg/PoseArray',
    'synthesized/joint_states': 'sensor_msgs/msg/JointState',
    'synthesized/trajectory': 'trajectory_msgs/msg/JointTrajectory',
    'synthesized/markers': 'visualization_msgs/msg/MarkerArray',
}


def _play_and_record(context):
    """Return the player (started once the node and recorder subscribe) and the recorder."""
    namespace = LaunchConfiguration('namespace').perform(context).strip('/')
    prefix = f'/{namespace}/' if namespace else '/'
    topics = LaunchConfiguration('topics').perform(context).strip().strip('[]')
    play_topics = [t.strip() for t in topics.split(',') if t.strip()] or [prefix + 'seed/pose_array',
                                                                          prefix + 'control_label']
    record = Node(
        package=PACKAGE, executable='motion-synth', name='bag_record', output='screen',
        arguments=['bag', 'record', LaunchConfiguration('out'), '--use-sim-time', '--overwrite',
                   '--storage', LaunchConfiguration('storage'), '--topics',
                   *[f'{prefix}{topic}:{msgtype}' for topic, msgtype in RECORDED.items()]])
    play = Node(
        package=PACKAGE, executable='motion-synth', name='bag_play', output='screen',
        arguments=['bag', 'play', LaunchConfiguration('bag'), '--clock',
                   '--rate', LaunchConfiguration('rate'),
                   '--start-offset', LaunchConfiguration('start_offset'), '--wait-for-subscribers', '60',
                   '--min-subscribers', '2', '--topics', *play_topics])
    shutdown_when_played = RegisterEventHandler(OnProcessExit(
        target_action=play, on_exit=[EmitEvent(event=Shutdown(reason='bag played'))]))
    return [record, play, shutdown_when_played]


def generate_launch_description():
    """Declare the arguments, include motion_synth.launch.py (on sim time), add player and recorder."""
    node = IncludeLaunchDescription(
        PythonLaunchDescriptionSource(PathJoinSubstitution([FindPackageShare(PACKAGE), 'launch',
                                                            'motion_synth.launch.py'])),
        launch_arguments={'config': LaunchConfiguration('config'),
                          'checkpoint': LaunchConfiguration('checkpoint'),
                          'namespace': LaunchConfiguration('namespace'), 'use_sim_time': 'true',
                          'log_level': LaunchConfiguration('log_level')}.items())
    return LaunchDescription([
        DeclareLaunchArgument('bag', description='bag to play (e.g. from `motion-synth bag export`)'),
        DeclareLaunchArgument('out', default_value='replayed_bag', description='bag to record into'),
        DeclareLaunchArgument('storage', default_value='mcap', description='mcap or sqlite3'),
        DeclareLaunchArgument('rate', default_value='1.0', description='playback speed factor'),
        DeclareLaunchArgument('start_offset', default_value='0.0', description='seconds of the bag to skip'),
        DeclareLaunchArgument('topics', default_value='',
                              description="topics to play, e.g. '[/seed/pose_array, /control_label]' "
                                          '(default: those two)'),
        DeclareLaunchArgument(
            'config', default_value=PathJoinSubstitution([FindPackageShare(PACKAGE), 'config',
                                                         'motion_synth.yaml'])),
        DeclareLaunchArgument('checkpoint', default_value=''),
        DeclareLaunchArgument('namespace', default_value=''),
        DeclareLaunchArgument('log_level', default_value='info'),
        node,
        OpaqueFunction(function=_play_and_record),
    ])
