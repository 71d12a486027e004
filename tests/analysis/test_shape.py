"""Shape index q = P / √A of the φ = ½ contour (mpfield.analysis.shape): discs, ellipses, polygons
with known P and A, hand-computed lattice cases, invariances, empty fields, boxes of mixed sizes.

Tolerances are the measured errors of the estimator with a small margin (docs/analysis.md,
"Shape index"): over 3900 tanh discs (r0 = 6 ... 12 in steps of ½, random sub-site centres) the
relative errors times r0² were at most 0.079 (P), 0.250 (A) and 0.050 (q); over 5000 rotated tanh
ellipses (semi-axes 10 x 6, 14 x 7, 15 x 5, 9 x 6, 18 x 6, random centres and angles) times b²
(b the minor semi-axis) at most 0.062 (P), 0.164 (A) and 0.030 (q). P and A are always
underestimated on discs (inscribed chords), q overestimated.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from mpfield.analysis.shape import (Q_BIN_EDGES, Q_DISC, Q_HEXAGON, ShapeIndex, box_perimeter_area, box_shape_index,
                                    contour_perimeter_area, shape_index, shape_index_frames, shape_statistics)

DISC_TOL = {"P": 0.085, "A": 0.26, "q": 0.055}        # |relative error| <= C / r0**2
ELLIPSE_TOL = {"P": 0.065, "A": 0.17, "q": 0.032}     # |relative error| <= C / b**2


def grid(n, centre):
    a = np.arange(n, dtype=np.float64)
    return a[:, None] - centre[0], a[None, :] - centre[1]


def disc(r0, centre, n, lam=2.0):
    """φ = ½[1 − tanh((r − r0)/λ)] on an n x n box (x-major), its ½ contour the circle r = r0."""
    x, y = grid(n, centre)
    return 0.5 * (1.0 - np.tanh((np.hypot(x, y) - r0) / lam))


def ellipse(a, b, theta, centre, n, width=2.0):
    """φ = ½[1 − tanh(c (ρ − 1))], ρ = √((u/a)² + (v/b)²) in axes rotated by theta: the ½ contour is
    exactly the ellipse of semi-axes a, b; c = b/width gives an interface `width` sites wide across
    the minor axis."""
    x, y = grid(n, centre)
    u = math.cos(theta) * x + math.sin(theta) * y
    v = -math.sin(theta) * x + math.cos(theta) * y
    return 0.5 * (1.0 - np.tanh(b / width * (np.sqrt((u / a) ** 2 + (v / b) ** 2) - 1.0)))


def rectangle(half_x, half_y, theta, centre, n, lam=2.0):
    """Tanh profile of the max-norm distance: the ½ contour is exactly a (rotated) 2 half_x x 2 half_y
    rectangle with sharp corners."""
    x, y = grid(n, centre)
    u = math.cos(theta) * x + math.sin(theta) * y
    v = -math.sin(theta) * x + math.cos(theta) * y
    d = np.maximum(np.abs(u) * (half_y / half_x), np.abs(v))
    return 0.5 * (1.0 - np.tanh((d - half_y) / lam))


def hexagon(apothem, theta, centre, n, lam=2.0):
    """The ½ contour is exactly a regular hexagon of the given apothem."""
    x, y = grid(n, centre)
    d = np.max([np.abs(math.cos(theta + k * math.pi / 3) * x + math.sin(theta + k * math.pi / 3) * y)
                for k in range(3)], axis=0)
    return 0.5 * (1.0 - np.tanh((d - apothem) / lam))


def ellipse_perimeter(a, b, m=4096):
    """∮ √(a² sin² t + b² cos² t) dt by the trapezoid rule (exponentially accurate for a periodic
    integrand: machine precision at m = 4096)."""
    t = np.arange(m) * 2.0 * np.pi / m
    return 2.0 * np.pi * float(np.mean(np.sqrt(a ** 2 * np.sin(t) ** 2 + b ** 2 * np.cos(t) ** 2)))


def polygon_perimeter_area(pts):
    p = np.asarray(pts, dtype=np.float64)
    q = np.roll(p, -1, axis=0)
    return float(np.hypot(*(q - p).T).sum()), 0.5 * abs(float((p[:, 0] * q[:, 1] - q[:, 0] * p[:, 1]).sum()))


# ---- known shapes ------------------------------------------------------------------------------
@pytest.mark.parametrize("r0", [6.0, 7.5, 9.0, 10.5, 12.0])
def test_discs_against_the_circle(r0):
    rng = np.random.default_rng(int(10 * r0))
    n = int(2 * r0 + 16)
    for _ in range(6):
        c = n / 2 + rng.random(2)                      # off-lattice centres
        P, A = contour_perimeter_area(disc(r0, c, n))
        q = P / math.sqrt(A)
        assert abs(P / (2 * math.pi * r0) - 1) <= DISC_TOL["P"] / r0 ** 2
        assert abs(A / (math.pi * r0 ** 2) - 1) <= DISC_TOL["A"] / r0 ** 2
        assert abs(q / Q_DISC - 1) <= DISC_TOL["q"] / r0 ** 2
        assert P < 2 * math.pi * r0 and A < math.pi * r0 ** 2 and q > Q_DISC   # chords: inside the circle


def test_disc_error_falls_as_the_radius_squared():
    """The error of A is O(1/r0²): doubling r0 cuts it by about 4 (averaged over centres)."""
    rng = np.random.default_rng(3)

    def mean_err(r0):
        n = int(2 * r0 + 16)
        return np.mean([abs(contour_perimeter_area(disc(r0, n / 2 + rng.random(2), n))[1] / (math.pi * r0 ** 2) - 1)
                        for _ in range(8)])

    ratio = mean_err(6.0) / mean_err(12.0)
    assert 3.0 < ratio < 5.0


@pytest.mark.parametrize("a, b", [(10.0, 6.0), (14.0, 7.0), (15.0, 5.0)])
def test_rotated_ellipses_against_the_exact_perimeter_and_area(a, b):
    P_exact, A_exact = ellipse_perimeter(a, b), math.pi * a * b
    h = (a - b) ** 2 / (a + b) ** 2                     # Ramanujan's second approximation agrees
    assert math.pi * (a + b) * (1 + 3 * h / (10 + math.sqrt(4 - 3 * h))) == pytest.approx(P_exact, rel=1e-7)
    q_exact = P_exact / math.sqrt(A_exact)
    rng = np.random.default_rng(int(a * b))
    n = int(2 * a + 16)
    for theta in (0.0, 0.3, math.pi / 4, 1.2, 2.0):
        P, A = contour_perimeter_area(ellipse(a, b, theta, n / 2 + rng.random(2), n))
        assert abs(P / P_exact - 1) <= ELLIPSE_TOL["P"] / b ** 2
        assert abs(A / A_exact - 1) <= ELLIPSE_TOL["A"] / b ** 2
        assert abs(P / math.sqrt(A) / q_exact - 1) <= ELLIPSE_TOL["q"] / b ** 2


def test_square_hexagon_and_strips():
    """Sharp corners are rounded by the lattice (errors of a few %): the square's q is near 4, a
    regular hexagon's near 3.722, strips (4:1, 5:1 rectangles; a 4:1 ellipse) well above 4.5."""
    n = 60
    c = (n / 2 + 0.3, n / 2 + 0.6)
    q_square = shape_index(rectangle(8, 8, 0.2, c, n))
    assert 4.0 * 0.97 < q_square < 4.0
    q_hex = shape_index(hexagon(8, 0.1, c, n))
    assert Q_HEXAGON * 0.98 < q_hex < Q_HEXAGON
    assert Q_DISC < q_hex < q_square
    for hx, hy, q_exact in [(16, 4, 5.0), (15, 3, 2 * 18 / math.sqrt(45))]:
        q = shape_index(rectangle(hx, hy, 0.5, c, n))
        assert q > 4.5 and q == pytest.approx(q_exact, rel=0.03)
    assert shape_index(ellipse(16, 4, 0.7, c, n)) > 4.5


