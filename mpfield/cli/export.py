"""``mpfield export``: the click command over :mod:`mpfield.io.export` (STYLE H10).

Registered on the ``mpfield`` group in :mod:`mpfield.cli`; wrapped with ``cli_errors`` (a bad frame
spec, no fields, an existing or unwritable output: one line, exit 2, nothing written).
"""

from __future__ import annotations

import sys
from pathlib import Path

import click

from ._common import cli_errors, fail

SPEC_HELP = "frame indices and ranges START:STOP[:STEP], comma-separated, e.g. 0,10,-1 or ::5"


@click.command()
@click.argument("path", metavar="OUT.h5", type=click.Path(path_type=Path))
@click.option("--xdmf", is_flag=True, help="fields (sum phi, sum phi^2, cell-id map) and cell centres as "
              "XDMF 3 + HDF5 for ParaView / VTK / meshio (default output <OUT>.xdmf and <OUT>.xdmf.h5)")
@click.option("--cells", is_flag=True, help="one row per cell per frame as CSV: t, step, cell, x, y (unwrapped), "
              "area, alive, n_neighbours, shape_index (default output <OUT>.cells.csv)")
@click.option("-o", "--out", type=click.Path(path_type=Path), help="output file (with one of --xdmf, --cells)")
@click.option("--frames", metavar="SPEC", help=f"frames to export (default: every frame; --xdmf: every frame "
              f"with fields): {SPEC_HELP}")
@click.option("--force", is_flag=True, help="overwrite existing outputs")
@cli_errors
def export(path, xdmf, cells, out, frames, force):
    """Export a trajectory for ParaView (--xdmf) or as a table of cells (--cells); also while it runs."""
    from tqdm import tqdm
    from ..analysis import box_shape_index
    from ..io import export as ex
    if not (xdmf or cells):
        fail("mpfield export needs --xdmf (fields for ParaView) or --cells (the cell table), or both", 2)
    if xdmf and cells and out is not None:
        fail("-o names one output: give it with --xdmf or with --cells, not both", 2)
    if xdmf:
        with tqdm(unit="frame", file=sys.stderr, disable=None, leave=False) as bar:
            done = ex.export_xdmf(path, out, frames, force=force, on_frame=bar.update)
        click.echo(f"wrote {done.files[0]} and {done.files[1]} ({len(done.frames)} frames)", err=True)
    if cells:
        done = ex.export_cells(path, out, frames, shape_index=box_shape_index, force=force)
        click.echo(f"wrote {done.files[0]} ({len(done.frames)} frames)", err=True)
