"""The mpfield command line: wiring and exit codes only (physics is never tested through the CLI)."""

from __future__ import annotations

import os

import h5py
import numpy as np
import pytest
from click.testing import CliRunner

import mpfield
from mpfield.cli import cli
from mpfield.config import dump_toml
from mpfield.io import schema as S
from mpfield.io.lock import lock_path

from runhelpers import assert_same_datasets, tiny, write_toml

FAST = {"time": {"equilibrate": 0.0, "duration": 4.0, "output_every": 2.0}}


def invoke(*args):
    return CliRunner().invoke(cli, [str(a) for a in args], catch_exceptions=False)


def test_version():
    r = invoke("--version")
    assert r.exit_code == 0 and mpfield.__version__ in r.stdout


def _tables(**t):
    return tiny(**{**FAST, **t})


BAD = [
    # (id, config tables or raw TOML text, extra args, text the one-line message must contain)
    ("wrong-type", _tables(adhesion={"sigma": "high"}), [], "[adhesion] sigma"),
    ("wrong-type-set", _tables(), ["--set", "model.gamma=[1]"], "[model] gamma"),
    ("length", _tables(domain={"Lx": 0}), [], "[domain] Lx"),
    ("rate", _tables(model={"J0": 0.0}), [], "[model] J0"),
    ("dt", _tables(time={"substeps": 0}), [], "[time] substeps"),
    ("negative-sigma", _tables(), ["--set", "adhesion.sigma=-0.5"], "[adhesion] sigma"),
    ("overlap", _tables(neighbours={"overlap": 0.0}), [], "[neighbours] overlap"),
    ("leak", _tables(box={"leak": 1.0}), [], "[box] leak"),
    ("ny-odd", _tables(cells={"ny": 3}), [], "[cells] ny"),
    ("box-too-large", _tables(box={"size": 64}), [], "[box] size"),
    ("box-too-small", _tables(box={"size": 20}), [], "[box] size"),
    ("output-every", _tables(time={"output_every": 0.3}), [], "[time] output_every"),
    ("pin-missing-cell", _tables(adhesion={"pins": [{"cells": [0, 16], "omega": 1.0, "start": 0.0, "end": 1.0}]}),
     [], "[adhesion.pins] cells"),
    ("pin-window", _tables(adhesion={"pins": [{"cells": [0, 1], "omega": 1.0, "start": 2.0, "end": 2.0}]}),
     [], "[adhesion.pins] end"),
    ("unknown-key", _tables(adhesion={"sigmaa": 1.0}), [], "did you mean 'sigma'"),
    ("unknown-set", _tables(), ["--set", "adhesion.tua=3"], "did you mean 'tau'"),
    ("malformed", "[domain]\nLx = = 3\n", [], "line 2"),
    ("init-from-missing", _tables(init={"from": "nope.h5"}), [], "[init] from"),
    ("threads", _tables(), ["--threads", "0"], "--threads"),
    ("on-collapse", _tables(cells={"on_collapse": "remove"}), [], "[cells] on_collapse = 'remove' is invalid: allowed"),
    ("extrude-area", _tables(), ["--set", "cells.extrude_area=0"], "[cells] extrude_area = 0.0 is invalid: must lie in (0, 1)"),
    ("extrude-area-type", _tables(cells={"extrude_area": "small"}), [], "[cells] extrude_area"),
    # issue 27: validation that knows the machine and the physics
    ("seed-64-bit", _tables(), ["--set", f"run.seed={2**64}"], "[run] seed = 18446744073709551616 is invalid: must be < 2**64"),
    ("duration-below-output-every", _tables(time={"duration": 1.0, "output_every": 2.0}), [],
     "[time] duration = 1.0 is invalid: must be at least time.output_every"),
    ("too-dense-nx", _tables(), ["--set", "cells.nx=10"], "[cells] nx = 10 is invalid: too many cells for the domain"),
    ("too-dense-400", _tables(cells={"nx": 20, "ny": 20}), [], "400 cells of target area"),
    ("schedule-memory", _tables(), ["--set", "time.duration=1e12"], "of memory"),
    ("extrude-area-initial", _tables(cells={"on_collapse": "extrude", "extrude_area": 0.2}), [],
     "[cells] extrude_area = 0.2 is invalid: must be below the area of the initial discs (0.175 pi R^2"),
]


