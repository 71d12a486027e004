"""benchmarks/paper/campaign (issue 23): the campaign's definition, its statistics rules, records made
end to end from a tiny sweep, and the committed report outputs up to date with the committed records."""

import json
import math
import tomllib
from pathlib import Path

import numpy as np
import pytest

from benchmarks.paper.campaign import PAPER, ROOT, Campaign, Part
from benchmarks.paper.campaign import records as rec
from benchmarks.paper.campaign import report, runs
from benchmarks.paper.campaign import stats as st
from benchmarks.paper.campaign.__main__ import main


# ---- the committed outputs -----------------------------------------------------------------------
def test_committed_report_is_up_to_date_with_the_records():
    assert report.stale(PAPER) == [], "run: python -m benchmarks.paper.campaign report"


def test_base_is_paper_fluid_with_extrusion_and_rare_fields_only():
    paper = tomllib.loads((ROOT / "configs/paper_fluid.toml").read_text())
    base = tomllib.loads((ROOT / "configs/campaign/base.toml").read_text())
    assert base["cells"].pop("on_collapse") == "extrude"
    assert base["output"].pop("fields_every") == 20 and paper["output"].pop("fields_every") == 1
    assert base == paper                          # every other key, the protocol, as the paper's config


def test_the_planned_tiers_are_the_issues():
    got = {}
    for part, p in runs.points(PAPER):
        v = dict(p.values)
        got.setdefault(part.tier, set()).add((v["adhesion.sigma"], v["adhesion.tau"], p.seed))
        assert p.config.time.output_every == 1000.0 and p.config.time.duration == 180000.0
        assert p.config.time.equilibrate == 30000.0 and p.config.n_cells == 100 and p.config.dt == 0.2
    seeds = (0, 1, 2)
    core = {(1.1, t, s) for t in (100.0, 316.0, 1000.0, 3160.0, 10000.0) for s in seeds}
    core |= {(g, 1000.0, s) for g in (0.5, 0.7, 0.9) for s in seeds}
    second = {(1.5, t, s) for t in (1000.0, 10000.0) for s in seeds} | {(0.9, 1e4, 0), (1.3, 1e4, 0)}
    assert got == {"core": core, "second": second} and len(core) == 24


# ---- the rules -----------------------------------------------------------------------------------
def S(*values):
    return st.stat(values)


TAUS = [100.0, 316.0, 1000.0, 3160.0, 10000.0]


def test_stat_is_the_mean_and_standard_error():
    s = S(1.0, 2.0, 3.0)
    assert s.mean == 2.0 and s.sem == pytest.approx(1 / math.sqrt(3), rel=1e-12) and s.n == 3
    assert math.isnan(S(5.0).sem) and S(5.0, float("nan")).n == 1


def test_tau_rule_non_monotonic():
    # the middle mean 3.0 +- 0.058 against ends 1.0 +- 0.058: 24 combined s.e. above both
    sts = [S(0.9, 1.0, 1.1), S(2.0, 2.1, 1.9), S(2.9, 3.0, 3.1), S(1.9, 2.0, 2.1), S(0.9, 1.0, 1.1)]
    d = st.tau_shape(TAUS, sts, 15, 15)
    assert d.verdict == "agrees" and "τ = 1000" in d.reading and not d.provisional
    assert "15 of 15 runs recorded" in d.reading


def test_tau_rule_monotonic():
    sts = [S(0.9, 1.0, 1.1), S(1.9, 2.0, 2.1), S(2.9, 3.0, 3.1), S(3.9, 4.0, 4.1), S(4.9, 5.0, 5.1)]
    d = st.tau_shape(TAUS, sts, 15, 15)
    assert d.verdict == "differs" and "largest τ = 10000" in d.reading
    d = st.tau_shape(TAUS, sts[::-1], 15, 15)
    assert d.verdict == "differs" and "smallest τ = 100" in d.reading


def test_tau_rule_undecided_within_twice_the_combined_error():
    # interior 1.3 against ends 1.0 and 1.1, each +- 0.115 (s.e.): 1.8 and 1.2 combined s.e. above them
    sts = [S(0.8, 1.0, 1.2), S(0.9, 1.1, 1.3), S(1.1, 1.3, 1.5), S(0.9, 1.1, 1.3), S(0.9, 1.1, 1.3)]
    d = st.tau_shape(TAUS, sts, 15, 15)
    assert d.verdict == "undecided" and d.reading.startswith("undecided")
    # a clear interior maximum but one seed at one tau: no standard error there, so undecided
    sts = [S(1.0, 1.1), S(2.0), S(3.0, 3.1), S(2.0, 2.1), S(1.0, 1.1)]
    d = st.tau_shape(TAUS, sts, 9, 15)
    assert d.verdict == "undecided" and "fewer than 2 seeds at τ = 316" in d.reading and "9 of 15 runs" in d.reading


def test_tau_rule_is_provisional_while_runs_are_missing():
    sts = [S(0.9, 1.0), S(2.0, 2.1), S(2.9, 3.0), S(1.9, 2.0), S(0.9, 1.0)]
    d = st.tau_shape(TAUS, sts, 10, 15)
    assert d.verdict == "agrees" and d.provisional and "10 of 15" in d.reading


