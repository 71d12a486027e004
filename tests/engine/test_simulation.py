"""Dynamics and API of the box engine (MODEL §1, §3, §5, §6).

* 100 steps of a 4-cell cluster with constant nonzero adhesion and a pin agree with the full-lattice
  NumPy reference to <= 1e-6, and the residual (the box truncation) shrinks as box.size grows.
* initial condition, clock, translation invariance, periodic crossing, thread-count and seed
  determinism, bitwise resume from state().
"""

from __future__ import annotations

import textwrap
import warnings
from pathlib import Path

import numpy as np
import pytest

from conftest import box_mask, box_of, make_cfg, new_sim, pairs_set, run_with_threads
from reference import RefModel, disc, hex_centres, min_image
from test_energy import cluster_state

from mpfield import Simulation


# ---- engine vs full-lattice reference ------------------------------------------------------------
def _engine_vs_reference(B, velocity, nsteps=100):
    Lx = Ly = 64
    pin = {"cells": [0, 3], "omega": -1.0, "start": 4.0, "end": 12.0}   # diagonal, not a neighbour
    cfg = make_cfg(domain={"Lx": Lx, "Ly": Ly}, cells={"nx": 2, "ny": 2}, box={"size": B},
                   model={"velocity": velocity},
                   adhesion={"mean": 0.5, "sigma": 0.0, "pins": [pin]})
    sim = new_sim(cfg, cluster_state(Lx, Ly, 14.0, np.random.default_rng(5), bump=0.03))
    ref = RefModel(cfg)
    phi = sim.fields().copy()   # the reference starts from the engine's (box-truncated) state
    for k in range(nsteps):
        phi, pairs, W = ref.step(phi, k)
        sim.advance(1)
        assert pairs_set(sim) == set(pairs), f"neighbour sets differ at step {k}"
        om = dict(zip(map(tuple, np.asarray(sim.neighbour_pairs()).reshape(-1, 2).tolist()), sim.omega()))
        for (i, j), w in om.items():
            assert w == W[i, j], f"omega of {(i, j)} at step {k}: {w} != {W[i, j]}"
    assert sim.step_index == nsteps
    return np.max(np.abs(sim.fields() - phi)), pairs


@pytest.mark.parametrize("velocity", ["local", "cell", "pressure"])
def test_box_engine_matches_full_lattice_reference(velocity):
    res = {}
    for B in (32, 40, 48):
        res[B], pairs = _engine_vs_reference(B, velocity)
    assert len(pairs) == 4   # the four edges of the 2x2 cluster: adhesion acts
    # The engine holds phi_i = 0 outside its box; the reference does not. The difference is the tanh
    # tail at the box border, ~exp(-2 d / lam) with d = B/2 - r: ~1e-4, 1e-5, 1e-7 for B = 32, 40, 48
    # (r ~ 7). So the residual must fall with B, and at B = 48 be below the 1e-6.
    assert res[32] > res[40] > res[48], res
    assert res[48] <= 1e-6, res


# ---- initial condition and clock (MODEL §5, §6) --------------------------------------------------
def test_initial_hexagonal_discs():
    cfg = make_cfg(time={"equilibrate": 2.0})
    sim = new_sim(cfg)
    assert sim.t == -2.0 and sim.step_index == 0
    phi = sim.fields()
    N, Lx, Ly, B = 16, 60, 52, cfg.box.size
    assert phi.shape == (N, Lx, Ly) and phi.dtype == np.float64
    o = np.array(sim.origins())
    assert o.shape == (N, 2) and o.dtype == np.int64
    m = box_mask(o, B, Lx, Ly)
    assert np.all(phi[~m] == 0.0)
    c = hex_centres(cfg)
    for i in range(N):
        expect = disc(Lx, Ly, c[i], cfg.cells.init_radius, cfg.model.lam)
        # the same formula evaluated in a different order of operations: round-off only
        assert np.max(np.abs(phi[i][m[i]] - expect[m[i]])) <= 1e-12
        # the box is centred on the cell: the phi-weighted centre sits within half a site of B/2
        box = box_of(sim, i, B)
        a = np.arange(B)
        cx = (box.sum(axis=1) @ a) / box.sum()
        cy = (box.sum(axis=0) @ a) / box.sum()
        assert abs(cx - B / 2) <= 0.5 + 1e-9 and abs(cy - B / 2) <= 0.5 + 1e-9
        # centres(): box com plus origin, and equal to the hexagonal centre modulo the lattice
        cen = np.array(sim.centres())[i]
        assert np.allclose(cen, o[i] + (cx, cy), atol=1e-9)
        assert abs(min_image(cen[0] - c[i, 0], Lx)) < 1e-6 and abs(min_image(cen[1] - c[i, 1], Ly)) < 1e-6
    assert np.allclose(sim.areas(), np.sum(phi ** 2, axis=(1, 2)), rtol=1e-12)


