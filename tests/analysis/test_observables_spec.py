"""Independent spec tests of mpfield's observables (docs/model.md §7, docs/analysis.md).

Every expected value is derived from the text of the spec, not from the implementation:
hand-built centre trajectories, CSR neighbour lists, lattices of points and analytic shapes,
plus an independent reference marching-squares estimator written from the bullet list of
docs/analysis.md "Estimator". Written from the two documents alone, without reading the
implementation (2026-12-21); every observable matched, and the one difference found was in the
documentation's accuracy constants (mended there, tested below).
"""
from __future__ import annotations

import csv
import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from mpfield.analysis import (
    analyse,
    box_perimeter_area,
    box_shape_index,
    contour_perimeter_area,
    d_diff,
    hexatic,
    msd,
    neighbour_changes,
    power_law_fit,
    removal_changes,
    shape_index,
    shape_index_frames,
    shape_statistics,
    summarise,
)

SQRT_PI2 = 2 * math.sqrt(math.pi)


# ----------------------------------------------------------------------------------------------
# helpers: reference computations straight from the spec
# ----------------------------------------------------------------------------------------------
def ref_msd_first(com):
    com = np.asarray(com, float)
    return np.mean(np.sum((com - com[0]) ** 2, axis=-1), axis=1)


def ref_msd_window(com):
    """Average over all time origins k of |r(k+m) - r(k)|^2, and over cells."""
    com = np.asarray(com, float)
    F = com.shape[0]
    out = np.zeros(F)
    for m in range(F):
        d = com[m:] - com[: F - m]
        out[m] = np.mean(np.sum(d**2, axis=-1))
    return out


def ref_fit(t, m):
    x, y = np.log(t), np.log(m)
    beta, loga = np.polyfit(x, y, 1)
    n = len(x)
    if n > 2:
        s2 = np.sum((y - (loga + beta * x)) ** 2) / (n - 2)
        sxx = np.sum((x - x.mean()) ** 2)
        se_b = math.sqrt(s2 / sxx)
        se_a = math.sqrt(s2 * (1 / n + x.mean() ** 2 / sxx))
    else:
        se_b = se_a = float("nan")
    return math.exp(loga), beta, se_b, se_a


def csr(frames):
    """frames: list of lists of (i, j) -> offsets, pairs (sorted i<j)."""
    offsets = [0]
    pairs = []
    for fr in frames:
        fr = sorted(tuple(sorted(p)) for p in fr)
        pairs.extend(fr)
        offsets.append(len(pairs))
    return np.array(offsets, np.int64), np.array(pairs, np.int64).reshape(-1, 2)


def ref_dn(frames, n, alive=None):
    """Cumulative |N_i(t) symdiff N_i(t-1)|, removal losses (a cell dead at t) apart."""
    F = len(frames)
    if alive is None:
        alive = np.ones((F, n), bool)
    sets = [set(tuple(sorted(p)) for p in fr) for fr in frames]
    dn = np.zeros((F, n), int)
    rem = np.zeros((F, n), int)
    for f in range(1, F):
        dn[f] = dn[f - 1]
        rem[f] = rem[f - 1]
        for (i, j) in sets[f] - sets[f - 1]:
            dn[f, i] += 1
            dn[f, j] += 1
        for (i, j) in sets[f - 1] - sets[f]:
            if alive[f, i] and alive[f, j]:
                dn[f, i] += 1
                dn[f, j] += 1
            else:
                rem[f, i] += 1
                rem[f, j] += 1
    return dn, rem


def ref_psi6(com, pairs, L):
    """psi6_j = (1/N_j) sum_k exp(6 i theta_kj), minimum image; 0 for no neighbour."""
    n = com.shape[0]
    acc = np.zeros(n, complex)
    cnt = np.zeros(n)
    for i, j in pairs:
        for a, b in ((i, j), (j, i)):
            d = com[b] - com[a]
            d = d - L * np.round(d / L)
            acc[a] += np.exp(6j * math.atan2(d[1], d[0]))
            cnt[a] += 1
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(cnt > 0, acc / np.maximum(cnt, 1), 0)


def ref_marching_squares(field, level=0.5):
    """Reference estimator written from docs/analysis.md 'Estimator' (pure Python)."""
    f = np.pad(np.asarray(field, float), 1)
    nx, ny = f.shape
    P = A = 0.0
    for a in range(nx - 1):
        for b in range(ny - 1):
            cs = [(a, b), (a + 1, b), (a + 1, b + 1), (a, b + 1)]  # counter-clockwise
            v = [f[c] for c in cs]
            ins = [x > level for x in v]
            if not any(ins):
                continue
            if all(ins):
                A += 1.0
                continue

            def cross(i, j):
                t = (level - v[i]) / (v[j] - v[i])
                return (cs[i][0] + t * (cs[j][0] - cs[i][0]), cs[i][1] + t * (cs[j][1] - cs[i][1]))

            def shoelace(poly):
                s = 0.0
                for k in range(len(poly)):
                    x0, y0 = poly[k]
                    x1, y1 = poly[(k + 1) % len(poly)]
                    s += x0 * y1 - x1 * y0
                return abs(s) / 2

            def seg(p, q):
                return math.hypot(p[0] - q[0], p[1] - q[1])

            saddle = ins in ([True, False, True, False], [False, True, False, True])
            if saddle:
                up = [k for k in range(4) if ins[k]]
                lo = [k for k in range(4) if not ins[k]]
                if sum(v) / 4 > level:  # joined: cut off the lower corners
                    for k in lo:
                        p, q = cross((k - 1) % 4, k), cross(k, (k + 1) % 4)
                        P += seg(p, q)
                        A -= shoelace([p, cs[k], q])
                    A += 1.0
                else:  # separate: cut off the upper corners
                    for k in up:
                        p, q = cross((k - 1) % 4, k), cross(k, (k + 1) % 4)
                        P += seg(p, q)
                        A += shoelace([p, cs[k], q])
                continue
            poly, xs = [], []
            for k in range(4):
                k1 = (k + 1) % 4
                if ins[k]:
                    poly.append(cs[k])
                if ins[k] != ins[k1]:
                    c = cross(k, k1)
                    poly.append(c)
                    xs.append(c)
            assert len(xs) == 2
            P += seg(*xs)
            A += shoelace(poly)
    return P, A


# ----------------------------------------------------------------------------------------------
# MSD, D_diff (MODEL §7)
# ----------------------------------------------------------------------------------------------
def test_msd_first_frame_hand_values():
    # two cells, three frames; displacements from frame 0: cell0 (3,4) -> 25, cell1 (1,0) -> 1
    com = np.array(
        [[[0, 0], [10, 10]], [[3, 4], [11, 10]], [[6, 8], [10, 12]]], float
    )
    m = msd(com)
    # frame1: (25 + 1)/2 = 13 ; frame2: (100 + 4)/2 = 52
    np.testing.assert_allclose(m, [0.0, 13.0, 52.0], rtol=0, atol=1e-12)
    assert m[0] == 0.0


