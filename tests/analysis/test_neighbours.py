"""ΔN_i(t) from the CSR neighbour graph: scripted T1, set-based reference, validation."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from mpfield.analysis import NeighbourChanges, neighbour_changes


def to_csr(frames):
    """frames: list of iterables of (i, j) pairs -> (offsets, pairs) as stored in /neighbours."""
    rows = [np.array(sorted(f), dtype=np.int32).reshape(-1, 2) for f in frames]
    offsets = np.concatenate([[0], np.cumsum([len(r) for r in rows])]).astype(np.int64)
    return offsets, np.concatenate(rows) if rows else np.zeros((0, 2), np.int32)


def reference(frames, n_cells):
    """MODEL §7 literally: ΔN_i += |N_i(t) △ N_i(t - dt_out)| with Python sets."""
    def nbrs(f):
        out = [set() for _ in range(n_cells)]
        for i, j in f:
            out[i].add(j)
            out[j].add(i)
        return out
    dn = np.zeros((len(frames), n_cells), dtype=np.int64)
    for k in range(1, len(frames)):
        prev, cur = nbrs(frames[k - 1]), nbrs(frames[k])
        dn[k] = dn[k - 1] + [len(prev[i] ^ cur[i]) for i in range(n_cells)]
    return dn


def test_scripted_t1():
    # six cells in a 3 x 2 patch; a, b = 1, 4 touch across the middle; c, d = 2, 3 do not.
    a, b, c, d = 1, 4, 2, 3
    before = {(0, 1), (1, 2), (0, 3), (3, 4), (4, 5), (2, 5), (1, 3), (a, b), (2, 4)}
    after = (before - {(a, b)}) | {(c, d)}
    frames = [before, before, after, after, after]
    offsets, pairs = to_csr(frames)
    dn = neighbour_changes(offsets, pairs, n_cells=6)
    assert dn.shape == (5, 6) and dn.dtype == np.int64
    expected = np.zeros((5, 6), dtype=np.int64)
    expected[2:, [a, b, c, d]] = 1                       # one event each, from the T1 frame on
    np.testing.assert_array_equal(dn, expected)
    assert dn[-1].mean() == pytest.approx(4 / 6)


def test_order_within_frame_does_not_matter():
    frames = [{(0, 1), (1, 2), (0, 2)}, {(0, 1), (2, 3)}, {(1, 3), (0, 1)}]
    offsets, pairs = to_csr(frames)
    rng = np.random.default_rng(0)
    shuffled = pairs.copy()
    for f in range(len(frames)):
        seg = shuffled[offsets[f]:offsets[f + 1]]
        seg[:] = seg[rng.permutation(len(seg))]
    np.testing.assert_array_equal(neighbour_changes(offsets, shuffled, 4), reference(frames, 4))


def test_empty_frame_loses_and_regains_everything():
    full = {(0, 1), (1, 2)}
    frames = [full, set(), full]
    offsets, pairs = to_csr(frames)
    np.testing.assert_array_equal(neighbour_changes(offsets, pairs, 3),
                                  [[0, 0, 0], [1, 2, 1], [2, 4, 2]])


@settings(max_examples=60, deadline=None)
@given(n_cells=st.integers(2, 8), n_frames=st.integers(1, 8), seed=st.integers(0, 2**31),
       density=st.floats(0.0, 1.0))
def test_matches_set_reference(n_cells, n_frames, seed, density):
    rng = np.random.default_rng(seed)
    all_pairs = [(i, j) for i in range(n_cells) for j in range(i + 1, n_cells)]
    frames = [{p for p in all_pairs if rng.random() < density} for _ in range(n_frames)]
    offsets, pairs = to_csr(frames)
    dn = neighbour_changes(offsets, pairs, n_cells)
    np.testing.assert_array_equal(dn, reference(frames, n_cells))
    # each changed pair counts once for both of its cells
    n_changed = sum(len(frames[k] ^ frames[k - 1]) for k in range(1, n_frames))
    assert dn[-1].sum() == 2 * n_changed


def test_no_frames_and_one_frame():
    assert neighbour_changes([0], np.zeros((0, 2), int), 3).shape == (0, 3)
    np.testing.assert_array_equal(neighbour_changes([0, 1], [[0, 1]], 3), [[0, 0, 0]])


@pytest.mark.parametrize("offsets, pairs, match", [
    ([0, 1], [[1, 0]], "i < j"),
    ([0, 1], [[0, 5]], r"\[0, 3\)"),
    ([0, 2], [[0, 1]], "offsets\\[-1\\]"),
    ([1, 1], [[0, 1]], "start with 0"),
    ([0, 2, 1], [[0, 1]], "non-decreasing"),
    ([0, 2], [[0, 1], [0, 1]], "twice in frame 0"),
])
def test_bad_graph_raises(offsets, pairs, match):
    with pytest.raises(ValueError, match=match):
        neighbour_changes(offsets, pairs, 3)


def test_float_pairs_rejected():
    with pytest.raises(TypeError, match="integer"):
        neighbour_changes([0, 1], [[0.0, 1.0]], 3)


def test_compute_object():
    frames = [{(0, 1)}, {(1, 2)}]
    offsets, pairs = to_csr(frames)
    obj = NeighbourChanges(3)
    with pytest.raises(RuntimeError, match="before compute"):
        obj.delta_n
    obj.compute(offsets, pairs)
    np.testing.assert_array_equal(obj.delta_n, [[0, 0, 0], [1, 2, 1]])
    np.testing.assert_allclose(obj.mean, [0, 4 / 3])
    assert eval(repr(obj)).n_cells == 3
    with pytest.raises(ValueError):
        NeighbourChanges(0)
