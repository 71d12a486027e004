"""Extrusion (cells.on_collapse = "extrude", MODEL §5): a collapsed cell is removed at the end of its
step and the tissue goes on without it.

The protocol (as configs/extrusion_demo.toml): the relaxed 4 x 4 tissue with the six junctions of the
ring of neighbours around cell 5 pinned at omega = +5; the ring closes over cell 5, whose area falls
below 0.05 pi R^2 about 640 steps later. A seventh pin names cell 5 itself (with cell 3, not a
neighbour of it), so that a pin ending with the removal is exercised too.
"""

from __future__ import annotations

import logging
import math
import os
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest

from conftest import make_cfg, new_sim
from mpfield import Simulation, SimulationError
from mpfield.engine import neighbours
from reference import RefModel

CELL = 5
RING_CELLS = (1, 2, 4, 6, 9, 10)
RING = ((1, 2), (1, 4), (2, 6), (4, 9), (6, 10), (9, 10))
PINS = [{"cells": list(p), "omega": 5.0, "start": 0.0, "end": 1000.0} for p in RING] \
    + [{"cells": [3, CELL], "omega": 1.0, "start": 0.0, "end": 1000.0}]
MAX_STEPS = 1000


def squeeze_cfg(mode="extrude", **tables):
    """The protocol's config: adaptive boxes, deterministic (sigma = 0), t from 0."""
    t = {"cells": {"on_collapse": mode}, "box": {"size": "auto"}, "adhesion": {"pins": PINS}}
    for k, v in tables.items():
        t.setdefault(k, {}).update(v)
    return make_cfg(**t)


def run_to_removal(sim, max_steps=MAX_STEPS, keep=30):
    """Step until a cell is removed; returns (the states 1 .. keep steps before that step, most recent
    first; the events)."""
    from collections import deque
    states = deque(maxlen=keep)
    for _ in range(max_steps):
        states.appendleft(sim.state())
        sim.advance(1)
        ev = sim.take_extrusions()
        if ev:
            return list(states), ev
    raise AssertionError(f"no cell removed within {max_steps} steps")


@pytest.fixture(scope="module")
def squeezed_run(relaxed_4x4):
    cfg = squeeze_cfg()
    sim = new_sim(cfg, relaxed_4x4)
    states, ev = run_to_removal(sim)
    assert len(ev) == 1 and len(states) == 30
    return cfg, states, ev[0], sim.state()


@pytest.fixture(scope="module")
def squeezed(squeezed_run):
    """(cfg, state one step before the removal, the event, state right after it)."""
    cfg, states, e, after = squeezed_run
    return cfg, states[0], e, after


def lattice_masks(sim):
    """(N, Lx, Ly) bool: each cell's box on the lattice (nothing for a removed cell)."""
    d = sim.config.domain
    m = np.zeros((sim.config.n_cells, d.Lx, d.Ly), bool)
    for i, ((ox, oy), (sx, sy)) in enumerate(zip(sim.origins(), sim.box_shapes())):
        m[i][np.ix_((ox + np.arange(sx)) % d.Lx, (oy + np.arange(sy)) % d.Ly)] = True
    return m


