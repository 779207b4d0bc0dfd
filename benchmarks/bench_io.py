"""What every benchmark script records about its run and how it writes its JSON (ROS-free, stdlib only).

Imported by the scripts of this folder (run as ``.venv/bin/python benchmarks/NAME.py``, so the folder
is on ``sys.path``).
"""
from __future__ import annotations

import json
import os
import platform
import sys
from pathlib import Path


def command(script: str) -> str:
    """Return the command line that reproduces this run: ``.venv/bin/python benchmarks/SCRIPT ARGS``."""
    return ' '.join(['.venv/bin/python', f'benchmarks/{script}', *sys.argv[1:]])


def machine(load_before: tuple | None = None, **extra) -> dict:
    """Return the CPU count, platform and load average (before and after when ``load_before`` is given)."""
    now = [round(x, 2) for x in os.getloadavg()]
    loads = ({'load_average': now} if load_before is None else
             {'load_average_before': [round(x, 2) for x in load_before], 'load_average_after': now})
    return {'cpu_count': os.cpu_count(), 'platform': platform.platform(), **extra, **loads}


def emit(results: dict, out: str | Path | None) -> None:
    """Print ``results`` as indented JSON and write the same text to ``out`` when given."""
    text = json.dumps(results, indent=2) + '\n'
    if out:
        Path(out).write_text(text)
    print(text)
