"""``mpfield export``: a trajectory as XDMF 3 + HDF5 for ParaView / VTK / meshio, and as a cell table.

- :func:`export_xdmf`: for every chosen frame with fields, the full-lattice fields Σφ, Σφ² and the
  cell-id map (:func:`mpfield.io.compose.compose_fields`) on an explicit quadrilateral mesh (one
  quadrilateral per lattice site, stored once and shared by every step), plus the cell centres as
  a second temporal point set. Two files: ``run.xdmf`` (XML) and ``run.xdmf.h5`` (the arrays).
- :func:`export_cells`: the long table of :meth:`mpfield.io.trajectory.Trajectory.cell_table` as CSV.

Both read a live file (SWMR) on the frames counted when they start. Input errors (a bad frame
spec, no fields, an existing output without ``force``, a directory that cannot be written) raise
:class:`~mpfield.errors.ConfigError` before anything is written; outputs are written under
temporary names in the target directory and renamed when complete, so a failure leaves no
partial file. Layout: docs/output.md ("Export"); sidecar names: :mod:`mpfield.io.schema`.
"""

from __future__ import annotations

import contextlib
import csv
import logging
import math
import os
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path

import h5py
import numpy as np

from ..errors import ConfigError
from . import schema as S
from .compose import CELL_COLUMNS, compose_fields, neighbour_counts
from .trajectory import open_trajectory

logger = logging.getLogger(__name__)

XDMF_SUFFIXES = (".xdmf", ".xmf")
CELLS_SUFFIXES = (".csv",)
SPEC_HELP = ("comma-separated frame indices K and ranges START:STOP[:STEP] (Python slices over the frames; "
             "negative counts from the end), e.g. 0,10,-1 or ::5 or 100:")


# ---- frame selection ----------------------------------------------------------------------------
def parse_frames(spec: str, n_frames: int) -> tuple[np.ndarray, np.ndarray]:
    """Frames named by ``spec`` (:data:`SPEC_HELP`) of a trajectory of ``n_frames`` frames.

    Returns (frames, named): the sorted distinct frame indices, int64, and a bool array, True for
    those named by a single index (which must then exist as asked, e.g. have fields) rather than
    picked by a range. Raises ConfigError naming the bad item and what is allowed.
    """
    def bad(why):
        return ConfigError(f"--frames {spec!r}: {why}; allowed: {SPEC_HELP}")
    picked: dict[int, bool] = {}
    items = [s.strip() for s in str(spec).split(",")]
    for item in items:
        parts = item.split(":")
        try:
            if len(parts) > 3:
                raise ValueError
            ints = [int(p) if p.strip() else None for p in parts]
        except ValueError:
            raise bad(f"'{item}' is not a frame index or range") from None
        if len(ints) == 1:
            if ints[0] is None:
                raise bad("an empty item")
            k = ints[0]
            if not -n_frames <= k < n_frames:
                raise bad(f"frame {k} is out of range, the trajectory has frames 0 .. {n_frames - 1}")
            picked[k % n_frames] = True
            continue
        a, b, c = ints + [None] * (3 - len(ints))
        if c == 0:
            raise bad(f"'{item}' has step 0")
        for k in range(n_frames)[slice(a, b, c)]:
            picked.setdefault(k, False)
    if not picked:
        raise bad(f"selects no frame of the {n_frames}")
    frames = np.array(sorted(picked), np.int64)
    return frames, np.array([picked[int(k)] for k in frames], bool)


def _field_frames(tr, frames, n_frames: int) -> np.ndarray:
    """The frames to export as fields: every frame with fields, or those of ``frames`` (a spec or
    indices; an index named alone must have fields)."""
    ff = tr.field_frames
    ff = ff[ff < n_frames]
    if not len(ff):
        raise ConfigError(f"{tr.path} stores no fields, nothing to export as XDMF: rerun with fields stored, "
                          f"e.g. --set output.fields_every=1 (fields every N frames); --cells needs none")
    if frames is None:
        return ff
    if isinstance(frames, str):
        chosen, named = parse_frames(frames, n_frames)
    else:
        chosen = _indices(frames, n_frames)
        named = np.ones(len(chosen), bool)
    has = np.isin(chosen, ff)
    if np.any(named & ~has):
        k = int(chosen[named & ~has][0])
        near = ff[np.argsort(np.abs(ff - k), kind="stable")[:3]]
        raise ConfigError(f"--frames: frame {k} has no stored fields (output.fields_every); nearest frames "
                          f"with fields: {', '.join(map(str, sorted(near.tolist())))}")
    if not np.any(has):
        raise ConfigError(f"--frames {frames!r} selects no frame with fields; frames with fields: "
                          f"{_short(ff)}")
    return chosen[has]


