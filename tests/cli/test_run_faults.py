"""Faults a long cluster run meets, through the command line (issue 27): write failures (a file-size
limit in a child process), signals while the run starts, unwritable paths, and validation that knows
the machine and the physics. Exit codes and one-line messages only."""

from __future__ import annotations

import os
import resource
import shutil
import signal
import subprocess

import pytest
from click.testing import CliRunner

from mpfield import runner
from mpfield.cli import cli
from mpfield.config import Config
from mpfield.io import checkpoint as C
from mpfield.io.lock import lock_path

from runhelpers import assert_same_datasets, mpfield_cmd, tiny, write_toml

# 21 frames, fields every 3rd: the trajectory grows to ~217 kB, a checkpoint is ~142 kB
LONG = {"time": {"equilibrate": 0.0, "duration": 40.0, "output_every": 2.0},
        "output": {"fields_every": 3, "equilibration_frames": False, "checkpoint_seconds": 1e-3}}
FSIZE = 180_000          # bytes: above a checkpoint and the file at frame 1 (~102 kB), below the whole run (~217 kB)


def invoke(*args):
    return CliRunner().invoke(cli, [str(a) for a in args], catch_exceptions=False)


def one_error_line(stderr: str) -> str:
    errors = [line for line in stderr.splitlines() if "error" in line.lower() or "Traceback" in line]
    assert len(errors) == 1, stderr
    return errors[0]


def _limit_file_size():
    resource.setrlimit(resource.RLIMIT_FSIZE, (FSIZE, FSIZE))


def test_file_size_limit_ends_in_one_line_exit_1_and_resume_is_bitwise(tmp_path):
    """A full disk / ulimit -f gave three chained tracebacks and a segfault (exit 139)."""
    cfg_path = write_toml(tmp_path / "c.toml", tiny(**LONG))
    ref = tmp_path / "ref.h5"
    runner.run(Config.from_toml(cfg_path), ref, handle_signals=False)
    assert os.path.getsize(ref) > FSIZE
    out = tmp_path / "run.h5"
    r = subprocess.run(mpfield_cmd("run", cfg_path, "-o", out, "--quiet"), capture_output=True, text=True,
                       preexec_fn=_limit_file_size, timeout=300, env={**os.environ, "NUMBA_NUM_THREADS": "1"})
    assert r.returncode == 1, r.stderr
    line = one_error_line(r.stderr)
    assert "run stopped at step" in line and "File too large" in line and "--resume" in line, line
    assert f"continue with: mpfield run {cfg_path} -o {out} --resume --quiet" in line, line   # not "CONFIG"
    ck = C.read_checkpoint(C.checkpoint_path(out))          # consistent: loads, digest checked
    assert not C.temp_path(out).exists() and not lock_path(out).exists()
    with_frames = invoke("info", out)
    assert with_frames.exit_code == 0 and "interrupted" in with_frames.stdout, with_frames.output
    assert ck.counts["frames"] >= 1
    r = invoke("run", cfg_path, "-o", out, "--resume", "--quiet")    # space freed: no limit
    assert r.exit_code == 0, r.stderr
    assert_same_datasets(out, ref)


def _limit_file_size_small():
    resource.setrlimit(resource.RLIMIT_FSIZE, (60_000, 60_000))   # below the file at frame 0 (~100 kB)


def test_resume_into_a_full_disk_answers_in_one_line_and_keeps_the_file(tmp_path):
    """--resume under a file-size limit below the trajectory (the rebuild of the trajectory would hit
    it; HDF5 crashed with a segmentation fault, exit -11, tearing down the failed copy): refused before
    the rebuild, one line with exit 1 naming the limit, no temporary copy left, the files untouched,
    and once the limit is gone the run resumes and completes."""
    cfg_path = write_toml(tmp_path / "c.toml", tiny(**LONG))
    out = tmp_path / "run.h5"
    env = {**os.environ, "NUMBA_NUM_THREADS": "1"}
    r = subprocess.run(mpfield_cmd("run", cfg_path, "-o", out, "--quiet"), capture_output=True, text=True,
                       preexec_fn=_limit_file_size, timeout=300, env=env)
    assert r.returncode == 1, r.stderr
    ck_path = C.checkpoint_path(out)
    before = out.read_bytes(), ck_path.read_bytes()
    r = subprocess.run(mpfield_cmd("run", cfg_path, "-o", out, "--resume", "--quiet"), capture_output=True,
                       text=True, preexec_fn=_limit_file_size_small, timeout=300, env=env)
    assert r.returncode == 1, (r.returncode, r.stderr)
    line = one_error_line(r.stderr)
    assert "File too large (the file-size limit, ulimit -f, is 60000 bytes" in line, line
    assert "--resume" in line and "checkpoint at step" in line, line
    assert (out.read_bytes(), ck_path.read_bytes()) == before
    assert not out.with_name(out.name + ".resume.tmp").exists() and not lock_path(out).exists()
    r = invoke("run", cfg_path, "-o", out, "--resume", "--quiet")
    assert r.exit_code == 0, r.stderr


