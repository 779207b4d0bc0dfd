#!/usr/bin/env bash
# Create or reuse .venv and install the pinned dependencies and this package.
# Needs only Python 3.11 on the machine. Idempotent: a second run is quick.
set -euo pipefail
cd "$(dirname "$0")/.."
PYTHON=${PYTHON:-python3.11}
command -v "$PYTHON" >/dev/null 2>&1 || PYTHON=python3
if ! "$PYTHON" -c 'import sys; assert sys.version_info[:2] == (3, 11)' 2>/dev/null; then
    echo "error: Python 3.11 is required (the ROS 2 wheels are built for it); set PYTHON=/path/to/python3.11" >&2
    exit 1
fi
[ -x .venv/bin/python ] || "$PYTHON" -m venv .venv
touch .venv/COLCON_IGNORE    # a colcon workspace holding this checkout must not crawl the venv
stamp=.venv/.motion_synth_installed
want=$(cat requirements.txt setup.py setup.cfg package.xml | sha256sum | cut -d' ' -f1)
if [ ! -f "$stamp" ] || [ "$(cat "$stamp")" != "$want" ]; then
    .venv/bin/python -m pip install --quiet --upgrade pip
    .venv/bin/python -m pip install --quiet -r requirements.txt
fi
# Reinstall the package itself every time: data_files (launch/, config/, the
# lib/<package>/ executables, the ament index entry) are copied into the prefix.
.venv/bin/python -m pip install --quiet --no-deps --no-build-isolation -e .
echo "$want" > "$stamp"
