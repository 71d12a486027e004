#!/usr/bin/env bash
# The README's figure gallery, docs/figures/gallery_*.png: the quickstart snapshot, three frames of the
# 4 x 4 T1 demonstration, the extrusion demo before and after its removal (the three shipped demo
# configs, about 2 min on one core), and the heat maps and lines of the reduced 6 x 6 scan drawn from
# its committed means (docs/figures/scan_6x6_summary_mean.csv; the runs themselves are reproduce.sh's).
# The report's Fig. 3 / S1 figures (fig3_heatmaps*.png, figS1_lines*.png) are redrawn the same way from
# the committed tables (the long scan's means from its summary.csv, as mpfield sweep analyse makes them).
# Run from anywhere; writes runs/gallery/ (ignored) and docs/figures/{gallery_*,fig3_*,figS1_*}.png.
set -eu
cd "$(dirname "$0")/../.."
G=runs/gallery
mkdir -p "$G/scan_6x6"
for c in quickstart t1_small extrusion_demo; do
  mpfield run configs/$c.toml -o "$G/$c.h5" --resume --quiet
done
mpfield plot "$G/quickstart.h5" --labels -o docs/figures/gallery_quickstart.png
for fr in 0 7 20; do      # t = 0, 140 (the blue pair has just met), 400
  mpfield plot "$G/t1_small.h5" --frame $fr --labels -o docs/figures/gallery_t1_frame$fr.png
done
mpfield plot "$G/extrusion_demo.h5" --frame 10 --labels -o docs/figures/gallery_extrusion_before.png   # t = 100
mpfield plot "$G/extrusion_demo.h5" --labels -o docs/figures/gallery_extrusion_after.png              # t = 1000
mpfield plot "$G/extrusion_demo.h5" --kind energy -o docs/figures/gallery_extrusion_energy.png
cp docs/figures/scan_6x6_summary_mean.csv "$G/scan_6x6/summary_mean.csv"
mpfield plot "$G/scan_6x6" --kind heatmap -o docs/figures/gallery_heatmaps.png
mpfield plot "$G/scan_6x6" --kind lines -o docs/figures/gallery_lines.png
cp docs/figures/gallery_heatmaps.png docs/figures/fig3_heatmaps.png
cp docs/figures/gallery_lines.png docs/figures/figS1_lines.png
mkdir -p "$G/scan_long_6x6"
python - "$G/scan_long_6x6" <<'PY'
import csv, math, sys
import numpy as np
d = sys.argv[1]
rows = list(csv.DictReader(open("docs/figures/scan_long_6x6_summary.csv")))
metrics = [m for m in ("D_diff", "beta", "dN_final", "psi6_final", "shape_index", "shape_frac_above",
                       "n_extruded") if m in rows[0]]
groups = {}
for r in rows:
    groups.setdefault((r["adhesion.tau"], r["adhesion.sigma"]), []).append(r)
with open(f"{d}/summary_mean.csv", "w", newline="") as fh:
    w = csv.writer(fh)
    w.writerow(["adhesion.tau", "adhesion.sigma", "n_seeds", *[x for m in metrics for x in (m, m + "_sem")]])
    for (tau, sigma), g in groups.items():
        out = [tau, sigma, len(g)]
        for m in metrics:
            x = np.array([float(r[m]) for r in g])
            sem = float(np.std(x, ddof=1) / math.sqrt(len(x))) if len(x) > 1 else math.nan
            out += [repr(float(np.mean(x))), repr(sem)]
        w.writerow(out)
PY
cp docs/figures/scan_long_6x6_peak.csv "$G/scan_long_6x6/peak.csv"
mpfield plot "$G/scan_long_6x6" --kind heatmap -o docs/figures/fig3_heatmaps_long.png
mpfield plot "$G/scan_long_6x6" --kind lines -o docs/figures/figS1_lines_long.png
python -m benchmarks.paper.compact_png docs/figures/gallery_*.png docs/figures/fig3_heatmaps*.png docs/figures/figS1_lines*.png
