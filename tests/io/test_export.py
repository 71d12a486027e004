"""mpfield.io.export and mpfield.io.compose: the XDMF export read back by real readers (meshio, VTK),
the cell table's round trip, reading a live file (SWMR), and the refusals that leave nothing written.

The trajectory with boxes across the periodic boundary and a removed cell is the session's shortened
extrusion demo (cell 5 removed at t = 137.2; 31 frames, all with fields; adaptive boxes of 32..48
sites on 60 x 52, so most boxes wrap). Every reference below is composed by the test from
``Trajectory.fields`` (the engine's ``to_lattice``), not by the code under test.
"""

from __future__ import annotations

import csv
import sys

import numpy as np
import pytest

from mpfield import ConfigError, open_trajectory
from mpfield.analysis import box_shape_index, shape_index_frames
from mpfield.io import export as ex
from mpfield.io import schema as S
from mpfield.io.compose import CELL_COLUMNS, compose_fields
from mpfield.io.schema import sha256
from mpfield.io.writer import Frame, TrajectoryWriter

from trajhelpers import disc_boxes, extruded_trajectory, hex_centres, neighbour_pairs, synthetic_config, write_synthetic


@pytest.fixture(scope="module")
def demo(tmp_path_factory):
    return extruded_trajectory(tmp_path_factory)


@pytest.fixture(scope="module")
def xdmf(demo, tmp_path_factory):
    """The demo exported with every frame with fields: (xdmf path, Exported)."""
    out = tmp_path_factory.mktemp("xdmf") / "demo.xdmf"
    return out, ex.export_xdmf(demo, out)


def reference(tr, k):
    """(sum phi, sum phi^2, cell-id map) of frame k, flattened x-major, composed from the full-lattice
    fields: the cell of largest phi where it exceeds 1/2, else -1."""
    f = tr.fields(k)
    cid = np.where(f.max(axis=0) > 0.5, f.argmax(axis=0), -1)
    return f.sum(axis=0).reshape(-1), (f ** 2).sum(axis=0).reshape(-1), cid.reshape(-1)


def neighbours_of(tr, k):
    """(count, omega summed) per cell of frame k, by a loop over its pairs."""
    pairs, omega = tr.neighbours(k)
    n, w = np.zeros(tr.n_cells, int), np.zeros(tr.n_cells)
    for (i, j), o in zip(pairs, omega):
        n[i] += 1
        n[j] += 1
        w[i] += o
        w[j] += o
    return n, w


def test_the_demo_has_what_the_checks_need(demo):
    """Boxes across the periodic boundary and a removed cell in the exported frames (else the
    export tests below would not test them)."""
    with open_trajectory(demo) as tr:
        L = np.array([tr.Lx, tr.Ly])
        _, origin, shape = tr.box_fields(int(tr.field_frames[-1]))
        assert np.any(((origin % L) + shape > L) & (shape > 0))
        assert not tr.alive[-1, 5] and tr.alive[0, 5] and len(tr.field_frames) == tr.n_frames


# ---- composition --------------------------------------------------------------------------------
def test_compose_fields_against_a_loop_over_sites(rng):
    """Boxes across both periodic edges (negative and large origins), a 0 x 0 removed box, a cell left
    out by alive, and two cells above 1/2 on the same sites: against a site-by-site loop."""
    Lx, Ly = 9, 7
    origin = np.array([[-2, 5], [6, -3], [13, 2], [0, 0], [3, 3]])
    shape = np.array([[4, 4], [5, 6], [3, 2], [0, 0], [2, 2]])
    phi = np.zeros((5, 5, 6))
    for i, (sx, sy) in enumerate(shape):
        phi[i, :sx, :sy] = rng.random((sx, sy))
    alive = np.array([True, True, True, False, False])
    s, s2, cid = compose_fields(phi, origin, shape, Lx, Ly, alive)
    ref_s, ref_s2 = np.zeros((Lx, Ly)), np.zeros((Lx, Ly))
    best, ref_id = np.full((Lx, Ly), -np.inf), np.full((Lx, Ly), -1)
    for i in range(3):
        for a in range(shape[i, 0]):
            for b in range(shape[i, 1]):
                x, y, v = (origin[i, 0] + a) % Lx, (origin[i, 1] + b) % Ly, phi[i, a, b]
                ref_s[x, y] += v
                ref_s2[x, y] += v * v
                if v > 0.5 and v > best[x, y]:
                    best[x, y], ref_id[x, y] = v, i
    np.testing.assert_array_equal(s, ref_s)          # same additions in the same order: exact
    np.testing.assert_array_equal(s2, ref_s2)
    np.testing.assert_array_equal(cid, ref_id)
    assert cid.dtype == np.int32 and 4 not in cid and np.sum((ref_s > 0) & (ref_id == -1)) > 0


