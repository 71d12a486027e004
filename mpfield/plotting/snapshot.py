"""The tissue snapshot and the Fig. 2-style figure (snapshot + MSD(t) + ⟨ΔN_i⟩(t)).

Cells are drawn as the φ_i = ½ contour of their field on the full periodic lattice. Each field is
padded by one periodic row and column (site ``L`` is site 0), so a cell that wraps across the
boundary is drawn as pieces that meet exactly at the domain edge ``x = Lx`` / ``y = Ly`` of the
axes ``[0, Lx] × [0, Ly]``. Lattice site ``(x, y)`` sits at the point ``(x, y)``.
"""

from __future__ import annotations

import logging

import numpy as np
from matplotlib.figure import Figure

from ..analysis.fit import power_law_doubt
from ._layout import MARKER, clear_legend

logger = logging.getLogger(__name__)

__all__ = ["draw_tissue", "snapshot_figure", "tissue_colours", "wrapped_path", "PALETTE"]

PALETTE = {
    "cell": "#e9e9e9",        # fill of an uncoloured cell
    "edge": "#303030",        # phi = 1/2 contour
    "track": "#e6550d",       # the tracked cell
    "neighbour": "#6baed6",   # its neighbours at t = 0
    "red": "#d62728",         # T1 demo: the first pinned pair (Movie S1)
    "blue": "#1f77b4",        # T1 demo: the second pinned pair
    "path": "#7f2704",        # trajectory of the tracked cell
    "removed": "#7f7f7f",     # where a removed (extruded) cell was last
    "pinned": "#9ecae1",      # cells of pinned junctions that are not a T1 quartet (e.g. a ring)
    "extruded": "#9467bd",    # a cell that is extruded later in the run, before its removal
}

LABEL_FONTSIZE = 9            # cell indices [points]: readable at the size the figures are shown


def tissue_colours(n_cells, *, track=None, neighbours=(), red=(), blue=(), pinned=(), extruded=()):
    """Fill colour of every highlighted cell.

    Parameters
    ----------
    n_cells : int
    track : int, optional
        The tracked cell (``PALETTE["track"]``).
    neighbours : iterable of int
        Its neighbours at t = 0 (``PALETTE["neighbour"]``).
    red, blue : iterable of int
        The two pinned pairs of the T1 demo (``PALETTE["red"]``, ``PALETTE["blue"]``); they win over
        the tracking colours.
    pinned : iterable of int
        Cells of pinned junctions that are not a T1 quartet (``PALETTE["pinned"]``).
    extruded : iterable of int
        Cells removed later in the run (``PALETTE["extruded"]``); this colour wins over every other,
        so a cell has one colour.

    Returns
    -------
    colours : dict int -> colour
        Cells not in the dict are drawn in ``PALETTE["cell"]``.
    """
    out = {}
    for cells, key in ((neighbours, "neighbour"), ([] if track is None else [track], "track"),
                       (pinned, "pinned"), (red, "red"), (blue, "blue"), (extruded, "extruded")):
        for c in cells:
            c = int(c)
            if not 0 <= c < n_cells:
                raise ValueError(f"cell {c} out of range: the tissue has {n_cells} cells")
            out[c] = PALETTE[key]
    return out


def _padded(field):
    """(Lx, Ly) -> (Lx + 1, Ly + 1): one periodic row and column appended."""
    return np.pad(field, ((0, 1), (0, 1)), mode="wrap")


def wrapped_path(xy, Lx, Ly):
    """Unwrapped positions (n, 2) -> (m, 2) wrapped into the domain, NaN rows where it wraps.

    For drawing a trajectory on the periodic domain as a broken line.
    """
    xy = np.asarray(xy, dtype=np.float64).reshape(-1, 2)
    L = np.array([Lx, Ly], dtype=np.float64)
    w = np.mod(xy, L)
    if len(w) < 2:
        return w
    jump = np.any(np.abs(np.diff(w, axis=0)) > L / 2, axis=1)
    out = []
    for k in range(len(w)):
        if k and jump[k - 1]:
            out.append([np.nan, np.nan])
        out.append(w[k])
    return np.array(out)


def _inside(v, L, margin):
    """Label positions kept ``margin`` sites inside ``[0, L]`` so the text is not cut at the edge."""
    return np.clip(v, margin, L - margin)


