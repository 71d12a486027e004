"""The ``mpfield`` script's entry point (mpfield/_entry.py): a signal while the command line is still
being imported is answered with one line and exit 128 + signal, not a traceback or silence."""

from __future__ import annotations

import signal
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]

# The signal is sent from inside the import of click, which the command line needs and the entry point
# does not: the moment of the interruption is then certain, not a race against a timer.
SCRIPT = textwrap.dedent("""
    import builtins, os, signal, sys
    real, sent = builtins.__import__, []
    def imp(name, *a, **k):
        if name == "click" and not sent and SIGNUM:
            sent.append(1)
            os.kill(os.getpid(), SIGNUM)
        return real(name, *a, **k)
    builtins.__import__ = imp
    from mpfield._entry import main
    sys.argv = ["mpfield", "--version"]
    main()
""")


def _entry(signum: int) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-c", f"SIGNUM = {signum}\n" + SCRIPT], cwd=ROOT,
                          capture_output=True, text=True, timeout=120)


@pytest.mark.parametrize("signum", [signal.SIGINT, signal.SIGTERM])
def test_a_signal_while_importing_is_one_line_and_128_plus_signal(signum):
    r = _entry(int(signum))
    assert r.returncode == 128 + signum, (r.returncode, r.stderr)
    assert r.stderr == f"mpfield: error: interrupted by {signal.Signals(signum).name} while starting; nothing was written\n"
    assert r.stdout == ""


def test_without_a_signal_the_command_runs_and_the_handlers_are_given_back():
    r = _entry(0)
    assert r.returncode == 0 and r.stdout.startswith("mpfield, version "), r.stderr
    # handlers of the process's own set before the entry point (not the defaults, which a background
    # job of a shell does not have: its SIGINT is ignored from the start) must be the ones it runs with
    code = ("def mine(*a): pass\n"
            "import signal; from mpfield import _entry; import mpfield.cli as c; "
            "signal.signal(signal.SIGTERM, mine); signal.signal(signal.SIGINT, mine); "
            "c.main = lambda argv=None: print(signal.getsignal(signal.SIGTERM) is mine, "
            "signal.getsignal(signal.SIGINT) is mine); _entry.main()")
    r = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, timeout=120)
    assert r.returncode == 0 and r.stdout.split() == ["True", "True"], (r.stdout, r.stderr)


def test_importing_mpfield_imports_neither_numpy_nor_click():
    """What keeps the unprotected window short: the package itself imports only the standard library."""
    code = "import sys, mpfield, mpfield._entry; print('numpy' in sys.modules, 'click' in sys.modules)"
    r = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, timeout=120)
    assert r.stdout.split() == ["False", "False"], r.stderr
    code = "import mpfield; print(mpfield.Config.__name__)"
    r = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, timeout=120)
    assert r.stdout.strip() == "Config", r.stderr
