"""benchmarks/report_verdicts.py: the verdict rules, and docs/figures/verdicts.md up to date with the
committed outputs it is computed from (issue 6: honest, computed verdicts)."""

import importlib.util
import math
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]
_spec = importlib.util.spec_from_file_location("report_verdicts", ROOT / "benchmarks/report_verdicts.py")
rv = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(rv)


def test_committed_verdicts_are_up_to_date():
    assert rv.main(["--check"]) == 0, "run: python benchmarks/report_verdicts.py"


def test_report_links_the_computed_verdicts():
    assert "(figures/verdicts.md)" in (ROOT / "docs/reproduction.md").read_text()


def test_solid_rule_fails_on_each_condition():
    assert rv.solid_agrees(0.0, 0.99, 0.05, 0.17)
    assert not rv.solid_agrees(0.01, 0.99, 0.05, 0.17)           # one neighbour change per 100 cells
    assert not rv.solid_agrees(0.0, 0.89, 0.05, 0.17)
    assert not rv.solid_agrees(0.0, 0.99, 0.5, 0.17)             # unbounded MSD
    assert not rv.solid_agrees(0.0, 0.99, 0.05, 8.0 ** 2)        # sqrt(MSD) = R is not below R


def test_dn_exponent_recovers_a_power_law_from_the_second_half_only():
    t = np.linspace(0, 1e5, 101)
    dn = np.where(t < 5e4, 0.0, 3e-3 * t ** 0.9)                  # nothing in the first half
    assert rv.dn_exponent(t, dn, 1e5) == pytest.approx(0.9, abs=1e-9)
    assert math.isnan(rv.dn_exponent(t, np.zeros_like(t), 1e5))


def test_fluid_rule():
    assert rv.fluid_agrees(1.1, 1.0)
    assert not rv.fluid_agrees(1.2, 1.0)
    assert not rv.fluid_agrees(1.0, 1.3)
    assert not rv.fluid_agrees(1.0, float("nan"))                # no neighbour changes: not a fluid


def test_increasing_and_seed_means():
    assert rv.increasing([1, 2, 3]) and not rv.increasing([1, 3, 2]) and not rv.increasing([1])
    rows = [{"adhesion.tau": "10", "adhesion.sigma": "0.5", "seed": "0", "D_diff": "1"},
            {"adhesion.tau": "10", "adhesion.sigma": "0.5", "seed": "1", "D_diff": "3"}]
    assert rv.seed_means(rows) == {(10.0, 0.5): 2.0}
    assert rv.seed_means(rows[:1], [(10.0, 0.5, 1, 5.0)]) == {(10.0, 0.5): 3.0}   # a retried seed joins


def test_render_escapes_pipes_in_cells():
    text = rv.render([rv.Verdict("2", "|ψ6| near 1", "|ψ6| = 0.99", "agrees", "x.json")])
    row = text.strip().splitlines()[-1]
    assert row.replace("\\|", "").count("|") == 6                # five cells