# ---- the lattice estimator by hand ----------------------------------------------------------------
def test_block_of_ones_closed_by_the_ring_of_zeros():
    """A field of ones up to the box edge: the padding closes the contour half a site outside, with
    the four corners cut by legs of ½: P = 2(n−1) + 2(m−1) + 4·√½, A = n m − ½."""
    n, m = 7, 4
    P, A = contour_perimeter_area(np.ones((n, m)))
    assert P == pytest.approx(2 * (n - 1) + 2 * (m - 1) + 4 * math.sqrt(0.5), rel=1e-14)
    assert A == pytest.approx(n * m - 0.5, rel=1e-14)


def test_saddle_squares_resolved_by_the_corner_average():
    # diagonal ones, zeros elsewhere: corner average ½, not above ½ -> two separate diamonds
    f = np.array([[1.0, 0.0], [0.0, 1.0]])
    P, A = contour_perimeter_area(f)
    assert P == pytest.approx(8 * math.sqrt(0.5), rel=1e-14) and A == pytest.approx(1.0, rel=1e-14)
    # off-diagonal 0.4: average 0.7 > ½ -> one region; its outline by hand (crossings at 0.5/0.6)
    u, s = 0.4, 0.5 / 0.6
    f = np.array([[1.0, u], [u, 1.0]])
    P, A = contour_perimeter_area(f)
    outline = [(-0.5, 0), (0, -0.5), (s, 0), (1, 1 - s), (1.5, 1), (1, 1.5), (1 - s, 1), (0, s)]
    P_ref, A_ref = polygon_perimeter_area(outline)
    assert P == pytest.approx(P_ref, rel=1e-14) and A == pytest.approx(A_ref, rel=1e-14)
    # the resolution does not depend on the orientation
    for k in (1, 2, 3):
        assert contour_perimeter_area(np.rot90(f, k)) == pytest.approx((P, A), rel=1e-14)