def test_tau_rule_zero_error_and_an_end_maximum():
    # every seed equal at every tau (a frozen tissue): no combined error, and no difference: undecided
    d = st.tau_shape(TAUS, [S(0.0, 0.0, 0.0)] * 5, 15, 15)
    assert d.verdict == "undecided" and "0.0" in d.reading
    # zero error but a real interior maximum: decided
    d = st.tau_shape(TAUS, [S(1.0, 1.0), S(2.0, 2.0), S(3.0, 3.0), S(2.0, 2.0), S(1.0, 1.0)], 15, 15)
    assert d.verdict == "agrees" and "τ = 1000" in d.reading
    # U-shaped: the maximum is at the largest tau, but the curve is not monotonic
    sts = [S(4.9, 5.0, 5.1), S(0.9, 1.0, 1.1), S(0.9, 1.0, 1.1), S(0.9, 1.0, 1.1), S(5.9, 6.0, 6.1)]
    d = st.tau_shape(TAUS, sts, 15, 15)
    assert d.verdict == "differs" and d.reading.startswith("no interior maximum: the largest τ = 10000")
    assert "monotonic" not in d.reading
    # the higher end is named when both ends exceed every interior tau
    d = st.tau_shape(TAUS, sts[::-1], 15, 15)
    assert d.verdict == "differs" and d.reading.startswith("no interior maximum: the smallest τ = 100")


SIGMAS = [0.5, 0.7, 0.9, 1.1]


def test_sigma_growth_flat_at_the_solid_end_then_rising_agrees():
    # two solid points equal within errors, then a rise of many combined s.e.
    sts = [S(1e-6, 2e-6, 3e-6), S(2e-6, 1e-6, 3e-6), S(4e-4, 5e-4, 6e-4), S(2.6e-3, 2.7e-3, 2.8e-3)]
    d = st.sigma_growth(SIGMAS, sts, 12, 12)
    assert d.verdict == "agrees" and not d.provisional and "σ = 1.1 exceeds that at σ = 0.5" in d.reading
    assert "+0.0" in d.reading and "12 of 12 runs recorded" in d.reading      # the flat step is shown


def test_sigma_growth_a_significant_fall_differs_a_small_one_does_not():
    sts = [S(1.0, 1.1, 1.2), S(3.0, 3.1, 3.2), S(2.0, 2.1, 2.2), S(4.0, 4.1, 4.2)]     # falls 0.7 -> 0.9
    d = st.sigma_growth(SIGMAS, sts, 12, 12)
    assert d.verdict == "differs" and "σ = 0.9 lies below that at σ = 0.7" in d.reading
    sts[2] = S(2.9, 3.0, 3.1)                    # 0.1 below, 1.2 combined s.e.: allowed
    assert st.sigma_growth(SIGMAS, sts, 12, 12).verdict == "agrees"
    # no significant rise from end to end: undecided, in so many words
    sts = [S(1.0, 1.2, 1.4), S(1.1, 1.3, 1.5), S(1.0, 1.3, 1.6), S(1.2, 1.4, 1.6)]
    d = st.sigma_growth(SIGMAS, sts, 12, 12)
    assert d.verdict == "undecided" and "not more than two" in d.reading


def test_sigma_growth_leaves_out_one_seed_points_and_waits_for_records():
    sts = [S(1.0, 1.1), S(9.0), S(3.0, 3.1), S(0.1)]   # the one-seed points would break the growth
    d = st.sigma_growth(SIGMAS, sts, 6, 12)
    assert d.verdict == "agrees" and d.provisional and "σ = 0.7, 1.1: one value, shown, not used" in d.reading
    d = st.sigma_growth(SIGMAS, [S(1.0, 1.1), S(2.0), S(3.0), S(4.0)], 5, 12)
    assert d.verdict == "undecided" and "fewer than two σ with 2 or more seeds" in d.reading
    d = st.sigma_growth(SIGMAS, [S(1.0, 1.1), S(), S(3.0, 3.1), S(4.0, 4.1)], 6, 12)
    assert d.verdict == "agrees" and d.provisional and "no value yet at σ = 0.7" in d.reading
    d = st.sigma_growth(SIGMAS, [S(), S(), S(), S(4.0, 4.1)], 2, 12)
    assert d.verdict == "undecided" and "no value yet at σ = 0.5, 0.7, 0.9" in d.reading


def test_sigma_growth_a_fall_between_non_neighbouring_sigma_differs():
    # each step between neighbours falls by less than 2 combined s.e., the fall from 0.5 to 1.1 by more
    sts = [S(2.9, 3.0, 3.1), S(2.8, 2.9, 3.0), S(2.7, 2.8, 2.9), S(2.6, 2.7, 2.8)]
    d = st.sigma_growth(SIGMAS, sts, 12, 12)
    assert d.verdict == "differs" and "σ = 1.1 lies below that at σ = 0.5" in d.reading
    # exactly two combined s.e. is not more than two: a rise of 2.0 is undecided, a fall of 2.0 allowed
    a, b = st.Stat(1.0, 0.75, 3, ()), st.Stat(3.5, 1.0, 3, ())          # 2.5 over a combined 1.25, exactly
    assert st.sigma_growth([0.5, 1.1], [a, b], 6, 6).verdict == "undecided"
    assert st.sigma_growth([0.5, 1.1], [b, a], 6, 6).verdict == "undecided"
    # zero standard errors: any rise decides, equal means do not
    assert st.sigma_growth([0.5, 1.1], [S(1.0, 1.0), S(2.0, 2.0)], 4, 4).verdict == "agrees"
    assert st.sigma_growth([0.5, 1.1], [S(1.0, 1.0), S(1.0, 1.0)], 4, 4).verdict == "undecided"
    # undecided is never provisional
    d = st.sigma_growth(SIGMAS, [S(1.0, 1.2), S(1.1, 1.3), S(), S()], 4, 12)
    assert d.verdict == "undecided" and not d.provisional