def test_clock_from_integer_steps():
    cfg = make_cfg(time={"substeps": 3, "equilibrate": 1.0, "duration": 3.0, "output_every": 1.0},
                   box={"size": 32})
    sim = new_sim(cfg)
    for k in (1, 2, 3, 30):
        sim.advance(k - sim.step_index)
        assert sim.step_index == k
        # t = -equilibrate + step dt, computed from the step: equal to within one rounding
        assert abs(sim.t - (-1.0 + k / 3)) <= 1e-15 * max(1.0, abs(sim.t)) + 1e-15


# ---- translation invariance ----------------------------------------------------------------------
def test_translation_by_lattice_vector_translates_trajectory(relaxed_4x4):
    cfg = make_cfg(adhesion={"sigma": 1.1, "tau": 100.0, "mean": 0.2})
    shift = (7, -5)
    a = new_sim(cfg, relaxed_4x4)
    b = new_sim(cfg, np.roll(relaxed_4x4, shift, axis=(1, 2)))
    a.advance(100)
    b.advance(100)
    # same box contents, same neighbour pairs (by index), same omega draws: bitwise equal
    assert np.array_equal(np.roll(a.fields(), shift, axis=(1, 2)), b.fields())
    assert np.array_equal(a.neighbour_pairs(), b.neighbour_pairs())
    assert np.array_equal(a.omega(), b.omega())
    d = np.array(b.centres()) - np.array(a.centres()) - shift
    # unwrapped centres differ by the shift modulo the lattice (float additions of integers: 1e-9)
    assert np.max(np.abs(min_image(d[:, 0], 60))) < 1e-9 and np.max(np.abs(min_image(d[:, 1], 52))) < 1e-9
    assert a.free_energy() == pytest.approx(b.free_energy(), rel=1e-13)


# ---- periodic crossing ---------------------------------------------------------------------------
def test_cell_crossing_periodic_boundary_has_continuous_centre():
    """Two overlapping cells repel; cell 1 starts 1.5 sites left of x = Lx and is pushed across it
    (measured: it moves by ~2 sites in 80 time units)."""
    Lx = Ly = 48
    cfg = make_cfg(domain={"Lx": Lx, "Ly": Ly}, cells={"nx": 1, "ny": 2}, box={"size": 32})
    phi = np.stack([disc(Lx, Ly, (38.5, 24.0), 7.0, 2.0), disc(Lx, Ly, (46.5, 24.0), 7.0, 2.0)])
    sim = new_sim(cfg, phi)
    traj = [np.array(sim.centres())]
    for _ in range(500):
        sim.advance(1)
        traj.append(np.array(sim.centres()))
    traj = np.array(traj)                      # (T, 2, 2)
    step = np.abs(np.diff(traj, axis=0))
    # a cell moves far less than a site per step (v ~ 0.25 sites per time unit): a jump of a box
    # shift or of a lattice period would show as >= 1
    assert step.max() < 0.1, step.max()
    x1 = traj[:, 1, 0]
    assert np.floor(x1[0] / Lx) != np.floor(x1[-1] / Lx), f"cell 1 did not cross x = Lx: {x1[0]} -> {x1[-1]}"
    # the unwrapped centre agrees with the field's own position modulo L (box com, 1e-9)
    for i in range(2):
        box = box_of(sim, i, 32)
        a = np.arange(32)
        com = np.array(sim.origins())[i] + (box.sum(axis=1) @ a / box.sum(), box.sum(axis=0) @ a / box.sum())
        assert np.allclose(traj[-1, i], com, atol=1e-9)


# ---- determinism ---------------------------------------------------------------------------------
_THREAD_SCRIPT = textwrap.dedent("""
    import sys, numpy as np
    sys.path.insert(0, {tests!r})
    from conftest import make_cfg
    from mpfield import Simulation
    import numba
    cfg = make_cfg(adhesion={{"sigma": 1.1, "tau": 1000.0}}, model={{"D_phi": 0.05}})
    sim = Simulation(cfg)
    sim.set_fields(np.load({phi!r}))
    sim.advance(200)
    np.save({out!r}, sim.fields())
    np.save({out!r}.replace(".npy", "_omega.npy"), np.asarray(sim.omega()))
    print(numba.get_num_threads())
""")


