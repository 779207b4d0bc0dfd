"""The ``motion-synth`` command: one entry point, one subcommand per job.

Each subcommand lives in its own module, which provides
``register(subparsers)`` adding its parser and setting ``func`` (a callable
taking the parsed arguments and returning an exit code). Heavy imports
(torch, rclpy) belong inside those functions so ``--help`` stays fast.
"""
import argparse
import importlib
import sys

from motion_synth_node.errors import MotionSynthError

# Modules providing subcommands, in the order ``--help`` lists them.
SUBCOMMAND_MODULES = (
    'motion_synth_node.data.cli',
    'motion_synth_node.training.cli',
    'motion_synth_node.evaluation.cli',
    'motion_synth_node.demo',
    'motion_synth_node.bag.cli',
)


def build_parser():
    """Return the top-level argument parser with every subcommand registered."""
    parser = argparse.ArgumentParser(
        prog='motion-synth',
        description='Human motion synthesis (Attention WGAN-GP): data, training, '
                    'evaluation and demos. Run `motion-synth SUBCOMMAND --help` for details.')
    subparsers = parser.add_subparsers(dest='command', metavar='SUBCOMMAND')
    for module_name in SUBCOMMAND_MODULES:
        importlib.import_module(module_name).register(subparsers)
    return parser


def main(argv=None):
    """Run ``motion-synth``; return the process exit code."""
    parser = build_parser()
    argv = list(sys.argv[1:] if argv is None else argv)
    if '--ros-args' in argv:          # launch_ros appends ROS arguments; rclpy reads them from sys.argv
        argv = argv[:argv.index('--ros-args')]
    args = parser.parse_args(argv)
    if not getattr(args, 'func', None):
        parser.print_help()
        return 2
    try:
        return int(args.func(args) or 0)
    except KeyboardInterrupt:
        return 130
    except MotionSynthError as error:
        print(f'motion-synth {args.command}: error: {error}', file=sys.stderr)
        return 1


if __name__ == '__main__':
    sys.exit(main())