@pytest.mark.parametrize("case,tables,extra,needle", BAD, ids=[b[0] for b in BAD])
def test_bad_config_exit_2_one_line_no_file(tmp_path, compile_calls, case, tables, extra, needle):
    """One line, exit 2, nothing written, and before any compile (on a cold numba cache the missing
    [init] from file was answered only after 30 s of it)."""
    cfg = tmp_path / "bad.toml"
    cfg.write_text(tables if isinstance(tables, str) else dump_toml(tables))
    r = invoke("run", cfg, *extra)
    assert r.exit_code == 2, r.stderr
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and needle in lines[0], r.stderr
    assert sorted(p.name for p in tmp_path.iterdir()) == ["bad.toml"]
    assert compile_calls == [], f"{case}: the kernels were compiled before the error"


def test_a_source_read_and_refused_is_answered_before_any_compile(tmp_path, request):
    """The [init] from source is found but refused once read (its digest is not [init] sha256): the
    error comes before the compile, as for a missing source."""
    cfg = write_toml(tmp_path / "a.toml", _tables())
    assert invoke("run", cfg, "-o", tmp_path / "src.h5").exit_code == 0
    called = request.getfixturevalue("compile_calls")        # the source run above compiles for real
    r = invoke("run", cfg, "--set", f"init.from={tmp_path / 'src.h5'}", "--set", "init.sha256=" + "0" * 64,
               "-o", tmp_path / "b.h5")
    assert r.exit_code == 2 and "has changed since this config was written" in r.stderr, r.stderr
    assert called == [] and not (tmp_path / "b.h5").exists()


def test_missing_config_file(tmp_path):
    r = invoke("run", tmp_path / "nope.toml")
    assert r.exit_code == 2 and "not found" in r.stderr and len(r.stderr.strip().splitlines()) == 1
    assert list(tmp_path.iterdir()) == []


def test_binary_config_file(tmp_path):
    cfg = tmp_path / "run.h5"
    cfg.write_bytes(b"\x89HDF\r\n\x1a\n\x00\xff\xfe")
    r = invoke("run", cfg)
    assert r.exit_code == 2 and "not a text (UTF-8 TOML) file" in r.stderr
    assert len(r.stderr.strip().splitlines()) == 1 and sorted(p.name for p in tmp_path.iterdir()) == ["run.h5"]


def test_output_exists_needs_resume_or_force(tmp_path):
    cfg = write_toml(tmp_path / "c.toml", _tables())
    assert invoke("run", cfg).exit_code == 0
    before = (tmp_path / "c.h5").read_bytes()
    r = invoke("run", cfg)
    assert r.exit_code == 2 and "(the default output of c.toml) exists" in r.stderr and "--resume" in r.stderr
    assert len(r.stderr.strip().splitlines()) == 1
    assert (tmp_path / "c.h5").read_bytes() == before
    r = invoke("run", cfg, "-o", tmp_path / "c.h5")                   # the error names what was given
    assert r.exit_code == 2 and r.stderr.startswith(f"mpfield: error: -o {tmp_path / 'c.h5'} exists"), r.stderr
    r = invoke("run", cfg, "--resume")                                 # complete: said once
    assert r.exit_code == 0 and r.stderr.count("already complete") == 1, r.stderr
    r = invoke("run", cfg, "--set", "output.path=nodir/x.h5")
    assert r.exit_code == 2 and r.stderr.startswith("mpfield: error: output.path = "), r.stderr
    assert invoke("run", cfg, "--force").exit_code == 0


