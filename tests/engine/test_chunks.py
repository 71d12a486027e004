"""The chunks of cells the step's kernels share among threads (mpfield/engine/kernels/chunks.py): they
cover every cell once, in order, with about equal work, and no kernel's result depends on them."""

from __future__ import annotations

import numpy as np
import pytest

from conftest import make_cfg, new_sim
from mpfield.engine import energy, neighbours
from mpfield.engine import kernels as K
from mpfield.engine.kernels import chunks, fields
from mpfield.engine.kernels.chunks import even_bounds


def _check_cover(b, n, nt):
    assert b.dtype == np.int64 and b.shape == (nt + 1,)
    assert b[0] == 0 and b[-1] == n
    assert np.all(np.diff(b) >= 0)


@pytest.mark.parametrize("nt", [1, 2, 3, 7])
def test_split_weights_covers_the_cells_with_shares_within_one_cell(nt):
    rng = np.random.default_rng(nt)
    for trial in range(20):
        n = int(rng.integers(1, 60))
        w = rng.uniform(0.5, 10.0, n) * (rng.uniform(size=n) < 0.9)    # some cells weigh nothing
        b = np.zeros(nt + 1, np.int64)
        chunks.split_weights(w, b)
        _check_cover(b, n, nt)
        c = np.concatenate([[0.0], np.cumsum(w)])
        for t in range(1, nt):                     # each cut within half a cell of its goal
            goal = c[-1] * t / nt
            k = b[t]
            assert k == 0 or c[k] - 0.5 * w[k - 1] < goal + 1e-9
            assert k == n or c[k] + 0.5 * w[k] >= goal - 1e-9


def test_split_of_equal_weights_is_the_even_split():
    for n, nt in [(100, 2), (100, 4), (12, 3), (40, 5)]:
        b = np.zeros(nt + 1, np.int64)
        chunks.split_weights(np.ones(n), b)
        assert np.array_equal(b, even_bounds(n, nt))


def test_even_bounds_take_at_most_one_chunk_per_cell():
    assert np.array_equal(even_bounds(3, 8), [0, 1, 2, 3])
    assert np.array_equal(even_bounds(0, 2), [0, 0])
    assert np.array_equal(even_bounds(10, 2), [0, 5, 10])


@pytest.fixture(scope="module")
def stepped():
    """A 6 x 6 tissue with adhesion after 200 steps, every third box then cropped by 4 x 2 sites (boxes
    of different sizes)."""
    sim = new_sim(make_cfg({"cells.nx": 6, "cells.ny": 6, "domain.Lx": 90, "domain.Ly": 78,
                            "box.size": "auto", "adhesion.sigma": 1.1, "adhesion.tau": 100.0}))
    sim.advance(200)
    stp, st = sim._stepper, sim._state
    for i in range(0, stp.n_cells, 3):
        st.shape[i] -= (4, 2)
        st.phi[i, st.shape[i, 0]:, :] = 0.0
        st.phi[i, :, st.shape[i, 1]:] = 0.0
    assert len({tuple(s) for s in st.shape}) > 1
    return stp, st


def test_step_bounds_balance_the_overlaps_and_the_boxes(stepped):
    """The overlaps' weights count each cell's edges to cells j > i, so in the lattice's order the
    first chunk of two has fewer cells than the second; each row's chunks share its weights within
    one cell's weight."""
    stp, st = stepped
    n = stp.n_cells
    edges = stp.edges(st.origin, st.shape)
    b = np.zeros((chunks.N_CHUNK_KINDS, 3), np.int64)
    chunks.step_bounds(st.shape, edges.start, edges.nbr, st.pairs, b)
    w_sites = 64.0 + st.shape[:, 0] * st.shape[:, 1]
    fwd = np.array([np.sum(edges.nbr[edges.start[i]:edges.start[i + 1]] > i) for i in range(n)])
    w_pairs = 1.0 + fwd + 3.0 * np.bincount(st.pairs[:, 0], minlength=n)
    for row, w in ((chunks.CHUNK_SITES, w_sites), (chunks.CHUNK_PAIRS, w_pairs)):
        _check_cover(b[row], n, 2)
        k = b[row, 1]
        assert abs(w[:k].sum() - w[k:].sum()) <= w.max() + 1e-9
    assert b[chunks.CHUNK_PAIRS, 1] < n // 2


