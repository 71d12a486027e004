#!/usr/bin/env bash
# Regenerate every figure and number of docs/reproduction.md from the shipped configs.
# Long: the full-length runs took 2.0 h (solid) and about 4 h (fluid) on one core each, measured with the fixed
# 40- and 60-site boxes the configs had until 2026-12-17 (boxes now follow the cells: box.size = "auto", the
# default); everything is resumable, so re-running this script after an interruption continues where it
# stopped (--resume). Outputs under runs/ from the fixed-box configs are not continued under these (--resume
# and a sweep re-plan refuse the changed box): move them away first.
#   [JOBS=2] bash benchmarks/paper/reproduce.sh      (JOBS: parallel runs per sweep, from the environment)
set -euo pipefail
cd "$(dirname "$0")/../.."
JOBS=${JOBS:-2}
mkdir -p runs docs/figures
run() { mpfield run "$@" --resume --quiet; }

# Fig. 1 / Movie S1: the T1 protocol
run configs/paper_t1.toml -o runs/paper_t1.h5
run configs/reproduce/t1_paper_protocol_4x4.toml -o runs/t1_paper_protocol_4x4.h5 || [ $? -eq 1 ]   # the paper's protocol: stopped by a health check (§1; its fixed 40-site box is kept)
for fr in 0 7 20; do mpfield plot runs/paper_t1.h5 --frame $fr -o docs/figures/fig1_t1_frame$fr.png; done
python -m benchmarks.paper.compact_png docs/figures/fig1_t1_frame*.png   # palette PNGs: docs/figures stays under 10 MB
mpfield movie runs/paper_t1.h5 -o docs/figures/movie_s1.gif --fps 4 --width 480

# Fig. 2 / Movies S2, S3: solid and fluid at full paper length (3e4 + 1.8e5 time units)
run configs/paper_solid.toml -o runs/paper_solid.h5
run configs/paper_fluid.toml -o runs/paper_fluid.h5
for k in solid fluid; do
  mpfield analyse runs/paper_$k.h5 --json docs/figures/paper_$k.analysis.json --csv docs/figures/paper_$k.series.csv
  mpfield plot runs/paper_$k.h5 -o docs/figures/fig2_$k.png
done
python -m benchmarks.paper.report_fluid > /dev/null        # the fluid block of docs/reproduction.md §2
# the README's Fig. 2 pair: solid above fluid
python - <<'PY'
import matplotlib; matplotlib.use("Agg"); import matplotlib.pyplot as plt, numpy as np
from PIL import Image                     # matplotlib's own dependency: a 256-colour PNG, a third of the bytes
a, b = (plt.imread(f"docs/figures/fig2_{k}.png") for k in ("solid", "fluid"))
h = min(a.shape[0], b.shape[0]); w = min(a.shape[1], b.shape[1])
rgb = (np.clip(np.vstack([a[:h, :w], b[:h, :w]])[..., :3], 0, 1) * 255 + 0.5).astype(np.uint8)
Image.fromarray(rgb).quantize(colors=256, method=Image.Quantize.MEDIANCUT, dither=Image.Dither.NONE).save(
    "docs/figures/fig2_pair.png", optimize=True)
PY
# Movies S2 (solid) and S3 (fluid): every 3rd frame (a frame per 3000 time units), 480 px, H.264
mpfield movie runs/paper_solid.h5 -o docs/figures/movie_s2.mp4 --every 3 --width 480 --fps 8
mpfield movie runs/paper_fluid.h5 -o docs/figures/movie_s3.mp4 --every 3 --width 480 --fps 8

# Fig. 2 reduced (6 x 6 cells, T = 2e4; first run on 2026-12-13, commit bb002a9, before the full-length runs had finished)
run configs/reproduce/eq_6x6.toml -o runs/eq_6x6.h5
for k in solid fluid; do
  run configs/reproduce/fig2_${k}_6x6.toml -o runs/fig2_${k}_6x6.h5
  mpfield analyse runs/fig2_${k}_6x6.h5 --json docs/figures/fig2_${k}_6x6.analysis.json
  mpfield plot runs/fig2_${k}_6x6.h5 -o docs/figures/fig2_${k}_6x6.png
