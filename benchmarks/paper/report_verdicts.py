"""The verdicts of docs/reproduction.md, computed from the committed outputs under docs/figures/.

    python -m benchmarks.paper.report_verdicts [--check]

writes docs/figures/verdicts.md: one row per checked statement of the paper with our number, the
paper's, the rule that decides and the verdict. A statement whose inputs are not there yet (a run
still queued) is "not run", never guessed. `--check` writes nothing and exits 1 if the committed
file differs from what the inputs give (tests/test_report_verdicts.py runs this).

The rules (one place; tolerances fixed on 2026-12-13 in commits 6b0c7ad and c8fe363, after the Fig. 2
and T = 2 tau runs had finished and seed 0's long sigma = 1.1 runs had been seen (c973c4d), but before the
other long runs that landed in 2263927 ... 6e7bc1b; the tau rule amended on 2026-12-21, below):
- solid (Fig. 2): no neighbour change, |psi6| >= 0.9, bounded MSD (beta < 0.3), sqrt(MSD(T)) < R.
- fluid (Fig. 2): |beta - 1| <= 0.15 and <dN_i>(t) ~ t^a over the second half with 0.8 <= a <= 1.2.
- D_diff grows with sigma: the seed mean of D_diff strictly increases with sigma at every tau; a
  planned point with no complete run makes it "partial"; the seeds behind each mean are shown.
- non-monotonic in tau: the rule of the paper-scale campaign (benchmarks/paper/campaign/stats.py,
  `tau_shape`) on the seed means and standard errors of D_diff: "agrees" if an interior tau's mean exceeds
  both ends' by more than twice the combined standard error, "differs" if one end exceeds every interior
  tau's by that much, else "undecided"; "partial" while a planned run is missing. Amended on 2026-12-21,
  after all 12 long runs had been analysed, when an audit of the report (issue 23) asked for this rule:
  the rule of 2026-12-13 asked for >= 80 % of the seed-bootstrap resamples (`mpfield sweep analyse
  --peak`) to have an interior maximum, but with two seeds per tau the bootstrap takes only a few values
  (at sigma = 1.1 its exact probability is 15/16: only seed 1 drawn twice at both tau = 1e3 and 1e4 gives
  no interior maximum), fixed by the two observed values, with none of their sampling uncertainty. The
  change moved sigma = 1.1 from "agrees" and sigma = 0.5 from "differs" to "undecided". The bootstrap
  and tau* are still reported beside the verdict.
- MSD exponents (Fig. S2): |beta - beta_paper| <= 0.15 (the fluid rule's tolerance), per estimator
  (MSD from t = 0; time-averaged MSD) and length (T = 2 tau is biased by persistence, see the report:
  those rows are marked "biased, not evidence"). The dip at sigma = 1.3 (T = 10 tau, per estimator):
  "agrees" if beta(1.3) is below both neighbours by more than the seed range at sigma = 1.1, "differs"
  if above the lower one by more than that, else "undecided" (fixed on 2026-12-17 in commit 8d8e79e,
  before the sigma = 1.3 run finished).
- production stability (SI): a run at sigma = 1.5 (tau = 1e3; and the tau = 1e4 run continued for the 4R
  statement) complete at the paper's T = 1.8e5 ("differs" if it failed or was configured shorter). A run
  with cells.on_collapse = "extrude" may remove squeezed-out cells and still count as complete; the
  removals are reported beside the verdict (added on 2026-12-18, before the 10 x 10 run finished).
- sqrt(MSD(T)) > 4R at tau = 1e4, sigma = 1.5: at T < 1.8e5 only "agrees" can be decided (MSD grows);
  a run that failed is judged on the frames it wrote.
Only complete runs count; a run that is still going is "partial".
"""

import argparse
import csv
import json
import math
import re
import sys
import tomllib
from dataclasses import dataclass
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[2]
FIG = ROOT / "docs/figures"
OUT = FIG / "verdicts.md"
R = 8.0                      # cell radius of every config the report uses (cells.R)
T_PAPER = 180000.0
BETA_TOL = 0.15
FOUR_R_EXTENSION = "s2_s15_T18e4.analysis.json"   # sigma = 1.5, tau = 1e4 of s2_long continued to T = 1.8e5
S2_PAPER = {0.9: 1.03, 1.1: 1.04, 1.3: 0.86, 1.5: 1.09}   # beta at tau = 1e4 (paper, Fig. S2)


