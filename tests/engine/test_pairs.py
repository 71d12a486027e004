"""The pair bookkeeping kernels (mpfield/engine/kernels/pairs.py) against NumPy sorted-key look-ups."""

import numpy as np

from mpfield.engine.kernels import pairs as P


def _random_pairs(rng, n, m):
    keys = np.unique(rng.integers(0, n * n, m))
    i, j = keys // n, keys % n
    ok = i < j
    return np.stack([i[ok], j[ok]], axis=1).astype(np.int64)


def test_carry_omega_and_edge_values_match_numpy():
    rng = np.random.default_rng(1)
    n = 40
    for _ in range(20):
        old, new = _random_pairs(rng, n, 300), _random_pairs(rng, n, 300)
        om = rng.normal(size=len(old))
        got = P.carry_omega(old, om, new, n, 0.25)
        ko, kn = old[:, 0] * n + old[:, 1], new[:, 0] * n + new[:, 1]
        want = np.full(len(new), 0.25)
        pos = np.searchsorted(ko, kn)
        hit = (pos < len(ko)) & (ko[np.minimum(pos, len(ko) - 1)] == kn)
        want[hit] = om[pos[hit]]
        assert np.array_equal(got, want)
        # directed edges: every (i, j), i != j, in CSR order
        src = np.repeat(np.arange(n), n - 1)
        nbr = np.array([j for i in range(n) for j in range(n) if j != i], np.int64)
        start = np.arange(0, n * (n - 1) + 1, n - 1, dtype=np.int64)
        ev = P.edge_values(start, nbr, new, om[:len(new)] if len(om) >= len(new) else np.resize(om, len(new)), n)
        vals = om[:len(new)] if len(om) >= len(new) else np.resize(om, len(new))
        d = {tuple(p): v for p, v in zip(new.tolist(), vals)}
        want_e = np.array([d.get((min(a, b), max(a, b)), 0.0) for a, b in zip(src, nbr)])
        assert np.array_equal(ev, want_e)


def test_overlap_pairs_keeps_upper_edges_at_or_above_threshold_in_order():
    start = np.array([0, 2, 4, 5], np.int64)
    nbr = np.array([1, 2, 0, 2, 1], np.int64)
    ov = np.array([0.5, 0.1, 0.5, 0.2, 0.2])
    assert P.overlap_pairs(start, nbr, ov, 0.2).tolist() == [[0, 1], [1, 2]]
    assert P.overlap_pairs(start, nbr, ov, 0.6).shape == (0, 2)


def test_health_ok_fails_on_each_check_and_skips_removed_cells():
    diag = np.zeros((3, 9))
    diag[:, 1], diag[:, 2], diag[:, 3], diag[:, 4] = 0.0, 1.0, 200.0, 1e-5
    shape = np.full((3, 2), 32, np.int64)
    assert P.health_ok(diag, shape, 10.0, 600.0, 1e-3)
    for col, bad in ((0, 1.0), (1, -0.6), (2, 1.6), (3, 5.0), (3, 700.0), (4, 0.01), (2, np.nan)):
        d = diag.copy()
        d[1, col] = bad
        assert not P.health_ok(d, shape, 10.0, 600.0, 1e-3)
        s = shape.copy()
        s[1] = 0                                   # a removed cell: its area and border are not judged
        if col in (3, 4):
            assert P.health_ok(d, s, 10.0, 600.0, 1e-3)


def test_stepper_edge_omega_follows_new_pairs_and_new_omega():
    """The stepper keeps the edge -> pair index while edges and pairs stay; a changed pair list or
    new edges rebuild it, and every answer equals the uncached look-up."""
    import dataclasses
    from conftest import make_cfg, new_sim
    from mpfield.engine import neighbours
    sim = new_sim(make_cfg({"adhesion.sigma": 1.1, "adhesion.tau": 100.0}))
    sim.advance(300)                                         # neighbours from t = 50 on (conftest)
    stp, st = sim._stepper, sim._state
    edges = stp.edges(st.origin, st.shape)
    rng = np.random.default_rng(3)
    pairs = st.pairs
    index = None
    for trial in range(6):
        if trial == 3:                                       # a pair lost: a new list, same edges
            pairs = np.delete(pairs, 1, axis=0)
        if trial == 5:                                       # new edges: cell 0's in reverse order
            nbr = edges.nbr.copy()
            nbr[edges.start[0]:edges.start[1]] = nbr[edges.start[0]:edges.start[1]][::-1]
            edges = dataclasses.replace(edges, nbr=nbr)
        omega = rng.normal(size=len(pairs))
        got = stp.edge_omega(edges, pairs, omega)
        assert np.array_equal(got, neighbours.edge_omega(edges, pairs, omega, stp.n_cells))
        assert np.count_nonzero(got) == 2 * len(pairs)      # each pair on its two directed edges
        assert (stp._index is index) == (trial in (1, 2, 4))   # kept, or rebuilt for new pairs or edges
        index = stp._index
