"""Shared fixtures and helpers for the engine tests.

Sizes are chosen so that the default (not ``slow``) suite stays small: 4 x 4 cells in 60 x 52 (the
paper's density, 195 sites per cell for pi R^2 = 201) or a few cells in a small domain.
"""

from __future__ import annotations

import copy
import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).parent))  # so that tests can `import reference`

from mpfield import Config  # noqa: E402

# Relaxation of the 4x4 hexagonal tissue from discs of radius R/2 at omega = 0 (MODEL §6): measured
# with tests/reference.py, max|mu| falls to 4e-4 by t = 200 and 3e-5 by t = 300, A/A0 -> 0.782,
# 48 pairs (6 neighbours each) from t = 50 on. 300 time units = 1500 steps.
RELAX_TIME = 300.0


# The physics validation runs (tests/physics) use the default adaptive boxes: every physics test must
# hold with them (issue 15); the engine tests keep fixed 40-site boxes unless they say otherwise.
AUTO = {"size": "auto"}


def cfg_dict(**tables):
    """A small config mapping (4x4 cells in 60x52, box 40, dt = 0.2, t from 0), updated per table."""
    d = {
        "domain": {"Lx": 60, "Ly": 52},
        "cells": {"nx": 4, "ny": 4},
        "box": {"size": 40},
        "time": {"substeps": 5, "equilibrate": 0.0, "duration": 1.0e5, "output_every": 1.0},
        "run": {"seed": 0},
    }
    for table, entries in tables.items():
        d.setdefault(table, {}).update(copy.deepcopy(entries))
    return d


def make_cfg(overrides=None, **tables):
    """Config.from_dict(cfg_dict(**tables)) with optional dotted overrides."""
    cfg = Config.from_dict(cfg_dict(**tables))
    return cfg.replace(overrides) if overrides else cfg


def new_sim(cfg, phi=None):
    from mpfield import Simulation
    sim = Simulation(cfg)
    if phi is not None:
        sim.set_fields(phi)
    return sim


def run_with_threads(script: str, n: int) -> None:
    """Run ``script`` in a fresh interpreter with NUMBA_NUM_THREADS = n from the repository root; it
    must print its numba thread count last (checked, so a thread test cannot pass on one thread)."""
    import os
    import subprocess
    env = dict(os.environ, NUMBA_NUM_THREADS=str(n))
    r = subprocess.run([sys.executable, "-c", script], env=env, capture_output=True, text=True,
                       cwd=str(Path(__file__).parents[1]), timeout=600)
    assert r.returncode == 0, r.stderr
    assert r.stdout.strip().splitlines()[-1] == str(n)


def box_of(sim, i, B):
    """Cell i's box (B, B) cut out of sim.fields() at sim.origins()[i] (MODEL §1 mapping)."""
    phi = sim.fields()[i]
    Lx, Ly = phi.shape
    o = sim.origins()[i]
    ix = (o[0] + np.arange(B)) % Lx
    iy = (o[1] + np.arange(B)) % Ly
    return phi[np.ix_(ix, iy)]


def box_mask(origins, B, Lx, Ly):
    """(N, Lx, Ly) bool: True on each cell's box."""
    N = len(origins)
    m = np.zeros((N, Lx, Ly), bool)
    for i, o in enumerate(origins):
        ix = (o[0] + np.arange(B)) % Lx
        iy = (o[1] + np.arange(B)) % Ly
        m[i][np.ix_(ix, iy)] = True
    return m


def pairs_set(sim):
    return {tuple(map(int, p)) for p in np.asarray(sim.neighbour_pairs()).reshape(-1, 2)}


@pytest.fixture
def compile_calls(monkeypatch):
    """``warmup.compile_kernels`` replaced by a recorder: the list of its calls (a cold numba cache
    compiles for about 30 s, so a test asserts that an input is answered before that)."""
    from mpfield.engine import warmup
    calls = []
    monkeypatch.setattr(warmup, "compile_kernels", lambda *a, **k: calls.append(a))
    return calls


@pytest.fixture
def rng():
    return np.random.default_rng(20240101)


@pytest.fixture(scope="session")
def relaxed_4x4():
    """Fields (16, 60, 52) of the 4x4 tissue relaxed for RELAX_TIME at omega = 0, no noise, box 40."""
    cfg = make_cfg()
    sim = new_sim(cfg)
    sim.advance(int(round(RELAX_TIME * cfg.time.substeps)))
    return sim.fields().copy()


@pytest.fixture(scope="module")
def quick(tmp_path_factory):
    """Path of the session's short quickstart trajectory (tests/trajhelpers.py; read-only)."""
    from trajhelpers import quick_trajectory
    return quick_trajectory(tmp_path_factory)


@pytest.fixture(scope="module")
def auto_run(tmp_path_factory):
    """The AUTO tissue (runhelpers.auto) run uninterrupted, once per test module that asks: 200 steps,
    boxes 32 x 32 that grow to 36 x 32 at step 56. Returns (config, output path)."""
    from mpfield import runner
    from runhelpers import auto
    d = tmp_path_factory.mktemp("auto")
    cfg = Config.from_dict(auto())
    runner.run(cfg, d / "auto.h5")
    return cfg, d / "auto.h5"