@dataclass(frozen=True)
class Verdict:
    item: str        # the report's section, e.g. "2"
    statement: str   # the paper's claim
    ours: str        # our numbers
    verdict: str     # "agrees" / "differs" / "not run" / "partial"
    source: str      # the file(s) it is computed from


# ---- rules: plain functions of numbers ---------------------------------------------------------

def solid_agrees(dN, psi6, beta, final_msd, radius=R):
    return dN == 0 and psi6 >= 0.9 and beta < 0.3 and math.sqrt(final_msd) < radius


def dn_exponent(t, dn, T):
    """Exponent of a least-squares power law of <dN_i>(t) over the second half of the run (NaN with
    fewer than three positive points there)."""
    t, dn = np.asarray(t, float), np.asarray(dn, float)
    late = (t >= T / 2) & (t > 0) & (dn > 0)
    if late.sum() < 3:
        return float("nan")
    return float(np.polyfit(np.log(t[late]), np.log(dn[late]), 1)[0])


def fluid_agrees(beta, dn_exp):
    return abs(beta - 1) <= BETA_TOL and 0.8 <= dn_exp <= 1.2          # NaN fails


def increasing(values):
    """Strictly increasing (a list of numbers, in the order of the swept key); False if < 2."""
    return len(values) >= 2 and all(b > a for a, b in zip(values, values[1:]))


def beta_agrees(beta, beta_paper):
    return abs(beta - beta_paper) <= BETA_TOL


def word(ok):
    return "agrees" if ok else "differs"


# ---- inputs --------------------------------------------------------------------------------------

def _json(name):
    p = FIG / name
    return json.loads(p.read_text()) if p.exists() else None


def _csv(name):
    p = FIG / name
    return list(csv.DictReader(p.open())) if p.exists() else None


def _spec(path):
    return tomllib.loads((ROOT / path).read_text())


def _spec_T(path):
    """T (time.duration) of a sweep's base table."""
    return float(_spec(path)["base"]["time"]["duration"])


def planned(path):
    """{(tau, sigma): number of seeds} of a tau-sigma sweep spec."""
    sw = _spec(path)["sweep"]
    n = len(sw.get("seeds", [0]))
    return {(float(t), float(g)): n for t in sw["adhesion.tau"] for g in sw["adhesion.sigma"]}


def _d_diff_by_point(rows):
    """{(tau, sigma): {seed: D_diff}} from summary rows (a seed listed twice: its last row)."""
    per = {}
    for r in rows:
        per.setdefault((float(r["adhesion.tau"]), float(r["adhesion.sigma"])), {})[int(r["seed"])] = float(r["D_diff"])
    return per


def seed_means(rows):
    """{(tau, sigma): (mean D_diff over the seeds, number of seeds)} from summary rows."""
    return {k: (float(np.mean(list(v.values()))), len(v)) for k, v in _d_diff_by_point(rows).items()}


def seed_stats_along_tau(rows, sigma, taus):
    """The campaign's Stat (mean, standard error, seeds) of D_diff at each tau of ``taus``, at ``sigma``."""
    from benchmarks.paper.campaign.stats import stat
    per = _d_diff_by_point(rows)
    return [stat(per.get((float(t), float(sigma)), {}).values()) for t in taus]


def tau_verdict(taus, stats, complete_grid, n_planned):
    """The non-monotonicity rule of the module docstring: (verdict, the rule's reason)."""
    from benchmarks.paper.campaign.stats import tau_shape
    n = sum(s.n for s in stats)
    d = tau_shape(taus, stats, n, n_planned)
    if not complete_grid:
        return "partial", d.reading
    return d.verdict, d.reading


# ---- the statements ------------------------------------------------------------------------------

def _state(s):
    return "partial" if not s["complete"] else None


