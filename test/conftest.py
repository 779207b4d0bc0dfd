"""Test-run isolation and shared options.

Every pytest run gets a ROS_DOMAIN_ID of its own (held by a lock file, so two
runs on one machine never share one) and localhost-only discovery, so parallel
runs never see each other's topics. Children (launched nodes) inherit both.
"""
import fcntl
import os
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
_DOMAIN_LOCK = None


def _claim_domain_id():
    """Lock and return a free ROS domain id in 1..101 for this test run."""
    global _DOMAIN_LOCK
    lock_dir = Path(os.environ.get('TMPDIR', '/tmp'))
    start = os.getpid() % 101
    for offset in range(101):
        domain = 1 + (start + offset) % 101
        handle = open(lock_dir / f'motion_synth_ros_domain_{domain}.lock', 'w')
        try:
            fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            handle.close()
            continue
        _DOMAIN_LOCK = handle  # held until the process exits
        return domain
    raise RuntimeError('no free ROS_DOMAIN_ID in 1..101 on this machine')


os.environ['ROS_DOMAIN_ID'] = str(_claim_domain_id())
os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
os.environ.pop('ROS_STATIC_PEERS', None)
os.environ.setdefault('RMW_IMPLEMENTATION', 'rmw_fastrtps_cpp')
# Package look-ups (get_package_share_directory) in a venv install.
os.environ.setdefault('AMENT_PREFIX_PATH', sys.prefix)
os.environ.setdefault('MPLBACKEND', 'Agg')


def pytest_addoption(parser):
    """Add ``--run-slow`` for the suites too slow for the default run."""
    parser.addoption('--run-slow', action='store_true', default=False,
                     help='also run tests marked slow')


def pytest_configure(config):
    """Register the markers this suite uses."""
    config.addinivalue_line('markers', 'slow: longer than a few seconds; run with --run-slow')
    config.addinivalue_line('markers', 'linter: static checks (ruff, package.xml)')


def pytest_collection_modifyitems(config, items):
    """Skip slow tests unless ``--run-slow`` is given."""
    if config.getoption('--run-slow'):
        return
    skip = pytest.mark.skip(reason='slow: run with --run-slow')
    for item in items:
        if 'slow' in item.keywords:
            item.add_marker(skip)
