#!/usr/bin/env bash
# The README's figure gallery, docs/figures/gallery_*.png: the quickstart snapshot, three frames of the
# 4 x 4 T1 demonstration, the extrusion demo before and after its removal (the three shipped demo
# configs, about 2 min on one core), and the heat maps and lines of the reduced 6 x 6 scan drawn from
# its committed means (docs/figures/scan_6x6_summary_mean.csv; the runs themselves are reproduce.sh's).
# Run from anywhere; writes runs/gallery/ (ignored) and docs/figures/gallery_*.png.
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
python -m benchmarks.paper.compact_png docs/figures/gallery_*.png
