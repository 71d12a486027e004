"""Helpers shared by the run-layer tests (test_runner, tests/cli, tests/io).

TINY is a 4 x 4 tissue in 60 x 52 with 32-site boxes (the smallest box that holds R = 8 through a
short run), OU adhesion, a pin and equilibration frames, so every dataset of the layout is exercised
in about a second of stepping.
"""

from __future__ import annotations

import copy
import os
import subprocess
import sys
from pathlib import Path

import h5py
import numpy as np

from mpfield.config import dump_toml

TINY = {
    "domain": {"Lx": 60, "Ly": 52},
    "cells": {"nx": 4, "ny": 4},
    "box": {"size": 32},
    "adhesion": {"sigma": 0.5, "tau": 50.0,
                 "pins": [{"cells": [5, 6], "omega": 2.0, "start": 2.0, "end": 20.0}]},
    "time": {"substeps": 5, "equilibrate": 4.0, "duration": 40.0, "output_every": 2.0},
    "output": {"fields_every": 3, "equilibration_frames": True, "checkpoint_seconds": 0.3},
}


# AUTO: 2 x 2 cells in 40 x 36 with adaptive boxes (box.size = "auto", the default) whose first resize
# comes early: the discs start at r0 = R/2 in 32 x 32 boxes and grow fast (J0 = 0.05); with a low
# grow threshold (box.grow = 3e-5, just above box.shrink) the boxes grow to 36 x 32 at step 56.
AUTO = {
    "domain": {"Lx": 40, "Ly": 36},
    "cells": {"nx": 2, "ny": 2},
    "model": {"J0": 0.05},
    "box": {"size": "auto", "grow": 3e-5},
    "adhesion": {"sigma": 0.5, "tau": 20.0},
    "time": {"substeps": 5, "equilibrate": 0.0, "duration": 40.0, "output_every": 2.0},
    "output": {"fields_every": 1, "checkpoint_seconds": 1e6},
}
AUTO_FIRST_RESIZE = 56       # step of the first resize of AUTO (tests check it)


def tiny(**tables) -> dict:
    return _merge(TINY, tables)


def auto(**tables) -> dict:
    return _merge(AUTO, tables)


def _merge(base, tables) -> dict:
    d = copy.deepcopy(base)
    for t, entries in tables.items():
        d.setdefault(t, {}).update(entries)
    return d


def interrupt_at(step: int):
    """An ``on_progress`` for runner.run that raises SIGINT in this process at the first progress
    call at or after ``step``: the run checkpoints there and raises RunInterrupted (a deterministic
    stop between two steps; runner.run needs handle_signals=True, the default, in the main thread)."""
    import signal

    def on_progress(p):
        if p.step >= step:
            signal.raise_signal(signal.SIGINT)
    return on_progress


def write_toml(path: Path, data: dict) -> Path:
    path.write_text(dump_toml(data))
    return path


def datasets(path) -> dict[str, np.ndarray]:
    """Every dataset of an HDF5 file by path (opened as an SWMR reader, so killed files open too)."""
    out = {}
    with h5py.File(path, "r", swmr=True) as f:
        def visit(name, obj):
            if isinstance(obj, h5py.Dataset):
                out[name] = obj[()]
        f.visititems(visit)
    return out


def assert_same_datasets(a, b) -> None:
    """Bitwise equality of every dataset (names, dtypes, shapes, bytes)."""
    da, db = datasets(a), datasets(b)
    assert sorted(da) == sorted(db)
    for k in da:
        x, y = np.asarray(da[k]), np.asarray(db[k])
        assert x.dtype == y.dtype and x.shape == y.shape, k
        assert x.tobytes() == y.tobytes(), f"dataset {k} differs"


# ---- schema 1 (square boxes of one size, before adaptive boxes) ---------------------------------
SCHEMA1_PHI_AXES = "field frame, cell, a (x), b (y); box fields, x-major (MODEL §1)"


def to_schema2(src, dst) -> Path:
    """Copy trajectory ``src`` (schema 3, no removed cell) to ``dst`` in the layout of schema 2: no
    ``alive``, no ``events``; ``schema_version = 2``."""
    import shutil
    shutil.copy(src, dst)
    with h5py.File(dst, "r+") as f:
        assert len(f["events/extrusions/cell"]) == 0, "schema 2 had no removals"
        for g in ("", "equilibration/"):
            if g + "alive" in f:
                assert np.all(f[g + "alive"][()] == 1)
                del f[g + "alive"]
        del f["events"]
        f.attrs["schema_version"] = 2
    return Path(dst)


def to_schema1(src, dst) -> Path:
    """Copy trajectory ``src`` (schema 3, fixed boxes B x B, no removed cell) to ``dst`` in the layout
    of schema 1: no ``fields/shape``, no ``alive``, no ``events``; ``fields/phi`` (K, N, B, B) with
    maxshape (None, N, B, B), chunks (1, N, B, B), gzip 4 + shuffle and schema 1's axes text;
    ``schema_version = 1``."""
    to_schema2(src, dst)
    with h5py.File(dst, "r+") as f:
        B = int(f.attrs["box_size"])
        for g in ("", "equilibration/"):
            if g and "equilibration" not in f:
                continue
            shape = f[g + "fields/shape"][()]
            assert np.all(shape == B), "schema 1 holds B x B boxes only"
            old = f[g + "fields/phi"]
            K, N = old.shape[:2]
            phi = np.zeros((K, N, B, B), np.float32)
            phi[:, :, :old.shape[2], :old.shape[3]] = old[()]
            units = old.attrs["units"]
            del f[g + "fields/phi"], f[g + "fields/shape"]
            ds = f.create_dataset(g + "fields/phi", data=phi, maxshape=(None, N, B, B), chunks=(1, N, B, B),
                                  compression="gzip", compression_opts=4, shuffle=True)
            ds.attrs["units"] = units
            ds.attrs["axes"] = SCHEMA1_PHI_AXES
        f.attrs["schema_version"] = 1
    return Path(dst)


def checkpoint_to_schema1(path) -> None:
    """Rewrite a checkpoint of fixed boxes in place as schema 1 wrote it: no ``shape``, version 1."""
    with h5py.File(path, "r+") as f:
        assert f["phi"].shape[1] == f["phi"].shape[2] and np.all(f["shape"][()] == f["phi"].shape[1])
        del f["shape"]
        if "state_sha256" in f.attrs:             # checkpoints of schema 1 had no digest
            del f.attrs["state_sha256"]
        f.attrs["schema_version"] = 1


def mpfield_cmd(*args) -> list[str]:
    return [sys.executable, "-m", "mpfield.cli", *map(str, args)]


def popen(*args, env=None, **kw) -> subprocess.Popen:
    e = dict(os.environ)
    e.update(env or {})
    return subprocess.Popen(mpfield_cmd(*args), env=e, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True, **kw)


# base tables of a sweep spec: a 4 x 4 tissue for 8 time units (tests/test_sweep*.py)
SWEEP_BASE = """
[base.domain]
Lx = 60
Ly = 52
[base.cells]
nx = 4
ny = 4
[base.box]
size = 40
[base.time]
equilibrate = 0.0
duration = 8.0
output_every = 2.0
"""


def frames_written(out) -> int:
    """Frames a (possibly live or killed) run's file holds now; 0 while it cannot be read yet."""
    from mpfield.io.trajectory import open_trajectory
    try:
        with open_trajectory(out) as tr:
            return tr.n_frames
    except Exception:
        return 0
