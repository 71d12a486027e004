"""Free energy and chemical potential of the box engine (MODEL §2-3).

* ``chemical_potential()`` is the exact derivative of ``free_energy()["total"]`` (centred finite
  differences of single site values), for the three adhesion forms, with nonzero omega and pins, on a
  random smooth 4-cell state, at box-border sites, junction sites and sites with 1 < phi < 1 + cap;
  also when the box plus the adhesion halo wraps around the periodic domain.
* The engine's F terms and mu agree with the full-lattice NumPy reference (``tests/reference.py``).
"""

from __future__ import annotations

import warnings

import numpy as np
import pytest

from conftest import box_mask, make_cfg, new_sim, pairs_set
from reference import RefModel, disc, smooth

FORMS = ("regularised", "squared", "linear")

# geometry variants: (Lx, Ly, B, spacing). "wrap": B + 2*halo > L, so the adhesion halo of a box
# overlaps the other side of the same box through the periodic boundary.
GEOMETRIES = {"open": (56, 52, 32, 14.0), "wrap": (34, 34, 32, 17.0)}


def cluster_state(Lx, Ly, spacing, rng, r=None, lam=2.0, bump=0.07):
    """A random smooth 4-cell state: a 2x2 square cluster of deformed discs.

    Each disc phi = (1 - tanh((r - r0)/lam))/2 is multiplied by (1 + bump * smooth noise), so that
    phi exceeds 1 (into the cap region) in parts of every cell and is strictly positive everywhere
    (no site sits at the kink of b at phi = 0). Cells 0-1, 0-2, 1-3, 2-3 touch; 0-3 and 1-2 are
    diagonal.
    """
    r = spacing / 2 if r is None else r   # discs touch at phi = 1/2
    c0 = np.array([Lx / 2 - spacing / 2 + 0.3, Ly / 2 - spacing / 2 - 0.2])
    centres = [c0, c0 + (spacing, 0.0), c0 + (0.0, spacing), c0 + (spacing, spacing)]
    phi = np.stack([disc(Lx, Ly, c, r, lam) for c in centres])
    noise = smooth(rng.standard_normal(phi.shape), 4)
    noise /= np.abs(noise).max(axis=(1, 2), keepdims=True)
    return phi * (1.0 + bump * (0.5 + 0.5 * noise))


def fd_config(form, Lx, Ly, B, pins=True):
    pin_list = [{"cells": [0, 3], "omega": -2.3, "start": 0.0, "end": 50.0},   # diagonal pair
                {"cells": [1, 0], "omega": 1.9, "start": 0.0, "end": 50.0}] if pins else []
    return make_cfg(domain={"Lx": Lx, "Ly": Ly}, cells={"nx": 2, "ny": 2, "R": 8.0},
                    box={"size": B},
                    adhesion={"form": form, "mean": 0.8, "sigma": 0.0, "pins": pin_list})


def settle(sim, phi, B, floor=2e-4):
    """set_fields(phi), then cut phi to the boxes the engine chose, add `floor` on them, set it again.

    The floor keeps every box site of every cell away from the kink of b at phi = 0 (the box corners
    are 22 sites from the cell centre, where the tanh tail is ~1e-6), and stays below box.leak.

    Returns the exact state held by the engine (so that sim.fields() == returned array), and the
    origins, checked unchanged by the second set_fields.
    """
    sim.set_fields(phi)
    o = np.array(sim.origins()).copy()
    m = box_mask(o, B, *phi.shape[1:])
    phi = np.where(m, phi + floor, 0.0)
    sim.set_fields(phi)
    assert np.array_equal(sim.origins(), o), "set_fields moved boxes of an already box-confined state"
    assert np.array_equal(sim.fields(), phi), "fields() does not return the field set on the boxes"
    return phi, o


