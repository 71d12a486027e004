"""SIGTERM / SIGINT turned into a flag that long loops check between units of work.

One class for the two places that need it: the run loop (:mod:`mpfield.runner`, which checkpoints
and stops at the next step) and the sweep coordinator (:mod:`mpfield.sweep.runner`, which also
forwards the signal to its worker processes). Handlers are installed only in the main thread
(Python allows no other) and restored on exit.
"""

from __future__ import annotations

import signal
import threading
from typing import Callable

__all__ = ["StopSignals"]

STOP_SIGNALS = (signal.SIGTERM, signal.SIGINT)


class StopSignals:
    """Context manager recording the first SIGTERM/SIGINT in ``signum``.

    Parameters
    ----------
    enabled : bool
        False installs nothing (e.g. a run inside a sweep worker, whose parent handles signals).
    on_signal : callable(signum), optional
        Called on every signal received, after ``signum`` is set (e.g. to forward it).
    """

    def __init__(self, enabled: bool = True, on_signal: Callable[[int], None] | None = None):
        self.enabled = enabled and threading.current_thread() is threading.main_thread()
        self.on_signal = on_signal
        self.signum: int | None = None
        self._old = {}

    def _handler(self, signum, frame):
        if self.signum is None:
            self.signum = signum
        if self.on_signal is not None:
            self.on_signal(signum)

    def __enter__(self):
        if self.enabled:
            for s in STOP_SIGNALS:
                self._old[s] = signal.signal(s, self._handler)
        return self

    def __exit__(self, *exc):
        for s, h in self._old.items():
            signal.signal(s, h)
        self._old.clear()
