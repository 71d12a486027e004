"""Cell shape: perimeter, area and shape index ``q = P / √A`` of each cell's φ = ½ contour.

The vertex-model literature reads the solid–fluid transition of a confluent tissue from the cell
shape index ``q = P / √A`` (Bi et al. 2015: rigid below q ≈ 3.81, fluid above). Reference values:
a disc has ``2√π ≈ 3.545`` (the smallest q of any closed curve), a regular hexagon
``√(8√3) ≈ 3.722``, a square 4, a 4 : 1 rectangle 5.

The estimator (docs/analysis.md, "Shape index"): **marching squares** on the lattice, with linear
interpolation along the lattice edges. Lattice site ``(a, b)`` sits at ``(x, y) = (a, b)`` [sites];
each square of four neighbouring sites is cut by the level set ``φ = level`` (default ½) where the
field crosses the level along its edges, at the linearly interpolated point.

- The **perimeter** is the total length of the contour segments of all squares.
- The **area** is the area of the region ``φ > level`` under the same interpolation: in each square,
  the shoelace area of the polygon bounded by the square's edges where ``φ > level`` and the
  square's contour segments. Summed over squares it is exactly the area enclosed by the contour
  polygon, so perimeter and area describe one polygon.
- **Saddle squares** (two diagonal corners above the level, two below) are resolved by the average
  of the four corners: above the level, the two upper corners are joined (the contour cuts off the
  two lower corners); otherwise the two upper corners are separate (the contour cuts them off).
- **Fragments**: every piece is summed. A cell whose ½ region is in several pieces gets the sum of
  their perimeters and areas (and its q is then larger than that of any of its pieces, because
  ``Σ P_k / √(Σ A_k) ≥ min_k P_k / √A_k``); a hole subtracts its area and adds its boundary.
- **Box edges**: each cell's field is stored on its own box (``fields/phi``, zero outside the box's
  ``fields/shape`` window, docs/output.md). The window is padded by a ring of zeros (squares from
  site −1 to site s along each axis, values outside the window read as 0), so every contour closes,
  also if the field were still above the level at the box edge. The box is a window of the
  periodic lattice in which the cell does not wrap, so no periodic images are involved.
- A field that never exceeds the level has ``P = A = 0`` and ``q = NaN`` (no crash).

Accuracy: marching squares with linear interpolation has errors of order ``(h / r)²`` for a
smooth contour of curvature radius ``r`` on a lattice of spacing ``h = 1``. Measured on tanh
discs of radius 6–12 (interface width 2, off-lattice centres) and on rotated tanh ellipses
(tests/analysis/test_shape.py, docs/analysis.md): perimeter, area and q within a few 10⁻³
relative, and the error falls with the radius.

The hot loop is ``boxes_perimeter_area`` in :mod:`mpfield.analysis._shape_kernel`
(``@njit(cache=True)``, plain arrays in, plain arrays out), imported on the first computation so
that ``import mpfield.analysis`` loads no numba; everything else is NumPy::

    from mpfield.analysis.shape import contour_perimeter_area, shape_index, shape_index_frames
    P, A = contour_perimeter_area(field)          # one 2-D field
    q = shape_index(field)                        # P / sqrt(A), NaN for an empty field
    res = shape_index_frames(traj)                # every field frame of a trajectory
    res.q                                         # (n_field_frames, n_cells)
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from ._util import check_array, check_compute_done

__all__ = ["contour_perimeter_area", "shape_index", "box_perimeter_area", "box_shape_index",
           "shape_index_frames", "shape_statistics", "ShapeIndexResult", "ShapeIndex", "Q_DISC", "Q_HEXAGON",
           "Q_TRANSITION", "Q_THRESHOLD", "Q_BIN_EDGES", "LEVEL"]

LEVEL = 0.5                                  # the cell's contour: φ = ½
Q_DISC = 2.0 * math.sqrt(math.pi)            # 3.5449: a disc (the isoperimetric minimum)
Q_HEXAGON = math.sqrt(8.0 * math.sqrt(3.0))  # 3.7224: a regular hexagon
Q_TRANSITION = 3.81                          # Bi et al. 2015: the vertex model's rigidity transition
Q_THRESHOLD = 4.5                            # default of "fraction of cells with q above": strip-like cells
# Fixed histogram bins of q: 3.5 .. 6.0 in steps of 0.05 (50 bins); values outside are counted apart.
Q_BIN_EDGES = np.round(np.linspace(3.5, 6.0, 51), 10)


# ---- Python API --------------------------------------------------------------------------------
def box_perimeter_area(phi, shape=None, level=LEVEL):
    """Perimeter and area of the ``φ = level`` contour of each cell's box field.

    Parameters
    ----------
    phi : (n_cells, Mx, My) array_like of float
        Box fields, x-major (``fields/phi`` of one frame, or ``Trajectory.box_fields(f)[0]``).
    shape : (n_cells, 2) array_like of int, optional
        Box sides ``(sx, sy)``: cell ``i``'s field is ``phi[i, :sx, :sy]`` and is read as 0 outside
        that window. Default: the whole ``(Mx, My)`` array for every cell.
    level : float
        The contour level (default ½; > 0, so that the padding of zeros lies below it).

    Returns
    -------
    perimeter, area : (n_cells,) ndarray of float64
        Total contour length [sites] and area of the region ``φ > level`` [sites²] (module
        docstring: marching squares, linear interpolation, saddles by the corner average,
        fragments summed, a ring of zeros around each window).
    """
    phi = check_array(phi, ndim=3, dtype=np.float64, name="phi")
    n, mx, my = phi.shape
    if shape is None:
        shape = np.tile(np.array([mx, my], dtype=np.int64), (n, 1))
    shape = check_array(shape, shape=(n, 2), dtype=np.int64, name="shape")
    if n and (shape.min() < 0 or shape[:, 0].max() > mx or shape[:, 1].max() > my):
        raise ValueError(f"shape must lie in 0 .. ({mx}, {my}) (the sides of phi), got {shape.min(axis=0)} .. "
                         f"{shape.max(axis=0)}")
    level = float(level)
    if not (math.isfinite(level) and level > 0):
        raise ValueError(f"level must be finite and > 0 (the padding of zeros lies below it), got {level!r}")
    from ._shape_kernel import boxes_perimeter_area       # numba, on first use
    perimeter = np.zeros(n)
    area = np.zeros(n)
    boxes_perimeter_area(np.ascontiguousarray(phi), np.ascontiguousarray(shape), level, perimeter, area)
    return perimeter, area


def _q(perimeter, area):
    """P / sqrt(A); NaN where A = 0 (no region above the level)."""
    perimeter = np.asarray(perimeter, dtype=np.float64)
    area = np.asarray(area, dtype=np.float64)
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(area > 0, perimeter / np.sqrt(np.where(area > 0, area, 1.0)), np.nan)


def box_shape_index(phi, shape=None, level=LEVEL):
    """(n_cells,) float64: ``q = P / √A`` of each box field (:func:`box_perimeter_area`); NaN for
    a field that never exceeds ``level``."""
    return _q(*box_perimeter_area(phi, shape, level))


def contour_perimeter_area(field, level=LEVEL):
    """Perimeter [sites] and enclosed area [sites²] of the ``φ = level`` contour of one 2-D field.

    ``field`` is x-major ``(nx, ny)``, zero (below the level) outside the array: it is padded by a
    ring of zeros, so the contour always closes. See the module docstring for the estimator.
    Returns ``(perimeter, area)`` as floats; ``(0.0, 0.0)`` when the field never exceeds the level.
    """
    f = check_array(field, ndim=2, dtype=np.float64, name="field")
    p, a = box_perimeter_area(f[None], None, level)
    return float(p[0]), float(a[0])


def shape_index(field, level=LEVEL):
    """Shape index ``q = P / √A`` of one 2-D field's ``φ = level`` contour
    (:func:`contour_perimeter_area`); NaN when the field never exceeds the level."""
    p, a = contour_perimeter_area(field, level)
    return float(_q(p, a))


class ShapeIndex:
    """Compute object for :func:`box_perimeter_area` (STYLE H7).

    Parameters
    ----------
    level : float
        Contour level (default ½).
    """

    def __init__(self, level=LEVEL):
        level = float(level)
        if not (math.isfinite(level) and level > 0):
            raise ValueError(f"level must be finite and > 0, got {level!r}")
        self.level = level
        self._result = None

    def compute(self, phi, shape=None):
        """phi: (n_cells, Mx, My) box fields; shape: (n_cells, 2) windows (default: whole boxes). Returns self."""
        self._result = box_perimeter_area(phi, shape, self.level)
        return self

    @property
    def perimeter(self):
        """(n_cells,) float64: contour length P [sites]."""
        return check_compute_done(self._result, "ShapeIndex", "perimeter")[0]

    @property
    def area(self):
        """(n_cells,) float64: area inside the contour A [sites²]."""
        return check_compute_done(self._result, "ShapeIndex", "area")[1]

    @property
    def q(self):
        """(n_cells,) float64: P / √A [dimensionless], NaN for an empty field."""
        return _q(*check_compute_done(self._result, "ShapeIndex", "q"))

    def __repr__(self):
        return f"ShapeIndex(level={self.level!r})"


class ShapeIndexResult(NamedTuple):
    """What :func:`shape_index_frames` returns: one row per frame with stored fields."""

    frames: np.ndarray
    """(K,) int64: the frame indices (into the trajectory's frames) that store fields."""
    t: np.ndarray
    """(K,) float64: their times [time]."""
    perimeter: np.ndarray
    """(K, n_cells) float64: contour length P [sites]."""
    area: np.ndarray
    """(K, n_cells) float64: area inside the contour A [sites²]."""
    q: np.ndarray
    """(K, n_cells) float64: shape index P / √A [dimensionless]; NaN for an empty field."""

    @property
    def mean(self) -> np.ndarray:
        """(K,) float64: mean q over the cells of each frame (NaN cells left out; NaN if all are)."""
        return _nanmean_rows(self.q)


def _nanmean_rows(q):
    q = np.asarray(q, dtype=np.float64)
    ok = np.isfinite(q)
    n = ok.sum(axis=1)
    s = np.where(ok, q, 0.0).sum(axis=1)
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(n > 0, s / np.maximum(n, 1), np.nan)


def shape_index_frames(traj, level=LEVEL, frames=None) -> ShapeIndexResult:
    """Perimeter, area and q of every cell in every frame of ``traj`` that stores fields.

    Parameters
    ----------
    traj : mpfield.io.Trajectory (or an object with ``field_frames``, ``box_fields(f)``, ``time``
        and ``n_cells``)
        Each field frame is read with ``box_fields(f)`` (its boxes, zero-padded, and their sides).
    level : float
        Contour level (default ½).
    frames : array_like of int, optional
        The field frames to read (default ``traj.field_frames``, every one).

    Returns
    -------
    ShapeIndexResult
        K = 0 rows (empty arrays) for a trajectory without stored fields.
    """
    n_cells = int(traj.n_cells)
    frames = np.asarray(traj.field_frames if frames is None else frames, dtype=np.int64).reshape(-1)
    time = np.asarray(traj.time, dtype=np.float64)
    K = len(frames)
    perimeter = np.zeros((K, n_cells))
    area = np.zeros((K, n_cells))
    for k, f in enumerate(frames):
        phi, _, shape = traj.box_fields(int(f))
        perimeter[k], area[k] = box_perimeter_area(phi, shape, level)
    return ShapeIndexResult(frames=frames, t=time[frames] if K else np.zeros(0), perimeter=perimeter,
                            area=area, q=_q(perimeter, area))


def shape_statistics(q, threshold=Q_THRESHOLD, bin_edges=Q_BIN_EDGES) -> dict:
    """Mean, median, standard deviation, fraction above ``threshold`` and a fixed-bin histogram of
    the finite values of ``q`` (any shape; pooled over cells and frames), as a JSON-ready dict.

    Keys: ``n`` (finite values used), ``n_empty`` (NaN values left out: cells without a contour, removed cells included),
    ``mean``, ``median``, ``std``, ``min``, ``max``, ``threshold``, ``fraction_above`` (share of the
    values with ``q > threshold``), ``histogram`` = ``{"edges", "counts", "below", "above"}`` with
    counts per bin ``[e_k, e_k+1)`` (the last bin closed) and the values below the first edge /
    above the last edge counted apart (``below``, ``above``). Statistics are None when no value is finite.
    """
    q = np.asarray(q, dtype=np.float64).ravel()
    ok = np.isfinite(q)
    x = q[ok]
    edges = np.asarray(bin_edges, dtype=np.float64)
    threshold = float(threshold)
    counts = np.histogram(x, bins=edges)[0] if len(x) else np.zeros(len(edges) - 1, dtype=np.int64)
    hist = {"edges": [float(e) for e in edges], "counts": [int(c) for c in counts],
            "below": int((x < edges[0]).sum()), "above": int((x > edges[-1]).sum())}
    if not len(x):
        return {"n": 0, "n_empty": int((~ok).sum()), "mean": None, "median": None, "std": None, "min": None,
                "max": None, "threshold": threshold, "fraction_above": None, "histogram": hist}
    return {"n": int(len(x)), "n_empty": int((~ok).sum()), "mean": float(x.mean()), "median": float(np.median(x)),
            "std": float(x.std(ddof=1)) if len(x) > 1 else None, "min": float(x.min()), "max": float(x.max()),
            "threshold": threshold, "fraction_above": float((x > threshold).mean()), "histogram": hist}