def test_lattice_mesh_puts_quad_a_b_around_site_a_b():
    Lx, Ly = 5, 3
    geo, top = ex.lattice_mesh(Lx, Ly)
    assert geo.shape == ((Lx + 1) * (Ly + 1), 2) and top.shape == (Lx * Ly, 4)
    a, b = np.meshgrid(np.arange(Lx), np.arange(Ly), indexing="ij")
    np.testing.assert_array_equal(geo[top].mean(axis=1), np.stack([a.ravel(), b.ravel()], axis=1))
    corners = geo[top] - geo[top].mean(axis=1, keepdims=True)       # counter-clockwise unit squares
    area = 0.5 * np.sum(corners[:, :, 0] * np.roll(corners[:, :, 1], -1, 1)
                        - np.roll(corners[:, :, 0], -1, 1) * corners[:, :, 1], axis=1)
    np.testing.assert_array_equal(area, 1.0)


# ---- XDMF read back by real readers ----------------------------------------------------------------
def test_meshio_reads_every_step_as_composed(demo, xdmf):
    meshio = pytest.importorskip("meshio")
    path, done = xdmf
    with open_trajectory(demo) as tr, meshio.xdmf.TimeSeriesReader(path) as r:
        np.testing.assert_array_equal(done.frames, tr.field_frames)
        points, cells = r.read_points_cells()
        assert points.shape == ((tr.Lx + 1) * (tr.Ly + 1), 2)
        assert [c.type for c in cells] == ["quad"] and cells[0].data.shape == (tr.Lx * tr.Ly, 4)
        assert r.num_steps == len(done.frames)
        for step, k in enumerate(done.frames):
            t, _, data = r.read_data(step)
            assert t == tr.time[k]                     # written with repr: exact
            ref = reference(tr, int(k))
            for name, want in zip(S.X_FIELDS, ref):
                got = data[name][0]
                assert got.shape == (tr.Lx * tr.Ly,)
                # the same float64 additions in the same cell order as the reference: exact
                np.testing.assert_array_equal(got, want, err_msg=f"{name} of frame {k}")
            if not tr.alive[k, 5]:
                assert 5 not in data["cell_id"][0]


def _vtk_readers():
    out = []
    for mod, cls in (("vtkmodules.vtkIOXdmf3", "vtkXdmf3Reader"), ("vtkmodules.vtkIOXdmf2", "vtkXdmfReader")):
        try:
            out.append(getattr(__import__(mod, fromlist=[cls]), cls))
        except (ImportError, AttributeError):
            pass
    return out