def test_fragments_are_summed():
    one, two = disc(5, (10.2, 10.4), 40)[:, :30], disc(4, (28.7, 19.1), 40)[:, :30]
    P1, A1 = contour_perimeter_area(one)
    P2, A2 = contour_perimeter_area(two)
    f = np.maximum(one, two)                           # two far-apart pieces in one field
    P, A = contour_perimeter_area(f)
    assert P == pytest.approx(P1 + P2, rel=1e-12) and A == pytest.approx(A1 + A2, rel=1e-12)
    assert shape_index(f) > max(P1 / math.sqrt(A1), P2 / math.sqrt(A2))


# ---- invariances ----------------------------------------------------------------------------------
def test_translation_by_whole_sites_and_rotation_by_90_degrees():
    f = ellipse(11, 6, 0.4, (17.3, 16.8), 36)
    P, A = contour_perimeter_area(f)
    big = np.zeros((60, 50))
    for dx, dy in [(0, 0), (3, 11), (24, 14)]:
        big[:] = 0.0
        big[dx:dx + 36, dy:dy + 36] = f
        assert contour_perimeter_area(big) == (P, A)          # the same squares: bitwise
    for g in (np.rot90(f), np.rot90(f, 2), np.rot90(f, 3), f.T, f[::-1]):
        assert contour_perimeter_area(g) == pytest.approx((P, A), rel=1e-13)


# ---- degenerate fields --------------------------------------------------------------------------
def test_empty_and_subthreshold_fields_give_nan():
    for f in (np.zeros((10, 12)), np.full((5, 5), 0.5), np.zeros((0, 0)), np.zeros((3, 0))):
        assert contour_perimeter_area(f) == (0.0, 0.0)
        assert math.isnan(shape_index(f))
    q = box_shape_index(np.stack([np.zeros((20, 20)), disc(6, (10.5, 9.5), 20)]))
    assert math.isnan(q[0]) and q[1] == pytest.approx(Q_DISC, rel=2e-3)
    with pytest.raises(ValueError, match="2 dimension"):
        contour_perimeter_area(np.zeros(5))
    with pytest.raises(ValueError, match="level must be finite and > 0"):
        contour_perimeter_area(np.ones((3, 3)), level=0.0)


