#!/usr/bin/env bash
# The default test suite the ROS way: this checkout copied into a scratch colcon
# workspace, `colcon build --symlink-install`, `colcon test`, `colcon test-result
# --verbose`, with colcon from .venv (requirements.txt). Fails on any test
# failure. Extra pytest arguments: PYTEST_ARGS='-x test/test_node.py'.
set -euo pipefail
cd "$(dirname "$0")/.."
repo=$PWD
ws=$(mktemp -d "${TMPDIR:-/tmp}/motion_synth_colcon.XXXXXX")
trap 'rm -rf "$ws"' EXIT
mkdir -p "$ws/src/motion_synth_node"
git ls-files -co --exclude-standard -z | tar -c --null -T - -f - | tar -x -C "$ws/src/motion_synth_node"
source .venv/bin/activate
cd "$ws"
python -m colcon build --symlink-install --event-handlers console_cohesion+
# shellcheck disable=SC2086 # PYTEST_ARGS is a list of words
python -m colcon test --return-code-on-test-failure --event-handlers console_direct+ \
    ${PYTEST_ARGS:+--pytest-args $PYTEST_ARGS}
python -m colcon test-result --verbose
echo "colcon test passed (workspace $ws, from $repo)"