def test_output_path_rules(tmp_path):
    sub = tmp_path / "cfgs"
    sub.mkdir()
    cfg = write_toml(sub / "a.toml", _tables())
    r = invoke("run", cfg)                                        # beside the config
    assert r.exit_code == 0 and (sub / "a.h5").exists()
    assert "complete: 3 frames" in r.stderr and str(sub / "a.h5") in r.stderr
    cfg2 = write_toml(sub / "b.toml", _tables(output={"path": "out/b_run.h5"}))
    (sub / "out").mkdir()
    assert invoke("run", cfg2).exit_code == 0 and (sub / "out" / "b_run.h5").exists()   # relative to config
    assert invoke("run", cfg2, "-o", tmp_path / "x.h5").exit_code == 0 and (tmp_path / "x.h5").exists()


def test_relative_paths_given_with_set_are_relative_to_the_current_directory(tmp_path, monkeypatch):
    """--set output.path / init.from are typed in the shell: relative to the current directory (as
    mpfield sweep plan --set resolves them), not to the config's folder; written in the file, they stay
    relative to the file."""
    sub, here = tmp_path / "cfgs", tmp_path / "work"
    sub.mkdir()
    here.mkdir()
    cfg = write_toml(sub / "a.toml", _tables())
    monkeypatch.chdir(here)
    assert invoke("run", cfg, "--set", "output.path=src.h5").exit_code == 0
    assert (here / "src.h5").exists() and not (sub / "src.h5").exists()
    r = invoke("run", cfg, "--set", "init.from=src.ckpt.h5", "-o", "b.h5")          # found here, not in cfgs/
    assert r.exit_code == 0, r.stderr
    with h5py.File(here / "b.h5", "r") as f:
        assert f'from = "{here / "src.ckpt.h5"}"' in f.attrs[S.A_CONFIG]
    r = invoke("run", cfg, "--set", "output.path=nodir/x.h5")
    assert r.exit_code == 2 and str(here / "nodir") in r.stderr and str(sub) not in r.stderr, r.stderr
    cfg2 = write_toml(sub / "c.toml", _tables(output={"path": "c_run.h5"}))          # in the file: beside it
    assert invoke("run", cfg2).exit_code == 0 and (sub / "c_run.h5").exists()


def test_resolved_config_reproduces_the_run(tmp_path):
    cfg = write_toml(tmp_path / "a.toml", _tables(adhesion={"sigma": 1.1}))
    assert invoke("run", cfg, "--set", "run.seed=7", "--quiet").exit_code == 0
    r = invoke("info", tmp_path / "a.h5", "--config")
    assert r.exit_code == 0
    (tmp_path / "replay").mkdir()
    replay = tmp_path / "replay" / "a.toml"
    replay.write_text(r.stdout)
    with h5py.File(tmp_path / "a.h5", "r") as f:
        assert f.attrs[S.A_CONFIG] + "\n" == r.stdout
        assert f.attrs[S.A_SEED] == 7
    assert invoke("run", replay).exit_code == 0
    assert_same_datasets(tmp_path / "a.h5", tmp_path / "replay" / "a.h5")


def test_info_reports_complete_failed_interrupted(tmp_path):
    ok = write_toml(tmp_path / "ok.toml", _tables())
    assert invoke("run", ok).exit_code == 0
    r = invoke("info", tmp_path / "ok.h5")
    assert r.exit_code == 0 and "state:       complete" in r.stdout and "frames:      3" in r.stdout
    for k in ("numba", "numpy", "h5py", "cpu:", "config:", "[adhesion]"):
        assert k in r.stdout
    # failed: the literal squared adhesion at omega = 1 blows up (MODEL §2)
    bad = write_toml(tmp_path / "bad.toml", _tables(adhesion={"form": "squared", "mean": 1.0, "sigma": 0.0,
                                                             "pins": []}, time={"duration": 100.0}))
    with pytest.warns(RuntimeWarning):
        r = invoke("run", bad)
    assert r.exit_code == 1 and r.stderr.strip().splitlines()[-1].startswith("mpfield: error: step")
    r = invoke("info", tmp_path / "bad.h5")
    assert r.exit_code == 0 and "state:       failed: step" in r.stdout
    # interrupted = status running without a live lock holder; running = a live holder
    with h5py.File(tmp_path / "ok.h5", "r+") as f:
        f[S.STATUS][()] = np.bytes_(S.STATUS_RUNNING)
    assert "state:       interrupted" in invoke("info", tmp_path / "ok.h5").stdout
    lock_path(tmp_path / "ok.h5").write_text(f"{os.getpid()} {os.uname().nodename}\n")
    assert "state:       running" in invoke("info", tmp_path / "ok.h5").stdout
    lock_path(tmp_path / "ok.h5").write_text("999999999 " + os.uname().nodename + "\n")
    assert "state:       interrupted" in invoke("info", tmp_path / "ok.h5").stdout