def test_a_value_against_a_bound_or_a_band_uses_its_standard_error():
    # sqrt(MSD)/R above 4: 4.6 +- 0.058 lies above by 10 s.e.; 4.1 +- 0.115 (s.e.) reaches across: undecided
    assert st.against(S(4.5, 4.6, 4.7), above=4.0).verdict == "agrees"
    d = st.against(S(3.9, 4.1, 4.3), above=4.0)
    assert d.verdict == "undecided" and "reaches across the bound 4" in d.reading
    assert st.against(S(3.0, 3.1, 3.2), above=4.0).verdict == "differs"
    d = st.against(S(4.1), above=4.0)                                    # one value: the value alone
    assert d.verdict == "agrees" and "one value" in d.reading
    d = st.against(S(4.0), above=4.0)                                    # one value at the bound
    assert d.verdict == "undecided" and "at the bound 4" in d.reading and "standard error reaches" not in d.reading
    # beta against the paper's 1.09 +- 0.15: the mean +- 2 s.e. wholly in the band agrees, wholly out differs
    assert st.against(S(1.0, 1.05, 1.1), centre=1.09, tol=0.15).verdict == "agrees"      # 1.05 +- 0.058
    assert st.against(S(0.5, 0.55, 0.6), centre=1.09, tol=0.15).verdict == "differs"
    d = st.against(S(0.6, 0.9, 1.2), centre=1.09, tol=0.15)             # 0.9 +- 0.17: across the edge
    assert d.verdict == "undecided"
    d = st.against(S(0.6, 1.5), centre=1.09, tol=0.15)                  # 1.05 +- 0.45: mean inside, error not
    assert d.verdict == "undecided" and "reaches across the band 1.09 ± 0.15" in d.reading
    assert st.against(S(1.0, 1.0), centre=1.09, tol=0.15).verdict == "agrees"            # zero s.e.
    assert st.against(S(0.9), centre=1.09, tol=0.15).verdict == "differs"
    assert st.against(S(), above=4.0).verdict == "undecided"


def test_boundary_bounds_come_from_the_solid_and_fluid_points_not_the_mixed():
    sig = [0.5, 0.7, 0.9, 1.1]
    d = st.boundary(sig, ["solid", "solid", "mixed", "mixed"], 12, 12)
    assert d.verdict == "undecided" and "above σ = 0.7" in d.reading
    d = st.boundary(sig, ["mixed", "mixed", "fluid", "fluid"], 12, 12)
    assert d.verdict == "undecided" and "below σ = 0.9" in d.reading
    d = st.boundary(sig, ["mixed"] * 4, 12, 12)
    assert d.verdict == "undecided" and "every point is mixed" in d.reading


def test_phase_and_boundary():
    assert st.phase(0.0, 0.99) == "solid" and st.phase(1.3e-3, 0.1) == "fluid"
    assert st.phase(1e-3, 0.8) == "mixed" and st.phase(1e-5, 0.3) == "mixed"
    sig = [0.5, 0.7, 0.9, 1.1]
    d = st.boundary(sig, ["solid", "solid", "fluid", "fluid"], 12, 12)
    assert d.verdict == "located" and "between σ = 0.7 (solid) and σ = 0.9 (fluid)" in d.reading
    d = st.boundary(sig, ["solid", "mixed", "fluid", "fluid"], 12, 12)
    assert d.verdict == "located" and "σ = 0.7 mixed" in d.reading and "σ = 0.5 (solid)" in d.reading
    assert st.boundary(sig, ["solid", "fluid", "solid", "fluid"], 12, 12).verdict == "undecided"
    assert "above σ = 1.1" in st.boundary(sig, ["solid"] * 4, 12, 12).reading
    d = st.boundary(sig, ["solid", "solid", "fluid", "fluid"], 11, 12)
    assert d.verdict == "undecided" and "11 of 12 runs recorded" in d.reading


# ---- synthetic records through the report --------------------------------------------------------
def _record(sigma, tau, seed, D, dN, psi6, beta=1.0):
    t = [0.0, 1000.0, 10000.0, 180000.0]
    return {"format": rec.FORMAT, "version": rec.VERSION, "id": f"sigma{sigma}_tau{tau}_s{seed}-synthetic",
            "part": "p", "tier": "core", "sigma": sigma, "tau": tau, "seed": seed, "config": "", "config_sha256": "",
            "stack": {"mpfield_version": "0", "cpu_model": "test"}, "created": "", "resumed": [],
            "timing": {"segments": [], "wall_seconds": 3600.0, "steps": 1050000, "steps_per_second": 291.7,
                       "n_steps": 1050000, "complete_timing": True, "git_commits": []},
            "summary": {"T": 180000.0, "n_frames": 181, "frame_spacing": 1000.0, "n_cells": 100, "n_cells_alive": 100,
                        "n_cells_msd": 100, "D_diff": D, "final_msd": 4 * 180000.0 * D, "beta": beta,
                        "beta_stderr_lsq": 0.01, "beta_stderr_boot": 0.02, "fit_range": [1000.0, 180000.0],
                        "dN_final": dN, "dN_removal": 0.0, "dN_rate": dN / 180000.0, "psi6_final": psi6,
                        "shape_index": {"mean": 3.9}, "n_extruded": 0, "extrusions": [], "warnings": []},
            "curves": {"t": t, "msd": [0.0, *(4 * D * x for x in t[1:])], "mean_dN": [0.0, 1.0, 2.0, dN],
                       "psi6": [1.0, 0.5, 0.3, psi6]},
            "last_frame": {"t": 180000.0, "step": 1050000, "sha256": f"{seed:064d}", "what": rec.DIGEST_WHAT}}


SPEC = """base = "base.toml"
[sweep]
"adhesion.sigma" = {sigma}
"adhesion.tau" = {tau}
seeds = {seeds}
"""
TINY = """[domain]
Lx = 60
Ly = 52
[cells]
nx = 4
ny = 4
R = 8.0
on_collapse = "extrude"
[adhesion]
sigma = 1.1
tau = 100.0
[time]
substeps = 5
equilibrate = 10.0
duration = 60.0
output_every = 4.0
[output]
fields_every = 5
checkpoint_seconds = 0.5
"""


