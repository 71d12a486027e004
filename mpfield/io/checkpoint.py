"""Checkpoints ``<out stem>.ckpt.h5``: ``Simulation.state()``, the output's row counts and the resolved
config, written atomically (temp file, fsync, rename; the previous one kept as ``.prev``).

The state is stored as it is, bitwise: ``phi`` the zero-padded box buffer (any Mx, My) with ``shape``
the box sides. Checkpoints of schema 1 (no ``shape``: every box the size of its slice) still load.

Setting the environment variable ``MPFIELD_TEST_PAUSE_IN_CHECKPOINT=<seconds>`` sleeps inside every
write, after the data is in the temp file and before it is renamed, so that tests can kill a run there.
"""

from __future__ import annotations

import hashlib
import logging
import os
import time
from dataclasses import dataclass
from pathlib import Path

import h5py
import numpy as np

from ..errors import SchemaError
from . import schema as S
from .h5safe import discard, open_read

logger = logging.getLogger(__name__)

PAUSE_ENV = "MPFIELD_TEST_PAUSE_IN_CHECKPOINT"


def checkpoint_path(out) -> Path:
    """``run.h5`` -> ``run.ckpt.h5`` (beside the output)."""
    out = Path(out)
    return out.with_name(out.stem + ".ckpt.h5")


def previous_path(out) -> Path:
    c = checkpoint_path(out)
    return c.with_name(c.name + ".prev")


def temp_path(out) -> Path:
    c = checkpoint_path(out)
    return c.with_name(c.name + ".tmp")


@dataclass
class Checkpoint:
    """A loaded checkpoint: ``state`` (the dict of :meth:`Simulation.state`), ``counts`` (output rows
    per group and counter), ``config_text`` (resolved TOML), ``attrs`` (versions, CPU, ...), ``path``."""
    state: dict
    counts: dict
    config_text: str
    attrs: dict
    path: Path


def _fsync(path: Path, directory: bool = False) -> None:
    fd = os.open(path, os.O_RDONLY | (os.O_DIRECTORY if directory else 0))
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def write_checkpoint(out, state: dict, *, counts: dict, config_text: str, attrs: dict) -> Path:
    """Atomically write the checkpoint of output ``out``; returns its path."""
    final, prev, tmp = checkpoint_path(out), previous_path(out), temp_path(out)
    try:
        _write(tmp, state, counts, config_text, attrs)
        _fsync(tmp)
    except BaseException:
        tmp.unlink(missing_ok=True)       # a full disk: the checkpoint and .prev stay as they were
        raise
    if final.exists():
        os.replace(final, prev)
    os.replace(tmp, final)
    _fsync(final.parent, directory=True)
    logger.debug("checkpoint written: %s (step %d)", final, int(state["step"]))
    return final


def state_digest(state: dict, keys) -> str:
    """sha256 over each state dataset's name, dtype, shape and bytes (in ``keys`` order)."""
    h = hashlib.sha256()
    for k in keys:
        a = np.asarray(state[k])
        h.update(f"{k}:{a.dtype.str}:{a.shape};".encode())
        h.update(a.tobytes())
    return h.hexdigest()


def _write(tmp: Path, state: dict, counts: dict, config_text: str, attrs: dict) -> None:
    f = h5py.File(tmp, "w")
    try:
        _fill(f, state, counts, config_text, attrs)
        f.close()
    except BaseException:
        discard(f)                        # a full disk: close without a crash (the file is removed)
        raise


def _fill(f: h5py.File, state: dict, counts: dict, config_text: str, attrs: dict) -> None:
    f.attrs[S.A_FORMAT] = S.CHECKPOINT_FORMAT
    f.attrs[S.A_SCHEMA] = S.SCHEMA_VERSION
    f.attrs[S.A_CONFIG] = config_text
    for k, v in attrs.items():
        f.attrs[k] = v
    for k, v in counts.items():
        f.attrs[S.CKPT_COUNT_PREFIX + k] = int(v)
    for k in S.CKPT_STATE:
        f.create_dataset(k, data=np.asarray(state[k]))
    f.attrs[S.CKPT_DIGEST] = state_digest(state, S.CKPT_STATE)
    pause = float(os.environ.get(PAUSE_ENV, "0") or 0)
    if pause > 0:
        f.flush()
        time.sleep(pause)


def read_checkpoint(path) -> Checkpoint:
    """Read one checkpoint file; SchemaError if it is not a complete mpfield checkpoint."""
    path = Path(path)
    try:
        with open_read(path, swmr=False) as f:
            if f.attrs.get(S.A_FORMAT) != S.CHECKPOINT_FORMAT:
                raise SchemaError(f"{path}: not an mpfield checkpoint")
            ver = int(f.attrs.get(S.A_SCHEMA, -1))
            if ver not in S.READABLE_SCHEMAS:
                raise SchemaError(f"{path}: checkpoint schema_version {ver}, "
                                  f"this mpfield reads {', '.join(map(str, S.READABLE_SCHEMAS))}")
            keys = [k for k in S.CKPT_STATE if not (ver == 1 and k in S.CKPT_SCHEMA1_MISSING)]
            state = {k: f[k][()] for k in keys}
            counts, attrs = {}, {}
            for k, v in f.attrs.items():
                if k.startswith(S.CKPT_COUNT_PREFIX):
                    counts[k[len(S.CKPT_COUNT_PREFIX):]] = int(v)
                else:
                    attrs[k] = v.decode() if isinstance(v, bytes) else v
            text = str(attrs.pop(S.A_CONFIG))
    except (OSError, KeyError, RuntimeError, ValueError, TypeError) as e:
        raise SchemaError(f"{path}: unreadable checkpoint ({' '.join(str(e).split())[:160]})") from None
    digest = attrs.pop(S.CKPT_DIGEST, None)          # absent in checkpoints written before 2026-12-20
    if digest is not None and digest != state_digest(state, keys):
        raise SchemaError(f"{path}: checkpoint damaged (its state does not match the sha256 stored with it)")
    return Checkpoint(state, counts, text, attrs, path)


def latest_checkpoint(out) -> Checkpoint | None:
    """The newest readable checkpoint of ``out`` (falls back to ``.prev`` with a warning), or None."""
    for p in (checkpoint_path(out), previous_path(out)):
        if p.exists():
            try:
                return read_checkpoint(p)
            except SchemaError as e:
                logger.warning("ignoring checkpoint %s: %s; %s", p, str(e).split(": ", 1)[-1],
                               "using the previous one" if p == checkpoint_path(out) else "none left")
    return None


def remove_checkpoints(out) -> None:
    for p in (checkpoint_path(out), previous_path(out), temp_path(out)):
        p.unlink(missing_ok=True)
