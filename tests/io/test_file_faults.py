"""Faults a long run meets at the file level (issue 27): truncated and damaged files answered in one
line within seconds, Fletcher-32 and checkpoint digests, foreign files never overwritten, the lock
keyed by the file rather than its name."""

from __future__ import annotations

import logging
import os
import shutil
import socket
import subprocess
import sys
import time

import h5py
import numpy as np
import pytest

from mpfield import ConfigError, SchemaError
from mpfield.config import Config
from mpfield.io import checkpoint as C
from mpfield.io import h5safe
from mpfield.io import schema as S
from mpfield.io.lock import acquire, lock_path, release
from mpfield.io.trajectory import open_trajectory
from mpfield.runner import check_resources, run

from runhelpers import tiny

SHORT = {"time": {"equilibrate": 0.0, "duration": 8.0, "output_every": 2.0},
         "output": {"fields_every": 2, "equilibration_frames": False, "checkpoint_seconds": 1e6}}


@pytest.fixture(scope="module")
def done(tmp_path_factory):
    """A complete short run (5 frames) with its checkpoint; tests copy it."""
    d = tmp_path_factory.mktemp("faults")
    out = d / "run.h5"
    run(Config.from_dict(tiny(**SHORT)), out, handle_signals=False)
    return out


def copy_run(done, tmp_path, name="run.h5"):
    out = tmp_path / name
    shutil.copy(done, out)
    shutil.copy(C.checkpoint_path(done), C.checkpoint_path(out))
    return out


OPEN = ("import sys, time; from mpfield.io.trajectory import open_trajectory; t = time.time()\n"
        "try:\n    open_trajectory(sys.argv[1]).describe()\n"
        "except Exception as e:\n    print(type(e).__name__, e)\n"
        "print('seconds', time.time() - t)\n")


@pytest.mark.parametrize("size", ["60%", "2000"])
def test_truncated_file_is_answered_in_seconds_never_called_complete(done, tmp_path, size):
    """A truncated trajectory made readers wait on HDF5's SWMR retries (14 min and more); now one
    SchemaError naming the truncation within seconds (a subprocess, so a hang fails by timeout)."""
    out = copy_run(done, tmp_path)
    n = os.path.getsize(out)
    os.truncate(out, int(0.6 * n) if size == "60%" else 2000)
    r = subprocess.run([sys.executable, "-c", OPEN, str(out)], capture_output=True, text=True, timeout=30)
    assert r.stdout.startswith("SchemaError") and "truncated" in r.stdout, r.stdout + r.stderr
    assert float(r.stdout.split("seconds")[1]) < 5


KILLED_WRITER = """
import os, sys
import numpy as np
from mpfield.io import schema as S
from mpfield.io.writer import Frame, TrajectoryWriter
n, rng = 16, np.random.default_rng(1)
attrs = {S.A_FORMAT: S.TRAJECTORY_FORMAT, S.A_SCHEMA: S.SCHEMA_VERSION, S.A_N_CELLS: n, S.A_BOX: 8,
         S.A_LX: 64, S.A_LY: 64, S.A_DT: 0.1, S.A_CONFIG: "[run]\\nseed = 0\\n"}
w = TrajectoryWriter.create(sys.argv[1], n_cells=n, box=8, equilibration=False, attrs=attrs)
for k in range(20):
    w.write_frame(Frame(time=2.0 * k, step=10 * k, com=rng.normal(size=(n, 2)), area=rng.random(n),
                        energy={t: 1.0 for t in S.ENERGY_TERMS}, pairs=np.array([[0, 1]]), omega=np.array([0.5]),
                        pin_pairs=np.zeros((0, 2)), pin_omega=np.zeros(0),
                        phi=rng.random((n, 8, 8)) if k % 10 == 0 else None,
                        origin=rng.integers(-30, 30, (n, 2)) if k % 10 == 0 else None))
w.write_extrusion(step=200, t=40.0, cell=5, area=1.5, neighbours=[1, 2, 7])
os._exit(0)                     # killed: the file is left as its last flush wrote it
"""


def _data_end(path) -> int:
    end = 0

    def visit(name, obj):
        nonlocal end
        if isinstance(obj, h5py.Dataset):
            if obj.chunks is None:
                end = max(end, obj.id.get_offset() + obj.id.get_storage_size())
            else:
                for i in range(obj.id.get_num_chunks()):
                    c = obj.id.get_chunk_info(i)
                    end = max(end, c.byte_offset + c.size)
    with h5py.File(path, "r", swmr=True) as f:
        f.visititems(visit)
    return end