def _campaign(tmp_path, parts, doc=None) -> Campaign:
    cfg = tmp_path / "configs"
    cfg.mkdir(exist_ok=True)
    (cfg / "base.toml").write_text(TINY)
    out = []
    for name, tier, sigma, tau, seeds in parts:
        (cfg / f"{name}.toml").write_text(SPEC.format(sigma=sigma, tau=tau, seeds=seeds))
        out.append(Part(name, tier, cfg / f"{name}.toml", name))
    return Campaign(tuple(out), tmp_path / "runs", tmp_path / "records", tmp_path / "out", doc)


DOC = "intro\n" + "".join(f"<!-- campaign:{b} -->\nold\n<!-- /campaign:{b} -->\n" for b in report.BLOCKS)


def test_report_from_synthetic_records_and_its_staleness(tmp_path):
    (tmp_path / "doc.md").write_text(DOC)
    c = _campaign(tmp_path, [("tau", "core", [1.1], [100.0, 1000.0, 10000.0], [0, 1]),
                             ("sig", "core", [0.5], [1000.0], [0, 1])], doc=tmp_path / "doc.md")
    data = [(1.1, 100.0, 1e-5, 20.0, 0.6), (1.1, 1000.0, 3e-3, 170.0, 0.1), (1.1, 10000.0, 1.5e-3, 95.0, 0.1),
            (0.5, 1000.0, 1e-5, 0.5, 0.9)]
    for sigma, tau, D, dN, psi6 in data:
        for seed, f in ((0, 0.95), (1, 1.05)):
            r = _record(sigma, tau, seed, D * f, dN * f, psi6)
            rec.write(c.records / f"{r['id']}.json", r)
    assert report.stale(c)                                   # nothing written yet
    report.write(c)
    assert report.stale(c) == []
    res = json.loads((c.out / "report.json").read_text())
    v = res["verdicts"]["tau_D_diff"]
    assert v["verdict"] == "agrees" and [p["n"] for p in v["points"]] == [2, 2, 2]
    assert v["points"][1]["mean"] == pytest.approx(3e-3) and v["points"][1]["sem"] == pytest.approx(1.5e-4)
    assert res["verdicts"]["tau_dN_final"]["verdict"] == "agrees"
    b = res["verdicts"]["boundary"]
    assert b["verdict"] == "located" and "between σ = 0.5 (solid) and σ = 1.1 (fluid)" in b["reading"]
    assert res["progress"] == {"core": {"planned": 8, "recorded": 8}, "second": {"planned": 0, "recorded": 0}}
    md = (c.out / "report.md").read_text()
    assert "| 1000 | 0.003 | 0.00015 | 2 |" in md                   # mean, standard error and seeds beside the verdict
    doc = (tmp_path / "doc.md").read_text()
    assert "old" not in doc and doc.startswith("intro\n") and "8 of 8 runs recorded" in doc
    assert {p.name for p in c.out.glob("*.png")} == {"fig3_heatmaps.png", "figS1_lines.png", "boundary_sigma.png",
                                                     "figS2_msd.png"}
    # a record changed after the report was written: every output built from it is stale
    r = json.loads((c.records / "sigma1.1_tau1000.0_s1-synthetic.json").read_text())
    r["summary"]["D_diff"] = 1e-6
    rec.write(c.records / "sigma1.1_tau1000.0_s1-synthetic.json", r)
    bad = report.stale(c)
    assert {Path(b).name for b in bad} >= {"report.md", "report.json", "doc.md", "fig3_heatmaps.png", "figS1_lines.png"}
    assert "figS2_msd.png" not in {Path(b).name for b in bad}        # its curves did not change
    assert main(["report", "--check"], campaign=c) == 1
    report.write(c)
    assert main(["report", "--check"], campaign=c) == 0
    assert json.loads((c.out / "report.json").read_text())["verdicts"]["tau_D_diff"]["verdict"] == "undecided"


def test_report_with_too_few_records_says_so(tmp_path):
    c = _campaign(tmp_path, [("tau", "core", [1.1], [100.0, 1000.0, 10000.0], [0, 1, 2])])
    r = _record(1.1, 1000.0, 0, 3e-3, 170.0, 0.1)
    rec.write(c.records / f"{r['id']}.json", r)
    report.write(c)
    res = json.loads((c.out / "report.json").read_text())
    assert res["verdicts"]["tau_D_diff"]["verdict"] == "undecided"
    assert "1 of 9 runs recorded" in res["verdicts"]["tau_D_diff"]["reading"]
    assert "core tier: 1 of 9 runs recorded" in (c.out / "report.md").read_text()