def test_the_squeezed_cell_is_removed_at_the_end_of_its_step(squeezed):
    cfg, before, e, after = squeezed
    a0 = math.pi * cfg.cells.R ** 2
    assert e.cell == CELL and e.step == int(before["step"]) + 1 == int(after["step"])
    assert e.t == e.step * cfg.dt                                    # t of the first state without it
    assert e.area < cfg.cells.extrude_area * a0 and e.area_ratio == e.area / a0
    assert e.neighbours == RING_CELLS                                # its neighbours in that step
    assert e.pins_ended == ((3, CELL),)
    # the step before: alive, above the threshold, and its pairs are the ring
    b = Simulation.from_state(cfg, before)
    assert b.alive().all() and b.areas()[CELL] >= cfg.cells.extrude_area * a0
    assert {tuple(p) for p in b.neighbour_pairs().tolist() if CELL in p} == {(min(k, CELL), max(k, CELL))
                                                                              for k in RING_CELLS}
    # right after: field dropped, box 0 x 0, origin kept, no pair, NaN centre and area
    s = Simulation.from_state(cfg, after)
    alive = s.alive()
    assert not alive[CELL] and alive.sum() == 15
    assert np.all(after["shape"][CELL] == 0) and not np.any(after["phi"][CELL])
    assert np.array_equal(after["origin"][CELL], before["origin"][CELL])
    assert not np.any(np.isin(after["pairs"], CELL))
    assert np.all(np.isnan(s.centres()[CELL])) and np.isnan(s.areas()[CELL])
    assert np.all(np.isfinite(np.delete(s.centres(), CELL, axis=0)))
    assert not np.any(s.fields()[CELL]) and not np.any(s.chemical_potential()[CELL])
    pp, _ = s.active_pins()
    assert [tuple(p) for p in pp.tolist()] == list(RING)              # the pin on (3, 5) has ended


def test_stop_mode_fails_at_the_same_step(squeezed):
    """on_collapse = "stop" (the default) is the health-check failure of before, at the step the
    extrusion happens; extrude_area is the threshold of both modes."""
    from mpfield import Config
    cfg, before, e, _ = squeezed
    assert Config().cells.on_collapse == "stop" and Config().cells.extrude_area == 0.05
    sim = Simulation.from_state(squeeze_cfg("stop"), before)
    with pytest.raises(SimulationError) as ei:
        sim.advance(1)
    assert ei.value.cause == "area" and ei.value.cell == CELL and ei.value.step == e.step
    assert "outside [0.05, 3] pi R^2: the cell vanished" in str(ei.value)
    assert sim.alive().all()                                 # nothing removed in stop mode
    # cell 5 is below 0.1 pi R^2 a step before: with that threshold the same step already stops
    assert Simulation.from_state(cfg, before).areas()[CELL] < 0.1 * math.pi * cfg.cells.R ** 2
    with pytest.raises(SimulationError, match=r"outside \[0.1, 3\] pi R\^2"):
        Simulation.from_state(squeeze_cfg("stop", cells={"extrude_area": 0.1}), before).advance(1)


def test_energy_and_mu_right_after_the_removal_are_the_tissue_without_the_cell(squeezed):
    """F and mu of the state right after the removal equal, term by term, those the full-lattice
    reference computes for the other 15 fields alone (the removed cell's row dropped), with the
    neighbour pairs of that step less the removed cell's and the pins active then less the one that
    names it. The removed cell's mu is 0 everywhere."""
    cfg, _, e, after = squeezed
    sim = Simulation.from_state(cfg, after)
    keep = np.flatnonzero(sim.alive())
    phi = sim.fields()[keep]
    idx = {c: k for k, c in enumerate(keep)}
    W = np.zeros((len(keep), len(keep)))
    for (i, j), w in zip(sim.neighbour_pairs().tolist(), sim.omega()):
        W[idx[i], idx[j]] = W[idx[j], idx[i]] = w
    t_last = sim.t - cfg.dt                                    # the pins of the last step
    for p in cfg.adhesion.pins:
        if p.start <= t_last < p.end and CELL not in p.cells:
            i, j = p.pair
            W[idx[i], idx[j]] = W[idx[j], idx[i]] = p.omega
    ref = RefModel(cfg)
    Fr, Fe = ref.free_energy(phi, W), sim.free_energy()
    for k in ("ch", "area", "rep", "adh", "total"):
        assert abs(Fe[k] - Fr[k]) <= 1e-12 * max(1.0, abs(Fr["total"]), abs(Fr[k])), (k, Fe[k], Fr[k])
    mu = sim.chemical_potential()
    mur = ref.chemical_potential(phi, W)
    m = lattice_masks(sim)
    assert not m[CELL].any() and not np.any(mu[CELL])
    assert np.max(np.abs(mu[keep] - mur)[m[keep]]) <= 1e-12 * max(1.0, np.abs(mur).max())
    # the step's bookkeeping: over the removing step F fell (a gradient flow: sigma = 0, pins fixed)
    # and then lost the removed cell's share, at least its area term mu (1 - A/A0)^2 (its CH,
    # repulsion terms are >= 0; its junctions have omega0 = 0; the pin on (3, 5) joins cells apart)
    F_before = Simulation.from_state(cfg, squeezed[1]).free_energy()["total"]
    assert F_before - Fe["total"] >= cfg.model.mu * (1.0 - e.area_ratio) ** 2