def pick_sites(phi, o, B, cap, rng):
    """(cell, gx, gy) sites for the finite-difference check: box borders, cap region, junctions."""
    N, Lx, Ly = phi.shape
    sites = []
    for i in range(N):
        box = [(0, 5), (B - 1, B // 2), (B // 3, 0), (B // 2 + 1, B - 1), (1, 1), (B - 2, B - 2),
               (0, B - 1), (2, B // 2 - 3)]
        for a, b in box:
            sites.append((i, (o[i, 0] + a) % Lx, (o[i, 1] + b) % Ly))
        capmask = (phi[i] > 1.0 + 1e-3) & (phi[i] < 1.0 + cap - 1e-3)
        idx = np.argwhere(capmask)
        assert len(idx) > 0, "test state has no site with 1 < phi < 1 + cap"
        for k in rng.choice(len(idx), size=min(3, len(idx)), replace=False):
            sites.append((i, *idx[k]))
        others = phi.sum(axis=0) - phi[i]
        junction = np.argwhere((phi[i] * others) > 0.15)
        for k in rng.choice(len(junction), size=min(3, len(junction)), replace=False):
            sites.append((i, *junction[k]))
    return sites


@pytest.mark.parametrize("geometry", list(GEOMETRIES))
@pytest.mark.parametrize("form", FORMS)
def test_chemical_potential_is_derivative_of_free_energy(form, geometry, rng):
    Lx, Ly, B, spacing = GEOMETRIES[geometry]
    cfg = fd_config(form, Lx, Ly, B)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")   # the squared form warns about |omega| > 0.6
        sim = new_sim(cfg)
        phi, o = settle(sim, cluster_state(Lx, Ly, spacing, rng), B)
        mu = np.array(sim.chemical_potential())
        assert np.all(mu[~box_mask(o, B, Lx, Ly)] == 0.0), "mu must be reported as 0 outside a box"
        # precondition: adhesion actually enters (pairs at the mean, plus the two pins)
        assert len(pairs_set(sim)) >= 4
        assert sim.free_energy()["adh"] != 0.0
        h = 1e-5
        sites = pick_sites(phi, o, B, cfg.adhesion.cap, rng)
        # h is 1e-5, so no +-h step crosses a kink of b (phi = 0, 1, 1 + cap): checked here
        for i, x, y in sites:
            v = phi[i, x, y]
            assert min(abs(v), abs(v - 1.0), abs(v - 1.0 - cfg.adhesion.cap)) > 2 * h
        worst = 0.0
        for i, x, y in sites:
            F = []
            for s in (+h, -h):
                p = phi.copy()
                p[i, x, y] += s
                sim.set_fields(p)
                assert np.array_equal(sim.origins(), o), "perturbation moved a box; pick another site"
                F.append(sim.free_energy()["total"])
            fd = (F[0] - F[1]) / (2 * h)
            worst = max(worst, abs(fd - mu[i, x, y]))
    # tolerance of the issue: 1e-6 max|mu| + 1e-9. F is a quartic polynomial in one site value
    # (piecewise, kinks avoided), so the centred-difference truncation is h^2 F'''/6 ~ 1e-9, and the
    # round-off of F (|F| ~ 1e3, eps 2e-16) over 2h adds ~1e-8: both far below 1e-6 max|mu| ~ 1e-6.
    tol = 1e-6 * np.abs(mu).max() + 1e-9
    print(f"FD {form} {geometry}: worst={worst:.3g} tol={tol:.3g} nsites={len(sites)}")
    assert worst <= tol, f"max |FD - mu| = {worst:.3g} > {tol:.3g} ({form}, {geometry})"


@pytest.mark.parametrize("geometry", list(GEOMETRIES))
@pytest.mark.parametrize("form", FORMS)
def test_energy_and_mu_match_full_lattice_reference(form, geometry, rng):
    Lx, Ly, B, spacing = GEOMETRIES[geometry]
    cfg = fd_config(form, Lx, Ly, B)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        sim = new_sim(cfg)
        phi, o = settle(sim, cluster_state(Lx, Ly, spacing, rng), B)
        ref = RefModel(cfg)
        pairs = ref.neighbour_pairs(phi)
        # before the first step the engine uses the neighbour set of the fields it holds (MODEL §5)
        assert pairs_set(sim) == set(pairs)
        if geometry == "open":
            assert (0, 3) not in pairs   # the pinned diagonal pair is not a neighbour, yet counts in F_adh
        W = ref.omega_matrix(pairs, sim.t)
        Fr, mur = ref.free_energy(phi, W), ref.chemical_potential(phi, W)
        Fe, mue = sim.free_energy(), np.array(sim.chemical_potential())
    # F terms: sums of ~1e4 terms of size <= 1, |F| <= ~1e3; both codes sum in a different order, so
    # the difference is round-off, ~1e-13 relative: 1e-10 relative to max(1, |F|) has a wide margin.
    for k in ("ch", "area", "rep", "adh", "total"):
        assert abs(Fe[k] - Fr[k]) <= 1e-10 * max(1.0, abs(Fr[k])), (k, Fe[k], Fr[k])
    assert abs(Fe["total"] - (Fe["ch"] + Fe["area"] + Fe["rep"] + Fe["adh"])) <= 1e-12 * abs(Fe["total"])
    # mu_i on cell i's box only (MODEL §3); values are O(1), so 1e-10 absolute is ~1e4 ulps.
    m = box_mask(o, B, Lx, Ly)
    assert np.max(np.abs(mue - mur)[m]) <= 1e-10


def test_energy_terms_on_relaxed_tissue_match_reference(relaxed_4x4):
    """Same check on the relaxed 16-cell tissue with constant omega = 0.5 (regularised form)."""
    cfg = make_cfg(adhesion={"mean": 0.5})
    sim = new_sim(cfg, relaxed_4x4)
    phi = sim.fields()
    ref = RefModel(cfg)
    pairs = ref.neighbour_pairs(phi)
    assert len(pairs) == 48
    assert pairs_set(sim) == set(pairs)
    W = ref.omega_matrix(pairs, sim.t)
    Fr, Fe = ref.free_energy(phi, W), sim.free_energy()
    # as above: round-off only
    for k in ("ch", "area", "rep", "adh", "total"):
        assert abs(Fe[k] - Fr[k]) <= 1e-10 * max(1.0, abs(Fr[k])), (k, Fe[k], Fr[k])
    m = box_mask(np.array(sim.origins()), cfg.box.size, cfg.domain.Lx, cfg.domain.Ly)
    assert np.max(np.abs(np.array(sim.chemical_potential()) - ref.chemical_potential(phi, W))[m]) <= 1e-10


def test_zero_adhesion_forms_coincide(rng):
    """With omega = 0 and no pins, every adhesion form is the same model (MODEL §2): same F and mu."""
    Lx, Ly, B, spacing = GEOMETRIES["open"]
    out = []
    for form in FORMS:
        cfg = make_cfg(domain={"Lx": Lx, "Ly": Ly}, cells={"nx": 2, "ny": 2}, box={"size": B},
                       adhesion={"form": form})
        sim = new_sim(cfg)
        phi, _ = settle(sim, cluster_state(Lx, Ly, spacing, np.random.default_rng(3)), B)
        assert np.array_equal(sim.fields(), phi)
        out.append((sim.free_energy(), np.array(sim.chemical_potential())))
    for F, mu in out[1:]:
        assert F["adh"] == 0.0
        # identical arithmetic for every non-adhesion term; allow round-off only
        assert abs(F["total"] - out[0][0]["total"]) <= 1e-12 * abs(F["total"])
        assert np.max(np.abs(mu - out[0][1])) <= 1e-12


def test_isolated_highest_index_cell_does_not_break_partner_edges():
    """Cells 0-2 touch, cell 3 (the last index) has no interacting box: energy and steps still work
    (regression: the CSR count of partner edges failed when the last cells had no edges)."""
    import numpy as np
    from mpfield import Config, Simulation
    cfg = Config.from_dict({"domain": {"Lx": 120, "Ly": 104}, "cells": {"nx": 2, "ny": 2},
                            "box": {"size": 32}, "adhesion": {"mean": 0.5},
                            "time": {"equilibrate": 0.0, "duration": 10.0, "output_every": 1.0}})
    sim = Simulation(cfg)
    x, y = np.meshgrid(np.arange(120), np.arange(104), indexing="ij")
    centres = [(20, 20), (33, 20), (26.5, 31), (80, 70)]
    phi = np.stack([0.5 * (1 - np.tanh((np.hypot(x - cx, y - cy) - 7.0) / 2.0)) for cx, cy in centres])
    sim.set_fields(phi)
    assert len(sim.neighbour_pairs()) == 3          # the triangle 0-1-2; cell 3 alone
    F = sim.free_energy()
    assert np.isfinite(F["total"]) and F["adh"] < 0  # adhesive triangle, mean 0.5 > 0
    sim.advance(2)
    assert sim.step_index == 2
