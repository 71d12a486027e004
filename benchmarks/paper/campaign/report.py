"""records -> every table, figure and verdict of the campaign (no trajectory read).

Writes, into the campaign's ``out`` directory: ``report.md`` (progress, every run, every point's seed
mean and standard error, the verdicts with their numbers), ``report.json`` (the same numbers), and, once
there are records to draw, ``fig3_heatmaps.png`` (Fig. 3 style: the measured points over τ × σ),
``figS1_lines.png`` (Fig. S1 style: D_diff and ⟨ΔN_i⟩ against τ, error bars = seed standard errors),
``boundary_sigma.png`` (neighbour-change rate and |ψ6| against σ at τ = 1e3) and ``figS2_msd.png`` (the
seed-mean MSD at τ = 1e4 per σ); and the blocks of docs/reproduction.md between
``<!-- campaign:NAME -->`` and ``<!-- /campaign:NAME -->`` (:data:`BLOCKS`).

Every PNG carries the SHA-256 of the numbers it draws in its ``mpfield-data-sha256`` text chunk, so
``check`` can tell a stale figure without comparing pixels (which depend on the matplotlib version).
"""

from __future__ import annotations

import hashlib
import json
import math
import re
import struct
from pathlib import Path

from . import Campaign
from . import stats as st
from .records import load_all
from .runs import points, relpath

R = 8.0                  # cells.R of the campaign's base config
SIGMA_TAU = 1.1          # the sigma of the tau curve
TAU_SIGMA = 1000.0       # the tau of the sigma curve (the boundary)
TAU_S2 = 10000.0         # Fig. S2
METRICS = ("D_diff", "beta", "dN_final", "dN_rate", "psi6_final", "shape_index", "n_extruded", "root_msd_R")
FIGURES = ("fig3_heatmaps.png", "figS1_lines.png", "boundary_sigma.png", "figS2_msd.png")
BLOCKS = ("status", "fig3", "s2", "statements")
DATA_KEY = "mpfield-data-sha256"


def _row(r: dict) -> dict:
    s = r["summary"]
    q = (s.get("shape_index") or {}).get("mean")
    msd = s.get("final_msd")
    return {"sigma": r["sigma"], "tau": r["tau"], "seed": r["seed"], "D_diff": s["D_diff"], "beta": s["beta"],
            "dN_final": s["dN_final"], "dN_rate": s["dN_rate"], "psi6_final": s["psi6_final"], "shape_index": q,
            "n_extruded": float(s["n_extruded"]), "root_msd_R": math.sqrt(msd) / R if msd is not None else None}


def _f(x, fmt=".3g"):
    return "—" if x is None or (isinstance(x, float) and math.isnan(x)) else format(x, fmt)


# ---- the numbers ---------------------------------------------------------------------------------
def _key(sigma, tau, seed) -> tuple[float, float, int]:
    return (float(sigma), float(tau), int(seed))


def planned_records(c: Campaign, recs: list[dict], planned=None) -> tuple[dict, list[str]]:
    """({(sigma, tau, seed): record} of the planned runs, one record each, and the ids of the records left
    out: no spec plans their run, or another record of the same run is used — the one whose id is the
    planned run's id, else the first by id). ``planned``: the (part, point) list of :func:`points`, if
    the caller has it (the specs are then not read again)."""
    ids = {}
    for _, p in (points(c) if planned is None else planned):
        v = dict(p.values)
        ids[_key(v["adhesion.sigma"], v["adhesion.tau"], p.seed)] = p.id
    used = {}
    for r in sorted(recs, key=lambda r: r["id"]):
        k = _key(r["sigma"], r["tau"], r["seed"])
        if k in ids and (k not in used or (r["id"] == ids[k] and used[k]["id"] != ids[k])):
            used[k] = r
    kept = {id(r) for r in used.values()}
    return used, sorted(r["id"] for r in recs if id(r) not in kept)