def test_a_removed_cell_stays_out(squeezed):
    """The run goes on: boxes of the others keep adapting, the removed cell's box stays 0 x 0 (the
    adaptive-box planner leaves it), no interaction edge touches it, and F keeps decreasing once
    the pins are gone (a gradient flow without the cell)."""
    cfg, _, _, after = squeezed
    off = cfg.replace({"adhesion.pins": []})
    sim = Simulation.from_state(off, after)
    F = [sim.free_energy()["total"]]
    for _ in range(20):
        sim.advance(10)
        F.append(sim.free_energy()["total"])
        assert np.all(sim.box_shapes()[CELL] == 0) and not np.any(sim.boxes()[CELL])
        assert not sim.alive()[CELL] and sim.alive().sum() == 15
        assert not np.any(np.isin(sim.neighbour_pairs(), CELL))
    assert np.all(np.diff(F) <= 1e-9 * abs(F[0])), np.diff(F).max()
    d = cfg.domain
    edges = neighbours.interaction_edges(sim.origins(), sim.box_shapes(), cfg.halo, d.Lx, d.Ly)
    assert CELL not in edges.src and CELL not in edges.nbr and len(edges.nbr)
    assert sim.take_extrusions() == []                   # nothing else removed
    # (no claim about new contacts: over these 200 steps the ring pairs formed before the removal
    # part again, 44 -> 42 pairs, once the pins that squeezed them are off)


def test_fixed_boxes_and_extrude_through_the_api(relaxed_4x4, caplog):
    """Simulation.extrude removes a cell as a collapse does: with fixed boxes (re-centring) too its
    box stays 0 x 0; the pin that names it ends with a warning, the others stay; F is that of the
    15 other fields (reference)."""
    cfg = make_cfg(adhesion={"mean": 0.5, "pins": [{"cells": [2, 6], "omega": 2.0, "start": 0.0, "end": 100.0},
                                                   {"cells": [6, 7], "omega": -1.0, "start": 0.0, "end": 100.0}]})
    sim = new_sim(cfg, relaxed_4x4)
    sim.advance(2)
    with caplog.at_level(logging.WARNING, logger="mpfield.engine.integrator"):
        ev = sim.extrude([6])
    assert [r.getMessage() for r in caplog.records] == [
        "step 2 (t = 0.4): the pin on cells [2, 6] ends: cell 6 was extruded",
        "step 2 (t = 0.4): the pin on cells [6, 7] ends: cell 6 was extruded"]
    assert ev[0].cell == 6 and ev[0].step == 2 and ev[0].pins_ended == ((2, 6), (6, 7))
    assert sim.extrusions == ev and sim.active_pins()[0].shape == (0, 2)
    assert sim.take_extrusions() == ev and sim.take_extrusions() == [] and sim.extrusions == ev
    with pytest.raises(ValueError, match="removed already"):
        sim.extrude(6)
    sim.advance(30)
    assert np.all(sim.box_shapes()[6] == 0) and np.all(sim.box_shapes()[np.arange(16) != 6] == 40)
    keep = np.flatnonzero(sim.alive())
    phi = sim.fields()[keep]
    ref = RefModel(cfg)
    pairs = ref.neighbour_pairs(phi)
    assert {(keep[i], keep[j]) for i, j in pairs} == {tuple(p) for p in sim.neighbour_pairs().tolist()}
    W = np.zeros((15, 15))
    for i, j in pairs:
        W[i, j] = W[j, i] = 0.5
    Fe, Fr = sim.free_energy(), ref.free_energy(phi, W)
    assert abs(Fe["total"] - Fr["total"]) <= 1e-12 * abs(Fr["total"])


