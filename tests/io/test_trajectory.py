"""TrajectoryWriter / open_trajectory: layout, round trip, SWMR reading, schema checks, boxes of
varying shapes (schema 2) and files of schema 1."""

from __future__ import annotations

import h5py
import numpy as np
import pytest

from mpfield import SchemaError, open_trajectory
from mpfield.engine.boxes import to_lattice
from mpfield.io import schema as S
from mpfield.io.writer import Frame, TrajectoryWriter

from runhelpers import assert_same_datasets, to_schema1

N, B, LX, LY = 3, 8, 20, 16


def attrs():
    return {S.A_FORMAT: S.TRAJECTORY_FORMAT, S.A_SCHEMA: S.SCHEMA_VERSION, S.A_CONFIG: "[run]\nseed = 0\n",
            S.A_N_CELLS: N, S.A_BOX: B, S.A_LX: LX, S.A_LY: LY, S.A_DT: 0.2}


def frame(rng, k, fields):
    p = int(rng.integers(0, 4))
    pairs = np.array([[0, 1], [0, 2], [1, 2], [0, 1]])[:p]
    return Frame(time=2.0 * k, step=10 * k, com=rng.normal(size=(N, 2)), area=rng.random(N),
                 energy={t: float(rng.normal()) for t in S.ENERGY_TERMS}, pairs=pairs, omega=rng.normal(size=p),
                 pin_pairs=np.array([[1, 2]])[: k % 2], pin_omega=np.array([10.0])[: k % 2],
                 phi=rng.random((N, B, B)) if fields else None,
                 origin=rng.integers(-30, 30, (N, 2)) if fields else None)


def write(path, rng, n=7, equilibration=True):
    frames = [frame(rng, k, k % 3 == 0) for k in range(n)]
    eq = [frame(rng, -k, True) for k in (2, 1)]
    w = TrajectoryWriter.create(path, n_cells=N, box=B, equilibration=equilibration, attrs=attrs())
    for fr in frames:
        w.write_frame(fr)
    if equilibration:
        for fr in eq:
            w.write_frame(fr, S.EQUILIBRATION)
    w.set_status(S.STATUS_COMPLETE)
    w.close()
    return frames, eq


def check_group(tr, frames):
    assert tr.n_frames == len(frames)
    np.testing.assert_array_equal(tr.time, [f.time for f in frames])
    np.testing.assert_array_equal(tr.step, [f.step for f in frames])
    np.testing.assert_array_equal(tr.com, np.stack([f.com for f in frames]))       # float64: exact
    np.testing.assert_array_equal(tr.area, np.stack([f.area for f in frames]))
    for t in S.ENERGY_TERMS:
        np.testing.assert_array_equal(tr.energy[t], [f.energy[t] for f in frames])
    sizes = [len(f.pairs) for f in frames]
    np.testing.assert_array_equal(tr.offsets, np.concatenate([[0], np.cumsum(sizes)]))
    for k, f in enumerate(frames):
        p, o = tr.neighbours(k)
        np.testing.assert_array_equal(p, f.pairs.reshape(-1, 2))
        np.testing.assert_array_equal(o, f.omega)
        pp, po = tr.pins_at(k)
        np.testing.assert_array_equal(pp, f.pin_pairs.reshape(-1, 2))
        np.testing.assert_array_equal(po, f.pin_omega)
        p2, o2 = tr.pins[k]
        np.testing.assert_array_equal(p2, pp)
    with_fields = [k for k, f in enumerate(frames) if f.phi is not None]
    np.testing.assert_array_equal(tr.field_frames, with_fields)
    for k in with_fields:
        phi, origin = tr.boxes(k)
        assert phi.dtype == np.float32
        np.testing.assert_array_equal(phi, frames[k].phi.astype(np.float32))
        np.testing.assert_array_equal(origin, frames[k].origin)
        np.testing.assert_array_equal(tr.box_shapes(k), np.full((N, 2), B))
        np.testing.assert_array_equal(tr.fields(k), to_lattice(frames[k].phi.astype(np.float32).astype(float),
                                                               frames[k].origin, LX, LY))
    missing = [k for k in range(len(frames)) if k not in with_fields]
    if missing:
        with pytest.raises(KeyError, match="no stored fields"):
            tr.boxes(missing[0])


