"""Placement helpers shared by the figures: legends that cover no data, text kept inside its axes.

Matplotlib's ``loc="best"`` only minimises the overlap of a legend with the data; :func:`clear_legend`
guarantees none: it tries the corners and edges of the axes and, when every one covers a drawn point
or line, puts the legend outside, to the right of the axes.
"""

from __future__ import annotations

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.collections import LineCollection, PathCollection

__all__ = ["clear_legend", "data_points", "renderer_of", "MARKER"]

MARKER = "time-marker"        # gid of annotation lines (the frame's time) that a legend may cover

_INSIDE = ("upper left", "upper right", "lower left", "lower right", "center left", "center right",
           "upper center", "lower center")


def renderer_of(fig):
    """A renderer for ``fig`` after its layout is done (attaching an Agg canvas if it has none)."""
    if not isinstance(fig.canvas, FigureCanvasAgg):
        FigureCanvasAgg(fig)
    fig.draw_without_rendering()
    return fig.canvas.get_renderer()


def _dense(xy: np.ndarray, step: float = 2.0) -> np.ndarray:
    """Points every ``step`` pixels along a polyline in display coordinates (NaN rows break it)."""
    out = [xy[np.all(np.isfinite(xy), axis=1)]]
    for a, b in zip(xy[:-1], xy[1:]):
        if np.all(np.isfinite(a)) and np.all(np.isfinite(b)):
            n = int(np.hypot(*(b - a)) // step)
            if n > 1:
                s = np.linspace(0, 1, n + 1)[1:-1, None]
                out.append(a + s * (b - a))
    return np.concatenate(out) if out else np.zeros((0, 2))


def data_points(ax) -> np.ndarray:
    """(n, 2) display coordinates of what ``ax`` draws as data: line vertices and the points along
    their segments, error bars, scatter points (spans, filled areas and lines with gid ``MARKER``
    are not counted)."""
    pts = [np.zeros((0, 2))]
    for ln in ax.get_lines():
        if not ln.get_visible() or ln.get_gid() == MARKER:
            continue
        xy = np.asarray(ln.get_xydata(), dtype=float).reshape(-1, 2)
        if len(xy):
            with np.errstate(invalid="ignore", divide="ignore"):
                d = ln.get_transform().transform(xy)
            # markers only (e.g. error-bar caps): the points, not segments between them
            pts.append(d if ln.get_linestyle() in ("None", "none", "", " ") else _dense(d))
    for c in ax.collections:
        if isinstance(c, LineCollection):
            for seg in c.get_segments():
                pts.append(_dense(c.get_transform().transform(np.asarray(seg, float))))
        elif isinstance(c, PathCollection):
            off = np.asarray(c.get_offsets(), dtype=float).reshape(-1, 2)
            if len(off):
                pts.append(c.get_offset_transform().transform(off))
    p = np.concatenate(pts)
    return p[np.all(np.isfinite(p), axis=1)]


def covers(bbox, pts: np.ndarray, pad: float = 4.0) -> bool:
    """Whether any point of ``pts`` (display coordinates) lies inside ``bbox`` grown by ``pad`` pixels."""
    if not len(pts):
        return False
    return bool(np.any((pts[:, 0] >= bbox.x0 - pad) & (pts[:, 0] <= bbox.x1 + pad)
                       & (pts[:, 1] >= bbox.y0 - pad) & (pts[:, 1] <= bbox.y1 + pad)))


def clear_legend(ax, **kwargs):
    """``ax.legend(**kwargs)`` at the first place inside the axes where it covers no data (see the
    module docstring), else outside on the right; returns the legend (None without labelled artists)."""
    handles, labels = ax.get_legend_handles_labels()
    if not handles:
        return None
    renderer = renderer_of(ax.figure)
    pts = data_points(ax)
    for loc in _INSIDE:
        leg = ax.legend(loc=loc, **kwargs)
        if not covers(leg.get_window_extent(renderer), pts):
            return leg
    return ax.legend(loc="upper left", bbox_to_anchor=(1.02, 1.0), borderaxespad=0.0, **kwargs)