def fig2():
    out = []
    s = _json("paper_solid.analysis.json")
    if s is None:
        out.append(Verdict("2", "solid: no neighbour changes, |ψ6| near 1, bounded MSD", "—", "not run", "paper_solid.analysis.json"))
    else:
        ok = solid_agrees(s["final_mean_dN"], s["final_psi6"], s["fit"]["beta"], s["final_msd"])
        out.append(Verdict("2", "solid: no neighbour changes, |ψ6| near 1, bounded MSD",
                           f"ΔN = {s['final_mean_dN']:.2g}, |ψ6| = {s['final_psi6']:.3f}, β = {s['fit']['beta']:.2f}, "
                           f"√MSD(T) = {math.sqrt(s['final_msd']):.2f} at T = {s['T']:.0f}",
                           _state(s) or word(ok), "paper_solid.analysis.json"))
    f, rows = _json("paper_fluid.analysis.json"), _csv("paper_fluid.series.csv")
    if f is None or rows is None:
        out.append(Verdict("2", "fluid: ⟨ΔN_i⟩ grows linearly, diffusive MSD (β ≈ 1)", "—", "not run", "paper_fluid.analysis.json"))
    else:
        a = dn_exponent([r["t"] for r in rows], [r["mean_dN"] for r in rows], f["T"])
        out.append(Verdict("2", "fluid: ⟨ΔN_i⟩ grows linearly, diffusive MSD (β ≈ 1)",
                           f"β = {f['fit']['beta']:.2f}, ⟨ΔN_i⟩ ∝ t^{a:.2f}, |ψ6| = {f['final_psi6']:.2f} at T = {f['T']:.0f}",
                           _state(f) or word(fluid_agrees(f["fit"]["beta"], a)),
                           "paper_fluid.analysis.json, paper_fluid.series.csv"))
    return out


def _sigma_growth(rows, plan, label, source):
    means = seed_means(rows)
    out = []
    for tau in sorted({t for t, _ in plan}):
        sig = sorted(g for t, g in plan if t == tau)
        got = [g for g in sig if (tau, g) in means]
        if not got:
            continue
        d = [means[(tau, g)][0] for g in got]
        ours = ", ".join(f"σ = {g:g}: {means[(tau, g)][0]:.3g} ({means[(tau, g)][1]}/{plan[(tau, g)]} seeds)"
                         for g in got)
        missing = [g for g in sig if g not in got]
        if missing:
            ours += "; no complete run at σ = " + ", ".join(f"{g:g}" for g in missing)
        verdict = "partial" if missing or len(got) < 2 else word(increasing(d))
        out.append(Verdict("3", f"D_diff grows with σ ({label}, τ = {tau:g})", ours, verdict, source))
    return out


def _true(x):
    return str(x).strip().lower() == "true"


def fig3():
    out = []
    rows = _csv("scan_6x6_summary.csv")
    if rows is not None:
        out += _sigma_growth(rows, planned("configs/reproduce/scan_6x6.toml"), "reduced scan, T = 1e4",
                             "scan_6x6_summary.csv")
    long = _csv("scan_long_6x6_summary.csv")
    plan_long = planned("configs/reproduce/scan_long_6x6.toml")
    if long is not None:
        out += _sigma_growth(long, plan_long, "long scan, T = 1e5", "scan_long_6x6_summary.csv")
    peak = _csv("scan_long_6x6_peak.csv")
    if peak is None:
        out.append(Verdict("3", "D_diff non-monotonic in τ", "—", "not run", "scan_long_6x6_peak.csv"))
    means = seed_means(long or [])
    for p in peak or []:
        sigma = float(p["adhesion.sigma"])
        taus = sorted(t for t, g in plan_long if g == sigma)
        seeds = [means.get((t, sigma), (0, 0))[1] for t in taus]
        complete_grid = all(n == plan_long[(t, sigma)] for t, n in zip(taus, seeds))
        interior, frac = _true(p["interior"]), float(p["p_interior"])
        band = "" if math.isnan(float(p["lo"])) else (f", seed bootstrap 16–84 %: {float(p['lo']):.2g} … "
                                                       f"{float(p['hi']):.2g}, interior in {frac:.0%} of resamples "
                                                       f"(not evidence with two seeds)")
        stats = seed_stats_along_tau(long or [], sigma, taus)
        verdict, reason = tau_verdict(taus, stats, complete_grid, sum(plan_long[(t, sigma)] for t in taus))
        ours = (f"σ = {sigma:g}: D_diff " + ", ".join(f"{s.text()} at τ = {t:g}" for t, s in zip(taus, stats))
                + f"; {reason}; grid maximum at τ = {float(p['x_max']):g}"
                + (f", τ* = {float(p['estimate']):.2g} in ({float(p['bracket_lo']):g}, {float(p['bracket_hi']):g}){band}"
                   if interior else " (an end of the grid)"))
        out.append(Verdict("3", "D_diff non-monotonic in τ (long scan, T = 1e5)", ours, verdict,
                           "scan_long_6x6_summary.csv, scan_long_6x6_peak.csv"))
    return out