def test_report_counts_and_averages_planned_runs_only(tmp_path):
    c = _campaign(tmp_path, [("tau", "core", [1.1], [100.0, 1000.0, 10000.0], [0, 1]),
                             ("sig", "core", [0.5], [1000.0], [0, 1])])
    for tau, D in ((100.0, 1e-5), (1000.0, 3e-3), (10000.0, 1.5e-3)):
        for seed, f in ((0, 0.95), (1, 1.05)):
            if (tau, seed) != (100.0, 1):
                r = _record(1.1, tau, seed, D * f, 100 * D / 3e-3, 0.1)
                rec.write(c.records / f"{r['id']}.json", r)
    stray = _record(1.1, 100.0, 5, 1.0, 1e4, 0.1)             # a seed no spec plans, far off
    rec.write(c.records / f"{stray['id']}.json", stray)
    for seed in (0, 1):                                        # sigma = 0.5: D_diff unknown, the rest known
        r = _record(0.5, 1000.0, seed, 1e-5, 0.5, 0.9)
        r["summary"]["D_diff"] = None
        rec.write(c.records / f"{r['id']}.json", r)
    res = report.compute(c, rec.load_all(c.records))
    v = res["verdicts"]["tau_D_diff"]
    assert v["points"][0]["n"] == 1 and v["points"][0]["mean"] == pytest.approx(0.95e-5)   # the stray is not averaged
    assert v["verdict"] == "undecided" and "5 of 6 runs recorded" in v["reading"]
    assert res["stray_records"] == [stray["id"]]
    b = res["verdicts"]["boundary"]
    assert "8 of 8" not in b["reading"] and b["verdict"] == "located"                    # both sigma = 0.5 runs count
    assert res["verdicts"]["sigma_growth_1000"]["verdict"] == "undecided"              # no D_diff at sigma = 0.5
    assert [p["n"] for p in b["points"]] == [2, 2]            # seeds recorded, not seeds with a D_diff
    # a second record of a planned run (an older config's, say): the one with the planned run's id is
    # used, the other listed, though it sorts first
    pid = next(p.id for _, p in runs.points(c) if p.seed == 0 and dict(p.values)["adhesion.tau"] == 1000.0)
    orig = json.loads((c.records / "sigma1.1_tau1000.0_s0-synthetic.json").read_text())
    (c.records / "sigma1.1_tau1000.0_s0-synthetic.json").unlink()
    orig["id"] = pid
    rec.write(c.records / f"{pid}.json", orig)
    dup = _record(1.1, 1000.0, 0, 9.0, 1e4, 0.1)
    dup["id"] = "sigma1.1_tau1000.0_s0-0000older"
    assert dup["id"] < pid
    rec.write(c.records / f"{dup['id']}.json", dup)
    res = report.compute(c, rec.load_all(c.records))
    p = res["verdicts"]["tau_D_diff"]["points"][1]
    assert p["n"] == 2 and p["mean"] == pytest.approx(3e-3) and dup["id"] in res["stray_records"]
    assert "5 of 6 runs recorded" in res["verdicts"]["tau_D_diff"]["reading"]


def test_the_s2_figure_uses_planned_records_only(tmp_path):
    c = _campaign(tmp_path, [("s2", "second", [1.5], [10000.0], [0])])
    for seed, beta in ((0, 1.0), (7, 2.0)):                    # seed 7 is not planned
        r = _record(1.5, 10000.0, seed, 5e-3, 300.0, 0.05, beta=beta)
        rec.write(c.records / f"{r['id']}.json", r)
    texts, figs = report.outputs(c)
    s2 = figs[c.out / "figS2_msd.png"]["1.5"]
    assert s2["n"] == 1 and s2["beta"] == 1.0


def test_report_marks_partial_timing_and_provisional_s2(tmp_path):
    c = _campaign(tmp_path, [("s2", "second", [1.5], [10000.0], [0, 1, 2])])
    r = _record(1.5, 10000.0, 0, 5e-3, 300.0, 0.05, beta=1.05)
    r["timing"].update(steps=219950, wall_seconds=2592.0, complete_timing=False)
    rec.write(c.records / f"{r['id']}.json", r)
    report.write(c)
    res = json.loads((c.out / "report.json").read_text())
    p = res["verdicts"]["s2"]["points"][0]
    assert p["verdict"] == "agrees" and p["provisional"] and p["n"] == 1 and p["n_planned"] == 3
    md = (c.out / "report.md").read_text()
    assert "**agrees** (provisional: seeds missing)" in md
    assert "≥ 0.72 (partial: 219 950 of 1 050 000 steps)" in md


def _reported_solid_and_fluid(tmp_path) -> Campaign:
    """A campaign with a solid (sigma = 0.5) and a fluid (1.1) record at tau = 1e3, reported, not stale."""
    c = _campaign(tmp_path, [("sig", "core", [0.5, 1.1], [1000.0], [0])])
    for sigma, dN, psi6 in ((0.5, 1.0, 0.9), (1.1, 180.0, 0.1)):
        r = _record(sigma, 1000.0, 0, 1e-4, dN, psi6)
        rec.write(c.records / f"{r['id']}.json", r)
    report.write(c)
    assert report.stale(c) == []
    return c


def test_the_boundary_figure_is_stale_when_a_threshold_changes(tmp_path, monkeypatch):
    c = _reported_solid_and_fluid(tmp_path)
    monkeypatch.setattr(st, "RATE", 5e-3)
    assert "boundary_sigma.png" in {Path(b).name for b in report.stale(c)}


def test_every_figure_is_stale_when_the_drawing_changes(tmp_path, monkeypatch):
    """A change of the drawing code raises FIGURE_STYLE; the PNGs drawn before are then stale."""
    c = _reported_solid_and_fluid(tmp_path)
    pngs = {p.name for p in c.out.glob("*.png")}
    assert pngs
    monkeypatch.setattr(report, "FIGURE_STYLE", report.FIGURE_STYLE + 1)
    assert {Path(b).name for b in report.stale(c)} == pngs


# ---- records end to end --------------------------------------------------------------------------
def test_covered_steps_counts_each_step_once():
    seg = lambda a, b: {"start_step": a, "end_step": b}        # noqa: E731
    assert rec.covered_steps([seg(0, 400), seg(350, 1000)]) == 1000          # a killed attempt's steps run twice
    assert rec.covered_steps([seg(350, 1000), seg(0, 300)]) == 950           # a segment missing
    assert rec.covered_steps([seg(0, 1000), seg(100, 200)]) == 1000 and rec.covered_steps([]) == 0


