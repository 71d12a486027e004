"""mpfield.analysis.cells: the central cell, first neighbours and removed cells a figure marks."""

from __future__ import annotations

import numpy as np

from mpfield.analysis.cells import central_cell, first_neighbours, removed_cells


def test_the_default_tracked_cell_is_a_living_one():
    com = np.array([[30.0, 26.0], [10.0, 10.0], [31.0, 27.0]])
    assert central_cell(com, 60, 52) == 0
    com[0] = np.nan                                          # removed before the first frame
    assert central_cell(com, 60, 52) == 2


def test_the_central_cell_is_found_across_the_periodic_boundary():
    com = np.array([[30.0 + 60.0, 26.0 - 52.0], [29.0, 20.0]])     # unwrapped: one domain away
    assert central_cell(com, 60, 52) == 0


class _Graph:
    """A neighbour graph of two frames, as Trajectory.neighbour_graph indexes it."""
    offsets = np.array([0, 0, 2])
    frames = [np.zeros((0, 2), int), np.array([[0, 3], [1, 3]])]

    def __getitem__(self, k):
        return self.frames[k], None


class _Trajectory:
    neighbour_graph = _Graph()


def test_first_neighbours_come_from_the_first_frame_that_has_any():
    assert first_neighbours(_Trajectory(), 3) == ([0, 1], 1)
    assert first_neighbours(_Trajectory(), 2) == ([], 0)


def test_removed_cells_are_placed_at_their_last_centre():
    com = np.arange(3 * 2 * 2, dtype=float).reshape(3, 2, 2)
    alive = np.array([[1, 1], [1, 0], [1, 0]], bool)
    gone, last = removed_cells(com, alive, 2)
    assert gone.tolist() == [1] and np.array_equal(last[0], com[0, 1])
    gone, last = removed_cells(com, alive, 0)
    assert len(gone) == 0 and last.shape == (0, 2)