def _beta_row(sigma, betas, label, source, biased=False):
    """One S2 row from the betas of the seeds at (sigma, tau = 1e4): judged on their mean; a ``biased``
    estimate (T = 2 tau) keeps its word but is marked as no evidence either way."""
    b = float(np.mean(betas))
    seeds = "" if len(betas) == 1 else " (mean of seeds " + ", ".join(f"{x:.2f}" for x in betas) + ")"
    verdict = word(beta_agrees(b, S2_PAPER[sigma]))
    return Verdict("4", f"β = {S2_PAPER[sigma]} at σ = {sigma:g}, τ = 1e4", f"β = {b:.2f}{seeds} ({label})",
                   f"{verdict} (biased, not evidence)" if biased else verdict, source)


def figS2():
    out = []
    for name, label in (("s2_6x6_summary.csv", "T = 2τ, biased by persistence"), ("s2_long_6x6_summary.csv", "T = 10τ"),
                        ("scan_long_6x6_summary.csv", "T = 10τ")):
        out += [_beta_row(g, list(b.values()), label + ", MSD from t = 0", name, biased=name == "s2_6x6_summary.csv")
                for g, b in sorted(_summary_betas(name).items())]
    for prefix in ("scan_long", "s2_long"):                 # T = 10τ, the time-averaged MSD, per sigma
        out += [_beta_row(g, list(b.values()), "T = 10τ, time-averaged MSD",
                          f"{prefix}_sigma{g:g}_tau1e4_s*_window.analysis.json")
                for g, b in sorted(_window_betas(prefix).items())]
    return out


def _summary_betas(name):
    """{sigma: {seed: beta}} at tau = 1e4 from a sweep summary (finite betas of the sigma of Fig. S2 only)."""
    by = {}
    for r in _csv(name) or []:
        sigma, tau, beta = float(r["adhesion.sigma"]), float(r["adhesion.tau"]), float(r["beta"])
        if tau == 1e4 and sigma in S2_PAPER and math.isfinite(beta):
            by.setdefault(sigma, {})[int(r["seed"])] = beta
    return by


def _window_betas(prefix):
    """{sigma: {seed: beta}} of the complete time-averaged fits ``<prefix>_sigma<s>_tau1e4_s<seed>_window``
    (finite betas of the sigma of Fig. S2 only; seeds in file-name order)."""
    by = {}
    for p in sorted(FIG.glob(f"{prefix}_sigma*_tau1e4_s*_window.analysis.json")):
        m = re.match(rf"{prefix}_sigma([\d.]+)_tau1e4_s(\d+)_window", p.name)
        sigma, seed, w = float(m.group(1)), int(m.group(2)), json.loads(p.read_text())
        if w["complete"] and w["fit"] and sigma in S2_PAPER and math.isfinite(w["fit"]["beta"]):
            by.setdefault(sigma, {})[seed] = w["fit"]["beta"]
    return by