done

# Fig. 3 / Fig. S1: reduced tau-sigma scan (6 x 6 cells, T = 10 x max tau)
mpfield sweep plan configs/reproduce/scan_6x6.toml -d runs/scan_6x6
mpfield sweep run runs/scan_6x6 --executor local --jobs "$JOBS" || [ $? -eq 1 ]   # 1: points failed (see the report)
mpfield sweep analyse runs/scan_6x6
mpfield plot runs/scan_6x6 --kind heatmap -o docs/figures/fig3_heatmaps.png
mpfield plot runs/scan_6x6 --kind lines -o docs/figures/figS1_lines.png
cp runs/scan_6x6/summary.csv docs/figures/scan_6x6_summary.csv
cp runs/scan_6x6/summary_mean.csv docs/figures/scan_6x6_summary_mean.csv

# Fig. S2: MSD exponents at tau = 1e4 (reduced: 6 x 6 cells, T = 2e4)
mpfield sweep plan configs/reproduce/s2_6x6.toml -d runs/s2_6x6
mpfield sweep run runs/s2_6x6 --executor local --jobs "$JOBS" || [ $? -eq 1 ]   # 1: points failed (see the report)
mpfield sweep analyse runs/s2_6x6
mpfield plot runs/s2_6x6 --kind msd --at adhesion.tau=1e4 -o docs/figures/figS2_msd.png
cp runs/s2_6x6/summary.csv docs/figures/s2_6x6_summary.csv

# Fig. 3 / S1 / S2 at T = 1e5 (tau up to 1e4): about 15 one-core hours with the earlier fixed 60/75-site boxes, resumed across interruptions
mpfield sweep plan configs/reproduce/scan_long_6x6.toml -d runs/scan_long_6x6
mpfield sweep run runs/scan_long_6x6 --only adhesion.sigma=1.1 --only seed=0 --jobs "$JOBS" || [ $? -eq 1 ]   # tau* first
for k in scan_long s2_long; do
  mpfield sweep plan configs/reproduce/${k}_6x6.toml -d runs/${k}_6x6
  mpfield sweep run runs/${k}_6x6 --executor local --jobs "$JOBS" || [ $? -eq 1 ]   # 1: some points failed (reported); anything else stops
  mpfield sweep analyse runs/${k}_6x6
  cp runs/${k}_6x6/summary.csv docs/figures/${k}_6x6_summary.csv
done
# tau* of D_diff per sigma (exits 2 while fewer than three tau have complete runs: then no peak file yet)
rc=0; mpfield sweep analyse runs/scan_long_6x6 --peak adhesion.tau > runs/scan_long_6x6/peak.txt || rc=$?
case $rc in
  0) cp runs/scan_long_6x6/peak.txt docs/figures/scan_long_6x6_peak.txt
     cp runs/scan_long_6x6/peak.csv docs/figures/scan_long_6x6_peak.csv ;;
  2) ;;                                   # not three tau with complete runs yet: no peak
  *) exit $rc ;;
esac
mpfield plot runs/scan_long_6x6 --kind heatmap -o docs/figures/fig3_heatmaps_long.png
mpfield plot runs/scan_long_6x6 --kind lines -o docs/figures/figS1_lines_long.png
mpfield plot runs/s2_long_6x6 --kind msd --at adhesion.tau=1e4 -o docs/figures/figS2_msd_long.png
# Fig. S2 at sigma = 1.1, tau = 1e4, T = 10 tau: the time-averaged MSD's exponent, per seed
for s in 0 1; do
  for W in runs/scan_long_6x6/runs/sigma1.1_tau10000.0_s${s}-*/out.h5; do
    if [ -f "$W" ]; then mpfield analyse "$W" --window --json docs/figures/scan_long_sigma1.1_tau1e4_s${s}_window.analysis.json; fi
  done
  for W in runs/scan_long_6x6/runs/sigma1.1_tau1000.0_s${s}-*/out.h5; do     # and at tau = 1e3 (§3's table)
    if [ -f "$W" ]; then mpfield analyse "$W" --window --json docs/figures/scan_long_sigma1.1_tau1e3_s${s}_window.analysis.json; fi
  done
