"""mpfield.signals.StopSignals: the first signal is recorded, every one forwarded, handlers restored."""

import os
import signal
import threading

from mpfield.signals import StopSignals


def test_records_first_signal_forwards_all_and_restores():
    before = signal.getsignal(signal.SIGTERM), signal.getsignal(signal.SIGINT)
    seen = []
    with StopSignals(on_signal=seen.append) as stop:
        assert stop.signum is None
        os.kill(os.getpid(), signal.SIGTERM)
        os.kill(os.getpid(), signal.SIGINT)
    assert stop.signum == signal.SIGTERM                 # the first one
    assert seen == [signal.SIGTERM, signal.SIGINT]       # every one
    assert (signal.getsignal(signal.SIGTERM), signal.getsignal(signal.SIGINT)) == before


def test_disabled_and_off_main_thread_install_nothing():
    before = signal.getsignal(signal.SIGTERM)
    with StopSignals(enabled=False):
        assert signal.getsignal(signal.SIGTERM) is before
    got = []

    def worker():
        with StopSignals() as s:          # would raise ValueError if it tried to install handlers
            got.append((s.enabled, signal.getsignal(signal.SIGTERM) is before))
    t = threading.Thread(target=worker)
    t.start()
    t.join()
    assert got == [(False, True)]
