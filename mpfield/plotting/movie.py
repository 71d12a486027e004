"""Movies of a trajectory: one RGB frame per stored field frame (the snapshot drawing + time stamp).

:func:`tissue_frame` renders one frame with Agg into an ``(h, w, 3)`` uint8 array whose sides are
multiples of 16 pixels (what H.264 encoders want); :func:`write_movie` writes frames to a GIF
(Pillow, loops) or an MP4 (imageio-ffmpeg, libx264). Progress is a callback (STYLE H8).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from ._files import replaced_when_done
from .snapshot import draw_tissue

__all__ = ["tissue_frame", "write_movie", "MOVIE_SUFFIXES"]

MOVIE_SUFFIXES = (".gif", ".mp4")
_BLOCK = 16


def frame_size(Lx, Ly, width=640):
    """(width, height) in pixels of a movie frame for an ``Lx × Ly`` domain, multiples of 16."""
    w = max(_BLOCK, int(round(width / _BLOCK)) * _BLOCK)
    h = max(_BLOCK, int(round(w * Ly / Lx / _BLOCK)) * _BLOCK)
    return w, h


def tissue_frame(fields, Lx, Ly, *, time=None, colours=None, path=None, title=None, width=640, dpi=100,
                 removed=None, removed_cells=None):
    """One movie frame: the tissue (as :func:`~mpfield.plotting.snapshot.draw_tissue`) with its time.

    Parameters
    ----------
    fields : (n_cells, Lx, Ly) array_like of float
        Fields of the frame, full lattice, x-major.
    Lx, Ly : int
        Domain size [sites].
    time : float, optional
        Time stamp drawn in the top-left corner.
    colours, path, removed, removed_cells
        As in :func:`~mpfield.plotting.snapshot.draw_tissue`.
    title : str, optional
        Small caption at the bottom.
    width : int
        Frame width [pixels] (rounded to a multiple of 16; the height follows the aspect).
    dpi : int

    Returns
    -------
    rgb : (h, w, 3) ndarray of uint8
    """
    w, h = frame_size(Lx, Ly, width)
    fig = Figure(figsize=(w / dpi, h / dpi), dpi=dpi)
    canvas = FigureCanvasAgg(fig)
    ax = fig.add_axes((0, 0, 1, 1))
    draw_tissue(ax, fields, Lx, Ly, colours=colours, time=time, path=path, removed=removed,
                removed_cells=removed_cells)
    ax.set_axis_off()
    if title:
        ax.text(0.5, 0.01, title, transform=ax.transAxes, ha="center", va="bottom", fontsize=8, zorder=6,
                bbox=dict(boxstyle="round,pad=0.2", fc="white", ec="none", alpha=0.8))
    canvas.draw()
    rgb = np.asarray(canvas.buffer_rgba())[..., :3].copy()
    return rgb


def write_movie(path, frames, fps=10, *, on_frame=None):
    """Write RGB frames to ``path`` (``.gif`` or ``.mp4``).

    Parameters
    ----------
    path : str or Path
        Output; the suffix chooses the format.
    frames : iterable of (h, w, 3) uint8 arrays
        All of the same size (e.g. from :func:`tissue_frame`); consumed lazily for MP4.
    fps : float
        Frames per second.
    on_frame : callable, optional
        Called with 1 after each frame is taken (e.g. ``tqdm.update``).

    Returns
    -------
    n : int
        Number of frames written.
    """
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix not in MOVIE_SUFFIXES:
        raise ValueError(f"movie format {suffix or '(none)'} not supported: use one of {', '.join(MOVIE_SUFFIXES)}")
    if not fps > 0:
        raise ValueError(f"fps must be > 0, got {fps!r}")
    with replaced_when_done(path) as tmp:          # a crash or Ctrl-C leaves no half-written movie
        return _write_frames(tmp, suffix, frames, fps, on_frame)


def _write_frames(path, suffix, frames, fps, on_frame) -> int:
    """Write the frames to ``path`` (GIF or MP4 by ``suffix``); returns their number."""
    import imageio.v2 as iio

    n = 0
    if suffix == ".gif":
        stack = []
        for im in frames:
            stack.append(np.asarray(im, dtype=np.uint8))
            n += 1
            if on_frame is not None:
                on_frame(1)
        if not stack:
            raise ValueError("no frames to write")
        import imageio.v3 as iio3
        # Pillow: duration per frame in ms; loop = 0 repeats forever; no frame merging
        iio3.imwrite(path, np.stack(stack), plugin="pillow", duration=1000.0 / fps, loop=0,
                     optimize=False, disposal=1)
        return n
    writer = iio.get_writer(path, format="FFMPEG", mode="I", fps=fps, codec="libx264",
                            pixelformat="yuv420p", macro_block_size=_BLOCK, quality=8)
    try:
        for im in frames:
            writer.append_data(np.asarray(im, dtype=np.uint8))
            n += 1
            if on_frame is not None:
                on_frame(1)
    finally:
        writer.close()
    if n == 0:
        raise ValueError("no frames to write")
    return n
