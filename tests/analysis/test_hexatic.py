"""Hexatic order ψ6: perfect and rotated lattices, random points, float64 reference and freud."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from mpfield.analysis import Hexatic, hexatic, minimum_image

SQ3 = np.sqrt(3.0)


def hex_lattice(nx, ny, a=1.0):
    """MODEL §6 lattice: cell (ix, iy) at ((ix + ½ + ½(iy mod 2)) a, (iy + ½) a√3/2); ny even.

    On the Lx = nx a, Ly = ny a√3/2 periodic domain it is a perfect triangular lattice of centres.
    """
    ix, iy = np.meshgrid(np.arange(nx), np.arange(ny), indexing="ij")
    x = (ix + 0.5 + 0.5 * (iy % 2)) * a
    y = (iy + 0.5) * a * SQ3 / 2
    return np.stack([x.ravel(), y.ravel()], axis=1), nx * a, ny * a * SQ3 / 2


def pairs_within(points, cutoff, Lx=None, Ly=None):
    """All pairs i < j closer than cutoff (minimum image when Lx, Ly are given); brute force."""
    d = points[None, :, :] - points[:, None, :]
    if Lx is not None:
        d = minimum_image(d, Lx, Ly)
    i, j = np.nonzero(np.triu(np.hypot(d[..., 0], d[..., 1]) < cutoff, k=1))
    return np.stack([i, j], axis=1)


def single_frame(pairs):
    return np.array([0, len(pairs)]), pairs


def hexatic_reference(com, offsets, pairs, Lx, Ly):
    """MODEL §7 by loops: ψ6_j = (1/N_j) Σ_k exp(6iθ_kj), θ of the minimum image of r_k − r_j."""
    n_frames, n_cells, _ = com.shape
    psi = np.zeros((n_frames, n_cells), complex)
    for f in range(n_frames):
        nbrs = [[] for _ in range(n_cells)]
        for i, j in pairs[offsets[f]:offsets[f + 1]]:
            nbrs[i].append(j)
            nbrs[j].append(i)
        for c in range(n_cells):
            for k in nbrs[c]:
                dx, dy = com[f, k] - com[f, c]
                dx -= Lx * round(dx / Lx)
                dy -= Ly * round(dy / Ly)
                psi[f, c] += np.exp(6j * np.arctan2(dy, dx)) / len(nbrs[c])
    return np.abs(psi.mean(axis=1)), psi


def test_perfect_periodic_lattice():
    pts, Lx, Ly = hex_lattice(6, 8)
    pairs = pairs_within(pts, 1.1, Lx, Ly)
    assert np.all(np.bincount(pairs.ravel()) == 6)      # commensurate: 6 neighbours, across edges too
    rng = np.random.default_rng(4)
    # unwrapped centres: whole periods added per cell must not matter (minimum image)
    images = rng.integers(-3, 4, size=pts.shape) * np.array([Lx, Ly])
    com = (pts + images + np.array([0.37, -2.1]))[None]
    order, psi6 = hexatic(com, *single_frame(pairs), Lx, Ly)
    # bonds at multiples of 60°: exp(6iθ) = 1 up to float64 round-off of atan2 and exp (~1e-15)
    np.testing.assert_allclose(order, [1.0], atol=1e-12)
    np.testing.assert_allclose(psi6, np.ones((1, len(pts))), atol=1e-12)


@settings(max_examples=30, deadline=None)
@given(angle=st.floats(0.0, 2 * np.pi))
def test_rotated_lattice_any_angle(angle):
    _check_rotated(angle)


def test_lattice_rotated_10_degrees():
    _check_rotated(np.deg2rad(10.0))


def _check_rotated(angle):
    # open 8 x 8 patch in a domain far larger than it, so no bond wraps; neighbours are the
    # lattice bonds, so edge cells have fewer than 6 but every bond is at angle + n·60°
    pts, _, _ = hex_lattice(8, 8)
    pairs = pairs_within(pts, 1.1)
    c, s = np.cos(angle), np.sin(angle)
    rotated = (pts - pts.mean(axis=0)) @ np.array([[c, s], [-s, c]]) + 500.0
    order, psi6 = hexatic(rotated[None], *single_frame(pairs), 1000.0, 1000.0)
    # float64 round-off only (positions ~500, bond vectors ~1: ~1e-13 in the angle, x6)
    np.testing.assert_allclose(order, [1.0], atol=1e-10)
    np.testing.assert_allclose(psi6[0], np.exp(6j * angle), atol=1e-10)   # phase = 6 × rotation


def _voronoi_pairs(points, L):
    """Periodic Voronoi (Delaunay) neighbours of points in the square box [0, L)², pairs i < j."""
    freud = pytest.importorskip("freud")
    box = freud.box.Box.square(L)
    p3 = np.zeros((len(points), 3))
    p3[:, :2] = points - L / 2
    nl = freud.locality.Voronoi().compute((box, p3)).nlist
    pairs = np.sort(np.stack([nl.query_point_indices, nl.point_indices], axis=1), axis=1)
    return np.unique(pairs[pairs[:, 0] != pairs[:, 1]], axis=0)


def test_random_points_have_no_hexatic_order():
    rng = np.random.default_rng(20240101)
    n, L, n_frames = 1000, 40.0, 4
    com = rng.uniform(0, L, size=(n_frames, n, 2))
    rows = [_voronoi_pairs(com[f], L) for f in range(n_frames)]
    offsets = np.concatenate([[0], np.cumsum([len(r) for r in rows])])
    order, _ = hexatic(com, offsets, np.concatenate(rows), L, L)
    # independent random phases with |ψ6_j| <= 1 give |mean| ~ 1/sqrt(N); neighbouring cells share
    # bonds, so allow a factor 3 (a perfect lattice would give 1, 30x larger)
    assert np.all(order < 3 / np.sqrt(n)), order


def _random_system(rng, n=200, L=20.0, n_frames=3):
    com = rng.uniform(0, L, size=(n_frames, n, 2))
    rows = [pairs_within(com[f], 2.2, L, L) for f in range(n_frames)]
    offsets = np.concatenate([[0], np.cumsum([len(r) for r in rows])])
    return com, offsets, np.concatenate(rows), L


def test_matches_loop_reference():
    rng = np.random.default_rng(8)
    com, offsets, pairs, L = _random_system(rng, n=60, L=12.0)
    com = com + rng.integers(-2, 3, size=com.shape) * L         # unwrapped
    order, psi6 = hexatic(com, offsets, pairs, L, L)
    ref_order, ref_psi6 = hexatic_reference(com, offsets, pairs, L, L)
    # same float64 formula, different summation order: round-off ~1e-15
    np.testing.assert_allclose(psi6, ref_psi6, rtol=0, atol=1e-12)
    np.testing.assert_allclose(order, ref_order, rtol=0, atol=1e-12)


def test_matches_freud_hexatic():
    freud = pytest.importorskip("freud")
    rng = np.random.default_rng(9)
    com, offsets, pairs, L = _random_system(rng)
    images = rng.integers(-2, 3, size=com.shape) * L             # ours gets unwrapped centres
    order, psi6 = hexatic(com + images, offsets, pairs, L, L)
    box = freud.box.Box.square(L)
    for f in range(com.shape[0]):
        p = pairs[offsets[f]:offsets[f + 1]]
        q_idx = np.concatenate([p[:, 0], p[:, 1]])               # each pair is a bond both ways
        p_idx = np.concatenate([p[:, 1], p[:, 0]])
        order_ = np.argsort(q_idx, kind="stable")                # freud wants bonds sorted by query
        q_idx, p_idx = q_idx[order_], p_idx[order_]
        pts = np.zeros((com.shape[1], 3))
        pts[:, :2] = com[f] - L / 2                              # freud's box is [-L/2, L/2)
        vec = np.zeros((len(q_idx), 3))
        vec[:, :2] = minimum_image(pts[p_idx, :2] - pts[q_idx, :2], L, L)   # query -> neighbour
        nlist = freud.locality.NeighborList.from_arrays(len(pts), len(pts), q_idx, p_idx, vec)
        ref = freud.order.Hexatic(k=6).compute((box, pts), neighbors=nlist).particle_order
        has = np.bincount(q_idx, minlength=len(pts)) > 0
        # freud computes each bond angle in single precision (float32 positions, atan2f,
        # std::complex<float>); measured per-bond deviations from float64 reach ~1.3e-4, so
        # 1e-10 is out of reach: 5e-4 checks the convention and the averaging, not round-off.
        np.testing.assert_allclose(psi6[f, has], ref[has], rtol=0, atol=5e-4)
        # freud returns NaN for a point without bonds; we return 0 (documented)
        assert np.all(psi6[f, ~has] == 0)
        np.testing.assert_allclose(order[f], np.abs(np.nan_to_num(ref).sum() / len(pts)), atol=5e-4)


def test_cell_without_neighbours_is_zero_and_counts_in_mean():
    com = np.array([[[0.0, 0.0], [1.0, 0.0], [5.0, 5.0]]])
    order, psi6 = hexatic(com, [0, 1], [[0, 1]], 20.0, 20.0)
    np.testing.assert_allclose(psi6, [[1.0, 1.0, 0.0]], atol=1e-15)
    np.testing.assert_allclose(order, [2 / 3], atol=1e-15)
    order, psi6 = hexatic(com, [0, 0], np.zeros((0, 2), int), 20.0, 20.0)
    assert order[0] == 0 and np.all(psi6 == 0)


def test_bad_input_raises():
    com = np.zeros((2, 3, 2))
    with pytest.raises(ValueError, match="frames"):
        hexatic(com, [0, 1], [[0, 1]], 10, 10)
    with pytest.raises(ValueError, match="Lx"):
        hexatic(com, [0, 1, 1], [[0, 1]], 0, 10)
    with pytest.raises(ValueError, match="com must have shape"):
        hexatic(np.zeros((2, 3)), [0, 1, 1], [[0, 1]], 10, 10)


def test_compute_object():
    pts, Lx, Ly = hex_lattice(4, 4)
    pairs = pairs_within(pts, 1.1, Lx, Ly)
    obj = Hexatic(Lx, Ly)
    with pytest.raises(RuntimeError, match="before compute"):
        obj.order
    obj.compute(pts[None], *single_frame(pairs))
    np.testing.assert_allclose(obj.order, [1.0], atol=1e-12)
    assert obj.psi6.shape == (1, 16)
    again = eval(repr(obj))
    assert (again.Lx, again.Ly) == (Lx, Ly)