def test_thread_count_does_not_change_bits(relaxed_4x4, tmp_path):
    np.save(tmp_path / "phi.npy", relaxed_4x4)
    out = {}
    for n in (1, 2):
        path = str(tmp_path / f"out{n}.npy")
        run_with_threads(_THREAD_SCRIPT.format(tests=str(Path(__file__).parents[1]), phi=str(tmp_path / "phi.npy"),
                                               out=path), n)
        out[n] = (np.load(path), np.load(path.replace(".npy", "_omega.npy")))
    # bitwise: reductions in a fixed serial order, RNG independent of scheduling (issue item 6)
    assert out[1][0].tobytes() == out[2][0].tobytes()
    assert out[1][1].tobytes() == out[2][1].tobytes()


def test_same_seed_same_bits_different_seed_different_bits(relaxed_4x4):
    def run(seed):
        cfg = make_cfg(adhesion={"sigma": 1.1, "tau": 1000.0}, model={"D_phi": 0.05}, run={"seed": seed})
        sim = new_sim(cfg, relaxed_4x4)
        sim.advance(50)
        return sim.fields(), np.asarray(sim.omega())
    a, b, c = run(1), run(1), run(2)
    assert a[0].tobytes() == b[0].tobytes() and a[1].tobytes() == b[1].tobytes()
    assert not np.array_equal(a[0], c[0]) and not np.array_equal(a[1], c[1])


def test_state_roundtrip_resumes_bitwise(relaxed_4x4, tmp_path):
    cfg = make_cfg(adhesion={"sigma": 1.1, "tau": 200.0},
                   model={"D_phi": 0.05},
                   time={"equilibrate": 4.0})
    a = new_sim(cfg, relaxed_4x4)
    a.advance(50)
    st = a.state()
    # "a dict of numpy arrays" (0-d values may come as numpy scalars)
    assert isinstance(st, dict) and all(isinstance(v, (np.ndarray, np.generic)) for v in st.values())
    np.savez(tmp_path / "state.npz", **st)          # a checkpoint is plain arrays
    with np.load(tmp_path / "state.npz") as f:
        loaded = {k: f[k] for k in f.files}
    b = Simulation.from_state(cfg, loaded)
    assert b.step_index == 50 and b.t == a.t
    a.advance(100)
    b.advance(100)
    assert a.step_index == b.step_index == 150 and a.t == b.t
    assert a.fields().tobytes() == b.fields().tobytes()
    assert np.array_equal(a.origins(), b.origins())
    assert np.array_equal(a.neighbour_pairs(), b.neighbour_pairs())
    assert np.asarray(a.omega()).tobytes() == np.asarray(b.omega()).tobytes()
    assert a.free_energy() == b.free_energy()


# ---- health checks (issue item 7) ----------------------------------------------------------------
def _small_cfg(**tables):
    base = dict(cells={"nx": 2, "ny": 2}, box={"size": 32})
    base.update(tables)
    return make_cfg(**base)


def _expect_failure(sim, phi=None, nsteps=1):
    """The state is built to fail: set_fields (if it validates) or the next step must raise."""
    from mpfield import SimulationError
    with pytest.raises(SimulationError) as ei:
        if phi is not None:
            sim.set_fields(phi)
        sim.advance(nsteps)
    e = ei.value
    msg = str(e)
    assert "\n" not in msg.strip()
    assert "step" in msg and "cell" in msg
    assert isinstance(e.step, (int, np.integer)) and 1 <= e.step <= sim.step_index + 1
    # every config in this section starts at t = 0 with dt = 0.2: t is the clock of that step
    assert e.t == pytest.approx(e.step * 0.2, abs=1e-12)
    return e


@pytest.mark.parametrize("value, cause", [(1e120, "nonfinite"), (3.0, "range"), (-0.9, "range")])
def test_health_check_bad_values(value, cause):
    """1e120 overflows in the bulk term (phi^3 ~ 1e360) within the step: NaN/Inf, not a range error.
    (A NaN handed to set_fields itself is refused there, before any step.)"""
    sim = new_sim(_small_cfg())
    phi = sim.fields().copy()
    o = np.array(sim.origins())[2]
    phi[2, (o[0] + 16) % 60, (o[1] + 16) % 52] = value     # the centre of cell 2's box
    e = _expect_failure(sim, phi)
    assert e.cause == cause
    if cause == "range":
        assert e.cell == 2
    else:
        # the overflow reaches every cell whose box covers the site (through the repulsion term);
        # the check names the first of them
        assert e.cell in (0, 1, 2, 3)
    assert f"cell {e.cell}" in str(e)


