"""The lock file ``<out>.lock`` (PID and host of the writing process) that tells ``running`` from
``interrupted``, and keeps two runs from writing the same output.

The lock belongs to the file, not to its name: ``out`` is resolved first (symlinks, ``..``, a
relative spelling), so every path to one file finds the same lock."""

from __future__ import annotations

import os
import socket
from pathlib import Path

from ..errors import ConfigError


def lock_path(out) -> Path:
    """``<resolved out>.lock``: beside the file itself (a symlink's target)."""
    out = Path(out).resolve()
    return out.with_name(out.name + ".lock")


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    # a zombie (killed, not yet reaped by its parent) holds nothing any more
    try:
        with open(f"/proc/{pid}/stat") as fh:
            return fh.read().rsplit(")", 1)[1].split()[0] != "Z"
    except OSError:
        return True


def holder(out) -> int | None:
    """PID of the live process on this host holding ``out``'s lock, or None (no lock, or stale)."""
    try:
        text = lock_path(out).read_text().split()
    except OSError:
        return None
    if len(text) < 2 or not text[0].isdigit():
        return None
    pid, host = int(text[0]), text[1]
    if host != socket.gethostname():
        return pid          # cannot check another host's process: assume it is alive
    return pid if _alive(pid) else None


def acquire(out) -> Path:
    """Take the lock (replacing a stale one); ConfigError if a live process holds it."""
    p = lock_path(out)
    me = f"{os.getpid()} {socket.gethostname()}\n"
    for _ in range(2):
        try:
            fd = os.open(p, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o644)
        except PermissionError as e:
            raise ConfigError(f"output.path = '{out}' is not writable: cannot create {p} ({e.strerror})") from None
        except FileExistsError:
            pid = holder(out)
            if pid is not None and pid != os.getpid():
                raise ConfigError(f"output.path = '{out}' is being written by process {pid} "
                                  f"(lock file {p}); wait for it or stop it first") from None
            p.unlink(missing_ok=True)
            continue
        except OSError as e:          # read-only file system (/sys), no such directory, ...
            raise ConfigError(f"output.path = '{out}' is not writable: cannot create {p} ({e.strerror})") from None
        with os.fdopen(fd, "w") as fh:
            fh.write(me)
        return p
    raise ConfigError(f"output.path = '{out}': cannot take the lock file {p}")


def release(out) -> None:
    p = lock_path(out)
    try:
        if p.read_text().split()[0] == str(os.getpid()):
            p.unlink()
    except (OSError, IndexError):
        pass
