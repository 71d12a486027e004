"""SIGTERM / SIGINT turned into a flag that long loops check between units of work.

One class for the two places that need it: the run loop (:mod:`mpfield.runner`, which checkpoints
and stops at the next step) and the sweep coordinator (:mod:`mpfield.sweep.execute`, which also
forwards the signal to its worker processes). Handlers are installed only in the main thread
(Python allows no other) and restored on exit.
"""

from __future__ import annotations

import contextlib
import signal
import threading
from typing import Callable

__all__ = ["StopRequested", "StopSignals", "raising_stop_signals"]

STOP_SIGNALS = (signal.SIGTERM, signal.SIGINT)


class StopRequested(KeyboardInterrupt):
    """SIGTERM / SIGINT raised at once (start-up, before a run has anything to checkpoint).

    A KeyboardInterrupt, so that no ``except Exception`` swallows it; ``signum`` is the signal.
    """

    def __init__(self, signum: int):
        self.signum = signum
        super().__init__(signal.Signals(signum).name)


def _raise(signum, frame):
    raise StopRequested(signum)


@contextlib.contextmanager
def raising_stop_signals():
    """While inside, SIGTERM as well as SIGINT raise :class:`StopRequested` (main thread only; the
    previous handlers are restored on exit): a command stopped while it starts (imports, config,
    JIT warm-up) exits 128 + signum with one line, not silently or with click's "Aborted!"."""
    old = {}
    if threading.current_thread() is threading.main_thread():
        for s in STOP_SIGNALS:
            old[s] = signal.signal(s, _raise)
    try:
        yield
    finally:
        for s, h in old.items():
            signal.signal(s, h)


class StopSignals:
    """Context manager recording the first SIGTERM/SIGINT in ``signum``.

    Parameters
    ----------
    enabled : bool
        False installs nothing (e.g. a run inside a sweep worker, whose parent handles signals).
    on_signal : callable(signum), optional
        Called on every signal received, after ``signum`` is set (e.g. to forward it).
    immediate : bool
        While True, a signal raises :class:`StopRequested` at once instead of only being recorded
        (a run's start-up, before its output exists); set it to False when the loop that checks
        ``signum`` takes over. A signal recorded before the switch is kept.
    """

    def __init__(self, enabled: bool = True, on_signal: Callable[[int], None] | None = None,
                 immediate: bool = False):
        self.enabled = enabled and threading.current_thread() is threading.main_thread()
        self.on_signal = on_signal
        self.immediate = immediate
        self.signum: int | None = None
        self._old = {}

    def _handler(self, signum, frame):
        if self.signum is None:
            self.signum = signum
        if self.on_signal is not None:
            self.on_signal(signum)
        if self.immediate:
            raise StopRequested(signum)

    def __enter__(self):
        if self.enabled:
            for s in STOP_SIGNALS:
                self._old[s] = signal.signal(s, self._handler)
        return self

    def __exit__(self, *exc):
        for s, h in self._old.items():
            signal.signal(s, h)
        self._old.clear()
