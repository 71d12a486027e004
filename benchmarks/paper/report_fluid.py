"""Rewrite the full-length fluid block of docs/reproduction.md (between the fluid-full markers)
from docs/figures/paper_fluid.analysis.json and the time series docs/figures/paper_fluid.series.csv;
run by benchmarks/paper/reproduce.sh after `mpfield analyse runs/paper_fluid.h5 --json ... --csv ...`.
Works on a partial (running) file too.

The verdict is computed, not written: "agrees" needs a diffusive MSD (|beta - 1| <= 0.15) and
<dN_i>(t) growing linearly (exponent of a least-squares power law over the second half of the run
within 0.8 .. 1.2; with fewer than three frames of neighbour changes there it is NaN and fails)."""

import csv
import json
import re
import sys
from pathlib import Path

from benchmarks.paper.report_verdicts import dn_exponent, fluid_agrees   # the rule lives in one place

R = "docs/reproduction.md"
s = json.load(open("docs/figures/paper_fluid.analysis.json"))
f = s["fit"]
T = s["T"]
done = s["complete"]
rows = list(csv.DictReader(open("docs/figures/paper_fluid.series.csv")))
dn_exp = dn_exponent([float(r["t"]) for r in rows], [float(r["mean_dN"]) for r in rows], T)
verdict = "**agrees**" if fluid_agrees(f["beta"], dn_exp) else "**differs**"
RULE = ("the verdict is computed by the rule of `benchmarks/paper/report_verdicts.py`: agrees if |β − 1| ≤ 0.15 and the "
        "exponent of ⟨ΔN_i⟩(t) over the second half of the run is within 0.8 … 1.2")
state = "complete" if done else f"still running when this block was written: analysed to t = {T:.0f} of 180000 (the file is read while it is written; `mpfield run configs/paper_fluid.toml -o runs/paper_fluid.h5 --resume` continues it)"
block = f"""<!-- fluid-full -->
*Fluid*: `mpfield run configs/paper_fluid.toml` (box 60; 1.05e6 steps at 69–72 steps/s on one thread and 107 on two, about 4.1 h of one core, resumed from its checkpoints between commits 68f0f2a and c973c4d, 2026-12-13):
{state}. `mpfield analyse runs/paper_fluid.h5 --json docs/figures/paper_fluid.analysis.json --csv docs/figures/paper_fluid.series.csv` and `mpfield plot runs/paper_fluid.h5 -o docs/figures/fig2_fluid.png` (JSON: [`figures/paper_fluid.analysis.json`](figures/paper_fluid.analysis.json), time series: [`figures/paper_fluid.series.csv`](figures/paper_fluid.series.csv)):

| | T analysed | D_diff | β (least-squares s.e.; bootstrap) | final ⟨ΔN_i⟩ | final \\|ψ6\\| | √MSD(T) |
|---|---|---|---|---|---|---|
| fluid σ = 1.1, full config | {T:.0f} | {s['D_diff']:.3g} | {f['beta']:.2f} ± {f['beta_stderr_lsq']:.2f}; {f['beta_stderr_boot']:.2f} | {s['final_mean_dN']:.1f} | {s['final_psi6']:.3f} | {s['final_msd']**0.5:.1f} ({s['final_msd']**0.5/8:.1f} R) |

![fluid, full config](figures/fig2_fluid.png)

Verdict{'' if done else ' (so far)'} ({RULE}): {verdict} — ⟨ΔN_i⟩ grows as t^{dn_exp:.2f} over the second half of the run (linear: exponent 1),
the MSD exponent is β = {f['beta']:.2f} (diffusive: 1), the hexatic order is lost (|ψ6| = {s['final_psi6']:.2f}); as in the reduced run some cells are stretched into strips (negative junction tension
where ω has drifted beyond ≈ 4; a few at T, most cells compact), which the paper's snapshots do not show. Movie S3{'' if done else ' (to t = %.0f)' % T}:
[`figures/movie_s3.mp4`](figures/movie_s3.mp4) (`mpfield movie runs/paper_fluid.h5 -o docs/figures/movie_s3.mp4 --every 3 --width 480 --fps 8`).
<!-- /fluid-full -->"""
doc = open(R).read()
if "FLUID_FULL" in doc:
    doc = doc.replace("FLUID_FULL", block)
else:
    doc = re.sub(r"<!-- fluid-full -->.*?<!-- /fluid-full -->", lambda m: block, doc, flags=re.S)
open(R, "w").write(doc)
print(block)