def test_a_cut_inside_the_last_page_is_truncated_only_when_it_takes_data(tmp_path):
    """A paged file records an EOF at a page end; a writer stopped by a file-size limit can leave it
    short of that by less than a page it never wrote (HDF5 could not extend the file): not truncated.
    A cut that takes a chunk is: a SWMR reader sees the missing bytes as zeros, which pass Fletcher-32,
    so a killed run's last extrusion read back at t = 0 and a resume wrote that into its rebuilt file."""
    src = tmp_path / "killed.h5"
    subprocess.run([sys.executable, "-c", KILLED_WRITER, str(src)], check=True, timeout=120)
    n = os.path.getsize(src)
    assert n % S.PAGE == 0 and h5safe.superblock(src)[1] == n            # paged file space
    end = _data_end(src)
    assert n - S.PAGE < end <= n, "the layout this test needs: data in the last page"
    for size in (end, n - 1, end - 1, n - S.PAGE + 1):
        out = tmp_path / f"cut{size}.h5"
        shutil.copy(src, out)
        os.truncate(out, size)
        cut = h5safe.truncation(out)
        if size >= end:
            assert cut is None, (size, end, cut)
            with open_trajectory(out) as tr:
                assert list(tr.extrusions.time) == [40.0]
        else:
            assert cut is not None and cut.startswith("truncated"), (size, end, cut)
            with pytest.raises(SchemaError, match="truncated"):
                open_trajectory(out)


def test_truncated_trajectory_is_not_resumed_and_not_touched(done, tmp_path):
    out = copy_run(done, tmp_path)
    os.truncate(out, 2000)
    before = out.read_bytes()
    cfg = Config.from_dict(tiny(**SHORT))
    with pytest.raises(ConfigError, match="--resume of .* refused: truncated"):
        run(cfg, out, resume=True, handle_signals=False)
    assert out.read_bytes() == before and not lock_path(out).exists()


def _flip_chunk_byte(path, name):
    with h5py.File(path, "r") as f:
        info = f[name].id.get_chunk_info(0)
    with open(path, "r+b") as fh:
        fh.seek(info.byte_offset + 3)
        b = fh.read(1)
        fh.seek(info.byte_offset + 3)
        fh.write(bytes([b[0] ^ 0x40]))


def test_a_changed_centre_is_reported_not_read_as_data(done, tmp_path):
    """One byte of com changed on disk used to change analyse's numbers silently: Fletcher-32."""
    out = copy_run(done, tmp_path)
    _flip_chunk_byte(out, "com")
    with open_trajectory(out) as tr:
        assert tr.n_frames == 5
        with pytest.raises(SchemaError, match="dataset /com is damaged"):
            tr.com


