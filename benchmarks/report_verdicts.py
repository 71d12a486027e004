"""The verdicts of docs/reproduction.md, computed from the committed outputs under docs/figures/.

    python benchmarks/report_verdicts.py [--check]

writes docs/figures/verdicts.md: one row per checked statement of the paper with our number, the
paper's, the rule that decides and the verdict. A statement whose inputs are not there yet (a run
still queued) is "not run", never guessed. `--check` writes nothing and exits 1 if the committed
file differs from what the inputs give (tests/test_report_verdicts.py runs this).

The rules (one place; tolerances chosen before looking at the numbers they judge):
- solid (Fig. 2): no neighbour change, |psi6| >= 0.9, bounded MSD (beta < 0.3), sqrt(MSD(T)) < R.
- fluid (Fig. 2): |beta - 1| <= 0.15 and <dN_i>(t) ~ t^a over the second half with 0.8 <= a <= 1.2.
- D_diff grows with sigma: the seed mean of D_diff strictly increases with sigma at every tau.
- non-monotonic in tau: `mpfield sweep analyse --peak` finds an interior maximum for some sigma.
- MSD exponents (Fig. S2): |beta - beta_paper| <= 0.15 (the fluid rule's tolerance).
- production stability (SI): the sigma = 1.5, tau = 1e3 run is complete at the paper's T = 1.8e5.
- sqrt(MSD(T)) > 4R at tau = 1e4, sigma = 1.5.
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

ROOT = Path(__file__).resolve().parents[1]
FIG = ROOT / "docs/figures"
OUT = FIG / "verdicts.md"
R = 8.0                      # cell radius of every config the report uses (cells.R)
T_PAPER = 180000.0
BETA_TOL = 0.15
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


def _spec_T(path):
    """T (time.duration) of a sweep's base table."""
    return float(tomllib.loads((ROOT / path).read_text())["base"]["time"]["duration"])


def seed_means(rows, extra=()):
    """{(tau, sigma): mean D_diff over seeds} from summary rows plus extra (tau, sigma, seed, D) rows
    (the retried points); a retried seed replaces nothing, since failed runs have no summary row."""
    per = {}
    for r in rows:
        per.setdefault((float(r["adhesion.tau"]), float(r["adhesion.sigma"])), {})[int(r["seed"])] = float(r["D_diff"])
    for tau, sigma, seed, d in extra:
        per.setdefault((tau, sigma), {})[seed] = d
    return {k: float(np.mean(list(v.values()))) for k, v in per.items()}


def _retries():
    out = []
    for p in sorted(FIG.glob("retry_sigma*_tau*_s*_box*.analysis.json")):
        m = re.match(r"retry_sigma([\d.]+)_tau([\d.e+]+)_s(\d+)_box\d+", p.name)
        s = json.loads(p.read_text())
        if m and s["complete"]:
            out.append((float(m.group(2)), float(m.group(1)), int(m.group(3)), s["D_diff"]))
    return out


# ---- the statements ------------------------------------------------------------------------------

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
                           word(ok) if s["complete"] else "partial", "paper_solid.analysis.json"))
    f, rows = _json("paper_fluid.analysis.json"), _csv("paper_fluid.series.csv")
    if f is None or rows is None:
        out.append(Verdict("2", "fluid: ⟨ΔN_i⟩ grows linearly, diffusive MSD (β ≈ 1)", "—", "not run", "paper_fluid.analysis.json"))
    else:
        a = dn_exponent([r["t"] for r in rows], [r["mean_dN"] for r in rows], f["T"])
        out.append(Verdict("2", "fluid: ⟨ΔN_i⟩ grows linearly, diffusive MSD (β ≈ 1)",
                           f"β = {f['fit']['beta']:.2f}, ⟨ΔN_i⟩ ∝ t^{a:.2f}, |ψ6| = {f['final_psi6']:.2f} at T = {f['T']:.0f}",
                           word(fluid_agrees(f["fit"]["beta"], a)) if f["complete"] else "partial",
                           "paper_fluid.analysis.json, paper_fluid.series.csv"))
    return out


def _sigma_growth(means, label, source):
    out = []
    for tau in sorted({t for t, _ in means}):
        sig = sorted(s for t, s in means if t == tau)
        d = [means[(tau, s)] for s in sig]
        if len(sig) < 2:
            continue
        out.append(Verdict("3", f"D_diff grows with σ ({label}, τ = {tau:g})",
                           ", ".join(f"σ = {s:g}: {v:.3g}" for s, v in zip(sig, d)), word(increasing(d)), source))
    return out