def test_resume_with_less_free_space_than_the_file_is_refused_in_one_line(tmp_path, monkeypatch):
    """The rebuild of a resume writes a copy of the trajectory beside it: with less free space than the
    file holds it is refused before it starts, exit 1, one line naming the space, nothing changed."""
    import shutil as _shutil
    from mpfield.io import writer as W
    cfg_path = write_toml(tmp_path / "c.toml", tiny(**LONG))
    out = tmp_path / "run.h5"
    r = subprocess.run(mpfield_cmd("run", cfg_path, "-o", out, "--quiet"), capture_output=True, text=True,
                       preexec_fn=_limit_file_size, timeout=300, env={**os.environ, "NUMBA_NUM_THREADS": "1"})
    assert r.returncode == 1, r.stderr
    before = out.read_bytes(), C.checkpoint_path(out).read_bytes()
    real = _shutil.disk_usage
    monkeypatch.setattr(W.shutil, "disk_usage", lambda p: real(p)._replace(free=1000))
    r = invoke("run", cfg_path, "-o", out, "--resume", "--quiet")
    assert r.exit_code == 1, r.output
    line = one_error_line(r.stderr)
    assert f"No space left on device (1000 bytes free in {tmp_path}; rebuilding the trajectory for the resume " \
           f"needs about {len(before[0])})" in line and "--resume" in line, line
    assert (out.read_bytes(), C.checkpoint_path(out).read_bytes()) == before
    assert not out.with_name(out.name + ".resume.tmp").exists() and not lock_path(out).exists()
    monkeypatch.setattr(W.shutil, "disk_usage", real)
    assert invoke("run", cfg_path, "-o", out, "--resume", "--quiet").exit_code == 0


@pytest.fixture
def restore_handlers():
    old = {s: signal.getsignal(s) for s in (signal.SIGINT, signal.SIGTERM)}
    yield
    for s, h in old.items():
        signal.signal(s, h)


@pytest.mark.parametrize("sig,code", [(signal.SIGINT, 130), (signal.SIGTERM, 143)])
def test_signal_during_jit_warm_up_exits_128_plus_signum_and_writes_nothing(tmp_path, monkeypatch,
                                                                              restore_handlers, sig, code):
    """SIGINT in the warm-up gave click's "Aborted!" and exit 1 (the health-check code) with a
    0-frame file left; SIGTERM exited 143 silently."""
    real = runner._warm_up

    def warm_up(cfg, sim):
        signal.raise_signal(sig)
        real(cfg, sim)
    monkeypatch.setattr(runner, "_warm_up", warm_up)
    cfg_path = write_toml(tmp_path / "c.toml", tiny(**LONG))
    r = invoke("run", cfg_path, "-o", tmp_path / "run.h5", "--quiet")
    assert r.exit_code == code, r.stderr
    line = one_error_line(r.stderr)
    assert signal.Signals(sig).name in line and "before anything was written" in line
    assert sorted(p.name for p in tmp_path.iterdir()) == ["c.toml"]


def test_signal_while_loading_the_config_exits_130(tmp_path, monkeypatch, restore_handlers):
    import sys
    cli_run = sys.modules["mpfield.cli.run"]

    def load(*a):
        signal.raise_signal(signal.SIGINT)
    monkeypatch.setattr(cli_run, "load_config", load)
    r = invoke("run", write_toml(tmp_path / "c.toml", tiny(**LONG)), "--quiet")
    assert r.exit_code == 130 and "SIGINT" in one_error_line(r.stderr) and "Aborted" not in r.stderr