# ---- boxes of mixed sizes -------------------------------------------------------------------------
def test_boxes_of_mixed_sizes_in_one_frame():
    """Each cell's window phi[i, :sx, :sy] is read, anything beyond it as 0 (a padding of zeros)."""
    cells = [disc(6, (11.4, 12.2), 24)[:, :26], ellipse(12, 6, 0.9, (17.5, 14.2), 34)[:, :30],
             disc(9, (13.1, 13.9), 28)]
    shape = np.array([c.shape for c in cells], dtype=np.int64)
    phi = np.zeros((3, 34, 30))
    for i, c in enumerate(cells):
        phi[i, :c.shape[0], :c.shape[1]] = c
    ref = np.array([contour_perimeter_area(c) for c in cells])
    P, A = box_perimeter_area(phi, shape)
    np.testing.assert_array_equal(P, ref[:, 0])
    np.testing.assert_array_equal(A, ref[:, 1])
    junk = phi.copy()
    for i, (sx, sy) in enumerate(shape):
        junk[i, sx:, :] = 1.0
        junk[i, :, sy:] = 1.0
    np.testing.assert_array_equal(box_perimeter_area(junk, shape)[0], P)   # outside the window: ignored
    with pytest.raises(ValueError, match="shape must lie"):
        box_perimeter_area(phi, shape + 10)
    c = ShapeIndex()
    with pytest.raises(RuntimeError, match="before compute"):
        c.q
    c.compute(phi, shape)
    np.testing.assert_array_equal(c.perimeter, P)
    np.testing.assert_array_equal(c.q, P / np.sqrt(A))


class _FakeTrajectory:
    """The attributes shape_index_frames reads: frames 0 and 2 of 3 store fields, boxes of several sizes."""

    n_cells = 3
    time = np.array([0.0, 5.0, 10.0])
    field_frames = np.array([0, 2])

    def __init__(self, frames):
        self._frames = frames

    def box_fields(self, f):
        phi, shape = self._frames[f]
        return phi, np.zeros((3, 2), np.int64), shape


def test_shape_index_frames_reads_every_field_frame():
    f0 = np.zeros((3, 24, 24), np.float32)
    f0[0] = disc(6, (12.2, 11.7), 24)
    f0[1, :20, :24] = disc(5, (10.3, 12.1), 24)[:20]
    f0[2] = ellipse(9, 5, 0.3, (12.0, 12.4), 24)
    s0 = np.array([[24, 24], [20, 24], [24, 24]])
    f2 = np.zeros((3, 30, 26), np.float32)
    f2[0, :30, :26] = ellipse(12, 5, 1.1, (15.1, 13.2), 30)[:, :26]
    f2[2, :18, :18] = disc(5, (9.0, 9.0), 18)            # cell 1 empty in this frame
    s2 = np.array([[30, 26], [18, 18], [18, 18]])
    res = shape_index_frames(_FakeTrajectory({0: (f0, s0), 2: (f2, s2)}))
    np.testing.assert_array_equal(res.frames, [0, 2])
    np.testing.assert_array_equal(res.t, [0.0, 10.0])
    assert res.q.shape == res.perimeter.shape == res.area.shape == (2, 3)
    for k, (phi, shape) in enumerate([(f0, s0), (f2, s2)]):
        P, A = box_perimeter_area(phi, shape)
        np.testing.assert_array_equal(res.perimeter[k], P)
        np.testing.assert_array_equal(res.area[k], A)
    assert math.isnan(res.q[1, 1]) and np.isfinite(res.q).sum() == 5
    assert res.mean[1] == pytest.approx(np.mean(res.q[1, [0, 2]]), rel=1e-15)   # NaN cells left out
    assert res.q[0, 0] == pytest.approx(Q_DISC, rel=2e-3)


