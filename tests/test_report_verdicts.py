"""benchmarks/paper/report_verdicts.py: the verdict rules, and docs/figures/verdicts.md up to date with the
committed outputs it is computed from (issue 6: honest, computed verdicts)."""

import json
import math
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]
from benchmarks.paper import report_verdicts as rv  # noqa: E402  (the repository root is on pytest's pythonpath)


def test_committed_verdicts_are_up_to_date():
    assert rv.main(["--check"]) == 0, "run: python -m benchmarks.paper.report_verdicts"


def test_report_links_the_computed_verdicts():
    assert "(figures/verdicts.md)" in (ROOT / "docs/reproduction.md").read_text()


def test_solid_rule_fails_on_each_condition():
    assert rv.solid_agrees(0.0, 0.99, 0.05, 0.17)
    assert not rv.solid_agrees(0.01, 0.99, 0.05, 0.17)           # one neighbour change per 100 cells
    assert not rv.solid_agrees(0.0, 0.89, 0.05, 0.17)
    assert not rv.solid_agrees(0.0, 0.99, 0.5, 0.17)             # unbounded MSD
    assert not rv.solid_agrees(0.0, 0.99, 0.05, 8.0 ** 2)        # sqrt(MSD) = R is not below R


def test_dn_exponent_uses_the_second_half_only():
    t = np.linspace(0, 1e5, 101)
    dn = np.where(t < 5e4, 1e-6 * t ** 2, 3e-3 * t ** 0.9)                # a different law in the first half
    assert rv.dn_exponent(t, dn, 1e5) == pytest.approx(0.9, abs=1e-9)
    assert math.isnan(rv.dn_exponent(t, np.zeros_like(t), 1e5))


def test_fluid_rule():
    assert rv.fluid_agrees(1.1, 1.0)
    assert not rv.fluid_agrees(1.2, 1.0)
    assert not rv.fluid_agrees(1.0, 1.3)
    assert not rv.fluid_agrees(1.0, float("nan"))                # no neighbour changes: not a fluid


def _row(tau, sigma, seed, d):
    return {"adhesion.tau": str(tau), "adhesion.sigma": str(sigma), "seed": str(seed), "D_diff": str(d)}


def test_increasing_and_seed_means():
    assert rv.increasing([1, 2, 3]) and not rv.increasing([1, 3, 2]) and not rv.increasing([1])
    assert rv.seed_means([_row(10, 0.5, 0, 1), _row(10, 0.5, 1, 3)]) == {(10.0, 0.5): (2.0, 2)}


def test_sigma_growth_is_partial_with_a_missing_point_and_shows_seeds():
    plan = {(10.0, 0.5): 2, (10.0, 1.1): 2, (10.0, 1.5): 2}
    rows = [_row(10, 0.5, 0, 1), _row(10, 0.5, 1, 1), _row(10, 1.1, 0, 2), _row(10, 1.5, 1, 3)]
    (v,) = rv._sigma_growth(rows, plan, "x", "f.csv")
    assert v.verdict == "agrees" and "(1/2 seeds)" in v.ours and "(2/2 seeds)" in v.ours
    (v,) = rv._sigma_growth(rows[:3], plan, "x", "f.csv")
    assert v.verdict == "partial" and "no complete run at σ = 1.5" in v.ours
    (v,) = rv._sigma_growth(rows[:3] + [_row(10, 1.5, 0, 1.5)], plan, "x", "f.csv")
    assert v.verdict == "differs"


def test_tau_rule_is_the_campaigns_on_seed_means_and_errors():
    """The reduced scan's non-monotonicity is decided by the campaign's two-standard-error rule, not by
    the seed bootstrap (which two seeds make meaningless); the numbers of the long scan at sigma = 1.1
    (seeds like its own: a fall of about 1.2 combined errors from tau = 1e3 to 1e4) are undecided."""
    taus = [100.0, 1000.0, 10000.0]
    rows = [{"adhesion.sigma": "1.1", "adhesion.tau": str(t), "seed": str(k), "D_diff": str(d)}
            for t, ds in zip(taus, ([1.33e-5, 1.66e-5], [1.98e-3, 3.72e-3], [2.02e-3, 1.34e-3]))
            for k, d in enumerate(ds)]
    stats = rv.seed_stats_along_tau(rows, 1.1, taus)
    assert [s.n for s in stats] == [2, 2, 2] and abs(stats[1].mean - 2.85e-3) < 1e-12
    verdict, why = rv.tau_verdict(taus, stats, True, 6)
    assert verdict == "undecided" and "best interior τ = 1000: 1.3" in why
    assert rv.tau_verdict(taus, stats, False, 6)[0] == "partial"
    tight = [{**r, "D_diff": str({100.0: 1e-5, 1000.0: 3e-3, 10000.0: 1e-3}[float(r["adhesion.tau"])]
                                 * (1 + 0.01 * int(r["seed"])))} for r in rows]
    assert rv.tau_verdict(taus, rv.seed_stats_along_tau(tight, 1.1, taus), True, 6)[0] == "agrees"
    rising = [{**r, "D_diff": str({100.0: 1e-5, 1000.0: 1e-4, 10000.0: 1e-3}[float(r["adhesion.tau"])]
                                  * (1 + 0.01 * int(r["seed"])))} for r in rows]
    assert rv.tau_verdict(taus, rv.seed_stats_along_tau(rising, 1.1, taus), True, 6)[0] == "differs"
    one_seed = [r for r in rows if r["seed"] == "0"]
    assert rv.tau_verdict(taus, rv.seed_stats_along_tau(one_seed, 1.1, taus), True, 6)[0] == "undecided"