done
# ... and at the other sigma of Fig. S2 (s2_long_6x6.toml, seed 0)
for g in 0.9 1.3 1.5; do
  for W in runs/s2_long_6x6/runs/sigma${g}_tau10000.0_s0-*/out.h5; do
    if [ -f "$W" ]; then mpfield analyse "$W" --window --json docs/figures/s2_long_sigma${g}_tau1e4_s0_window.analysis.json; fi
  done
done

# every long run's own analysis (kept: the trajectories are not committed; ids are those the plans give)
for id in sigma0.5_tau100.0_s0-df3ee3d4 sigma0.5_tau100.0_s1-4d5d5e43 sigma1.1_tau100.0_s0-a3a78a06 sigma1.1_tau100.0_s1-12955f5c sigma0.5_tau1000.0_s0-17d7abbf sigma0.5_tau1000.0_s1-7fa11401 sigma1.1_tau1000.0_s0-fec737ef sigma1.1_tau1000.0_s1-3ba51178 sigma0.5_tau10000.0_s0-33ad4922 sigma0.5_tau10000.0_s1-18ac781c sigma1.1_tau10000.0_s0-5dd79bad sigma1.1_tau10000.0_s1-2d7643d2; do
  mpfield analyse runs/scan_long_6x6/runs/$id/out.h5 --json docs/figures/scan_long_$id.analysis.json
done
for id in sigma0.9_tau10000.0_s0-bff8454d sigma1.3_tau10000.0_s0-0d97a773 sigma1.5_tau10000.0_s0-d0bf4e34; do
  mpfield analyse runs/s2_long_6x6/runs/$id/out.h5 --json docs/figures/s2_long_$id.analysis.json
done
# Fig. S2's sigma = 1.3 alone (2026-12-17, when the other sigma's trajectories were gone) and its MSD series
mpfield analyse runs/s2_long_6x6/runs/sigma1.3_tau10000.0_s0-0d97a773/out.h5 --csv docs/figures/s2_long_sigma1.3_tau10000.0_s0-0d97a773.series.csv
mpfield plot runs/s2_long_6x6 --kind msd --at adhesion.tau=1e4 --at adhesion.sigma=1.3 -o docs/figures/figS2_msd_long_sigma1.3.png

# Section 7, 4R at the paper's T: the sigma = 1.5, tau = 1e4 point continued from T = 1e5 to 1.8e5 (a copy,
# resumed with the longer duration, the one change a resume accepts; about 1 h on one core, measured with a fixed 75-site box)
for S15 in runs/s2_long_6x6/runs/sigma1.5_tau10000.0_s0-*; do
  [ -f runs/s2_s15_T18e4.h5 ] || { cp "$S15/out.h5" runs/s2_s15_T18e4.h5; cp "$S15/out.ckpt.h5" runs/s2_s15_T18e4.ckpt.h5; }
  mpfield run "$S15/config.toml" --set time.duration=180000 -o runs/s2_s15_T18e4.h5 --resume || [ $? -eq 1 ]   # 1: failed (here a cell vanished at t = 1.23e5, §5): analysed below
  mpfield analyse runs/s2_s15_T18e4.h5 --json docs/figures/s2_s15_T18e4.analysis.json
done