def fig3():
    out = []
    rows = _csv("scan_6x6_summary.csv")
    if rows is not None:
        out += _sigma_growth(seed_means(rows, _retries()), "reduced scan, T = 1e4",
                             "scan_6x6_summary.csv, retry_*.analysis.json")
    long = _csv("scan_long_6x6_summary.csv")
    if long is not None:
        out += _sigma_growth(seed_means(long), "long scan, T = 1e5", "scan_long_6x6_summary.csv")
    peak = _csv("scan_long_6x6_peak.csv")
    if peak is None:
        out.append(Verdict("3", "D_diff non-monotonic in τ", "—", "not run", "scan_long_6x6_peak.csv"))
    for p in peak or []:
        band = "" if p["lo"] == "nan" else f", seed bootstrap 16–84 %: {float(p['lo']):.2g} … {float(p['hi']):.2g} (interior in {float(p['p_interior']):.0%})"
        ours = (f"σ = {float(p['adhesion.sigma']):g}: grid maximum at τ = {float(p['x_max']):g}"
                + (f", τ* = {float(p['estimate']):.2g} in ({float(p['bracket_lo']):g}, {float(p['bracket_hi']):g}){band}; {p['n_runs']} runs"
                   if p["interior"] == "true" else " (an end of the grid)"))
        out.append(Verdict("3", "D_diff non-monotonic in τ (long scan, T = 1e5)", ours,
                           word(p["interior"] == "true"), "scan_long_6x6_peak.csv"))
    return out


def figS2():
    out = []
    for name, label in (("s2_6x6_summary.csv", "T = 2τ"), ("s2_long_6x6_summary.csv", "T = 10τ"),
                        ("scan_long_6x6_summary.csv", "T = 10τ")):
        for r in _csv(name) or []:
            sigma, tau = float(r["adhesion.sigma"]), float(r["adhesion.tau"])
            if tau != 1e4 or sigma not in S2_PAPER or int(r["seed"]) != 0:
                continue
            b = float(r["beta"])
            out.append(Verdict("4", f"β = {S2_PAPER[sigma]} at σ = {sigma:g}, τ = 1e4",
                               f"β = {b:.2f} ({label}, MSD from t = 0)", word(beta_agrees(b, S2_PAPER[sigma])), name))
    w = _json("scan_long_sigma1.1_tau1e4_window.analysis.json")
    if w is not None:
        b = w["fit"]["beta"]
        out.append(Verdict("4", f"β = {S2_PAPER[1.1]} at σ = 1.1, τ = 1e4",
                           f"β = {b:.2f} ± {w['fit']['beta_stderr_boot']:.2f} (T = 10τ, time-averaged MSD)",
                           word(beta_agrees(b, S2_PAPER[1.1])), "scan_long_sigma1.1_tau1e4_window.analysis.json"))
    return out


def stability():
    s = _json("fluid_s15_6x6.analysis.json")
    st = "production stability: one full-length run at σ = 1.5, τ = 1e3 with the regularised adhesion"
    if s is None:
        return [Verdict("5", st, "—", "not run", "fluid_s15_6x6.analysis.json")]
    full = s["complete"] and s["T"] >= T_PAPER
    return [Verdict("5", st, f"6 × 6, box 75: {s['run_state']} at T = {s['T']:.0f} (D_diff = {s['D_diff']:.3g}, β = {s['fit']['beta']:.2f})",
                    "agrees" if full else ("differs" if s["run_state"] == "failed" else "partial"),
                    "fluid_s15_6x6.analysis.json")]


def statements():
    out = []
    s = _json("paper_solid.analysis.json")
    if s is not None:
        r = math.sqrt(s["final_msd"])
        out.append(Verdict("7", "solid: √MSD(T) < R", f"{r:.2f} < {R:g} at T = {s['T']:.0f}", word(r < R), "paper_solid.analysis.json"))
    rows = [r for r in _csv("s2_long_6x6_summary.csv") or [] if float(r["adhesion.sigma"]) == 1.5 and float(r["adhesion.tau"]) == 1e4]
    st = "τ = 1e4, σ = 1.5: √MSD(T) > 4R"
    if not rows:
        out.append(Verdict("7", st, "—", "not run", "s2_long_6x6_summary.csv"))
    else:
        T = _spec_T("configs/reproduce/s2_long_6x6.toml")
        r = math.sqrt(4 * float(rows[0]["D_diff"]) * T)
        out.append(Verdict("7", st, f"√MSD(T) = {r:.1f} = {r / R:.1f} R at T = {T:.0f} (6 × 6; the paper's T = 1.8e5)",
                           word(r > 4 * R), "s2_long_6x6_summary.csv"))
    return out


def all_verdicts():
    return fig2() + fig3() + figS2() + stability() + statements()


def render(verdicts):
    head = ("# Verdicts, computed\n\n`python benchmarks/report_verdicts.py` from the files under docs/figures/ "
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
            print(f"{OUT.relative_to(ROOT)} is stale: run python benchmarks/report_verdicts.py", file=sys.stderr)
            return 1
        return 0
    OUT.write_text(text)
    print(text, end="")
    return 0


if __name__ == "__main__":
    sys.exit(main())