def test_stability_and_four_r_rules():
    assert rv.stability_verdict("complete", True, 180000.0) == "agrees"
    assert rv.stability_verdict("failed", False, 3654.0) == "differs"     # a leak is a result, not "not run"
    assert rv.stability_verdict("running", False, 9e4) == "partial"
    assert rv.stability_verdict("complete", True, 1e4) == "differs"       # configured shorter than the paper
    assert rv.four_r_verdict(33.0, 1e5) == "agrees"
    assert rv.four_r_verdict(30.0, 1e5) == "undecided"                   # MSD still grows to the paper's T
    assert rv.four_r_verdict(30.0, 1.8e5) == "differs"
    # the continued run: a displacement reached before a failure counts; a run still going does not
    assert rv.four_r_extension_verdict("failed", 35.0, 1.225e5) == "agrees"
    assert rv.four_r_extension_verdict("failed", 30.0, 1.225e5) == "undecided"
    assert rv.four_r_extension_verdict("running", 35.0, 1.225e5) == "partial"
    assert rv.four_r_extension_verdict("interrupted", 35.0, 1.225e5) == "partial"
    assert rv.four_r_extension_verdict("complete", 30.0, 1.8e5) == "differs"


def test_stability_rows_report_the_extrusions():
    """A run with on_collapse = "extrude" is judged complete or not like any other; its removals are shown."""
    rows = {v.source: v for v in rv.stability()}
    ex = rows["fluid_s15_6x6_extrude.analysis.json"]
    s = json.loads((ROOT / "docs/figures/fluid_s15_6x6_extrude.analysis.json").read_text())
    assert s["n_extruded"] > 0
    assert f"{s['n_extruded']} of {s['n_cells']} cells extruded" in ex.ours
    assert ex.verdict == rv.stability_verdict(s["run_state"], s["complete"], s["T"])
    assert "extruded" not in rows["fluid_s15_6x6.analysis.json"].ours      # a schema-2 file: no removals


def test_render_escapes_pipes_in_cells():
    text = rv.render([rv.Verdict("2", "|ψ6| near 1", "|ψ6| = 0.99", "agrees", "x.json")])
    row = text.strip().splitlines()[-1]
    assert row.replace("\\|", "").count("|") == 6                # five cells


def test_beta_dip_rule_needs_a_dip_larger_than_the_seed_spread():
    assert rv.beta_dip_verdict(1.04, 0.86, 1.09, 0.1) == "agrees"           # the paper's numbers
    assert rv.beta_dip_verdict(1.04, 0.98, 1.09, 0.1) == "undecided"        # below, within the spread
    assert rv.beta_dip_verdict(1.04, 1.10, 1.09, 0.1) == "undecided"        # above, within the spread
    assert rv.beta_dip_verdict(1.04, 1.20, 1.09, 0.1) == "differs"          # well above the lower side
    assert rv.beta_dip_verdict(1.20, 1.10, 1.05, 0.0) == "differs"          # monotonic fall: no dip
    assert rv.beta_dip_verdict(1.20, 0.90, 1.05, 0.1) == "agrees"


def test_dip_reads_one_beta_per_seed_from_both_estimators(tmp_path, monkeypatch):
    """figS2_dip: seeds deduplicated, NaN dropped, a missing sigma named; the spread is the seed range."""
    head = "id,adhesion.tau,adhesion.sigma,seed,D_diff,beta,dN_final,psi6_final,overrides\n"
    (tmp_path / "s2_long_6x6_summary.csv").write_text(
        head + "a,10000.0,1.3,0,1,0.80,1,1,\nb,10000.0,1.5,0,1,nan,1,1,\n")
    (tmp_path / "scan_long_6x6_summary.csv").write_text(
        head + "c,10000.0,1.1,0,1,1.00,1,1,\nd,10000.0,1.1,1,1,1.10,1,1,\ne,1000.0,1.1,1,1,5.0,1,1,\n")
    monkeypatch.setattr(rv, "FIG", tmp_path)
    t0, win = rv.figS2_dip()
    assert t0.verdict == "not run" and "σ = 1.5" in t0.ours                   # its only beta is NaN
    assert win.verdict == "not run" and "σ = 1.1, σ = 1.3, σ = 1.5" in win.ours
    (tmp_path / "s2_long_6x6_summary.csv").write_text(
        head + "a,10000.0,1.3,0,1,0.80,1,1,\nb,10000.0,1.5,0,1,1.09,1,1,\n")
    for sigma, seed, beta in ((1.1, 0, 1.05), (1.1, 1, 1.18), (1.3, 0, 1.2), (1.5, 0, 1.05)):
        prefix = "scan_long" if sigma == 1.1 else "s2_long"
        (tmp_path / f"{prefix}_sigma{sigma}_tau1e4_s{seed}_window.analysis.json").write_text(
            json.dumps({"complete": True, "fit": {"beta": beta}}))
    t0, win = rv.figS2_dip()
    assert t0.verdict == "agrees" and "seed range at σ = 1.1: 0.10" in t0.ours    # 0.80 < 1.05 - 0.10
    assert win.verdict == "differs" and "β = 1.11, 1.20, 1.05" in win.ours       # 1.20 > 1.05 + 0.13
