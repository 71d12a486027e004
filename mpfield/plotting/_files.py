"""Writing a figure or movie file so that a crash or Ctrl-C never leaves a half-written file in place."""

from __future__ import annotations

import contextlib
import os
from pathlib import Path


@contextlib.contextmanager
def replaced_when_done(path):
    """Yield a temporary path beside ``path`` with the same suffix (writers infer the format from it);
    on success it is renamed over ``path`` (an existing file is replaced in one step), on any error
    or interrupt it is removed and ``path`` is left as it was."""
    path = Path(path)
    tmp = path.with_name(f".{path.stem}.{os.getpid()}.tmp{path.suffix}")
    try:
        yield tmp
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(OSError):
            tmp.unlink()
        raise