def test_a_segment_is_named_by_the_latest_log_entry_before_it():
    """A sweep started later by the same invocation, after a commit, names that commit (its workers
    imported it), not the invocation's."""
    log = [{"started": "2026-12-21T11:13:20+00:00", "commit": "a" * 40, "dirty": False},
           {"started": "2026-12-21T11:13:21+00:00", "commit": "a" * 40, "dirty": False, "part": "p1"},
           {"started": "2026-12-21T13:51:30+00:00", "commit": "b" * 40, "dirty": True, "part": "p2"}]
    seg = lambda t: {"started": t}                               # noqa: E731
    assert rec.commit_of(seg("2026-12-21T12:00:00+00:00"), log)["commit"] == "a" * 40
    g = rec.commit_of(seg("2026-12-21T13:51:34+00:00"), log)
    assert (g["commit"], g["dirty"]) == ("b" * 40, True)
    assert rec.commit_of(seg("2026-12-21T11:00:00+00:00"), log) is None        # before the campaign ran it
    # a segment started in the same second as an entry is that entry's; of two entries in one second, the later
    assert rec.commit_of(seg("2026-12-21T13:51:30+00:00"), log)["commit"] == "b" * 40
    log.append({"started": "2026-12-21T13:51:30+00:00", "commit": "c" * 40, "dirty": False, "part": "p3"})
    assert rec.commit_of(seg("2026-12-21T13:51:30+00:00"), log)["commit"] == "c" * 40


def test_digest_is_of_centres_and_omega():
    com, pairs, omega = np.zeros((3, 2)), np.array([[0, 1], [1, 2]]), np.array([0.5, -0.25])
    d = rec.last_frame_digest(com, pairs, omega)
    assert d == rec.last_frame_digest(com.copy(), pairs.astype(np.int64), omega.copy())     # dtype fixed
    assert d != rec.last_frame_digest(com, pairs, np.nextafter(omega, 1.0))          # one ulp of omega
    com2 = com.copy()
    com2[2, 1] = 1e-300
    assert d != rec.last_frame_digest(com2, pairs, omega)


def test_curve_indices_are_compact_and_end_at_the_last_frame():
    assert rec.curve_indices(10) == list(range(10))
    idx = rec.curve_indices(181)
    assert idx[0] == 0 and idx[-1] == 180 and len(idx) <= rec.N_CURVE and idx == sorted(set(idx))


def test_run_and_record_a_tiny_campaign_end_to_end(tmp_path):
    """Two 4 x 4 runs of 350 steps through run (mpfield sweep, local executor): each recorded as it
    completes, with its digest, summary and timing equal to what the trajectory gives; a second record is
    "unchanged", a record whose digest differs is kept and reported; a recorded point whose trajectory
    is gone is not run again."""
    from mpfield.analysis import summarise
    from mpfield.io.trajectory import open_trajectory
    from mpfield.io.sweep_layout import read_manifest, run_dir

    c = _campaign(tmp_path, [("tiny", "core", [1.1], [10.0, 100.0], [0])])
    assert main(["run", "--jobs", "0"], campaign=c) == 2 and not c.runs.exists()     # bad input: nothing written
    assert main(["run", "--jobs", "1", "--threads", "1"], campaign=c) == 0
    d = c.sweep_dir(c.parts[0])
    _, rows = read_manifest(d)
    assert len(rows) == 2 and len(list(c.records.glob("*.json"))) == 2
    log = rec.read_jsonl(c.log)                    # the invocation, then the one sweep it started
    assert [e.get("part") for e in log] == [None, "tiny"] and log[0]["commit"] == log[1]["commit"]
    for row in rows:
        r = json.loads((c.records / f"{row.id}.json").read_text())
        out = run_dir(d, row.id) / "out.h5"
        with open_trajectory(out) as tr:
            pairs, omega = tr.neighbours(-1)
            assert r["last_frame"]["sha256"] == rec.last_frame_digest(tr.com[-1], pairs, omega)
            assert r["config"] == tr.config_text and r["stack"]["cpu_model"] == tr.attrs["cpu_model"]
            s = summarise(tr)
        assert r["summary"]["D_diff"] == s["D_diff"] and r["summary"]["beta"] == s["fit"]["beta"]
        assert r["summary"]["dN_final"] == s["final_mean_dN"] and r["summary"]["psi6_final"] == s["final_psi6"]
        assert r["summary"]["shape_index"]["mean"] == s["shape_index"]["mean"] and r["summary"]["frame_spacing"] == 4.0
        assert (r["sigma"], r["tau"], r["seed"]) == (1.1, row.values["adhesion.tau"], 0)
        seg = r["timing"]["segments"]
        assert len(seg) == 1 and seg[0]["end_step"] - seg[0]["start_step"] == 350 == r["timing"]["n_steps"]
        assert seg[0]["wall_seconds"] > 0 and seg[0]["threads"] == 1 and r["timing"]["complete_timing"]
        assert seg[0]["git_commit"] == rec.git_state(ROOT)["commit"]              # from the campaign's log
        assert r["timing"]["git_dirty"] == rec.git_state(ROOT)["dirty"] and r["analysed_with"] == rec.git_state(ROOT)
        assert len(r["curves"]["t"]) == len(r["curves"]["msd"]) == 16 and r["curves"]["t"][-1] == 60.0
    assert all(w == "unchanged" for _, w in runs.record(c))
    # a record that the rerun does not reproduce is kept, and the command fails
    p = c.records / f"{rows[0].id}.json"
    r = json.loads(p.read_text())
    r["last_frame"]["sha256"] = "0" * 64
    p.write_text(json.dumps(r))
    assert main(["record"], campaign=c) == 1 and json.loads(p.read_text())["last_frame"]["sha256"] == "0" * 64
    # the trajectory of a recorded run is gone: status says done, run leaves it alone
    (run_dir(d, rows[1].id) / "out.h5").unlink()
    states = runs.status(c)
    assert [s.state for s in states] == ["done", "done"]
    assert runs.selections(states) == []
    assert main(["run", "--jobs", "1", "--threads", "1"], campaign=c) == 0
    assert not (run_dir(d, rows[1].id) / "out.h5").exists()