def test_per_cell_kernels_do_not_depend_on_the_chunks(stepped):
    """prepare (with the tables), the overlaps and both Heun stages give the same bits for equal
    counts, very unequal chunks, empty chunks and one chunk per cell."""
    stp, st = stepped
    n = stp.n_cells
    edges = stp.edges(st.origin, st.shape)
    e = (edges.start, edges.nbr, edges.xp, edges.nxp, edges.yp, edges.nyp)
    k1 = np.random.default_rng(0).normal(size=st.phi.shape) * 0.01
    results = []
    for b in (even_bounds(n, 1), even_bounds(n, 2), np.array([0, 1, 2, n - 1, n], np.int64),
              np.array([0, 0, n // 3, n // 3, n], np.int64), even_bounds(n, n)):   # with empty chunks
        u, area = np.zeros_like(st.phi), np.zeros(n)
        tables = np.zeros_like(stp.tables)
        fields.prepare(st.phi, st.shape, stp.params, u, area, tables, b)
        ov = np.full(len(edges.nbr), np.nan)
        fields.pair_overlaps(st.phi, st.shape, tables, e, stp.halo, 0.5, ov, b)
        star, u2, area2 = np.zeros_like(st.phi), np.zeros_like(st.phi), np.zeros(n)
        fields.heun_predict(st.phi, st.shape, k1, stp.w, 0.2, star, stp.params, u2, area2, b)
        phi, diag = st.phi.copy(), np.zeros((n, K.N_DIAG))
        fields.heun_correct(phi, st.shape, k1, k1[:, ::-1].copy(), stp.w, 0.2, diag, b)
        results.append([u, area, tables, ov, star, u2, area2, phi, diag])
    assert not np.isnan(results[0][3]).any() and np.any(results[0][3] > 0.5)
    for other in results[1:]:
        for x, y in zip(results[0], other):
            assert np.array_equal(x, y)


def test_rhs_with_the_step_bounds_equals_the_even_split(stepped):
    stp, st = stepped
    edges = stp.edges(st.origin, st.shape)
    _, ap, ao = stp.partners(st.pairs, st.omega, st.step, st.alive)
    pe = energy.partner_edges(edges, neighbours.edge_omega(edges, ap, ao, stp.n_cells))
    w = energy.Workspace(stp.n_cells, *st.phi.shape[1:], stp.halo, stp.cfg.domain.Lx, stp.cfg.domain.Ly)
    energy._prepare(st.phi, st.origin, st.shape, stp.params, w)
    x = w.arrays
    two = x._replace(**{k: np.zeros((2,) + getattr(x, k).shape[1:]) for k in ("tpad", "tP2", "tY", "tT", "tmu")})
    b = np.zeros((chunks.N_CHUNK_KINDS, 3), np.int64)      # two chunks, whatever the thread count
    chunks.step_bounds(st.shape, edges.start, edges.nbr, st.pairs, b)
    assert not np.array_equal(b[chunks.CHUNK_PAIRS], even_bounds(stp.n_cells, 2))
    c = np.zeros_like(st.phi)
    fields.rhs(st.phi, st.origin, st.shape, pe, stp.params, two, c, even_bounds(stp.n_cells, 1))
    assert np.any(c != 0.0)
    for row in (chunks.CHUNK_SITES, chunks.CHUNK_PAIRS):      # the step's bounds, and uneven ones
        a = np.zeros_like(st.phi)
        fields.rhs(st.phi, st.origin, st.shape, pe, stp.params, two, a, b[row])
        assert np.array_equal(a, c)


def test_more_chunks_than_scratch_is_refused(stepped):
    stp, st = stepped
    w = stp.work
    m = w.scratch[0].shape[0]
    pe = energy.partner_edges(stp.edges(st.origin, st.shape), np.zeros(len(stp.edges(st.origin, st.shape).nbr)))
    energy._prepare(st.phi, st.origin, st.shape, stp.params, w)
    b = np.minimum(np.arange(m + 2), stp.n_cells).astype(np.int64)   # m + 1 chunks (empty ones too)
    b[-1] = stp.n_cells
    with pytest.raises(ValueError, match="more chunks of cells than the RHS has scratch"):
        fields.rhs(st.phi, st.origin, st.shape, pe, stp.params, w.arrays, np.zeros_like(st.phi), b)


def test_stepper_chunks_for_one_thread_and_after_a_change_of_threads(stepped):
    """One thread: one chunk of every cell, without weighing; two: the weighted split; one again: every
    cell once more (the bounds follow the thread count of each step)."""
    stp, st = stepped
    n = stp.n_cells
    edges = stp.edges(st.origin, st.shape)
    assert stp.chunk_bounds(st, edges, 1).tolist() == [[0, n], [0, n]]
    if stp.work.scratch[0].shape[0] >= 2:
        b = chunks.step_bounds
        want = np.zeros((chunks.N_CHUNK_KINDS, 3), np.int64)
        b(st.shape, edges.start, edges.nbr, st.pairs, want)
        assert np.array_equal(stp.chunk_bounds(st, edges, 2), want)
    assert stp.chunk_bounds(st, edges, 1).tolist() == [[0, n], [0, n]]
