"""The "pressure" velocity reading (MODEL §3): one rigid velocity per cell from the interaction
pressure of all cells, P = sum_m phi_m mu_m^int, v_i = (1/xi) sum_x P grad phi_i.

Checked against a direct NumPy evaluation on the full lattice (tests/reference.py) for the three
adhesion forms, on fixed and adaptive (mixed-size) boxes; its symmetries; thread-count independence.
Resume across a run with this reading is in tests/test_runner.py.
"""

from __future__ import annotations

import os
import textwrap
from pathlib import Path

import numpy as np
import pytest

from conftest import make_cfg, new_sim, run_with_threads
from reference import RefModel, disc

Lx, Ly = 60, 52


def contact_fields():
    """Three overlapping discs (r0 = 8, centres 13.7-15.4 apart, off-lattice) and one strip-shaped
    cell apart from them (an ellipse 11 x 5: its adaptive box is larger than the discs')."""
    cen = np.array([[15.3, 13.1], [29.0, 14.2], [20.2, 27.7]])
    phi = [disc(Lx, Ly, c, 8.0, 2.0) for c in cen]
    x = np.arange(Lx)[:, None] - 44.6
    y = np.arange(Ly)[None, :] - 38.3
    r = np.sqrt((x / 11.0) ** 2 + (y / 5.0) ** 2)
    phi.append(0.5 * (1.0 - np.tanh((r - 1.0) * 8.0)))
    return np.stack(phi)


def _weights(sim, n):
    W = np.zeros((n, n))
    for (i, j), w in zip(np.asarray(sim.neighbour_pairs()).reshape(-1, 2), sim.omega()):
        W[i, j] = W[j, i] = w
    return W


def _sim(form, box, omega=0.3, **model):
    cfg = make_cfg(cells={"nx": 2, "ny": 2}, box={"size": box},
                   model={"velocity": "pressure", **model}, adhesion={"form": form, "mean": omega})
    return cfg, new_sim(cfg, contact_fields())


@pytest.mark.parametrize("form", ["regularised", "squared", "linear"])
@pytest.mark.parametrize("box", [40, "auto"])
def test_pressure_velocity_equals_numpy_evaluation(form, box):
    cfg, sim = _sim(form, box)
    if box == "auto":
        sizes = {tuple(s) for s in sim.box_shapes().tolist()}
        assert len(sizes) >= 2, sizes                     # mixed box sizes in one tissue
    assert len(sim.neighbour_pairs()) == 3                 # the three discs touch: adhesion acts
    phi = sim.fields()
    ref = RefModel(cfg)
    W = _weights(sim, cfg.n_cells)
    v, v_ref = sim.cell_velocities(), ref.cell_velocities(phi, W)
    scale = np.abs(v_ref).max()
    assert scale > 0.1                                     # the discs push each other: a real velocity
    assert np.abs(v - v_ref).max() <= 1e-12 * scale, (v, v_ref)
    P, P_ref = sim.interaction_pressure(), ref.pressure(phi, W)
    assert np.abs(P - P_ref).max() <= 1e-12 * np.abs(P_ref).max()


def test_pressure_rhs_equals_numpy_evaluation_on_the_boxes():
    """RHS = -J0 mu - v . grad phi on every box site (the reference's RHS also has sites outside a
    box, where the engine holds phi at 0)."""
    cfg, sim = _sim("regularised", "auto")
    phi = sim.fields()
    ref = RefModel(cfg)
    r = ref.rhs(phi, _weights(sim, cfg.n_cells))
    out = sim._rhs()
    o, s = sim.origins(), sim.box_shapes()
    for i in range(cfg.n_cells):
        ix = (o[i, 0] + np.arange(s[i, 0])) % Lx
        iy = (o[i, 1] + np.arange(s[i, 1])) % Ly
        want = r[i][np.ix_(ix, iy)]
        assert np.abs(out[i, :s[i, 0], :s[i, 1]] - want).max() <= 1e-12 * np.abs(r).max()