def _s2_betas_long():
    """{estimator: {sigma: {seed: beta}}} at tau = 1e4, T = 10 tau (s2_long and scan_long together, one
    entry per seed; NaN and incomplete runs left out): "MSD from t = 0" from the summaries,
    "time-averaged MSD" from the window analyses (seed from the file name)."""
    got = {"MSD from t = 0": {}, "time-averaged MSD": {}}
    for name in ("s2_long_6x6_summary.csv", "scan_long_6x6_summary.csv"):
        for sigma, b in _summary_betas(name).items():
            got["MSD from t = 0"].setdefault(sigma, {}).update(b)
    for prefix in ("scan_long", "s2_long"):
        for sigma, b in _window_betas(prefix).items():
            got["time-averaged MSD"].setdefault(sigma, {}).update(b)
    return got


def beta_dip_verdict(b11, b13, b15, spread):
    """The paper's dip of beta at sigma = 1.3 (1.04, 0.86, 1.09 at sigma = 1.1, 1.3, 1.5): "agrees" if
    beta(1.3) lies below both neighbours by more than ``spread`` (the range of the seeds' betas at sigma
    = 1.1, the measured error of one tissue's beta), "differs" if it lies above the lower neighbour by
    more than ``spread`` (no dip), else "undecided". Fixed on 2026-12-17 (commit 8d8e79e) before the sigma = 1.3
    run had finished."""
    lower = min(b11, b15)
    if b13 < lower - spread:
        return "agrees"
    return "differs" if b13 > lower + spread else "undecided"


def figS2_dip():
    out = []
    st = "β dips at σ = 1.3 (1.04, 0.86, 1.09 at σ = 1.1, 1.3, 1.5; τ = 1e4)"
    for est, by in _s2_betas_long().items():
        src = ("s2_long_6x6_summary.csv, scan_long_6x6_summary.csv" if est.startswith("MSD")
               else "*_sigma*_tau1e4_s*_window.analysis.json")
        lack = [f"σ = {g:g}" for g in (1.1, 1.3, 1.5) if g not in by]
        if 1.1 in by and len(by[1.1]) < 2:
            lack.append("a second seed at σ = 1.1")
        if lack:
            out.append(Verdict("4", st, f"T = 10τ, {est}: no complete run yet for " + ", ".join(lack), "not run", src))
            continue
        b = {g: float(np.mean(list(by[g].values()))) for g in (1.1, 1.3, 1.5)}
        spread = float(np.ptp(list(by[1.1].values())))
        ours = (f"T = 10τ, {est}: β = {b[1.1]:.2f}, {b[1.3]:.2f}, {b[1.5]:.2f} (seeds: "
                + ", ".join(str(len(by[g])) for g in (1.1, 1.3, 1.5)) + f"); seed range at σ = 1.1: {spread:.2f}")
        out.append(Verdict("4", st, ours, beta_dip_verdict(b[1.1], b[1.3], b[1.5], spread), src))
    return out


def stability_verdict(run_state, complete, T):
    if run_state == "failed":
        return "differs"
    if not complete:
        return "partial"
    return "agrees" if T >= T_PAPER else "differs"          # complete but shorter than the paper's T


def stability():
    out = []
    for name, tau, tissue in (("fluid_s15_6x6.analysis.json", "1e3", "6 × 6, box 75"),
                              ("fluid_s15_6x6_extrude.analysis.json", "1e3", "6 × 6, adaptive boxes, with extrusion, a rule not in the paper's model"),
                              ("paper_fluid_s15.analysis.json", "1e3", "10 × 10, adaptive boxes, with extrusion, a rule not in the paper's model"),
                              (FOUR_R_EXTENSION, "1e4", "6 × 6, box 75, the §4 run continued")):
        s = _json(name)
        st = f"production stability: a full-length run at σ = 1.5, τ = {tau} ({tissue}) stays healthy"
        if s is None:
            out.append(Verdict("5", st, "—", "not run", name))
            continue
        ours = f"{s['run_state']} at T = {s['T']:.0f}"
        if s["fit"]:
            ours += f" (D_diff = {s['D_diff']:.3g}, β = {s['fit']['beta']:.2f}, √MSD(T) = {math.sqrt(s['final_msd']) / R:.1f} R)"
        if s.get("n_extruded"):                  # files of schema 3 (issue 16); older ones have no removals
            times = ", ".join(f"{e['t']:.0f}" for e in s["extrusions"])
            ours += f"; {s['n_extruded']} of {s['n_cells']} cells extruded (t = {times})"
        out.append(Verdict("5", st, ours, stability_verdict(s["run_state"], s["complete"], s["T"]), name))
    return out


