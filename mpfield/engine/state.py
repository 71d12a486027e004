"""TissueState: everything needed to continue a run bitwise (MODEL §1)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass
class TissueState:
    """Arrays of one tissue.

    phi : (n_cells, Mx, My) float64, x-major zero-padded buffer of the boxes; cell i's box is the
    window ``phi[i, :shape[i, 0], :shape[i, 1]]`` (0 elsewhere); shape : (n_cells, 2) int64 box sizes
    (sx, sy), (0, 0) for a removed (extruded) cell, whose slice is all 0; origin : (n_cells, 2) int64
    unwrapped origins (a removed cell keeps the one it had);
    pairs : (n_pairs, 2) int64, geometric neighbour pairs of the last step (i < j, sorted);
    omega : (n_pairs,) float64, their OU values (before pins); step : int;
    rng : numpy Generator (PCG64) drawing every random number of the run, in a fixed order.
    """
    phi: np.ndarray
    origin: np.ndarray
    shape: np.ndarray
    pairs: np.ndarray
    omega: np.ndarray
    step: int
    rng: np.random.Generator

    @property
    def alive(self) -> np.ndarray:
        """(n_cells,) bool: False for a removed cell (its box is 0 x 0)."""
        return self.shape[:, 0] > 0


@dataclass(frozen=True)
class Extrusion:
    """A cell removed at the end of a step because its area fell below ``cells.extrude_area``.

    step : steps taken when it was removed (the state after ``step`` steps is the first without it);
    t : the time of that state; cell : its index (kept: the cell stays in every array as removed);
    area : its area A_i [sites^2] when removed, area_ratio = A_i / (pi R^2); neighbours : its
    geometric neighbours in that step (sorted); pins_ended : the pin pairs naming it that were active
    or still to come (they end).
    """
    step: int
    t: float
    cell: int
    area: float
    area_ratio: float
    neighbours: tuple
    pins_ended: tuple = ()


def rng_to_array(rng: np.random.Generator) -> np.ndarray:
    """PCG64 state as a (6,) uint64 array: state hi/lo, inc hi/lo, has_uint32, uinteger."""
    s = rng.bit_generator.state
    if s["bit_generator"] != "PCG64":
        raise TypeError("only PCG64 generators can be stored")
    st, inc = s["state"]["state"], s["state"]["inc"]
    m = (1 << 64) - 1
    return np.array([st >> 64, st & m, inc >> 64, inc & m, s["has_uint32"], s["uinteger"]],
                    dtype=np.uint64)


def rng_from_array(a) -> np.random.Generator:
    a = [int(x) for x in np.asarray(a, dtype=np.uint64)]
    bg = np.random.PCG64()
    bg.state = {"bit_generator": "PCG64", "state": {"state": (a[0] << 64) | a[1], "inc": (a[2] << 64) | a[3]},
                "has_uint32": a[4], "uinteger": a[5]}
    return np.random.Generator(bg)
