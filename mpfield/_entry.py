"""The ``mpfield`` script's entry point: one line, not a traceback, for a signal during the imports.

Importing the command line (click, NumPy, the commands) takes a few tenths of a second, before any
command can install its own handlers. A SIGINT there raised KeyboardInterrupt inside NumPy's import (a
traceback) and a SIGTERM ended the process without a word. :func:`main` installs handlers for those
imports only: one line ``mpfield: error: interrupted by SIGTERM while starting; nothing was written``
and exit 128 + signal (nothing can have been written yet); then it restores the handlers the
process had and runs the command, whose own handling (``cli_errors``, ``raising_stop_signals``, the run
loop's checkpoint) takes over. This module imports only the standard library.
"""

from __future__ import annotations

import os
import signal


def _stopped_while_importing(signum, frame):
    try:
        os.write(2, f"mpfield: error: interrupted by {signal.Signals(signum).name} while starting; "
                    f"nothing was written\n".encode())
    finally:
        os._exit(128 + signum)


def main(argv=None):
    """Entry point of the ``mpfield`` script (``python -m mpfield`` too)."""
    stops = (signal.SIGINT, signal.SIGTERM)
    old = {s: signal.signal(s, _stopped_while_importing) for s in stops}
    try:
        from .cli import main as cli_main
    finally:
        for s, h in old.items():
            signal.signal(s, h)
    return cli_main(argv)
