"""Figures of a τ–σ sweep directory (docs/sweeps.md): Fig. 3 heat maps, Fig. S1 curves, Fig. S2 MSDs.

Unlike the other plotting modules these take the sweep directory itself, because a sweep's results
are files: ``heatmaps`` and ``lines`` read ``DIR/summary_mean.csv`` (written by
``mpfield sweep analyse DIR``), ``msd_curves`` reads ``DIR/manifest.csv`` and the runs' trajectories.
The column layout is that of :mod:`mpfield.sweep` (which this module, on the same layer, does not
import): swept keys by their dotted names, ``adhesion.tau`` and ``adhesion.sigma`` on the axes.
"""

from __future__ import annotations

import csv
from pathlib import Path

import numpy as np
from matplotlib.figure import Figure

from ..config import parse_value
from ..errors import ConfigError
from ._layout import MARKER, clear_legend

TAU, SIGMA = "adhesion.tau", "adhesion.sigma"
SIG_DIGITS = 12                    # as mpfield.sweep.round_sig: --at values match the planned ones
HEATMAPS = (("D_diff", r"$D_\mathrm{diff}$ [sites$^2$/time]"),
            ("dN_final", r"final $\langle \Delta N_i \rangle$ [changes per cell]"),
            ("psi6_final", r"final $|\psi_6|$"),
            ("n_extruded", "cells extruded per run"),
            ("shape_index", r"mean shape index $q = P/\sqrt{A}$"))
COUNTS = ("dN_final", "n_extruded")   # counts: >= 0, sequential colour bar from 0
METRIC_COLUMNS = ("D_diff", "beta", "dN_final", "psi6_final", "shape_index", "shape_frac_above", "n_extruded")


def _round(x):
    return float(f"{float(x):.{SIG_DIGITS}g}")


def _read_csv(path: Path) -> list[dict]:
    try:
        with open(path, newline="") as fh:
            return [{k: parse_value(v) for k, v in row.items()} for row in csv.DictReader(fh)]
    except FileNotFoundError:
        raise FileNotFoundError(f"{path} not found; run 'mpfield sweep analyse {path.parent}' first") from None


def _same(a, b) -> bool:
    """Grid values equal after rounding to SIG_DIGITS significant digits (strings compared as text)."""
    if isinstance(a, (int, float)) and isinstance(b, (int, float)) and not isinstance(a, bool):
        return _round(a) == _round(b)
    return str(a) == str(b)


def _fmt(v) -> str:
    return f"{v:g}" if isinstance(v, float) else str(v)


def symbol(key: str) -> str:
    """The axis / legend name of a swept key: mathtext τ and σ for the adhesion keys, else the key."""
    return {TAU: r"$\tau$", SIGMA: r"$\sigma$"}.get(key, key)


def _parse_at(at) -> dict:
    return {k: parse_value(v) if isinstance(v, str) else v for k, v in (at or {}).items()}


def select(rows: list[dict], swept: list[str], at: dict, where: str) -> list[dict]:
    """The rows matching every ``--at KEY=VALUE`` of ``at``; ConfigError (one line) for a key that
    is not swept or a value that is not on the grid, naming what is allowed."""
    for k, v in at.items():
        if k not in swept:
            raise ConfigError(f"--at {k}={_fmt(v)}: {k} is not a swept key of {where} "
                              f"(swept: {', '.join(swept) or 'none'})")
        grid = sorted({r[k] for r in rows}, key=lambda x: (not isinstance(x, (int, float)), x))
        if not any(_same(g, v) for g in grid):
            raise ConfigError(f"--at {k}={_fmt(v)}: not a value of the grid of {where} "
                              f"({k} = {', '.join(_fmt(g) for g in grid)})")
    return [r for r in rows if all(_same(r[k], v) for k, v in at.items())]


