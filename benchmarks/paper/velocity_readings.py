"""§8 of docs/reproduction.md, "which velocity reading": the printed local force ("local") against the
interaction pressure of the paper's cited method ("pressure", MODEL §3), experiment by experiment.

Reads the runs of ``configs/reproduce/velocity/`` (and their "local" counterparts) under
``runs/velocity/`` (see the commands in docs/reproduction.md §8), and writes

- ``docs/figures/velocity_readings.json``: per experiment and reading, the run's state and length,
  D_diff, β, ⟨ΔN_i⟩ and |ψ6| at the last frame, D_diff and β with the tissue's mean displacement removed
  (the "pressure" reading is not momentum-free, docs/model.md), the tissue's mean displacement, and the
  shape index q (mean, median, fraction above 4.5, histogram); for the T1 runs whether the red pair
  lost and the blue pair gained contact, and how the run ended;
- ``docs/figures/velocity_readings.png``: the last frame of each tissue run under both readings with
  the distributions of q;
- ``docs/figures/velocity_t1.png``: the last frame of each T1 run under both readings;

and prints the side-by-side table of the report.

    python -m benchmarks.paper.velocity_readings [--runs runs/velocity] [--out docs/figures]
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

from mpfield import open_trajectory
from mpfield.analysis.report import analyse

TISSUE = [  # (key, label, local run, pressure run)
    ("solid", "solid σ = 0.1, T = 2000", "short_solid_6x6_local", "short_solid_6x6_pressure"),
    ("fluid", "fluid σ = 1.1, T = 2000", "short_fluid_6x6_local", "short_fluid_6x6_pressure"),
    ("s15", "σ = 1.5, T = 2000", "short_s15_6x6_local", "short_s15_6x6_pressure"),
    ("fig2_fluid", "reduced Fig. 2 fluid σ = 1.1, T = 2e4", "fig2_fluid_6x6_local", "fig2_fluid_6x6_pressure"),
]
T1 = [  # (key, label, local run, pressure run, red pair, blue pair)
    ("t1_paper", "T1, paper's protocol (0.4; red +10 → −10, blue +10)", "t1_paper_protocol_4x4_local",
     "t1_paper_protocol_4x4_pressure", (9, 10), (5, 13)),
    ("t1_ours", "T1, ours (1.5; red −3, blue +3)", "t1_small_local", "t1_small_pressure", (9, 10), (5, 13)),
]


def _num(x):
    return None if x is None or not np.isfinite(x) else float(x)


def tissue_row(path: Path) -> dict:
    """The numbers of one tissue run (any state: a failed run is analysed over the frames it wrote)."""
    with open_trajectory(path) as tr:
        if tr.n_frames < 2:
            return {"file": str(path), "state": tr.run_state, "status": tr.status, "T": None}
        a = analyse(tr)
        d = analyse(tr, drift=True, shape=False)
        s = a.summary()
        com = np.asarray(tr.com, dtype=float)
        drift = np.linalg.norm(com[-1].mean(axis=0) - com[0].mean(axis=0))
        q = s["shape_index"] or {}
        return {
            "file": str(path), "state": tr.run_state, "status": tr.status,
            "T": float(a.meta["T"]), "dt": float(tr.attrs.get("dt", np.nan)),
            "D_diff": _num(a.D_diff), "beta": _num(a.fit.beta) if a.fit else None,
            "final_mean_dN": _num(a.mean_dn[-1]), "final_psi6": _num(a.psi6[-1]),
            "D_diff_drift_removed": _num(d.D_diff), "beta_drift_removed": _num(d.fit.beta) if d.fit else None,
            "mean_displacement": float(drift),
            "q_mean": q.get("mean"), "q_median": q.get("median"), "q_fraction_above": q.get("fraction_above"),
            "q_threshold": q.get("threshold"), "q_histogram": q.get("histogram"),
            "q_final_mean": q.get("final_mean"),
        }


def _contact(pairs, pair) -> bool:
    i, j = sorted(pair)
    return bool(np.any((pairs[:, 0] == i) & (pairs[:, 1] == j)))


def t1_row(path: Path, red, blue) -> dict:
    """Whether the T1 happened: the red pair in contact at the first frame and not at the last, the
    blue pair the other way round; and how the run ended."""
    with open_trajectory(path) as tr:
        n = tr.n_frames
        if n == 0:
            return {"file": str(path), "state": tr.run_state, "status": tr.status, "t_last": None,
                    "red_contact_first": None, "red_contact_last": None, "blue_contact_first": None,
                    "blue_contact_last": None, "t1": False}
        p0, _ = tr.neighbours(0)
        p1, _ = tr.neighbours(n - 1)
        row = {"file": str(path), "state": tr.run_state, "status": tr.status, "t_last": float(tr.time[-1]),
               "red_contact_first": _contact(p0, red), "red_contact_last": _contact(p1, red),
               "blue_contact_first": _contact(p0, blue), "blue_contact_last": _contact(p1, blue)}
        row["t1"] = (row["red_contact_first"] and not row["red_contact_last"]
                     and not row["blue_contact_first"] and row["blue_contact_last"])
        return row


def _last_fields(path: Path):
    with open_trajectory(path) as tr:
        k = int(tr.field_frames[-1])
        return tr.fields(k), tr.Lx, tr.Ly, float(tr.time[k])


def figures(runs: Path, out: Path, res: dict) -> None:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rows = [r for r in TISSUE if r[0] in res["tissue"]]
    fig, axes = plt.subplots(len(rows), 3, figsize=(12, 3.8 * len(rows)), squeeze=False)
    for ax_row, (key, label, loc, pre) in zip(axes, rows):
        for ax, name, reading in ((ax_row[0], loc, "local"), (ax_row[1], pre, "pressure")):
            r = res["tissue"][key].get(reading) or {}
            t = _snapshot(ax, runs / f"{name}.h5", r, reading, "T", {})
            if t is not None:
                ax.set_title(f"{label}\n\"{reading}\", t = {t:g} ({r.get('state', '?')})", fontsize=9)
        ax = ax_row[2]
        for reading, colour in (("local", "tab:blue"), ("pressure", "tab:red")):
            r = res["tissue"][key].get(reading)
            if r and r.get("q_histogram"):
                e = np.asarray(r["q_histogram"]["edges"], dtype=float)
                h = np.asarray(r["q_histogram"]["counts"], dtype=float)
                ax.step(0.5 * (e[:-1] + e[1:]), h / max(h.sum(), 1.0), where="mid", color=colour,
                        label=f"{reading}: mean q = {r['q_mean']:.3f}")
        ax.axvline(3.81, color="grey", ls=":", lw=1)
        ax.axvline(4.5, color="grey", ls="--", lw=1)
        ax.set_xlabel("shape index q = P / √A")
        ax.set_ylabel("fraction of cells")
        ax.legend(fontsize=8)
    fig.tight_layout()
    _save(fig, out / "velocity_readings.png")

    fig, axes = plt.subplots(len(T1), 2, figsize=(8, 3.8 * len(T1)), squeeze=False)
    for ax_row, (key, label, loc, pre, red, blue) in zip(axes, T1):
        for ax, name, reading in ((ax_row[0], loc, "local"), (ax_row[1], pre, "pressure")):
            r = res["t1"][key].get(reading) or {}
            t = _snapshot(ax, runs / f"{name}.h5", r, reading, "t_last", {"red": red, "blue": blue})
            if t is not None:
                ax.set_title(f"{label}\n\"{reading}\", t = {t:g}: T1 {'yes' if r.get('t1') else 'no'} "
                             f"({r.get('state', '?')})", fontsize=8)
    fig.tight_layout()
    _save(fig, out / "velocity_t1.png")


def _snapshot(ax, path: Path, row: dict, reading: str, length_key: str, highlight: dict):
    """The last field frame of ``path`` into ``ax`` (its time), or the run's failure as text (None)."""
    from mpfield.plotting.snapshot import draw_tissue, tissue_colours
    if not path.exists() or row.get(length_key) is None:
        ax.set_axis_off()
        if row:
            ax.text(0.5, 0.5, f"\"{reading}\": {row['status'][:70]}...", ha="center", wrap=True, fontsize=8,
                    transform=ax.transAxes)
        return None
    phi, Lx, Ly, t = _last_fields(path)
    draw_tissue(ax, phi, Lx, Ly, colours=tissue_colours(len(phi), **highlight))
    return t


