"""Is the sigma = 1.5 collapse (benchmarks/paper/s15_collapse.py, docs/reproduction.md §5) driven by the
adhesion fluctuations, or by the deterministic dynamics at the omegas the cell already has, and is it a
time-step artefact? Replays the last stretch of configs/reproduce/fluid_s15_6x6.toml from its previous
checkpoint in three variants and follows the cell that vanished:

- ``as run``: the stored config (tau = 1e3, dt = 0.2): must fail as the stored run did;
- ``frozen omega``: tau = 1e12, so the OU step leaves every omega at its checkpoint value (relaxation
  and noise ~ dt/tau ~ 1e-13; a pair that forms meanwhile starts at the mean, 0); with D_phi = 0 (the
  config's) the replay is then deterministic;
- ``frozen omega, dt/2``: the same with substeps = 10 (the step index doubled so t is unchanged);
- ``its junctions pinned``: as run, but the omegas of the vanishing cell's junctions held at their
  checkpoint values ([[adhesion.pins]]; the OU values evolve underneath, so every other pair follows
  exactly the stored run's omega path): do the cell's own adhesions, or its neighbours', drive it?
- ``the others pinned``: the complement: every other pair of the checkpoint held, the cell's own
  junctions evolving as stored (pairs that form later follow their OU path in both).

    python -m benchmarks.paper.s15_mechanism [--out runs/fluid_s15_6x6.h5] [-o docs/figures/fluid_s15_6x6_mechanism.png]

(about 30 min on one core: five replays of 1229 time units on 75-site boxes.)

Prints, per variant, the cell's area and phi_max every 100 time units and how the replay ends (the
health-check message, or survival to ``--extra`` time units past the stored failure). Exits 1 if the
run did not fail or the ``as run`` replay does not fail at the stored step."""

import argparse
import sys

import numpy as np

from mpfield.errors import SimulationError
from mpfield.engine.simulation import Simulation
from benchmarks.paper.s15_collapse import failed_run

CHUNK = 5.0           # time units between samples of the cell


def replay(cfg, state, cell: int, t_end: float, label: str):
    """Advance from ``state`` to ``t_end`` (or a failed health check) sampling ``cell`` every CHUNK."""
    sim = Simulation.from_state(cfg, state)
    R2 = np.pi * cfg.cells.R ** 2
    ts, area, top = [], [], []
    steps = int(round(CHUNK * cfg.time.substeps))
    ending = None
    while sim.t < t_end - 1e-9 and ending is None:
        try:
            sim.advance(steps)
        except SimulationError as e:
            ending = str(e)
        ts.append(sim.t)
        area.append(sim.areas()[cell] / R2)
        top.append(sim.fields()[cell].max())
    print(f"{label}:")
    for k in range(0, len(ts), int(round(100 / CHUNK))):
        print(f"  t = {ts[k]:.0f}: A = {area[k]:.3f} pi R^2, phi_max = {top[k]:.3f}")
    print(f"  end t = {ts[-1]:.1f}: A = {area[-1]:.3f} pi R^2, phi_max = {top[-1]:.3f}: "
          f"{ending if ending else 'survives'}")
    return np.array(ts), np.array(area), ending


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default="runs/fluid_s15_6x6.h5")
    ap.add_argument("-o", "--figure", default="docs/figures/fluid_s15_6x6_mechanism.png")
    ap.add_argument("--extra", type=float, default=500.0, help="time units past the stored failure")
    a = ap.parse_args(argv)
    run = failed_run(a.out)
    if run is None:
        return 1
    status, cfg, fail_step, t_fail, cell, ck = run
    t0 = Simulation.from_state(cfg, ck.state).t
    print(f"replays from t = {t0:.1f} (previous checkpoint); stored failure at t = {t_fail} (step {fail_step}), "
          f"cell {cell}; D_phi = {cfg.model.D_phi}")
    frozen = cfg.replace({"adhesion.tau": 1e12})
    fine = frozen.replace({"time.substeps": 2 * cfg.time.substeps})
    fine_state = dict(ck.state)
    fine_state["step"] = 2 * int(ck.state["step"])
    t_end = t_fail + a.extra
    pairs, omega = np.asarray(ck.state["pairs"]).reshape(-1, 2), np.asarray(ck.state["omega"])
    own = (pairs == cell).any(axis=1)

    def pinned(which):
        return cfg.replace({"adhesion.pins": [{"cells": [int(i), int(j)], "omega": float(w), "start": t0, "end": t_end}
                                              for (i, j), w in zip(pairs[which], omega[which])]})
    print(f"cell {cell}'s junctions at the checkpoint: "
          + ", ".join(f"{i}-{j}: {w:.2f}" for (i, j), w in zip(pairs[own], omega[own])))
    runs = {"as run": replay(cfg, ck.state, cell, t_end, "as run (tau = 1e3, dt = 0.2)"),
            "frozen omega": replay(frozen, ck.state, cell, t_end, "frozen omega (dt = 0.2)"),
            "frozen omega, dt/2": replay(fine, fine_state, cell, t_end, "frozen omega, dt = 0.1"),
            "its junctions pinned": replay(pinned(own), ck.state, cell, t_end,
                                           f"cell {cell}'s {own.sum()} junctions pinned, the rest as run"),
            "the others pinned": replay(pinned(~own), ck.state, cell, t_end,
                                        f"the other {(~own).sum()} pairs pinned, cell {cell}'s junctions as run")}
    ending = runs["as run"][2]
    same = ending is not None and ending in status          # the message names the step
    print(f"as run: {'the stored failure, same step' if same else 'NOT the stored failure'}")
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, ax = plt.subplots(figsize=(5.5, 3.9))
    for (name, (ts, area, end)), style in zip(runs.items(), ("-", "--", ":", "-.", (0, (5, 1)))):
        ax.plot(ts, area, linestyle=style, label=f"{name}: {'fails' if end else 'survives'}")
    ax.axvline(t_fail, color="grey", lw=0.8)
    ax.set_xlabel("t")
    ax.set_ylabel(f"area of cell {cell} / πR²")
    ax.set_title(f"σ = {cfg.adhesion.sigma:g}, τ = {cfg.adhesion.tau:g}: replays from the previous checkpoint",
                 fontsize=9)
    ax.legend(fontsize=8, ncol=2, frameon=False, loc="upper center", bbox_to_anchor=(0.5, -0.18))
    fig.tight_layout()
    fig.savefig(a.figure, dpi=80, bbox_inches="tight")     # the legend sits below the axes, on no curve
    print(f"wrote {a.figure}")
    return 0 if same else 1


if __name__ == "__main__":
    sys.exit(main())