# SI: adhesion forms (constant omega, relaxed 4 x 4 tissue)
python -m benchmarks.paper.adhesion_forms --json docs/figures/adhesion_forms.json
# SI: production stability, sigma = 1.5, tau = 1e3 at full length: 6 x 6 (about 2.6 h on one core at 113 steps/s, measured with fixed 75-site boxes)
run configs/reproduce/fluid_s15_6x6.toml -o runs/fluid_s15_6x6.h5 || [ $? -eq 1 ]   # 1: failed (a health check: here a cell vanished): analysed and judged below
mpfield analyse runs/fluid_s15_6x6.h5 --json docs/figures/fluid_s15_6x6.analysis.json
mpfield plot runs/fluid_s15_6x6.h5 -o docs/figures/fluid_s15_6x6.png
python -m benchmarks.paper.compact_png docs/figures/fluid_s15_6x6.png
python -m benchmarks.paper.s15_collapse -o docs/figures/fluid_s15_6x6_collapse.png > docs/figures/fluid_s15_6x6_collapse.txt || true   # how it stopped (t = 118469 here: a strip cell dissolves); 1 if it did not fail
python -u -m benchmarks.paper.s15_mechanism -o docs/figures/fluid_s15_6x6_mechanism.png > docs/figures/fluid_s15_6x6_mechanism.txt || true   # what drives it: replays with omega frozen, dt/2, pins (about 30 min)
# the same with extrusion (a squeezed-out cell is removed and the run goes on; section 5)
run configs/reproduce/fluid_s15_6x6.toml --set cells.on_collapse=extrude -o runs/fluid_s15_6x6_extrude.h5
mpfield analyse runs/fluid_s15_6x6_extrude.h5 --json docs/figures/fluid_s15_6x6_extrude.analysis.json
mpfield plot runs/fluid_s15_6x6_extrude.h5 -o docs/figures/fluid_s15_6x6_extrude.png
python -m benchmarks.paper.compact_png docs/figures/fluid_s15_6x6_extrude.png
# and on the paper's 10 x 10 tissue (the config extrudes; 2 h 3 min on two threads, AMD EPYC, 2026-12-18)
run configs/paper_fluid_s15.toml -o runs/paper_fluid_s15.h5
mpfield analyse runs/paper_fluid_s15.h5 --json docs/figures/paper_fluid_s15.analysis.json
mpfield plot runs/paper_fluid_s15.h5 -o docs/figures/paper_fluid_s15.png
python -m benchmarks.paper.compact_png docs/figures/paper_fluid_s15.png

# Sensitivity to the open choices (reduced runs)
F=$(ls -d runs/scan_6x6/runs/sigma1.1_tau1000.0_s0-*)/config.toml
run configs/reproduce/fig2_solid_6x6.toml --set model.velocity=cell --set time.duration=10000 -o runs/sens_solid_cell.h5
run "$F" --set model.kappa=0.75 -o runs/sens_fluid_kappa075.h5   # (with a fixed 48-site box it leaked at t = 1921; the committed run had box 60)
run "$F" --set model.velocity=cell -o runs/sens_fluid_cell.h5 || true   # fails: see docs/reproduction.md
python -m benchmarks.paper.sensitivity > docs/figures/sensitivity.txt

# Which velocity reading (§8): "local" against celadro's "pressure" (MODEL §3); the pressure runs that
# blow up (a time-step instability, docs/model.md) exit 1 and are tabulated as failed
for k in solid fluid s15; do
  for v in local pressure; do
    run configs/reproduce/velocity/short_${k}_6x6_${v}.toml -o runs/velocity/short_${k}_6x6_${v}.h5 || [ $? -eq 1 ]
  done
done
run configs/reproduce/fig2_fluid_6x6.toml -o runs/velocity/fig2_fluid_6x6_local.h5
run configs/reproduce/velocity/fig2_fluid_6x6_pressure.toml -o runs/velocity/fig2_fluid_6x6_pressure.h5 || [ $? -eq 1 ]
run configs/reproduce/t1_paper_protocol_4x4.toml --set box.size=auto -o runs/velocity/t1_paper_protocol_4x4_local.h5 || [ $? -eq 1 ]
run configs/reproduce/velocity/t1_paper_protocol_4x4_pressure.toml -o runs/velocity/t1_paper_protocol_4x4_pressure.h5 || [ $? -eq 1 ]
run configs/t1_small.toml -o runs/velocity/t1_small_local.h5
run configs/reproduce/velocity/t1_small_pressure.toml -o runs/velocity/t1_small_pressure.h5
python -m benchmarks.paper.velocity_readings --out docs/figures > docs/figures/velocity_readings.txt   # also docs/figures/velocity_readings.json, docs/figures/velocity_readings.png, docs/figures/velocity_t1.png

# The verdicts, computed from the outputs above (docs/figures/verdicts.md; rules in the script)
python -m benchmarks.paper.report_verdicts > /dev/null
