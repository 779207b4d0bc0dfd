#!/usr/bin/env bash
# The Fast DDS close deadlock of the PyPI ROS wheels, in isolation (motion_synth_node/ros_teardown.py):
#   bash benchmarks/dds_close_deadlock.sh            (needs g++ and `make setup`'s .venv)
# Builds dds_close_deadlock.cpp against the wheels' Fast DDS headers and library in a scratch folder
# and runs it: two JSON lines (the deadline libstdc++ hands pthread_cond_timedwait, and its answer;
# the set_listener call); set_listener_returned false with caller_cpu_s near waited_s is the
# deadlock (the caller spinning), after the callback itself had finished.
set -euo pipefail
here=$(cd "$(dirname "$0")" && pwd)
venv=${VENV:-$here/../.venv}
libs=$(echo "$venv"/lib/python3*/site-packages/ros_fastdds.libs)     # the wheel's own OpenSSL, TinyXML-2
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
g++ -std=c++17 -O1 "$here/dds_close_deadlock.cpp" -I"$venv/include" -L"$venv/lib" -lfastdds -lfastcdr \
    -pthread -Wl,--allow-shlib-undefined -o "$work/dds_close_deadlock"
LD_LIBRARY_PATH="$venv/lib:$libs" ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST timeout 30 "$work/dds_close_deadlock" \
    || true
