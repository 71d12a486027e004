"""TrajectoryWriter / open_trajectory: layout, round trip, SWMR reading, schema checks."""

from __future__ import annotations

import h5py
import numpy as np
import pytest

from mpfield import SchemaError, open_trajectory
from mpfield.engine.boxes import to_lattice
from mpfield.io import schema as S
from mpfield.io.trajectory import Frame, TrajectoryWriter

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
        expected = {S.group_path(g, d.name) for g in (S.MAIN, S.EQUILIBRATION) for d in S.FRAME_DATASETS}
        assert set(names) == expected | {S.STATUS}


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