def test_round_trip_every_dataset(tmp_path, rng):
    path = tmp_path / "t.h5"
    frames, eq = write(path, rng)
    with open_trajectory(path) as tr:
        check_group(tr, frames)
        check_group(tr.equilibration, eq)
        assert tr.status == "complete" and tr.run_state == "complete"
        assert tr.config_text.startswith("[run]")
        assert tr.attrs[S.A_N_CELLS] == N
        with pytest.raises(IndexError):
            tr.neighbours(len(frames))


def test_every_dataset_has_units_and_axes_and_grows_along_frames(tmp_path, rng):
    path = tmp_path / "t.h5"
    write(path, rng)
    with h5py.File(path, "r") as f:
        names = []
        f.visititems(lambda n, o: names.append(n) if isinstance(o, h5py.Dataset) else None)
        for n in names:
            assert "units" in f[n].attrs and "axes" in f[n].attrs, n
            if n != S.STATUS:
                assert f[n].maxshape[0] is None and f[n].chunks is not None, n
        assert f["fields/phi"].chunks == (1, N, B, B)
        assert f["fields/phi"].compression == S.COMPRESSION
        assert f["fields/phi"].maxshape == (None, N, None, None) and f["fields/phi"].fillvalue == 0
        assert f["fields/phi"].shape == (3, N, B, B) and f["fields/shape"].shape == (3, N, 2)
        expected = {S.group_path(g, d.name) for g in (S.MAIN, S.EQUILIBRATION) for d in S.FRAME_DATASETS}
        assert set(names) == expected | {S.STATUS} | {d.name for d in S.EVENT_DATASETS}   # events: root only


def test_no_equilibration_group_unless_asked(tmp_path, rng):
    path = tmp_path / "t.h5"
    frames, _ = write(path, rng, equilibration=False)
    with open_trajectory(path) as tr:
        assert tr.equilibration is None
        check_group(tr, frames)


def test_reader_follows_a_live_writer(tmp_path, rng):
    """SWMR: a reader opened before the frames sees each frame once it is flushed."""
    path = tmp_path / "t.h5"
    w = TrajectoryWriter.create(path, n_cells=N, box=B, equilibration=False, attrs=attrs())
    tr = open_trajectory(path)
    assert tr.n_frames == 0 and tr.status == "running"
    frames = []
    for k in range(3):
        frames.append(frame(rng, k, True))
        w.write_frame(frames[-1])
        assert tr.n_frames == k + 1
        np.testing.assert_array_equal(tr.com[-1], frames[-1].com)
    w.set_status("failed: test")
    assert tr.status == "failed: test"
    check_group(tr, frames)
    tr.close()
    w.close()


def test_schema_version_is_checked(tmp_path, rng):
    path = tmp_path / "t.h5"
    write(path, rng)
    with h5py.File(path, "r+") as f:
        f.attrs[S.A_SCHEMA] = S.SCHEMA_VERSION + 1
    with pytest.raises(SchemaError, match="schema_version"):
        open_trajectory(path)
    other = tmp_path / "other.h5"
    with h5py.File(other, "w") as f:
        f["x"] = 1
    with pytest.raises(SchemaError, match="not an mpfield trajectory"):
        open_trajectory(other)
    with pytest.raises(FileNotFoundError):
        open_trajectory(tmp_path / "missing.h5")


def test_resume_truncates_to_counts(tmp_path, rng):
    path = tmp_path / "t.h5"
    frames = [frame(rng, k, k % 2 == 0) for k in range(6)]
    w = TrajectoryWriter.create(path, n_cells=N, box=B, equilibration=False, attrs=attrs())
    for fr in frames[:3]:
        w.write_frame(fr)
    counts = w.counts()
    for fr in frames[3:5]:
        w.write_frame(fr)
    w.close()
    w = TrajectoryWriter.resume(path, counts, attrs_update={S.A_RESUMED: "now"})
    for fr in frames[3:]:
        w.write_frame(fr)
    w.close()
    with open_trajectory(path) as tr:
        check_group(tr, frames)
        assert tr.attrs[S.A_RESUMED] == "now"


