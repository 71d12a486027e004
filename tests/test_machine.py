"""mpfield.machine: CPU model, cores, memory and the default thread count of a run."""

from __future__ import annotations

import os

import pytest

from mpfield import ConfigError, machine, runner


def test_the_queries_answer_on_this_machine():
    assert isinstance(machine.cpu_model(), str) and machine.cpu_model()
    assert machine.cores() >= 1
    mem = machine.available_memory()
    assert mem is None or mem > 0


def test_set_threads_keeps_the_count_for_none_and_refuses_a_count_out_of_range():
    import numba
    before = numba.get_num_threads()
    machine.set_threads(None)
    assert numba.get_num_threads() == before
    with pytest.raises(ConfigError, match="--threads = 0 is invalid"):
        machine.set_threads(0)
    with pytest.raises(ConfigError, match="NUMBA_NUM_THREADS"):
        machine.set_threads(numba.config.NUMBA_NUM_THREADS + 1)


def test_default_threads_leave_the_busy_cores(monkeypatch):
    import numba
    monkeypatch.setattr(numba.config, "NUMBA_NUM_THREADS", 8)
    monkeypatch.setattr(os, "sched_getaffinity", lambda pid: {0, 1})
    monkeypatch.setattr(machine, "_runnable_others", lambda: 1)
    monkeypatch.setattr(os, "getloadavg", lambda: (1.1, 1.0, 0.9))       # one core busy
    assert machine.default_threads() == 1
    monkeypatch.setattr(os, "getloadavg", lambda: (0.05, 0.0, 0.0))
    assert machine.default_threads() == 2
    monkeypatch.setattr(os, "getloadavg", lambda: (7.0, 7.0, 7.0))
    assert machine.default_threads() == 1
    # the average still holds a run that just ended here, but nothing else is runnable now
    monkeypatch.setattr(os, "getloadavg", lambda: (2.0, 1.0, 0.5))
    monkeypatch.setattr(machine, "_runnable_others", lambda: 0)
    assert machine.default_threads() == 2
    assert "threads" in runner.run.__doc__ and "default_threads" in runner.run.__doc__