def _cell_frames(frames, n_frames: int) -> np.ndarray:
    if not n_frames:
        raise ConfigError("the trajectory has no frames yet, nothing to export")
    if frames is None:
        return np.arange(n_frames)
    if isinstance(frames, str):
        return parse_frames(frames, n_frames)[0]
    return _indices(frames, n_frames)


def _indices(frames, n_frames: int) -> np.ndarray:
    """Sorted distinct frame indices from a sequence (negative counts from the end); ConfigError
    when one is out of range or none is given."""
    ks = [int(k) for k in frames]
    bad = [k for k in ks if not -n_frames <= k < n_frames]
    if bad or not ks:
        raise ConfigError(f"frames {bad or ks}: the trajectory has frames 0 .. {n_frames - 1}")
    return np.unique(np.array([k % n_frames for k in ks], np.int64))


def _short(a) -> str:
    a = list(map(int, a))
    return ", ".join(map(str, a[:10])) + (f", ... ({len(a)} in all)" if len(a) > 10 else "")


# ---- outputs: checked first, written under temporary names, renamed when complete -----------------
def _is_hdf5_not_export(p: Path) -> bool:
    """True for an HDF5 file whose ``format`` attribute is not the export's (a run's trajectory or
    checkpoint, a user's own file), which even --force must not overwrite."""
    try:
        if not h5py.is_hdf5(p):
            return False
        with h5py.File(p, "r") as f:
            return f.attrs.get(S.A_FORMAT) not in (S.EXPORT_FORMAT, S.EXPORT_FORMAT.encode())
    except OSError:
        return True                 # an HDF5 signature that cannot be opened: not ours to replace


def _check_outputs(outputs, source: Path, force: bool) -> None:
    src = source.resolve()
    for p in outputs:
        if p.resolve() == src:
            raise ConfigError(f"output {p} is the input trajectory; choose another -o")
        if p.is_dir():
            raise ConfigError(f"output {p} is a directory; give a file name with -o")
        if p.exists() and not force:
            raise ConfigError(f"output {p} exists; use --force to overwrite it")
        if p.is_file() and _is_hdf5_not_export(p):
            raise ConfigError(f"output {p} is an HDF5 file that no export wrote (a trajectory or a checkpoint?); "
                              f"--force replaces only earlier exports: choose another -o")
        if not p.parent.is_dir():
            raise ConfigError(f"output {p}: {p.parent} is not an existing directory")


@contextlib.contextmanager
def _replacing(outputs):
    """Temporary paths beside ``outputs``; renamed over them in order when the block completes,
    removed when it fails. The first temporary file is created at once, so a directory that cannot
    be written is a ConfigError before any work."""
    tmps = [p.with_name(f".{p.name}.{os.getpid()}.tmp") for p in outputs]
    try:
        try:
            tmps[0].touch()
        except OSError as e:
            raise ConfigError(f"cannot write in {outputs[0].parent}: {e.strerror or e}") from None
        yield tmps
        for t, p in zip(tmps, outputs):
            os.replace(t, p)
    finally:
        for t in tmps:
            with contextlib.suppress(OSError):
                t.unlink()


# ---- XDMF ---------------------------------------------------------------------------------------
@dataclass(frozen=True)
class Exported:
    """What an export wrote: files (the XDMF file first, then its HDF5 file; or the CSV) and frames
    (the trajectory frame indices exported)."""
    files: tuple
    frames: np.ndarray


def sidecar_path(xdmf: Path) -> Path:
    """``run.xdmf`` -> ``run.xdmf.h5``: the HDF5 file the XDMF file points to."""
    return xdmf.with_name(xdmf.name + S.X_SUFFIX)


def lattice_mesh(Lx: int, Ly: int) -> tuple[np.ndarray, np.ndarray]:
    """The quadrilateral mesh of the lattice: one quadrilateral per site.

    Returns geometry ((Lx+1)(Ly+1), 2) float64, node (i, j) = row ``i (Ly+1) + j`` at
    ``(i - 1/2, j - 1/2)``, and topology (Lx Ly, 4) int64, the quadrilateral of site (a, b) = row
    ``a Ly + b`` (x-major, as ``field.reshape(-1)``) with its corners counter-clockwise.
    """
    i, j = np.meshgrid(np.arange(Lx + 1), np.arange(Ly + 1), indexing="ij")
    geometry = np.stack([i.ravel() - 0.5, j.ravel() - 0.5], axis=1)
    a, b = np.meshgrid(np.arange(Lx), np.arange(Ly), indexing="ij")
    n0 = (a * (Ly + 1) + b).ravel()
    topology = np.stack([n0, n0 + Ly + 1, n0 + Ly + 2, n0 + 1], axis=1).astype(np.int64)
    return geometry, topology