def _means(sweep_dir, at=None, *, kind="heatmap") -> list[dict]:
    """Rows of DIR/summary_mean.csv at the selection ``at``, checked to span adhesion.tau x
    adhesion.sigma with one value of every other swept key."""
    rows = _read_csv(Path(sweep_dir) / "summary_mean.csv")
    if not rows:
        raise ValueError(f"{sweep_dir}: no complete runs in summary_mean.csv; nothing to plot")
    for k in (TAU, SIGMA):
        if k not in rows[0]:
            raise ConfigError(f"{sweep_dir} does not sweep {k}; the τ–σ figures need both adhesion.tau and "
                              "adhesion.sigma")
    swept = [k for k in rows[0] if k != "n_seeds" and not k.startswith(METRIC_COLUMNS)]
    at = _parse_at(at)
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


def _grid(rows, q):
    taus = sorted({float(r[TAU]) for r in rows})
    sigmas = sorted({float(r[SIGMA]) for r in rows})
    Z = np.full((len(sigmas), len(taus)), np.nan)
    E = np.full_like(Z, np.nan)
    for r in rows:
        i, j = sigmas.index(float(r[SIGMA])), taus.index(float(r[TAU]))
        Z[i, j], E[i, j] = float(r[q]), float(r[q + "_sem"])
    return np.array(taus), np.array(sigmas), Z, E


def _has_values(rows, q) -> bool:
    """The column ``q`` exists and holds a finite value for some point."""
    return q in rows[0] and any(isinstance(r[q], (int, float)) and np.isfinite(float(r[q])) for r in rows)


def _norm(q, Zm):
    """Colour scale of map ``q``: counts (≥ 0 by nature) on a sequential scale from 0 (up to 1 when
    every value is 0); D_diff on a log scale when it spans more than a decade; else the data range."""
    from matplotlib.colors import LogNorm, Normalize
    if not Zm.count():
        return None
    lo, hi = float(Zm.min()), float(Zm.max())
    if q in COUNTS:
        return Normalize(vmin=0.0, vmax=hi if hi > 0 else 1.0)
    if q == "D_diff" and lo > 0 and hi > 10 * lo:
        return LogNorm(vmin=lo, vmax=hi)
    if hi == lo:
        return Normalize(vmin=lo - 0.5 * (abs(lo) or 1.0), vmax=hi + 0.5 * (abs(hi) or 1.0))
    return Normalize(vmin=lo, vmax=hi)


def _grid_ticks(ax, axis, values) -> None:
    """Ticks of a grid axis drawn by index: one at each measured value, labelled with it."""
    set_ticks = ax.set_xticks if axis == "x" else ax.set_yticks
    set_ticks(np.arange(len(values)), [f"{v:g}" for v in values])


def heatmaps(sweep_dir, at=None) -> Figure:
    """Fig. 3: D_diff, final ⟨ΔN_i⟩ and final |ψ6| (means over seeds) over τ × σ, the mean
    number of cells extruded per run (not drawn for a summary written before it was recorded) and the
    mean shape index q when the summary has it (runs with stored fields; a sweep without fields, or a
    summary_mean.csv written before the shape index, leaves it out).

    Each measured (τ, σ) is one cell, centred on its tick: the axes are the grid's values in order
    (evenly spaced, τ usually on a log grid), each cell also printed with its value. Counts
    (⟨ΔN_i⟩, cells extruded) have a sequential colour bar from 0. ``at`` pins swept keys other than
    τ and σ (``{"model.velocity": "cell"}``)."""
    rows = _means(sweep_dir, at, kind="heatmap")
    panels = [(q, label) for q, label in HEATMAPS if q in rows[0]
              and (q != "shape_index" or _has_values(rows, "shape_index"))]
    fig = Figure(figsize=(4.4 * len(panels), 4), layout="constrained")
    axes = np.atleast_1d(fig.subplots(1, len(panels)))
    for ax, (q, label) in zip(axes, panels):
        taus, sigmas, Z, _ = _grid(rows, q)
        Zm = np.ma.masked_invalid(Z)
        norm = _norm(q, Zm)
        m = ax.pcolormesh(np.arange(len(taus) + 1) - 0.5, np.arange(len(sigmas) + 1) - 0.5, Zm,
                          cmap="viridis", norm=norm, shading="flat")
        _grid_ticks(ax, "x", taus)
        _grid_ticks(ax, "y", sigmas)
        if norm is not None:
            for i in range(len(sigmas)):
                for j in range(len(taus)):
                    if np.isfinite(Z[i, j]):
                        light = norm(Z[i, j]) > 0.6 if not np.ma.is_masked(norm(Z[i, j])) else False
                        ax.text(j, i, f"{Z[i, j]:.3g}" if abs(Z[i, j]) >= 1 else f"{Z[i, j]:.2g}",
                                ha="center", va="center", fontsize=8,
                                color="black" if light else "white")
        ax.set_xlabel(r"$\tau$ [time]")
        ax.set_ylabel(r"$\sigma$ [energy]")
        ax.set_title(label)
        cb = fig.colorbar(m, ax=ax)
        if q == "n_extruded":
            from matplotlib.ticker import MaxNLocator
            cb.locator = MaxNLocator(integer=True)
            cb.update_ticks()
    pinned = ", ".join(f"{k} = {_fmt(v)}" for k, v in _parse_at(at).items())
    fig.suptitle(f"{Path(sweep_dir).name}: {len(rows)} points" + (f" at {pinned}" if pinned else ""))
    return fig