def test_msd_random_first_and_window():
    rng = np.random.default_rng(1)
    com = np.cumsum(rng.normal(size=(9, 5, 2)), axis=0) + 100.0
    np.testing.assert_allclose(msd(com), ref_msd_first(com), rtol=1e-12, atol=1e-10)
    w = msd(com, origin="window")
    np.testing.assert_allclose(w, ref_msd_window(com), rtol=1e-10, atol=1e-10)
    assert w[0] == 0.0
    # at the last lag the window MSD has the single origin t = 0
    assert w[-1] == pytest.approx(ref_msd_first(com)[-1], rel=1e-10)


def test_msd_uses_unwrapped_positions_no_minimum_image():
    # a cell that crosses the periodic boundary many times: MSD is the unwrapped displacement
    com = np.array([[[1.0, 2.0]], [[1.0 + 150.0, 2.0]], [[1.0 + 300.0, 2.0 - 130.0]]])
    np.testing.assert_allclose(msd(com), [0.0, 150.0**2, 300.0**2 + 130.0**2])


def test_msd_drift_subtraction():
    rng = np.random.default_rng(2)
    F, N = 7, 4
    noise = np.cumsum(rng.normal(size=(F, N, 2)), axis=0)
    v = np.array([0.7, -0.3])
    t = np.arange(F, dtype=float)
    com = noise + t[:, None, None] * v  # uniform drift of the whole tissue
    R = com.mean(axis=1, keepdims=True)
    expected = ref_msd_first(com - R)
    np.testing.assert_allclose(msd(com, drift=True), expected, rtol=1e-10, atol=1e-12)
    # drift removal makes the result invariant under a uniform translation v t
    np.testing.assert_allclose(msd(com, drift=True), msd(noise, drift=True), rtol=1e-9, atol=1e-10)
    np.testing.assert_allclose(
        msd(com, origin="window", drift=True), ref_msd_window(com - R), rtol=1e-9, atol=1e-10
    )
    # one cell: identically zero (docstring)
    assert np.all(msd(com[:, :1], drift=True) == 0)


def test_d_diff():
    t = np.array([0.0, 10.0, 20.0, 40.0])
    m = np.array([0.0, 3.0, 7.0, 32.0])
    assert d_diff(t, m) == pytest.approx(32.0 / (4 * 40.0))


# ----------------------------------------------------------------------------------------------
# power-law fit
# ----------------------------------------------------------------------------------------------
def test_power_law_fit_exact():
    t = np.linspace(0, 100, 11)
    m = 3.0 * np.where(t > 0, t, 1) ** 1.5
    m[0] = 0.0
    f = power_law_fit(t, m)
    assert f.alpha == pytest.approx(3.0, rel=1e-10)
    assert f.beta == pytest.approx(1.5, rel=1e-12)
    assert f.t_min == 10.0 and f.t_max == 100.0 and f.n_points == 10  # first frame excluded


def test_power_law_fit_least_squares_and_range():
    rng = np.random.default_rng(3)
    t = np.arange(0, 110, 10.0)
    m = 2.0 * np.where(t > 0, t, 1) ** 0.8 * np.exp(rng.normal(0, 0.1, t.size))
    m[0] = 0.0
    f = power_law_fit(t, m)
    a, b, se_b, se_a = ref_fit(t[1:], m[1:])
    assert f.alpha == pytest.approx(a, rel=1e-10)
    assert f.beta == pytest.approx(b, rel=1e-10)
    assert f.beta_stderr_lsq == pytest.approx(se_b, rel=1e-8)
    assert f.log_alpha_stderr_lsq == pytest.approx(se_a, rel=1e-8)
    # inclusive range: [20, 50] -> frames 20, 30, 40, 50
    g = power_law_fit(t, m, 20.0, 50.0)
    a, b, se_b, _ = ref_fit(t[2:6], m[2:6])
    assert (g.t_min, g.t_max, g.n_points) == (20.0, 50.0, 4)
    assert g.beta == pytest.approx(b, rel=1e-10)
    assert g.alpha == pytest.approx(a, rel=1e-10)
    # non-grid bounds select the frames inside
    h = power_law_fit(t, m, 15.0, 55.0)
    assert (h.t_min, h.t_max, h.n_points) == (20.0, 50.0, 4)


def test_power_law_fit_two_points_and_errors():
    t = np.array([0.0, 1.0, 2.0])
    m = np.array([0.0, 1.0, 4.0])
    f = power_law_fit(t, m)
    assert f.beta == pytest.approx(2.0) and math.isnan(f.beta_stderr_lsq)
    with pytest.raises(ValueError):
        power_law_fit(t, m, 0.0, 2.0)  # t = 0 (MSD = 0) inside the range
    with pytest.raises(ValueError):
        power_law_fit(t, m, 1.5, 2.0)  # fewer than 2 points


def test_power_law_bootstrap_zero_for_exact_power_law_and_reproducible():
    t = np.arange(0, 21.0)
    m = 0.5 * np.where(t > 0, t, 1) ** 1.2
    m[0] = 0
    f = power_law_fit(t, m, n_boot=200)
    assert f.beta_stderr_boot == pytest.approx(0.0, abs=1e-10)
    assert f.block == math.ceil(math.sqrt(20))
    rng = np.random.default_rng(4)
    m2 = m * np.exp(rng.normal(0, 0.2, t.size))
    f1 = power_law_fit(t, m2, n_boot=300)
    f2 = power_law_fit(t, m2, n_boot=300)
    assert f1.beta_stderr_boot == f2.beta_stderr_boot > 0  # seed 0 by default


# ----------------------------------------------------------------------------------------------
# neighbour changes
# ----------------------------------------------------------------------------------------------
def test_neighbour_changes_cumulative_between_consecutive_frames():
    f0 = [(0, 1), (1, 2), (2, 3)]
    f1 = [(0, 1), (0, 2), (2, 3)]  # lose 1-2, gain 0-2
    frames = [f0, f1, f0, f0]  # then back: consecutive counting -> counted again
    off, pr = csr(frames)
    dn = neighbour_changes(off, pr, 4)
    expected = np.array([[0, 0, 0, 0], [1, 1, 2, 0], [2, 2, 4, 0], [2, 2, 4, 0]])
    np.testing.assert_array_equal(dn, expected)
    # not relative to the first frame (that would give 0 at frame 2)
    assert dn[2].sum() > 0
    np.testing.assert_allclose(dn.mean(axis=1), [0, 1.0, 2.0, 2.0])


def test_neighbour_changes_t1_adds_one_to_each_of_four_cells():
    # quadruplet a=0, b=1 in contact; c=2, d=3 gain contact (T1)
    f0 = [(0, 1), (0, 2), (0, 3), (1, 2), (1, 3)]
    f1 = [(2, 3), (0, 2), (0, 3), (1, 2), (1, 3)]
    off, pr = csr([f0, f1])
    dn = neighbour_changes(off, pr, 5)
    np.testing.assert_array_equal(dn[1], [1, 1, 1, 1, 0])


