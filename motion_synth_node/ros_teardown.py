"""A bounded ROS teardown: a process closing its last node ends, even when Fast DDS deadlocks there.

Destroying a context's last node makes rmw_fastrtps destroy the DDS participant, which starts
with ``DomainParticipant::set_listener(nullptr)``: that call waits until no discovery callback of
the participant is running. In the Fast DDS of the PyPI ROS wheels (ros-fastdds 3.2.3, built
against glibc 2.17, so libstdc++ has no ``pthread_cond_clockwait``) the wait cannot work:
libstdc++ moves its "forever" deadline (``steady_clock::time_point::max()``) onto the system
clock, where it overflows to a negative time with negative nanoseconds, and
``pthread_cond_timedwait`` refuses that (EINVAL) without releasing the mutex. The caller spins
at 100 % CPU holding the mutex that the running callback needs to finish, for good, with the
Python GIL held (no signal handler or thread of the process runs again). A remote participant
appearing or leaving while a process closes (another node starting or stopping, all of a launch
file's nodes stopping at once) is enough; ``benchmarks/dds_close_deadlock.sh`` shows it in
isolation. A ROS install built against a newer glibc waits properly.

:func:`wait_for_quiet_graph` makes the deadlock rarer: called before the teardown, it waits until
the node's view of the ROS graph, which discovery callbacks update, has stopped changing.
:func:`bounded_teardown` runs a teardown under a watchdog outside the process (``sh``, in a
session of its own so that Ctrl-C does not stop it): a teardown not done within ``timeout_s``
is named on stderr and the process killed (SIGKILL: nothing else stops a thread spinning in
native code); a teardown that returns stops the watchdog. ROS-free itself.
"""
from __future__ import annotations

import math
import os
import shutil
import signal
import subprocess
import sys
import time
from contextlib import contextmanager
from pathlib import Path

#: seconds a ROS teardown may take before the process is killed
TEARDOWN_TIMEOUT_S = 5.0
#: at most this long the node, the seed publisher and ``bag`` play/record wait for a quiet graph as
#: they exit (a launch file's nodes stop together); BackgroundNode clients wait up to 3 s
EXIT_QUIET_WAIT_S = 1.5


def _watchdog(what: str, timeout_s: float, pid: int | None = None) -> subprocess.Popen | None:
    """Start the watchdog shell of :func:`bounded_teardown`; None (with a warning) where none can start.

    The shell reaps its own ``sleep``; SIGTERM ends both. A ``sleep`` that fails ends it too, so
    a watchdog that cannot time never kills. Where ``/proc`` tells (Linux), it kills only while
    ``pid`` (this process) is still its parent: a process that ended without stopping it (killed
    from outside) leaves its PID free for another, which must not be killed; and time a process
    spends stopped (Ctrl-Z, SIGSTOP) does not count: seen stopped, its countdown starts again.
    """
    shell = shutil.which('sh')
    if shell is None:
        return None
    pid = os.getpid() if pid is None else pid
    message = (f'{what}: the ROS teardown has not returned within {timeout_s:g} s: Fast DDS deadlocked '
               'destroying its participant (a discovery callback ran as it closed; docs/node.md, '
               f'Behaviour); killing process {pid}')
    # counted in slices of <= 0.2 s; with /proc of this PID namespace (its first field is the shell's own
    # PID), each slice checks that ``pid`` is still the shell's parent and restarts the count while
    # ``pid`` is stopped (state T or t: the fields after "(name) " of /proc/PID/stat)
    slices = max(1, math.ceil(timeout_s / 0.2))
    fields = 'l=${l##*) } && set -- $l'
    script = (f"exec 3>&2 2>/dev/null; trap 'kill $s; wait $s; exit 0' TERM; proc=0; "
              'if read -r l < /proc/$$/stat && [ "${l%% *}" = "$$" ]; then proc=1; fi; n=0; '
              f'while [ $n -lt {slices} ]; do sleep {timeout_s / slices:.3f} & s=$!; wait $s || exit 0; '
              f'n=$((n + 1)); if [ $proc = 1 ]; then read -r l < /proc/$$/stat && {fields} && '
              f'[ "$2" = {pid} ] || exit 0; if read -r l < /proc/{pid}/stat && {fields} && '
              '[ "$1" = T -o "$1" = t ]; then n=0; fi; fi; done; '
              f'kill -0 {pid} || exit 0; printf "%s\\n" "$0" >&3; kill -KILL {pid}')
    try:
        return subprocess.Popen([shell, '-c', script, message], stdin=subprocess.DEVNULL,
                                stdout=subprocess.DEVNULL, start_new_session=True)
    except OSError as error:
        print(f'{what}: warning: no teardown watchdog ({error}); a Fast DDS close deadlock would hang',
              file=sys.stderr)
        return None


def _program() -> str:
    """Return this program's name: the script, or the package of ``python -m PACKAGE``."""
    path = Path(sys.argv[0] or 'python')
    return path.parent.name if path.name == '__main__.py' else path.name


@contextmanager
def bounded_teardown(what: str | None = None, timeout_s: float = TEARDOWN_TIMEOUT_S):
    """Run the block (destroy the last node, shut the context down); kill the process if it hangs.

    Args:
        what: the name in the message (default: this program's name).
        timeout_s: how long the block may take.

    """
    watchdog = _watchdog(what or _program(), timeout_s)
    try:
        yield
    finally:
        if watchdog is not None:
            watchdog.terminate()                             # the shell ends its sleep, reaps it, exits
            try:
                watchdog.wait(timeout=2.0)
            except subprocess.TimeoutExpired:
                os.killpg(watchdog.pid, signal.SIGKILL)
                watchdog.wait()


def wait_for_quiet_graph(node, quiet_s: float = 0.3, timeout_s: float = 3.0):
    """Wait (at most ``timeout_s``) until the ROS graph ``node`` sees has not changed for ``quiet_s``.

    Its changes come from DDS discovery callbacks, the ones Fast DDS's close deadlock needs; they
    come in bursts when another process stops or starts, as at the end of a launch or a test.
    """
    def graph():
        try:
            return (sorted(node.get_node_names_and_namespaces()),
                    sorted((name, tuple(types)) for name, types in node.get_topic_names_and_types()))
        except Exception:  # noqa: BLE001 - a node or context already shut down: nothing to wait for
            return None

    start = time.monotonic()
    last, since = graph(), start
    while last is not None and time.monotonic() - start < timeout_s and time.monotonic() - since < quiet_s:
        time.sleep(0.05)
        now = graph()
        if now != last:
            last, since = now, time.monotonic()
