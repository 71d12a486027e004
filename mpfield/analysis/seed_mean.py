"""The MSD of one point of a sweep, averaged over its seeds (Fig. S2: :func:`seed_mean_msd`).

Takes the runs' open trajectories (any object :func:`~mpfield.analysis.report.analyse` takes, with
a ``run_state``), never a path: :func:`mpfield.io.sweep_tables.open_each` opens them one at a time.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .fit import power_law_fit
from .report import COMPLETE, analyse


@dataclass(frozen=True)
class SeedMeanMSD:
    """MSD(t) averaged over ``n_seeds`` complete runs (t from their first frame; every curve cut to
    the shortest), and β of the averaged curve (None when it cannot be fitted)."""
    t: np.ndarray
    msd: np.ndarray
    beta: float | None
    n_seeds: int


def seed_mean_msd(runs) -> SeedMeanMSD | None:
    """The MSD averaged over the complete runs among ``runs`` ((seed, open trajectory) pairs; a later
    run of the same seed replaces an earlier one), None when none is complete. Each trajectory is
    read before the next is taken from ``runs``."""
    by_seed: dict = {}
    for seed, tr in runs:
        if tr.run_state != COMPLETE:
            continue
        a = analyse(tr, n_boot=0, shape=False)
        by_seed[seed] = (a.t - a.t[0], a.msd)
    if not by_seed:
        return None
    n = min(len(t) for t, _ in by_seed.values())
    t = next(iter(by_seed.values()))[0][:n]
    m = np.mean([c[:n] for _, c in by_seed.values()], axis=0)
    try:
        beta = power_law_fit(t, m).beta
    except ValueError:
        beta = None
    return SeedMeanMSD(t, m, beta, len(by_seed))


__all__ = ["SeedMeanMSD", "seed_mean_msd"]
