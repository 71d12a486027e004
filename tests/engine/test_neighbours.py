"""Geometric neighbours (MODEL §4): n_ij = sum phi_i phi_j >= neighbours.overlap, from the fields at
the start of each step; reported as a sorted (M, 2) integer array with i < j."""

from __future__ import annotations

import numpy as np
import pytest

from conftest import make_cfg, new_sim, pairs_set


def brute_force_pairs(phi, threshold):
    N = phi.shape[0]
    flat = phi.reshape(N, -1)
    n = flat @ flat.T
    iu = np.triu_indices(N, 1)
    # guard: no overlap so close to the threshold that summation order could decide (1e-9 relative)
    assert np.all(np.abs(n[iu] - threshold) > 1e-9 * max(1.0, threshold))
    return {(int(i), int(j)) for i, j in zip(*iu) if n[i, j] >= threshold}


@pytest.mark.parametrize("overlap", [1.0, 4.0])
def test_neighbours_match_all_pairs_overlaps(relaxed_4x4, overlap):
    cfg = make_cfg(adhesion={"sigma": 1.1, "tau": 100.0}, neighbours={"overlap": overlap})
    sim = new_sim(cfg, relaxed_4x4)
    assert pairs_set(sim) == brute_force_pairs(sim.fields(), overlap)   # before the first step
    for _ in range(10):
        expect = brute_force_pairs(sim.fields(), overlap)    # fields at the start of the step
        sim.advance(3 if _ % 2 else 1)
        if _ % 2:
            continue
        p = np.asarray(sim.neighbour_pairs())
        assert p.ndim == 2 and p.shape[1] == 2 and np.issubdtype(p.dtype, np.integer)
        assert np.all(p[:, 0] < p[:, 1])
        assert [tuple(r) for r in p.tolist()] == sorted(set(map(tuple, p.tolist())))   # sorted, unique
        assert pairs_set(sim) == expect
        assert np.asarray(sim.omega()).shape == (len(p),)


def test_contact_threshold_between_two_cells():
    """Two discs brought closer step by step: a pair exactly when their overlap reaches the threshold."""
    from reference import disc
    Lx, Ly = 40, 72
    cfg = make_cfg(domain={"Lx": Lx, "Ly": Ly}, cells={"nx": 1, "ny": 2}, box={"size": 32},
                   model={"J0": 1e-9, "xi": 1e9})
    seen = set()
    for gap in (24.0, 20.0, 18.0, 16.0, 15.0, 14.0):
        phi = np.stack([disc(Lx, Ly, (20.0, 20.0), 7.0, 2.0), disc(Lx, Ly, (20.0, 20.0 + gap), 7.0, 2.0)])
        sim = new_sim(cfg, phi)
        expect = brute_force_pairs(sim.fields(), 1.0)
        sim.advance(1)
        assert pairs_set(sim) == expect
        seen.add(bool(expect))
    assert seen == {True, False}     # both sides of the threshold were exercised
