"""Junctional adhesions omega_ij: the Ornstein-Uhlenbeck process and protocol pins (MODEL §4).

omega lives on the geometric neighbour pairs (sorted (M, 2) int64, i < j). Each step:
pairs that stopped being neighbours forget their omega, new pairs start at omega0, every pair
then takes one exact OU step; active pins overlay the result (the OU value keeps evolving
underneath).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .kernels import pairs as pair_kernels
from .neighbours import pair_keys


def ou_step(omega: np.ndarray, zeta: np.ndarray | None, dt: float, mean: float, tau: float,
            sigma: float) -> np.ndarray:
    """Exact OU update ``omega0 + (omega - omega0) e^{-dt/tau} + sigma sqrt(1 - e^{-2dt/tau}) zeta``.

    omega, zeta : (n_pairs,) float64 (zeta ~ N(0, 1); None when sigma = 0) -> (n_pairs,) float64.
    tau [time] is the persistence time, sigma [energy] the long-time standard deviation.
    """
    decay = math.exp(-dt / tau)
    out = mean + (omega - mean) * decay
    if sigma > 0:
        out = out + sigma * math.sqrt(1.0 - decay * decay) * zeta
    return out


def carry_over(old_pairs: np.ndarray, old_omega: np.ndarray, new_pairs: np.ndarray, n_cells: int,
               mean: float) -> np.ndarray:
    """omega for ``new_pairs``: kept from ``old_pairs`` where present, ``mean`` for new pairs."""
    return pair_kernels.carry_omega(np.ascontiguousarray(old_pairs, dtype=np.int64).reshape(-1, 2),
                                    np.ascontiguousarray(old_omega, dtype=np.float64),
                                    np.ascontiguousarray(new_pairs, dtype=np.int64).reshape(-1, 2),
                                    int(n_cells), float(mean))


@dataclass(frozen=True)
class PinSchedule:
    """Protocol pins as integer step windows.

    pairs : (n_pins, 2) int64, i < j; value : (n_pins,) float64;
    first, stop : (n_pins,) int64 step indices: a pin is active in steps ``first <= s < stop``,
    i.e. ``start <= t_s < end`` with ``t_s`` the time at the start of step s.
    """
    pairs: np.ndarray
    value: np.ndarray
    first: np.ndarray
    stop: np.ndarray

    @classmethod
    def from_config(cls, pins, equilibrate: float, substeps: int) -> "PinSchedule":
        def to_step(t):
            # smallest step s with t_s = (s - n_eq)/substeps >= t  (exact integer arithmetic up to 1e-9)
            return math.ceil((t + equilibrate) * substeps - 1e-9)
        pairs = np.array([p.pair for p in pins], dtype=np.int64).reshape(-1, 2)
        return cls(pairs, np.array([p.omega for p in pins], dtype=float),
                   np.array([to_step(p.start) for p in pins], dtype=np.int64),
                   np.array([to_step(p.end) for p in pins], dtype=np.int64))

    def active(self, step: int) -> tuple[np.ndarray, np.ndarray]:
        """Pins active during ``step``: pairs (n_active, 2) sorted and their values."""
        if len(self.pairs) == 0:
            return self.pairs, self.value
        on = (self.first <= step) & (step < self.stop)
        pairs, value = self.pairs[on], self.value[on]
        order = np.lexsort((pairs[:, 1], pairs[:, 0])) if len(pairs) else np.arange(0)
        return pairs[order], value[order]


def overlay(pairs: np.ndarray, omega: np.ndarray, pin_pairs: np.ndarray, pin_value: np.ndarray,
            n_cells: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Apply active pins to the neighbour pairs' omega.

    Returns
    -------
    used : (n_pairs,) float64, omega of each neighbour pair as used in the step (pins applied).
    all_pairs : (n_all, 2) int64 sorted, the adhesion partners P: neighbours plus pinned pairs.
    all_omega : (n_all,) float64, their omega.
    """
    used = omega.copy()
    if len(pin_pairs) == 0:
        return used, pairs, used
    kn, kp = pair_keys(pairs, n_cells), pair_keys(pin_pairs, n_cells)
    if len(kn):
        pos = np.minimum(np.searchsorted(kp, kn), len(kp) - 1)
        hit = kp[pos] == kn
        used[hit] = pin_value[pos[hit]]
    keys = np.concatenate([kn, kp])
    vals = np.concatenate([used, pin_value])
    uk, first = np.unique(keys, return_index=True)   # a pinned neighbour appears twice, same value
    all_pairs = np.stack([uk // n_cells, uk % n_cells], axis=1).astype(np.int64)
    return used, all_pairs, vals[first]
