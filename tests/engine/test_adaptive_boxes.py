"""Adaptive per-cell boxes (``box.size = "auto"``; MODEL §1, §2, §3, §5 step 5; issue 15).

* mu is the exact derivative of F on a tissue whose boxes have different widths and heights, at box
  borders, in the cap region of the regularised adhesion, with non-uniform omega and active pins.
* F and mu agree with the full-lattice reference (``tests/reference.py``), each cell's field
  restricted to its own (rectangular) box.
* A 200-step trajectory across grows and shrinks agrees with the reference stepped the same way
  (Heun with phi_i held at 0 off its box, then cut to the boxes the engine chose), and every resize
  follows the documented rule: a side grows by box.step where its border row exceeds box.grow, and
  shrinks by box.step where its box.step + 1 outer rows stay at or below box.shrink.
* A resize changes F only by the border mass it drops; grown sites start at exactly 0.
* Invariants: zero padding outside each window, the full-lattice <-> box mapping, sides on the grid
  min + k step within [min, limit], boxes untouched by observers, bitwise identity for 1 and 2
  numba threads and across a state round trip over resizes.
* box.max: a cell that cannot grow stops the run with a SimulationError naming cell, side and size;
  without box.max a growing cell never stops for a box reason.
"""

from __future__ import annotations

import re
import textwrap
from pathlib import Path

import numpy as np
import pytest

from conftest import make_cfg, new_sim, pairs_set, run_with_threads
from reference import RefModel, disc, min_image, smooth

from mpfield import Simulation, SimulationError


# ---- helpers ------------------------------------------------------------------------------------
def rect_mask(origins, shapes, Lx, Ly):
    """(N, Lx, Ly) bool: True on each cell's (sx, sy) box at its unwrapped origin (MODEL §1)."""
    N = len(origins)
    m = np.zeros((N, Lx, Ly), bool)
    for i in range(N):
        ix = (origins[i][0] + np.arange(shapes[i][0])) % Lx
        iy = (origins[i][1] + np.arange(shapes[i][1])) % Ly
        m[i][np.ix_(ix, iy)] = True
    return m


def window(sim_or_state, i):
    """Cell i's box values (sx, sy) from boxes()/state()["phi"] and its shape."""
    if isinstance(sim_or_state, dict):
        buf, shp = sim_or_state["phi"], sim_or_state["shape"]
    else:
        buf, shp = sim_or_state.boxes(), sim_or_state.box_shapes()
    sx, sy = shp[i]
    return buf[i, :sx, :sy]


def ellipse(Lx, Ly, centre, ax, ay, lam=2.0):
    """A tanh-profiled ellipse (semi-axes ax, ay): phi = (1 - tanh(d/lam))/2, d ~ signed distance."""
    dx = min_image(np.arange(Lx)[:, None] - centre[0], Lx)
    dy = min_image(np.arange(Ly)[None, :] - centre[1], Ly)
    rho = np.sqrt((dx / ax) ** 2 + (dy / ay) ** 2)
    grad = np.sqrt((dx / ax ** 2) ** 2 + (dy / ay ** 2) ** 2) / np.maximum(rho, 1e-12)
    d = (rho - 1.0) / np.maximum(grad, 1e-12)
    return 0.5 * (1.0 - np.tanh(d / lam))


def ref_W(sim, cfg):
    """The reference's (N, N) adhesion matrix for what the engine uses now: the omega of its
    neighbour pairs (pins applied, sim.omega()) plus every pin active at the last step's time."""
    N = cfg.n_cells
    W = np.zeros((N, N))
    for (i, j), w in zip(np.asarray(sim.neighbour_pairs()).reshape(-1, 2), np.asarray(sim.omega())):
        W[i, j] = W[j, i] = w
    t = sim.t - cfg.dt if sim.step_index > 0 else sim.t
    for p in cfg.adhesion.pins:
        if p.start <= t < p.end:
            i, j = p.pair
            W[i, j] = W[j, i] = p.omega
    return W


def assert_on_grid(shapes, cfg):
    bx = cfg.box
    lim = cfg.box_limits
    for axis in range(2):
        s = np.asarray(shapes)[:, axis]
        assert np.all(s >= bx.min) and np.all(s <= lim[axis]), (axis, s, bx.min, lim)
        assert np.all((s - bx.min) % bx.step == 0), (axis, s, bx.min, bx.step)


# ---- 1-2: mu = dF/dphi and the reference on mixed box sizes ---------------------------------------
MIXED_L = (64, 60)