def compute(c: Campaign, recs: list[dict], planned=None) -> dict:
    """Everything the outputs show, as plain numbers and strings (report.json); ``planned`` as in
    :func:`planned_records`."""
    from benchmarks.paper.report_verdicts import BETA_TOL, S2_PAPER
    planned = list(points(c)) if planned is None else planned
    plan_keys = {}
    for part, p in planned:
        v = dict(p.values)
        plan_keys.setdefault((float(v["adhesion.sigma"]), float(v["adhesion.tau"])), []).append((part.tier, p.seed))
    key = _key
    plan_all = {}
    for part, p in planned:
        v = dict(p.values)
        plan_all[key(v["adhesion.sigma"], v["adhesion.tau"], p.seed)] = part.tier
    # the statistics are over the planned runs only, one record each; the other records are listed
    used, stray = planned_records(c, recs, planned)
    recs = [used[k] for k in sorted(used)]
    rec_keys = {k: r["id"] for k, r in used.items()}
    by = st.seed_stats([_row(r) for r in recs], METRICS)
    progress = {tier: {"planned": sum(t == tier for t in plan_all.values()),
                       "recorded": sum(t == tier and k in rec_keys for k, t in plan_all.items())} for tier in c.tiers}

    def n_planned(keys):
        return sum(len(plan_keys.get(k, ())) for k in keys)

    def n_recorded(keys):
        ks = set(keys)
        return sum(1 for k in plan_all if k[:2] in ks and k in rec_keys)

    verdicts = {}
    # non-monotonicity in tau at sigma = 1.1, for D_diff and <dN_i>
    taus = sorted(t for g, t in plan_keys if g == SIGMA_TAU)
    keys = [(SIGMA_TAU, t) for t in taus]
    for metric, label in (("D_diff", "D_diff"), ("dN_final", "final ⟨ΔN_i⟩")):
        sts = [by[k][metric] if k in by else st.stat([]) for k in keys]
        d = st.tau_shape(taus, sts, n_recorded(keys), n_planned(keys))
        verdicts[f"tau_{metric}"] = {
            "statement": f"{label} non-monotonic in τ at σ = {SIGMA_TAU:g} (maximum at an intermediate τ)",
            "verdict": d.verdict, "provisional": d.provisional, "reading": d.reading,
            "points": [{"tau": t, "mean": s.mean, "sem": s.sem, "n": s.n} for t, s in zip(taus, sts)]}
    # sigma growth and the solid/fluid boundary at tau = 1e3
    sigmas = sorted(g for g, t in plan_keys if t == TAU_SIGMA)
    keys = [(g, TAU_SIGMA) for g in sigmas]
    core_sig = [g for g in sigmas if any(tier == "core" for tier, _ in plan_keys[(g, TAU_SIGMA)])]
    ckeys = [(g, TAU_SIGMA) for g in core_sig]
    phases = [st.phase(by[k]["dN_rate"].mean, by[k]["psi6_final"].mean) if k in by else "—" for k in ckeys]
    d = st.boundary(core_sig, phases, n_recorded(ckeys), n_planned(ckeys))
    verdicts["boundary"] = {
        "statement": f"the solid/fluid boundary along σ at τ = {TAU_SIGMA:g} (neighbour-change rate, |ψ6|)",
        "verdict": d.verdict, "provisional": d.provisional, "reading": d.reading,
        "points": [{"sigma": g, "phase": p, "dN_rate": by[k]["dN_rate"].mean if k in by else None,
                    "psi6": by[k]["psi6_final"].mean if k in by else None, "n": n_recorded([k])}
                   for g, p, k in zip(core_sig, phases, ckeys)]}
    for tau, sig in ((TAU_SIGMA, sigmas), (TAU_S2, sorted(g for g, t in plan_keys if t == TAU_S2))):
        ks = [(g, tau) for g in sig]
        sts = [by[k]["D_diff"] if k in by else st.stat([]) for k in ks]
        d = st.sigma_growth(sig, sts, n_recorded(ks), n_planned(ks))
        verdicts[f"sigma_growth_{tau:g}"] = {
            "statement": f"D_diff grows with σ at τ = {tau:g} (the largest σ above the smallest by more than twice "
                         f"the combined standard error, no σ below a smaller one by more)",
            "verdict": d.verdict, "provisional": d.provisional, "reading": d.reading,
            "points": [{"sigma": g, "mean": by[k]["D_diff"].mean if k in by else None,
                        "sem": by[k]["D_diff"].sem if k in by else None, "n": by[k]["D_diff"].n if k in by else 0}
                       for g, k in zip(sig, ks)]}
    # Fig. S2 exponents and the 4R statement at tau = 1e4
    s2 = []
    for g in sorted(g for g, t in plan_keys if t == TAU_S2):
        k = (g, TAU_S2)
        b = by[k]["beta"] if k in by else st.stat([])
        paper = S2_PAPER.get(g)
        d = st.Decision(st.UNDECIDED, "undecided: no β in the paper") if paper is None else \
            st.against(b, centre=paper, tol=BETA_TOL)
        s2.append({"sigma": g, "beta": b.mean, "sem": b.sem, "n": b.n, "n_planned": len(plan_keys[k]),
                   "paper": paper, "verdict": d.verdict, "reading": d.reading,
                   "provisional": d.verdict != st.UNDECIDED and b.n < len(plan_keys[k])})
    verdicts["s2"] = {"statement": f"MSD exponent β at τ = 1e4 against the paper's Fig. S2 (|β − β_paper| ≤ {BETA_TOL}; "
                                   f"outside by more than twice the standard error: differs)",
                      "points": s2}
    k = (1.5, TAU_S2)
    r4 = by[k]["root_msd_R"] if k in by else st.stat([])
    npl = len(plan_keys.get(k, ()))
    if r4.n == 0:
        v4, reading = st.UNDECIDED, f"undecided: {st.runs_recorded(n_recorded([k]), npl)}"
    else:
        d = st.against(r4, above=4.0, fmt=".2f")
        v4 = d.verdict
        reading = (("undecided: " if v4 == st.UNDECIDED else "") + f"√MSD(T)/R = {d.reading.removeprefix('undecided: ')}"
                   f" at T = 1.8e5 ({st.runs_recorded(n_recorded([k]), npl)})")
    verdicts["four_r"] = {"statement": "τ = 1e4, σ = 1.5: cells move more than two diameters, √MSD(T) > 4R "
                                       "(by more than twice the standard error)",
                          "verdict": v4, "provisional": r4.n < npl and v4 != st.UNDECIDED, "reading": reading}
    pts = [{"sigma": g, "tau": t, **{m: {"mean": s.mean, "sem": s.sem, "n": s.n} for m, s in ms.items()},
            "phase": st.phase(ms["dN_rate"].mean, ms["psi6_final"].mean)} for (g, t), ms in by.items()]
    return {"progress": progress, "stray_records": stray, "points": pts, "verdicts": verdicts,
            "runs": [{**_row(r), "id": r["id"], "part": r["part"], "tier": r["tier"],
                      "beta_stderr_lsq": r["summary"]["beta_stderr_lsq"], "steps_per_second": r["timing"]["steps_per_second"],
                      "wall_seconds": r["timing"]["wall_seconds"], "complete_timing": r["timing"].get("complete_timing", True),
                      "timed_steps": r["timing"].get("steps"), "n_steps": r["timing"].get("n_steps"),
                      "cpu": r["stack"].get("cpu_model"),
                      "commits": r["timing"]["git_commits"], "dirty": bool(r["timing"].get("git_dirty")),
                      "mpfield": r["stack"].get("mpfield_version"),
                      "digest": r["last_frame"]["sha256"], "frame_spacing": r["summary"]["frame_spacing"]}
                     for r in recs]}


