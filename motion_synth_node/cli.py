"""The ``motion-synth`` command: one entry point, one subcommand per job.

Each subcommand lives in its own module, which provides
``register(subparsers)`` adding its parser and setting ``func`` (a callable
taking the parsed arguments and returning an exit code). Heavy imports
(torch, rclpy) belong inside those functions so ``--help`` stays fast.
"""
from __future__ import annotations

import argparse
import importlib
import math
import sys
from pathlib import Path

from motion_synth_node.errors import MotionSynthError

# Modules providing subcommands, in the order ``--help`` lists them.
SUBCOMMAND_MODULES = (
    'motion_synth_node.data.cli',
    'motion_synth_node.training.cli',
    'motion_synth_node.evaluation.cli',
    'motion_synth_node.demo',
    'motion_synth_node.bag.cli',
)


def output_folder(text: str) -> str:
    """Check a ``--out DIR`` for argparse: refused at once when a file (not a folder) is in the way."""
    if Path(text).exists() and not Path(text).is_dir():
        raise argparse.ArgumentTypeError(f'{text} is a file, not a folder')
    return text


def number(kind=float, above: float | None = None, at_least: float | None = None):
    """Return an argparse type: ``kind`` (float or int), finite, ``> above`` and ``>= at_least``."""
    def parse(text: str):
        try:
            value = kind(text)
        except ValueError:
            raise argparse.ArgumentTypeError(
                f'{text!r} is not a {"number" if kind is float else "whole number"}') from None
        if not math.isfinite(value) or (above is not None and value <= above) or \
                (at_least is not None and value < at_least):
            bound = f'> {above:g}' if above is not None else f'>= {at_least:g}'
            raise argparse.ArgumentTypeError(f'{text} must be a finite number {bound}')
        return value
    return parse


POSITIVE = number(float, above=0.0)
NON_NEGATIVE = number(float, at_least=0.0)
AT_LEAST_ONE = number(int, at_least=1)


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