# ---- boxes of varying shapes (adaptive boxes, schema 2) ----------------------------------------
def ragged_frame(rng, k, sides, headroom=3):
    """A frame whose cells have boxes ``sides`` (N, 2), held in a zero-padded buffer with headroom
    (as Simulation.boxes() holds them)."""
    f = frame(rng, k, False)
    sides = np.asarray(sides, np.int64)
    mx, my = sides.max(axis=0) + headroom
    phi = np.zeros((N, mx, my))
    for i, (sx, sy) in enumerate(sides):
        phi[i, :sx, :sy] = rng.random((sx, sy)) + 0.1      # no zero inside a window
    f.phi, f.origin, f.shape = phi, rng.integers(-30, 30, (N, 2)), sides
    return f


SIDES = [[[8, 8], [8, 12], [12, 8]],      # 12 x 12 at most
         [[8, 8], [8, 8], [8, 8]],        # smaller than the dataset's box axes
         [[16, 8], [8, 8], [12, 14]],     # grows both box axes (boxes stay below LX x LY)
         [[8, 12], [12, 12], [8, 8]]]


def test_boxes_of_varying_shapes_round_trip(tmp_path, rng):
    """Each frame's windows come back exactly (float32), zero-padded to the frame's largest sides;
    the box axes of fields/phi grow to the largest sides stored and earlier frames read 0 there;
    fields() puts every window on the lattice."""
    path = tmp_path / "r.h5"
    frames = [ragged_frame(rng, k, s) for k, s in enumerate(SIDES)]
    w = TrajectoryWriter.create(path, n_cells=N, box=8, equilibration=False, attrs={**attrs(), S.A_BOX: "auto"})
    for fr in frames:
        w.write_frame(fr)
    w.close()
    with h5py.File(path, "r") as f:
        assert f["fields/phi"].shape == (4, N, 16, 14)           # the largest sides over the frames
        assert f["fields/phi"].chunks == (1, N, 8, 8)
        np.testing.assert_array_equal(f["fields/shape"][()], SIDES)
        assert not f["fields/phi"][0, :, 12:, :].any() and not f["fields/phi"][0, :, :, 12:].any()
    with open_trajectory(path) as tr:
        assert tr.box_size == "auto" and tr.box_auto and tr.schema_version == S.SCHEMA_VERSION
        for k, fr in enumerate(frames):
            phi, origin, shape = tr.box_fields(k)
            mx, my = np.max(SIDES[k], axis=0)
            assert phi.shape == (N, mx, my) and phi.dtype == np.float32
            np.testing.assert_array_equal(phi, fr.phi[:, :mx, :my].astype(np.float32))
            np.testing.assert_array_equal(shape, SIDES[k])
            np.testing.assert_array_equal(tr.box_shapes(k), SIDES[k])
            np.testing.assert_array_equal(origin, fr.origin)
            p2, o2 = tr.boxes(k)
            np.testing.assert_array_equal(p2, phi)
            expect = to_lattice(fr.phi.astype(np.float32).astype(float), fr.origin, LX, LY, fr.shape)
            np.testing.assert_array_equal(tr.fields(k), expect)
            assert np.count_nonzero(tr.fields(k)) == sum(sx * sy for sx, sy in SIDES[k])
        assert "auto, 8..12 x 8..12 sites at frame 3" in tr.describe()


def test_writer_refuses_phi_outside_the_windows(tmp_path, rng):
    w = TrajectoryWriter.create(tmp_path / "r.h5", n_cells=N, box="auto", equilibration=False,
                                attrs={**attrs(), S.A_BOX: "auto"})
    fr = ragged_frame(rng, 0, SIDES[0])
    fr.phi[1, 9, 0] = 1e-3                     # cell 1's box is 8 x 12: row 9 is outside it
    with pytest.raises(ValueError, match="not 0 outside"):
        w.write_frame(fr)
    fr = ragged_frame(rng, 0, SIDES[0])
    fr.shape = np.array([[8, 8], [8, 99], [12, 8]])
    with pytest.raises(ValueError, match="do not fit"):
        w.write_frame(fr)
    assert w.counts()["fields"] == 0 and w.f["fields/phi"].shape == (0, N, 0, 0)   # nothing written
    w.close()
    with open_trajectory(tmp_path / "r.h5") as tr:
        assert tr.n_frames == 0 and tr.describe_boxes() == "auto (no frame with fields yet)"