def mixed_config():
    Lx, Ly = MIXED_L
    pins = [{"cells": [0, 3], "omega": -2.3, "start": 0.0, "end": 50.0},   # diagonal: not neighbours
            {"cells": [1, 0], "omega": 1.9, "start": 0.0, "end": 50.0}]    # neighbours, pinned
    return make_cfg(domain={"Lx": Lx, "Ly": Ly}, cells={"nx": 2, "ny": 2, "R": 8.0},
                    box={"size": "auto"},
                    adhesion={"form": "regularised", "mean": 0.8, "sigma": 0.0, "pins": pins})


FLOOR = 2e-4


@pytest.fixture(scope="module", params=["centred", "wrapped"])
def mixed(request):
    """A 4-cell 2x2 cluster of differently deformed cells whose fitted auto boxes differ in width
    and height, phi > 1 in parts of every cell (bumped by smooth noise), non-uniform omega.

    After set_fields fits the boxes, FLOOR is added on every window site through state() /
    from_state (which keeps the boxes): every box site, border rows included, is then >= FLOOR, far
    from the kink of b at phi = 0, so a +-h finite difference with h << FLOOR is smooth.
    "wrapped": the same cluster moved by half the domain, so that every box crosses the periodic
    boundary on at least one axis (negative or >= L origins, windows split by the wrap).
    Returns (cfg, sim, phi on the full lattice, mask of the boxes).
    """
    cfg = mixed_config()
    Lx, Ly = MIXED_L
    rng = np.random.default_rng(15)
    c0 = np.array([Lx / 2 - 7.0 + 0.3, Ly / 2 - 7.0 - 0.2])
    if request.param == "wrapped":
        c0 = c0 + (Lx / 2, Ly / 2)
    cells = [(c0, 10.0, 6.0), (c0 + (14.0, 0.0), 6.0, 9.0), (c0 + (0.0, 14.0), 7.0, 7.0),
             (c0 + (14.0, 14.0), 5.0, 6.5)]
    phi = np.stack([ellipse(Lx, Ly, c, ax, ay) for c, ax, ay in cells])
    noise = smooth(rng.standard_normal(phi.shape), 4)
    noise /= np.abs(noise).max(axis=(1, 2), keepdims=True)
    phi = phi * (1.0 + 0.07 * (0.5 + 0.5 * noise))
    base = Simulation(cfg)
    base.set_fields(phi)
    pairs = np.asarray(base.neighbour_pairs()).reshape(-1, 2)
    # non-uniform OU omega of the neighbour pairs (the pin on (0, 1) overrides its value)
    base.set_omega(pairs, np.linspace(-0.7, 1.3, len(pairs)))
    st = base.state()
    for i in range(cfg.n_cells):
        sx, sy = st["shape"][i]
        st["phi"][i, :sx, :sy] += FLOOR
    sim = Simulation.from_state(cfg, st)
    shapes = sim.box_shapes()
    mask = rect_mask(sim.origins(), shapes, Lx, Ly)
    phi = sim.fields()
    # preconditions: really mixed sizes (different widths, different heights, some non-square)
    assert len({tuple(s) for s in shapes.tolist()}) >= 3, shapes
    assert len(set(shapes[:, 0].tolist())) >= 2 and len(set(shapes[:, 1].tolist())) >= 2, shapes
    assert np.any(shapes[:, 0] != shapes[:, 1]), shapes
    assert np.all(phi[mask] >= FLOOR) and np.all(phi[~mask] == 0.0)
    if request.param == "wrapped":
        o = sim.origins()
        crosses = (o < 0) | (o + shapes > np.array(MIXED_L))
        assert np.all(crosses.any(axis=1)), (o, shapes)
    return cfg, sim, phi, mask


def perturbed_energy(cfg, state, i, a, b, h):
    st = {k: (v.copy() if isinstance(v, np.ndarray) else v) for k, v in state.items()}
    st["phi"][i, a, b] += h
    s = Simulation.from_state(cfg, st)
    return s.free_energy()["total"]


