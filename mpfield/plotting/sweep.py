"""Figures of a τ–σ sweep directory (docs/sweeps.md): Fig. 3 heat maps, Fig. S1 curves, Fig. S2 MSDs.

Unlike the other plotting modules these take the sweep directory itself, because a sweep's results
are files; what they draw is read by :mod:`mpfield.io.sweep_tables` (the seed means of
``DIR/summary_mean.csv``, τ* from ``DIR/peak.csv``, the runs of ``DIR/manifest.csv`` at a selection)
and, for the MSDs, averaged over seeds by :func:`mpfield.analysis.seed_mean_msd`; the file layout is
:mod:`mpfield.io.sweep_layout`: swept keys by their dotted names, ``adhesion.tau`` and
``adhesion.sigma`` on the axes. This module only draws.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from matplotlib.figure import Figure

from ..analysis.seed_mean import seed_mean_msd
from ..errors import ConfigError
from ..io.sweep_tables import (SIGMA, TAU, describe_at, format_grid_value, has_values, msd_runs, open_each, parse_at,
                               select, tau_peaks, tau_sigma_grid, tau_sigma_means)
from ._layout import MARKER, clear_legend

HEATMAPS = (("D_diff", r"$D_\mathrm{diff}$ [sites$^2$/time]"),
            ("dN_final", r"final $\langle \Delta N_i \rangle$ [changes per cell]"),
            ("psi6_final", r"final $|\psi_6|$"),
            ("n_extruded", "cells extruded per run"),
            ("shape_index", r"mean shape index $q = P/\sqrt{A}$"))
COUNTS = ("dN_final", "n_extruded")   # counts: >= 0, sequential colour bar from 0


def symbol(key: str) -> str:
    """The axis / legend name of a swept key: mathtext τ and σ for the adhesion keys, else the key."""
    return {TAU: r"$\tau$", SIGMA: r"$\sigma$"}.get(key, key)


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
    rows = tau_sigma_means(sweep_dir, at, kind="heatmap")
    panels = [(q, label) for q, label in HEATMAPS if q in rows[0]
              and (q != "shape_index" or has_values(rows, "shape_index"))]
    fig = Figure(figsize=(4.4 * len(panels), 4), layout="constrained")
    axes = np.atleast_1d(fig.subplots(1, len(panels)))
    for ax, (q, label) in zip(axes, panels):
        taus, sigmas, Z, _ = tau_sigma_grid(rows, q)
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
    pinned = ", ".join(f"{k} = {format_grid_value(v)}" for k, v in parse_at(at).items())
    fig.suptitle(f"{Path(sweep_dir).name}: {len(rows)} points" + (f" at {pinned}" if pinned else ""))
    return fig


def lines(sweep_dir, at=None) -> Figure:
    """Fig. S1: D_diff and final ⟨ΔN_i⟩ against τ (log axis, a tick at each measured τ), one line
    per σ; error bars are the standard errors over seeds (none with a single seed); τ* of each σ
    marked if DIR/peak.csv exists. ``at`` pins σ (one line) or other swept keys."""
    rows = tau_sigma_means(sweep_dir, at, kind="lines")
    fig = Figure(figsize=(10, 4), layout="constrained")
    axes = fig.subplots(1, 2)
    for ax, (q, label) in zip(axes, HEATMAPS[:2]):
        taus, sigmas, Z, E = tau_sigma_grid(rows, q)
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
    pinned = ", ".join(f"{k} = {format_grid_value(v)}" for k, v in parse_at(at).items())
    if pinned:
        fig.suptitle(f"{Path(sweep_dir).name} at {pinned}")
    return fig


def _mark_peaks(ax, sweep_dir: Path) -> None:
    """τ* of D_diff per σ from DIR/peak.csv (``mpfield sweep analyse DIR --peak adhesion.tau``), if
    it exists: a dashed line at the estimate and a band over its bootstrap 16–84 % range, in the
    colour of that σ's curve (matched by label)."""
    peaks = tau_peaks(sweep_dir)
    if not peaks:
        return
    colours = {h.get_label(): h.lines[0].get_color() for h in ax.containers if h.get_label()}
    for r in peaks:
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
    parts = [f"{k.split('.')[-1]}{format_grid_value(v)}" for k, v in sorted(parse_at(at).items())]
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
    sweep_dir = Path(sweep_dir)
    at = parse_at(at)
    free, groups, n_selected = msd_runs(sweep_dir, at, max_lines=MAX_LINES)
    curves = [(g, seed_mean_msd(open_each(g.runs))) for g in groups]
    curves = [(g, c) for g, c in curves if c is not None]
    if not curves:
        raise ConfigError(f"--kind msd: none of the {n_selected} runs of {sweep_dir} at "
                          f"{describe_at(at)} is complete")
    fig = Figure(figsize=(6.4, 4.5), layout="constrained")
    ax = fig.subplots()
    for g, c in curves:
        beta = "n/a" if c.beta is None else f"{c.beta:.2f}"
        k, planned = c.n_seeds, g.n_planned
        seeds = f"{k} seed{'s' if k > 1 else ''}" + (f" of {planned}" if planned > k else "")
        name = ", ".join(f"{symbol(f)} = {format_grid_value(v)}" for f, v in zip(free, g.values))
        ok = (c.t > 0) & (c.msd > 0)
        ax.loglog(c.t[ok], c.msd[ok], label=(name + ", " if name else "") + rf"$\beta$ = {beta} ({seeds})")
    from matplotlib.ticker import NullFormatter
    ax.xaxis.set_minor_formatter(NullFormatter())       # under a decade the minor labels overlap
    ax.set_xlabel("t [time]")
    ax.set_ylabel(r"MSD [sites$^2$]")
    ax.set_title(describe_at(at) if at else sweep_dir.name)
    clear_legend(ax, fontsize="small")
    return fig


__all__ = ["heatmaps", "lines", "msd_curves", "figure_name", "select", "HEATMAPS"]