def _last_centres(com, alive, frames, Lx, Ly) -> np.ndarray:
    """(n, n_cells, 2) centres to draw, wrapped into the lattice's [-1/2, L - 1/2): a living cell's
    centre; a removed cell's last centre while alive (NaN if the file never shows it alive)."""
    com = np.array(com, dtype=np.float64)
    alive = np.asarray(alive, bool)
    last = np.full(com.shape[1:], np.nan)
    out = np.empty((len(frames), *com.shape[1:]))
    L = np.array([Lx, Ly], dtype=np.float64)
    upto = 0
    for r, k in enumerate(frames):
        for f in range(upto, k + 1):
            last[alive[f]] = com[f, alive[f]]
        upto = k + 1
        out[r] = np.mod(last + 0.5, L) - 0.5
    return out


def _item(parent, dims, dtype, ref) -> ET.Element:
    kind = "Float" if np.dtype(dtype).kind == "f" else "Int"
    el = ET.SubElement(parent, "DataItem", Dimensions=" ".join(map(str, dims)), DataType=kind,
                       Precision=str(np.dtype(dtype).itemsize), Format="HDF")
    el.text = ref
    return el


def _grid(parent, name, t, topology, geometry, attributes, h5name) -> None:
    """One uniform grid of a temporal collection: time, topology, geometry, attributes."""
    g = ET.SubElement(parent, "Grid", Name=name, GridType="Uniform")
    ET.SubElement(g, "Time", Value=repr(float(t)))
    kind, n_el, per, dims, path = topology
    top = ET.SubElement(g, "Topology", TopologyType=kind, NumberOfElements=str(n_el), NodesPerElement=str(per))
    _item(top, dims, np.int64, f"{h5name}:/{path}")
    geo = ET.SubElement(g, "Geometry", GeometryType="XY")
    _item(geo, geometry[0], np.float64, f"{h5name}:/{geometry[1]}")
    for name_, center, dims, dtype, path in attributes:
        a = ET.SubElement(g, "Attribute", Name=name_, AttributeType="Vector" if len(dims) == 2 else "Scalar",
                          Center=center)
        _item(a, dims, dtype, f"{h5name}:/{path}")


def export_xdmf(path, out=None, frames=None, *, force=False, on_frame=None) -> Exported:
    """Write ``out`` (default ``<path stem>.xdmf`` beside ``path``) and its HDF5 file
    (:func:`sidecar_path`) for the frames with fields of trajectory ``path``.

    frames: None (every frame with fields), a spec string (:func:`parse_frames`) or frame indices;
    an index named alone must have fields, a range picks those that have. force: overwrite existing
    outputs. on_frame: called with no argument after each exported frame (a progress bar).
    Raises ConfigError (nothing written) on a bad selection, no fields or an output that exists or
    cannot be written; FileNotFoundError / SchemaError for the input as :func:`open_trajectory`.
    """
    path = Path(path)
    out = Path(out) if out is not None else path.with_suffix(XDMF_SUFFIXES[0])
    if out.suffix.lower() not in XDMF_SUFFIXES:
        raise ConfigError(f"-o {out}: an XDMF file must end in {' or '.join(XDMF_SUFFIXES)}")
    side = sidecar_path(out)
    if ":" in side.name:
        raise ConfigError(f"-o {out}: the file name may not contain ':' (XDMF separates file and dataset with it)")
    with open_trajectory(path) as tr:
        n = tr.n_frames                        # a live file: the frames written so far
        chosen = _field_frames(tr, frames, n)
        _check_outputs((out, side), path, force)
        Lx, Ly, N = tr.Lx, tr.Ly, tr.n_cells
        time, step, com, area, alive = tr.time[:n], tr.step[:n], tr.com[:n], tr.area[:n], tr.alive[:n]
        g = tr.neighbour_graph
        count, omega_sum = neighbour_counts(g.offsets, g.pairs, g.omega, N, chosen)
        centres = _last_centres(com, alive, chosen, Lx, Ly)
        geometry, topology = lattice_mesh(Lx, Ly)
        root = ET.Element("Xdmf", Version="3.0")
        domain = ET.SubElement(root, "Domain")
        # meshio's TimeSeriesReader reads the last temporal collection: the fields come last
        cells_coll = ET.SubElement(domain, "Grid", Name="cells", GridType="Collection", CollectionType="Temporal")
        fields_coll = ET.SubElement(domain, "Grid", Name="fields", GridType="Collection", CollectionType="Temporal")
        with _replacing((side, out)) as (tmp_side, tmp_out):
            with h5py.File(tmp_side, "w") as h:
                h.attrs.update({k: v for k, v in tr.f.attrs.items()})
                h.attrs[S.A_FORMAT] = S.EXPORT_FORMAT
                h.attrs[S.X_SOURCE] = str(path.resolve())
                h[S.X_GEOMETRY], h[S.X_TOPOLOGY] = geometry, topology
                h[S.X_TIME], h[S.X_STEP], h[S.X_FRAME] = time[chosen], step[chosen], chosen
                z = dict(compression=S.COMPRESSION, compression_opts=S.COMPRESSION_OPTS, shuffle=True)
                for r, k in enumerate(chosen):
                    k = int(k)
                    phi, origin, shape = tr.box_fields(k)
                    base = f"{S.X_STEP_GROUP}/{k:06d}"
                    for name, a in zip(S.X_FIELDS, compose_fields(phi, origin, shape, Lx, Ly, alive[k])):
                        h.create_dataset(f"{base}/{name}", data=a.reshape(-1), **z)
                    c = f"{base}/{S.X_CENTRES}"
                    for name, a in zip(S.X_CENTRE_DATA, (centres[r], np.arange(N, dtype=np.int32), area[k],
                                                         alive[k].astype(np.int32), count[r].astype(np.int32),
                                                         omega_sum[r])):
                        h[f"{c}/{name}"] = a
                    t = time[k]
                    _grid(fields_coll, f"frame {k}", t,
                          ("Quadrilateral", Lx * Ly, 4, topology.shape, S.X_TOPOLOGY),
                          (geometry.shape, S.X_GEOMETRY),
                          [(name, "Cell", (Lx * Ly,), h[f"{base}/{name}"].dtype, f"{base}/{name}")
                           for name in S.X_FIELDS], side.name)
                    h[f"{c}/vertices"] = np.arange(N, dtype=np.int64).reshape(N, 1)
                    _grid(cells_coll, f"cells {k}", t, ("Polyvertex", N, 1, (N, 1), f"{c}/vertices"),
                          ((N, 2), f"{c}/xy"),
                          [(name, "Node", h[f"{c}/{name}"].shape, h[f"{c}/{name}"].dtype, f"{c}/{name}")
                           for name in S.X_CENTRE_DATA[1:]], side.name)
                    if on_frame is not None:
                        on_frame()
            ET.indent(root)
            ET.ElementTree(root).write(tmp_out, encoding="utf-8", xml_declaration=True)
    logger.info("exported %d frames of %s to %s and %s", len(chosen), path, out, side)
    return Exported((out, side), chosen)