def test_neighbour_changes_random_graphs():
    rng = np.random.default_rng(5)
    n = 9
    allp = [(i, j) for i in range(n) for j in range(i + 1, n)]
    frames = []
    for _ in range(12):
        sel = rng.random(len(allp)) < 0.3
        fr = [p for p, s in zip(allp, sel) if s]
        rng.shuffle(fr)  # any order within a frame
        frames.append(fr)
    off = np.cumsum([0] + [len(f) for f in frames])
    pr = np.array([p for f in frames for p in f]).reshape(-1, 2)
    dn = neighbour_changes(off, pr, n)
    np.testing.assert_array_equal(dn, ref_dn(frames, n)[0])


def test_neighbour_changes_with_removal():
    # cell 2 removed between frame 0 and 1; 0 and 3 then touch (closing the gap)
    frames = [
        [(0, 1), (1, 2), (0, 2), (2, 3)],
        [(0, 1), (0, 3)],
        [(0, 1), (0, 3), (1, 3)],
    ]
    alive = np.array([[1, 1, 1, 1], [1, 1, 0, 1], [1, 1, 0, 1]], bool)
    off, pr = csr(frames)
    dn = neighbour_changes(off, pr, 4, alive)
    rem = removal_changes(off, pr, 4, alive)
    edn, erem = ref_dn(frames, 4, alive)
    live = [0, 1, 3]
    np.testing.assert_array_equal(dn[:, live], edn[:, live])
    np.testing.assert_array_equal(rem[:, live], erem[:, live])
    # by hand: frame 1: 0 gains 3 (+1), 1 nothing, 3 gains 0 (+1); removal losses 1, 1, 1
    np.testing.assert_array_equal(dn[1, live], [1, 0, 1])
    np.testing.assert_array_equal(rem[1, live], [1, 1, 1])
    np.testing.assert_array_equal(dn[2, live], [1, 1, 2])


# ----------------------------------------------------------------------------------------------
# hexatic order
# ----------------------------------------------------------------------------------------------
def hex_lattice(nx, ny, a):
    Lx, Ly = nx * a, ny * a * math.sqrt(3) / 2
    pts = []
    for iy in range(ny):
        for ix in range(nx):
            pts.append(((ix + 0.5 + 0.5 * (iy % 2)) * Lx / nx, (iy + 0.5) * Ly / ny))
    return np.array(pts), Lx, Ly


def nearest_pairs(pts, L, rc):
    pairs = []
    n = len(pts)
    for i in range(n):
        for j in range(i + 1, n):
            d = pts[j] - pts[i]
            d = d - L * np.round(d / L)
            if np.hypot(*d) < rc:
                pairs.append((i, j))
    return pairs


def test_hexatic_perfect_periodic_hexagonal_lattice():
    pts, Lx, Ly = hex_lattice(6, 6, 10.0)
    L = np.array([Lx, Ly])
    pairs = nearest_pairs(pts, L, 11.0)
    assert len(pairs) == 3 * 36  # six neighbours each
    off, pr = csr([pairs])
    order, psi = hexatic(pts[None], off, pr, Lx, Ly)
    assert order[0] == pytest.approx(1.0, abs=1e-12)
    np.testing.assert_allclose(psi[0], 1.0, atol=1e-12)
    # unwrapped by whole periods: same result (only minimum-image separations used)
    shift = np.random.default_rng(6).integers(-3, 4, size=(36, 2)) * L
    order2, _ = hexatic((pts + shift)[None], off, pr, Lx, Ly)
    assert order2[0] == pytest.approx(1.0, abs=1e-12)


def test_hexatic_rotated_patch_and_square_lattice():
    th = 0.1
    pts, _, _ = hex_lattice(5, 6, 10.0)
    c, s = math.cos(th), math.sin(th)
    pts = pts @ np.array([[c, s], [-s, c]]) + 200.0
    L = np.array([1000.0, 1000.0])
    pairs = nearest_pairs(pts, L, 11.0)
    off, pr = csr([pairs])
    order, psi = hexatic(pts[None], off, pr, 1000.0, 1000.0)
    np.testing.assert_allclose(psi[0], np.exp(6j * th), atol=1e-12)
    assert order[0] == pytest.approx(1.0, abs=1e-12)
    # square lattice: bonds at 0, 90, 180, 270 deg -> (1 - 1 + 1 - 1)/4 = 0 for interior cells
    g = np.array([(x, y) for x in range(5) for y in range(5)], float) * 10 + 100
    pairs = nearest_pairs(g, L, 11.0)
    off, pr = csr([pairs])
    _, psi = hexatic(g[None], off, pr, 1000.0, 1000.0)
    np.testing.assert_allclose(psi[0], ref_psi6(g, pairs, L), atol=1e-12)
    assert abs(psi[0][12]) < 1e-12


def test_hexatic_uniform_weighting_and_mean_before_modulus():
    L = np.array([100.0, 100.0])
    d30 = np.array([math.cos(math.pi / 6), math.sin(math.pi / 6)])
    com = np.array(
        [
            [10, 10], [11, 10],              # bond at 0 deg    -> psi = +1
            [50, 50], *(np.array([[50, 50]]) + 5 * d30),  # bond at 30 deg -> psi = -1
            [20, 80], [21, 80], *(np.array([[20, 80]]) + 7 * d30),  # 0 and 30 deg, lengths 1 and 7
        ],
        float,
    )
    pairs = [(0, 1), (2, 3), (4, 5), (4, 6)]
    off, pr = csr([pairs])
    order, psi = hexatic(com[None], off, pr, 100.0, 100.0)
    p = psi[0]
    assert p[0] == pytest.approx(1) and p[1] == pytest.approx(1)
    assert p[2] == pytest.approx(-1) and p[3] == pytest.approx(-1)
    assert abs(p[4]) < 1e-12  # (1/N_j) sum, not weighted by bond length
    # |<psi_j>| (mean first, then modulus): (1 + 1 - 1 - 1 + 0 + 1 - 1)/7
    expected = abs(np.mean(ref_psi6(com, pairs, L)))
    assert order[0] == pytest.approx(expected, abs=1e-12)
    assert order[0] == pytest.approx(0.0, abs=1e-12)


def test_hexatic_minimum_image_angle():
    # bond of length 1 at 10 deg across the x boundary of a 50 x 50 box
    th = math.radians(10)
    com = np.array([[49.8, 20.0], [49.8 + math.cos(th) - 50.0, 20.0 + math.sin(th)]])
    off, pr = csr([[(0, 1)]])
    _, psi = hexatic(com[None], off, pr, 50.0, 50.0)
    np.testing.assert_allclose(psi[0], np.exp(6j * th), atol=1e-12)


def test_hexatic_alive_mask():
    pts, Lx, Ly = hex_lattice(6, 6, 10.0)
    L = np.array([Lx, Ly])
    pairs = nearest_pairs(pts, L, 11.0)
    dead = 7
    pairs_alive = [p for p in pairs if dead not in p]
    com = pts.copy()
    com[dead] = np.nan
    alive = np.ones((1, 36), bool)
    alive[0, dead] = False
    off, pr = csr([pairs_alive])
    order, psi = hexatic(com[None], off, pr, Lx, Ly, alive)
    ref = ref_psi6(np.nan_to_num(com), pairs_alive, L)
    expected = abs(np.mean(np.delete(ref, dead)))  # mean over the 35 living cells
    assert order[0] == pytest.approx(expected, abs=1e-12)
    assert psi[0][dead] == 0


