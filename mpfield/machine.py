"""What this machine is and has: CPU model, cores, load, memory, and numba's thread count.

Read at call time, never at import (numba is imported inside the functions that need it); each
query answers something sensible (or None) where the Linux ``/proc`` files or ``os`` calls are missing.
"""

from __future__ import annotations

import os
import platform

from .errors import ConfigError


def cpu_model() -> str:
    """The CPU's model name (``/proc/cpuinfo``; else ``platform.processor()`` or ``platform.machine()``)."""
    try:
        with open("/proc/cpuinfo") as fh:
            for line in fh:
                if line.startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def cores() -> int:
    """The cores this process may run on (``os.sched_getaffinity``; ``os.cpu_count`` where that is missing)."""
    try:
        return len(os.sched_getaffinity(0))
    except (AttributeError, OSError):          # not on Linux
        return os.cpu_count() or 1


def available_memory() -> int | None:
    """Bytes of memory available (MemAvailable of ``/proc/meminfo``), or None where unknown."""
    try:
        with open("/proc/meminfo") as fh:
            for line in fh:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except (OSError, ValueError, IndexError):
        pass
    return None


def _runnable_others() -> int | None:
    """Threads runnable right now besides the caller (``/proc/loadavg``), or None where unknown."""
    try:
        with open("/proc/loadavg") as fh:
            return max(0, int(fh.read().split()[3].split("/")[0]) - 1)
    except (OSError, IndexError, ValueError):
        return None


def default_threads() -> int:
    """Threads a run takes when none are asked for: the cores this process may run on
    (:func:`cores`) less the busy ones, at least 1 and at most ``NUMBA_NUM_THREADS``.

    Busy: the 1-minute load average, but no more than the threads runnable right now besides this
    process, so the load left by a run that just ended in this process does not count. On an idle
    2-core machine 2; beside another run 1 (with every core in use, a run's threads wait on each
    other: 18x slower was measured, 68.7 s against 3.8 s)."""
    n = cores()
    try:
        busy = int(os.getloadavg()[0] + 0.5)
    except (AttributeError, OSError):
        busy = 0
    now = _runnable_others()
    if now is not None:
        busy = min(busy, now)
    return max(1, min(n - busy, max_threads()))


def max_threads() -> int:
    """The most threads numba lets a process use: ``NUMBA_NUM_THREADS`` (by default the cores)."""
    import numba
    return int(numba.config.NUMBA_NUM_THREADS)


def set_threads(n: int | None) -> None:
    """Set numba's thread count for this process (at call time, never at import); None keeps it."""
    if n is None:
        return
    import numba
    top = max_threads()
    if not 1 <= n <= top:
        raise ConfigError(f"--threads = {n} is invalid: must be between 1 and {top} (NUMBA_NUM_THREADS)")
    numba.set_num_threads(n)