def _save(fig, path: Path) -> None:
    """PNG with a 64-colour palette (the report's figures must stay under 10 MB in all)."""
    import matplotlib.pyplot as plt
    from benchmarks.paper.compact_png import compact_png
    fig.savefig(path, dpi=72)
    plt.close(fig)
    compact_png(str(path), colors=64)


def _f(x, spec=".3g"):
    return "—" if x is None else format(x, spec)


def _runs(section: dict, experiments):
    """(label, reading, result) of every experiment of ``experiments`` (TISSUE or T1) that ``section`` holds,
    "local" before "pressure"."""
    for key, label, *_ in experiments:
        for reading in ("local", "pressure"):
            r = section.get(key, {}).get(reading)
            if r:
                yield label, reading, r


def table(res: dict) -> str:
    lines = ["| experiment | reading | state, T | D_diff | β | ⟨ΔN_i⟩ | \\|ψ6\\| | D_diff, β without the mean drift | mean drift | q mean | q > 4.5 |",
             "|---|---|---|---|---|---|---|---|---|---|---|"]
    for label, reading, r in _runs(res["tissue"], TISSUE):
        if r["T"] is None:
            lines.append(f"| {label} | {reading} | {r['status']} (no measurement frame) |" + " — |" * 8)
            continue
        lines.append(f"| {label} | {reading} | {r['state']}, {r['T']:g} | {_f(r['D_diff'])} | {_f(r['beta'])} | "
                     f"{_f(r['final_mean_dN'])} | {_f(r['final_psi6'])} | {_f(r['D_diff_drift_removed'])}, "
                     f"{_f(r['beta_drift_removed'])} | {_f(r['mean_displacement'])} | {_f(r['q_mean'], '.3f')} | "
                     f"{_f(r['q_fraction_above'], '.2f')} |")
    lines += ["", "| T1 | reading | state, last t | red pair: contact first → last | blue pair: first → last | T1 |",
              "|---|---|---|---|---|---|"]
    for label, reading, r in _runs(res["t1"], T1):
        if r["t_last"] is None:
            lines.append(f"| {label} | {reading} | {r['status']} (no measurement frame) | — | — | no |")
            continue
        lines.append(f"| {label} | {reading} | {r['state']}, {r['t_last']:g} | {r['red_contact_first']} → "
                     f"{r['red_contact_last']} | {r['blue_contact_first']} → {r['blue_contact_last']} | "
                     f"{'yes' if r['t1'] else 'no'} |")
    return "\n".join(lines)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", default="runs/velocity", type=Path)
    ap.add_argument("--out", default="docs/figures", type=Path)
    ap.add_argument("--no-figures", action="store_true")
    args = ap.parse_args(argv)
    res = {"tissue": {}, "t1": {}}
    for key, label, loc, pre in TISSUE:
        for reading, name in (("local", loc), ("pressure", pre)):
            p = args.runs / f"{name}.h5"
            if p.exists():
                res["tissue"].setdefault(key, {"label": label})[reading] = tissue_row(p)
    for key, label, loc, pre, red, blue in T1:
        for reading, name in (("local", loc), ("pressure", pre)):
            p = args.runs / f"{name}.h5"
            if p.exists():
                res["t1"].setdefault(key, {"label": label})[reading] = t1_row(p, red, blue)
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "velocity_readings.json").write_text(json.dumps(res, indent=1) + "\n")
    if not args.no_figures:
        figures(args.runs, args.out, res)
    print(table(res))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