# ---- text ----------------------------------------------------------------------------------------
def _progress_line(res: dict) -> str:
    p = res["progress"]
    return "; ".join(f"{tier} tier: {st.runs_recorded(v['recorded'], v['planned'])}" for tier, v in p.items())


def _verdict_line(v: dict) -> str:
    prov = " (provisional: runs missing)" if v.get("provisional") else ""
    reading = v["reading"].removeprefix(f"{v['verdict']}: ")
    return f"{v['statement']}: **{v['verdict']}**{prov} — {reading}"


def _prov(p: dict) -> str:
    return " (provisional: seeds missing)" if p.get("provisional") else ""


def _wall(r: dict) -> str:
    """A run's wall time [h]; a lower bound, with the steps it covers, when its timing is partial."""
    if not r["wall_seconds"]:
        return "—"
    h = _f(r["wall_seconds"] / 3600, ".2f")
    if r.get("complete_timing", True):
        return h
    if r["timed_steps"] > r["n_steps"]:          # segments missing, and steps after a checkpoint run twice
        return f"≥ {h} (partial: {r['timed_steps']:,} steps timed for {r['n_steps']:,}, some twice)".replace(",", " ")
    return f"≥ {h} (partial: {r['timed_steps']:,} of {r['n_steps']:,} steps)".replace(",", " ")


