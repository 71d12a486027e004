"""Writing self-describing HDF5 trajectories: :class:`Frame` and :class:`TrajectoryWriter`.

The writer creates every dataset before the first frame, switches the file to SWMR mode and flushes
after every frame, so a killed run leaves a readable file holding every frame written so far, and a
reader (:func:`mpfield.io.trajectory.open_trajectory`, ``mpfield analyse``) can follow a run while it
is going. The run status is a fixed-size string dataset rewritten in place. Layout:
:mod:`mpfield.io.schema`, docs/output.md.

A file left by a killed writer keeps HDF5's "open for writing" flag; resuming the run rebuilds the
file (:meth:`TrajectoryWriter.resume`).
"""

from __future__ import annotations

import errno
import os
import shutil
from dataclasses import dataclass
from pathlib import Path

import h5py
import numpy as np

from ..errors import SchemaError
from . import schema as S
from .h5safe import close_after_error, discard, open_read, read_dataset, writing


@dataclass
class Frame:
    """One output frame, as arrays.

    time [time], step; com (n_cells, 2) float64 [sites]; area (n_cells,) float64 [sites^2];
    energy: dict of the :data:`~mpfield.io.schema.ENERGY_TERMS` [energy];
    pairs (n_pairs, 2) int, i < j; omega (n_pairs,) float64 [energy];
    pin_pairs (n_pins, 2) int, i < j; pin_omega (n_pins,) float64 [energy];
    phi (n_cells, Mx, My) box fields (stored as float32), origin (n_cells, 2) int64 and shape
    (n_cells, 2) int64 box sides, or None when the frame stores no fields. Cell i's box is
    ``phi[i, :shape[i, 0], :shape[i, 1]]`` and phi must be 0 outside it (a zero-padded buffer, as
    :meth:`mpfield.Simulation.boxes`); shape None: every box is the whole slice (Mx, My); a removed
    cell's box is 0 x 0. alive (n_cells,) bool, False for a removed cell (None: every cell alive).
    """
    time: float
    step: int
    com: np.ndarray
    area: np.ndarray
    energy: dict
    pairs: np.ndarray
    omega: np.ndarray
    pin_pairs: np.ndarray
    pin_omega: np.ndarray
    phi: np.ndarray | None = None
    origin: np.ndarray | None = None
    shape: np.ndarray | None = None
    alive: np.ndarray | None = None


def _empty_counts(groups) -> dict[str, int]:
    out = {S.count_key(g, c): 0 for g in groups for c in S.COUNTERS}
    out.update({c: 0 for c in S.EVENT_COUNTERS})
    return out


def _chunk_side(box) -> int:
    """Chunk side of the box axes: a fixed box side, or :data:`~mpfield.io.schema.DEFAULT_CHUNK_SIDE`."""
    if isinstance(box, (bytes, str)):
        return S.DEFAULT_CHUNK_SIDE
    return max(1, int(box))


def _window_mask(shape: np.ndarray, Mx: int, My: int) -> np.ndarray:
    """(n_cells, Mx, My) bool: True on each cell's window ``[:sx, :sy]``."""
    shape = np.asarray(shape, dtype=np.int64)
    a, b = np.arange(Mx), np.arange(My)
    return (a[None, :, None] < shape[:, 0, None, None]) & (b[None, None, :] < shape[:, 1, None, None])


def _frame_boxes(frame: Frame, n_cells: int) -> tuple[np.ndarray, np.ndarray]:
    """The frame's box fields cut to its largest sides (float32) and its shapes; ValueError when
    the shapes do not fit phi or phi is not 0 outside the windows."""
    phi = np.asarray(frame.phi)
    if phi.ndim != 3 or phi.shape[0] != n_cells:
        raise ValueError(f"frame phi has shape {phi.shape}, expected ({n_cells}, Mx, My)")
    if frame.shape is None:
        shape = np.tile(np.array(phi.shape[1:], np.int64), (n_cells, 1))
    else:
        shape = np.asarray(frame.shape, dtype=np.int64).reshape(n_cells, 2)
    removed = np.all(shape == 0, axis=1)                      # a removed cell: a 0 x 0 box
    if (np.any((shape < 1) & ~removed[:, None]) or np.any(shape[:, 0] > phi.shape[1])
            or np.any(shape[:, 1] > phi.shape[2])):
        raise ValueError(f"frame box shapes do not fit its phi buffer {phi.shape[1:]}")
    mx, my = int(shape[:, 0].max()), int(shape[:, 1].max())
    inside = phi[:, :mx, :my]
    if np.any(phi[:, mx:, :]) or np.any(phi[:, :, my:]) or np.any(inside[~_window_mask(shape, mx, my)]):
        raise ValueError("frame phi is not 0 outside the box windows given by its shape")
    return inside.astype(np.float32), shape


