"""mpfield.io.sweep_tables: the tables the sweep figures draw, read and selected from a directory."""

from __future__ import annotations

import numpy as np
import pytest

from mpfield.errors import ConfigError
from mpfield.io import sweep_tables as T
from sweephelpers import synthetic_sweep


def test_a_selection_matches_grid_values_after_rounding():
    rows = [{"adhesion.tau": 10.0, "s": "a"}, {"adhesion.tau": 1000.0, "s": "b"}]
    assert T.select(rows, ["adhesion.tau", "s"], {"adhesion.tau": 1e3}, "d") == [rows[1]]
    assert T.select(rows, ["adhesion.tau", "s"], {"s": "a"}, "d") == [rows[0]]
    off_grid = r"--at adhesion.tau=100: not a value of the grid of d \(adhesion.tau = 10, 1000\)"
    with pytest.raises(ConfigError, match=off_grid):
        T.select(rows, ["adhesion.tau", "s"], {"adhesion.tau": 100.0}, "d")
    with pytest.raises(ConfigError, match=r"--at x=1: x is not a swept key of d \(swept: adhesion.tau, s\)"):
        T.select(rows, ["adhesion.tau", "s"], {"x": 1}, "d")


def test_seed_means_on_the_tau_sigma_grid(tmp_path):
    d = synthetic_sweep(tmp_path / "s", taus=(10.0, 1000.0), sigmas=(0.5, 1.5), runs=False)
    rows = T.tau_sigma_means(d, {})
    taus, sigmas, Z, E = T.tau_sigma_grid(rows, "D_diff")
    assert taus.tolist() == [10.0, 1000.0] and sigmas.tolist() == [0.5, 1.5]
    assert Z[1, 0] == pytest.approx(1e-4 * 1.5 * 10.0 ** 0.5) and np.isnan(E).all()
    assert not T.has_values(rows, "shape_index") and T.has_values(rows, "D_diff")
    with pytest.raises(ConfigError, match="heatmap draws every value of adhesion.tau and adhesion.sigma"):
        T.tau_sigma_means(d, {"adhesion.tau": "10"})
    assert T.tau_peaks(d) == []                                   # no peak.csv


def test_msd_runs_are_grouped_by_the_free_keys(tmp_path):
    d = synthetic_sweep(tmp_path / "s", seeds=(0, 1), incomplete=("sigma1.5_tau10.0_s1",))
    free, groups, n = T.msd_runs(d, {"adhesion.tau": 10.0})
    assert free == ["adhesion.sigma"] and n == 4
    assert [g.values for g in groups] == [(0.5,), (1.5,)] and [g.n_planned for g in groups] == [2, 2]
    assert [s for s, _ in groups[1].runs] == [0, 1]
    assert groups[1].runs[1][1] == d / "runs" / "sigma1.5_tau10.0_s1" / "out.h5"
    states = [tr.run_state for _, tr in T.open_each(groups[1].runs)]
    assert states == ["complete", "interrupted"]
    with pytest.raises(ConfigError, match="4 lines, one per combination of adhesion.tau, adhesion.sigma; at most 3"):
        T.msd_runs(d, {}, max_lines=3)
