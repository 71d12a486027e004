"""Observables of a trajectory (MODEL §7): MSD, D_diff, power-law fit, ΔN_i, hexatic order, and
the cell shape index q = P / √A (:mod:`~mpfield.analysis.shape`).

Plain NumPy on arrays (the datasets of an HDF5 trajectory, STYLE H9); never imports the engine,
h5py or matplotlib. The one numba kernel (marching squares, ``_shape_kernel``) is imported on the
shape index's first computation, not with the package. Every observable is a function and a
compute object (STYLE H7)::

    from mpfield.analysis import msd, d_diff, power_law_fit, neighbour_changes, hexatic
    m = msd(com)                                   # (n_frames,), from the first frame
    fit = power_law_fit(t, m)                      # alpha, beta, beta_stderr_lsq
    dN = neighbour_changes(offsets, pairs, n_cells).mean(axis=1)
    order, psi6 = hexatic(com, offsets, pairs, Lx, Ly)
    # with removed (extruded) cells: the per-frame alive mask (False from a removal on)
    dN = neighbour_changes(offsets, pairs, n_cells, alive)      # a lost removed neighbour is no change
    lost = removal_changes(offsets, pairs, n_cells, alive)      # ... it is counted here, apart
    order, psi6 = hexatic(com, offsets, pairs, Lx, Ly, alive)   # over the living cells
    P, A = contour_perimeter_area(field)           # one cell's phi = 1/2 contour
    q = shape_index_frames(traj).q                 # (n_field_frames, n_cells)

A whole trajectory at once (what ``mpfield analyse`` prints; takes an open Trajectory)::

    summary = summarise(traj, fit_range=None, window=False, drift=False)   # JSON-ready dict

The MSD of a sweep point over its seeds (Fig. S2), from (seed, open trajectory) pairs::

    mean = seed_mean_msd(mpfield.io.sweep_tables.open_each(runs))     # t, msd, beta, n_seeds
"""

from ._util import check_array
from .fit import PowerLawFit, PowerLawFitRuns, power_law_fit, power_law_fit_runs
from .hexatic import Hexatic, HexaticResult, hexatic, minimum_image
from .msd import MSD, d_diff, msd
from .neighbours import NeighbourChanges, check_alive, check_graph, neighbour_changes, removal_changes
from .report import Analysis, analyse, summarise
from .seed_mean import SeedMeanMSD, seed_mean_msd
from .shape import (ShapeIndex, ShapeIndexResult, box_perimeter_area, box_shape_index, contour_perimeter_area, shape_index,
                    shape_index_frames, shape_statistics)

__all__ = ["msd", "d_diff", "MSD", "power_law_fit", "power_law_fit_runs", "PowerLawFit",
           "PowerLawFitRuns", "neighbour_changes", "removal_changes", "check_graph", "check_alive",
           "NeighbourChanges", "hexatic",
           "minimum_image", "HexaticResult", "Hexatic", "check_array", "analyse", "summarise", "Analysis",
           "contour_perimeter_area", "shape_index", "box_perimeter_area", "box_shape_index", "shape_index_frames",
           "shape_statistics", "ShapeIndexResult", "ShapeIndex", "seed_mean_msd", "SeedMeanMSD"]
