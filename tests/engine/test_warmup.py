"""Compiling before a run (mpfield/engine/warmup.py): said only on a cold cache, before any file."""

import os
import subprocess
import sys
import time
from pathlib import Path

import pytest

from mpfield import Config, Simulation
from mpfield.engine import warmup

ROOT = Path(__file__).resolve().parents[2]


def test_tiny_config_keeps_the_switches_and_drops_pins_and_init():
    cfg = Config.from_dict({"model": {"velocity": "cell", "D_phi": 0.01}, "box": {"size": 40},
                            "adhesion": {"form": "linear", "pins": [{"cells": [0, 1], "omega": 1.0, "start": 0.0, "end": 10.0}]}})
    t = warmup.tiny_config(cfg)
    assert t.n_cells == 4 and len(t.adhesion.pins) == 0
    assert (t.model.velocity, t.model.D_phi, t.box.size, t.adhesion.form) == ("cell", 0.01, 40, "linear")


def test_a_warm_cache_compiles_nothing_and_says_nothing():
    cfg = Config.from_dict({"cells": {"nx": 2, "ny": 2}})
    Simulation(cfg).advance(1)
    warmup.compile_kernels(cfg)                      # cold in a fresh checkout: fill the cache
    said = []
    assert warmup.kernels_cached() and warmup.kernels_cached(cfg)
    assert warmup.compile_kernels(cfg, log=said.append) == 0.0
    assert said == []



@pytest.mark.parametrize("switches, kernel", [
    ({"model": {"velocity": "pressure"}}, "pressure_rhs"), ({"model": {"D_phi": 0.01}}, "interface_noise"),
    ({"box": {"size": 40}}, "recentre_plan"), ({}, "adapt_plan"), ({"model": {"velocity": "cell"}}, "rhs_cell")])
def test_a_cache_without_the_kernels_of_this_config_counts_as_cold(switches, kernel, monkeypatch):
    """A cache filled by local-velocity, noiseless, adaptive-box runs must not hide a pressure, noisy
    or fixed-box run's compile (it would take ~20 s in silence)."""
    cfg = Config.from_dict({"cells": {"nx": 2, "ny": 2}, **switches})
    names = [d.py_func.__name__ for d in warmup.run_kernels(cfg)]
    assert kernel in names
    real_exists = os.path.exists
    monkeypatch.setattr(os.path, "exists", lambda p: False if kernel in str(p) else real_exists(p))
    assert not warmup.kernels_cached(cfg)
    # every other kernel cached (whatever this machine's cache holds): exactly this one is missing, and
    # the line names it instead of announcing a whole compile
    monkeypatch.setattr(os.path, "exists", lambda p: kernel not in str(p))
    missing, n = warmup.missing_kernels(cfg)
    assert missing == [kernel] and n == len(names) > 1
    assert warmup.compile_message(missing, n).startswith(f"compiling 1 of the {n} kernels this config needs ({kernel};")
    assert warmup.compile_message(names, len(names)).startswith("compiling kernels for this machine (first run only")


def test_a_run_checks_only_the_kernels_it_calls():
    default = [d.py_func.__name__ for d in warmup.run_kernels(Config.from_dict({"cells": {"nx": 2, "ny": 2}}))]
    assert "rhs_local" in default and "adapt_plan" in default
    assert not {"rhs_cell", "pressure_rhs", "interaction_terms", "interface_noise", "recentre_plan"} & set(default)
    cell = [d.py_func.__name__ for d in warmup.run_kernels(Config.from_dict({"cells": {"nx": 2, "ny": 2},
                                                                             "model": {"velocity": "cell"}}))]
    assert "rhs_cell" in cell and "rhs_local" not in cell


@pytest.mark.slow
def test_cold_cache_says_it_is_compiling_within_seconds_and_runs(tmp_path):
    """A fresh numba cache (NUMBA_CACHE_DIR): the first line comes within 5 s, before any output
    file exists, and the quickstart completes."""
    env = {**os.environ, "NUMBA_CACHE_DIR": str(tmp_path / "cache")}
    out = tmp_path / "q.h5"
    t0 = time.perf_counter()
    p = subprocess.Popen([sys.executable, "-m", "mpfield", "run", str(ROOT / "configs/quickstart.toml"),
                          "-o", str(out), "--quiet"], stderr=subprocess.PIPE, text=True, env=env, cwd=tmp_path)
    first = p.stderr.readline()
    dt = time.perf_counter() - t0
    assert "compiling kernels" in first and dt < 5.0
    assert not out.exists()
    rest = p.stderr.read()
    assert p.wait(timeout=900) == 0, rest
    assert "complete" in rest