# ----------------------------------------------------------------------------------------------
# shape index: marching squares on hand-derived configurations
# ----------------------------------------------------------------------------------------------
def test_shape_single_site_diamond():
    f = np.zeros((3, 3))
    f[1, 1] = 1.0
    P, A = contour_perimeter_area(f)
    assert P == pytest.approx(2 * math.sqrt(2))  # four half-diagonals of length sqrt(0.5)
    assert A == pytest.approx(0.5)
    assert shape_index(f) == pytest.approx(4.0)


@pytest.mark.parametrize("k", [1, 2, 3, 5])
def test_shape_block_of_ones_touching_the_array_edge(k):
    # k x k ones filling the whole array: the ring of zeros closes the contour
    f = np.ones((k, k))
    P, A = contour_perimeter_area(f)
    # square of side k with the four corners chamfered by legs 1/2
    assert P == pytest.approx(4 * (k - 1) + 2 * math.sqrt(2))
    assert A == pytest.approx(k * k - 0.5)


def test_shape_linear_interpolation_offset():
    # a 1-D ramp: column of ones then 0.75, zeros: the crossing 0.75 -> 0 is at 1/3 of the way
    f = np.zeros((4, 3))
    f[1, :] = 1.0
    f[2, :] = 0.75
    P, A = contour_perimeter_area(f)
    assert (P, A) == pytest.approx(ref_marching_squares(f), rel=1e-12)


def test_shape_hole_and_fragments():
    ring = np.ones((3, 3))
    ring[1, 1] = 0.0
    P, A = contour_perimeter_area(ring)
    # outer chamfered square P = 8 + 2 sqrt2, A = 8.5; hole diamond P = 2 sqrt2, A = 0.5
    assert P == pytest.approx(8 + 4 * math.sqrt(2))
    assert A == pytest.approx(8.0)
    two = np.zeros((5, 3))
    two[1, 1] = two[3, 1] = 1.0
    P, A = contour_perimeter_area(two)
    assert P == pytest.approx(4 * math.sqrt(2)) and A == pytest.approx(1.0)
    assert shape_index(two) == pytest.approx(4 * math.sqrt(2))


def test_shape_saddle_resolution():
    # diagonal 1, 1 and off-diagonal x: a saddle square in the middle
    def fld(x):
        return np.array([[1.0, x], [x, 1.0]])

    # average (2 + 2x)/4 > 1/2 for x > 0 -> joined; with x = 0 the average is exactly 1/2 -> separate
    for x in (0.0, 0.2, 0.45):
        P, A = contour_perimeter_area(fld(x))
        assert (P, A) == pytest.approx(ref_marching_squares(fld(x)), rel=1e-12), x
    # x = 0: separate -> two diamonds of single sites ... but they touch the central square: hand value
    P, A = contour_perimeter_area(fld(0.0))
    assert P == pytest.approx(4 * math.sqrt(2))
    assert A == pytest.approx(1.0)
    # a saddle with a low average: corners 0.6 (diagonal) and 0.1: average 0.35 -> separate
    g = np.array([[0.6, 0.1], [0.1, 0.6]])
    assert contour_perimeter_area(g) == pytest.approx(ref_marching_squares(g), rel=1e-12)


@pytest.mark.parametrize("seed", range(8))
def test_shape_random_fields_against_reference(seed):
    rng = np.random.default_rng(seed)
    f = rng.random((7, 6))
    P, A = contour_perimeter_area(f)
    Pr, Ar = ref_marching_squares(f)
    assert P == pytest.approx(Pr, rel=1e-12)
    assert A == pytest.approx(Ar, rel=1e-12)
    # other level
    P, A = contour_perimeter_area(f, level=0.3)
    Pr, Ar = ref_marching_squares(f, level=0.3)
    assert (P, A) == pytest.approx((Pr, Ar), rel=1e-12)


def test_shape_empty_field():
    f = np.full((4, 4), 0.5)  # never exceeds 1/2
    assert contour_perimeter_area(f) == (0.0, 0.0)
    assert math.isnan(shape_index(f))
    assert math.isnan(shape_index(np.zeros((3, 3))))


def test_box_perimeter_area_windows_and_removed_cell():
    rng = np.random.default_rng(9)
    phi = rng.random((3, 8, 9)) * 0.9  # garbage everywhere
    shape = np.array([[5, 4], [8, 9], [0, 0]])
    P, A = box_perimeter_area(phi, shape)
    for i in range(2):
        sx, sy = shape[i]
        Pr, Ar = ref_marching_squares(phi[i, :sx, :sy])
        assert P[i] == pytest.approx(Pr, rel=1e-12) and A[i] == pytest.approx(Ar, rel=1e-12)
    assert P[2] == 0 and A[2] == 0
    q = box_shape_index(phi, shape)
    assert q[0] == pytest.approx(P[0] / math.sqrt(A[0]))
    assert math.isnan(q[2])


# ----------------------------------------------------------------------------------------------
# shape index: documented accuracy on analytic shapes
# ----------------------------------------------------------------------------------------------
def tanh_disc(r0, cx, cy, n):
    x, y = np.meshgrid(np.arange(n), np.arange(n), indexing="ij")
    r = np.hypot(x - cx, y - cy)
    return 0.5 * (1 - np.tanh((r - r0) / 2))


@pytest.mark.parametrize("r0", [6.0, 8.0, 12.0])
def test_shape_disc_accuracy(r0):
    rng = np.random.default_rng(int(r0))
    n = int(2 * r0 + 20)
    for _ in range(6):
        cx, cy = n / 2 + rng.random(2)
        P, A = contour_perimeter_area(tanh_disc(r0, cx, cy, n))
        eP = P / (2 * math.pi * r0) - 1
        eA = A / (math.pi * r0**2) - 1
        eq = (P / math.sqrt(A)) / SQRT_PI2 - 1
        # docs: P, A underestimated, q overestimated, within 0.079, 0.250, 0.050 / r0^2
        # (the repo's own tests allow 0.085, 0.26, 0.055)
        assert -0.085 / r0**2 <= eP < 0, eP * r0**2
        assert -0.26 / r0**2 <= eA < 0, eA * r0**2
        assert 0 < eq <= 0.055 / r0**2, eq * r0**2


def ellipse_perimeter(a, b, n=20000):
    th = np.linspace(0, 2 * np.pi, n, endpoint=False)
    return np.mean(np.hypot(a * np.sin(th), b * np.cos(th))) * 2 * np.pi