def _unwritable():
    try:
        with open("/sys/x.h5", "w"):
            pass
    except OSError:
        return False
    os.unlink("/sys/x.h5")
    return True


needs_sys = pytest.mark.skipif(not os.path.isdir("/sys") or _unwritable(), reason="needs an unwritable /sys")


@needs_sys
def test_unwritable_run_output_is_one_line_exit_2(tmp_path):
    cfg_path = write_toml(tmp_path / "c.toml", tiny(**LONG))
    r = invoke("run", cfg_path, "-o", "/sys/x.h5")
    assert r.exit_code == 2 and "-o /sys/x.h5: cannot write there" in one_error_line(r.stderr)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["c.toml"]


@needs_sys
def test_unwritable_analyse_json_is_one_line_exit_2(quick):
    r = invoke("analyse", quick, "--json", "/sys/x.json")
    assert r.exit_code == 2 and "--json /sys/x.json: cannot write there" in one_error_line(r.stderr)


@needs_sys
def test_unwritable_plot_output_is_one_line_exit_2(quick):
    pytest.importorskip("matplotlib")
    r = invoke("plot", quick, "-o", "/sys/x.png")
    assert r.exit_code == 2 and "-o /sys/x.png: cannot write there" in one_error_line(r.stderr)


def test_resume_of_a_foreign_file_is_refused_byte_identical(tmp_path):
    cfg_path = write_toml(tmp_path / "c.toml", tiny(**LONG))
    notes = tmp_path / "notes.txt"
    notes.write_text("a week of lab notes\n")
    for flag in ("--resume", "--force"):
        r = invoke("run", cfg_path, "-o", notes, flag)
        assert r.exit_code == 2 and "is not an mpfield trajectory" in one_error_line(r.stderr)
        assert notes.read_text() == "a week of lab notes\n"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["c.toml", "notes.txt"]


def test_info_and_analyse_on_a_truncated_file_answer_in_one_line(quick, tmp_path):
    bad = tmp_path / "cut.h5"
    shutil.copy(quick, bad)
    os.truncate(bad, int(0.6 * os.path.getsize(bad)))
    for cmd in ("info", "analyse"):
        r = invoke(cmd, bad)
        assert r.exit_code == 2 and "truncated" in one_error_line(r.stderr), r.stderr
        assert "complete" not in r.stdout


def test_a_write_failure_while_recording_a_failed_step_keeps_one_line(tmp_path, monkeypatch):
    """The health check fails, and the disk fills as the failure is written: the user sees the
    simulation's one-line error (exit 1) and a warning that the file could not record it, no
    traceback; the lock is gone and the file is readable (its status stays "running")."""
    import errno
    from mpfield.errors import SimulationError
    from mpfield.engine.simulation import Simulation
    from mpfield.io.writer import TrajectoryWriter
    cfg = write_toml(tmp_path / "c.toml", tiny(time={"equilibrate": 0.0, "duration": 4.0, "output_every": 2.0}))
    out = tmp_path / "run.h5"
    real_advance, real_status = Simulation.advance, TrajectoryWriter.set_status
    calls = []

    def collapse_once(self, n):
        calls.append(n)
        if len(calls) == 2:            # the first call is the warm-up step on a throw-away copy
            raise SimulationError("step 3 (t = 0.6): cell 2 area collapsed", step=3, t=0.6, cell=2, cause="area")
        return real_advance(self, n)

    def full_disk(self, status):
        if status.startswith("failed"):
            raise OSError(errno.ENOSPC, "No space left on device")
        return real_status(self, status)
    monkeypatch.setattr(Simulation, "advance", collapse_once)
    monkeypatch.setattr(TrajectoryWriter, "set_status", full_disk)
    r = invoke("run", cfg, "-o", out, "--quiet")
    assert r.exit_code == 1, r.stderr
    line = one_error_line(r.stderr)
    assert "area collapsed" in line, line
    assert "could not record" in r.stderr and "No space left on device" in r.stderr, r.stderr
    assert not lock_path(out).exists()
    monkeypatch.undo()
    info = invoke("info", out)
    assert info.exit_code == 0 and "interrupted" in info.stdout, info.stdout