def test_vtk_reads_every_step_and_the_cell_centres(demo, xdmf):
    pytest.importorskip("vtkmodules")
    readers = _vtk_readers()
    if not readers:
        pytest.skip("this VTK has neither vtkXdmf3Reader nor vtkXdmfReader")
    from vtkmodules.util.numpy_support import vtk_to_numpy
    from vtkmodules.vtkCommonDataModel import vtkCompositeDataSet
    from vtkmodules.vtkCommonExecutionModel import vtkStreamingDemandDrivenPipeline as SDDP
    path, done = xdmf
    with open_trajectory(demo) as tr:
        L = np.array([tr.Lx, tr.Ly], float)
        for cls in readers:
            r = cls()
            r.SetFileName(str(path))
            r.UpdateInformation()
            times = np.array(r.GetOutputInformation(0).Get(SDDP.TIME_STEPS()))
            np.testing.assert_array_equal(times, tr.time[done.frames])
            for k in done.frames[::3]:
                k = int(k)
                r.UpdateTimeStep(tr.time[k])
                out = r.GetOutputDataObject(0)
                blocks = {out.GetMetaData(b).Get(vtkCompositeDataSet.NAME()): out.GetBlock(b)
                          for b in range(out.GetNumberOfBlocks())}
                grid, pts = blocks["fields"], blocks["cells"]
                assert grid.GetNumberOfCells() == tr.Lx * tr.Ly
                assert grid.GetBounds()[:4] == (-0.5, tr.Lx - 0.5, -0.5, tr.Ly - 0.5)
                ref = reference(tr, k)
                for name, want in zip(S.X_FIELDS, ref):
                    np.testing.assert_array_equal(vtk_to_numpy(grid.GetCellData().GetArray(name)), want)
                pd = pts.GetPointData()
                n, w = neighbours_of(tr, k)
                np.testing.assert_array_equal(vtk_to_numpy(pd.GetArray("cell")), np.arange(tr.n_cells))
                np.testing.assert_array_equal(vtk_to_numpy(pd.GetArray("alive")), tr.alive[k])
                np.testing.assert_array_equal(vtk_to_numpy(pd.GetArray("n_neighbours")), n)
                # omega summed over the pairs in row order, as the loop does: exact
                np.testing.assert_array_equal(vtk_to_numpy(pd.GetArray("omega_sum")), w)
                xy = vtk_to_numpy(pts.GetPoints().GetData())[:, :2]
                live = tr.alive[k]
                np.testing.assert_array_equal(xy[live], np.mod(tr.com[k][live] + 0.5, L) - 0.5)
                if not live[5]:                        # the removed cell stays where it was last
                    last = np.flatnonzero(tr.alive[:, 5])[-1]
                    np.testing.assert_array_equal(xy[5], np.mod(tr.com[last, 5] + 0.5, L) - 0.5)


def test_frames_spec_selects_frames_with_fields(demo, tmp_path):
    done = ex.export_xdmf(demo, tmp_path / "a.xdmf", "::10,-1")
    with open_trajectory(demo) as tr:
        np.testing.assert_array_equal(done.frames, [0, 10, 20, 30])
        assert tr.n_frames == 31
    with pytest.raises(ConfigError, match="no stored fields"):
        f = write_synthetic(tmp_path / "every2.h5", synthetic_config(), fields_every=2)
        ex.export_xdmf(f, tmp_path / "b.xdmf", "1")
    assert len(ex.export_xdmf(f, tmp_path / "c.xdmf", "0:4").frames) == 2    # a range keeps frames 0 and 2


# ---- the cell table ------------------------------------------------------------------------------
def test_cell_table_csv_round_trips_bitwise(demo, tmp_path):
    out = ex.export_cells(demo, tmp_path / "cells.csv", shape_index=box_shape_index).files[0]
    with open(out, newline="") as fh:
        rows = list(csv.DictReader(fh))
    with open_trajectory(demo) as tr:
        F, N = tr.n_frames, tr.n_cells
        assert list(rows[0]) == list(CELL_COLUMNS) and len(rows) == F * N
        q = shape_index_frames(tr).q
        for r in rows:
            k, i = next(f for f in range(F) if tr.step[f] == int(r["step"])), int(r["cell"])
            assert float(r["t"]) == tr.time[k]
            assert r["alive"] == str(int(tr.alive[k, i]))
            assert int(r["n_neighbours"]) == neighbours_of(tr, k)[0][i]
            if tr.alive[k, i]:
                assert (float(r["x"]), float(r["y"])) == tuple(tr.com[k, i])     # exact
                assert float(r["area"]) == tr.area[k, i]
                assert float(r["shape_index"]) == q[k, i]
            else:
                assert r["x"] == r["y"] == r["area"] == r["shape_index"] == ""
        assert sum(r["alive"] == "0" for r in rows) == int((~tr.alive).sum()) > 0


def test_trajectory_cell_table_arrays(demo, monkeypatch):
    with open_trajectory(demo) as tr:
        tab = tr.cell_table([0, -1])
        assert list(tab) == list(CELL_COLUMNS) and len(tab["t"]) == 2 * tr.n_cells
        np.testing.assert_array_equal(tab["x"][:tr.n_cells], tr.com[0, :, 0])
        np.testing.assert_array_equal(tab["area"][tr.n_cells:], tr.area[-1])
        assert np.isnan(tab["shape_index"]).all()          # no shape_index function given
        assert tab["alive"][tr.n_cells + 5] == 0 and np.isnan(tab["y"][tr.n_cells + 5])
        with pytest.raises(IndexError):
            tr.cell_table([tr.n_frames])
        monkeypatch.setitem(sys.modules, "pandas", None)  # pandas stays optional: a clear message
        with pytest.raises(ImportError, match="needs pandas"):
            tab.to_pandas()