@pytest.mark.parametrize("a,b", [(10, 6), (14, 7), (15, 5), (9, 6), (18, 6)])
def test_shape_ellipse_accuracy(a, b):
    rng = np.random.default_rng(a * 100 + b)
    n = 2 * a + 16
    x, y = np.meshgrid(np.arange(n), np.arange(n), indexing="ij")
    Pex, Aex = ellipse_perimeter(a, b), math.pi * a * b
    for _ in range(3):
        cx, cy = n / 2 + rng.random(2)
        ang = rng.random() * np.pi
        c, s = math.cos(ang), math.sin(ang)
        xr = (x - cx) * c + (y - cy) * s
        yr = -(x - cx) * s + (y - cy) * c
        rho = np.hypot(xr / a, yr / b)
        f = 0.5 * (1 - np.tanh((b / 2) * (rho - 1)))
        P, A = contour_perimeter_area(f)
        assert abs(P / Pex - 1) <= 0.065 / b**2
        assert abs(A / Aex - 1) <= 0.17 / b**2
        assert abs((P / math.sqrt(A)) / (Pex / math.sqrt(Aex)) - 1) <= 0.032 / b**2


def test_shape_square_corners_rounded():
    # "tanh of the max-norm distance" (interface width 2 assumed, as for the discs)
    rng = np.random.default_rng(11)
    n = 40
    x, y = np.meshgrid(np.arange(n), np.arange(n), indexing="ij")
    for _ in range(5):
        cx, cy = n / 2 + rng.random(2)
        ang = rng.random() * np.pi / 2
        c, s = math.cos(ang), math.sin(ang)
        xr = (x - cx) * c + (y - cy) * s
        yr = -(x - cx) * s + (y - cy) * c
        d = np.maximum(abs(xr), abs(yr))
        f = 0.5 * (1 - np.tanh((d - 8) / 2))
        P, A = contour_perimeter_area(f)
        q = P / math.sqrt(A)
        assert -0.031 <= P / 64 - 1 <= -0.006
        assert -0.012 <= A / 256 - 1 <= -0.001
        assert 3.89 <= q <= 3.98


# ----------------------------------------------------------------------------------------------
# shape statistics
# ----------------------------------------------------------------------------------------------
def test_shape_statistics_histogram_and_fraction():
    edges = np.round(np.arange(51) * 0.05 + 3.5, 10)
    q = np.array([[3.4, 3.5, 3.72, 4.5, 4.5000001], [6.0, 6.2, np.nan, 3.81, 5.0]])
    s = shape_statistics(q, threshold=4.5)
    fin = q[np.isfinite(q)]
    assert s["n"] == 9 and s["n_empty"] == 1
    assert s["mean"] == pytest.approx(fin.mean())
    assert s["median"] == pytest.approx(np.median(fin))
    assert s["min"] == pytest.approx(3.4) and s["max"] == pytest.approx(6.2)
    # std: population or sample? (spec does not say) -- accept either, report which
    assert s["std"] == pytest.approx(fin.std()) or s["std"] == pytest.approx(fin.std(ddof=1))
    assert s["threshold"] == 4.5
    assert s["fraction_above"] == pytest.approx(4 / 9)  # strictly above 4.5: 4.5000001, 6, 6.2, 5
    h = s["histogram"]
    np.testing.assert_allclose(h["edges"], edges)
    assert h["below"] == 1 and h["above"] == 1  # 3.4 below; 6.2 above; 6.0 in the closed last bin
    counts = np.asarray(h["counts"])
    assert counts.sum() == 7 and counts[-1] == 1 and counts[0] == 1


# ----------------------------------------------------------------------------------------------
# analyse / summarise on synthetic trajectories (duck-typed Trajectory)
# ----------------------------------------------------------------------------------------------
class FakeExtrusions:
    def __init__(self, step, time, cell, neighbours):
        self.step = np.asarray(step, np.int64)
        self.time = np.asarray(time, float)
        self.cell = np.asarray(cell, np.int32)
        self.area = np.zeros(len(self.cell))
        self.offsets = np.cumsum([0] + [len(n) for n in neighbours]).astype(np.int64)
        self.neighbours = np.array([x for n in neighbours for x in n], np.int32)

    def __len__(self):
        return len(self.cell)

    def neighbours_of(self, e):
        return self.neighbours[self.offsets[e]: self.offsets[e + 1]]


class FakeTraj:
    def __init__(self, time, com, frames, Lx=60.0, Ly=52.0, alive=None, extrusions=None,
                 fields=None):
        self.time = np.asarray(time, float)
        self.step = np.arange(len(self.time)) * 10
        self.com = np.asarray(com, float)
        self.n_frames, self.n_cells = self.com.shape[:2]
        self.offsets, self.pairs = csr(frames)
        self.pairs = self.pairs.astype(np.int32)
        self.omega = np.zeros(len(self.pairs))
        self.alive = np.ones((self.n_frames, self.n_cells), bool) if alive is None else alive
        self.extrusions = extrusions if extrusions is not None else FakeExtrusions([], [], [], [])
        self.Lx, self.Ly = Lx, Ly
        self._fields = fields or {}
        self.field_frames = np.array(sorted(self._fields), np.int64)
        self.run_state = "complete"
        self.status = "complete"
        self.schema_version = 3
        self.attrs = {"schema_version": 3, "Lx": Lx, "Ly": Ly, "n_cells": self.n_cells}
        self.config_text = "[domain]\nLx = 60\n"
        self.path = "fake.h5"
        self.equilibration = None

    @property
    def neighbour_graph(self):
        from types import SimpleNamespace
        return SimpleNamespace(offsets=self.offsets, pairs=self.pairs, omega=self.omega)

    def box_fields(self, f):
        phi, shape = self._fields[f]
        return phi, np.zeros((self.n_cells, 2), np.int64), shape


def ring_frames(n, F):
    return [[(i, (i + 1) % n) if i < (i + 1) % n else ((i + 1) % n, i) for i in range(n)]] * F