def test_state_round_trip_and_validation_with_a_removed_cell(squeezed):
    """A state holding a removed cell continues bitwise; a state whose pairs name a removed cell, or
    set_fields giving it a field again, are refused."""
    from mpfield import ConfigError
    cfg, _, _, after = squeezed
    a = Simulation.from_state(cfg, after)
    b = Simulation.from_state(cfg, a.state())
    a.advance(40)
    b.advance(40)
    for k in ("phi", "shape", "origin", "pairs", "omega", "rng"):
        assert np.asarray(a.state()[k]).tobytes() == np.asarray(b.state()[k]).tobytes(), k
    bad = dict(after)
    pairs = np.vstack([after["pairs"], [[CELL, 15]]])
    order = np.lexsort((pairs[:, 1], pairs[:, 0]))
    bad["pairs"], bad["omega"] = pairs[order], np.append(after["omega"], 0.0)[order]
    with pytest.raises(ConfigError, match="removed cell"):
        Simulation.from_state(cfg, bad)
    phi = a.fields()
    a.set_fields(phi)                                           # zeros for the removed cell: it stays out
    assert not a.alive()[CELL] and np.all(a.box_shapes()[CELL] == 0)
    phi[CELL] = phi[4]
    with pytest.raises(ValueError, match="were removed"):
        a.set_fields(phi)


_THREAD_SCRIPT = textwrap.dedent("""
    import sys, numpy as np
    sys.path.insert(0, {tests!r})
    import numba
    from mpfield import Simulation
    from engine.test_extrusion import squeeze_cfg
    cfg = squeeze_cfg(adhesion={{"sigma": 0.5, "tau": 100.0}}, model={{"D_phi": 0.02}})
    with np.load({state!r}) as f:
        sim = Simulation.from_state(cfg, {{k: f[k] for k in f.files}})
    sim.advance(150)
    ev = sim.take_extrusions()
    st = sim.state()
    np.savez({out!r}, phi=st["phi"], shape=st["shape"], omega=st["omega"], pairs=st["pairs"],
             events=np.array([[e.step, e.cell] for e in ev]).reshape(-1, 2))
    print(numba.get_num_threads())
""")


def test_thread_count_does_not_change_bits_across_a_removal(squeezed_run, tmp_path):
    """From 30 steps before the removal, with OU adhesion and field noise (whose draw follows the box
    sizes: the removed cell draws nothing), 150 steps on 1 and on 2 threads: the same removal, the
    same bits."""
    cfg, states, e, _ = squeezed_run
    np.savez(tmp_path / "state.npz", **states[-1])
    out = {}
    for n in (1, 2):
        path = str(tmp_path / f"out{n}.npz")
        script = _THREAD_SCRIPT.format(tests=str(Path(__file__).parents[1]), state=str(tmp_path / "state.npz"),
                                       out=path)
        r = subprocess.run([sys.executable, "-c", script], env=dict(os.environ, NUMBA_NUM_THREADS=str(n)),
                           capture_output=True, text=True, cwd=str(Path(__file__).parents[2]), timeout=600)
        assert r.returncode == 0, r.stderr
        assert r.stdout.strip().splitlines()[-1] == str(n)
        with np.load(path) as f:
            out[n] = {k: f[k] for k in f.files}
    ev = out[1]["events"]
    assert len(ev) == 1 and ev[0, 1] == CELL and int(states[-1]["step"]) < ev[0, 0] < int(states[-1]["step"]) + 150
    assert np.all(out[1]["shape"][CELL] == 0)
    for k in out[1]:
        assert out[1][k].tobytes() == out[2][k].tobytes(), k
