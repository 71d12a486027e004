"""Schema 3: the per-frame alive mask and events/extrusions; files of schema 2 (without them) still read
and resume."""

from __future__ import annotations

import shutil

import h5py
import numpy as np
import pytest

from mpfield import open_trajectory
from mpfield.io import schema as S
from mpfield.io.writer import TrajectoryWriter

from runhelpers import assert_same_datasets, datasets
from trajhelpers import synthetic_config, write_synthetic

GONE = {5: 3, 11: 4}            # cell 5 removed at frame 3, cell 11 at frame 4 (of 6)


def to_schema2(path):
    """Rewrite a schema 3 file in place as schema 2 wrote it: no alive, no events, version 2."""
    with h5py.File(path, "r+") as f:
        del f["alive"], f["events"]
        f.attrs[S.A_SCHEMA] = 2


def test_removed_cells_round_trip(tmp_path):
    path = write_synthetic(tmp_path / "t.h5", removed=GONE)
    with open_trajectory(path) as tr:
        assert tr.schema_version == S.SCHEMA_VERSION == 3
        alive = tr.alive
        assert alive.dtype == bool and alive.shape == (6, 16)
        for c, f in GONE.items():
            assert alive[:f, c].all() and not alive[f:, c].any()
            assert np.isnan(tr.com[f:, c]).all() and np.isfinite(tr.com[:f, c]).all()
            assert np.isnan(tr.area[f:, c]).all()
            for k in range(f, 6):
                pairs, _ = tr.neighbours(k)
                assert c not in pairs
                assert np.all(tr.box_shapes(k)[c] == 0)
                phi, _, shape = tr.box_fields(k)
                assert not phi[c].any() and not tr.fields(k)[c].any()
        assert alive[:, [c for c in range(16) if c not in GONE]].all()
        ex = tr.extrusions
        assert len(ex) == 2 and ex.cell.tolist() == [5, 11] and ex.step.tolist() == [150, 200]
        assert ex.time.tolist() == [30.0, 40.0] and ex.area.tolist() == [9.0, 9.0]
        prev, _ = tr.neighbours(2)
        assert ex.neighbours_of(0).tolist() == sorted({int(b) for a, b in prev if a == 5} | {int(a) for a, b in prev if b == 5})
        assert len(ex.neighbours_of(0)) > 0
        d = tr.describe()
        assert "extrusions:  2: t = 30 (cell 5), t = 40 (cell 11)" in d
        assert "2 removed cells 0 x 0" not in d                       # fixed boxes: described as fixed
    with h5py.File(path, "r") as f:
        assert f["alive"].dtype == np.uint8 and f["events/extrusions/neighbours"].dtype == np.int32
        for spec in S.EVENT_DATASETS:
            assert f[spec.name].attrs["units"] == spec.units and f[spec.name].attrs["axes"] == spec.axes


def test_a_file_without_removals_and_a_schema_2_file(tmp_path):
    path = write_synthetic(tmp_path / "t.h5")
    with open_trajectory(path) as tr:
        assert tr.alive.all() and len(tr.extrusions) == 0
        assert "extrusions:  0" in tr.describe()
    to_schema2(path)
    with open_trajectory(path) as tr:
        assert tr.schema_version == 2
        assert tr.alive.shape == (6, 16) and tr.alive.all()
        ex = tr.extrusions
        assert len(ex) == 0 and ex.offsets.tolist() == [0]
        assert "extrusions:  none recorded (schema 2 file)" in tr.describe()


def test_resume_keeps_the_extrusions_the_checkpoint_counts(tmp_path):
    """A resume truncates events/extrusions to the checkpoint's counts like every frame dataset; a
    file of schema 2 and a checkpoint without extrusion counts resume into schema 3 (alive all 1)."""
    full = write_synthetic(tmp_path / "full.h5", removed=GONE)
    counts = {"frames": 4, "pairs": 0, "pins": 0, "fields": 4, "extrusions": 1, "extrusion_neighbours": 0}
    with open_trajectory(full) as tr:
        counts["pairs"] = int(tr.offsets[4])
        counts["extrusion_neighbours"] = int(tr.extrusions.offsets[1])
    cut = tmp_path / "cut.h5"
    shutil.copy(full, cut)
    TrajectoryWriter.resume(cut, counts).close()
    a, b = datasets(cut), datasets(full)
    assert len(a["time"]) == 4 and a["events/extrusions/cell"].tolist() == [5]
    for k in a:
        if k == S.STATUS:
            continue
        n = len(a[k])
        assert np.array_equal(a[k], b[k][:n], equal_nan=a[k].dtype.kind == "f"), k
    # schema 2 without extrusion counts: rebuilt in schema 3, every frame alive, no events
    old = write_synthetic(tmp_path / "old.h5")
    ref = tmp_path / "ref.h5"
    shutil.copy(old, ref)
    to_schema2(old)
    with open_trajectory(ref) as tr:
        c2 = {"frames": tr.n_frames, "pairs": int(tr.offsets[-1]), "pins": int(tr.pins.offsets[-1]),
              "fields": len(tr.field_frames)}
    w = TrajectoryWriter.resume(old, c2)
    assert w.counts()["extrusions"] == 0
    w.set_status(S.STATUS_COMPLETE)
    w.close()
    assert_same_datasets(old, ref)
    with open_trajectory(old) as tr:
        assert tr.schema_version == 3 and tr.alive.all()


def test_resume_refuses_extrusion_counts_the_file_does_not_hold(tmp_path):
    from mpfield import SchemaError
    path = write_synthetic(tmp_path / "t.h5", removed={5: 3})
    with open_trajectory(path) as tr:
        counts = {"frames": 6, "pairs": int(tr.offsets[-1]), "pins": 0, "fields": 6, "extrusions": 2,
                  "extrusion_neighbours": 6}
    with pytest.raises(SchemaError, match="events/extrusions"):
        TrajectoryWriter.resume(path, counts)


def test_writer_refuses_a_removed_cell_with_a_field(tmp_path):
    from mpfield.io.writer import Frame
    cfg = synthetic_config()
    w = TrajectoryWriter.create(tmp_path / "t.h5", n_cells=2, box=4, equilibration=False,
                                attrs={S.A_N_CELLS: 2})
    phi = np.zeros((2, 4, 4))
    phi[1, 1, 1] = 0.5                               # cell 1 has a 0 x 0 box but a value
    with pytest.raises(ValueError, match="not 0 outside"):
        w.write_frame(Frame(time=0.0, step=0, com=np.zeros((2, 2)), area=np.zeros(2),
                            energy={t: 0.0 for t in S.ENERGY_TERMS}, pairs=np.zeros((0, 2)), omega=np.zeros(0),
                            pin_pairs=np.zeros((0, 2)), pin_omega=np.zeros(0), phi=phi,
                            origin=np.zeros((2, 2), np.int64), shape=np.array([[4, 4], [0, 0]]),
                            alive=np.array([True, False])))
    w.close()
    assert cfg.n_cells == 16