def test_health_check_leak_names_cell_and_suggests_box_size():
    # the smallest allowed box (2R + 4 lam = 24) with a field of 0.05 put on one cell's border (a
    # disc too large for its box is refused at load as a ConfigError, so build the state by hand)
    from mpfield import Simulation, SimulationError
    cfg = _small_cfg(box={"size": 24}, cells={"nx": 2, "ny": 2})
    st = new_sim(cfg).state()
    st["phi"][2, :, 0] = 0.05
    with pytest.raises(SimulationError) as ei:
        Simulation.from_state(cfg, st).advance(1)
    e = ei.value
    assert e.cause == "leak" and e.cell is not None and 0 <= e.cell < 4
    msg = str(e)
    assert f"cell {e.cell}" in msg and "box.size" in msg
    import re
    m = re.search(r"box\.size\s*=?\s*(\d+)", msg)
    assert m and int(m.group(1)) > 24, msg


@pytest.mark.parametrize("radius, R, cell", [(1.2, 8.0, 1), (11.0, 5.0, 3)])
def test_health_check_area(radius, R, cell):
    # A = sum phi^2 outside [0.05, 3] pi R^2: a disc of radius 1.2 (A ~ 4 < 10 for R = 8), or of
    # radius 11 (A ~ 310 > 236 for R = 5)
    cfg = _small_cfg(cells={"nx": 2, "ny": 2, "R": R}, box={"size": 40})
    sim = new_sim(cfg)
    phi = sim.fields().copy()
    c = np.array(sim.centres())[cell]
    phi[cell] = disc(60, 52, c % (60, 52), radius, 2.0)
    e = _expect_failure(sim, phi)
    assert e.cause == "area" and e.cell == cell and f"cell {cell}" in str(e)


# ---- field noise (MODEL §3, §5) -----------------------------------------------------------------
def test_noise_is_white_interface_localised_with_amplitude_D_sqrt_dt(relaxed_4x4):
    """With the deterministic flow made negligible (J0 = 1e-9, xi = 1e9: drift ~1e-9 per step), one
    step changes phi by w = D_phi sqrt(dt) g(phi) zeta with g = 4 u (1 - u), u = clip(phi, 0, 1),
    g from the state at the start of the step."""
    D, dt = 0.1, 0.2
    cfg = make_cfg(model={"J0": 1e-9, "xi": 1e9, "D_phi": D})
    sim = new_sim(cfg, relaxed_4x4)
    m = box_mask(np.array(sim.origins()), cfg.box.size, 60, 52)
    phi0 = sim.fields().copy()
    sim.advance(1)
    m &= box_mask(np.array(sim.origins()), cfg.box.size, 60, 52)   # sites on the box before and after
    dphi = sim.fields() - phi0
    c = np.clip(phi0, 0.0, 1.0)
    g = 4.0 * c * (1.0 - c)
    # no noise where g = 0 (bulk phi >= 1): only the 1e-9 drift
    flat = m & (g == 0.0)
    assert flat.sum() > 1000 and np.abs(dphi[flat]).max() < 1e-6
    sel = m & (g > 0.2)                  # interface sites: noise >> 1e-9 drift
    z = dphi[sel] / (D * np.sqrt(dt) * g[sel])
    n = z.size
    assert n > 2000
    # standard normal within 3 standard errors: mean 3/sqrt(n), variance 3 sqrt(2/n)
    assert abs(z.mean()) <= 3 / np.sqrt(n), z.mean()
    assert abs(z.var() - 1.0) <= 3 * np.sqrt(2.0 / n), z.var()
    # white in space: neighbouring sites of the same cell are uncorrelated
    zz = np.where(sel, dphi / (D * np.sqrt(dt) * np.where(g > 0, g, 1.0)), np.nan)
    pair = sel & np.roll(sel, -1, axis=1)
    r = np.nanmean((zz * np.roll(zz, -1, axis=1))[pair])
    assert abs(r) <= 3 / np.sqrt(pair.sum()), r