def test_cell_table_to_pandas(demo):
    pd = pytest.importorskip("pandas")
    with open_trajectory(demo) as tr:
        df = tr.cell_table(shape_index=box_shape_index).to_pandas()
        assert list(df.columns) == list(CELL_COLUMNS) and len(df) == tr.n_frames * tr.n_cells
        assert isinstance(df, pd.DataFrame)


# ---- a live file (SWMR) -----------------------------------------------------------------------------
def _live_writer(path, cfg):
    Lx, Ly, n = cfg.domain.Lx, cfg.domain.Ly, cfg.n_cells
    text = cfg.to_toml()
    attrs = {S.A_FORMAT: S.TRAJECTORY_FORMAT, S.A_SCHEMA: S.SCHEMA_VERSION, S.A_CONFIG: text,
             S.A_CONFIG_SHA: sha256(text), S.A_N_CELLS: n, S.A_BOX: cfg.box.size, S.A_LX: Lx, S.A_LY: Ly,
             S.A_DT: cfg.dt, S.A_EQ_FRAMES: False}
    return TrajectoryWriter.create(path, n_cells=n, box=cfg.box.size, equilibration=False, attrs=attrs)


def _frame(cfg, k, rng):
    Lx, Ly, n = cfg.domain.Lx, cfg.domain.Ly, cfg.n_cells
    com = hex_centres(Lx, Ly, cfg.cells.nx, cfg.cells.ny) + 0.3 * rng.standard_normal((n, 2))
    phi, origin = disc_boxes(com, cfg.box.size, Lx=Lx, Ly=Ly)
    pairs = neighbour_pairs(com, Lx, Ly)
    return Frame(time=10.0 * k, step=50 * k, com=com, area=np.full(n, 150.0), energy={t: 0.0 for t in S.ENERGY_TERMS},
                 pairs=pairs, omega=rng.normal(size=len(pairs)), pin_pairs=np.zeros((0, 2), np.int64),
                 pin_omega=np.zeros(0), phi=phi, origin=origin, shape=np.full((n, 2), cfg.box.size))


def test_export_of_a_live_file_has_the_frames_written_so_far(tmp_path, rng):
    meshio = pytest.importorskip("meshio")
    cfg = synthetic_config()
    path = tmp_path / "live.h5"
    w = _live_writer(path, cfg)
    try:
        for k in range(3):
            w.write_frame(_frame(cfg, k, rng))
        # a frame in progress: its fields and centres are there, its time is not yet
        nxt = _frame(cfg, 3, rng)
        for name, row in (("com", nxt.com), ("area", nxt.area)):
            ds = w.f[name]
            ds.resize(4, axis=0)
            ds[3] = row
            ds.flush()
        done = ex.export_xdmf(path, tmp_path / "live.xdmf")
        cells = ex.export_cells(path, tmp_path / "live.csv", shape_index=box_shape_index)
        np.testing.assert_array_equal(done.frames, [0, 1, 2])
        np.testing.assert_array_equal(cells.frames, [0, 1, 2])
        with meshio.xdmf.TimeSeriesReader(tmp_path / "live.xdmf") as r:
            r.read_points_cells()
            assert r.num_steps == 3 and r.read_data(2)[0] == 20.0
        with open(tmp_path / "live.csv") as fh:
            assert sum(1 for _ in fh) == 1 + 3 * cfg.n_cells
        with open_trajectory(path) as tr:
            assert tr.run_state != "complete"
    finally:
        w.close()


# ---- refusals: one ConfigError, nothing written --------------------------------------------------
def _listing(d):
    return sorted(p.name for p in d.iterdir())


