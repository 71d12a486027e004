"""Reading self-describing HDF5 trajectories: :func:`open_trajectory` and :class:`Trajectory`.

A reader can follow a run while it is going (the writer, :mod:`mpfield.io.writer`, flushes after
every frame in SWMR mode). A file left by a killed writer keeps HDF5's "open for writing" flag:
:func:`open_trajectory` opens it with ``h5py.File(path, "r", swmr=True)``. Layout:
:mod:`mpfield.io.schema`, docs/output.md.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import h5py
import numpy as np

from ..errors import SchemaError
from . import schema as S
from .compose import CellTable, cell_rows, neighbour_counts
from .h5safe import open_read, read_dataset
from .lock import holder as lock_holder


@dataclass(frozen=True)
class CSR:
    """A per-frame list of pairs: rows ``offsets[f]:offsets[f+1]`` of ``pairs`` and ``omega``.

    offsets (n_frames + 1,) int64; pairs (n_rows, 2) int32, i < j; omega (n_rows,) float64 [energy].
    """
    offsets: np.ndarray
    pairs: np.ndarray
    omega: np.ndarray

    def __getitem__(self, frame: int) -> tuple[np.ndarray, np.ndarray]:
        a, b = int(self.offsets[frame]), int(self.offsets[frame + 1])
        return self.pairs[a:b], self.omega[a:b]


@dataclass(frozen=True)
class Extrusions:
    """The cells removed from the tissue (``events/extrusions``), in order; empty for a file that
    has none (or predates schema 3).

    step (n,) int64 steps taken at the removal; time (n,) float64 [time]; cell (n,) int32; area (n,)
    float64 [sites^2] at the removal; offsets (n + 1,) int64 and neighbours (m,) int32: extrusion e's
    neighbours are ``neighbours[offsets[e]:offsets[e+1]]``.
    """
    step: np.ndarray
    time: np.ndarray
    cell: np.ndarray
    area: np.ndarray
    offsets: np.ndarray
    neighbours: np.ndarray

    def __len__(self) -> int:
        return len(self.step)

    def neighbours_of(self, e: int) -> np.ndarray:
        """The neighbours of extrusion ``e`` (0 .. len - 1) when it was removed; IndexError naming
        the range otherwise (a run without extrusions has none)."""
        n = len(self.offsets) - 1
        if not -n <= e < n:
            raise IndexError(f"extrusion {e} does not exist: this run has {n} extrusion{'s' if n != 1 else ''}"
                             + (f" (0 .. {n - 1})" if n else ""))
        e = e % n
        return self.neighbours[int(self.offsets[e]):int(self.offsets[e + 1])]

    @classmethod
    def empty(cls) -> "Extrusions":
        return cls(np.zeros(0, np.int64), np.zeros(0), np.zeros(0, np.int32), np.zeros(0),
                   np.zeros(1, np.int64), np.zeros(0, np.int32))


class _Checked:
    """A dataset whose reads turn HDF5 errors (a failed Fletcher-32 checksum, a damaged chunk) into one
    SchemaError line naming the file and dataset, instead of returning or hiding damaged data."""

    def __init__(self, ds: h5py.Dataset, path: Path):
        self._d, self._path = ds, path

    def __getattr__(self, name):
        return getattr(self._d, name)

    def __getitem__(self, sel):
        return read_dataset(self._d, sel, self._path)


class Trajectory:
    """Read access to one frame group of a trajectory file (see :func:`open_trajectory`).

    Every property reads the file afresh (after an SWMR refresh), sized by the number of frames in
    ``time``, so it is consistent while a run is still writing. Use as a context manager or call
    :meth:`close`.

    ``box_size`` is ``"auto"`` (adaptive boxes) or the fixed side B; ``schema_version`` the file's
    layout version (files of schema 1, square B x B boxes without ``fields/shape``, read the same).
    """

    def __init__(self, f: h5py.File, group: str = S.MAIN, *, owner: bool = True):
        self.f, self.group, self._owner = f, group, owner
        self.path = Path(f.filename)
        a = f.attrs
        self.n_cells = int(a[S.A_N_CELLS])
        box = a[S.A_BOX]
        box = box.decode() if isinstance(box, bytes) else box
        self.box_size = "auto" if isinstance(box, str) and box == "auto" else int(box)
        self.Lx, self.Ly = int(a[S.A_LX]), int(a[S.A_LY])
        self.schema_version = int(a[S.A_SCHEMA])

    @property
    def box_auto(self) -> bool:
        """True when the run had adaptive boxes (``box.size = "auto"``)."""
        return self.box_size == "auto"

    # ---- plumbing -----------------------------------------------------------------------------
    def _ds(self, name: str) -> "_Checked":
        path = name if name.startswith("/") else S.group_path(self.group, name)
        try:
            ds = self.f[path]
            ds.refresh()
        except KeyError:
            raise SchemaError(f"{self.path}: dataset {path} is missing (damaged or not written by mpfield)") from None
        except (OSError, RuntimeError) as e:
            raise SchemaError(f"{self.path}: dataset {path} is damaged ({' '.join(str(e).split())[:160]})") from None
        return _Checked(ds, self.path)

    def _rows(self, name: str, n: int) -> np.ndarray:
        return self._ds(name)[:n]

    def close(self) -> None:
        if self._owner and self.f.id.valid:
            self.f.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    def __repr__(self):
        return f"<Trajectory {str(self.path)!r}{' ' + self.group if self.group else ''}: " \
               f"{self.n_frames} frames, {self.status}>"

    # ---- metadata -----------------------------------------------------------------------------
    @property
    def attrs(self) -> dict:
        """Root attributes (schema_version, config, versions, init source, ...)."""
        return {k: (v.decode() if isinstance(v, bytes) else v) for k, v in self.f.attrs.items()}

    @property
    def config_text(self) -> str:
        """The resolved TOML the run was made with (without output.path)."""
        return str(self.f.attrs[S.A_CONFIG])

    @property
    def config(self):
        """The run's :class:`mpfield.Config`."""
        from ..config import Config
        return Config.from_toml_text(self.config_text, source=f"{self.path}:config")

    @property
    def status(self) -> str:
        """``running``, ``complete`` or ``failed: <reason>`` as stored."""
        ds = self._ds("/" + S.STATUS)
        return bytes(ds[()]).rstrip(b"\0").decode("utf-8", "replace")

    @property
    def run_state(self) -> str:
        """``complete``, ``failed``, ``running`` (a live process holds the lock) or ``interrupted``."""
        st = self.status
        if st == S.STATUS_COMPLETE:
            return S.STATUS_COMPLETE
        if st.startswith(S.STATUS_FAILED):
            return S.STATUS_FAILED
        return S.STATUS_RUNNING if lock_holder(self.path) is not None else S.RUN_INTERRUPTED

    def describe(self) -> str:
        """A human-readable summary (``mpfield info``): run state, frames, time range, versions, config."""
        a = self.attrs
        st = self.run_state
        lines = [f"file:        {self.path}",
                 f"state:       " + (self.status if st == S.STATUS_FAILED else st)]      # "failed: step ..."
        n, t = self.n_frames, self.time
        rng = f"t = {t[0]:.6g} .. {t[-1]:.6g}" if n else "no frames yet"
        lines += [f"frames:      {n} ({rng}), {len(self.field_frames)} with fields",
                  f"cells:       {self.n_cells} in {self.Lx} x {self.Ly}, dt = {a.get(S.A_DT)}",
                  f"boxes:       {self.describe_boxes()}"]
        ex = self.extrusions
        if S.EXTRUSIONS not in self.f:
            lines.append(f"extrusions:  none recorded (schema {a.get(S.A_SCHEMA)} file)")
        else:
            shown = ", ".join(f"t = {t:.6g} (cell {c})" for t, c in zip(ex.time[:10], ex.cell[:10]))
            lines.append(f"extrusions:  {len(ex)}" + (f": {shown}" if len(ex) else "")
                         + (" ..." if len(ex) > 10 else ""))
        eq = self.equilibration
        if eq is not None:
            te = eq.time
            lines.append(f"equilibration frames: {eq.n_frames}"
                         + (f" (t = {te[0]:.6g} .. {te[-1]:.6g})" if eq.n_frames else ""))
        lines += [f"seed:        {a.get(S.A_SEED)}",
                  f"created:     {a.get(S.A_CREATED)}",
                  f"command:     {a.get(S.A_COMMAND)}"]
        if a.get(S.A_RESUMED):
            lines.append(f"resumed:     {', '.join(str(a[S.A_RESUMED]).splitlines())}")
        if a.get(S.A_INIT_FROM):
            lines.append(f"init from:   {a[S.A_INIT_FROM]} ({a.get(S.A_INIT_KIND)}, frame {a.get(S.A_INIT_FRAME)}, "
                         f"config sha256 {str(a.get(S.A_INIT_SHA))[:12]})")
        lines += [f"schema:      {a.get(S.A_SCHEMA)}",
                  f"versions:    mpfield {a.get(S.A_VERSION)}, " + ", ".join(
                      f"{k.replace('_version', '')} {a.get(k)}" for k in S.VERSION_ATTRS),
                  f"cpu:         {a.get(S.A_CPU)}",
                  f"config sha256: {a.get(S.A_CONFIG_SHA)}",
                  "config:"]
        lines += ["    " + line for line in self.config_text.rstrip().splitlines()]
        return "\n".join(lines)

    def describe_boxes(self) -> str:
        """``fixed 32 x 32`` or ``auto, 28..36 x 32..40 sites at frame 18 (the last with fields)``."""
        if not self.box_auto:
            return f"fixed {self.box_size} x {self.box_size}"
        ff = self.field_frames
        if not len(ff):
            return "auto (no frame with fields yet)"
        shape = self.box_shapes(int(ff[-1]))
        gone = int(np.all(shape == 0, axis=1).sum())        # removed cells' 0 x 0 boxes
        if gone == len(shape):
            return f"auto, every cell removed at frame {int(ff[-1])} (the last with fields)"
        live = shape[~np.all(shape == 0, axis=1)]
        lo, hi = live.min(axis=0), live.max(axis=0)
        span = [f"{a}" if a == b else f"{a}..{b}" for a, b in zip(lo, hi)]
        return (f"auto, {span[0]} x {span[1]} sites at frame {int(ff[-1])} (the last with fields)"
                + (f"; {gone} removed cell{'s' if gone > 1 else ''} 0 x 0" if gone else ""))

    @property
    def equilibration(self) -> "Trajectory | None":
        """The frames at negative times (``[output] equilibration_frames``), or None."""
        if self.group or S.EQUILIBRATION not in self.f:
            return None
        return Trajectory(self.f, S.EQUILIBRATION, owner=False)

    # ---- per-frame data -----------------------------------------------------------------------
    @property
    def n_frames(self) -> int:
        return int(self._ds(S.TIME).shape[0])

    @property
    def time(self) -> np.ndarray:
        """(n_frames,) float64 [time]."""
        return self._ds(S.TIME)[:]

    @property
    def step(self) -> np.ndarray:
        """(n_frames,) int64 step indices."""
        return self._rows(S.STEP, self.n_frames)

    @property
    def com(self) -> np.ndarray:
        """(n_frames, n_cells, 2) float64 [sites], unwrapped centres of mass."""
        return self._rows(S.COM, self.n_frames)

    @property
    def area(self) -> np.ndarray:
        """(n_frames, n_cells) float64 [sites^2]."""
        return self._rows(S.AREA, self.n_frames)

    @property
    def alive(self) -> np.ndarray:
        """(n_frames, n_cells) bool: False from a cell's removal (extrusion) on; all True in a file of
        schema 1 or 2 (which had no removals)."""
        n = self.n_frames
        if S.group_path(self.group, S.ALIVE_DATASET) not in self.f:
            return np.ones((n, self.n_cells), bool)
        return self._rows(S.ALIVE_DATASET, n).astype(bool)

    @property
    def extrusions(self) -> Extrusions:
        """Every removal of the run (also those during equilibration): see :class:`Extrusions`."""
        if S.EXTRUSIONS not in self.f:
            return Extrusions.empty()
        ds = {spec.name: self._ds("/" + spec.name) for spec in S.EVENT_DATASETS}
        n = int(ds[S.EXTRUSION_TIME].shape[0])             # written last: every other row is complete
        off = ds[S.EXTRUSION_OFFSETS][:n + 1]
        return Extrusions(ds[S.EXTRUSION_STEP][:n], ds[S.EXTRUSION_TIME][:n], ds[S.EXTRUSION_CELL][:n],
                          ds[S.EXTRUSION_AREA][:n], off, ds[S.EXTRUSION_NEIGHBOURS][:int(off[-1])])

    @property
    def energy(self) -> dict[str, np.ndarray]:
        """Free-energy terms ch, area, rep, adh, total: each (n_frames,) float64 [energy]."""
        n = self.n_frames
        return {t: self._rows(S.energy_path(t), n) for t in S.ENERGY_TERMS}

    def _csr(self, name: str) -> CSR:
        n = self.n_frames
        off = self._rows(S.csr_path(name, S.OFFSETS), n + 1)
        m = int(off[-1])
        return CSR(off, self._rows(S.csr_path(name, S.PAIRS), m), self._rows(S.csr_path(name, S.OMEGA), m))

    def _csr_rows(self, name: str, frame: int) -> tuple[np.ndarray, np.ndarray]:
        """pairs and omega of one frame of the CSR group ``name`` (frame already an index)."""
        off = self._ds(S.csr_path(name, S.OFFSETS))[frame:frame + 2]
        a, b = int(off[0]), int(off[1])
        return self._ds(S.csr_path(name, S.PAIRS))[a:b], self._ds(S.csr_path(name, S.OMEGA))[a:b]

    @property
    def offsets(self) -> np.ndarray:
        """(n_frames + 1,) int64 CSR offsets into :attr:`pairs` / :attr:`omega`."""
        return self._rows(S.csr_path(S.NEIGHBOURS, S.OFFSETS), self.n_frames + 1)

    @property
    def pairs(self) -> np.ndarray:
        """(n_pairs_total, 2) int32 geometric neighbour pairs of every frame (CSR rows)."""
        return self._csr(S.NEIGHBOURS).pairs

    @property
    def omega(self) -> np.ndarray:
        """(n_pairs_total,) float64 [energy], aligned with :attr:`pairs`."""
        return self._csr(S.NEIGHBOURS).omega

    @property
    def neighbour_graph(self) -> CSR:
        """offsets, pairs, omega of the neighbour graph in one consistent read."""
        return self._csr(S.NEIGHBOURS)

    @property
    def pins(self) -> CSR:
        """Active pins per frame: offsets (n_frames + 1,), pairs (n_rows, 2), omega (n_rows,)."""
        return self._csr(S.PINS)

    def neighbours(self, frame: int) -> tuple[np.ndarray, np.ndarray]:
        """pairs (n_pairs, 2) int32 and omega (n_pairs,) float64 of one frame."""
        frame = self._frame_index(frame)
        return self._csr_rows(S.NEIGHBOURS, frame)

    def pins_at(self, frame: int) -> tuple[np.ndarray, np.ndarray]:
        """Active pins of one frame: pairs (n_pins, 2) int32, omega (n_pins,) float64."""
        frame = self._frame_index(frame)
        return self._csr_rows(S.PINS, frame)

    def cell_table(self, frames=None, shape_index=None) -> CellTable:
        """One row per cell per frame: t, step, cell, x, y (unwrapped), area, alive, n_neighbours,
        shape_index (:data:`~mpfield.io.compose.CELL_COLUMNS`; what ``mpfield export --cells`` writes).

        frames: frame indices (default every frame counted now: a live file gives the frames already
        written). shape_index: a function ``(phi, shape) -> (n_cells,) q`` of one frame's boxes, e.g.
        :func:`mpfield.analysis.box_shape_index` (analysis lies above this layer, so it is passed in);
        None, or a frame without fields: NaN. Removed cells have alive 0 and NaN x, y, area.
        Returns a :class:`~mpfield.io.compose.CellTable` (a dict of arrays; ``.to_pandas()``).
        """
        n = self.n_frames
        frames = np.arange(n) if frames is None else np.array([self._frame_index(f) for f in frames], np.int64)
        g, ff = self.neighbour_graph, self.field_frames
        count, _ = neighbour_counts(g.offsets, g.pairs, g.omega, self.n_cells, frames)
        q = np.full((len(frames), self.n_cells), np.nan)
        if shape_index is not None:
            for r in np.flatnonzero(np.isin(frames, ff)):
                phi, _, shape = self.box_fields(int(frames[r]))
                q[r] = shape_index(phi, shape)
        return cell_rows(frames, self.time, self.step, self.com, self.area, self.alive, count, q)

    def _frame_index(self, frame: int) -> int:
        n = self.n_frames
        f = int(frame)
        if f < 0:
            f += n
        if not 0 <= f < n:
            raise IndexError(f"frame {frame} out of range: the trajectory has {n} frames")
        return f

    # ---- fields -------------------------------------------------------------------------------
    @property
    def field_frames(self) -> np.ndarray:
        """(n_field_frames,) int64: indices of the frames that store fields."""
        fr = self._ds(S.FIELDS_FRAME)[:]
        return fr[fr < self.n_frames]

    def _field_row(self, frame: int) -> int:
        frame = self._frame_index(frame)
        ff = self.field_frames
        hit = np.flatnonzero(ff == frame)
        if not len(hit):
            raise KeyError(f"frame {frame} has no stored fields (output.fields_every); "
                           f"frames with fields: {ff.tolist()[:20]}{' ...' if len(ff) > 20 else ''}")
        return int(hit[0])

    def _shape_row(self, k: int) -> np.ndarray:
        name = S.group_path(self.group, S.SHAPE_DATASET)
        if name in self.f:
            return self._ds(S.SHAPE_DATASET)[k]
        side = self._ds(S.FIELDS_PHI).shape[2:]           # schema 1: every box B x B
        return np.tile(np.array(side, np.int64), (self.n_cells, 1))

    def box_shapes(self, frame: int) -> np.ndarray:
        """(n_cells, 2) int64: every cell's box sides (sx, sy) in one frame with fields."""
        return self._shape_row(self._field_row(frame))

    def box_fields(self, frame: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Box fields, origins and sides of one frame: phi (n_cells, Mx, My) float32, zero-padded to
        the frame's largest sides (cell i's box is ``phi[i, :sx, :sy]``, 0 outside), origin
        (n_cells, 2) int64 and shape (n_cells, 2) int64 ``(sx, sy)``."""
        k = self._field_row(frame)
        shape = self._shape_row(k)
        mx, my = int(shape[:, 0].max()), int(shape[:, 1].max())
        return self._ds(S.FIELDS_PHI)[k, :, :mx, :my], self._ds(S.FIELDS_ORIGIN)[k], shape

    def boxes(self, frame: int) -> tuple[np.ndarray, np.ndarray]:
        """Box fields phi (n_cells, Mx, My) float32 (zero-padded, see :meth:`box_fields`) and origins
        (n_cells, 2) int64 of one frame. Fixed boxes: Mx = My = B."""
        phi, origin, _ = self.box_fields(frame)
        return phi, origin

    def fields(self, frame: int) -> np.ndarray:
        """(n_cells, Lx, Ly) float64 fields of one frame on the full lattice, x-major (float32 values)."""
        from ..engine.boxes import to_lattice
        phi, origin, shape = self.box_fields(frame)
        return to_lattice(phi.astype(np.float64), origin, self.Lx, self.Ly, shape)


def open_trajectory(path) -> Trajectory:
    """Open a trajectory for reading (also while its run is going, or after it was killed).

    Reads every schema in :data:`~mpfield.io.schema.READABLE_SCHEMAS` (schema 1: square boxes of
    one size). Raises SchemaError when the file is not an mpfield trajectory of such a version, and
    FileNotFoundError when it does not exist.
    """
    path = Path(path)
    if not path.exists():
        raise FileNotFoundError(f"no such trajectory: {path}")
    if path.is_dir():
        from .sweep_layout import run_output
        raise SchemaError(f"{path} is a directory, not a trajectory file (the runs of a sweep directory "
                          f"are {run_output(path, '<id>')})")
    f = open_read(path)       # bounded wait; SchemaError for a truncated or damaged file
    try:
        fmt = f.attrs.get(S.A_FORMAT)
        ver = f.attrs.get(S.A_SCHEMA)
        if fmt != S.TRAJECTORY_FORMAT:
            raise SchemaError(f"{path}: not an mpfield trajectory (format attribute {fmt!r}, "
                              f"expected {S.TRAJECTORY_FORMAT!r})")
        if ver is None or int(ver) not in S.READABLE_SCHEMAS:
            shown = int(ver) if isinstance(ver, (int, np.integer)) else repr(ver)
            raise SchemaError(f"{path}: schema_version {shown}, this mpfield reads "
                              f"{', '.join(map(str, S.READABLE_SCHEMAS))}")
        tr = Trajectory(f)
        tr.status                                   # the status dataset exists and reads
        return tr
    except (KeyError, ValueError, TypeError, OSError, RuntimeError) as e:
        f.close()
        what = f"attribute {e.args[0]!r}" if isinstance(e, KeyError) and e.args else " ".join(str(e).split())[:160]
        raise SchemaError(f"{path}: claims the mpfield trajectory format but is incomplete or damaged "
                          f"({what}); it cannot be read") from None
    except BaseException:
        f.close()
        raise