def _check_room_for_rebuild(path: Path) -> None:
    """OSError (EFBIG / ENOSPC, a write failure) before a resume rebuilds ``path`` into a copy beside it
    where that copy cannot fit: a file-size limit (``ulimit -f``) or free space below the file's size
    (the copy holds the checkpoint's rows, about as much). HDF5 can crash tearing down a copy whose
    write failed, so the common cases are answered before it starts."""
    need = os.path.getsize(path)
    try:
        import resource
        limit = resource.getrlimit(resource.RLIMIT_FSIZE)[0]
    except (ImportError, OSError, ValueError):
        limit = -1
    if limit != -1 and limit < need and limit != getattr(resource, "RLIM_INFINITY", -1):
        raise OSError(errno.EFBIG, f"{os.strerror(errno.EFBIG)} (the file-size limit, ulimit -f, is {limit} bytes; "
                      f"rebuilding the trajectory for the resume needs about {need})")
    try:
        free = shutil.disk_usage(path.parent).free
    except OSError:
        return
    if free < need:
        raise OSError(errno.ENOSPC, f"{os.strerror(errno.ENOSPC)} ({free} bytes free in {path.parent}; "
                      f"rebuilding the trajectory for the resume needs about {need})")


class TrajectoryWriter:
    """Appends frames to a trajectory file in SWMR mode.

    Build with :meth:`create` (new file) or :meth:`resume` (existing file truncated to given
    counts); then :meth:`write_frame`, :meth:`set_status`, :meth:`close`.
    """

    def __init__(self, f: h5py.File, groups: tuple[str, ...], counts: dict[str, int]):
        self.f = f
        self.path = Path(f.filename)
        self.groups = groups
        self._counts = dict(counts)
        self._status = f[S.STATUS]

    # ---- construction -------------------------------------------------------------------------
    @staticmethod
    def _layout(f: h5py.File, groups, n_cells: int, chunk_side: int, attrs: dict) -> None:
        for k, v in attrs.items():
            f.attrs[k] = v
        f.create_dataset(S.STATUS, shape=(), dtype=f"S{S.STATUS_LEN}")
        f[S.STATUS].attrs[S.A_UNITS] = "-"
        f[S.STATUS].attrs[S.A_AXES] = "scalar; running / complete / failed: <reason>"
        for g in groups:
            for spec in S.FRAME_DATASETS:
                rows = 1 if spec.plus_one else 0
                kw = dict(shape=(rows, *spec.shape_after_0(n_cells)),
                          maxshape=(None, *spec.maxshape_after_0(n_cells)), dtype=spec.dtype,
                          chunks=(S.chunk_rows(spec, n_cells), *spec.chunks_after_0(n_cells, chunk_side)))
                if spec.grows:
                    kw["fillvalue"] = 0
                if spec.compress:
                    kw.update(compression=S.COMPRESSION, compression_opts=S.COMPRESSION_OPTS, shuffle=True)
                ds = f.create_dataset(S.group_path(g, spec.name), fletcher32=S.CHECKSUM, **kw)
                ds.attrs[S.A_UNITS] = spec.units
                ds.attrs[S.A_AXES] = spec.axes
            if g:
                f[g].attrs[S.A_UNITS] = "-"
                f[g].attrs[S.A_AXES] = "frame group: frames at negative times (equilibration)"
        for spec in S.EVENT_DATASETS:
            ds = f.create_dataset(spec.name, shape=(1 if spec.plus_one else 0,), maxshape=(None,),
                                  dtype=spec.dtype, chunks=(256,), fletcher32=S.CHECKSUM)
            ds.attrs[S.A_UNITS] = spec.units
            ds.attrs[S.A_AXES] = spec.axes
        f[S.EXTRUSIONS].attrs[S.A_UNITS] = "-"
        f[S.EXTRUSIONS].attrs[S.A_AXES] = "cells removed from the tissue (cells.on_collapse = 'extrude'), in order"

    @classmethod
    def create(cls, path, *, n_cells: int, box, equilibration: bool, attrs: dict) -> "TrajectoryWriter":
        """Create ``path`` (overwriting), write ``attrs`` and every dataset, status ``running``,
        and switch to SWMR mode.

        ``box`` sets the chunk side of the box axes of ``fields/phi``: a fixed box side, the
        initial side of adaptive boxes, or ``"auto"`` (:data:`~mpfield.io.schema.DEFAULT_CHUNK_SIDE`).
        It does not limit the box sizes a frame may have.
        """
        groups = (S.MAIN, S.EQUILIBRATION) if equilibration else (S.MAIN,)
        f = h5py.File(path, "w", libver=S.LIBVER, **S.FILE_SPACE)
        try:
            cls._layout(f, groups, n_cells, _chunk_side(box), attrs)
            f[S.STATUS][()] = np.bytes_(S.STATUS_RUNNING)
            f.swmr_mode = True
            f.flush()
        except BaseException as e:
            close_after_error(f, e)         # discarded after a failed write: a normal close could crash
            raise
        return cls(f, groups, _empty_counts(groups))

    @classmethod
    def resume(cls, path, counts: dict[str, int], *, attrs_update: dict | None = None) -> "TrajectoryWriter":
        """Reopen ``path`` keeping only the rows given by ``counts`` (a checkpoint's counts).

        The file is rebuilt: a copy holding the kept rows is written beside it and renamed over it
        (a file whose writer was killed cannot be reopened for writing by HDF5 without clearing its
        consistency flags). Root attributes are kept, updated with ``attrs_update``. The box axes of
        ``fields/phi`` are cut to the largest sides of the kept frames (as a run that never wrote
        the dropped frames has them). A file of schema 1 is rebuilt in the current schema
        (``fields/shape`` = B x B for its frames).
        """
        path = Path(path)
        tmp = path.with_name(path.name + ".resume.tmp")
        _check_room_for_rebuild(path)
        try:
            cls._rebuild(path, tmp, counts, attrs_update)
        except BaseException:
            tmp.unlink(missing_ok=True)         # the old file is untouched until the rename
            raise
        os.replace(tmp, path)
        f = h5py.File(path, "a", libver=S.LIBVER)
        try:
            f.swmr_mode = True
            f.flush()
        except BaseException as e:
            close_after_error(f, e)         # discarded after a failed write: a normal close could crash
            raise
        groups = (S.MAIN, S.EQUILIBRATION) if S.EQUILIBRATION in f else (S.MAIN,)
        counts = dict(counts)
        for c in S.EVENT_COUNTERS:            # a checkpoint of schema 1 or 2: no extrusion yet
            counts.setdefault(c, 0)
        return cls(f, groups, counts)

    @classmethod
    def _rebuild(cls, path: Path, tmp: Path, counts: dict, attrs_update: dict | None) -> None:
        """Write ``tmp``: ``path`` cut to ``counts`` (see :meth:`resume`)."""
        with open_read(path) as old:
            attrs = {k: old.attrs[k] for k in old.attrs}
            attrs.update(attrs_update or {})
            attrs[S.A_SCHEMA] = S.SCHEMA_VERSION
            n_cells = int(attrs[S.A_N_CELLS])
            chunk_side = int(old[S.group_path(S.MAIN, S.FIELDS_PHI)].chunks[2])
            groups = (S.MAIN, S.EQUILIBRATION) if S.EQUILIBRATION in old else (S.MAIN,)
            missing = [S.count_key(g, c) for g in groups for c in S.COUNTERS if S.count_key(g, c) not in counts]
            if missing:
                raise SchemaError(f"{path}: the checkpoint has no counts for {', '.join(missing)}; "
                                  "the output does not belong to this checkpoint")
            with writing(tmp, "w", libver=S.LIBVER, **S.FILE_SPACE) as new:     # discarded, not closed, after a full disk
                cls._layout(new, groups, n_cells, chunk_side, attrs)
                for g in groups:
                    shape_name, phi_name = S.group_path(g, S.SHAPE_DATASET), S.group_path(g, S.FIELDS_PHI)
                    old_shape = old[shape_name] if shape_name in old else np.broadcast_to(   # schema 1: B x B
                        np.array(old[phi_name].shape[2:], np.int64), (old[phi_name].shape[0], n_cells, 2))
                    kept = np.asarray(old_shape[:counts[S.count_key(g, S.C_FIELDS)]], np.int64)
                    mx, my = (int(kept[..., 0].max()), int(kept[..., 1].max())) if len(kept) else (0, 0)
                    alive_name = S.group_path(g, S.ALIVE_DATASET)
                    old_alive = old[alive_name] if alive_name in old else np.ones(    # schemas 1, 2: all alive
                        (counts[S.count_key(g, S.C_FRAMES)], n_cells), np.uint8)
                    for spec in S.FRAME_DATASETS:
                        n = counts[S.count_key(g, spec.counter)] + (1 if spec.plus_one else 0)
                        name = S.group_path(g, spec.name)
                        src = old_shape if name == shape_name else old_alive if name == alive_name else old[name]
                        dst = new[name]
                        if src.shape[0] < n:
                            raise SchemaError(f"{path}: dataset {name} has {src.shape[0]} rows, the checkpoint "
                                              f"needs {n}; the output does not belong to this checkpoint")
                        if spec.grows:
                            dst.resize((n, n_cells, mx, my))
                        else:
                            dst.resize(n, axis=0)
                        step = max(1, 64 * S.chunk_rows(spec, n_cells))
                        for a in range(0, n, step):
                            b = min(n, a + step)
                            dst[a:b] = read_dataset(src, np.s_[a:b, :, :mx, :my] if spec.grows else np.s_[a:b], path)
                counts = dict(counts)
                for c in S.EVENT_COUNTERS:            # a checkpoint of schema 1 or 2: no extrusion yet
                    counts.setdefault(c, 0)
                for spec in S.EVENT_DATASETS:
                    n = counts[spec.counter] + (1 if spec.plus_one else 0)
                    src = old[spec.name] if spec.name in old else np.zeros(1, spec.dtype)
                    if src.shape[0] < n:
                        raise SchemaError(f"{path}: dataset {spec.name} has {src.shape[0]} rows, the checkpoint "
                                          f"needs {n}; the output does not belong to this checkpoint")
                    new[spec.name].resize(n, axis=0)
                    new[spec.name][:n] = read_dataset(src, np.s_[:n], path)
                new[S.STATUS][()] = np.bytes_(S.STATUS_RUNNING)

    # ---- writing ------------------------------------------------------------------------------
    def counts(self) -> dict[str, int]:
        """Rows written per group and counter (keys as :func:`mpfield.io.schema.count_key`)."""
        return dict(self._counts)

    def _append(self, g: str, name: str, data, at: int) -> h5py.Dataset:
        ds = self.f[S.group_path(g, name)]
        data = np.asarray(data)
        ds.resize(at + len(data), axis=0)
        if len(data):
            ds[at:at + len(data)] = data
        return ds

    def write_frame(self, frame: Frame, group: str = S.MAIN) -> int:
        """Append one frame to ``group``; returns its frame index. Flushed before returning.

        Datasets are written and flushed in an order that keeps ``time`` last, so a reader that sizes
        frames by ``time`` sees complete rows in every other dataset.
        """
        g = group
        if g not in self.groups:
            raise ValueError(f"frame group {g!r} was not created (equilibration_frames = false?)")
        c = self._counts
        k = c[S.count_key(g, S.C_FRAMES)]
        touched = []
        if frame.phi is not None:
            kf = c[S.count_key(g, S.C_FIELDS)]
            ds = self.f[S.group_path(g, S.FIELDS_PHI)]
            phi, shape = _frame_boxes(frame, ds.shape[1])
            ds.resize((kf + 1, ds.shape[1], max(ds.shape[2], phi.shape[1]), max(ds.shape[3], phi.shape[2])))
            ds[kf, :, :phi.shape[1], :phi.shape[2]] = phi
            touched.append(ds)
            touched.append(self._append(g, S.FIELDS_ORIGIN, np.asarray(frame.origin, np.int64)[None], kf))
            touched.append(self._append(g, S.SHAPE_DATASET, shape[None], kf))
            touched.append(self._append(g, S.FIELDS_FRAME, [k], kf))
            c[S.count_key(g, S.C_FIELDS)] = kf + 1
        for csr, pairs, omega in ((S.NEIGHBOURS, frame.pairs, frame.omega), (S.PINS, frame.pin_pairs, frame.pin_omega)):
            counter = S.C_PAIRS if csr == S.NEIGHBOURS else S.C_PINS
            p = c[S.count_key(g, counter)]
            pairs = np.asarray(pairs, np.int64).reshape(-1, 2)
            touched.append(self._append(g, S.csr_path(csr, S.PAIRS), pairs.astype(np.int32), p))
            touched.append(self._append(g, S.csr_path(csr, S.OMEGA), np.asarray(omega, np.float64).reshape(-1), p))
            touched.append(self._append(g, S.csr_path(csr, S.OFFSETS), [p + len(pairs)], k + 1))
            c[S.count_key(g, counter)] = p + len(pairs)
        touched.append(self._append(g, S.COM, np.asarray(frame.com, np.float64)[None], k))
        touched.append(self._append(g, S.AREA, np.asarray(frame.area, np.float64)[None], k))
        n_cells = self.f[S.group_path(g, S.COM)].shape[1]
        alive = np.ones(n_cells, np.uint8) if frame.alive is None else np.asarray(frame.alive, bool).astype(np.uint8)
        touched.append(self._append(g, S.ALIVE_DATASET, alive.reshape(1, n_cells), k))
        for term in S.ENERGY_TERMS:
            touched.append(self._append(g, S.energy_path(term), [float(frame.energy[term])], k))
        touched.append(self._append(g, S.STEP, [int(frame.step)], k))
        touched.append(self._append(g, S.TIME, [float(frame.time)], k))
        c[S.count_key(g, S.C_FRAMES)] = k + 1
        for ds in touched:
            ds.flush()
        self.f.flush()
        return k

    def write_extrusion(self, step: int, t: float, cell: int, area: float, neighbours) -> int:
        """Append one removal to ``events/extrusions`` (``time`` last, flushed); returns its row."""
        c = self._counts
        e, m = c[S.C_EXTRUSIONS], c[S.C_EXTRUSION_NEIGHBOURS]
        nb = np.asarray(neighbours, np.int64).reshape(-1)
        touched = [self._append(S.MAIN, S.EXTRUSION_NEIGHBOURS, nb.astype(np.int32), m),
                   self._append(S.MAIN, S.EXTRUSION_OFFSETS, [m + len(nb)], e + 1),
                   self._append(S.MAIN, S.EXTRUSION_CELL, [int(cell)], e),
                   self._append(S.MAIN, S.EXTRUSION_AREA, [float(area)], e),
                   self._append(S.MAIN, S.EXTRUSION_STEP, [int(step)], e),
                   self._append(S.MAIN, S.EXTRUSION_TIME, [float(t)], e)]
        c[S.C_EXTRUSIONS], c[S.C_EXTRUSION_NEIGHBOURS] = e + 1, m + len(nb)
        for ds in touched:
            ds.flush()
        self.f.flush()
        return e

    def set_status(self, status: str) -> None:
        """Rewrite the status dataset in place (``running``, ``complete``, ``failed: ...``)."""
        b = status.encode("utf-8", "replace")[:S.STATUS_LEN]
        self._status[()] = np.bytes_(b)
        self._status.flush()
        self.f.flush()

    def close(self) -> None:
        if self.f.id.valid:
            self.f.close()

    def abandon(self) -> None:
        """Close after a failed write (disk full, file-size limit) without writing or raising again
        (:func:`~mpfield.io.h5safe.discard`); the rows flushed before the failure stay readable."""
        discard(self.f)

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