def test_a_written_trajectory_with_mixed_box_sizes(tmp_path):
    """Through the io layer: a frame of boxes of three sizes stored as float32 and read back."""
    from mpfield.io import schema as S
    from mpfield.io.trajectory import open_trajectory
    from mpfield.io.writer import Frame, TrajectoryWriter
    n = 3
    attrs = {S.A_FORMAT: S.TRAJECTORY_FORMAT, S.A_SCHEMA: S.SCHEMA_VERSION, S.A_CONFIG: "", S.A_CONFIG_SHA: "",
             S.A_SEED: 0, S.A_COMMAND: "tests", S.A_CREATED: "2024-01-01T00:00:00+00:00", S.A_N_CELLS: n,
             S.A_BOX: "auto", S.A_LX: 80, S.A_LY: 80, S.A_DT: 0.1, S.A_EQ_FRAMES: False}
    cells = [disc(6, (11.4, 12.2), 24), ellipse(12, 6, 0.9, (17.5, 14.2), 34)[:, :30], disc(9, (13.1, 13.9), 28)]
    shape = np.array([c.shape for c in cells], dtype=np.int64)
    phi = np.zeros((n, 34, 30))
    for i, c in enumerate(cells):
        phi[i, :c.shape[0], :c.shape[1]] = c
    with TrajectoryWriter.create(tmp_path / "t.h5", n_cells=n, box="auto", equilibration=False, attrs=attrs) as w:
        w.write_frame(Frame(time=0.0, step=0, com=np.zeros((n, 2)), area=np.ones(n),
                            energy={t: 0.0 for t in S.ENERGY_TERMS}, pairs=np.zeros((0, 2), np.int64),
                            omega=np.zeros(0), pin_pairs=np.zeros((0, 2), np.int64), pin_omega=np.zeros(0),
                            phi=phi, origin=np.zeros((n, 2), np.int64), shape=shape))
    with open_trajectory(tmp_path / "t.h5") as tr:
        res = shape_index_frames(tr)
    ref = np.array([contour_perimeter_area(c.astype(np.float32)) for c in cells])
    np.testing.assert_array_equal(res.perimeter[0], ref[:, 0])
    np.testing.assert_array_equal(res.area[0], ref[:, 1])


def test_no_field_frames():
    class NoFields(_FakeTrajectory):
        field_frames = np.zeros(0, np.int64)
    res = shape_index_frames(NoFields({}))
    assert res.q.shape == (0, 3) and res.mean.shape == (0,) and res.t.shape == (0,)


# ---- statistics -----------------------------------------------------------------------------------
def test_shape_statistics():
    q = np.array([[3.6, 3.9, np.nan], [4.6, 5.0, 6.5]])
    s = shape_statistics(q, threshold=4.5)
    assert s["n"] == 5 and s["n_empty"] == 1
    assert s["mean"] == pytest.approx(np.mean([3.6, 3.9, 4.6, 5.0, 6.5]))
    assert s["median"] == 4.6 and s["fraction_above"] == pytest.approx(3 / 5)
    h = s["histogram"]
    assert h["edges"] == [float(e) for e in Q_BIN_EDGES] and len(h["counts"]) == len(h["edges"]) - 1 == 50
    assert sum(h["counts"]) == 4 and h["above"] == 1 and h["below"] == 0
    assert h["counts"][int(round((3.9 - 3.5) / 0.05))] == 1
    assert shape_statistics(q, threshold=6.0)["fraction_above"] == pytest.approx(1 / 5)
    e = shape_statistics(np.full((2, 3), np.nan))
    assert e["n"] == 0 and e["mean"] is None and e["fraction_above"] is None and sum(e["histogram"]["counts"]) == 0
