"""Lint checks inside the test suite, as ament_python templates do (flake8 + pep257 roles)."""
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]


def _ruff():
    exe = Path(sys.executable).with_name('ruff')
    return str(exe) if exe.exists() else shutil.which('ruff')


@pytest.mark.linter
def test_ruff_style_and_docstrings():
    ruff = _ruff()
    assert ruff, 'ruff is not installed (it is pinned in requirements.txt)'
    result = subprocess.run([ruff, 'check', '--no-cache', '--output-format', 'concise', str(REPO)],
                            capture_output=True, text=True, cwd=REPO)
    assert result.returncode == 0, 'ruff found problems:\n' + result.stdout + result.stderr
