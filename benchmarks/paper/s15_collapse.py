"""How the full-length sigma = 1.5 run (configs/reproduce/fluid_s15_6x6.toml) stops: replay, bitwise,
the steps from its previous checkpoint to the failed health check and draw the vanishing cell
(docs/reproduction.md §5). Run by benchmarks/paper/reproduce.sh after that run has failed:

    python -m benchmarks.paper.s15_collapse [--out runs/fluid_s15_6x6.h5] [-o docs/figures/fluid_s15_6x6_collapse.png]

Prints the failure it reproduces (it must be the stored status message, word for word), the cell's area,
phi range and junction omegas at the panel times and the phi range over every replayed step; exits 1 if the run did not fail, or the replay does not fail the same way."""

import argparse
import re
import sys

import numpy as np

from mpfield.errors import SimulationError
from mpfield.io.checkpoint import previous_path, read_checkpoint
from mpfield.io.trajectory import open_trajectory
from mpfield.engine.simulation import Simulation


def failed_run(out):
    """(status, config, failed step, its t, cell, previous checkpoint) of a run stopped by a cell health
    check, or None (with the reason on stderr) if ``out`` is not such a run. Also used by s15_mechanism.py."""
    with open_trajectory(out) as tr:
        status, cfg = tr.status, tr.config
    m = re.search(r"step (\d+) \(t = ([\d.e+-]+)\): cell (\d+)", status or "")
    if not (status or "").startswith("failed") or m is None:
        print(f"{out}: not a failed run with a cell health check ({status!r})", file=sys.stderr)
        return None
    return status, cfg, int(m.group(1)), float(m.group(2)), int(m.group(3)), read_checkpoint(previous_path(out))


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default="runs/fluid_s15_6x6.h5")
    ap.add_argument("-o", "--figure", default="docs/figures/fluid_s15_6x6_collapse.png")
    ap.add_argument("--panels", type=int, default=5)
    a = ap.parse_args(argv)
    run = failed_run(a.out)
    if run is None:
        return 1
    status, cfg, fail_step, _, cell, ck = run
    sim = Simulation.from_state(cfg, ck.state)
    start = sim.step_index
    marks = np.linspace(start, fail_step - 1, a.panels).round().astype(int)
    print(f"replaying steps {start} .. {fail_step} (t = {sim.t:.1f} ..) for cell {cell}")
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    Lx, Ly, R2 = cfg.domain.Lx, cfg.domain.Ly, np.pi * cfg.cells.R ** 2
    fig, axes = plt.subplots(1, a.panels, figsize=(3.0 * a.panels, 3.0))
    lo, hi = np.inf, -np.inf                        # phi range over every replayed step, all cells

    def track(_):
        nonlocal lo, hi
        phi = sim.state()["phi"]
        lo, hi = min(lo, phi.min()), max(hi, phi.max())

    for ax, k in zip(axes, marks):
        sim.advance(k - sim.step_index, on_step=track)
        f = sim.fields()
        c = sim.centres()[cell]
        sh = (int(Lx / 2 - c[0]), int(Ly / 2 - c[1]))
        others, mine = np.roll(f.sum(0) - f[cell], sh, (0, 1)), np.roll(f[cell], sh, (0, 1))
        ax.imshow(others.T, origin="lower", cmap="Greys", vmin=0, vmax=1.2)
        ax.contourf(mine.T, levels=[0.5, 2], colors=["tab:red"], alpha=0.7)
        area = sim.areas()[cell] / R2
        p, w = sim.neighbour_pairs(), sim.omega()
        mine_ = (p == cell).any(axis=1)
        print(f"  t = {sim.t:.1f}: A = {area:.3f} pi R^2, phi in [{f[cell].min():.3f}, {f[cell].max():.3f}], "
              f"{mine_.sum()} neighbours, omega on its junctions {np.round(w[mine_], 2).tolist()}")
        ax.set_title(f"t = {sim.t:.0f}: A = {area:.2f} πR²", fontsize=9)
        ax.set_xlim(Lx / 2 - 25, Lx / 2 + 25)
        ax.set_ylim(Ly / 2 - 25, Ly / 2 + 25)
        ax.set_xticks([])
        ax.set_yticks([])
    try:
        sim.advance(fail_step + 1 - sim.step_index, on_step=track)
    except SimulationError as e:
        same = str(e) in status                     # the stored message, word for word (area to 4 digits)
        print(f"replay: {e} ({'the stored failure' if same else 'NOT the stored failure'})")
        print(f"phi over every replayed step, all cells: [{lo:.3f}, {hi:.3f}]")
    else:
        same = False
        print("replay: no failure (NOT the stored run)")
    fig.suptitle(f"σ = {cfg.adhesion.sigma:g}, τ = {cfg.adhesion.tau:g}: cell {cell} (red, φ > 1/2) before the run "
                 f"stops at step {fail_step}", fontsize=10)
    fig.tight_layout()
    fig.savefig(a.figure, dpi=80)
    print(f"wrote {a.figure}")
    return 0 if same else 1


if __name__ == "__main__":
    sys.exit(main())