def test_info_on_bad_files(tmp_path):
    r = invoke("info", tmp_path / "nope.h5")
    assert r.exit_code == 2 and len(r.stderr.strip().splitlines()) == 1
    (tmp_path / "x.h5").write_bytes(b"not hdf5")
    assert invoke("info", tmp_path / "x.h5").exit_code == 2


def test_threads_and_quiet_progress(tmp_path):
    import numba
    before = numba.get_num_threads()
    cfg = write_toml(tmp_path / "a.toml", _tables(time={"duration": 20.0}))
    try:
        r = invoke("run", cfg, "--threads", "1", "--quiet")
        assert numba.get_num_threads() == 1
    finally:
        numba.set_num_threads(before)
    assert r.exit_code == 0
    ticks = [l for l in r.stderr.splitlines() if "steps/s  ETA" in l]
    assert 9 <= len(ticks) <= 11 and "100%" in ticks[-1]          # one line per ~10 %


def test_running_output_is_locked(tmp_path):
    cfg = write_toml(tmp_path / "a.toml", _tables())
    lock_path(tmp_path / "a.h5").write_text(f"{os.getppid()} {os.uname().nodename}\n")
    r = invoke("run", cfg)
    assert r.exit_code == 2 and "being written by process" in r.stderr
    assert not (tmp_path / "a.h5").exists()


def test_info_lists_the_extrusions(tmp_path_factory):
    from trajhelpers import extruded_trajectory
    r = invoke("info", extruded_trajectory(tmp_path_factory))
    assert r.exit_code == 0 and "extrusions:  1: t = 137.2 (cell 5)" in r.stdout
    assert "on_collapse = \"extrude\"" in r.stdout          # the resolved config says why


def test_info_shows_the_progress_of_a_run_still_equilibrating(tmp_path):
    """No frame yet (equilibration frames off): info's progress comes from the last checkpoint: the
    time reached, the share of the steps, the rate since the start and the ETA (it said only 'no
    frame yet' for the whole equilibration, minutes in the paper configs)."""
    import signal
    from mpfield import Config, runner
    from mpfield.cli.run import progress_text
    from mpfield.io.checkpoint import checkpoint_path
    from mpfield.io.trajectory import open_trajectory
    cfg = Config.from_dict(_tables(time={"equilibrate": 400.0, "duration": 4.0, "output_every": 2.0},
                                   output={"checkpoint_seconds": 0.1, "equilibration_frames": False}))
    out = tmp_path / "eq.h5"
    sent = []

    def stop_after_a_checkpoint(p):
        if not sent and checkpoint_path(out).exists():
            sent.append(1)
            os.kill(os.getpid(), signal.SIGTERM)
    with pytest.raises(runner.RunInterrupted):
        runner.run(cfg, out, on_progress=stop_after_a_checkpoint)
    with open_trajectory(out) as tr:
        assert tr.n_frames == 0
        text = progress_text(tr)
    assert "equilibrating (" in text and "% of the 2020 steps, at its last checkpoint)" in text, text
    assert "steps/s, ETA" in text and text.startswith("t = -"), text
    r = invoke("info", out)
    assert r.exit_code == 0 and "at its last checkpoint" in r.stdout, r.stdout