def lines(sweep_dir, at=None) -> Figure:
    """Fig. S1: D_diff and final ⟨ΔN_i⟩ against τ (log axis, a tick at each measured τ), one line
    per σ; error bars are the standard errors over seeds (none with a single seed); τ* of each σ
    marked if DIR/peak.csv exists. ``at`` pins σ (one line) or other swept keys."""
    rows = _means(sweep_dir, at, kind="lines")
    fig = Figure(figsize=(10, 4), layout="constrained")
    axes = fig.subplots(1, 2)
    for ax, (q, label) in zip(axes, HEATMAPS[:2]):
        taus, sigmas, Z, E = _grid(rows, q)
        for i, s in enumerate(sigmas):
            ok = np.isfinite(Z[i])
            err = np.where(np.isfinite(E[i]), E[i], 0.0)[ok]
            ax.errorbar(taus[ok], Z[i][ok], yerr=err if np.any(err > 0) else None, marker="o", capsize=3,
                        label=rf"$\sigma$ = {s:g}")
        if q == "D_diff":
            _mark_peaks(ax, Path(sweep_dir))
        ax.set_xscale("log")
        from matplotlib.ticker import NullLocator
        ax.set_xticks(taus, [f"{t:g}" for t in taus])
        ax.xaxis.set_minor_locator(NullLocator())
        ax.set_xlabel(r"$\tau$ [time]")
        ax.set_ylabel(label)
        if q in COUNTS:
            ax.set_ylim(bottom=0)
    for ax in axes:
        clear_legend(ax, fontsize="small")
    pinned = ", ".join(f"{k} = {_fmt(v)}" for k, v in _parse_at(at).items())
    if pinned:
        fig.suptitle(f"{Path(sweep_dir).name} at {pinned}")
    return fig


def _mark_peaks(ax, sweep_dir: Path) -> None:
    """τ* of D_diff per σ from DIR/peak.csv (``mpfield sweep analyse DIR --peak adhesion.tau``), if
    it exists: a dashed line at the estimate and a band over its bootstrap 16–84 % range, in the
    colour of that σ's curve (matched by label)."""
    path = sweep_dir / "peak.csv"
    if not path.exists():
        return
    colours = {h.get_label(): h.lines[0].get_color() for h in ax.containers if h.get_label()}
    for r in _read_csv(path):
        if r.get("along") != TAU or r.get("metric") != "D_diff" or r.get("interior") is not True:
            continue
        label = rf"$\sigma$ = {float(r[SIGMA]):g}" if SIGMA in r else None
        c = colours.get(label, "k")
        ax.axvline(float(r["estimate"]), color=c, ls="--", lw=1, gid=MARKER,   # a legend may cross it
                   label=rf"$\tau^*$ = {float(r['estimate']):.2g}" + (f" ({label})" if label else ""))
        lo, hi = float(r["lo"]), float(r["hi"])
        if np.isfinite(lo) and np.isfinite(hi) and hi > lo:
            ax.axvspan(lo, hi, color=c, alpha=0.12, lw=0)


