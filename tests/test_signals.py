"""mpfield.signals.StopSignals: the first signal is recorded, every one forwarded, handlers restored."""

import os
import signal
import threading

from mpfield.signals import StopSignals


def test_records_first_signal_forwards_all_and_restores():
    before = signal.getsignal(signal.SIGTERM)
    seen = []
    with StopSignals(on_signal=seen.append) as stop:
        assert stop.signum is None
        os.kill(os.getpid(), signal.SIGTERM)
        os.kill(os.getpid(), signal.SIGINT)
    assert stop.signum == signal.SIGTERM                 # the first one
    assert seen == [signal.SIGTERM, signal.SIGINT]       # every one
    assert signal.getsignal(signal.SIGTERM) is before
    assert signal.getsignal(signal.SIGINT) is signal.default_int_handler


def test_disabled_and_off_main_thread_install_nothing():
    with StopSignals(enabled=False):
        assert signal.getsignal(signal.SIGTERM) is signal.SIG_DFL
    got = []
    t = threading.Thread(target=lambda: got.append(StopSignals().enabled))
    t.start()
    t.join()
    assert got == [False]
