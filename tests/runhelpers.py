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


def tiny(**tables) -> dict:
    d = copy.deepcopy(TINY)
    for t, entries in tables.items():
        d.setdefault(t, {}).update(entries)
    return d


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