def _damage_checkpoint(path):
    with h5py.File(path, "r+") as f:          # one value of phi changed; the stored digest is not
        phi = f["phi"][()]
        phi.flat[phi.size // 2] += 1e-9
        f["phi"][()] = phi


def test_a_damaged_checkpoint_is_refused_and_prev_used(done, tmp_path, caplog):
    out = copy_run(done, tmp_path)
    ck = C.read_checkpoint(C.checkpoint_path(out))
    C.write_checkpoint(out, ck.state, counts=ck.counts, config_text=ck.config_text, attrs=ck.attrs)
    _damage_checkpoint(C.checkpoint_path(out))
    with pytest.raises(SchemaError, match="checkpoint damaged"):
        C.read_checkpoint(C.checkpoint_path(out))
    with caplog.at_level(logging.WARNING, logger="mpfield.io.checkpoint"):
        got = C.latest_checkpoint(out)
    assert got.path == C.previous_path(out)
    assert "using the previous one" in caplog.text


def test_resume_of_a_damaged_checkpoint_continues_from_prev_bitwise(done, tmp_path):
    """A changed phi value resumed with exit 0 into a wrong trajectory; now .prev is used and the
    result equals the uninterrupted run."""
    from runhelpers import assert_same_datasets
    out = tmp_path / "run.h5"
    cfg = Config.from_dict(tiny(**SHORT))
    from runhelpers import interrupt_at
    from mpfield.runner import RunInterrupted
    with pytest.raises(RunInterrupted):
        run(cfg, out, on_progress=interrupt_at(10))
    ck10 = C.read_checkpoint(C.checkpoint_path(out))
    with pytest.raises(RunInterrupted):
        run(cfg, out, resume=True, on_progress=interrupt_at(25))
    assert int(C.read_checkpoint(C.previous_path(out)).state["step"]) == int(ck10.state["step"])
    _damage_checkpoint(C.checkpoint_path(out))
    run(cfg, out, resume=True, handle_signals=False)
    assert_same_datasets(out, done)


@pytest.mark.parametrize("kind", ["text", "hdf5"])
@pytest.mark.parametrize("flag", ["resume", "force"])
def test_resume_and_force_leave_a_foreign_file_byte_identical(tmp_path, kind, flag):
    out = tmp_path / ("notes.txt" if kind == "text" else "data.h5")
    if kind == "text":
        out.write_text("my notes\n")
    else:
        with h5py.File(out, "w") as f:
            f["x"] = np.arange(5)
    before = out.read_bytes()
    cfg = Config.from_dict(tiny(**SHORT))
    with pytest.raises(ConfigError, match="is not an mpfield trajectory .* left untouched"):
        run(cfg, out, handle_signals=False, **{flag: True})
    assert out.read_bytes() == before
    assert sorted(p.name for p in tmp_path.iterdir()) == [out.name]


def test_lock_is_keyed_by_the_file_not_its_name(tmp_path):
    """A second run through a symlink rebuilt the file under the live writer."""
    target = tmp_path / "run.h5"
    target.write_bytes(b"")
    link = tmp_path / "link.h5"
    link.symlink_to(target)
    assert lock_path(link) == lock_path(target) == lock_path(tmp_path / "." / "run.h5")
    lock_path(target).write_text(f"{os.getppid()} {socket.gethostname()}\n")      # a live writer
    with pytest.raises(ConfigError, match="is being written by process"):
        acquire(link)
    lock_path(target).unlink()
    acquire(link)
    assert lock_path(target).exists()
    release(target)
    assert not lock_path(target).exists()


def test_a_file_claiming_the_format_without_attributes_is_one_schema_error(tmp_path):
    out = tmp_path / "half.h5"
    with h5py.File(out, "w") as f:
        f.attrs["format"] = "mpfield-trajectory"
        f.attrs["schema_version"] = 3
    with pytest.raises(SchemaError, match="incomplete or damaged .*'n_cells'"):
        open_trajectory(out)


def test_classify_tells_ours_from_foreign_and_damaged(done, tmp_path):
    out = copy_run(done, tmp_path)
    assert h5safe.classify(out)[0] == "trajectory"
    assert h5safe.classify(C.checkpoint_path(out))[0] == "checkpoint"
    assert h5safe.classify(tmp_path / "nope.h5") == ("absent", "")
    (tmp_path / "a.txt").write_text("x")
    assert h5safe.classify(tmp_path / "a.txt") == ("foreign", "not an HDF5 file")
    os.truncate(out, 5000)
    kind, why = h5safe.classify(out)
    assert kind == "damaged" and why.startswith("truncated: 5000 bytes")


def test_memory_estimate_refuses_what_cannot_fit():
    """time.duration = 1e12 built a 1e11-event schedule (8 GB in 30 s) before failing."""
    cfg = Config.from_dict(tiny(time={"duration": 1e12, "output_every": 10.0}))
    with pytest.raises(ConfigError, match="schedule of 100000000001 frames"):
        check_resources(cfg, available=16 * 10**9)
    check_resources(Config.from_dict(tiny()), available=16 * 10**9)      # the tiny run fits
    big = Config.from_dict(tiny(domain={"Lx": 100000, "Ly": 52}))
    with pytest.raises(ConfigError, match="100000 x 52 lattice"):
        check_resources(big, available=10**8)


def test_init_from_a_truncated_source_is_refused_in_seconds(done, tmp_path):
    """[init] from opened its source with an SWMR read that waits on a truncated file."""
    from mpfield.initial_state import initial_state
    src = copy_run(done, tmp_path, "src.h5")
    os.truncate(src, 2000)
    cfg = Config.from_dict(tiny(**SHORT, init={"from": str(src)}))
    t0 = time.monotonic()
    with pytest.raises(ConfigError, match=r"\[init\] from = .* is invalid: truncated"):
        initial_state(cfg, tmp_path)
    assert time.monotonic() - t0 < 5


CKPT_UNDER_LIMIT = """
import resource, sys
import numpy as np
from mpfield.io import checkpoint as C
out = sys.argv[1]
def state(n):
    return {"phi": np.full((4, n, n), 0.5), "shape": np.full((4, 2), n), "origin": np.zeros((4, 2), np.int64),
            "pairs": np.array([[0, 1]]), "omega": np.zeros(1), "step": np.int64(n), "t": np.float64(n),
            "rng": np.arange(6, dtype=np.uint64)}
C.write_checkpoint(out, state(16), counts={"frames": 1}, config_text="", attrs={})      # ~70 kB
resource.setrlimit(resource.RLIMIT_FSIZE, (200_000, 200_000))
try:
    C.write_checkpoint(out, state(128), counts={"frames": 2}, config_text="", attrs={})  # ~4 MB
except (OSError, RuntimeError) as e:
    print("write failed:", type(e).__name__)
"""


def test_a_checkpoint_write_on_a_full_disk_keeps_the_previous_one(tmp_path):
    """A checkpoint that cannot be written (file-size limit) raises, removes its temp file, leaves the
    last checkpoint as it was, and does not crash the process on closing."""
    out = tmp_path / "run.h5"
    r = subprocess.run([sys.executable, "-c", CKPT_UNDER_LIMIT, str(out)], capture_output=True, text=True,
                       timeout=60)
    assert r.returncode == 0 and "write failed" in r.stdout, r.stdout + r.stderr
    assert not C.temp_path(out).exists()
    ck = C.read_checkpoint(C.checkpoint_path(out))
    assert int(ck.state["step"]) == 16 and ck.counts == {"frames": 1}