# ---- cell table ---------------------------------------------------------------------------------
def _csv_value(x) -> str:
    """A float exactly (shortest repr that reads back to the same double); NaN as an empty field."""
    return "" if math.isnan(x) else repr(x)


def write_cells_csv(table, fh) -> None:
    """Write a cell table (a dict of the :data:`~mpfield.io.compose.CELL_COLUMNS`) to an open text file:
    a header row, floats exact, NaN (a removed cell's x, y, area; a frame without fields' shape_index)
    empty."""
    w = csv.writer(fh, lineterminator="\n")
    w.writerow(CELL_COLUMNS)
    cols = [table[c].tolist() for c in CELL_COLUMNS]
    floats = [np.asarray(table[c]).dtype.kind == "f" for c in CELL_COLUMNS]
    for row in zip(*cols):
        w.writerow([_csv_value(v) if f else str(v) for v, f in zip(row, floats)])


def export_cells(path, out=None, frames=None, *, shape_index=None, force=False) -> Exported:
    """Write the cell table of trajectory ``path`` as CSV to ``out`` (default ``<path stem>.cells.csv``).

    frames: None (every frame written so far), a spec string (:func:`parse_frames`) or frame
    indices. shape_index: passed to :meth:`~mpfield.io.trajectory.Trajectory.cell_table` (e.g.
    :func:`mpfield.analysis.box_shape_index`; None leaves the column empty). force: overwrite.
    Raises ConfigError (nothing written) on a bad selection or an output that exists or cannot be
    written.
    """
    path = Path(path)
    out = Path(out) if out is not None else path.with_suffix(".cells.csv")
    if out.suffix.lower() not in CELLS_SUFFIXES:
        raise ConfigError(f"-o {out}: the cell table is written as CSV, the file must end in .csv")
    with open_trajectory(path) as tr:
        chosen = _cell_frames(frames, tr.n_frames)
        _check_outputs((out,), path, force)
        with _replacing((out,)) as (tmp,):
            table = tr.cell_table(chosen, shape_index=shape_index)
            with open(tmp, "w", newline="") as fh:
                write_cells_csv(table, fh)
    logger.info("exported %d rows (%d frames) of %s to %s", len(table["t"]), len(chosen), path, out)
    return Exported((out,), chosen)
