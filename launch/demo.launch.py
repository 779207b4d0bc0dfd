"""The demo: the node, a seed publisher replaying a real clip, label switches, and RViz when installed.

    ros2 launch motion_synth_node demo.launch.py
    ros2 launch motion_synth_node demo.launch.py labels:='[walk, run, jump]' rviz:=false

The seed publisher replays the pybullet walk clip for ``seed_duration_s``
(the node follows it), then stops; the node continues on its own output
while the publisher switches ``labels`` every ``label_period_s``.
"""
from ament_index_python.packages import PackageNotFoundError, get_package_prefix
from launch.actions import DeclareLaunchArgument, IncludeLaunchDescription, LogInfo, OpaqueFunction
from launch.launch_description_sources import PythonLaunchDescriptionSource
from launch.substitutions import LaunchConfiguration, PathJoinSubstitution
from launch_ros.actions import Node
from launch_ros.substitutions import FindPackageShare

from launch import LaunchDescription

PACKAGE = 'motion_synth_node'


def _installed(package):
    try:
        get_package_prefix(package)
    except PackageNotFoundError:
        return False
    return True


def _seed_publisher_and_rviz(context):
    """Return the seed publisher and, when rviz2 is installed and wanted, RViz."""
    labels = LaunchConfiguration('labels').perform(context).strip().strip('[]')
    actions = [Node(
        package=PACKAGE,
        executable='seed_publisher',
        name='seed_publisher',
        namespace=LaunchConfiguration('namespace'),
        parameters=[{
            'clip': LaunchConfiguration('clip'),
            'label': LaunchConfiguration('seed_label'),
            'seed_duration_s': float(LaunchConfiguration('seed_duration_s').perform(context)),
            'control_labels': [label.strip() for label in labels.split(',') if label.strip()] or [''],
            'control_period_s': float(LaunchConfiguration('label_period_s').perform(context)),
        }],
        output='screen',
    )]
    wants_rviz = LaunchConfiguration('rviz').perform(context).lower() in ('true', '1')
    if wants_rviz and not _installed('rviz2'):
        actions.append(LogInfo(msg='rviz2 is not installed: the demo runs without RViz '
                                   '(apt install ros-kilted-rviz2, or rviz:=false to silence this)'))
    elif wants_rviz:
        actions.append(Node(
            package='rviz2', executable='rviz2', name='rviz2',
            arguments=['-d', PathJoinSubstitution([FindPackageShare(PACKAGE), 'config',
                                                   'motion_synth.rviz'])],
            output='screen'))
    return actions


def generate_launch_description():
    """Declare the arguments, include motion_synth.launch.py, add the seed publisher and RViz."""
    node = IncludeLaunchDescription(
        PythonLaunchDescriptionSource(PathJoinSubstitution([FindPackageShare(PACKAGE), 'launch',
                                                            'motion_synth.launch.py'])),
        launch_arguments={name: LaunchConfiguration(name) for name in
                          ('config', 'checkpoint', 'namespace', 'use_sim_time', 'log_level')}.items())
    return LaunchDescription([
        DeclareLaunchArgument(
            'config', default_value=PathJoinSubstitution([FindPackageShare(PACKAGE), 'config',
                                                         'motion_synth.yaml'])),
        DeclareLaunchArgument('checkpoint', default_value=''),
        DeclareLaunchArgument('namespace', default_value=''),
        DeclareLaunchArgument('use_sim_time', default_value='false'),
        DeclareLaunchArgument('log_level', default_value='info'),
        DeclareLaunchArgument('clip', default_value='', description="motion file to replay; '' = pybullet's"),
        DeclareLaunchArgument('seed_label', default_value='walk', description='pybullet clip to replay'),
        DeclareLaunchArgument('seed_duration_s', default_value='6.0',
                              description='seconds of seed input, then the node runs alone (0 = always)'),
        DeclareLaunchArgument('labels', default_value='[run, jump, walk]',
                              description='labels to switch through after the seed'),
        DeclareLaunchArgument('label_period_s', default_value='8.0', description='seconds per label'),
        DeclareLaunchArgument('rviz', default_value='true',
                              description='start RViz (when rviz2 is installed; it is optional)'),
        node,
        OpaqueFunction(function=_seed_publisher_and_rviz),
    ])
