"""A hexagonal tissue with sigma = 0 relaxes to every cell having exactly 6 neighbours, |psi6| > 0.95."""

from __future__ import annotations

import numpy as np
import pytest

from conftest import AUTO, make_cfg, new_sim, pairs_set
from reference import psi6

pytestmark = pytest.mark.physics


def check_hexagonal(sim, N, Lx, Ly):
    pairs = pairs_set(sim)
    deg = np.zeros(N, int)
    for i, j in pairs:
        deg[i] += 1
        deg[j] += 1
    assert np.all(deg == 6), np.bincount(deg)
    # psi6 from the centres (minimum image, MODEL §7); a perfect lattice gives 1, and a relaxed one
    # stays within a few per cent of it
    assert psi6(np.asarray(sim.centres()), pairs, Lx, Ly) > 0.95


def test_relaxed_4x4_is_hexagonal(relaxed_4x4):
    sim = new_sim(make_cfg(box=AUTO), relaxed_4x4)
    sim.advance(1)
    check_hexagonal(sim, 16, 60, 52)


def test_relaxed_10x10_paper_tissue_is_hexagonal():
    """The paper's system: 10 x 10 cells in 150 x 130, adaptive boxes, relaxed for 300 time units
    (1500 steps: ~3 s, so it runs in the default suite; the 4x4 case above is the reduced variant)."""
    cfg = make_cfg(box=AUTO, domain={"Lx": 150, "Ly": 130}, cells={"nx": 10, "ny": 10})
    sim = new_sim(cfg)
    sim.advance(1500)
    check_hexagonal(sim, 100, 150, 130)
