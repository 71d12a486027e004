"""Figures and movies (the ``[plot]`` extra): the only place mpfield imports matplotlib.

Functions take arrays and analysis results and return a :class:`matplotlib.figure.Figure` (or RGB
frames); they never read files, except in the two modules whose figures are of a file or a
directory (:mod:`~mpfield.plotting.trajectory`, :mod:`~mpfield.plotting.sweep`). No pyplot: figures
are plain ``Figure`` objects rendered by Agg, so nothing here touches a display or global backend
state.

- :mod:`mpfield.plotting.snapshot`: the tissue with each cell's φ = ½ contour on the periodic
  domain (:func:`draw_tissue`), and the Fig. 2-style figure with MSD(t) and ⟨ΔN_i⟩(t) panels
  (:func:`snapshot_figure`).
- :mod:`mpfield.plotting.movie`: one RGB frame per field frame (:func:`tissue_frame`) and
  :func:`write_movie` (GIF through Pillow, MP4 through imageio-ffmpeg).
- :mod:`mpfield.plotting.trajectory`: the figures and movie frames of a trajectory file
  (:func:`snapshot_of`, :func:`energy_of`, :func:`movie_frames`), which cells they colour
  (:func:`highlights`) and which frame they draw (:func:`pick_frame`).
- :mod:`mpfield.plotting.sweep`: heat maps and curves over a parameter sweep (the data from
  :mod:`mpfield.io.sweep_tables`).

Submodules are imported lazily, so ``import mpfield.plotting`` does not import matplotlib.
"""

__all__ = ["draw_tissue", "snapshot_figure", "tissue_colours", "tissue_frame", "write_movie"]


def __getattr__(name):
    if name in ("draw_tissue", "snapshot_figure", "tissue_colours"):
        from . import snapshot
        return getattr(snapshot, name)
    if name in ("tissue_frame", "write_movie"):
        from . import movie
        return getattr(movie, name)
    raise AttributeError(f"module 'mpfield.plotting' has no attribute {name!r}")
