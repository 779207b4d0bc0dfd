"""colcon treats this as a standard ament_python package: pytest runs the tests, one executable per name.

Uses colcon itself (pinned in requirements.txt; a ROS install has it too): its
own pytest detection on setup.py, and real ``colcon build`` / ``colcon test``
runs in scratch workspaces. Skips where colcon is not installed.
"""
import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

pytest.importorskip('colcon_core')

from colcon_core.task.python.test.pytest import PytestPythonTestingStep  # noqa: E402
from colcon_python_setup_py.package_identification.python_setup_py import (  # noqa: E402
    get_setup_information,
)

REPO = Path(__file__).resolve().parents[1]
PACKAGE = 'motion_synth_node'
EXECUTABLES = {'motion_synth_node': 'motion_synth_node.node',
               'seed_publisher': 'motion_synth_node.seed_publisher'}
# what `colcon build` needs of the package, and the tests for `colcon test`
SOURCES = ('setup.py', 'setup.cfg', 'package.xml', 'requirements.txt', 'ruff.toml', 'resource', 'launch',
           'config', 'motion_synth_node', 'test')


def test_colcon_picks_pytest_for_colcon_test():
    """colcon test runs pytest only if setup.py declares it (else unittest finds 0 tests)."""
    setup_py_data = get_setup_information(REPO / 'setup.py')
    assert PytestPythonTestingStep().match(None, None, setup_py_data), setup_py_data.get('extras_require')


def colcon(workspace: Path, *args: str) -> str:
    env = {**os.environ, 'COLCON_HOME': str(workspace / '.colcon')}     # no user colcon defaults
    result = subprocess.run([sys.executable, '-m', 'colcon', *args], cwd=workspace, capture_output=True,
                            text=True, timeout=300, env=env)
    assert result.returncode == 0, result.stdout + result.stderr
    return result.stdout


def workspace_with_the_package(root: Path) -> Path:
    source = root / 'src' / PACKAGE
    source.mkdir(parents=True)
    for name in SOURCES:
        path = REPO / name
        if path.is_dir():
            shutil.copytree(path, source / name, ignore=shutil.ignore_patterns('__pycache__', '*.egg-info'))
        else:
            shutil.copy2(path, source / name)
    return root


def assert_console_script(path: Path, name: str):
    """``path`` is a Python console script running ``name``'s entry point, not a shell wrapper."""
    assert path.is_file() and os.access(path, os.X_OK), path
    text = path.resolve().read_text()
    assert re.match(r'#!\S*python', text), text[:200]
    assert f"'console_scripts','{name}'" in text or f'from {EXECUTABLES[name]} import main' in text, text


@pytest.fixture(scope='module')
def built(tmp_path_factory):
    """Workspaces built by ``colcon build`` and ``colcon build --symlink-install``."""
    spaces = {}
    for mode in ('copy', 'symlink'):
        workspace = workspace_with_the_package(tmp_path_factory.mktemp(f'colcon_{mode}'))
        colcon(workspace, 'build', *(['--symlink-install'] if mode == 'symlink' else []))
        spaces[mode] = workspace
    return spaces


def test_both_build_modes_install_the_same_console_scripts(built):
    for name in EXECUTABLES:
        installed = {mode: workspace / 'install' / PACKAGE / 'lib' / PACKAGE / name
                     for mode, workspace in built.items()}
        for path in installed.values():
            assert_console_script(path, name)
        # the same script, but for the shebang and the version pin
        copied, linked = (re.sub(r'==[0-9.]+', '', path.resolve().read_text()).splitlines()[1:]
                          for path in installed.values())
        assert copied == linked


def test_the_pip_install_has_the_same_executables():
    prefix = Path(os.environ['AMENT_PREFIX_PATH'].split(os.pathsep)[0])
    for name in EXECUTABLES:
        path = prefix / 'lib' / PACKAGE / name
        if not path.is_file():
            pytest.skip(f'{path} missing: not a pip install (colcon test runs from the install space)')
        assert_console_script(path, name)


def test_colcon_test_runs_pytest_and_test_result_counts_it(built):
    workspace = built['copy']
    # a quick selection: CI (.ci/run) runs the whole default suite through colcon test
    colcon(workspace, 'test', '--pytest-args', 'test/test_package_xml.py', '-k', 'manifest or resolves')
    assert (workspace / 'build' / PACKAGE / 'pytest.xml').is_file(), 'colcon test ran no pytest'
    summary = colcon(workspace, 'test-result', '--verbose')
    assert 'Summary: 2 tests, 0 errors, 0 failures, 0 skipped' in summary, summary