def statements():
    out = []
    s = _json("paper_solid.analysis.json")
    if s is not None:
        r = math.sqrt(s["final_msd"])
        out.append(Verdict("7", "solid: √MSD(T) < R", f"{r:.2f} < {R:g} at T = {s['T']:.0f}",
                           _state(s) or word(r < R), "paper_solid.analysis.json"))
    rows = [r for r in _csv("s2_long_6x6_summary.csv") or []
            if float(r["adhesion.sigma"]) == 1.5 and float(r["adhesion.tau"]) == 1e4 and int(r["seed"]) == 0]
    st = "τ = 1e4, σ = 1.5: √MSD(T) > 4R"
    if not rows:
        out.append(Verdict("7", st, "—", "not run", "s2_long_6x6_summary.csv"))
        return out
    T = _spec_T("configs/reproduce/s2_long_6x6.toml")
    r = math.sqrt(4 * float(rows[0]["D_diff"]) * T)
    ours = f"√MSD(T) = {r:.1f} = {r / R:.1f} R at T = {T:.0f} (6 × 6; the paper's T = 1.8e5)"
    ext = _json(FOUR_R_EXTENSION)                # the same run continued to the paper's T (reproduce.sh)
    if ext is None:
        out.append(Verdict("7", st, ours, four_r_verdict(r, T), "s2_long_6x6_summary.csv"))
        return out
    r_ext = math.sqrt(ext["final_msd"])
    ended = ", then the run failed" if ext["run_state"] == "failed" else ""
    out.append(Verdict("7", st, f"√MSD(T) = {r_ext:.1f} = {r_ext / R:.1f} R at T = {ext['T']:.0f}{ended} "
                                f"(the T = 1e5 run continued; {ours})",
                       four_r_extension_verdict(ext["run_state"], r_ext, ext["T"]),
                       f"{FOUR_R_EXTENSION}, s2_long_6x6_summary.csv"))
    return out


def four_r_extension_verdict(run_state, root_msd, T):
    """A run still going (or stopped by a signal) is partial; a failed one is judged on the frames it wrote
    (a displacement reached before a failure was reached), a complete one at its T."""
    if run_state not in ("complete", "failed"):
        return "partial"
    return four_r_verdict(root_msd, T)


def four_r_verdict(root_msd, T):
    """> 4R agrees; below it only at the paper's T differs (MSD still grows at shorter T)."""
    if root_msd > 4 * R:
        return "agrees"
    return "differs" if T >= T_PAPER else "undecided"


def all_verdicts():
    return fig2() + fig3() + figS2() + figS2_dip() + stability() + statements()


def render(verdicts):
    head = ("# Verdicts, computed\n\n`python -m benchmarks.paper.report_verdicts` from the files under docs/figures/ "
            "(rules in its docstring; \"not run\": the inputs are not there yet, \"partial\": the run is not complete). "
            "The reasons for each \"differs\" are in [reproduction.md](../reproduction.md).\n\n"
            "| § | paper | ours | verdict | from |\n|---|---|---|---|---|\n")
    cell = lambda x: x.replace("|", "\\|")                          # |psi6| inside a table cell
    return head + "".join(f"| {v.item} | {cell(v.statement)} | {cell(v.ours)} | **{v.verdict}** | {v.source} |\n"
                          for v in verdicts)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--check", action="store_true", help="exit 1 if docs/figures/verdicts.md is stale")
    a = ap.parse_args(argv)
    text = render(all_verdicts())
    if a.check:
        old = OUT.read_text() if OUT.exists() else ""
        if old != text:
            print(f"{OUT.relative_to(ROOT)} is stale: run python -m benchmarks.paper.report_verdicts", file=sys.stderr)
            return 1
        return 0
    OUT.write_text(text)
    print(text, end="")
    return 0


if __name__ == "__main__":
    sys.exit(main())