@pytest.mark.parametrize("box", [40, "auto"])
def test_pressure_after_a_removal_is_the_tissue_without_the_cell(box):
    """Extrusion under the "pressure" reading: right after cell 1 (a disc touching the other two) is
    removed, P, the velocities of the cells left, F and mu equal the reference's for the tissue without
    it; the removed cell has no velocity and no RHS. Then the tissue steps on with finite fields."""
    cfg, sim = _sim("regularised", box)
    v_before = sim.cell_velocities()
    sim.extrude([1])
    keep = np.array([0, 2, 3])
    phi = sim.fields()[keep]
    assert np.abs(phi).max() > 0.9 and not np.any(sim.fields()[1])
    W = _weights(sim, cfg.n_cells)[np.ix_(keep, keep)]
    assert W[0, 1] != 0                                   # cells 0 and 2 still touch (and adhere)
    ref = RefModel(cfg)                                   # (it takes any number of fields)
    v, v_ref = sim.cell_velocities(), ref.cell_velocities(phi, W)
    scale = np.abs(v_ref).max()
    assert scale > 0.1 and np.abs(v[keep] - v_ref).max() <= 1e-12 * scale
    assert np.abs(v[keep] - v_before[keep]).max() > 1e-3 * scale    # cell 1's push is gone
    assert not np.any(v[1])
    P, P_ref = sim.interaction_pressure(), ref.pressure(phi, W)
    assert np.abs(P - P_ref).max() <= 1e-12 * np.abs(P_ref).max()
    F, F_ref = sim.free_energy(), ref.free_energy(phi, W)
    assert abs(F["total"] - F_ref["total"]) <= 1e-12 * abs(F_ref["total"])
    mu, mu_ref = sim.chemical_potential(), ref.chemical_potential(phi, W)
    assert not np.any(mu[1])
    o, s = sim.origins(), sim.box_shapes()
    for k, i in enumerate(keep):
        ix, iy = (o[i, 0] + np.arange(s[i, 0])) % Lx, (o[i, 1] + np.arange(s[i, 1])) % Ly
        assert np.abs(mu[i][np.ix_(ix, iy)] - mu_ref[k][np.ix_(ix, iy)]).max() <= 1e-12 * np.abs(mu_ref).max()
    assert not np.any(sim._rhs()[1])
    sim.advance(5)
    assert not sim.alive()[1] and np.isfinite(sim.boxes()).all() and np.isfinite(sim.cell_velocities()).all()


def test_isolated_cell_feels_no_pressure():
    """Cells that touch no other (only their tanh tails, ~1e-11, share sites) have mu^int ~ 0 where
    they live: they do not move (measured |v| ~ 1e-21, against ~1 for touching discs)."""
    cfg = make_cfg(cells={"nx": 2, "ny": 2}, box={"size": "auto"}, model={"velocity": "pressure"},
                   adhesion={"mean": 0.5})
    sim = new_sim(cfg)                                     # discs r0 = 4 on a 30-site spacing: apart
    assert len(sim.neighbour_pairs()) == 0
    assert np.abs(sim.cell_velocities()).max() < 1e-15


def test_mirror_pair_is_pushed_apart_symmetrically():
    """Two equal discs mirror images of each other about x = 30: v_0 = -v_1 along x (to round-off),
    0 along y by symmetry, and repulsion pushes them apart. (The boxes cut the tanh tails at sites
    that are not exact mirror images: measured asymmetry 5e-12 of |v|.)"""
    cfg = make_cfg(cells={"nx": 2, "ny": 2}, box={"size": 40}, model={"velocity": "pressure"},
                   adhesion={"mean": 0.0})
    far = [disc(Lx, Ly, c, 4.0, 2.0) * 0.0 for c in ([5, 45], [55, 45])]
    phi = np.stack([disc(Lx, Ly, (23.5, 26.0), 8.0, 2.0), disc(Lx, Ly, (36.5, 26.0), 8.0, 2.0)] + far)
    sim = new_sim(cfg, phi)
    v = sim.cell_velocities()
    assert v[0, 0] < -1e-3 and v[1, 0] > 1e-3
    assert abs(v[0, 0] + v[1, 0]) <= 1e-10 * abs(v[0, 0])
    assert np.abs(v[:2, 1]).max() <= 1e-10 * abs(v[0, 0])


def test_local_reading_has_no_cell_velocity():
    sim = new_sim(make_cfg(cells={"nx": 2, "ny": 2}))
    with pytest.raises(ValueError, match="velocity field"):
        sim.cell_velocities()
    with pytest.raises(ValueError, match="pressure"):
        sim.interaction_pressure()


_THREAD_SCRIPT = textwrap.dedent("""
    import sys, numpy as np
    sys.path.insert(0, {tests!r}); sys.path.insert(0, {here!r})
    from test_pressure import contact_fields
    from conftest import make_cfg, new_sim, run_with_threads
    import numba
    cfg = make_cfg(cells={{"nx": 2, "ny": 2}}, box={{"size": "auto"}}, model={{"velocity": "pressure"}},
                   adhesion={{"sigma": 0.5, "tau": 20.0}})
    sim = new_sim(cfg, contact_fields())
    v = []
    for _ in range(60):
        sim.advance(1)
        v.append(sim.cell_velocities())
    np.savez({out!r}, boxes=sim.boxes(), origins=sim.origins(), shapes=sim.box_shapes(),
             v=np.stack(v), omega=np.asarray(sim.omega()), P=sim.interaction_pressure())
    print(numba.get_num_threads())
""")


def test_thread_count_does_not_change_bits():
    here = Path(__file__).parent
    out = {}
    for n in (1, 2):
        path = str(here.parent / f".pressure-threads-{os.getpid()}-{n}.npz")
        run_with_threads(_THREAD_SCRIPT.format(tests=str(here.parent), here=str(here), out=path), n)
        out[n] = dict(np.load(path))
        os.unlink(path)
    assert np.abs(out[1]["v"]).max() > 0.01
    for k in out[1]:
        assert out[1][k].tobytes() == out[2][k].tobytes(), k