def test_mixed_boxes_mu_is_exact_derivative_of_F(mixed):
    cfg, sim, phi, mask = mixed
    Lx, Ly = MIXED_L
    cap = cfg.adhesion.cap
    mu = np.asarray(sim.chemical_potential())
    F = sim.free_energy()
    assert np.all(mu[~mask] == 0.0), "mu must be reported as 0 outside each cell's box"
    # preconditions: adhesion and both pins enter F
    assert F["adh"] != 0.0
    assert len(pairs_set(sim)) >= 4 and (0, 3) not in pairs_set(sim)
    st = sim.state()
    o, shapes = sim.origins(), sim.box_shapes()
    rng = np.random.default_rng(7)
    h = 1e-5
    sites = []   # (cell, a, b) in box coordinates
    for i in range(cfg.n_cells):
        sx, sy = shapes[i]
        # every side's border row, the four corners, one row in
        sites += [(i, 0, sy // 2), (i, sx - 1, sy // 3), (i, sx // 2, 0), (i, sx // 3, sy - 1),
                  (i, 0, 0), (i, sx - 1, sy - 1), (i, 0, sy - 1), (i, sx - 1, 0),
                  (i, 1, sy // 2 + 1)]
        win = st["phi"][i, :sx, :sy]
        cap_sites = np.argwhere((win > 1.0 + 1e-3) & (win < 1.0 + cap - 1e-3))
        assert len(cap_sites) > 0, f"cell {i}: no site with 1 < phi < 1 + cap"
        for k in rng.choice(len(cap_sites), size=min(2, len(cap_sites)), replace=False):
            sites.append((i, *map(int, cap_sites[k])))
        # junction sites: where cell i overlaps others (global -> box coordinates)
        others = phi.sum(axis=0) - phi[i]
        gx = (o[i, 0] + np.arange(sx)) % Lx
        gy = (o[i, 1] + np.arange(sy)) % Ly
        junction = np.argwhere(win * others[np.ix_(gx, gy)] > 0.08)
        assert len(junction) > 0
        for k in rng.choice(len(junction), size=min(2, len(junction)), replace=False):
            sites.append((i, *map(int, junction[k])))
    worst, worst_site = 0.0, None
    for i, a, b in sites:
        v = st["phi"][i, a, b]
        # no +-h step crosses a kink of b (phi = 0, 1, 1 + cap)
        assert min(abs(v), abs(v - 1.0), abs(v - 1.0 - cap)) > 2 * h, (i, a, b, v)
        fd = (perturbed_energy(cfg, st, i, a, b, +h) - perturbed_energy(cfg, st, i, a, b, -h)) / (2 * h)
        m = mu[i, (o[i, 0] + a) % Lx, (o[i, 1] + b) % Ly]
        if abs(fd - m) > worst:
            worst, worst_site = abs(fd - m), (i, a, b, fd, m)
    # F is a piecewise quartic in one site value (kinks avoided): centred-difference truncation
    # h^2 F'''/6 ~ 1e-10; round-off of F (|F| ~ 1e3, eps 2e-16) over 2h ~ 1e-8. Both are far below
    # 1e-6 max|mu| (max|mu| ~ 1-10), the relative agreement.
    tol = 1e-6 * np.abs(mu).max() + 1e-9
    print(f"FD on mixed boxes {shapes.tolist()}: worst |FD - mu| = {worst:.3g} (tol {tol:.3g}), "
          f"{len(sites)} sites, worst at {worst_site}")
    assert worst <= tol, f"|FD - mu| = {worst:.3g} > {tol:.3g} at (cell, a, b, FD, mu) = {worst_site}"


def check_against_reference(cfg, sim):
    """F terms (1e-10 relative to max(1, |F|)) and mu on each box (1e-10 absolute, mu ~ O(1)) of the
    engine against tests/reference.py on sim.fields() (each cell restricted to its own box)."""
    d = cfg.domain
    phi = sim.fields()
    ref = RefModel(cfg)
    W = ref_W(sim, cfg)
    Fr, mur = ref.free_energy(phi, W), ref.chemical_potential(phi, W)
    Fe, mue = sim.free_energy(), np.asarray(sim.chemical_potential())
    # sums of ~1e4 terms in a different order: round-off ~1e-13 relative, so 1e-10 has a wide margin
    # and is well inside the 1e-9.
    for k in ("ch", "area", "rep", "adh", "total"):
        assert abs(Fe[k] - Fr[k]) <= 1e-10 * max(1.0, abs(Fr[k])), (k, Fe[k], Fr[k])
    m = rect_mask(sim.origins(), sim.box_shapes(), d.Lx, d.Ly)
    err = np.max(np.abs(mue - mur)[m])
    assert err <= 1e-10 * max(1.0, np.abs(mur[m]).max()), err
    assert np.all(mue[~m] == 0.0)
    return Fr, W


def test_mixed_boxes_match_full_lattice_reference(mixed):
    cfg, sim, phi, mask = mixed
    ref = RefModel(cfg)
    # before the first step the neighbour set is that of the fields held (here: before the floor,
    # which adds < 0.1 to each overlap; checked equal)
    assert pairs_set(sim) == set(ref.neighbour_pairs(phi))
    _, W = check_against_reference(cfg, sim)
    assert W[0, 3] == -2.3 and W[0, 1] == 1.9          # both pins are in the comparison
    assert len(np.unique(W[W != 0])) >= 4               # non-uniform omega too


# ---- 3-4: a trajectory across grows and shrinks ---------------------------------------------------
TRAJ_L = (60, 52)


def traj_config(**box):
    # J0 = 0.05 (5x the default) so that a grow and several shrinks happen within 200 steps; a pin
    # on the neighbour pair (0, 1) switches on and off during the run; sigma = 0 keeps omega at the
    # mean, which the reference's stepper implements.
    Lx, Ly = TRAJ_L
    return make_cfg(domain={"Lx": Lx, "Ly": Ly}, cells={"nx": 1, "ny": 2},
                    box={"size": "auto", **box}, model={"J0": 0.05},
                    adhesion={"mean": 0.5, "sigma": 0.0,
                              "pins": [{"cells": [0, 1], "omega": 1.2, "start": 8.0, "end": 20.0}]})


def traj_fields():
    """Cell 0 a small disc (r0 = 4, lam 2) that grows towards R: its box must grow; cell 1 a disc
    with a wide interface (lam 3.2) that sharpens to lam = 2: its box must shrink."""
    Lx, Ly = TRAJ_L
    return np.stack([disc(Lx, Ly, (22.3, 20.2), 4.0, 2.0), disc(Lx, Ly, (33.1, 30.7), 6.0, 3.2)])


def masked_heun(ref, phi, mask, W):
    """MODEL §5 step 4 on the full lattice with phi_i held at 0 off its box (§3): mu and the RHS
    exist on the box only."""
    k1 = ref.rhs(phi, W) * mask
    ps = phi + ref.dt * k1
    k2 = ref.rhs(ps, W) * mask
    return phi + ref.dt * 0.5 * (k1 + k2)


def side_moves(o0, s0, o1, s1):
    """Per axis: how far the low (-) and high (+) sides moved out (negative: in)."""
    lo = o0 - o1
    hi = (o1 + s1) - (o0 + s0)
    return lo, hi


def band(box, axis, high, width):
    """The `width` outermost rows of a box on one side."""
    if axis == 0:
        return box[-width:, :] if high else box[:width, :]
    return box[:, -width:] if high else box[:, :width]


def ref_resize(pre, o0, s0, cfg):
    """The reference's box decision (box docs in mpfield/config.py, MODEL §5 step 5) from the
    fields after the Heun step on the old boxes: per side, out by box.step when the border row has
    phi > box.grow, in by box.step when the box.step + 1 outer rows have |phi| <= box.shrink."""
    bx, lim = cfg.box, cfg.box_limits
    Lx, Ly = pre.shape[1:]
    o1, s1 = o0.copy(), s0.copy()
    for i in range(len(pre)):
        box = pre[i][np.ix_((o0[i, 0] + np.arange(s0[i, 0])) % Lx, (o0[i, 1] + np.arange(s0[i, 1])) % Ly)]
        for axis in range(2):
            move = []
            for high in (False, True):
                if band(box, axis, high, 1).max() > bx.grow:
                    move.append(bx.step)
                elif np.abs(band(box, axis, high, bx.step + 1)).max() <= bx.shrink:
                    move.append(-bx.step)
                else:
                    move.append(0)
            size = s0[i, axis] + sum(move)
            # where box.min or the limit would decide between the sides the rule above is not
            # enough; the trajectory is chosen so that this never happens
            assert bx.min <= size <= lim[axis], ("reference rule undecided", i, axis, move)
            o1[i, axis] -= move[0]
            s1[i, axis] = size
    return o1, s1


@pytest.fixture(scope="module")
def trajectory():
    """200 steps of the engine, each followed by the masked reference step from the engine's
    fields at the start of the step; records what every test of this section needs. At every step
    that resized a box, and every 25 steps, F is read and every observer is called, with the boxes
    read again afterwards (observers must not move a box)."""
    cfg = traj_config()
    Lx, Ly = TRAJ_L
    sim = new_sim(cfg, traj_fields())
    ref = RefModel(cfg)
    rec = []
    # the free-running reference: its own fields and boxes, decided by its own rule
    ref_phi = sim.fields()
    ref_o, ref_s = sim.origins(), sim.box_shapes()
    for step in range(200):
        m = rect_mask(ref_o, ref_s, Lx, Ly)
        p = masked_heun(ref, ref_phi, m, ref.omega_matrix(ref.neighbour_pairs(ref_phi), ref.time(step)))
        ref_o, ref_s = ref_resize(p, ref_o, ref_s, cfg)
        ref_phi = np.where(rect_mask(ref_o, ref_s, Lx, Ly), p, 0.0)
        phi0 = sim.fields()
        o0, s0 = sim.origins(), sim.box_shapes()
        m0 = rect_mask(o0, s0, Lx, Ly)
        pairs = ref.neighbour_pairs(phi0)
        W = ref.omega_matrix(pairs, ref.time(step))
        pre = masked_heun(ref, phi0, m0, W)        # the step before any resize, on the old boxes
        sim.advance(1)
        o1, s1 = sim.origins(), sim.box_shapes()
        m1 = rect_mask(o1, s1, Lx, Ly)
        r = dict(step=step, o0=o0, s0=s0, o1=o1, s1=s1, pairs=pairs, W=W, pre=pre,
                 cut=np.where(m1, pre, 0.0), eng=sim.fields(), boxes=sim.boxes(), eng_pairs=pairs_set(sim),
                 free=(ref_phi, ref_o, ref_s))
        if not (np.array_equal(o0, o1) and np.array_equal(s0, s1)) or step % 25 == 0:
            r["Fe"] = sim.free_energy()
            sim.chemical_potential(), sim.fields(), sim.state(), sim.centres(), sim.areas()
            sim.omega(), sim.neighbour_pairs(), sim.advance(0)
            r["after_obs"] = (sim.boxes(), sim.box_shapes(), sim.origins())
        rec.append(r)
    return cfg, ref, rec, sim


def test_trajectory_across_grow_and_shrink_matches_reference(trajectory):
    cfg, ref, rec, sim = trajectory
    grew = shrank = False
    worst = 0.0
    for r in rec:
        d = r["s1"] - r["s0"]
        grew |= bool(np.any(d > 0))
        shrank |= bool(np.any(d < 0))
        # same neighbour rule (MODEL §4) from the same fields
        assert r["eng_pairs"] == set(r["pairs"]), r["step"]
        # the engine's fields = the reference step cut to the boxes the engine chose
        worst = max(worst, np.abs(r["eng"] - r["cut"]).max())
        assert worst <= 1e-10, (r["step"], worst)
    # explicit: the run crossed at least one grow and one shrink
    assert grew and shrank, "no grow or no shrink in 200 steps: the test does not exercise resizing"
    # round-off only: each step differs by ~1e-16 |RHS| in summation order; the flow is contracting,
    # so 200 steps stay ~1e-14, and 1e-10 catches any modelling difference (a term missing at a box
    # border, a dropped value above 1e-10, a wrong stage).
    print(f"trajectory: max |engine - reference| over 200 steps = {worst:.3g}")


def test_trajectory_matches_free_running_reference_with_its_own_boxes(trajectory):
    """The reference run on its own for 200 steps (its own fields, its own box decisions) ends
    where the engine does: the same boxes at every step, the same fields to round-off."""
    cfg, ref, rec, sim = trajectory
    worst = 0.0
    for r in rec:
        phi, o, s = r["free"]
        assert np.array_equal(s, r["s1"]) and np.array_equal(o, r["o1"]), (r["step"], s, r["s1"], o, r["o1"])
        worst = max(worst, np.abs(r["eng"] - phi).max())
    # as above: round-off of ~1e-16 per step on a contracting flow; 1e-10 over 200 steps
    print(f"free-running reference: max |engine - reference| = {worst:.3g}")
    assert worst <= 1e-10
    assert any(np.any(r["s1"] > r["s0"]) for r in rec) and any(np.any(r["s1"] < r["s0"]) for r in rec)


def test_resizes_follow_the_documented_rule(trajectory):
    """Per side, decided from the state after the Heun step (the reference's `pre`): out by box.step
    when the border row has phi > box.grow (room allowing), in by box.step when the box.step + 1
    outer rows have |phi| <= box.shrink (min allowing), otherwise unchanged."""
    cfg, ref, rec, sim = trajectory
    bx = cfg.box
    lim = cfg.box_limits
    Lx, Ly = TRAJ_L
    events = 0
    for r in rec:
        lo, hi = side_moves(r["o0"], r["s0"], r["o1"], r["s1"])
        for i in range(cfg.n_cells):
            ix = (r["o0"][i, 0] + np.arange(r["s0"][i, 0])) % Lx
            iy = (r["o0"][i, 1] + np.arange(r["s0"][i, 1])) % Ly
            box = r["pre"][i][np.ix_(ix, iy)]
            for axis in range(2):
                size = r["s0"][i, axis]
                for high, move in ((False, lo[i, axis]), (True, hi[i, axis])):
                    where = (r["step"], i, axis, "+" if high else "-", int(move))
                    assert move in (-bx.step, 0, bx.step), where
                    border = band(box, axis, high, 1).max()
                    quiet = np.abs(band(box, axis, high, bx.step + 1)).max() <= bx.shrink
                    if move > 0:
                        events += 1
                        assert border > bx.grow, where
                    elif move < 0:
                        events += 1
                        assert quiet, where
                    else:
                        # unchanged: no reason to grow (or no room), no reason to shrink (or at min)
                        assert border <= bx.grow or size + bx.step > lim[axis], where
                        assert not quiet or size - 2 * bx.step < bx.min, where
    assert events >= 2


def test_resize_changes_F_only_by_the_dropped_border_mass(trajectory):
    """At every step, F after the step (engine) equals the reference F of the stepped fields cut to
    the new boxes; the cut itself changes F by sum mu d (d the dropped values, all <= box.shrink)
    up to second order; grown rows of boxes() are exactly 0."""
    cfg, ref, rec, sim = trajectory
    bx = cfg.box
    n_shrink = n_grow = 0
    checked = 0
    for r in rec:
        W = r["W"]
        if "Fe" not in r:
            assert np.array_equal(r["s0"], r["s1"]) and np.array_equal(r["o0"], r["o1"])
            continue
        checked += 1
        # F of the engine after the step = F of the fields it holds, with the step's partners
        Fcut = ref.free_energy(r["cut"], W)
        for k in ("ch", "area", "rep", "adh", "total"):
            assert abs(r["Fe"][k] - Fcut[k]) <= 1e-10 * max(1.0, abs(Fcut[k])), (r["step"], k)
        dropped = r["pre"] - r["cut"]
        if np.any(r["s1"] < r["s0"]):
            n_shrink += 1
            assert np.any(dropped != 0.0)
        if not np.any(dropped):
            continue
        # only what a shrink may drop (MODEL §5: values at most the shrink threshold)
        assert np.abs(dropped).max() <= bx.shrink, (r["step"], np.abs(dropped).max())
        Fpre = ref.free_energy(r["pre"], W)["total"]
        mu = ref.chemical_potential(r["pre"], W)
        dF = Fpre - Fcut["total"]
        first = float(np.sum(mu * dropped))
        # F(pre) - F(pre - d) = sum mu d - 1/2 d.H.d + ...; |H| <= ~(8 gamma/lam)(1 + 6 phi^2) +
        # 16 gamma lam + adhesion ~ 1e2 per site, so the remainder is below 1e2 sum d^2.
        second = 1e2 * float(np.sum(dropped ** 2))
        assert abs(dF - first) <= second + 1e-12 * abs(Fpre), (r["step"], dF, first, second)
        print(f"step {r['step']}: dropped max {np.abs(dropped).max():.2g} sum {np.abs(dropped).sum():.2g}, "
              f"dF = {dF:.3g}, sum mu d = {first:.3g}, |dF - sum mu d| = {abs(dF - first):.2g} "
              f"<= {second:.2g}")
        # hence bounded by terms linear in the dropped |phi|
        assert abs(dF) <= np.abs(mu[dropped != 0]).max() * np.abs(dropped).sum() + second + 1e-12 * abs(Fpre)
    for r in rec:
        lo, hi = side_moves(r["o0"], r["s0"], r["o1"], r["s1"])
        for i in range(cfg.n_cells):
            box = r["boxes"][i, :r["s1"][i, 0], :r["s1"][i, 1]]
            for axis in range(2):
                if lo[i, axis] > 0:
                    n_grow += 1
                    rows = box[:lo[i, axis], :] if axis == 0 else box[:, :lo[i, axis]]
                    assert np.all(rows == 0.0), (r["step"], i, axis, "-")
                if hi[i, axis] > 0:
                    n_grow += 1
                    rows = box[-hi[i, axis]:, :] if axis == 0 else box[:, -hi[i, axis]:]
                    assert np.all(rows == 0.0), (r["step"], i, axis, "+")
    assert n_shrink >= 1 and n_grow >= 1 and checked >= 10


def test_reference_agreement_on_boxes_the_run_adapted(trajectory):
    """F and mu against the reference on the mixed boxes the dynamics produced (end of the run)."""
    cfg, ref, rec, sim = trajectory
    assert len({tuple(s) for s in sim.box_shapes().tolist()}) == 2   # the two cells differ
    check_against_reference(cfg, sim)


# ---- 5: invariants ---------------------------------------------------------------------------------
def check_layout(cfg, buf, shapes, o, f):
    """boxes() buffer, box_shapes(), origins() and fields() of one moment, checked against each
    other and the size grid."""
    d = cfg.domain
    assert shapes.dtype == np.int64 and shapes.shape == (cfg.n_cells, 2)
    assert o.dtype == np.int64 and o.shape == (cfg.n_cells, 2)
    assert_on_grid(shapes, cfg)
    assert buf.shape[1] >= shapes[:, 0].max() and buf.shape[2] >= shapes[:, 1].max()
    for i in range(cfg.n_cells):
        sx, sy = shapes[i]
        # zero padding: every buffer value outside the window is exactly 0
        assert np.all(buf[i, sx:, :] == 0.0) and np.all(buf[i, :, sy:] == 0.0), i
        # MODEL §1 mapping, exact: box site (a, b) is global ((o_x + a) mod Lx, (o_y + b) mod Ly)
        ix = (o[i, 0] + np.arange(sx)) % d.Lx
        iy = (o[i, 1] + np.arange(sy)) % d.Ly
        assert np.array_equal(f[i][np.ix_(ix, iy)], buf[i, :sx, :sy]), i
        off = np.ones((d.Lx, d.Ly), bool)
        off[np.ix_(ix, iy)] = False
        assert np.all(f[i][off] == 0.0), i
        # lattice sum = box sum (the same values; the order of summation may differ)
        assert abs(f[i].sum() - buf[i, :sx, :sy].sum()) <= 1e-12 * np.abs(f[i]).sum(), i
        assert np.array_equal(np.sort(f[i][~off]), np.sort(buf[i, :sx, :sy].ravel())), i


def test_layout_invariants_through_resizes(trajectory):
    cfg, ref, rec, sim = trajectory
    s = new_sim(cfg, traj_fields())
    check_layout(cfg, s.boxes(), s.box_shapes(), s.origins(), s.fields())
    changes = observed = 0
    for r in rec:
        check_layout(cfg, r["boxes"], r["s1"], r["o1"], r["eng"])
        changes += not np.array_equal(r["s0"], r["s1"])
        # per step, each side moves by at most one box.step
        assert np.all(np.abs(r["s1"] - r["s0"]) <= 2 * cfg.box.step)
        if "after_obs" in r:
            # boxes change only at step ends: no observer (nor advance(0)) moves one
            observed += 1
            buf, shp, org = r["after_obs"]
            assert np.array_equal(buf, r["boxes"]) and np.array_equal(shp, r["s1"])
            assert np.array_equal(org, r["o1"])
        # the box held at the start of a step is the one the previous step ended with
    for prev, nxt in zip(rec[:-1], rec[1:]):
        assert np.array_equal(prev["s1"], nxt["s0"]) and np.array_equal(prev["o1"], nxt["o0"])
    assert changes >= 2 and observed >= 10


def noisy_config():
    """traj_config with OU adhesion (sigma = 1.1, tau = 100) and interface noise (D_phi = 0.05): the
    random draws per step depend on the box sizes (one per box site), so resizes must not make
    them depend on the thread count or on a restart. Measured: shrinks at steps 49-113, grows at
    159-169."""
    return traj_config().replace({"adhesion.sigma": 1.1, "adhesion.tau": 100.0, "model.D_phi": 0.05})


_THREAD_SCRIPT = textwrap.dedent("""
    import sys, numpy as np
    sys.path.insert(0, {tests!r}); sys.path.insert(0, {here!r})
    from test_adaptive_boxes import noisy_config, traj_fields
    from mpfield import Simulation
    import numba
    cfg = noisy_config()
    sim = Simulation(cfg)
    sim.set_fields(traj_fields())
    shapes = [sim.box_shapes()]
    for _ in range(200):
        sim.advance(1)
        shapes.append(sim.box_shapes())
    st = sim.state()
    np.savez({out!r}, boxes=sim.boxes(), origins=sim.origins(), shapes=np.stack(shapes),
             fields=sim.fields(), omega=np.asarray(sim.omega()), rng=st["rng"],
             F=np.array(list(sim.free_energy().values())))
    print(numba.get_num_threads())
""")


def test_thread_count_does_not_change_bits_across_resizes(tmp_path):
    here = Path(__file__).parent
    out = {}
    for n in (1, 2):
        path = str(tmp_path / f"out{n}.npz")
        run_with_threads(_THREAD_SCRIPT.format(tests=str(here.parent), here=str(here), out=path), n)
        out[n] = dict(np.load(path))
    dsh = np.diff(out[1]["shapes"], axis=0)
    assert np.any(dsh > 0) and np.any(dsh < 0), "the stretch must contain a grow and a shrink"
    for k in ("boxes", "origins", "shapes", "fields", "omega", "rng", "F"):
        assert out[1][k].tobytes() == out[2][k].tobytes(), k


def _copy_state(st):
    return {k: (v.copy() if isinstance(v, np.ndarray) else v) for k, v in st.items()}


def test_state_roundtrip_bitwise_across_a_resize():
    """advance A, save, rebuild, advance B == advance A + B, with resizes after the save (and the
    save itself right after a resize, when the buffer may be larger than the boxes)."""
    cfg = noisy_config()
    full = new_sim(cfg, traj_fields())
    shapes = [full.box_shapes()]
    for _ in range(200):
        full.advance(1)
        shapes.append(full.box_shapes())
    steps = [k for k in range(1, 201) if not np.array_equal(shapes[k], shapes[k - 1])]
    assert len(steps) >= 2 and any(np.any(shapes[k] > shapes[k - 1]) for k in steps[1:])
    A = steps[0]                                # saved right after the first resize
    B = 200 - A                                 # continued past every later one, a grow included
    a = new_sim(cfg, traj_fields())
    a.advance(A)
    st = a.state()
    assert np.array_equal(st["shape"], shapes[A])
    b = Simulation.from_state(cfg, _copy_state(st))
    assert np.array_equal(b.box_shapes(), a.box_shapes()) and np.array_equal(b.origins(), a.origins())
    assert b.boxes().tobytes() == a.boxes().tobytes()
    a.advance(B)
    b.advance(B)
    assert not np.array_equal(st["shape"], b.box_shapes())   # resized after the restart
    sa, sb, sf = a.state(), b.state(), full.state()
    for k in sf:
        assert np.asarray(sb[k]).tobytes() == np.asarray(sa[k]).tobytes(), k
        if k != "phi":   # the buffer's padding may differ (it only grows); its windows may not
            assert np.asarray(sb[k]).tobytes() == np.asarray(sf[k]).tobytes(), k
    for i in range(cfg.n_cells):
        assert window(b, i).tobytes() == window(full, i).tobytes(), i
    assert b.fields().tobytes() == full.fields().tobytes()
    assert np.asarray(b.omega()).tobytes() == np.asarray(full.omega()).tobytes()
    Fb, Ff = b.free_energy(), full.free_energy()
    assert all(Fb[k] == Ff[k] for k in Ff)


# ---- 6: box.max --------------------------------------------------------------------------------------
def growing_config(**box):
    """Two growing cells: R = 12, started from discs of r0 = 4 (boxes 32), domain 60 x 52."""
    return make_cfg(domain={"Lx": 60, "Ly": 52}, cells={"nx": 1, "ny": 2, "R": 12.0, "init_radius": 4.0},
                    box={"size": "auto", **box}, model={"J0": 0.05})


GROW_STEPS = 500   # the capped run stops at step 367 (measured)


def test_box_max_stops_the_run_naming_cell_side_and_size():
    cfg = growing_config(max=32)
    sim = Simulation(cfg)
    assert np.all(sim.box_shapes() == 32)
    with pytest.raises(SimulationError) as e:
        sim.advance(GROW_STEPS)
    err = e.value
    msg = str(err)
    i = err.cell
    assert err.cause == "leak" and i in (0, 1) and err.step == sim.step_index
    assert re.search(rf"\bcell {i}\b", msg) and f"step {err.step}" in msg, msg
    side = re.search(r"([-+])([xy]) side", msg)                    # the side ...
    assert side, msg
    sx, sy = sim.box_shapes()[i]
    assert f"{sx} x {sy}" in msg and "box.max = 32" in msg, msg     # ... the size and the limit
    # the named side is one where the field passed box.leak, on an axis where the box is at box.max
    axis, high = "xy".index(side.group(2)), side.group(1) == "+"
    assert band(window(sim, i), axis, high, 1).max() > cfg.box.leak
    assert sim.box_shapes()[i, axis] == 32
    assert_on_grid(sim.box_shapes(), cfg)


def test_without_box_max_a_growing_cell_never_stops_for_a_box_reason():
    cfg = growing_config()
    sim = Simulation(cfg)
    s0 = sim.box_shapes().copy()
    leak = cfg.box.leak
    for _ in range(600 // 20):
        sim.advance(20)         # raises SimulationError on any failed check, box or other
        for i in range(cfg.n_cells):
            w = window(sim, i)
            assert max(w[0].max(), w[-1].max(), w[:, 0].max(), w[:, -1].max()) <= leak
    s1 = sim.box_shapes()
    # it grew on both axes, past the 32 that stops the capped run at step 367, to 40 x 40 (measured:
    # 36 at step 300, 40 by step 400)
    assert np.all(s1 >= 40), (s0, s1)
    assert_on_grid(s1, cfg)
