"""The installed package is where ROS tools look for it."""
import os
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]


def test_ament_index_finds_the_share_directory():
    from ament_index_python.packages import get_package_share_directory
    share = Path(get_package_share_directory('motion_synth_node'))
    assert (share / 'package.xml').is_file()
    for folder in ('config', 'launch'):
        for path in (REPO / folder).rglob('*'):
            if path.is_file() and '__pycache__' not in path.parts:
                installed = share / path.relative_to(REPO)
                assert installed.is_file(), f'{installed} missing: re-run scripts/setup_env.sh'


@pytest.mark.parametrize('executable', ['motion_synth_node', 'seed_publisher'])
def test_executables_are_in_lib_package(executable):
    prefix = Path(os.environ['AMENT_PREFIX_PATH'].split(os.pathsep)[0])
    path = prefix / 'lib' / 'motion_synth_node' / executable
    assert path.is_file(), f'{path} missing: ros2 run / launch_ros Node look there'
    assert os.access(path, os.X_OK)


def test_cli_help_lists_subcommands():
    result = subprocess.run([sys.executable, '-m', 'motion_synth_node.cli', '--help'],
                            capture_output=True, text=True, check=True)
    listed = {line.split()[0] for line in result.stdout.splitlines()
              if line.startswith('    ') and line.strip()}
    assert listed >= {'data', 'train', 'evaluate', 'report', 'compare', 'demo', 'bag'}, result.stdout