def test_the_parts_of_both_tiers_go_through_one_pool(tmp_path):
    """--tier all with two parts of one run each and two jobs: both run at once (one pool for every
    part, so a part's last run never leaves a worker idle), both are recorded, and the log has the
    invocation and one entry naming both parts."""
    c = _campaign(tmp_path, [("one", "core", [1.1], [10.0], [0]), ("two", "second", [1.1], [100.0], [0])])
    assert main(["run", "--tier", "all", "--jobs", "2", "--threads", "1"], campaign=c) == 0
    recs = rec.load_all(c.records)
    assert [(r["part"], r["tau"]) for r in recs] == [("one", 10.0), ("two", 100.0)]
    log = rec.read_jsonl(c.log)
    assert [e.get("part") for e in log] == [None, "one,two"]
    a, b = (r["timing"]["segments"][0] for r in recs)
    assert b["started"] <= a["ended"]        # side by side: the second part's run began before the first's ended


def test_a_stopped_run_says_how_to_continue_the_campaign(tmp_path, capsys, monkeypatch):
    import signal
    from mpfield.sweep import SweepInterrupted
    c = _campaign(tmp_path, [("tiny", "core", [1.1], [10.0], [0])])

    def stopped(*a, **k):
        raise SweepInterrupted(signal.SIGTERM, tmp_path / "runs" / "tiny")
    monkeypatch.setattr(runs, "run", stopped)
    assert main(["run", "--tier", "all"], campaign=c) == 143
    err = capsys.readouterr().err.strip()
    assert err == ("campaign interrupted by SIGTERM: its runs stopped at a checkpoint or before writing anything; "
                   "continue with: python -m benchmarks.paper.campaign run --tier all")


def test_part_runs_only_the_named_parts_and_a_bad_name_is_refused(tmp_path, capsys, caplog, monkeypatch):
    """--part picks parts of the tier (the second tier's σ = 0.9 run can go before the σ = 1.5 ones); a name
    that is not a part, or is in another tier, exits 2 in one line with nothing written; a stopped run's
    "continue with" line repeats the --part."""
    import signal
    from mpfield.sweep import SweepInterrupted
    c = _campaign(tmp_path, [("one", "core", [1.1], [10.0], [0]), ("two", "second", [1.1], [100.0], [0]),
                             ("three", "second", [0.9], [100.0], [0])])
    with caplog.at_level("WARNING"):
        assert main(["run", "--tier", "second", "--part", "three", "--dry-run"], campaign=c) == 0
    said = [m for m in caplog.messages if m.startswith("would run")]
    assert len(said) == 1 and said[0].startswith(f"would run {c.sweep_dir(c.parts[2])}")
    for argv, why in ((["--part", "four"], "'four' is not a part of the campaign; its parts: one, two, three"),
                      (["--tier", "second", "--part", "one"], "'one' is in the core tier, not in --tier second")):
        capsys.readouterr()
        assert main(["run", *argv], campaign=c) == 2
        err = capsys.readouterr().err.strip()
        assert err == f"error: --part {why}" and not c.runs.exists()

    def stopped(*a, **k):
        raise SweepInterrupted(signal.SIGTERM, tmp_path / "runs" / "three")
    monkeypatch.setattr(runs, "run", stopped)
    assert main(["run", "--tier", "second", "--part", "three"], campaign=c) == 143
    assert capsys.readouterr().err.strip().endswith("continue with: python -m benchmarks.paper.campaign run "
                                                    "--tier second --part three")


def test_a_second_run_at_the_same_time_is_refused_in_one_line(tmp_path, capsys):
    c = _campaign(tmp_path, [("tiny", "core", [1.1], [10.0], [0])])
    with runs.coordinator_lock(c):
        assert main(["run", "--jobs", "1", "--threads", "1"], campaign=c) == 2
        err = capsys.readouterr().err.strip()
        assert err.startswith("error: another campaign run is going on (pid ") and len(err.splitlines()) == 1
        assert not (c.runs / "log.jsonl").exists() and not c.sweep_dir(c.parts[0]).exists()   # nothing started
    with runs.coordinator_lock(c):                   # released with the first: taken again
        pass


def test_selections_leave_out_the_recorded_runs():
    def ps(sigma, tau, seed, recorded, status="pending"):
        return runs.PointState("p", "core", f"{sigma}{tau}{seed}", sigma, tau, seed, status, recorded)
    states = [ps(1.1, t, s, False) for t in (1e2, 1e3) for s in (0, 1)]
    assert runs.selections(states) == [None]
    states[0] = ps(1.1, 1e2, 0, True)                              # recorded, trajectory gone
    assert runs.selections(states) == [{"seed": 0, "adhesion.sigma": 1.1, "adhesion.tau": 1e3}, {"seed": 1}]
    states = [ps(1.1, 1e2, 0, True, "complete"), ps(1.1, 1e3, 0, False)]
    assert runs.selections(states) == [None]                       # a complete run is skipped by the sweep