def test_resume_cuts_the_box_axes_to_the_kept_frames(tmp_path, rng):
    """Frames written after the checkpoint grew the box axes; the resumed file has the axes of the
    kept frames, so it ends equal, dataset by dataset, to a file that never held the dropped frames."""
    frames = [ragged_frame(rng, k, s) for k, s in enumerate(SIDES)]
    dropped = ragged_frame(rng, 2, [[18, 8], [8, 8], [8, 15]])
    a, b = tmp_path / "a.h5", tmp_path / "b.h5"
    for path in (a, b):
        w = TrajectoryWriter.create(path, n_cells=N, box=8, equilibration=False, attrs=attrs())
        for fr in frames[:2]:
            w.write_frame(fr)
        counts = w.counts()
        if path == a:
            w.write_frame(dropped)              # the killed run got further
            assert w.f["fields/phi"].shape[2:] == (18, 15)
        w.close()
        w = TrajectoryWriter.resume(path, counts)
        with h5py.File(path, "r", swmr=True) as f:
            assert f["fields/phi"].shape == (2, N, 12, 12) and f["fields/phi"].chunks == (1, N, 8, 8)
        for fr in frames[2:]:
            w.write_frame(fr)
        w.close()
    assert_same_datasets(a, b)
    with open_trajectory(a) as tr:
        np.testing.assert_array_equal(tr.box_shapes(3), SIDES[3])


# ---- schema 1 ------------------------------------------------------------------------------------
def test_schema_1_files_still_open(tmp_path, rng):
    """A file in schema 1's layout (no fields/shape, phi (K, N, B, B) with fixed box axes) reads
    the same as the schema 2 file it came from, every box B x B."""
    new, old = tmp_path / "new.h5", tmp_path / "old.h5"
    frames, eq = write(new, rng)
    to_schema1(new, old)
    with h5py.File(old, "r") as f:
        assert "fields/shape" not in f and f["fields/phi"].maxshape == (None, N, B, B)
        assert f.attrs[S.A_SCHEMA] == 1
    with open_trajectory(old) as tr:
        assert tr.schema_version == 1 and tr.box_size == B and not tr.box_auto
        check_group(tr, frames)
        check_group(tr.equilibration, eq)
        assert f"boxes:       fixed {B} x {B}" in tr.describe()
    # resuming a schema 1 file rebuilds it in schema 2 with its frames' shapes B x B
    w = TrajectoryWriter.resume(old, {"frames": 5, "pairs": int(sum(len(f.pairs) for f in frames[:5])),
                                      "pins": int(sum(len(f.pin_pairs) for f in frames[:5])), "fields": 2,
                                      "equilibration/frames": 2, "equilibration/pairs": sum(len(f.pairs) for f in eq),
                                      "equilibration/pins": sum(len(f.pin_pairs) for f in eq),
                                      "equilibration/fields": 2})
    for fr in frames[5:]:
        w.write_frame(fr)
    w.set_status(S.STATUS_COMPLETE)
    w.close()
    assert_same_datasets(old, new)
    with open_trajectory(old) as tr:
        assert tr.schema_version == S.SCHEMA_VERSION


@pytest.mark.parametrize("version", [0, S.SCHEMA_VERSION + 1])
def test_unknown_schema_versions_are_refused(tmp_path, rng, version):
    path = tmp_path / "t.h5"
    write(path, rng, n=2)
    with h5py.File(path, "r+") as f:
        f.attrs[S.A_SCHEMA] = version
    with pytest.raises(SchemaError, match=f"schema_version {version}.*reads 1, 2"):
        open_trajectory(path)


def _chunks_rewritten_across_pages(path) -> list[str]:
    """Datasets of ``path`` with a chunk that is rewritten in place (more than one row per chunk)
    and crosses a 4 KiB boundary of the file: a SIGKILL between its pages would tear it."""
    bad = []

    def visit(name, obj):
        if not isinstance(obj, h5py.Dataset) or obj.chunks is None or obj.chunks[0] == 1:
            return
        for i in range(obj.id.get_num_chunks()):
            c = obj.id.get_chunk_info(i)
            if c.byte_offset // S.PAGE != (c.byte_offset + c.size - 1) // S.PAGE:
                bad.append(f"{name} (chunks {obj.chunks}, {c.size} bytes at {c.byte_offset})")
                return
    with h5py.File(path, "r") as f:
        f.visititems(visit)
    return bad


