"""What both executables (the node, the seed publisher) do on start-up with their ROS arguments.

``rclpy.init`` raises on a ``--params-file`` that is missing or not valid YAML, and rclpy ignores
without a word a parameter override that the node never declares (a typo such as ``fsp:=60``) and
any argument outside ``--ros-args``: here each becomes one clear line.
"""
from __future__ import annotations

import sys

import rclpy
from rclpy.signals import SignalHandlerOptions

IGNORED_PREFIXES = ('qos_overrides.',)      # declared by rclpy itself where a publisher allows them


def init_ros(argv: list[str], program: str) -> bool:
    """``rclpy.init`` from ``argv`` (no signal handlers); False, with an error printed, where it fails."""
    from rclpy._rclpy_pybind11 import RCLError
    from rclpy.utilities import remove_ros_args

    try:
        rclpy.init(args=argv, signal_handler_options=SignalHandlerOptions.NO)
    except RCLError as error:
        print(f'{program}: error: cannot read the ROS arguments (a --params-file that is missing or not '
              f'YAML of the ros__parameters form?): {error}', file=sys.stderr)
        return False
    leftover = remove_ros_args(argv)[1:]
    if leftover:
        print(f'{program}: warning: ignored arguments {" ".join(leftover)} (parameters go after '
              '--ros-args: -p NAME:=VALUE or --params-file FILE)', file=sys.stderr)
    return True


def unknown_parameters(node) -> list[str]:
    """Return the parameter overrides given to ``node`` that it never declared (sorted)."""
    overrides = getattr(node, '_parameter_overrides', {})   # rclpy keeps them there; no public getter
    return sorted(name for name in overrides
                  if not node.has_parameter(name) and not name.startswith(IGNORED_PREFIXES))


def warn_unknown_parameters(node, where: str):
    """Log one warning naming the overrides ``node`` ignores; ``where``: where its parameters are listed."""
    unknown = unknown_parameters(node)
    if unknown:
        node.get_logger().warning(f'unknown parameter(s) ignored: {", ".join(unknown)} '
                                  f'(the parameters: {where}, or `ros2 param list`)')