def test_status_shows_how_far_a_running_point_is():
    """A running point's line is followed by its progress; a recorded one is not listed."""
    line = "step 786 900 of 1 050 000 (75 %) at its last checkpoint, 05:35 UTC; 150 steps/s, about 29 min left"
    states = [runs.PointState("p", "core", "a", 1.1, 1e3, 0, "running", False, line),
              runs.PointState("p", "core", "b", 1.1, 1e3, 1, "pending", False),
              runs.PointState("p", "core", "c", 1.1, 1e2, 0, "complete", True)]
    text = runs.format_status(states).splitlines()
    assert text[0] == "core tier: 1 of 3 runs recorded (1 done, 1 missing, 1 running)"
    assert text[1].endswith("seed 0: running  (a)") and text[2] == "      " + line
    assert text[3].endswith("seed 1: missing  (b)") and len(text) == 4


def test_status_reads_the_progress_of_running_points_only(tmp_path, monkeypatch):
    """runs.status gives a running point the progress line of its timing files, and no line to a
    pending point or a recorded one."""
    import mpfield.sweep.spec as spec
    from mpfield import sweep
    from mpfield.io.sweep_layout import read_manifest, run_dir
    c = _campaign(tmp_path, [("tiny", "core", [1.1], [10.0, 100.0], [0])])
    d = c.sweep_dir(c.parts[0])
    sweep.plan(c.parts[0].spec, d)
    rows = read_manifest(d)[1]
    line = {"started": "2026-12-21T05:00:00+00:00", "ended": "2026-12-21T05:10:00+00:00", "start_step": 0,
            "end_step": 100, "wall_seconds": 10.0, "killed": True}
    for r in rows:
        (run_dir(d, r.id) / "timing.open.json").write_text(json.dumps(line))
    c.records.mkdir()
    (c.records / f"{rows[1].id}.json").write_text("{}")             # recorded: no progress looked up
    monkeypatch.setattr(spec, "run_status", lambda rdir: "running")
    by_id = {s.id: s for s in runs.status(c)}
    assert by_id[rows[0].id].progress.startswith("step 100 of 350 (28 %) at its last checkpoint")
    assert by_id[rows[1].id].progress == "" and by_id[rows[1].id].state == "done"
    assert by_id[rows[0].id].steps_left == 250 and by_id[rows[1].id].steps_left == 0
    monkeypatch.setattr(spec, "run_status", lambda rdir: "pending")
    assert all(s.progress == "" for s in runs.status(c))
    (run_dir(d, rows[0].id) / "timing.open.json").unlink()                # never started: the whole run left
    assert {s.id: s.steps_left for s in runs.status(c)} == {rows[0].id: 350, rows[1].id: 0}


def test_remaining_counts_the_steps_left_and_times_them_at_the_records_median_rate(tmp_path):
    """The campaign's last status line: runs and steps not yet run, and the machine time at the median
    steps/s of the records whose timing is complete, ``jobs`` runs side by side."""
    def ps(left, recorded=False):
        return runs.PointState("p", "core", str(left), 1.1, 1e3, 0, "pending", recorded, "", left)
    states = [ps(1_050_000), ps(525_000), ps(0, recorded=True)]
    assert runs.remaining_text(states, []) == "left: 2 runs, 1 575 000 steps (no record with full timing yet: no estimate)"
    text = runs.remaining_text(states, [(1.1, 100.0), (0.5, 150.0), (1.1, 500.0)], jobs=2)
    # at sigma = 1.1's median 300 steps/s per run, side by side: the longer run, 1 050 000 steps, 3500 s
    assert text == ("left: 2 runs, 1 575 000 steps; at the median steps/s per run of the records with full timing "
                    "at each run's σ or the nearest recorded (σ = 1.1: 300 (2)), 2 side by side: about 1.0 h of "
                    "this machine")
    # a run at sigma = 0.7 takes the nearer sigma = 0.5's rate; at 0.8, equally near 0.5 and 1.1, the slower
    def at(sigma, left):
        return runs.PointState("p", "core", "x", sigma, 1e3, 0, "pending", False, "", left)
    text = runs.remaining_text([at(0.7, 540_000), at(0.8, 1_080_000)], [(0.5, 150.0), (1.1, 100.0)], jobs=1)
    # 540 000 / 150 + 1 080 000 / 100 = 3600 + 10 800 s = 4.0 h
    assert text.endswith("(σ = 0.5: 150 (1), σ = 1.1: 100 (1)), 1 side by side: about 4.0 h of this machine")
    # 0.7 between 0.5 and 0.9 is equally near both, though not in floating point: the slower is taken
    text = runs.remaining_text([at(0.7, 360_000)], [(0.5, 200.0), (0.9, 100.0)], jobs=1)
    assert text.endswith("(σ = 0.9: 100 (1)), 1 side by side: about 1.0 h of this machine")
    # one run left cannot go faster on two slots; three equal runs on two slots take two runs' time
    assert runs.remaining_text([at(1.1, 720_000)], [(1.1, 100.0)], jobs=2).endswith("about 2.0 h of this machine")
    assert runs.remaining_text([at(1.1, 360_000)] * 3, [(1.1, 100.0)], jobs=2).endswith("about 2.0 h of this machine")
    assert runs.remaining_text([ps(0, recorded=True)], [(1.1, 100.0)]) == "nothing left to run"
    # the rates come only from records with complete timing; a damaged record is passed over
    c = _campaign(tmp_path, [("tiny", "core", [1.1], [10.0], [0])])
    c.records.mkdir()
    for name, sigma, rate, full in (("a", 1.1, 120.0, True), ("b", 0.5, 90.0, False)):
        (c.records / f"{name}.json").write_text(json.dumps(
            {"sigma": sigma, "timing": {"steps_per_second": rate, "complete_timing": full}}))
    (c.records / "c.json").write_text("{not json")
    assert runs.recorded_rates(c) == [(1.1, 120.0)]