@pytest.mark.parametrize("n_cells", [3, 100, 300])
def test_no_chunk_a_kill_could_tear_holds_rows_a_checkpoint_counts(tmp_path, n_cells):
    """A SIGKILL stops a write between two pages, never inside one. Every chunk that is rewritten at
    an append (the last one of each small per-frame dataset, with rows written before) lies in one
    4 KiB page, in a new file and in one rebuilt by a resume; a chunk larger than a page holds one row,
    written once. (With ~32 kB chunks a kill once left /neighbours/offsets failing its checksum.)"""
    rng = np.random.default_rng(3)
    a = dict(attrs(), **{S.A_N_CELLS: n_cells})

    def fr(k):
        p = 3 * n_cells
        return Frame(time=2.0 * k, step=10 * k, com=rng.normal(size=(n_cells, 2)), area=rng.random(n_cells),
                     energy={t: float(rng.normal()) for t in S.ENERGY_TERMS}, pairs=rng.integers(0, n_cells, (p, 2)),
                     omega=rng.normal(size=p), pin_pairs=np.array([[0, 1]]), pin_omega=np.array([1.0]),
                     phi=rng.random((n_cells, 4, 4)) if k % 20 == 0 else None,
                     origin=rng.integers(-30, 30, (n_cells, 2)) if k % 20 == 0 else None)
    path = tmp_path / "t.h5"
    w = TrajectoryWriter.create(path, n_cells=n_cells, box=4, equilibration=True, attrs=a)
    for k in range(120):
        w.write_frame(fr(k))
    w.write_frame(fr(-1), S.EQUILIBRATION)
    counts = w.counts()
    for k in range(120, 130):
        w.write_frame(fr(k))
    w.close()
    assert _chunks_rewritten_across_pages(path) == []
    with h5py.File(path, "r") as f:
        for name, ds in [(n, f[n]) for n in (S.COM, S.AREA, S.ALIVE_DATASET, S.FIELDS_ORIGIN,
                                             S.csr_path(S.NEIGHBOURS, S.OFFSETS), S.csr_path(S.NEIGHBOURS, S.PAIRS))]:
            row = ds.dtype.itemsize * int(np.prod(ds.chunks[1:]))
            assert ds.chunks[0] == max(1, (S.PAGE - 4) // row), name      # as many rows as fit in a page
    TrajectoryWriter.resume(path, counts).close()
    assert _chunks_rewritten_across_pages(path) == []
    with open_trajectory(path) as tr:
        assert tr.n_frames == counts[S.C_FRAMES]


def test_trajectories_keep_the_file_format_of_hdf5_1_10(tmp_path, rng):
    """With "latest" as the lower format bound, HDF5 2.0 gave every dataset a layout message that HDF5
    1.10-1.14 (h5py wheels elsewhere, ParaView, the h5dump of a cluster) cannot read; SWMR needs 1.10.
    New and rebuilt files keep 1.10's format; where an older h5dump is installed it reads them."""
    import shutil
    import subprocess
    path = tmp_path / "t.h5"
    w = TrajectoryWriter.create(path, n_cells=N, box=B, equilibration=False, attrs=attrs())
    assert w.f.libver[0] == "v110"
    w.write_frame(frame(rng, 0, True))
    counts = w.counts()
    w.write_frame(frame(rng, 1, False))
    w.close()
    w = TrajectoryWriter.resume(path, counts)
    assert w.f.libver[0] == "v110"
    w.close()
    h5dump = shutil.which("h5dump")
    if h5dump is None:
        pytest.skip("no h5dump here to read the file with another HDF5")
    r = subprocess.run([h5dump, "-d", "/fields/phi", "-d", "/neighbours/offsets", str(path)],
                       capture_output=True, text=True, timeout=60)
    assert r.returncode == 0 and "error" not in (r.stdout + r.stderr).lower(), (r.stdout + r.stderr)[-600:]
