"""The picture of docs/output.md ("Export"): a frame's cell-id map as ParaView shows it, beside
``mpfield plot``'s snapshot of the same frame.

    mpfield run configs/extrusion_demo.toml
    python docs/gen_export_figure.py extrusion_demo.h5 --frame 30      # the run writes it in the current directory

``mpfield export --xdmf`` writes the frame to a temporary directory; VTK's XDMF reader (the one
ParaView builds on) reads it back and renders the exported ``cell_id`` field off screen, with the
exported cell centres (removed cells left out) on top: docs/figures/export_vtk_cell_id.png. The
snapshot is ``mpfield plot --frame``: docs/figures/export_plot_snapshot.png. Both are rewritten as
palette PNGs (benchmarks/paper/compact_png.py). Needs ``pip install vtk '.[plot]'``.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
from pathlib import Path

import numpy as np

FIGURES = Path(__file__).resolve().parent / "figures"


def render_cell_id(xdmf: Path, t: float, png: Path, width: int = 600) -> None:
    """Render the exported cell-id map at time t with VTK off screen (categorical colours, no cell
    grey) and the living cells' centres as black points."""
    from vtkmodules.vtkCommonCore import vtkLookupTable
    from vtkmodules.vtkCommonDataModel import vtkCompositeDataSet
    from vtkmodules.vtkFiltersCore import vtkThreshold
    from vtkmodules.vtkFiltersGeneral import vtkVertexGlyphFilter
    from vtkmodules.vtkIOImage import vtkPNGWriter
    from vtkmodules.vtkIOXdmf2 import vtkXdmfReader
    from vtkmodules.vtkRenderingCore import (vtkActor, vtkDataSetMapper, vtkRenderer, vtkRenderWindow,
                                             vtkWindowToImageFilter)
    import vtkmodules.vtkRenderingOpenGL2  # noqa: F401  (the render window implementation)
    r = vtkXdmfReader()
    r.SetFileName(str(xdmf))
    r.UpdateTimeStep(t)
    out = r.GetOutputDataObject(0)
    blocks = {out.GetMetaData(b).Get(vtkCompositeDataSet.NAME()): out.GetBlock(b) for b in range(out.GetNumberOfBlocks())}
    grid, cells = blocks["fields"], blocks["cells"]
    n = cells.GetNumberOfPoints()
    lut = vtkLookupTable()
    lut.SetNumberOfTableValues(n + 1)
    lut.SetTableRange(-1, n - 1)
    lut.SetTableValue(0, 0.85, 0.85, 0.85, 1.0)                       # -1: no cell above 1/2
    import matplotlib
    cmap = matplotlib.colormaps["tab20"]
    for i in range(n):
        lut.SetTableValue(i + 1, *cmap(i % 20)[:3], 1.0)
    lut.Build()
    m = vtkDataSetMapper()
    m.SetInputData(grid)
    m.SetScalarModeToUseCellFieldData()
    m.SelectColorArray("cell_id")
    m.SetLookupTable(lut)
    m.SetScalarRange(-1, n - 1)
    m.SetColorModeToMapScalars()
    field = vtkActor()
    field.SetMapper(m)
    live = vtkThreshold()                                         # the removed cells' points left out
    live.SetInputData(cells)
    live.SetInputArrayToProcess(0, 0, 0, 0, "alive")
    live.SetUpperThreshold(0.5)                                   # keep alive above 1/2
    live.SetThresholdFunction(vtkThreshold.THRESHOLD_UPPER)
    dots = vtkVertexGlyphFilter()
    dots.SetInputConnection(live.GetOutputPort())
    pm = vtkDataSetMapper()
    pm.SetInputConnection(dots.GetOutputPort())
    pm.ScalarVisibilityOff()
    points = vtkActor()
    points.SetMapper(pm)
    points.GetProperty().SetColor(0, 0, 0)
    points.GetProperty().SetPointSize(7)
    points.SetPosition(0, 0, 0.5)                                 # above the field's plane (z = 0)
    ren = vtkRenderer()
    ren.SetBackground(1, 1, 1)
    ren.AddActor(field)
    ren.AddActor(points)
    x0, x1, y0, y1, _, _ = grid.GetBounds()
    win = vtkRenderWindow()
    win.SetOffScreenRendering(1)
    win.AddRenderer(ren)
    win.SetSize(width, int(round(width * (y1 - y0) / (x1 - x0))))
    cam = ren.GetActiveCamera()
    cam.ParallelProjectionOn()
    cam.SetFocalPoint((x0 + x1) / 2, (y0 + y1) / 2, 0)
    cam.SetPosition((x0 + x1) / 2, (y0 + y1) / 2, 1)
    cam.SetViewUp(0, 1, 0)
    cam.SetParallelScale((y1 - y0) / 2)
    win.Render()
    grab = vtkWindowToImageFilter()
    grab.SetInput(win)
    grab.Update()
    w = vtkPNGWriter()
    w.SetFileName(str(png))
    w.SetInputConnection(grab.GetOutputPort())
    w.Write()


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("trajectory", type=Path)
    ap.add_argument("--frame", type=int, default=-1)
    ap.add_argument("--out-dir", type=Path, default=FIGURES)
    a = ap.parse_args(argv)
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
    from benchmarks.paper.compact_png import compact_png
    from mpfield import open_trajectory
    from mpfield.plotting.trajectory import snapshot_of
    from mpfield.io.export import export_xdmf
    with open_trajectory(a.trajectory) as tr:
        k = a.frame % tr.n_frames
        t = float(tr.time[k])
    vtk_png, plot_png = a.out_dir / "export_vtk_cell_id.png", a.out_dir / "export_plot_snapshot.png"
    with tempfile.TemporaryDirectory() as d:
        xdmf = Path(d) / "frame.xdmf"
        export_xdmf(a.trajectory, xdmf, [k])
        render_cell_id(xdmf, t, vtk_png)
    snapshot_of(a.trajectory, k).savefig(plot_png, dpi=80)
    for p in (vtk_png, plot_png):
        old, new = compact_png(str(p))
        print(f"{p}: frame {k} (t = {t:g}), {new} bytes (was {old})")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
