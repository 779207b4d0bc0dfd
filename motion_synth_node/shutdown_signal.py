"""Ctrl-C that ends an executable cleanly, also when it arrives twice.

One Ctrl-C under ``ros2 launch`` reaches a node twice: the terminal sends
SIGINT to the whole process group, and launch forwards its own SIGINT to each
process. rclpy's default handler (or Python's KeyboardInterrupt) then fires in
the middle of the shutdown that the first one started, and the process dies
with exit code -2. :class:`ShutdownSignal` takes SIGINT and SIGTERM instead:
the first asks for a shutdown, repeats within ``grace_s`` are ignored, and a
signal after that (a user pressing Ctrl-C again at a stuck shutdown) raises
KeyboardInterrupt. At exit both signals are ignored: Python's finalisation
resets handled signals to their default action, so the second SIGINT of a
Ctrl-C, arriving a few milliseconds after a fast shutdown, would otherwise
kill the exiting process (exit code -2). Use it with
``rclpy.init(signal_handler_options=SignalHandlerOptions.NO)``.
"""
from __future__ import annotations

import atexit
import signal
import time


class ShutdownSignal:
    """Handle SIGINT and SIGTERM in the main thread: a clean, single shutdown request.

    ``requested`` turns true on the first signal; the main loop checks it. With
    ``interrupt=True`` the first signal also raises KeyboardInterrupt (to leave
    sleeps and waits); repeats within ``grace_s`` never do.
    """

    def __init__(self, interrupt: bool = False, grace_s: float = 2.0,
                 signals=(signal.SIGINT, signal.SIGTERM)):
        self.interrupt = interrupt
        self.grace_s = grace_s
        self.first_at: float | None = None
        self.signals = tuple(signals)
        for number in self.signals:
            signal.signal(number, self._on_signal)
        atexit.register(self._ignore_signals)

    @property
    def requested(self) -> bool:
        """Whether a shutdown was asked for."""
        return self.first_at is not None

    def _on_signal(self, number, frame):
        now = time.monotonic()
        if self.first_at is None:
            self.first_at = now
            if self.interrupt:
                raise KeyboardInterrupt
        elif now - self.first_at > self.grace_s:
            raise KeyboardInterrupt

    def _ignore_signals(self):
        for number in self.signals:
            signal.signal(number, signal.SIG_IGN)
