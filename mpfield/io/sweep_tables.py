"""The tables of a sweep directory that the sweep figures draw (:mod:`mpfield.plotting.sweep`).

A τ–σ sweep's results are files (:mod:`mpfield.io.sweep_layout`): :func:`tau_sigma_means` reads the
seed means of ``DIR/summary_mean.csv`` (written by ``mpfield sweep analyse DIR``) at a selection
``at`` and :func:`tau_sigma_grid` arranges one metric of them as a σ × τ array; :func:`tau_peaks`
reads τ* of D_diff from ``DIR/peak.csv``; :func:`msd_runs` groups the runs of ``DIR/manifest.csv``
at a selection into one line per value of the keys ``at`` leaves free, and :func:`open_each` opens
their trajectories one at a time (for :func:`mpfield.analysis.seed_mean_msd`).

Swept keys are named by their dotted names, ``adhesion.tau`` and ``adhesion.sigma`` on the axes.
A selection ``at`` maps swept keys to grid values (``{"model.velocity": "cell"}``; strings are
parsed as ``--at KEY=VALUE`` values); floats are matched after rounding to 12 significant digits
(:func:`mpfield.io.sweep_layout.same_value`), and a key that is not swept or a value off the grid
is a ConfigError naming what is allowed.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..config import parse_value
from ..errors import ConfigError
from .sweep_layout import MANIFEST, PEAK, SEM_SUFFIX, SUMMARY_MEAN, read_table, run_output, same_value, swept_keys

TAU, SIGMA = "adhesion.tau", "adhesion.sigma"


def format_grid_value(v) -> str:
    """A grid value as messages and labels show it: floats with ``:g`` (``1e+04``), else as text."""
    return f"{v:g}" if isinstance(v, float) else str(v)


def parse_at(at) -> dict:
    """A selection with its string values parsed as ``--at KEY=VALUE`` values ({} for None)."""
    return {k: parse_value(v) if isinstance(v, str) else v for k, v in (at or {}).items()}


def describe_at(at: dict) -> str:
    """``adhesion.tau = 1000, adhesion.sigma = 0.5``, or ``every point`` for an empty selection."""
    return ", ".join(f"{k} = {format_grid_value(v)}" for k, v in at.items()) or "every point"


def select(rows: list[dict], swept: list[str], at: dict, where: str) -> list[dict]:
    """The rows matching every ``--at KEY=VALUE`` of ``at``; ConfigError (one line) for a key that
    is not swept or a value that is not on the grid, naming what is allowed."""
    for k, v in at.items():
        if k not in swept:
            raise ConfigError(f"--at {k}={format_grid_value(v)}: {k} is not a swept key of {where} "
                              f"(swept: {', '.join(swept) or 'none'})")
        grid = sorted({r[k] for r in rows}, key=lambda x: (not isinstance(x, (int, float)), x))
        if not any(same_value(g, v) for g in grid):
            raise ConfigError(f"--at {k}={format_grid_value(v)}: not a value of the grid of {where} "
                              f"({k} = {', '.join(format_grid_value(g) for g in grid)})")
    return [r for r in rows if all(same_value(r[k], v) for k, v in at.items())]


# ---- seed means over tau x sigma --------------------------------------------------------------
def tau_sigma_means(sweep_dir, at=None, *, kind="heatmap") -> list[dict]:
    """Rows of DIR/summary_mean.csv at the selection ``at``, checked to span adhesion.tau x
    adhesion.sigma with one value of every other swept key. ``kind`` is the figure they are for:
    ``"heatmap"`` draws every τ and σ, ``"lines"`` every τ (``at`` may pin σ), and ``at`` may not
    pin what the figure draws."""
    rows = read_table(Path(sweep_dir) / SUMMARY_MEAN)
    if not rows:
        raise ValueError(f"{sweep_dir}: no complete runs in {SUMMARY_MEAN}; nothing to plot")
    for k in (TAU, SIGMA):
        if k not in rows[0]:
            raise ConfigError(f"{sweep_dir} does not sweep {k}; the τ–σ figures need both adhesion.tau and "
                              "adhesion.sigma")
    swept = swept_keys(rows[0], table=SUMMARY_MEAN)
    at = parse_at(at)
    fixed = (TAU, SIGMA) if kind == "heatmap" else (TAU,)
    for k in at:
        if k in fixed:
            raise ConfigError(f"--at {k}: --kind {kind} draws every value of {' and '.join(fixed)}; "
                              f"--at can pin only the other swept keys"
                              + ("" if kind == "heatmap" else f" ({SIGMA} picks lines)"))
    rows = select(rows, swept, at, str(sweep_dir))
    others = [k for k in swept if k not in (TAU, SIGMA)]
    for k in others:
        if len({repr(r[k]) for r in rows}) > 1:
            raise ConfigError(f"{sweep_dir} also sweeps {k}; the τ–σ figures need one value of it: "
                              f"pin it with --at {k}=VALUE")
    return rows


def tau_sigma_grid(rows, q):
    """Metric ``q`` of the rows of :func:`tau_sigma_means` on the grid: ``(taus, sigmas, Z, E)``
    with the sorted τ and σ values and Z, E (σ, τ) arrays of the means and their standard errors
    (NaN where the grid has no point)."""
    taus = sorted({float(r[TAU]) for r in rows})
    sigmas = sorted({float(r[SIGMA]) for r in rows})
    Z = np.full((len(sigmas), len(taus)), np.nan)
    E = np.full_like(Z, np.nan)
    for r in rows:
        i, j = sigmas.index(float(r[SIGMA])), taus.index(float(r[TAU]))
        Z[i, j], E[i, j] = float(r[q]), float(r[q + SEM_SUFFIX])
    return np.array(taus), np.array(sigmas), Z, E


def has_values(rows, q) -> bool:
    """The column ``q`` exists and holds a finite value for some point."""
    return q in rows[0] and any(isinstance(r[q], (int, float)) and np.isfinite(float(r[q])) for r in rows)


def tau_peaks(sweep_dir) -> list[dict]:
    """The rows of DIR/peak.csv (``mpfield sweep analyse DIR --peak adhesion.tau``) that locate an
    interior τ* of D_diff; [] when there is no peak.csv."""
    path = Path(sweep_dir) / PEAK
    if not path.exists():
        return []
    return [r for r in read_table(path)
            if r.get("along") == TAU and r.get("metric") == "D_diff" and r.get("interior") is True]


# ---- MSD lines --------------------------------------------------------------------------------
@dataclass(frozen=True)
class RunGroup:
    """The runs of one line of the sweep MSD figure: the values of the free keys, the trajectories
    that exist (seed, path; complete or not), and the number of seeds planned."""
    values: tuple
    runs: tuple
    n_planned: int


def msd_runs(sweep_dir, at=None, *, max_lines: int | None = None) -> tuple[list[str], list[RunGroup], int]:
    """``(free keys, groups, n_selected)``: the runs of DIR/manifest.csv at the selection ``at``,
    grouped by the values of the swept keys ``at`` leaves free (e.g. ``at = {"adhesion.tau": 1e4}``:
    one group per σ), in the order of those values; ``n_selected`` the runs selected. More than
    ``max_lines`` groups is a ConfigError naming the keys to pin."""
    sweep_dir = Path(sweep_dir)
    rows = read_table(sweep_dir / MANIFEST)
    if not rows:
        raise ValueError(f"{sweep_dir}: the manifest lists no runs")
    swept = swept_keys(rows[0], table=MANIFEST)
    at = parse_at(at)
    sel = select(rows, swept, at, str(sweep_dir))
    free = [k for k in swept if k not in at]
    groups: dict = {}
    for r in sel:
        groups.setdefault(tuple(r[k] for k in free), []).append(r)
    if max_lines is not None and len(groups) > max_lines:
        raise ConfigError(f"--kind msd: {len(groups)} lines, one per combination of {', '.join(free)}; "
                          f"at most {max_lines}: pin all but one of these keys with --at KEY=VALUE")

    def order(k):
        return tuple((not isinstance(x, (int, float)), x) for x in k)

    out = []
    for key in sorted(groups, key=order):
        runs = tuple((r["seed"], run_output(sweep_dir, str(r["id"]))) for r in groups[key])
        out.append(RunGroup(key, tuple((s, p) for s, p in runs if p.exists()), len({r["seed"] for r in groups[key]})))
    return free, out, len(sel)


def open_each(runs):
    """The trajectories of ``runs`` ((seed, path) pairs), each open while it is the current item of
    the iteration and closed before the next is opened: ``(seed, trajectory)`` pairs."""
    from .trajectory import open_trajectory
    for seed, path in runs:
        with open_trajectory(path) as tr:
            yield seed, tr


__all__ = ["TAU", "SIGMA", "select", "parse_at", "describe_at", "format_grid_value", "tau_sigma_means",
           "tau_sigma_grid", "has_values", "tau_peaks", "msd_runs", "open_each", "RunGroup"]