def draw_tissue(ax, fields, Lx, Ly, *, colours=None, level=0.5, time=None, path=None, labels=False,
                com=None, linewidth=0.9, removed=None, removed_cells=None):
    """Draw every cell's φ = ``level`` contour on the periodic domain into ``ax``.

    Parameters
    ----------
    ax : matplotlib.axes.Axes
    fields : (n_cells, Lx, Ly) array_like of float
        Cell fields φ_i on the full lattice, x-major (``Trajectory.fields(frame)``).
    Lx, Ly : int
        Domain size [sites].
    colours : dict int -> colour, optional
        Fill colours of highlighted cells (:func:`tissue_colours`); others are pale grey.
    level : float
        Contour level (½: the cell boundary).
    time : float, optional
        Written in the top-left corner as ``t = ...``.
    path : (n, 2) array_like, optional
        Unwrapped positions of a tracked cell, drawn as a line (wrapped, :func:`wrapped_path`).
    labels : bool
        Write each cell's index at its centre (needs ``com``).
    com : (n_cells, 2) array_like, optional
        Centres of mass [sites] for ``labels``.
    linewidth : float
        Width of the contour lines [points].
    removed : (m, 2) array_like, optional
        Last centres [sites] of cells removed from the tissue (extruded), marked with a grey ×; a
        removed cell's field is 0, so it is not drawn otherwise (it is gone).
    removed_cells : (m,) array_like of int, optional
        Their indices, written beside each × (``5 extruded``).

    Returns
    -------
    ax
    """
    fields = np.asarray(fields)
    if fields.ndim != 3 or fields.shape[1:] != (Lx, Ly):
        raise ValueError(f"fields must have shape (n_cells, {Lx}, {Ly}), got {fields.shape}")
    colours = colours or {}
    x = np.arange(Lx + 1)
    y = np.arange(Ly + 1)
    for i in range(fields.shape[0]):
        z = _padded(fields[i]).T                       # (Ly + 1, Lx + 1): rows are y
        if not np.any(z >= level):
            continue
        ax.contourf(x, y, z, levels=[level, np.inf], colors=[colours.get(i, PALETTE["cell"])],
                    zorder=1 if i not in colours else 2)
        ax.contour(x, y, z, levels=[level], colors=[PALETTE["edge"]], linewidths=linewidth, zorder=3)
    if path is not None:
        p = wrapped_path(path, Lx, Ly)
        ax.plot(p[:, 0], p[:, 1], color=PALETTE["path"], lw=1.2, zorder=4)
    margin = 0.035 * max(Lx, Ly)       # about half a label's size on the figures' scale
    if removed is not None and len(removed):
        r = np.mod(np.asarray(removed, dtype=float).reshape(-1, 2), [Lx, Ly])
        ax.plot(r[:, 0], r[:, 1], "x", color=PALETTE["removed"], ms=9, mew=2.0, zorder=4,
                label="extruded" if removed_cells is None else "_extruded")
        if removed_cells is not None:
            for c, (rx, ry) in zip(removed_cells, r):
                if np.isfinite(rx) and np.isfinite(ry):
                    ax.text(_inside(rx, Lx, 3 * margin), _inside(ry - 1.6 * margin, Ly, margin),
                            f"{int(c)} extruded", ha="center", va="center", fontsize=LABEL_FONTSIZE,
                            color="#404040", zorder=5, bbox=dict(boxstyle="round,pad=0.15", fc="white",
                                                                 ec="none", alpha=0.8))
    if labels and com is not None:
        for i, (cx, cy) in enumerate(np.mod(np.asarray(com, dtype=float), [Lx, Ly])):
            if np.isfinite(cx) and np.isfinite(cy):          # a removed cell has no centre
                ax.text(_inside(cx, Lx, margin), _inside(cy, Ly, margin), str(i), ha="center",
                        va="center", fontsize=LABEL_FONTSIZE, zorder=5,
                        bbox=dict(boxstyle="round,pad=0.1", fc="white", ec="none", alpha=0.6))
    if time is not None:
        ax.text(0.02, 0.98, f"t = {time:g}", transform=ax.transAxes, ha="left", va="top", fontsize=10,
                zorder=6, bbox=dict(boxstyle="round,pad=0.25", fc="white", ec="none", alpha=0.85))
    ax.set_xlim(0, Lx)
    ax.set_ylim(0, Ly)
    ax.set_aspect("equal")
    ax.set_xlabel("x [sites]")
    ax.set_ylabel("y [sites]")
    return ax