def _tau_table(v: dict, label: str) -> str:
    lines = [f"| τ | {label}: seed mean | standard error | seeds |", "|---|---|---|---|"]
    lines += [f"| {p['tau']:g} | {_f(p['mean'])} | {_f(p['sem'])} | {p['n']} |" for p in v["points"]]
    return "\n".join(lines)


def render_md(res: dict, figs: list[str]) -> str:
    from .stats import __doc__ as rules
    out = ["# The paper-scale campaign (issue 23)", "",
           "Written by `python -m benchmarks.paper.campaign report` from the committed records in "
           "[`records/`](records/) alone; do not edit (docs/campaign/README.md says how the records are made).", "",
           f"**Progress:** {_progress_line(res)}.", ""]
    if res["stray_records"]:
        out += [f"Records left out of every table and figure (no spec plans their run, or another record of the "
                f"same run is used): {', '.join(res['stray_records'])}.", ""]
    out += ["## Verdicts", ""]
    vs = res["verdicts"]
    for key in ("tau_D_diff", "tau_dN_final"):
        out += [f"- {_verdict_line(vs[key])}", "", _tau_table(vs[key], "D_diff" if key == "tau_D_diff" else "⟨ΔN_i⟩"), ""]
    b = vs["boundary"]
    out += [f"- {_verdict_line(b)}", "", "| σ | neighbour-change rate ⟨ΔN_i⟩/T | final \\|ψ6\\| | phase | seeds |",
            "|---|---|---|---|---|"]
    out += [f"| {p['sigma']:g} | {_f(p['dN_rate'])} | {_f(p['psi6'])} | {p['phase']} | {p['n']} |" for p in b["points"]]
    out += [""]
    for key in sorted(k for k in vs if k.startswith("sigma_growth")):
        v = vs[key]
        pts = ", ".join(f"σ = {p['sigma']:g}: {_f(p['mean'])} ± {_f(p['sem'])} ({p['n']})" for p in v["points"])
        out += [f"- {_verdict_line(v)}; {pts}", ""]
    s2 = vs["s2"]
    out += [f"- {s2['statement']}:", "", "| σ | β (seed mean; MSD from t = 0) | standard error | seeds | β (paper) | verdict |",
            "|---|---|---|---|---|---|"]
    out += [f"| {p['sigma']:g} | {_f(p['beta'], '.3f')} | {_f(p['sem'], '.3f')} | {p['n']} of {p['n_planned']} | "
            f"{_f(p['paper'])} | **{p['verdict']}**{_prov(p)} |" for p in s2["points"]]
    out += ["", f"- {_verdict_line(vs['four_r'])}", ""]
    out += ["## Every point (seed mean ± standard error)", "",
            "| σ | τ | seeds | D_diff | β | final ⟨ΔN_i⟩ | ⟨ΔN_i⟩/T | final \\|ψ6\\| | shape index q | removals per run | "
            "√MSD(T)/R | phase |", "|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for p in res["points"]:
        m = lambda k, fmt=".3g": (f"{_f(p[k]['mean'], fmt)}" + ("" if p[k]["n"] < 2 else f" ± {_f(p[k]['sem'], fmt)}"))  # noqa: E731
        out.append(f"| {p['sigma']:g} | {p['tau']:g} | {p['D_diff']['n']} | {m('D_diff')} | {m('beta')} | {m('dN_final')} | "
                   f"{m('dN_rate')} | {m('psi6_final')} | {m('shape_index')} | {m('n_extruded', '.2g')} | "
                   f"{m('root_msd_R')} | {p['phase']} |")
    out += ["", "## Every run", "",
            "| σ | τ | seed | D_diff | β ± s.e. (least squares) | final ⟨ΔN_i⟩ | \\|ψ6\\| | q | removals | frames apart | "
            "steps/s | wall [h] | CPU | mpfield, commits | last frame sha256 |",
            "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in res["runs"]:
        out.append(f"| {r['sigma']:g} | {r['tau']:g} | {r['seed']} | {_f(r['D_diff'])} | {_f(r['beta'], '.3f')} ± "
                   f"{_f(r['beta_stderr_lsq'], '.3f')} | {_f(r['dN_final'])} | {_f(r['psi6_final'])} | {_f(r['shape_index'])} | "
                   f"{r['n_extruded']:g} | {_f(r['frame_spacing'], 'g')} | {_f(r['steps_per_second'], '.0f')} | {_wall(r)} | "
                   f"{r['cpu']} | {r['mpfield']}, {' '.join(x[:7] for x in r['commits']) or 'unknown'}{' (with uncommitted changes)' if r['dirty'] else ''} | `{r['digest'][:16]}` |")
    out += ["", "## Figures", ""]
    out += [f"![{f}]({f})" for f in figs] or ["No record yet: no figure."]
    out += ["", "## The rules", "", "From `benchmarks/paper/campaign/stats.py` (fixed before the runs):", "",
            "\n".join(rules.strip().splitlines()[2:]), ""]
    return "\n".join(out)


def blocks(res: dict, figs: list[str]) -> dict:
    """The marked blocks of docs/reproduction.md."""
    vs = res["verdicts"]
    link = "[`campaign/report.md`](campaign/report.md)"
    status = (f"**At the paper's scale** (the campaign of issue 23: 10 × 10 cells, T = 1.8e5, three seeds per point (one at σ = 0.9, 1.3, τ = 1e4), "
              f"frames 1000 apart, a collapsing cell extruded (`cells.on_collapse = \"extrude\"`, not in the paper; "
              f"removals counted per run); {link}): {_progress_line(res)}. Items 3, 4 and 7 stand at paper scale once their "
              f"verdicts below are decided; until then they rest on the reduced 6 × 6 cross-checks.")
    decided = [f"{v['statement']}: **{v['verdict']}**" + (" (provisional: runs missing)" if v.get("provisional") else "")
               for v in vs.values() if isinstance(v, dict) and v.get("verdict") not in (None, "undecided")]
    decided += [f"MSD exponent β (MSD from t = 0) at τ = 1e4, σ = {p['sigma']:g} against the paper's Fig. S2 "
                f"({_f(p['paper'])}): **{p['verdict']}** ({_f(p['beta'], '.3f')} ± {_f(p['sem'], '.3f')}, {p['n']} of "
                f"{p['n_planned']} seeds{'; provisional: seeds missing' if p['provisional'] else ''})"
                for p in vs["s2"]["points"] if p["verdict"] != "undecided"]
    if decided:
        status += " Decided at paper scale so far: " + "; ".join(decided) + "."
    fig3 = [f"### At the paper's scale: the campaign (10 × 10, T = 1.8e5, three seeds)", "",
            f"Generated from the committed records by `python -m benchmarks.paper.campaign report` ({link}; the "
            "configs in `configs/campaign/`, how to run and record in [campaign/README.md](campaign/README.md)). "
            f"{_progress_line(res)}.", ""]
    for key in ("tau_D_diff", "tau_dN_final"):
        fig3 += [f"- {_verdict_line(vs[key])}", "", _tau_table(vs[key], "D_diff" if key == "tau_D_diff" else "⟨ΔN_i⟩"), ""]
    fig3 += [f"- {_verdict_line(vs['boundary'])}", f"- {_verdict_line(vs['sigma_growth_1000'])}", ""]
    fig3 += [f"![{f}](campaign/{f})" for f in figs if f != "figS2_msd.png"] or ["(No record yet: no figure.)"]
    s2 = ["### At the paper's scale: the campaign (τ = 1e4, T = 1.8e5)", "",
          "| σ | β (MSD from t = 0; seed mean ± s.e.) | seeds | β (paper) | verdict |", "|---|---|---|---|---|"]
    s2 += [f"| {p['sigma']:g} | {_f(p['beta'], '.3f')} ± {_f(p['sem'], '.3f')} | {p['n']} of {p['n_planned']} | "
           f"{_f(p['paper'])} | **{p['verdict']}**{_prov(p)} |" for p in vs["s2"]["points"]]
    s2 += ["", "![Fig. S2 at paper scale](campaign/figS2_msd.png)" if "figS2_msd.png" in figs else "(No record at τ = 1e4 yet: no figure.)"]
    statements = [f"| (campaign, {link}) {vs['four_r']['statement']} | {vs['four_r']['reading']} | "
                  f"**{vs['four_r']['verdict']}**{' (provisional)' if vs['four_r']['provisional'] else ''} |",
                  f"| (campaign) {vs['sigma_growth_1000']['statement']} | {vs['sigma_growth_1000']['reading']} | "
                  f"**{vs['sigma_growth_1000']['verdict']}**{' (provisional)' if vs['sigma_growth_1000']['provisional'] else ''} |"]
    return {"status": status, "fig3": "\n".join(fig3), "s2": "\n".join(s2), "statements": "\n".join(statements)}


def fill(doc: str, parts: dict) -> str:
    """``doc`` with each ``<!-- campaign:NAME -->`` … ``<!-- /campaign:NAME -->`` block replaced (KeyError
    naming a block whose markers are missing)."""
    for name, body in parts.items():
        start, end = f"<!-- campaign:{name} -->\n", f"<!-- /campaign:{name} -->"
        pat = re.compile(re.escape(start) + r"(?:.*?\n)?" + re.escape(end), re.S)
        if not pat.search(doc):
            raise KeyError(f"docs/reproduction.md has no {start.strip()} … {end} block")
        doc = pat.sub(lambda m: start + body + "\n" + end, doc, count=1)
    return doc


# ---- figures -------------------------------------------------------------------------------------
def figure_data(res: dict, recs: list[dict]) -> dict:
    """{figure name: the numbers it draws} for the figures that have anything to draw."""
    pts = res["points"]
    out = {}
    if pts:
        out["fig3_heatmaps.png"] = [{"sigma": p["sigma"], "tau": p["tau"], **{m: p[m]["mean"] for m in
                                     ("D_diff", "dN_final", "psi6_final", "n_extruded")}} for p in pts]
    curves = {}
    for p in pts:
        curves.setdefault(p["sigma"], []).append(p)
    lines = {f"{g:g}": [[p["tau"], p["D_diff"]["mean"], p["D_diff"]["sem"], p["dN_final"]["mean"], p["dN_final"]["sem"]]
                        for p in sorted(ps, key=lambda p: p["tau"])] for g, ps in sorted(curves.items()) if len(ps) >= 2}
    if lines:
        out["figS1_lines.png"] = lines
    bpts = sorted((p for p in pts if p["tau"] == TAU_SIGMA), key=lambda p: p["sigma"])
    if len(bpts) >= 2:
        out["boundary_sigma.png"] = {"rate": st.RATE, "psi6": st.PSI6,      # the dashed thresholds are drawn too
                                     "points": [[p["sigma"], p["dN_rate"]["mean"], p["dN_rate"]["sem"],
                                                 p["psi6_final"]["mean"], p["psi6_final"]["sem"]] for p in bpts]}
    msd = {}
    for r in recs:
        if r["tau"] == TAU_S2:
            msd.setdefault(f"{r['sigma']:g}", []).append(r)
    if msd:
        s2 = {}
        for g, rs in sorted(msd.items(), key=lambda kv: float(kv[0])):
            t = rs[0]["curves"]["t"]
            same = [r for r in rs if r["curves"]["t"] == t]
            mean = [None if any(r["curves"]["msd"][i] is None for r in same)
                    else sum(r["curves"]["msd"][i] for r in same) / len(same) for i in range(len(t))]
            beta = [r["summary"]["beta"] for r in same if r["summary"]["beta"] is not None]
            s2[g] = {"t": t, "msd": mean, "n": len(same), "beta": sum(beta) / len(beta) if beta else None}
        out["figS2_msd.png"] = s2
    return out


def _no_nan(x):
    """NaN -> None, recursively (report.json is strict JSON)."""
    if isinstance(x, float) and not math.isfinite(x):
        return None
    if isinstance(x, dict):
        return {k: _no_nan(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_no_nan(v) for v in x]
    return x


FIGURE_STYLE = 3          # raise when the drawing changes, so that report --check finds the old PNGs stale


def data_sha(data) -> str:
    """The hash a PNG carries: of its numbers and of :data:`FIGURE_STYLE`."""
    return hashlib.sha256(json.dumps([FIGURE_STYLE, _no_nan(data)], sort_keys=True).encode()).hexdigest()


def _short(v, metric: str) -> str:
    """A heat-map cell's label: 7.1e-6 (D_diff), 0.80 (|ψ6|), 1234, 181, 25.4, 0.333 (counts, seed means of counts)."""
    if v is None or (isinstance(v, float) and math.isnan(v)):
        return "—"
    if metric == "D_diff" and v != 0:
        m, e = f"{v:.1e}".split("e")
        return f"{m}e{int(e)}"
    if metric == "psi6_final":
        return f"{v + 0.0:.2f}".replace("-0.00", "0.00")
    return f"{v:.0f}" if abs(v) >= 100 else f"{v:.3g}"


def _draw_heatmaps(fig, data, LogNorm) -> None:
    """Fig. 3 style: one panel per metric on the grid of the measured τ (columns) and σ (rows), each
    measured point a coloured cell labelled with its seed mean; a measured point without a value (None,
    NaN, D_diff <= 0 on the log scale) hatched and labelled; the points not run left plain grey."""
    import numpy as np
    from matplotlib.patches import Rectangle
    taus = sorted({p["tau"] for p in data})
    sigmas = sorted({p["sigma"] for p in data})
    panels = (("D_diff", "D_diff", "viridis"), ("dN_final", "final ⟨ΔN_i⟩", "viridis"),
              ("psi6_final", "final |ψ6|", "viridis"), ("n_extruded", "removals per run", "Reds"))
    axes = fig.subplots(1, len(panels))
    for ax, (m, label, cmap) in zip(axes, panels):
        grid = np.full((len(sigmas), len(taus)), np.nan)
        for p in data:
            v = p[m]
            if v is not None and not (m == "D_diff" and v <= 0):
                grid[sigmas.index(p["sigma"]), taus.index(p["tau"])] = v
        finite = grid[np.isfinite(grid)]
        kw = {}
        if m == "D_diff" and finite.size:
            kw["norm"] = LogNorm(vmin=finite.min(), vmax=max(finite.max(), finite.min() * 1.0001))
        elif m == "n_extruded":            # counts from 0: no removal reads as the lightest colour
            kw.update(vmin=0, vmax=max(1.0, float(finite.max()) if finite.size else 1.0))
        im = ax.imshow(np.ma.masked_invalid(grid), origin="lower", aspect="auto", cmap=cmap, **kw)
        for p in data:
            i, j = sigmas.index(p["sigma"]), taus.index(p["tau"])
            v = grid[i, j]
            if not np.isfinite(v):              # measured, no value to colour
                ax.add_patch(Rectangle((j - 0.5, i - 0.5), 1, 1, fill=False, hatch="//", ec="0.55", lw=0))
            dark = np.isfinite(v) and sum(im.cmap(im.norm(v))[:3]) <= 1.6
            ax.text(j, i, _short(p[m], m), ha="center", va="center", fontsize=8, color="w" if dark else "k")
        ax.set_xticks(range(len(taus)), [f"{t:g}" for t in taus])
        ax.set_yticks(range(len(sigmas)), [f"{g:g}" for g in sigmas])
        ax.set_xlabel("τ")
        ax.set_ylabel("σ")
        ax.set_title(label)
        ax.set_facecolor("0.93")          # the points not run
        if finite.size:
            fig.colorbar(im, ax=ax)
    fig.suptitle("campaign, 10 × 10 cells, T = 1.8e5: seed means of the measured points "
                 "(grey: not run; hatched: run, no value)")


def draw(name: str, data, path: Path) -> None:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.colors import LogNorm
    if name == "fig3_heatmaps.png":
        fig = plt.figure(figsize=(16, 4.2))
        _draw_heatmaps(fig, data, LogNorm)
    elif name == "figS1_lines.png":
        fig, axes = plt.subplots(1, 2, figsize=(10, 4))
        for g, rows in data.items():
            t = [r[0] for r in rows]
            axes[0].errorbar(t, [r[1] for r in rows], yerr=[0 if r[2] is None or math.isnan(r[2]) else r[2] for r in rows],
                             marker="o", capsize=3, label=f"σ = {g}")
            axes[1].errorbar(t, [r[3] for r in rows], yerr=[0 if r[4] is None or math.isnan(r[4]) else r[4] for r in rows],
                             marker="o", capsize=3, label=f"σ = {g}")
        for ax, label in zip(axes, ("D_diff", "final ⟨ΔN_i⟩")):
            ax.set_xscale("log")
            ax.set_xlabel("τ")
            ax.set_ylabel(label)
            ax.legend()
        axes[0].set_yscale("log")
        fig.suptitle("campaign: seed mean ± standard error")
    elif name == "boundary_sigma.png":
        fig, axes = plt.subplots(1, 2, figsize=(10, 4))
        rows = data["points"]
        s = [r[0] for r in rows]
        for ax, i, label in ((axes[0], 1, "⟨ΔN_i⟩(T) / T [per cell per unit time]"), (axes[1], 3, "final |ψ6|")):
            ax.errorbar(s, [r[i] for r in rows], yerr=[0 if r[i + 1] is None or math.isnan(r[i + 1]) else r[i + 1] for r in rows],
                        marker="o", capsize=3)
            ax.set_xlabel("σ")
            ax.set_ylabel(label)
        axes[0].axhline(data["rate"], ls="--", c="grey")
        axes[1].axhline(data["psi6"], ls="--", c="grey")
        fig.suptitle(f"campaign, τ = {TAU_SIGMA:g}: the solid/fluid thresholds dashed")
    elif name == "figS2_msd.png":
        fig, ax = plt.subplots(figsize=(6, 4.5))
        for g, d in data.items():
            pts = [(t, m) for t, m in zip(d["t"], d["msd"]) if t and m]
            ax.loglog([p[0] for p in pts], [p[1] for p in pts], label=f"σ = {g} ({d['n']} seed{'' if d['n'] == 1 else 's'}, β = {_f(d['beta'], '.2f')})")
        ax.set_xlabel("t")
        ax.set_ylabel("MSD (seed mean)")
        ax.legend()
        ax.set_title(f"campaign, τ = {TAU_S2:g}")
    else:
        raise KeyError(name)
    fig.tight_layout()
    fig.savefig(path, dpi=90, metadata={DATA_KEY: data_sha(data)})
    plt.close(fig)


def png_text(path: Path) -> dict:
    """The tEXt chunks of a PNG (key -> value), read without an image library."""
    out = {}
    b = Path(path).read_bytes()
    i = 8
    while i + 8 <= len(b):
        n, kind = struct.unpack(">I4s", b[i:i + 8])
        if kind == b"tEXt":
            k, _, v = b[i + 8:i + 8 + n].partition(b"\0")
            out[k.decode("latin-1")] = v.decode("latin-1")
        i += 12 + n
    return out


# ---- the command ---------------------------------------------------------------------------------
def outputs(c: Campaign):
    """(text files {path: content}, figure data {path: data}) the records give."""
    recs = load_all(c.records)
    planned = points(c)                          # the specs, read once
    res = compute(c, recs, planned)
    used, _ = planned_records(c, recs, planned)
    figdata = figure_data(res, [used[k] for k in sorted(used)])
    figs = [f for f in FIGURES if f in figdata]
    texts = {c.out / "report.md": render_md(res, figs),
             c.out / "report.json": json.dumps(_no_nan(res), indent=1, ensure_ascii=False, allow_nan=False) + "\n"}
    if c.doc is not None:
        texts[c.doc] = fill(c.doc.read_text(), blocks(res, figs))
    return texts, {c.out / f: d for f, d in figdata.items()}


def stale(c: Campaign) -> list[str]:
    """What ``report`` would change: files whose text differs, figures missing, stale or left over."""
    texts, figs = outputs(c)
    bad = [relpath(p) for p, t in texts.items() if not p.exists() or p.read_text() != t]
    for p, d in figs.items():
        if not p.exists() or png_text(p).get(DATA_KEY) != data_sha(d):
            bad.append(relpath(p))
    bad += [relpath(c.out / f) for f in FIGURES if (c.out / f).exists() and c.out / f not in figs]
    return bad


def write(c: Campaign) -> list[Path]:
    texts, figs = outputs(c)
    c.out.mkdir(parents=True, exist_ok=True)
    for p, t in texts.items():
        if not p.exists() or p.read_text() != t:
            p.write_text(t)
    for p, d in figs.items():
        if not p.exists() or png_text(p).get(DATA_KEY) != data_sha(d):
            draw(p.name, d, p)
    for f in FIGURES:
        if (c.out / f).exists() and c.out / f not in figs:
            (c.out / f).unlink()
    return [*texts, *figs]