def test_analyse_msd_ddiff_fit_defaults():
    rng = np.random.default_rng(12)
    F, N = 11, 4
    t = np.arange(F) * 10.0
    com = np.cumsum(rng.normal(size=(F, N, 2)), axis=0) + 20
    com[0] = com[1] - rng.normal(size=(N, 2))
    tr = FakeTraj(t, com, ring_frames(N, F))
    a = analyse(tr, n_boot=0)
    m = ref_msd_first(com)
    np.testing.assert_allclose(a.msd, m, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(a.msd_window, ref_msd_window(com), rtol=1e-9, atol=1e-10)
    assert a.D_diff == pytest.approx(m[-1] / (4 * t[-1]))
    al, be, _, _ = ref_fit(t[1:], m[1:])
    assert a.fit.beta == pytest.approx(be, rel=1e-10) and a.fit.alpha == pytest.approx(al, rel=1e-10)
    s = summarise(tr)
    assert s["T"] == 100.0 and s["n_frames"] == F and s["n_cells"] == N
    assert s["D_diff"] == pytest.approx(m[-1] / 400.0)
    assert s["fit"]["beta"] == pytest.approx(be, rel=1e-10)
    assert s["fit_range"] == [10.0, 100.0] and s["fit_range_requested"] is None
    assert s["msd_origin"] == "first" and s["drift_subtracted"] is False
    assert s["final_mean_dN"] == 0.0
    assert s["n_cells_msd"] == s["n_cells_alive"] == N and s["n_extruded"] == 0


def test_analyse_window_fit_range_and_drift():
    rng = np.random.default_rng(13)
    F, N = 11, 5
    t = np.arange(F) * 10.0
    com = np.cumsum(rng.normal(size=(F, N, 2)), axis=0) + t[:, None, None] * np.array([0.5, 0.2])
    tr = FakeTraj(t, com, ring_frames(N, F))
    mw = ref_msd_window(com)
    m = ref_msd_first(com)
    s = summarise(tr, fit_range=(15.0, 75.0), window=True)
    _, be, _, _ = ref_fit(t[2:8], mw[2:8])
    assert s["fit"]["beta"] == pytest.approx(be, rel=1e-9)
    assert s["fit_range"] == [20.0, 70.0] and list(s["fit_range_requested"]) == [15.0, 75.0]
    assert s["msd_origin"] == "window"
    assert s["D_diff"] == pytest.approx(m[-1] / (4 * 100.0), rel=1e-10)  # the same either way
    # drift removed: R(t) = <r_i(t)>_i
    R = com.mean(axis=1, keepdims=True)
    md = ref_msd_first(com - R)
    a = analyse(tr, drift=True, n_boot=0)
    np.testing.assert_allclose(a.msd, md, rtol=1e-9, atol=1e-10)
    assert a.D_diff == pytest.approx(md[-1] / 400.0, rel=1e-9)
    assert summarise(tr, drift=True)["drift_subtracted"] is True


def _single_cell_with_msd(mvals, t=None):
    mvals = np.asarray(mvals, float)
    F = len(mvals)
    t = np.arange(F) * 10.0 if t is None else t
    com = np.zeros((F, 2, 2))
    com[:, 0, 0] = np.sqrt(2 * mvals)  # cell 0 moves, cell 1 stays: MSD = mvals
    com[:, 1] = 30.0
    return FakeTraj(t, com, [[(0, 1)]] * F)


def test_not_a_power_law_warning():
    ok = summarise(_single_cell_with_msd([0, 1, 2, 3, 4, 3.5]))  # falls 12.5 %: still a power law
    assert not any("not a power law" in w for w in ok["warnings"])
    bad = summarise(_single_cell_with_msd([0, 1, 2, 3, 4, 3.0, 3.5]))  # falls 25 %
    assert any("not a power law" in w for w in bad["warnings"])
    neg = summarise(_single_cell_with_msd([0, 4, 3.9, 3.8, 3.7, 3.6]))  # beta < 0, no 20 % fall
    assert any("not a power law" in w for w in neg["warnings"])


def test_unequal_spacing_warning_and_no_neighbour_warning():
    t = np.array([0.0, 10.0, 20.0, 35.0])
    com = np.cumsum(np.ones((4, 3, 2)), axis=0) * np.arange(1, 4)[None, :, None]
    frames = [[(0, 1)], [(0, 1)], [(0, 1), (1, 2)], [(1, 2)]]
    s = summarise(FakeTraj(t, com, frames))
    w = " | ".join(s["warnings"])
    assert "equally spaced" in w or "spaced" in w
    assert "1 of 3 cells have no neighbour" in w


def _walk_with_cell_2_removed(F: int, N: int, seed: int):
    """Frame times 0, 10, ...; random-walk centres of N cells; cell 2 removed from frame 2 on."""
    t = np.arange(F) * 10.0
    rng = np.random.default_rng(seed)
    com = 20 + np.cumsum(rng.normal(size=(F, N, 2)), axis=0)
    com[2:, 2] = np.nan
    alive = np.ones((F, N), bool)
    alive[2:, 2] = False
    return t, com, alive


def test_analyse_with_removal():
    # 4 cells; cell 2 removed between frames 1 and 2; psi6 over the living cells
    F, N = 4, 4
    t, com, alive = _walk_with_cell_2_removed(F, N, 14)
    frames = [
        [(0, 1), (1, 2), (0, 2), (2, 3)],
        [(0, 1), (1, 2), (0, 2), (2, 3), (1, 3)],
        [(0, 1), (0, 3)],
        [(0, 1), (0, 3), (1, 3)],
    ]
    ex = FakeExtrusions([15], [15.0], [2], [[0, 1, 3]])
    tr = FakeTraj(t, com, frames, alive=alive, extrusions=ex)
    a = analyse(tr, n_boot=0)
    live = [0, 1, 3]
    m = ref_msd_first(com[:, live])
    np.testing.assert_allclose(a.msd, m, rtol=1e-12, atol=1e-12)
    assert a.D_diff == pytest.approx(m[-1] / 120.0)
    dn, rem = ref_dn(frames, N, alive)
    exp_dn = [dn[f][alive[f]].mean() for f in range(F)]
    exp_rem = [rem[f][alive[f]].mean() for f in range(F)]
    np.testing.assert_allclose(a.mean_dn, exp_dn)
    np.testing.assert_allclose(a.mean_dn_removal, exp_rem)
    np.testing.assert_array_equal(a.n_alive, alive.sum(axis=1))
    L = np.array([60.0, 52.0])
    for f in range(F):
        _, pr = csr([frames[f]])
        ps = ref_psi6(np.nan_to_num(com[f]), pr, L)
        assert a.psi6[f] == pytest.approx(abs(ps[alive[f]].mean()), abs=1e-12)
    s = a.summary()
    assert s["n_cells"] == 4 and s["n_cells_alive"] == 3 and s["n_cells_msd"] == 3
    assert s["n_extruded"] == 1
    e = s["extrusions"][0]
    assert e["cell"] == 2 and e["step"] == 15 and e["t"] == 15.0 and list(e["neighbours"]) == [0, 1, 3]
    assert s["final_mean_dN"] == pytest.approx(exp_dn[-1])
    assert s["final_mean_dN_removal"] == pytest.approx(exp_rem[-1])
    assert s["final_psi6"] == pytest.approx(a.psi6[-1])


def test_analyse_drift_with_removal_is_finite():
    # docs: R(t) = <r_i(t)>_i -- over which cells when one is removed is not specified
    F, N = 4, 3
    t, com, alive = _walk_with_cell_2_removed(F, N, 15)
    frames = [[(0, 1), (1, 2)], [(0, 1), (1, 2)], [(0, 1)], [(0, 1)]]
    ex = FakeExtrusions([15], [15.0], [2], [[1]])
    a = analyse(FakeTraj(t, com, frames, alive=alive, extrusions=ex), drift=True, n_boot=0)
    assert np.all(np.isfinite(a.msd))
    live = com[:, :2]
    np.testing.assert_allclose(a.msd, ref_msd_first(live - live.mean(axis=1, keepdims=True)),
                               rtol=1e-9, atol=1e-12)


def test_analyse_shape_index_from_fields():
    F, N = 3, 3
    t = np.arange(F) * 10.0
    com = np.zeros((F, N, 2)) + np.arange(N)[None, :, None] * 10
    alive = np.ones((F, N), bool)
    alive[2, 1] = False
    com[2, 1] = np.nan
    blk = np.zeros((N, 6, 6))
    blk[0, 1:4, 1:4] = 1.0          # 3 x 3 block: P = 8 + 2 sqrt2, A = 8.5
    blk[1, 2, 2] = 1.0              # single site: q = 4
    blk[2, 1:5, 1:3] = 1.0          # 4 x 2 block: P = 2*3 + 2*1 + 2 sqrt2, A = 7.5
    shape = np.full((N, 2), 6)
    shape2 = shape.copy()
    shape2[1] = 0
    blk2 = blk.copy()
    blk2[1] = 0
    fields = {0: (blk, shape), 2: (blk2, shape2)}
    frames = [[(0, 1), (1, 2)], [(0, 1), (1, 2)], [(0, 2)]]
    ex = FakeExtrusions([15], [15.0], [1], [[0, 2]])
    tr = FakeTraj(t, com, frames, alive=alive, extrusions=ex, fields=fields)
    q0 = (8 + 2 * math.sqrt(2)) / math.sqrt(8.5)
    q2 = (8 + 2 * math.sqrt(2)) / math.sqrt(7.5)
    r = shape_index_frames(tr)
    np.testing.assert_array_equal(r.frames, [0, 2])
    np.testing.assert_allclose(r.q[0], [q0, 4.0, q2])
    assert r.q[1][0] == pytest.approx(q0) and math.isnan(r.q[1][1])
    a = analyse(tr, n_boot=0)
    assert a.shape_index[0] == pytest.approx((q0 + 4 + q2) / 3)
    assert math.isnan(a.shape_index[1])
    assert a.shape_index[2] == pytest.approx((q0 + q2) / 2)
    s = a.summary()["shape_index"]
    assert s["n"] == 5 and s["n_empty"] == 1
    assert s["mean"] == pytest.approx((2 * q0 + 4 + 2 * q2) / 5)
    assert s["final_mean"] == pytest.approx((q0 + q2) / 2)
    assert s["n_field_frames"] == 2 and s["t_first"] == 0.0 and s["t_last"] == 20.0
    assert s["level"] == 0.5 and s["threshold"] == 4.5


# ----------------------------------------------------------------------------------------------
# a real (tiny) trajectory: CLI output against the spec applied to the raw datasets
# ----------------------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def tiny_run(tmp_path_factory):
    d = tmp_path_factory.mktemp("run")
    cfg = (Path(__file__).resolve().parents[2] / "configs/quickstart.toml").read_text()
    (d / "qs.toml").write_text(cfg)
    out = d / "qs.h5"
    mp = str(Path(sys.executable).with_name("mpfield"))
    subprocess.run(
        [mp, "run", str(d / "qs.toml"), "-o", str(out), "--threads", "1", "--quiet",
         "--set", "time.equilibrate=10.0", "--set", "time.duration=40.0",
         "--set", "time.output_every=4.0", "--set", "output.fields_every=2"],
        check=True, capture_output=True,
    )
    js, cs = d / "a.json", d / "a.csv"
    subprocess.run([mp, "analyse", str(out), "--json", str(js), "--csv", str(cs)],
                   check=True, capture_output=True)
    return out, json.loads(js.read_text()), list(csv.DictReader(cs.open()))


def test_cli_on_real_trajectory(tiny_run):
    import h5py

    out, s, rows = tiny_run
    with h5py.File(out, "r", swmr=True) as h:
        t = h["time"][:]
        com = h["com"][:]
        off = h["neighbours/offsets"][:]
        pr = h["neighbours/pairs"][:]
        Lx, Ly = float(h.attrs["Lx"]), float(h.attrs["Ly"])
        ff = h["fields/frame"][:]
        phi = h["fields/phi"][:]
        shp = h["fields/shape"][:]
    F, N = com.shape[:2]
    m = ref_msd_first(com)
    mw = ref_msd_window(com)
    frames = [[tuple(p) for p in pr[off[f]:off[f + 1]]] for f in range(F)]
    dn, _ = ref_dn(frames, N)
    L = np.array([Lx, Ly])
    psi = [abs(ref_psi6(com[f], frames[f], L).mean()) for f in range(F)]
    q = np.array([[P / math.sqrt(A) for P, A in
                   (ref_marching_squares(phi[k, i, :shp[k, i, 0], :shp[k, i, 1]]) for i in range(N))]
                  for k in range(len(ff))])
    assert s["n_frames"] == F and s["T"] == pytest.approx(t[-1])
    assert s["D_diff"] == pytest.approx(m[-1] / (4 * t[-1]), rel=1e-10)
    _, be, _, _ = ref_fit(t[1:], m[1:])
    assert s["fit"]["beta"] == pytest.approx(be, rel=1e-8)
    assert s["final_mean_dN"] == pytest.approx(dn[-1].mean())
    assert s["final_psi6"] == pytest.approx(psi[-1], abs=1e-10)
    assert s["shape_index"]["mean"] == pytest.approx(q.mean(), rel=1e-6)
    assert s["shape_index"]["final_mean"] == pytest.approx(q[-1].mean(), rel=1e-6)
    assert s["shape_index"]["n"] == q.size
    assert list(rows[0].keys()) == ["t", "msd", "msd_window", "mean_dN", "psi6", "shape_index",
                                    "n_alive", "mean_dN_removal"]
    qmean = dict(zip(ff.tolist(), q.mean(axis=1)))
    for f, r in enumerate(rows):
        assert float(r["t"]) == pytest.approx(t[f])
        assert float(r["msd"]) == pytest.approx(m[f], rel=1e-9, abs=1e-12)
        assert float(r["msd_window"]) == pytest.approx(mw[f], rel=1e-8, abs=1e-10)
        assert float(r["mean_dN"]) == pytest.approx(dn[f].mean())
        assert float(r["psi6"]) == pytest.approx(psi[f], abs=1e-9)
        assert int(r["n_alive"]) == N and float(r["mean_dN_removal"]) == 0
        if f in qmean:
            assert float(r["shape_index"]) == pytest.approx(qmean[f], rel=1e-6)
        else:
            assert math.isnan(float(r["shape_index"]))


# ----------------------------------------------------------------------------------------------
# additions: polygons, thresholds, degenerate trajectories, CLI options
# ----------------------------------------------------------------------------------------------
def _poly_field(kind, n, cx, cy, ang):
    x, y = np.meshgrid(np.arange(n), np.arange(n), indexing="ij")
    c, s = math.cos(ang), math.sin(ang)
    xr = (x - cx) * c + (y - cy) * s
    yr = -(x - cx) * s + (y - cy) * c
    if kind == "hexagon":  # apothem 8: max over the three face normals
        d = np.max([abs(xr * math.cos(k * math.pi / 3) + yr * math.sin(k * math.pi / 3))
                    for k in range(3)], axis=0)
        return 0.5 * (1 - np.tanh((d - 8) / 2))
    hx, hy = {"strip32x8": (16, 4), "strip30x6": (15, 3)}[kind]
    d = np.maximum(abs(xr) - hx, abs(yr) - hy)  # signed max-norm distance to the rectangle
    return 0.5 * (1 - np.tanh(d / 2))


@pytest.mark.parametrize("kind", ["hexagon", "strip32x8", "strip30x6"])
def test_shape_polygons_documented_bounds(kind):
    exact = {
        "hexagon": (96 / math.sqrt(3), 2 * math.sqrt(3) * 64),
        "strip32x8": (80.0, 256.0),
        "strip30x6": (72.0, 180.0),
    }[kind]
    rng = np.random.default_rng(len(kind))
    n = 48
    for _ in range(4):
        cx, cy = n / 2 + rng.random(2)
        f = _poly_field(kind, n, cx, cy, rng.random() * np.pi)
        P, A = contour_perimeter_area(f)
        eP, eA = P / exact[0] - 1, A / exact[1] - 1
        eq = (P / math.sqrt(A)) / (exact[0] / math.sqrt(exact[1])) - 1
        assert -0.031 <= eP <= -0.006, (kind, eP)
        assert -0.012 <= eA <= -0.001, (kind, eA)
        assert -0.027 <= eq <= -0.005, (kind, eq)
        if kind == "hexagon":
            assert 3.66 <= P / math.sqrt(A) <= 3.70


def test_shape_statistics_edge_bins():
    s = shape_statistics(np.array([3.55, 4.5, 5.999999]), threshold=3.81)
    c = np.asarray(s["histogram"]["counts"])
    edges = np.asarray(s["histogram"]["edges"])
    k = np.searchsorted(edges, [3.55, 4.5], side="right") - 1  # [e_k, e_k+1)
    assert c[k[0]] == 1 and c[k[1]] == 1 and c[-1] == 1
    assert s["fraction_above"] == pytest.approx(2 / 3)  # 4.5 and 5.999999 above 3.81
    assert shape_statistics(np.array([np.nan]))["mean"] is None


def test_degenerate_trajectories_no_fit():
    com = np.zeros((2, 2, 2))
    com[1, 0] = [1.0, 0.0]
    s = summarise(FakeTraj([0.0, 10.0], com, [[(0, 1)]] * 2))
    # one fitted point only: no fit; D_diff still MSD(T)/4T = 0.5/40
    assert s["D_diff"] == pytest.approx(0.5 / 40)
    assert s["fit_error"]
    a = analyse(FakeTraj([0.0], com[:1], [[(0, 1)]]), n_boot=0)
    assert a.D_diff is None and a.fit is None


def test_fall_outside_fit_range_is_no_warning():
    tr = _single_cell_with_msd([0, 1, 2, 3, 4, 1.0, 1.2])  # falls at t = 50
    s = summarise(tr, fit_range=(10.0, 40.0))
    assert not any("not a power law" in w for w in s["warnings"])
    s = summarise(tr)
    assert any("not a power law" in w for w in s["warnings"])


def test_q_threshold_option():
    F, N = 1, 2
    blk = np.zeros((N, 8, 8))
    blk[0, 1:4, 1:4] = 1.0                       # q = (8 + 2 sqrt2)/sqrt(8.5) = 3.714
    blk[1, 1:7, 2] = 1.0                         # 6 x 1 strip: P = 10 + 2 sqrt2, A = 5.5 -> 5.47
    tr = FakeTraj([0.0], np.zeros((F, N, 2)), [[(0, 1)]],
                  fields={0: (blk, np.full((N, 2), 8))})
    assert summarise(tr)["shape_index"]["fraction_above"] == 0.5
    assert summarise(tr, q_threshold=3.0)["shape_index"]["fraction_above"] == 1.0
    assert summarise(tr, q_threshold=6.0)["shape_index"]["fraction_above"] == 0.0


def test_cli_options_on_real_trajectory(tiny_run, tmp_path):
    out, s0, _ = tiny_run
    mp = str(Path(sys.executable).with_name("mpfield"))
    js = tmp_path / "b.json"
    subprocess.run([mp, "analyse", str(out), "--json", str(js), "--window", "--no-drift",
                    "--fit-range", "8", "32"], check=True, capture_output=True)
    s = json.loads(js.read_text())
    assert s["msd_origin"] == "window" and s["drift_subtracted"] is True
    assert s["fit_range"] == [8.0, 32.0] and s["fit_range_requested"] == [8.0, 32.0]
    import h5py
    with h5py.File(out, "r", swmr=True) as h:
        t, com = h["time"][:], h["com"][:]
    R = com.mean(axis=1, keepdims=True)
    mw = ref_msd_window(com - R)
    sel = (t >= 8) & (t <= 32)
    _, be, _, _ = ref_fit(t[sel], mw[sel])
    assert s["fit"]["beta"] == pytest.approx(be, rel=1e-8)
    md = ref_msd_first(com - R)
    assert s["D_diff"] == pytest.approx(md[-1] / (4 * t[-1]), rel=1e-9)


def test_gradual_fall_below_running_max_warns():
    # every consecutive step falls < 20 %, but 3.0 is 25 % below the earlier 4: "an earlier value"
    s = summarise(_single_cell_with_msd([0, 1, 2, 3, 4, 3.6, 3.25, 3.0]))
    w = [x for x in s["warnings"] if "not a power law" in x]
    assert w and "25 %" in w[0] and "t = 70" in w[0], w


def test_neighbour_changes_empty_frames():
    frames = [[(0, 1), (1, 2)], [], [(0, 1)]]
    off, pr = csr(frames)
    dn = neighbour_changes(off, pr, 3)
    np.testing.assert_array_equal(dn, [[0, 0, 0], [1, 2, 1], [2, 3, 1]])
    order, _ = hexatic(np.array([[[0, 0], [1, 0], [2, 0]]] * 3, float), off, pr, 50.0, 50.0)
    assert order[1] == 0.0


def test_disc_accuracy_documented_measured_bounds_lattice_centres():
    """docs/analysis.md "Accuracy": discs centred exactly on a site are inside the measured bounds too
    (they reach q +0.0508/r0^2 at r0 = 10, P -0.0795 and A -0.2501 at r0 = 12: past the 0.079, 0.250,
    0.050 first written, measured on random sub-site centres only)."""
    for r0 in range(6, 13):
        n = 2 * r0 + 20
        P, A = contour_perimeter_area(tanh_disc(r0, n // 2, n // 2, n))
        assert P / (2 * math.pi * r0) - 1 >= -0.080 / r0**2
        assert A / (math.pi * r0**2) - 1 >= -0.251 / r0**2
        assert (P / math.sqrt(A)) / SQRT_PI2 - 1 <= 0.051 / r0**2


def test_hexatic_cell_without_neighbours_counts_as_zero():
    # MODEL §7 leaves 1/N_j undefined for N_j = 0; the docstring: psi6_j = 0, still in the mean
    com = np.array([[[0.0, 0.0], [1.0, 0.0], [20.0, 20.0]]])
    off, pr = csr([[(0, 1)]])
    order, psi = hexatic(com, off, pr, 50.0, 50.0)
    assert psi[0][2] == 0 and order[0] == pytest.approx(2 / 3)