def snapshot_figure(fields, Lx, Ly, analysis=None, *, time=None, colours=None, path=None, labels=False,
                    com=None, title=None, removed=None, removed_cells=None):
    """The paper's Fig. 2 layout: tissue snapshot, MSD(t) with its power-law fit, ⟨ΔN_i⟩(t).

    Parameters
    ----------
    fields : (n_cells, Lx, Ly) array_like of float, or None
        Fields of the frame shown, full lattice, x-major; None (a run that stores no fields) draws
        only the two panels, side by side.
    Lx, Ly : int
        Domain size [sites].
    analysis : mpfield.analysis.Analysis, optional
        Observables of the whole trajectory (:func:`mpfield.analysis.analyse`); without it only the
        snapshot is drawn.
    time : float, optional
        Time of the frame shown (marked on the panels and in the snapshot's corner).
    colours, path, labels, com, removed, removed_cells
        As in :func:`draw_tissue`.
    title : str, optional
        Figure title.

    Returns
    -------
    fig : matplotlib.figure.Figure
    """
    aspect = Ly / Lx
    tissue = dict(colours=colours, time=time, path=path, labels=labels, com=com, removed=removed,
                  removed_cells=removed_cells)
    if fields is None:
        if analysis is None:
            raise ValueError("snapshot_figure needs fields or an analysis: there is nothing to draw")
        fig = Figure(figsize=(10.0, 4.0), layout="constrained")
        ax1, ax2 = fig.subplots(1, 2)
        msd_panel(ax1, analysis, time=time)
        dn_panel(ax2, analysis, time=time)
    elif analysis is None:
        fig = Figure(figsize=(6.0, 6.0 * aspect + 0.6), layout="constrained")
        draw_tissue(fig.add_subplot(), fields, Lx, Ly, **tissue)
    else:
        fig = Figure(figsize=(11.0, max(4.8, 6.0 * aspect + 0.6)), layout="constrained")
        gs = fig.add_gridspec(2, 2, width_ratios=[1.35, 1.0])
        draw_tissue(fig.add_subplot(gs[:, 0]), fields, Lx, Ly, **tissue)
        msd_panel(fig.add_subplot(gs[0, 1]), analysis, time=time)
        dn_panel(fig.add_subplot(gs[1, 1]), analysis, time=time)
    if title:
        fig.suptitle(title, fontsize=10)
    for ax in fig.axes:                 # again, now that the layout is final
        if ax.get_legend() is not None:
            clear_legend(ax, fontsize=7)
    return fig


def msd_panel(ax, analysis, time=None):
    """MSD(t) on log–log axes with the fitted power law α t^β (from ``analysis.fit``)."""
    a = analysis
    lag = a.t - a.t[0]
    ok = (lag > 0) & (a.msd > 0)
    n_msd, n_all = a.meta.get("n_cells_msd"), a.meta.get("n_cells")
    over = f" ({n_msd} cells alive at the end)" if n_msd is not None and n_msd != n_all else ""
    ax.loglog(lag[ok], a.msd[ok], "o-", ms=3, lw=1, color="k", label="MSD from t = 0" + over)
    if a.meta.get("msd_origin") == "window":
        okw = (lag > 0) & (a.msd_window > 0)
        ax.loglog(lag[okw], a.msd_window[okw], "s--", ms=2.5, lw=1, color="0.45", label="window MSD")
    f = a.fit
    if f is not None:
        tt = np.geomspace(f.t_min, f.t_max, 50)          # over the fitted range only
        err = f"{f.beta_stderr_lsq:.2g}" if np.isfinite(f.beta_stderr_lsq) else "n/a"
        doubt = power_law_doubt(lag, a.msd_fitted, f)
        label = (rf"${f.alpha:.3g}\,t^{{{f.beta:.3f}}}$ ($\beta$ ± {err}), "
                 f"t = {f.t_min:.4g}–{f.t_max:.4g}")
        if doubt:
            logger.warning("MSD fit %.3g t^%.3f on t = %.4g..%.4g: %s", f.alpha, f.beta, f.t_min, f.t_max, doubt)
            label += "\n" + doubt.split(" (at")[0].replace("the MSD falls", "falls")
        ax.loglog(tt, f(tt), "--" if doubt else "-", lw=2, color=PALETTE["track"], alpha=0.8, label=label)
    if time is not None and time - a.t[0] > 0:
        ax.axvline(time - a.t[0], color="0.6", lw=0.8, ls=":", gid=MARKER)
    ax.set_xlabel("t [time]")
    ax.set_ylabel(r"MSD [sites$^2$]")
    # under about a decade matplotlib labels the minor ticks too, and they overlap on the t axis
    from matplotlib.ticker import NullFormatter
    ax.xaxis.set_minor_formatter(NullFormatter())
    if a.meta.get("drift_subtracted"):
        ax.set_title("drift subtracted", fontsize=8)
    if np.any(ok):
        clear_legend(ax, fontsize=7)
    return ax


def dn_panel(ax, analysis, time=None):
    """⟨ΔN_i⟩(t): the mean cumulative number of neighbour changes per living cell (with removals: the
    neighbours lost to them, counted apart, dashed)."""
    a = analysis
    ax.plot(a.t, a.mean_dn, "o-", ms=3, color="k", lw=1.2, label="neighbour changes")
    removal = a.mean_dn_removal
    if removal is not None and np.any(removal > 0):   # counted apart: not neighbour changes
        ax.plot(a.t, removal, "--", color=PALETTE["removed"], lw=1.2, label="neighbours lost to removals")
        clear_legend(ax, fontsize=7)
    if time is not None:
        ax.axvline(time, color="0.6", lw=0.8, ls=":", gid=MARKER)
    ax.set_xlabel("t [time]")
    ax.set_ylabel(r"$\langle \Delta N_i\rangle$ [changes per cell]")
    ax.set_ylim(bottom=0)
    ax.ticklabel_format(axis="x", style="sci", scilimits=(-3, 4))   # 1e5-scale times: "×10⁵", not 6 digits
    return ax