def test_refusals_leave_nothing_written(demo, tmp_path):
    nofields = write_synthetic(tmp_path / "nofields.h5", with_fields=False)
    before = _listing(tmp_path)
    cases = [(lambda: ex.export_xdmf(nofields, tmp_path / "a.xdmf"), "stores no fields"),
             (lambda: ex.export_xdmf(demo, tmp_path / "a.xdmf", "1:x"), "not a frame index"),
             (lambda: ex.export_cells(demo, tmp_path / "a.csv", "99"), "out of range"),
             (lambda: ex.export_xdmf(demo, tmp_path / "a.vtk"), r"\.xdmf"),
             (lambda: ex.export_cells(demo, tmp_path / "no" / "a.csv"), "not an existing directory"),
             (lambda: ex.export_cells(demo, tmp_path / "nofields.h5" / "a.csv"), "not an existing directory")]
    for call, msg in cases:
        with pytest.raises(ConfigError, match=msg):
            call()
    assert _listing(tmp_path) == before


def test_an_existing_output_is_kept_without_force(demo, tmp_path):
    out = tmp_path / "a.xdmf"
    ex.sidecar_path(out).write_text("old")          # only the HDF5 file beside it exists
    with pytest.raises(ConfigError, match="exists; use --force"):
        ex.export_xdmf(demo, out, "0")
    assert ex.sidecar_path(out).read_text() == "old" and not out.exists()
    ex.export_xdmf(demo, out, "0", force=True)
    assert out.read_text().startswith("<?xml") and _listing(tmp_path) == ["a.xdmf", "a.xdmf.h5"]


def test_force_never_overwrites_a_trajectory_or_any_hdf5_file_an_export_did_not_write(demo, tmp_path):
    """--force replaces an earlier export; a run's trajectory (or checkpoint, or a user's HDF5 file)
    under the sidecar's name is refused even with --force, byte for byte kept (it was overwritten)."""
    import hashlib
    import shutil
    import h5py
    out = tmp_path / "a.xdmf"
    ex.export_xdmf(demo, out, "0")
    ex.export_xdmf(demo, out, "0", force=True)                      # an earlier export: replaced
    side = ex.sidecar_path(out)
    for make in ("trajectory", "own"):
        if make == "trajectory":
            shutil.copy(demo, side)
        else:
            with h5py.File(side, "w") as f:
                f["x"] = [1, 2, 3]
        digest = hashlib.sha256(side.read_bytes()).hexdigest()
        with pytest.raises(ConfigError, match="is an HDF5 file that no export wrote"):
            ex.export_xdmf(demo, out, "0", force=True)
        assert hashlib.sha256(side.read_bytes()).hexdigest() == digest


def test_a_failure_while_writing_leaves_no_file(demo, tmp_path, monkeypatch):
    """The outputs are temporary files until complete: an error at the third frame leaves nothing."""
    calls = []

    def failing(*a, **kw):
        calls.append(1)
        if len(calls) == 3:
            raise RuntimeError("disk full")
        return compose_fields(*a, **kw)
    monkeypatch.setattr(ex, "compose_fields", failing)
    with pytest.raises(RuntimeError, match="disk full"):
        ex.export_xdmf(demo, tmp_path / "a.xdmf")
    assert _listing(tmp_path) == []


def test_frame_indices_out_of_range_are_refused(demo, tmp_path):
    for call in (lambda: ex.export_xdmf(demo, tmp_path / "a.xdmf", [0, 31]),
                 lambda: ex.export_cells(demo, tmp_path / "a.csv", [-32]),
                 lambda: ex.export_cells(demo, tmp_path / "a.csv", [])):
        with pytest.raises(ConfigError, match="frames 0 .. 30"):
            call()
    assert _listing(tmp_path) == []
    np.testing.assert_array_equal(ex.export_cells(demo, tmp_path / "a.csv", [-1, 0]).frames, [0, 30])


def test_parse_frames():
    frames, named = ex.parse_frames("0, 10,-1,::10", 31)
    np.testing.assert_array_equal(frames, [0, 10, 20, 30])
    np.testing.assert_array_equal(named, [True, True, False, True])
    np.testing.assert_array_equal(ex.parse_frames("28:", 31)[0], [28, 29, 30])
    for spec, msg in (("", "empty item"), ("3:x", "not a frame index"), ("1:2:3:4", "not a frame index"),
                      ("::0", "step 0"), ("-32", "out of range"), ("5:2", "selects no frame")):
        with pytest.raises(ConfigError, match=msg):
            ex.parse_frames(spec, 31)
