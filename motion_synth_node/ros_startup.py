"""What both executables (the node, the seed publisher) do on start-up with their ROS arguments.

``rclpy.init`` raises on a ``--params-file`` that is missing or not valid YAML, and rclpy ignores
without a word a parameter override that the node never declares (a typo such as ``fsp:=60``) and
any argument outside ``--ros-args``: here each becomes one clear line.
"""
from __future__ import annotations

import sys

import rclpy
from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor
from rclpy.signals import SignalHandlerOptions

IGNORED_PREFIXES = ('qos_overrides.',)      # declared by rclpy itself where a publisher allows them
HELP_FLAGS = ('-h', '--help')


def parameter_descriptor(description: str, *, low=None, high=None, step=None, read_only=False,
                         constraints='') -> ParameterDescriptor:
    """Return a ParameterDescriptor with an optional integer (int bounds) or floating-point range."""
    descriptor = ParameterDescriptor(description=description, read_only=read_only,
                                     additional_constraints=constraints)
    if isinstance(low, int) and isinstance(high, int):
        descriptor.integer_range = [IntegerRange(from_value=low, to_value=high, step=step or 1)]
    elif low is not None:
        descriptor.floating_point_range = [FloatingPointRange(from_value=float(low), to_value=float(high),
                                                              step=float(step or 0.0))]
    return descriptor


def help_requested(argv: list[str]) -> bool:
    """Whether ``argv`` asks for help: ``-h`` or ``--help`` before any ``--ros-args``."""
    own = argv[1:argv.index('--ros-args')] if '--ros-args' in argv else argv[1:]
    return any(arg in HELP_FLAGS for arg in own)


def _value_range(descriptor) -> str:
    ranges = list(descriptor.floating_point_range) or list(descriptor.integer_range)
    shown = [f'{r.from_value}..{r.to_value}' if isinstance(r.from_value, int)
             else f'{r.from_value:g}..{r.to_value:g}' for r in ranges]
    notes = shown + ([descriptor.additional_constraints] if descriptor.additional_constraints else []) \
        + (['read-only'] if descriptor.read_only else [])
    return f' ({"; ".join(notes)})' if notes else ''


def print_help(program: str, summary: str, parameters: dict, docs: str):
    """Print the usage of an executable and its parameters (name -> (default, ParameterDescriptor))."""
    lines = [f'usage: {program} [--ros-args [-p NAME:=VALUE]... [--params-file FILE] [-r FROM:=TO]...]', '',
             summary.strip().replace('``', ''), '', 'parameters (-p NAME:=VALUE), with their defaults:']
    for name, (default, descriptor) in parameters.items():
        lines.append(f'  {name} = {default!r}: {descriptor.description}{_value_range(descriptor)}')
    lines += ['', f'More: {docs}.']
    print('\n'.join(lines))


def init_ros(argv: list[str], program: str) -> bool:
    """``rclpy.init`` from ``argv`` (no signal handlers); False, with an error printed, where it fails."""
    from rclpy._rclpy_pybind11 import RCLError, UnknownROSArgsError
    from rclpy.utilities import remove_ros_args

    try:
        rclpy.init(args=argv, signal_handler_options=SignalHandlerOptions.NO)
    except UnknownROSArgsError as error:
        print(f'{program}: error: unknown ROS arguments {error} (after --ros-args: -p NAME:=VALUE, '
              f'--params-file FILE, -r FROM:=TO, --log-level LEVEL; `{program} --help` lists the parameters)',
              file=sys.stderr)
        return False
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
