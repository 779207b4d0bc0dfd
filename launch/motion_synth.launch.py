"""Start the motion_synth lifecycle node with config/motion_synth.yaml.

    ros2 launch motion_synth_node motion_synth.launch.py
    ros2 launch motion_synth_node motion_synth.launch.py namespace:=avatar checkpoint:=/models/m.safetensors

Arguments: config (parameter file), checkpoint ('' keeps the file's value:
the shipped default model), namespace, use_sim_time, log_level. The node
configures and activates itself (its ``autostart`` parameter); lifecycle
tools can still drive it (``ros2 lifecycle set /motion_synth deactivate``).
"""
from launch.actions import DeclareLaunchArgument, OpaqueFunction
from launch.substitutions import LaunchConfiguration, PathJoinSubstitution
from launch_ros.actions import LifecycleNode
from launch_ros.substitutions import FindPackageShare

from launch import LaunchDescription

PACKAGE = 'motion_synth_node'


def _node(context):
    """Return the node action; ``checkpoint`` overrides the config file only when given."""
    use_sim_time = LaunchConfiguration('use_sim_time').perform(context).lower() in ('true', '1')
    overrides = {'use_sim_time': use_sim_time}
    checkpoint = LaunchConfiguration('checkpoint').perform(context)
    if checkpoint:
        overrides['checkpoint'] = checkpoint
    return [LifecycleNode(
        package=PACKAGE,
        executable='motion_synth_node',
        name='motion_synth',
        namespace=LaunchConfiguration('namespace'),
        parameters=[LaunchConfiguration('config'), overrides],
        arguments=['--ros-args', '--log-level', LaunchConfiguration('log_level')],
        output='screen',
        emulate_tty=True,
    )]


def generate_launch_description():
    """Declare the arguments and the node."""
    return LaunchDescription([
        DeclareLaunchArgument(
            'config', default_value=PathJoinSubstitution([FindPackageShare(PACKAGE), 'config',
                                                         'motion_synth.yaml']),
            description='parameter file of the node'),
        DeclareLaunchArgument('checkpoint', default_value='',
                              description="model checkpoint; '' = the config's (the shipped default model)"),
        DeclareLaunchArgument('namespace', default_value='', description='namespace of the node and topics'),
        DeclareLaunchArgument('use_sim_time', default_value='false', description='use /clock'),
        DeclareLaunchArgument('log_level', default_value='info', description='debug, info, warn, error'),
        OpaqueFunction(function=_node),
    ])