def figure_name(kind: str, at=None) -> str:
    """Default file name of a sweep figure: ``<kind>.png``, with the ``--at`` selection appended
    (``msd_tau1000.png``, ``msd_sigma1.5_tau1e+04.png``: keys by their last part, sorted)."""
    parts = [f"{k.split('.')[-1]}{_fmt(v)}" for k, v in sorted(_parse_at(at).items())]
    safe = "_".join(parts).replace("/", "-").replace(" ", "")
    return f"{kind}_{safe}.png" if safe else f"{kind}.png"


MAX_LINES = 10


def msd_curves(sweep_dir, at=None) -> Figure:
    """Fig. S2: MSD(t) on log–log axes, one line per value of the swept keys that ``at`` leaves
    free (e.g. ``at = {"adhesion.tau": 1e4}``: one line per σ), each averaged over the seeds of its
    complete runs, labelled with the free keys' values, the fitted exponent β of the averaged curve
    and the number of seeds averaged. Values of ``at`` are rounded to 12 significant digits before
    matching and must be grid values (ConfigError otherwise, naming the grid); more than
    ``MAX_LINES`` lines are refused, naming the keys to pin."""
    from ..analysis import analyse, power_law_fit
    from ..io.trajectory import open_trajectory
    sweep_dir = Path(sweep_dir)
    rows = _read_csv(sweep_dir / "manifest.csv")
    if not rows:
        raise ValueError(f"{sweep_dir}: the manifest lists no runs")
    swept = [c for c in rows[0] if c not in ("index", "id", "seed", "status")]
    at = _parse_at(at)
    sel = select(rows, swept, at, str(sweep_dir))
    free = [k for k in swept if k not in at]
    groups: dict = {}
    for r in sel:
        groups.setdefault(tuple(r[k] for k in free), []).append(r)
    if len(groups) > MAX_LINES:
        raise ConfigError(f"--kind msd: {len(groups)} lines, one per combination of {', '.join(free)}; "
                          f"at most {MAX_LINES}: pin all but one of these keys with --at KEY=VALUE")
    curves: dict = {}
    for key, runs in groups.items():
        for r in runs:
            out = sweep_dir / "runs" / str(r["id"]) / "out.h5"
            if not out.exists():
                continue
            with open_trajectory(out) as tr:
                if tr.run_state != "complete":
                    continue
                a = analyse(tr, n_boot=0, shape=False)
            curves.setdefault(key, {})[r["seed"]] = (a.t - a.t[0], a.msd)
    if not curves:
        raise ConfigError(f"--kind msd: none of the {len(sel)} runs of {sweep_dir} at "
                          f"{_fmt_at(at)} is complete")
    fig = Figure(figsize=(6.4, 4.5), layout="constrained")
    ax = fig.subplots()

    def order(k):
        return tuple((not isinstance(x, (int, float)), x) for x in k)

    for key in sorted(curves, key=order):
        by_seed = curves[key]
        n = min(len(t) for t, _ in by_seed.values())
        t = next(iter(by_seed.values()))[0][:n]
        m = np.mean([c[:n] for _, c in by_seed.values()], axis=0)
        try:
            beta = f"{power_law_fit(t, m).beta:.2f}"
        except ValueError:
            beta = "n/a"
        k, planned = len(by_seed), len({r["seed"] for r in groups[key]})
        seeds = f"{k} seed{'s' if k > 1 else ''}" + (f" of {planned}" if planned > k else "")
        name = ", ".join(f"{symbol(f)} = {_fmt(v)}" for f, v in zip(free, key))
        ok = (t > 0) & (m > 0)
        ax.loglog(t[ok], m[ok], label=(name + ", " if name else "") + rf"$\beta$ = {beta} ({seeds})")
    from matplotlib.ticker import NullFormatter
    ax.xaxis.set_minor_formatter(NullFormatter())       # under a decade the minor labels overlap
    ax.set_xlabel("t [time]")
    ax.set_ylabel(r"MSD [sites$^2$]")
    ax.set_title(_fmt_at(at) if at else sweep_dir.name)
    clear_legend(ax, fontsize="small")
    return fig


def _fmt_at(at: dict) -> str:
    return ", ".join(f"{k} = {_fmt(v)}" for k, v in at.items()) or "every point"


__all__ = ["heatmaps", "lines", "msd_curves", "figure_name", "select", "HEATMAPS"]
