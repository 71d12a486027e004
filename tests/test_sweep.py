"""`mpfield sweep` (issue 5): planning, local and dask executors, resumability, the SLURM array,
run-one, analysis and the sweep figures.

Every run is configs/small_sweep.toml's 4 x 4 tissue (a few seconds each once numba's cache is
warm); the end-to-end sweeps are module fixtures shared by the tests that compare against them.
"""

from __future__ import annotations

import csv
import json
import os
import shutil
import signal
import socket
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

from mpfield import sweep
from mpfield.config import Config
from mpfield.cli import cli
from mpfield.io.lock import holder
from mpfield.io.trajectory import open_trajectory
from runhelpers import SWEEP_BASE as BASE

ROOT = Path(__file__).resolve().parents[1]
SMALL = ROOT / "configs" / "small_sweep.toml"
PAPER = ROOT / "configs" / "paper_sweep.toml"



def invoke(*args):
    return CliRunner().invoke(cli, [str(a) for a in args], catch_exceptions=False)


def write_spec(path: Path, sweep_table: str, base: str = BASE) -> Path:
    path.write_text(base + "\n[sweep]\n" + sweep_table)
    return path


def tree(directory: Path) -> dict:
    """path -> (size, mtime_ns) of every file under directory."""
    return {p.relative_to(directory): (p.stat().st_size, p.stat().st_mtime_ns)
            for p in sorted(directory.rglob("*")) if p.is_file()}


# ---- planning -----------------------------------------------------------------------------------
def test_grid_expansion(tmp_path):
    spec = sweep.parse_spec(write_spec(tmp_path / "s.toml", '''
"adhesion.tau" = {log = [1e1, 1e3], num = 3}
"adhesion.sigma" = [0.5, 1.5]
seeds = [0, 7]
'''))
    assert spec.keys == ("adhesion.tau", "adhesion.sigma")
    assert spec.axes[0][1] == (10.0, 100.0, 1000.0)
    points = sweep.expand(spec)
    assert len(points) == spec.n_points == 3 * 2 * 2
    # first key slowest, seeds fastest; every config carries its values
    assert [(dict(p.values)["adhesion.tau"], dict(p.values)["adhesion.sigma"], p.seed) for p in points[:4]] == \
        [(10.0, 0.5, 0), (10.0, 0.5, 7), (10.0, 1.5, 0), (10.0, 1.5, 7)]
    for p in points:
        v = dict(p.values)
        assert (p.config.adhesion.tau, p.config.adhesion.sigma, p.config.run.seed) == \
            (v["adhesion.tau"], v["adhesion.sigma"], p.seed)
        assert p.config.output.path == "out.h5"
    assert len({p.id for p in points}) == len(points)
    # nested (unquoted) keys and a seed count mean the same
    spec2 = sweep.parse_spec(write_spec(tmp_path / "s2.toml", '''
adhesion.tau = {log = [1e1, 1e3], num = 3}
adhesion.sigma = [0.5, 1.5]
seeds = 1
'''))
    assert spec2.axes == spec.axes and spec2.seeds == (0,)


def test_linspace_grid_gives_exactly_1_1(tmp_path):
    assert np.linspace(0.1, 1.5, 8)[5] != 1.1          # why the rounding to 12 digits is needed
    spec = sweep.parse_spec(write_spec(tmp_path / "s.toml", '"adhesion.sigma" = {lin = [0.1, 1.5], num = 8}\n'))
    sig = spec.axes[0][1]
    assert sig[5] == 1.1 and sig == (0.1, 0.3, 0.5, 0.7, 0.9, 1.1, 1.3, 1.5)
    # the paper's grid: 1.1 is on it, and tau = 1e4 exactly
    paper = sweep.parse_spec(PAPER)
    assert 1.1 in dict(paper.axes)["adhesion.sigma"] and 1e4 in dict(paper.axes)["adhesion.tau"]
    assert paper.n_points == 72
    # a list value 1.1 and the grid value give the same run id
    listed = sweep.expand(sweep.parse_spec(write_spec(tmp_path / "l.toml", '"adhesion.sigma" = [1.1]\n')))
    gridded = [p for p in sweep.expand(spec) if dict(p.values)["adhesion.sigma"] == 1.1]
    assert listed[0].id == gridded[0].id


def test_ids_are_stable(tmp_path):
    a = sweep.plan(write_spec(tmp_path / "a.toml", '"adhesion.sigma" = [0.5, 1.5]\n"adhesion.tau" = [10.0, 100]\n'),
                   tmp_path / "A")
    b = sweep.plan(write_spec(tmp_path / "b.toml", '"adhesion.tau" = [100.0, 10]\n"adhesion.sigma" = [1.5, 0.5]\n'),
                   tmp_path / "B")
    # same points, other key and value order: same ids (derived from values, not positions)
    assert sorted(p.id for p in a.points) == sorted(p.id for p in b.points)
    again = sweep.plan(tmp_path / "a.toml", tmp_path / "A")
    assert [p.id for p in again.points] == [p.id for p in a.points] and again.kept == [p.id for p in a.points]
    keys, rows = sweep.read_manifest(tmp_path / "A")
    assert keys == ["adhesion.sigma", "adhesion.tau"]
    assert [r.id for r in rows] == [p.id for p in a.points]
    assert all(r.status == "pending" for r in rows)
    for p in a.points:
        assert (tmp_path / "A" / "runs" / p.id / "config.toml").is_file()


def test_replan_of_extended_grid_keeps_old_runs(tmp_path):
    d = tmp_path / "S"
    first = sweep.plan(write_spec(tmp_path / "s.toml", '"adhesion.sigma" = [0.5, 1.5]\n'), d)
    for p in first.points:                                      # stand-ins for a run's output
        (d / "runs" / p.id / "marker").write_text("kept")
    before = tree(d / "runs")
    second = sweep.plan(write_spec(tmp_path / "s.toml", '"adhesion.sigma" = [0.5, 1.0, 1.5]\n'), d)
    assert len(second.points) == 3 and len(second.new) == 1
    assert sorted(second.kept) == sorted(p.id for p in first.points)
    after = tree(d / "runs")
    assert all(after[k] == v for k, v in before.items())        # old configs and files untouched
    assert [r.id for r in sweep.read_manifest(d)[1]] == [p.id for p in second.points]


def test_bad_grid_value_exits_2_and_writes_nothing(tmp_path):
    spec = write_spec(tmp_path / "s.toml", '"adhesion.tau" = [10.0, 100.0]\n"adhesion.sigma" = [0.5, -1.0]\n')
    r = invoke("sweep", "plan", spec, "-d", tmp_path / "new")
    assert r.exit_code == 2
    assert "sweep point 1" in r.stderr and "adhesion.tau=10.0, adhesion.sigma=-1.0" in r.stderr
    assert "[adhesion] sigma" in r.stderr
    assert not (tmp_path / "new").exists()
    # into an existing sweep directory: nothing changes there either
    good = sweep.plan(write_spec(tmp_path / "g.toml", '"adhesion.sigma" = [0.5]\n'), tmp_path / "old")
    before = tree(tmp_path / "old")
    assert invoke("sweep", "plan", spec, "-d", tmp_path / "old").exit_code == 2
    assert tree(tmp_path / "old") == before and good.points
    # an unknown key and a malformed grid name the key
    for table, text in [('"adhesion.sigmaa" = [1.0]\n', "did you mean 'sigma'"),
                        ('"adhesion.tau" = {log = [0, 10], num = 3}\n', "'adhesion.tau'"),
                        ('"adhesion.tau" = {geom = [1, 10], num = 3}\n', "'adhesion.tau'")]:
        r = invoke("sweep", "plan", write_spec(tmp_path / "x.toml", table), "-d", tmp_path / "x")
        assert r.exit_code == 2 and text in r.stderr, r.stderr
        assert not (tmp_path / "x").exists()


def test_base_path_is_relative_to_the_spec(tmp_path):
    (tmp_path / "cfg").mkdir()
    (tmp_path / "cfg" / "b.toml").write_text(BASE.replace("[base.", "["))
    spec = tmp_path / "cfg" / "s.toml"
    spec.write_text('base = "b.toml"\n[sweep]\n"adhesion.sigma" = [0.5]\n')
    (p,) = sweep.expand(sweep.parse_spec(spec))
    assert p.config.domain.Lx == 60 and p.config.time.duration == 8.0


def test_unreadable_spec_or_base_is_one_line_naming_the_file(tmp_path):
    r = invoke("sweep", "plan", tmp_path / "none.toml", "-d", tmp_path / "d")
    assert r.exit_code == 2 and "sweep spec not found" in r.stderr and "none.toml" in r.stderr
    spec = tmp_path / "s.toml"
    spec.write_text('base = "missing.toml"\n[sweep]\n"adhesion.sigma" = [0.5]\n')
    r = invoke("sweep", "plan", spec, "-d", tmp_path / "d")
    assert r.exit_code == 2 and "base file 'missing.toml' not found" in r.stderr and "not found" in r.stderr
    (tmp_path / "missing.toml").write_text("[domain]\nLx = = 3\n")
    r = invoke("sweep", "plan", spec, "-d", tmp_path / "d")
    assert r.exit_code == 2 and "malformed TOML" in r.stderr and "line 2" in r.stderr
    assert len(r.stderr.strip().splitlines()) == 1 and not (tmp_path / "d").exists()


# ---- end to end ---------------------------------------------------------------------------------
def _plan_small(directory: Path):
    r = invoke("sweep", "plan", SMALL, "-d", directory)
    assert r.exit_code == 0, r.stderr
    return sweep.read_manifest(directory)[1]


@pytest.fixture(scope="module")
def local_sweep(tmp_path_factory):
    """small_sweep run with the local executor, 2 jobs, uninterrupted; analysed."""
    d = tmp_path_factory.mktemp("local") / "small"
    rows = _plan_small(d)
    assert len(rows) == 4
    t0 = time.monotonic()
    finished = []
    rep = sweep.run(d, executor="local", jobs=2, on_finished=finished.append)
    print(f"local sweep: {time.monotonic() - t0:.1f} s")
    assert rep.count("complete") == 4 and sorted(o.id for o in finished) == sorted(r.id for r in rows)
    assert all(o.directory == d for o in finished)
    sweep.analyse(d)
    return d


def test_local_end_to_end(local_sweep):
    keys, rows = sweep.read_manifest(local_sweep)
    assert [r.status for r in rows] == ["complete"] * 4
    s = (local_sweep / "summary.csv").read_text().splitlines()
    assert s[0] == ("id,adhesion.tau,adhesion.sigma,seed,D_diff,beta,dN_final,psi6_final,shape_index,"
                    "shape_frac_above,n_extruded,overrides,source")
    assert all(line.split(",")[10] == "0.0" for line in s[1:])     # no run removed a cell
    assert len(s) == 5
    assert all(line.split(",")[8:10] == ["nan", "nan"] for line in s[1:])     # small_sweep stores no fields
    for r in rows:
        with open_trajectory(local_sweep / "runs" / r.id / "out.h5") as tr:
            cfg = tr.config
            assert (cfg.adhesion.tau, cfg.adhesion.sigma) == (r.values["adhesion.tau"], r.values["adhesion.sigma"])
    m = (local_sweep / "summary_mean.csv").read_text().splitlines()
    assert m[0].startswith("adhesion.tau,adhesion.sigma,n_seeds,D_diff,D_diff_sem") and len(m) == 5
    # a second run has nothing to do
    again = invoke("sweep", "run", local_sweep, "--jobs", "2", "--quiet")
    assert again.exit_code == 0 and "4 complete" in again.stderr


def test_dask_gives_the_same_summary(local_sweep, tmp_path):
    distributed = pytest.importorskip("distributed")
    d = tmp_path / "small"
    _plan_small(d)
    t0 = time.monotonic()
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None) as cl:
        rep = sweep.run(d, executor="dask", scheduler=cl.scheduler_address)
    print(f"dask sweep: {time.monotonic() - t0:.1f} s")
    assert rep.count("complete") == 4
    sweep.analyse(d)
    # runs are deterministic: the same numbers, bitwise (the CSV holds repr() of every float)
    assert (d / "summary.csv").read_bytes() == (local_sweep / "summary.csv").read_bytes()


def test_summaries_written_before_n_extruded_are_read(local_sweep, tmp_path):
    """A summary.csv without the n_extruded column (written before extrusions existed) is a valid --keep
    source, its rows carried with n_extruded = 0 (those runs removed no cell); a summary_mean.csv without
    it draws the three heat maps it has."""
    pytest.importorskip("matplotlib")
    from mpfield.plotting.sweep import heatmaps
    d = tmp_path / "small"
    shutil.copytree(local_sweep, d)

    def drop(path, col="n_extruded"):
        rows = list(csv.reader(path.open()))
        keep = [k for k, h in enumerate(rows[0]) if not h.startswith(col)]
        path.write_text("".join(",".join(r[k] for k in keep) + "\n" for r in rows))

    old = tmp_path / "old_summary.csv"
    shutil.copy(d / "summary.csv", old)
    drop(old)
    assert "n_extruded" not in old.read_text()
    _, rows = sweep.read_manifest(d)
    shutil.rmtree(d / "runs" / rows[1].id)
    r = invoke("sweep", "analyse", d, "--keep", old)
    assert r.exit_code == 0, r.stderr
    carried = next(x for x in csv.DictReader((d / "summary.csv").open()) if x["id"] == rows[1].id)
    assert carried["n_extruded"] == "0.0" and carried["source"] == f"kept:{old}"
    drop(d / "summary_mean.csv")
    assert len(heatmaps(d).axes) == 6


def test_keep_carries_rows_of_lost_runs_and_checks_them(local_sweep, tmp_path, caplog):
    """--keep: rows of runs whose trajectories are gone come from an earlier summary.csv of the sweep
    (marked in the source column), runs with a trajectory are analysed again (or left out, not carried,
    if not complete), and a file that is not such a summary is refused with a message naming the line."""
    d = tmp_path / "small"
    shutil.copytree(local_sweep, d)
    old = tmp_path / "old_summary.csv"
    shutil.copy(d / "summary.csv", old)
    _, rows = sweep.read_manifest(d)
    lost = rows[1]
    shutil.rmtree(d / "runs" / lost.id)                          # a trajectory deleted (scratch purged)
    without = sweep.analyse(d)
    assert lost.id in without.missing and len(without.rows) == 3
    caplog.clear()
    r = invoke("sweep", "analyse", d, "--keep", old)
    assert r.exit_code == 0, r.stderr
    assert f"3 runs analysed and 1 carried over from {old}" in r.stderr
    new = (d / "summary.csv").read_text().splitlines()
    ref = (local_sweep / "summary.csv").read_text().splitlines()
    assert len(new) == len(ref) == 5
    for a, b in zip(new[1:], ref[1:]):
        want = f"kept:{old}" if a.startswith(lost.id) else "run"
        assert a.rsplit(",", 1) == [b.rsplit(",", 1)[0], want]  # the same bits, carried or recomputed
    assert (d / "summary_mean.csv").read_bytes() == (local_sweep / "summary_mean.csv").read_bytes()
    assert f"carried over from {old}: {lost.id}" in caplog.text and "left out" not in caplog.text
    # carried again from that summary: the label of the first carry stays
    again = tmp_path / "again.csv"
    shutil.copy(d / "summary.csv", again)
    assert invoke("sweep", "analyse", d, "--keep", again).exit_code == 0
    assert (d / "summary.csv").read_text() == "\n".join(new) + "\n"
    # a run with a trajectory that is not complete (here unreadable: interrupted) is not carried
    (d / "runs" / lost.id).mkdir()
    (d / "runs" / lost.id / "out.h5").write_bytes(b"not hdf5")
    caplog.clear()
    r = invoke("sweep", "analyse", d, "--keep", old)
    assert r.exit_code == 0 and "3 runs analysed ->" in r.stderr
    assert f"were not carried over: their trajectories are in DIR but not complete: {lost.id}" in caplog.text
    assert len((d / "summary.csv").read_text().splitlines()) == 4
    shutil.rmtree(d / "runs" / lost.id)
    # a kept row that disagrees with a complete run is named; a NaN metric is read as NaN
    text = old.read_text().splitlines()
    i = next(k for k, line in enumerate(text) if line.startswith(rows[0].id))
    f = text[i].split(",")
    f[4] = repr(float(f[4]) * 2)
    text[i] = ",".join(f)
    j = next(k for k, line in enumerate(text) if line.startswith(lost.id))
    g = text[j].split(",")
    g[5] = "nan"                                                 # beta of the lost run
    text[j] = ",".join(g)
    bad = tmp_path / "changed.csv"
    bad.write_text("\n".join(text) + "\n")
    caplog.clear()
    r = invoke("sweep", "analyse", d, "--keep", bad)
    assert r.exit_code == 0 and f"differ from their rows in {bad} (analysed here; not the same bits): {rows[0].id}" \
        in caplog.text
    row = next(x for x in (d / "summary.csv").read_text().splitlines() if x.startswith(lost.id))
    assert row.split(",")[5] == "nan"
    # refused: a row of another sweep, a file of other columns, a missing file, a non-number, a short row
    other = tmp_path / "other.csv"
    other.write_text(text[0] + "\n\n" + text[1].replace(rows[0].id, "sigma9_tau9_s0-00000000") + "\n")
    r = invoke("sweep", "analyse", d, "--keep", other)
    assert r.exit_code == 2 and "line 3" in r.stderr and "not planned" in r.stderr   # the blank line counted
    r = invoke("sweep", "analyse", d, "--keep", d / "summary_mean.csv")
    assert r.exit_code == 2 and "not a summary.csv of this sweep" in r.stderr
    r = invoke("sweep", "analyse", d, "--keep", tmp_path / "nope.csv")
    assert r.exit_code == 2 and "no such file" in r.stderr
    f = old.read_text().splitlines()
    cells = f[2].split(",")
    cells[5] = "abc"                                             # beta
    f[2] = ",".join(cells)
    nan_file = tmp_path / "nan.csv"
    nan_file.write_text("\n".join(f) + "\n")
    r = invoke("sweep", "analyse", d, "--keep", nan_file)
    assert r.exit_code == 2 and "line 3" in r.stderr and "not a number" in r.stderr
    short = tmp_path / "short.csv"
    short.write_text("\n".join(old.read_text().splitlines()[:2]) + "\n" + old.read_text().splitlines()[2][:30] + "\n")
    r = invoke("sweep", "analyse", d, "--keep", short)
    assert r.exit_code == 2 and "line 3" in r.stderr and "truncated" in r.stderr


def test_keep_reads_a_summary_written_before_the_shape_index(local_sweep, tmp_path, caplog):
    """A summary.csv without the shape_index, shape_frac_above columns is carried with nan there,
    and its rows compare with their reruns on the metrics they have (no false 'differ')."""
    d = tmp_path / "small"
    shutil.copytree(local_sweep, d)
    lines = [line.split(",") for line in (d / "summary.csv").read_text().splitlines()]
    assert lines[0][8:10] == ["shape_index", "shape_frac_above"]
    old = tmp_path / "old_layout.csv"
    old.write_text("\n".join(",".join(c[:8] + c[10:]) for c in lines) + "\n")
    _, rows = sweep.read_manifest(d)
    lost = rows[2]
    shutil.rmtree(d / "runs" / lost.id)
    caplog.clear()
    r = invoke("sweep", "analyse", d, "--keep", old)
    assert r.exit_code == 0, r.stderr
    assert "written before the shape index" in caplog.text and "differ" not in caplog.text
    new = (d / "summary.csv").read_text().splitlines()
    assert new[0].split(",") == lines[0]
    row = next(x.split(",") for x in new if x.startswith(lost.id))
    assert row[4:10] == next(c for c in lines if c[0] == lost.id)[4:10] and row[-1] == f"kept:{old}"


def test_summarise_run_reads_the_shape_index(tmp_path):
    """The sweep's shape columns are the analysis summary's mean q and fraction above 4.5."""
    from mpfield.analysis import summarise
    from trajhelpers import write_synthetic
    p = write_synthetic(tmp_path / "f.h5")
    with open_trajectory(p) as tr:
        q = summarise(tr)["shape_index"]
    m = sweep.summarise_run(p)
    assert m["shape_index"] == q["mean"] and 3.5 < m["shape_index"] < 3.6
    assert m["shape_frac_above"] == q["fraction_above"] == 0.0
    m = sweep.summarise_run(write_synthetic(tmp_path / "n.h5", with_fields=False))
    assert np.isnan(m["shape_index"]) and np.isnan(m["shape_frac_above"]) and np.isfinite(m["D_diff"])


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    try:
        return Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0] != "Z"
    except OSError:
        return False


def test_killed_runner_resumes_to_the_same_summary(local_sweep, tmp_path):
    d = tmp_path / "small"
    rows = _plan_small(d)
    outs = [d / "runs" / r.id / "out.h5" for r in rows]
    proc = subprocess.Popen([sys.executable, "-m", "mpfield.cli", "sweep", "run", str(d), "--jobs", "2", "--quiet"],
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    writers = set()
    try:
        deadline = time.monotonic() + 240
        while time.monotonic() < deadline:          # mid-way: one run complete, another checkpointed
            states = [sweep.run_status(o.parent) for o in outs]
            writers |= {p for p in map(holder, outs) if p is not None}
            ckpt = [o.with_name("out.ckpt.h5").exists() and s != "complete" for o, s in zip(outs, states)]
            if "complete" in states and any(ckpt):
                break
            assert proc.poll() is None, "the sweep finished before it could be killed"
            time.sleep(0.05)
        else:
            pytest.fail("the sweep never got mid-way")
        proc.send_signal(signal.SIGKILL)            # the hardest way to stop the coordinator
        proc.wait()
    finally:
        if proc.poll() is None:
            proc.kill()
    # no orphan keeps writing: every worker stops within seconds (parent-death signal -> checkpoint)
    deadline = time.monotonic() + 60
    while time.monotonic() < deadline and (any(map(_alive, writers)) or any(map(holder, outs))):
        time.sleep(0.2)
    assert not any(map(_alive, writers)) and not any(map(holder, outs))
    states = {r.id: sweep.run_status(o.parent) for r, o in zip(rows, outs)}
    assert "complete" in states.values() and "interrupted" in states.values(), states
    done = {o: (o.stat().st_ino, o.stat().st_mtime_ns) for o, s in zip(outs, states.values()) if s == "complete"}
    rep = sweep.run(d, executor="local", jobs=2)
    assert sorted(o.id for o in rep.outcomes) == sorted(k for k, s in states.items() if s != "complete")
    assert rep.count("complete") == 4
    assert all((o.stat().st_ino, o.stat().st_mtime_ns) == v for o, v in done.items())   # not run again
    sweep.analyse(d)
    assert (d / "summary.csv").read_bytes() == (local_sweep / "summary.csv").read_bytes()


def _signal_when(proc, ready, signum, what: str, poll: float = 0.05, timeout: float = 240) -> None:
    """Send ``signum`` to ``proc`` as soon as ``ready()``; fail if it ends first or ``what`` never happens."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if ready():
            proc.send_signal(signum)
            return
        assert proc.poll() is None, f"the process ended before {what}"
        time.sleep(poll)
    pytest.fail(f"never: {what}")


def test_an_attempt_killed_outright_keeps_its_timing_segment(tmp_path):
    """SIGKILL gives a run no chance to write its timing line: the segment it left in timing.open.json
    (rewritten after each checkpoint) is appended by the next attempt, marked killed, and with the
    next attempt's segment covers every step of the run."""
    d = tmp_path / "small"
    r = invoke("sweep", "plan", SMALL, "-d", d, "--set", "output.checkpoint_seconds=0.1")   # ~10 checkpoints
    assert r.exit_code == 0, r.stderr
    rows = sweep.read_manifest(d)[1]
    rdir = d / "runs" / rows[0].id
    side = rdir / "timing.open.json"
    proc = subprocess.Popen([sys.executable, "-m", "mpfield.cli", "sweep", "run-one", str(d), "0"],
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    before_prev = []                                  # the open line's end step before the second checkpoint

    def after_a_checkpoint():
        """Right after the open line was rewritten for the second checkpoint or a later one: it changes
        from the value it had before out.ckpt.h5.prev appeared. Not as soon as .prev appears: the line
        is rewritten a moment after each checkpoint, and a kill in between leaves it one checkpoint
        short (a real window of milliseconds every checkpoint_seconds)."""
        try:
            prev = (rdir / "out.ckpt.h5.prev").exists()
            step = json.loads(side.read_text())["end_step"]
        except (FileNotFoundError, ValueError, KeyError):
            return False
        if not prev:
            before_prev[:] = [step]
            return False
        return bool(before_prev) and step != before_prev[0]
    try:
        _signal_when(proc, after_a_checkpoint, signal.SIGKILL, "the run wrote its open segment after a checkpoint",
                     poll=0.02)
        proc.wait()
    finally:
        if proc.poll() is None:
            proc.kill()
    assert not (rdir / "timing.jsonl").exists() and side.exists()
    killed_at = json.loads(side.read_text())["end_step"]
    shown = invoke("sweep", "status", d).stdout           # the step the killed run will resume from
    assert f"  {rows[0].id}: " in shown and f"step {killed_at:,} of ".replace(",", " ") in shown, shown
    out = sweep.run_one(d, 0, threads=1)
    assert out.status == "complete", out
    assert not side.exists()
    lines = [json.loads(x) for x in (rdir / "timing.jsonl").read_text().splitlines()]
    assert len(lines) == 2 and lines[0]["killed"] is True and "killed" not in lines[1]
    assert lines[0]["start_step"] == 0 and lines[0]["wall_seconds"] > 0
    with open_trajectory(rdir / "out.h5") as tr:
        n_total = int(tr.config.time.n_total)
    # no gap, no overlap: the killed segment ends at the checkpoint the next attempt resumed from
    assert 0 < lines[1]["start_step"] == lines[0]["end_step"] < n_total == lines[1]["end_step"]


def test_run_progress_reads_the_attempt_in_progress_else_the_last_line(tmp_path):
    """``sweep status``'s progress line: the step of the attempt in progress (timing.open.json, its last
    checkpoint) with its rate and when it should end at that rate, else the end of the last attempt;
    a run whose checkpoints stopped coming is flagged; no line (and no exception) for a run never
    started or with damaged timing."""
    import datetime
    from mpfield.sweep.spec import run_progress
    d = tmp_path / "small"
    rows = _plan_small(d)
    rdir = d / "runs" / rows[0].id
    cfg = Config.from_toml(rdir / "config.toml")
    n_total, every = cfg.time.n_total, cfg.output.checkpoint_seconds
    assert run_progress(rdir) is None                               # never started

    def n(k):
        return f"{k:,}".replace(",", " ")                             # 1 050 000
    utc = datetime.timezone.utc
    seg = {"started": "2026-12-21T05:00:00+00:00", "ended": "2026-12-21T05:30:09+00:00", "start_step": 0,
           "end_step": n_total // 4, "wall_seconds": 2.5}
    (rdir / "timing.jsonl").write_text(json.dumps(seg) + "\n" + '{"started": "2026-12-21T05:3')  # torn last line
    p = run_progress(rdir)
    assert (p.step, p.n_total, p.checkpoint_seconds) == (n_total // 4, n_total, every)
    assert p.at == datetime.datetime(2026, 12, 21, 5, 30, 9, tzinfo=utc)
    assert p.rate == pytest.approx((n_total // 4) / 2.5)
    pct = int(100 * (n_total // 4) / n_total)
    same_day = datetime.datetime(2026, 12, 21, 9, 0, tzinfo=utc)
    assert p.text(False, now=same_day) == f"step {n(n_total // 4)} of {n(n_total)} ({pct} %) at 05:30 UTC"
    assert p.text(False, now=same_day + datetime.timedelta(days=2)).endswith("at 2026-12-21 05:30 UTC")
    # the attempt in progress: its open line wins; an offset other than UTC is converted
    now = {**seg, "ended": "2026-12-21T07:01:00+01:00", "start_step": n_total // 4, "end_step": n_total // 2,
           "wall_seconds": 60.0, "killed": True}
    (rdir / "timing.open.json").write_text(json.dumps(now) + "\n")
    p = run_progress(rdir)
    at = datetime.datetime(2026, 12, 21, 6, 1, tzinfo=utc)
    assert (p.step, p.at) == (n_total // 2, at) and p.rate == pytest.approx((n_total // 2 - n_total // 4) / 60.0)
    end = at + datetime.timedelta(seconds=(n_total - n_total // 2) / p.rate)
    soon = at + datetime.timedelta(seconds=every)
    assert p.text(True, now=soon) == (f"step {n(n_total // 2)} of {n(n_total)} ({int(100 * (n_total // 2) / n_total)} %)"
                                      f" at its last checkpoint, 06:01 UTC; {p.rate:.3g} steps/s, done about "
                                      f"{end.strftime('%H:%M')} UTC")
    late = at + datetime.timedelta(seconds=2 * every + 61 + 3600)
    assert p.text(True, now=late).endswith("; no checkpoint since, 61 min ago: is the run still alive?")
    # damaged: not JSON, a null step, a directory; an older attempt's line is not shown instead
    for bad in ("{not json", json.dumps({**now, "end_step": None})):
        (rdir / "timing.open.json").write_text(bad)
        assert run_progress(rdir) is None
    (rdir / "timing.open.json").unlink()
    (rdir / "timing.open.json").mkdir()
    assert run_progress(rdir) is None
    (rdir / "timing.open.json").rmdir()
    (rdir / "timing.jsonl").write_text(json.dumps({**seg, "wall_seconds": "x"}) + "\n")
    assert run_progress(rdir) is None
    (rdir / "timing.jsonl").write_text(json.dumps({**seg, "end_step": n_total - 1}) + "\n")
    assert "(99 %)" in run_progress(rdir).text(False)               # not rounded up to 100 %


def test_recover_killed_segment_appends_the_open_line_and_drops_garbage(tmp_path, caplog):
    """The next attempt moves a killed attempt's line from timing.open.json to the end of timing.jsonl
    unchanged; with no file it does nothing; a file that is not JSON (a damaged disk: atomic_write
    never leaves a partial one) is dropped with a warning and timing.jsonl is left as it was."""
    from mpfield.sweep.execute import recover_killed_segment
    first = {"started": "a", "ended": "b", "start_step": 0, "end_step": 10, "wall_seconds": 1.0}
    killed = {"started": "c", "ended": "d", "start_step": 10, "end_step": 50, "wall_seconds": 4.0,
              "killed": True}
    (tmp_path / "timing.jsonl").write_text(json.dumps(first) + "\n")
    assert recover_killed_segment(tmp_path) is False
    (tmp_path / "timing.open.json").write_text(json.dumps(killed) + "\n")
    assert recover_killed_segment(tmp_path) is True
    assert not (tmp_path / "timing.open.json").exists()
    lines = [json.loads(x) for x in (tmp_path / "timing.jsonl").read_text().splitlines()]
    assert lines == [first, killed]
    before = (tmp_path / "timing.jsonl").read_bytes()
    (tmp_path / "timing.open.json").write_text('{"started": "e", "end_st')
    with caplog.at_level("WARNING"):
        assert recover_killed_segment(tmp_path) is False
    assert "unreadable" in caplog.text and "timing.open.json" in caplog.text
    assert not (tmp_path / "timing.open.json").exists()
    assert (tmp_path / "timing.jsonl").read_bytes() == before


def test_an_idle_pool_worker_survives_sigterm():
    """The coordinator forwards SIGTERM to every worker; one between two runs must not die of it (that
    broke the pool and reported the other workers' checkpointing runs as "worker stopped")."""
    import multiprocessing
    from concurrent.futures import ProcessPoolExecutor
    from mpfield.sweep import execute
    ctx = multiprocessing.get_context("spawn")
    with ProcessPoolExecutor(1, mp_context=ctx, initializer=execute._pool_init,
                             initargs=(os.getpid(), ctx.RawValue("b", 0))) as ex:
        pid = ex.submit(os.getpid).result(timeout=60)
        os.kill(pid, signal.SIGTERM)
        time.sleep(0.5)
        assert ex.submit(os.getpid).result(timeout=60) == pid


def test_stopped_sweep_starts_no_further_run(tmp_path):
    """SIGTERM to the coordinator stops the running run at a checkpoint and starts no other: the pool
    hands a worker its next queued run the moment the interrupted one returns, and that run must not
    go on (it did, to completion, with nothing to stop it)."""
    spec = tmp_path / "eight.toml"        # 8 runs: more than the pool queues, so some are cancelled
    spec.write_text(SMALL.read_text().replace("seeds = [0]", "seeds = [0, 1]"))
    d = tmp_path / "small"
    r = invoke("sweep", "plan", spec, "-d", d)
    assert r.exit_code == 0, r.stderr
    rows = sweep.read_manifest(d)[1]
    assert len(rows) == 8
    outs = [d / "runs" / r.id / "out.h5" for r in rows]
    proc = subprocess.Popen([sys.executable, "-m", "mpfield.cli", "sweep", "run", str(d), "--jobs", "1"],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:                                            # the first run mid-way, with a checkpoint
        _signal_when(proc, lambda: any(o.with_name("out.ckpt.h5").exists() for o in outs), signal.SIGTERM,
                     "a run reached a checkpoint")
        text, err = proc.communicate(timeout=120)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 143, err
    assert "Traceback" not in err, err
    started = [o for o in outs if o.exists()]
    assert len(started) == 1, [str(o.parent.name) for o in started]
    assert sweep.run_status(started[0].parent) == "interrupted"
    assert (text + err).count("not started: the sweep was stopped") == 7, text + err
    # the stopped run names the command that continues it, not a placeholder
    assert f"continue with: mpfield sweep run-one {d} {started[0].parent.name}" in text + err, text + err
    assert "CONFIG" not in text + err


def test_run_together_runs_several_sweeps_through_one_pool_in_order(local_sweep, tmp_path):
    """Two planned sweeps, three selected runs, one pool of two workers: the runs are queued in the
    items' order, each sweep's manifest and report hold its own runs, a directory may come twice, and
    the results are bitwise those of the sweeps run one by one (local_sweep)."""
    a, b = tmp_path / "a", tmp_path / "b"
    rows = {d: _plan_small(d) for d in (a, b)}
    started = []
    reps = sweep.run_together([(a, {"adhesion.sigma": 0.5}), (b, {"adhesion.sigma": 1.5, "adhesion.tau": 10.0}),
                               (a, {"adhesion.sigma": 0.5})],        # the same selection again: queued once
                              jobs=2, threads=1, on_finished=started.append)
    assert [r.directory for r in reps] == [a, b, a]
    assert [sorted(r.statuses.values()) for r in reps] == [["complete"] * 2, ["complete"], ["complete"] * 2]
    # each finished run named with its sweep's directory (two sweeps share the pool)
    assert sorted((o.directory, o.id) for o in started) == sorted(
        [*((a, r.id) for r in rows[a] if r.values["adhesion.sigma"] == 0.5),
         *((b, r.id) for r in rows[b] if r.values["adhesion.sigma"] == 1.5 and r.values["adhesion.tau"] == 10.0)])
    for d in (a, b):                                   # each manifest rewritten with its own statuses
        st = {r.id: r.status for r in sweep.read_manifest(d)[1]}
        assert sorted(st.values()) == (["complete"] * 2 + ["pending"] * 2 if d == a else ["complete"] + ["pending"] * 3)
    ref = {r.id: r for r in sweep.read_manifest(local_sweep)[1]}
    for rep in reps[:2]:                               # the same ids and the same last frame as local_sweep's
        for rid in rep.statuses:
            with open_trajectory(rep.directory / "runs" / rid / "out.h5") as tr, \
                    open_trajectory(local_sweep / "runs" / rid / "out.h5") as t0:
                assert rid in ref and np.array_equal(tr.com[-1], t0.com[-1]) and np.array_equal(tr.omega, t0.omega)
    # nothing left: a second call runs nothing and reports the same
    again = sweep.run_together([(a, None), (b, None)], jobs=2, threads=1)
    assert again[0].count("complete") == 4 and again[1].count("complete") == 4
    with pytest.raises(sweep.ConfigError, match="--jobs"):
        sweep.run_together([(a, None)], jobs=0)


def test_run_together_queues_in_the_items_order_and_says_a_skipped_run_once(tmp_path, monkeypatch, caplog):
    from mpfield.sweep import execute
    a, b = tmp_path / "a", tmp_path / "b"
    rows = {d: _plan_small(d) for d in (a, b)}
    queued = []
    monkeypatch.setattr(execute, "_run_pool", lambda tasks, *args: queued.extend(tasks))
    (a / "runs" / rows[a][0].id / "error.txt").write_text("boom")       # a failed run, selected twice
    reps = sweep.run_together([(b, {"adhesion.sigma": 1.5}), (a, None), (tmp_path / "x" / ".." / "a", None)])
    assert [(d.name, r.id) for d, r in queued] == [("b", r.id) for r in rows[b] if r.values["adhesion.sigma"] == 1.5] + \
        [("a", r.id) for r in rows[a][1:]]                              # b's first, then a's in manifest order
    assert [len(r.failed) for r in reps] == [0, 1, 1]                  # one outcome, in each report that selects it
    assert sum("boom" in m for m in caplog.messages) == 1


def test_a_worker_killed_outright_is_replaced_and_its_run_resumed(local_sweep, tmp_path):
    """SIGKILL to the pool worker running a run (what the out-of-memory killer does) broke the pool, and
    every run left was reported "worker stopped" and dropped, exit 0. Now a new pool takes them up: the
    killed run resumes from its checkpoint, and both end bitwise as in the uninterrupted sweep."""
    d = tmp_path / "small"
    rows = [r for r in _plan_small(d) if r.values["adhesion.sigma"] == 0.5]
    outs = [d / "runs" / r.id / "out.h5" for r in rows]
    proc = subprocess.Popen([sys.executable, "-m", "mpfield.cli", "sweep", "run", str(d), "--jobs", "1",
                             "--only", "adhesion.sigma=0.5"], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        deadline = time.monotonic() + 240
        while time.monotonic() < deadline:          # the first run mid-way, with a checkpoint
            ready = [o for o in outs if o.with_name("out.ckpt.h5").exists() and holder(o)]
            if ready:
                worker = holder(ready[0])
                break
            assert proc.poll() is None, "the sweep finished before a worker could be killed"
            time.sleep(0.05)
        else:
            pytest.fail("no run reached a checkpoint")
        assert worker != proc.pid
        os.kill(worker, signal.SIGKILL)
        text, err = proc.communicate(timeout=240)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 0, err
    assert "a worker process died" in err and "a new pool takes them up (restart 1 of 2)" in err, err
    for r, o in zip(rows, outs):
        assert sweep.run_status(o.parent) == "complete"
        with open_trajectory(o) as tr, open_trajectory(local_sweep / "runs" / r.id / "out.h5") as t0:
            assert np.array_equal(tr.com[:], t0.com[:]) and np.array_equal(tr.omega, t0.omega)


# ---- slurm and run-one --------------------------------------------------------------------------
def test_sbatch_and_run_one(tmp_path):
    d = tmp_path / "short"
    r = invoke("sweep", "plan", SMALL, "-d", d, "--set", "time.equilibrate=4", "--set", "time.duration=8")
    assert r.exit_code == 0, r.stderr
    r = invoke("sweep", "run", d, "--executor", "slurm", "--jobs", "2", "--threads", "2", "--time", "00:10:00",
               "--mem", "1G", "--partition", "short", "--setup", "module load python")
    assert r.exit_code == 0, r.stderr
    sb = d / "sweep.sbatch"
    text = sb.read_text()
    assert subprocess.run(["bash", "-n", str(sb)]).returncode == 0
    for opt in ["--array=0-3%2", f"--output={d.resolve()}/logs/%A_%a.out", f"--error={d.resolve()}/logs/%A_%a.err",
                "--cpus-per-task=2", "--time=00:10:00", "--mem=1G", "--partition=short"]:
        assert f"#SBATCH {opt}\n" in text, opt
    assert "module load python\n" in text
    assert 'sweep run-one' in text and '"$SLURM_ARRAY_TASK_ID"' in text
    assert not any((d / "runs").rglob("out.h5"))              # nothing submitted, nothing run
    _, rows = sweep.read_manifest(d)
    for i, row in enumerate(rows):
        r = invoke("sweep", "run-one", d, i, "--threads", "1")
        assert r.exit_code == 0, r.stderr
        with open_trajectory(d / "runs" / row.id / "out.h5") as tr:
            assert tr.run_state == "complete"
            cfg = tr.config
        assert (cfg.adhesion.tau, cfg.adhesion.sigma, cfg.run.seed) == \
            (row.values["adhesion.tau"], row.values["adhesion.sigma"], row.seed)
    r = invoke("sweep", "run-one", d, 0)
    assert r.exit_code == 0 and "already complete" in r.stderr
    assert invoke("sweep", "run-one", d, 4).exit_code == 2
    assert "4 complete" in invoke("sweep", "status", d).stdout
    assert [r.status for r in sweep.read_manifest(d)[1]] == ["complete"] * 4


def test_only_runs_the_selected_points(tmp_path):
    d = tmp_path / "sel"
    spec = write_spec(tmp_path / "s.toml", '"adhesion.tau" = [10.0, 1000.0]\n'
                      '"adhesion.sigma" = {lin = [0.1, 1.5], num = 8}\nseeds = [0, 1]\n')
    sweep.plan(spec, d)
    _, rows = sweep.read_manifest(d)
    assert len(rows) == 32
    picked = sweep.select(d, {"adhesion.sigma": 1.1000000000000003, "seed": 1})   # rounded as ids are
    assert [(r.values["adhesion.sigma"], r.seed) for r in picked] == [(1.1, 1), (1.1, 1)]
    assert sorted(r.values["adhesion.tau"] for r in picked) == [10.0, 1000.0]
    assert sweep.select(d, {}) == rows
    # errors: a key that is not swept, a value that is not on the grid (one line, exit 2, nothing run)
    r = invoke("sweep", "run", d, "--only", "model.kappa=1", "--quiet")
    assert r.exit_code == 2 and "does not sweep model.kappa" in r.stderr and "adhesion.tau, adhesion.sigma" in r.stderr
    r = invoke("sweep", "run", d, "--only", "adhesion.sigma=1.2", "--quiet")
    assert r.exit_code == 2 and "matches no run" in r.stderr and "1.1" in r.stderr
    assert not any((d / "runs").rglob("out.h5"))
    # SLURM: the array lists the selected manifest indices
    r = invoke("sweep", "run", d, "--executor", "slurm", "--only", "adhesion.sigma=1.1", "--only", "seed=1",
               "--jobs", "2")
    assert r.exit_code == 0, r.stderr
    array = [ln for ln in (d / "sweep.sbatch").read_text().splitlines() if "--array=" in ln]
    assert array == ["#SBATCH --array=11,27%2"]          # tau slowest, then 8 sigma, then 2 seeds
    invoke("sweep", "run", d, "--executor", "slurm", "--only", "adhesion.tau=10")
    assert "#SBATCH --array=0-15%16" in (d / "sweep.sbatch").read_text()      # contiguous: a range
    invoke("sweep", "run", d, "--executor", "slurm")
    assert "#SBATCH --array=0-31%32" in (d / "sweep.sbatch").read_text()
    # values as typed on the command line: 1e3 and 1000 are the float 1000.0, seed=1.0 is seed 1
    assert [r.index for r in sweep.select(d, {"adhesion.tau": 1e3, "seed": 1.0, "adhesion.sigma": 1.1})] == [27]
    assert [r.index for r in sweep.select(d, {"adhesion.tau": 1000, "seed": 1, "adhesion.sigma": 1.1})] == [27]
    for bad, msg in ((["seed=true"], "takes numbers"), (["adhesion.sigma=.5"], "not read as one"),
                     (["seed=1", "seed=0"], "given twice"), (["adhesion.sigma"], "--only 'adhesion.sigma': expected")):
        r = invoke("sweep", "run", d, *[x for b in bad for x in ("--only", b)], "--quiet")
        assert r.exit_code == 2 and msg in r.stderr and r.stderr.startswith("mpfield: error:"), (bad, r.stderr)
    # local: only the two selected runs are run; the others stay pending. A failed run outside the
    # selection neither changes the exit status nor appears in the report.
    other = rows[0]
    (d / "runs" / other.id / "error.txt").write_text("[init] from: missing.h5 not found\n")
    r = invoke("sweep", "run", d, "--only", "adhesion.sigma=1.1", "--only", "seed=1", "--jobs", "1", "--quiet")
    assert r.exit_code == 0, r.stderr
    assert "2 runs: 2 complete" in r.stderr and "failed" not in r.stderr
    ran = {r.id for r in picked}
    status = {r.id: r.status for r in sweep.read_manifest(d)[1]}
    assert all(status[i] == "complete" for i in ran) and status[other.id] == "failed"
    assert all(st == "pending" for i, st in status.items() if i not in ran and i != other.id)
    assert invoke("sweep", "run", d, "--only", f"adhesion.sigma={other.values['adhesion.sigma']}", "--only",
                  f"adhesion.tau={other.values['adhesion.tau']}", "--only", f"seed={other.seed}",
                  "--quiet").exit_code == 1                   # ... but it does when selected
    sel = ["--only", f"adhesion.tau={other.values['adhesion.tau']}", "--only", f"seed={other.seed}"]
    r = invoke("sweep", "run", d, *sel, "--only", f"adhesion.sigma={other.values['adhesion.sigma']}",
               "--retry-failed", "--quiet")                 # --retry-failed acts on the selection
    assert r.exit_code == 0 and "1 runs: 1 complete" in r.stderr, r.stderr
    status = {r.id: r.status for r in sweep.read_manifest(d)[1]}
    assert status[other.id] == "complete" and sum(st == "complete" for st in status.values()) == 3


def test_failed_runs_are_retried_only_on_request(tmp_path):
    d = tmp_path / "bad"
    spec = write_spec(tmp_path / "s.toml", '"adhesion.sigma" = [0.5]\n',
                      base=BASE + '[base.init]\nfrom = "missing.h5"\n')
    sweep.plan(spec, d)
    (row,) = sweep.read_manifest(d)[1]
    err = d / "runs" / row.id / "error.txt"
    o = sweep.run_one(d, 0)
    assert o.status == "failed" and "[init] from" in o.message and err.exists()
    stamp = err.stat().st_mtime_ns
    time.sleep(0.01)
    o = sweep.run_one(d, row.id)
    assert o.status == "failed" and "--retry-failed" in o.message and err.stat().st_mtime_ns == stamp
    assert invoke("sweep", "run", d, "--quiet").exit_code == 1          # reported, not retried
    assert err.stat().st_mtime_ns == stamp
    o = sweep.run_one(d, 0, retry_failed=True)
    assert o.status == "failed" and err.stat().st_mtime_ns != stamp
    assert sweep.read_manifest(d)[1][0].status == "failed"


def test_retry_failed_with_set_changes_only_the_failed_runs_and_is_kept(tmp_path, caplog):
    """A point that leaked is rerun with a larger box (--retry-failed --set box.size=...): bitwise the
    run that plan --set box.size=... gives; recorded in overrides.toml and summary.csv, kept by a
    re-plan; points not selected, or not failed, keep their config; bad options write nothing."""
    from mpfield.config import Config
    from runhelpers import assert_same_datasets
    d = tmp_path / "leaky"
    spec = write_spec(tmp_path / "s.toml", '"adhesion.sigma" = [0.5, 1.1]\n', base=BASE.replace("size = 40", "size = 36"))
    sweep.plan(spec, d)
    rows = sweep.read_manifest(d)[1]
    cfgs = lambda: {r.id: (d / "runs" / r.id / "config.toml").read_text() for r in rows}  # noqa: E731
    planned = cfgs()
    for x in rows:                   # both leaked (a box too small for sigma = 1.1 would, later in a long run)
        (d / "runs" / x.id / "error.txt").write_text("failed: step 9 (t = 1.8): cell 3 outgrew its 36 x 36 box\n")
    assert all("outgrew its 36 x 36 box" in sweep.failure_reason(d / "runs" / x.id) for x in rows)
    skipped = sweep.run(d).outcomes                                        # skipped runs say how to retry
    assert len(skipped) == 2 and all("--retry-failed" in o.message and "--set KEY=VALUE" in o.message for o in skipped)
    caplog.clear()
    r = invoke("sweep", "run", d, "--set", "box.size=40", "--quiet")      # without --retry-failed: not the failed
    assert r.exit_code == 1 and "nothing changed (failed runs change only with --retry-failed)" in caplog.text
    assert cfgs() == planned and not list(d.rglob("overrides.toml"))
    for bad, msg in ((["--retry-failed", "--set", "adhesion.sigma=0.7"], "only numerical settings"),
                     (["--retry-failed", "--set", "model.mu=100"], "only numerical settings"),
                     (["--retry-failed", "--set", "run.seed=3"], "only numerical settings"),
                     (["--retry-failed", "--set", "box.size=-1"], "[box] size = -1 is invalid"),
                     (["--retry-failed", "--set", "box.size"], "expected KEY=VALUE"),
                     (["--retry-failed", "--set", "box.size=40", "--jobs", "99"], "--jobs = 99 is invalid"),
                     (["--retry-failed", "--set", "box.size=40", "--executor", "dask"], "--executor dask needs")):
        r = invoke("sweep", "run", d, *bad, "--quiet")
        assert r.exit_code == 2 and msg in r.stderr and r.stderr.startswith("mpfield: error:"), (bad, r.stderr)
        assert cfgs() == planned and not list(d.rglob("overrides.toml")), bad          # nothing written
    low, high = rows
    r = invoke("sweep", "run", d, "--retry-failed", "--set", "box.size=40.0", "--only", "adhesion.sigma=0.5", "--quiet")
    assert r.exit_code == 0 and "1 runs: 1 complete" in r.stderr, r.stderr
    assert {x.id: x.status for x in sweep.read_manifest(d)[1]} == {low.id: "complete", high.id: "failed"}
    assert cfgs()[high.id] == planned[high.id]
    assert sweep.spec.run_overrides(d / "runs" / low.id) == {"box.size": 40}          # as validated: an int
    ref = tmp_path / "ref"                                                  # what planning the change gives
    sweep.plan(spec, ref, overrides={"box.size": 40})
    sweep.run_one(ref, 0)
    assert_same_datasets(d / "runs" / low.id / "out.h5", ref / "runs" / low.id / "out.h5")
    caplog.clear()
    res = sweep.plan(spec, d)                                              # re-plan keeps the change, and says so
    assert low.id in res.kept and Config.from_toml(d / "runs" / low.id / "config.toml").box.size == 40
    assert f"run {low.id} keeps its own box.size=40" in caplog.text
    summary = sweep.analyse(d)
    assert [(x["id"], x["overrides"]) for x in summary.rows] == [(low.id, "box.size=40")]
    assert (d / "summary.csv").read_text().splitlines()[1].endswith(",box.size=40,run")
    caplog.clear()
    r = invoke("sweep", "run", d, "--retry-failed", "--set", "box.sise=40", "--quiet")   # a typo, checked anyway
    assert r.exit_code == 2 and "sise" in r.stderr


def test_retry_set_merges_and_validates_every_run_before_writing(tmp_path):
    """A second --set merges with the first; a value invalid for one failed run (box 22 < 2R + 4 lam
    = 24 for R = 8) writes nothing, even for the run it suits (R = 6: 20)."""
    d = tmp_path / "two"
    base = BASE.replace("size = 40", "size = 36")
    spec = write_spec(tmp_path / "s.toml", '"cells.R" = [6.0, 8.0]\n', base=base)
    sweep.plan(spec, d)
    rows = sweep.read_manifest(d)[1]
    for r in rows:                                   # both failed (a run-time error), nothing run
        (d / "runs" / r.id / "error.txt").write_text("failed: made up for the test\n")
    before = {r.id: (d / "runs" / r.id / "config.toml").read_text() for r in rows}
    with pytest.raises(sweep.ConfigError, match="box.*22"):
        sweep.override_runs(d, rows, {"box.size": 22}, retry_failed=True)
    assert {r.id: (d / "runs" / r.id / "config.toml").read_text() for r in rows} == before
    assert not list(d.rglob("overrides.toml"))
    assert sweep.override_runs(d, rows, {"box.size": 40}) == []          # failed: only with retry_failed
    assert not list(d.rglob("overrides.toml"))
    assert sweep.override_runs(d, rows, {"box.size": 40}, retry_failed=True) == sorted(r.id for r in rows)
    assert sweep.override_runs(d, rows[:1], {"box.leak": 0.002}, retry_failed=True) == [rows[0].id]
    assert sweep.spec.run_overrides(d / "runs" / rows[0].id) == {"box.size": 40, "box.leak": 0.002}
    assert sweep.spec.run_overrides(d / "runs" / rows[1].id) == {"box.size": 40}
    from mpfield.config import Config
    c = Config.from_toml(d / "runs" / rows[0].id / "config.toml")
    assert (c.box.size, c.box.leak, c.cells.R) == (40, 0.002, 6.0)


def test_set_changes_the_runs_not_started_and_never_a_started_one(tmp_path, caplog):
    """A point known to need a larger box gets it before it runs (sweep run --set, no --retry-failed):
    its config.toml becomes the one plan --set gives, recorded in overrides.toml; a complete run and
    one that has a checkpoint (started) keep theirs."""
    d, ref = tmp_path / "pend", tmp_path / "ref"
    spec = write_spec(tmp_path / "s.toml", '"adhesion.sigma" = [0.5, 1.1]\n')
    sweep.plan(spec, d)
    sweep.plan(spec, ref, overrides={"box.size": 48})
    done, todo = sweep.read_manifest(d)[1]
    text = lambda root, r: (root / "runs" / r.id / "config.toml").read_text()  # noqa: E731
    assert sweep.run_one(d, done.id).status == "complete"
    planned_done = text(d, done)
    rdir = d / "runs" / todo.id
    other = f"{os.getppid()} {socket.gethostname()}\n"  # a live process that is not this one
    for started, status in (({"out.h5": b""}, "interrupted"),                 # unreadable output, no writer
                            ({"out.h5.lock": other.encode()}, "running"),     # another process took it
                            ({"out.ckpt.h5": b""}, "pending")):               # a checkpoint alone: kept too
        for name, data in started.items():
            (rdir / name).write_bytes(data)
        assert sweep.run_status(rdir) == status
        caplog.clear()
        assert sweep.override_runs(d, [done, todo], {"box.size": 48}) == [], status
        assert text(d, todo) == text(ref, todo).replace("size = 48", "size = 40") != text(ref, todo)
        assert f"1 complete, 1 {status}: they keep their config" in caplog.text
        for name in started:
            (rdir / name).unlink()
        assert holder(rdir / "out.h5") is None
    r = invoke("sweep", "run", d, "--set", "box.size=48", "--quiet")
    assert r.exit_code == 0 and "2 runs: 2 complete" in r.stderr, r.stderr
    assert "--set box.size=48: 1 not-started runs changed" in caplog.text
    assert text(d, done) == planned_done and not (d / "runs" / done.id / "overrides.toml").exists()
    assert text(d, todo) == text(ref, todo)              # what planning the change gives
    assert sweep.spec.run_overrides(d / "runs" / todo.id) == {"box.size": 48}
    assert [x["overrides"] for x in sweep.analyse(d).rows] == ["", "box.size=48"]


def test_local_jobs_and_threads_fit_the_cores():
    from mpfield.machine import cores, max_threads
    n = cores()
    assert sweep.local_threads(1, None) == min(n, max_threads())
    assert sweep.local_threads(n, None) == 1
    with pytest.raises(sweep.ConfigError, match="--jobs"):
        sweep.local_threads(n + 1, None)
    with pytest.raises(sweep.ConfigError, match="--threads"):
        sweep.local_threads(1, n + 1)


def test_local_threads_stay_within_numbas_limit(monkeypatch):
    """With NUMBA_NUM_THREADS = 1 (common on clusters) a sweep's runs take one thread each by default,
    instead of every run failing on --threads = <cores>; asking for more is one clear error up front."""
    from mpfield.sweep import execute
    monkeypatch.setattr(execute, "cores", lambda: 4)
    monkeypatch.setattr(execute, "max_threads", lambda: 1)
    assert sweep.local_threads(1, None) == 1
    assert sweep.local_threads(2, None) == 1
    assert sweep.local_threads(1, 1) == 1
    with pytest.raises(sweep.ConfigError, match=r"--threads = 2 is invalid: numba allows at most 1 here \(NUMBA_NUM_THREADS\)"):
        sweep.local_threads(1, 2)


# ---- figures ------------------------------------------------------------------------------------
def _not_blank(png: Path, ink: float) -> None:
    """Not one flat colour, and at least a fraction ``ink`` of the pixels is not white (axes and
    text alone are ~2 %; filled heat maps ~40 %, curves a few %)."""
    from matplotlib.image import imread
    img = imread(png)[..., :3]
    assert img.std() > 0.05
    assert (img.min(axis=2) < 0.9).mean() > ink


def test_figures_from_the_summary(local_sweep, tmp_path):
    pytest.importorskip("matplotlib")
    from mpfield.plotting.sweep import heatmaps, lines, msd_curves
    for name, fig, ink in [("heatmap", heatmaps(local_sweep), 0.3), ("lines", lines(local_sweep), 0.03),
                           ("msd", msd_curves(local_sweep, {"adhesion.tau": "1e3"}), 0.03)]:
        png = tmp_path / f"{name}.png"
        fig.savefig(png, dpi=60)
        _not_blank(png, ink)
    assert len(heatmaps(local_sweep).axes) == 8               # four maps (n_extruded too, no q: no fields) and their colour bars
    legend = [t.get_text() for t in msd_curves(local_sweep, {"adhesion.tau": 1000.0}).axes[0].get_legend().texts]
    assert len(legend) == 2 and all("beta" in t for t in legend)
    with pytest.raises(ValueError, match="not a value of the grid"):      # a ConfigError, one line in the CLI
        msd_curves(local_sweep, {"adhesion.tau": 5.0})


def test_heatmap_of_the_mean_shape_index(tmp_path):
    """A summary_mean.csv with shape_index values adds a fourth map (mean q over tau x sigma)."""
    pytest.importorskip("matplotlib")
    from mpfield.plotting.sweep import heatmaps
    d = tmp_path / "sw"
    d.mkdir()
    cols = ["D_diff", "beta", "dN_final", "psi6_final", "shape_index", "shape_frac_above"]
    lines = ["adhesion.tau,adhesion.sigma,n_seeds," + ",".join(x for q in cols for x in (q, q + "_sem"))]
    for tau in (10.0, 100.0, 1000.0):
        for sigma in (0.5, 1.1):
            vals = [1e-3 * tau, 0.9, 0.1, 0.5, 3.7 + 0.1 * sigma + 1e-4 * tau, 0.01]
            lines.append(f"{tau},{sigma},2," + ",".join(f"{v!r},0.0" for v in vals))
    (d / "summary_mean.csv").write_text("\n".join(lines) + "\n")
    fig = heatmaps(d)
    assert len(fig.axes) == 8 and fig.axes[3].get_title().startswith("mean shape index")
    mesh = fig.axes[3].collections[0]
    assert np.nanmax(mesh.get_array()) == pytest.approx(3.7 + 0.11 + 0.1)
    png = tmp_path / "h.png"
    fig.savefig(png, dpi=60)
    _not_blank(png, 0.3)


def test_points_branch_from_one_equilibrated_tissue(tmp_path, monkeypatch, caplog):
    from mpfield import runner
    from mpfield.config import Config
    from mpfield.io import schema as S
    (tmp_path / "b.toml").write_text(BASE.replace("[base.", "["))
    eq = tmp_path / "eq.h5"
    runner.run(Config.from_toml(tmp_path / "b.toml"), eq)           # writes eq.ckpt.h5 at the end
    monkeypatch.chdir(tmp_path)                                       # --set init.from is cwd-relative
    d = tmp_path / "br"
    r = invoke("sweep", "plan", SMALL, "-d", d, "--set", "init.from=eq.ckpt.h5", "--set", "time.equilibrate=2",
               "--set", "time.duration=4")
    assert r.exit_code == 0, r.stderr
    row = sweep.read_manifest(d)[1][0]
    assert f'from = "{tmp_path / "eq.ckpt.h5"}"' in (d / "runs" / row.id / "config.toml").read_text()
    assert sweep.run_one(d, 0).status == "complete"
    with open_trajectory(d / "runs" / row.id / "out.h5") as tr:
        assert tr.attrs[S.A_INIT_FROM] == str(tmp_path / "eq.ckpt.h5") and tr.attrs[S.A_INIT_KIND] == "checkpoint"
        sha = tr.attrs[S.A_INIT_STATE_SHA]
    # plan pinned every run to the state the checkpoint holds now: a source extended between two runs
    # of the sweep fails the later run instead of branching it from another state
    rows = sweep.read_manifest(d)[1]
    assert all(f'sha256 = "{sha}"' in (d / "runs" / r.id / "config.toml").read_text() for r in rows)
    runner.run(Config.from_toml(tmp_path / "b.toml").replace({"time.duration": 2 * Config.from_toml(
        tmp_path / "b.toml").time.duration}), eq, resume=True)
    o = sweep.run_one(d, 1)
    assert o.status == "failed" and "has changed since this config was written" in o.message, o.message
    # a run without the pin (planned before its source existed) starts from the new state: analyse says so
    cpath = d / "runs" / rows[1].id / "config.toml"
    cpath.write_text("\n".join(l for l in cpath.read_text().splitlines() if not l.startswith("sha256 = ")) + "\n")
    (d / "runs" / rows[1].id / "error.txt").unlink()
    assert sweep.run_one(d, 1).status == "complete"
    caplog.clear()
    with caplog.at_level("WARNING", logger="mpfield"):
        sweep.analyse(d)
    assert "began from 2 different states of it" in caplog.text and rows[1].id in caplog.text, caplog.text


def test_a_replan_that_extends_the_duration_continues_the_complete_runs(tmp_path):
    """docs/sweeps.md: a re-plan may extend time.duration, and the runs are then continued. A complete
    run whose config.toml asks for more is 'extended': status and the manifest say so, sweep analyse
    leaves it out, sweep run and run-one continue it, and the continued trajectory is the one a run of
    the longer duration from the start writes (frames, times and neighbours, bitwise)."""
    d = tmp_path / "ext"
    plan = ["sweep", "plan", SMALL, "-d", d, "--set", "time.equilibrate=4"]
    assert invoke(*plan, "--set", "time.duration=8").exit_code == 0
    _, rows = sweep.read_manifest(d)
    assert invoke("sweep", "run-one", d, 0, "--threads", "1").exit_code == 0
    rdir = d / "runs" / rows[0].id
    assert sweep.run_status(rdir) == "complete"
    r = invoke(*plan, "--set", "time.duration=12")
    assert r.exit_code == 0, r.stderr
    assert sweep.run_status(rdir) == "extended"
    assert "1 extended" in invoke("sweep", "status", d).stdout
    assert [r.status for r in sweep.read_manifest(d)[1]][0] == "extended"
    r = invoke("sweep", "run-one", d, 0, "--threads", "1")
    assert r.exit_code == 0 and "already complete" not in r.stderr, r.stderr
    assert sweep.run_status(rdir) == "complete"
    with open_trajectory(rdir / "out.h5") as tr:
        t, com, pairs = tr.time, tr.com, tr.pairs
    assert t[-1] == 12.0
    ref = tmp_path / "ref.h5"
    assert invoke("run", rdir / "config.toml", "-o", ref, "--threads", "1", "--quiet").exit_code == 0
    with open_trajectory(ref) as tr:
        assert np.array_equal(tr.time, t) and np.array_equal(tr.com, com) and np.array_equal(tr.pairs, pairs)
    # the other runs through the local executor; then every run extended again
    assert invoke("sweep", "run", d, "--jobs", "1", "--threads", "1").exit_code == 0
    assert invoke("sweep", "analyse", d).exit_code == 0
    with open(d / "summary.csv") as fh:
        assert len(list(csv.DictReader(fh))) == 4
    assert invoke(*plan, "--set", "time.duration=16").exit_code == 0
    assert [r.status for r in sweep.read_manifest(d)[1]] == ["extended"] * 4
    r = invoke("sweep", "analyse", d)
    assert r.exit_code == 0 and "4 runs are not complete" in r.stderr, r.stderr
    with open(d / "summary.csv") as fh:
        assert list(csv.DictReader(fh)) == []                  # no run of the shorter duration averaged in
    r = invoke("sweep", "run", d, "--jobs", "1", "--threads", "1")
    assert r.exit_code == 0, r.stderr
    assert [r.status for r in sweep.read_manifest(d)[1]] == ["complete"] * 4
    for row in rows:
        with open_trajectory(d / "runs" / row.id / "out.h5") as tr:
            assert tr.time[-1] == 16.0


def test_a_script_without_a_main_guard_runs_its_sweep_once(tmp_path):
    """docs/sweeps.md: run(dir, executor="local") is a Python call. From a plain script (no
    ``if __name__ == "__main__":``), the spawned workers imported the script again: each re-ran its top
    level (here: the counter, the rmtree, the plan), multiprocessing refused to start a process during
    bootstrapping, and every run stayed pending. Now the script runs once and its runs complete; the
    script's __main__ is whole again after the call."""
    spec = tmp_path / "one.toml"
    spec.write_text(SMALL.read_text().replace('"adhesion.tau" = {log = [1e1, 1e3], num = 2}', '"adhesion.tau" = [10.0]')
                    .replace('"adhesion.sigma" = [0.5, 1.5]', '"adhesion.sigma" = [0.5]'))
    script = tmp_path / "plain.py"
    script.write_text(textwrap.dedent(f"""
        import shutil, sys
        from pathlib import Path
        from mpfield import sweep
        with open({str(tmp_path / "count.txt")!r}, "a") as fh:
            fh.write("top level\\n")
        d = Path({str(tmp_path / "sw")!r})
        shutil.rmtree(d, ignore_errors=True)
        sweep.plan({str(spec)!r}, d, overrides={{"time.equilibrate": 4.0, "time.duration": 8.0}})
        report = sweep.run(d, executor="local", jobs=1, threads=1)
        print([o.status for o in report.outcomes], __file__ == {str(script)!r}, __spec__ is None)
    """))
    r = subprocess.run([sys.executable, str(script)], capture_output=True, text=True, timeout=600, cwd=tmp_path,
                       env={**os.environ, "NUMBA_NUM_THREADS": "1"})
    assert r.returncode == 0, r.stderr
    assert (tmp_path / "count.txt").read_text() == "top level\n", r.stderr
    assert r.stdout.split("\n")[-2] == "['complete'] True True", (r.stdout, r.stderr)
    assert [row.status for row in sweep.read_manifest(tmp_path / "sw")[1]] == ["complete"]


def test_a_replan_that_moves_the_indices_warns_about_the_slurm_script(tmp_path, caplog):
    """The array's task i runs manifest row i: after a re-plan that adds or moves rows, a resubmitted old
    script would run other runs. plan says so when DIR/sweep.sbatch exists; an identical re-plan does not."""
    d = tmp_path / "sl"
    assert invoke("sweep", "plan", SMALL, "-d", d).exit_code == 0
    assert invoke("sweep", "run", d, "--executor", "slurm").exit_code == 0
    caplog.clear()
    with caplog.at_level("WARNING", logger="mpfield"):
        sweep.plan(SMALL, d)
    assert "was written for the previous plan" not in caplog.text
    spec = tmp_path / "more.toml"
    spec.write_text(SMALL.read_text().replace("seeds = [0]", "seeds = [0, 1]"))
    with caplog.at_level("WARNING", logger="mpfield"):
        sweep.plan(spec, d)
    assert f"{d / 'sweep.sbatch'} was written for the previous plan" in caplog.text, caplog.text


def test_a_slurm_script_for_a_directory_with_white_space_is_refused(tmp_path):
    d = tmp_path / "my sweep"
    assert invoke("sweep", "plan", SMALL, "-d", d).exit_code == 0
    r = invoke("sweep", "run", d, "--executor", "slurm")
    assert r.exit_code == 2 and "white space" in r.stderr and len(r.stderr.strip().splitlines()) == 1, r.stderr
    assert not (d / "sweep.sbatch").exists()


def test_plan_pins_only_new_runs_and_only_to_a_finished_source(tmp_path, monkeypatch, caplog):
    """A re-plan keeps each planned run's pins (it used to re-read the source and refuse every run with
    output once the source had changed); new runs get the source's state now, with a warning when it
    is another; a source whose run is not complete pins nothing (a warning says so)."""
    from mpfield import runner
    from mpfield.config import Config
    (tmp_path / "b.toml").write_text(BASE.replace("[base.", "["))
    eq = tmp_path / "eq.h5"
    base = Config.from_toml(tmp_path / "b.toml")
    runner.run(base, eq)
    monkeypatch.chdir(tmp_path)
    d = tmp_path / "pin"
    plan = ["sweep", "plan", SMALL, "-d", d, "--set", "init.from=eq.ckpt.h5", "--set", "time.equilibrate=2",
            "--set", "time.duration=4"]
    assert invoke(*plan).exit_code == 0
    rows = sweep.read_manifest(d)[1]
    first = {r.id: (d / "runs" / r.id / "config.toml").read_text() for r in rows}
    assert sweep.run_one(d, 0).status == "complete"
    runner.run(base.replace({"time.duration": 2 * base.time.duration}), eq, resume=True)   # the source changes
    spec = tmp_path / "more.toml"
    spec.write_text(SMALL.read_text().replace("seeds = [0]", "seeds = [0, 1]"))
    caplog.clear()
    with caplog.at_level("WARNING", logger="mpfield"):
        r = invoke("sweep", "plan", spec, "-d", d, "--set", "init.from=eq.ckpt.h5", "--set", "time.equilibrate=2",
                   "--set", "time.duration=4")
    assert r.exit_code == 0, r.stderr                                # not refused
    assert all((d / "runs" / i / "config.toml").read_text() == t for i, t in first.items())   # pins kept
    assert "holds another state than the runs planned before" in caplog.text, caplog.text
    # a source whose run is interrupted: nothing pinned
    src2 = tmp_path / "eq2.h5"
    shutil.copy(eq, src2)
    import h5py
    from mpfield.io import schema as S
    with h5py.File(src2, "r+") as f:
        f[S.STATUS][()] = np.bytes_(S.STATUS_RUNNING)
    caplog.clear()
    with caplog.at_level("WARNING", logger="mpfield"):
        r = invoke("sweep", "plan", SMALL, "-d", tmp_path / "p2", "--set", "init.from=eq2.h5",
                   "--set", "time.equilibrate=2", "--set", "time.duration=4")
    assert r.exit_code == 0, r.stderr
    assert "its run is not complete" in caplog.text
    assert all("sha256" not in p.read_text() for p in (tmp_path / "p2" / "runs").glob("*/config.toml"))


def test_a_replan_that_asks_for_another_frame_pins_that_frame(tmp_path, monkeypatch):
    """The planned pins stay only for the same request: a re-plan asking for another frame (directly or
    counted from the end) pins that frame with its own digest, and the run starts (a kept digest of the
    old frame with the new frame number refused the run as 'changed')."""
    from mpfield import runner
    from mpfield.config import Config
    from mpfield.io import schema as S
    (tmp_path / "b.toml").write_text(BASE.replace("[base.", "[") + "\n[output]\nfields_every = 1\n")
    eq = tmp_path / "eq.h5"
    runner.run(Config.from_toml(tmp_path / "b.toml"), eq)
    with open_trajectory(eq) as tr:
        n = tr.n_frames
    monkeypatch.chdir(tmp_path)
    d = tmp_path / "fr"
    plan = ["sweep", "plan", SMALL, "-d", d, "--set", "init.from=eq.h5", "--set", "time.equilibrate=2",
            "--set", "time.duration=4"]
    assert invoke(*plan).exit_code == 0
    row = sweep.read_manifest(d)[1][0]
    cpath = d / "runs" / row.id / "config.toml"
    assert Config.from_toml(cpath).init.frame == n - 1
    for ask, want in (("1", 1), ("-2", n - 2)):
        assert invoke(*plan, "--set", f"init.frame={ask}").exit_code == 0
        c = Config.from_toml(cpath)
        assert c.init.frame == want, (ask, c.init.frame)
    assert sweep.run_one(d, 0).status == "complete"
    with open_trajectory(d / "runs" / row.id / "out.h5") as tr:
        assert tr.attrs[S.A_INIT_FRAME] == n - 2 and tr.config.init.sha256 == c.init.sha256


# ---- a first-week user's slips (a cold review, 2026-12-21) --------------------------------------
def test_a_file_where_a_sweep_directory_is_wanted_is_one_line_exit_2(tmp_path):
    """`sweep run spec.toml` (the spec for the directory), status/analyse of a trajectory and plan -d
    onto a file gave NotADirectoryError tracebacks, exit 1; plan -d into a missing tree a bare errno."""
    spec = write_spec(tmp_path / "s.toml", '"adhesion.sigma" = [0.5]\n')
    (tmp_path / "afile").write_text("x")
    for args, msg in ((("run", spec), f"{spec} is a file, not a sweep directory; plan it first: mpfield sweep plan "),
                      (("run-one", spec, "0"), "is a file, not a sweep directory"),
                      (("status", spec), "is a file, not a sweep directory"),
                      (("analyse", tmp_path / "afile"), f"{tmp_path / 'afile'} is a file, not a sweep directory"),
                      (("run", spec, "--executor", "slurm"), "is a file, not a sweep directory"),
                      (("plan", spec, "-d", tmp_path / "afile"), f"-d {tmp_path / 'afile'} is a file: -d names the "
                                                                  "sweep's directory"),
                      (("plan", spec, "-d", "/proc/no/such"), "-d /proc/no/such: cannot create the sweep's directories")):
        r = invoke("sweep", *args)
        assert r.exit_code == 2 and r.stderr.startswith("mpfield: error:") and msg in r.stderr, (args, r.stderr)
        assert len(r.stderr.strip().splitlines()) == 1, r.stderr


def test_sbatch_sets_numba_threads_and_refuses_what_sbatch_would(tmp_path):
    """A NUMBA_NUM_THREADS=1 exported where the script was written reached every task and capped
    --threads 2 below the task's CPUs (every task exited 2): the script sets it. Options sbatch would
    reject only after submission are refused when writing, and nothing is written."""
    d = tmp_path / "sw"
    sweep.plan(write_spec(tmp_path / "s.toml", '"adhesion.sigma" = [0.5, 1.1]\n'), d)
    r = invoke("sweep", "run", d, "--executor", "slurm", "--threads", "2", "--time", "1-12:00", "--mem", "2G")
    assert r.exit_code == 0, r.stderr
    text = (d / "sweep.sbatch").read_text()
    assert 'export NUMBA_NUM_THREADS="${SLURM_CPUS_PER_TASK:-1}"' in text
    assert text.index("NUMBA_NUM_THREADS") < text.index("sweep run-one")
    assert "#SBATCH --cpus-per-task=2" in text and "#SBATCH --time=1-12:00" in text and "#SBATCH --mem=2G" in text
    (d / "sweep.sbatch").unlink()
    for bad, msg in ((["--threads", "-3"], "--threads = -3 is invalid"), (["--threads", "0"], "--threads = 0 is invalid"),
                     (["--time", "10min"], "--time '10min' is not a SLURM time"),
                     (["--mem", "2 G"], "--mem '2 G' is not a SLURM memory size"),
                     (["--partition", "a b"], "--partition 'a b': a SLURM name has no white space"),
                     (["--sbatch-option=qos=long"], "an #SBATCH option starts with '-'")):
        before = {x.id: (d / "runs" / x.id / "config.toml").read_text() for x in sweep.read_manifest(d)[1]}
        r = invoke("sweep", "run", d, "--executor", "slurm", "--set", "time.substeps=10", *bad)
        assert r.exit_code == 2 and msg in r.stderr, (bad, r.stderr)
        assert not (d / "sweep.sbatch").exists(), bad
        assert before == {x.id: (d / "runs" / x.id / "config.toml").read_text() for x in sweep.read_manifest(d)[1]}
        assert not list(d.rglob("overrides.toml")), bad                  # checked before --set changed a run
    for good in (["--mem", "2GB"], ["--mem", "512mb"], ["--mem", "0"], ["--time", "-1"], ["--time", "2-0"],
                 ["--time", "infinite"], ["--time", "90"]):                  # what sbatch's own parsers take
        r = invoke("sweep", "run", d, "--executor", "slurm", *good)
        assert r.exit_code == 0, (good, r.stderr)


def test_replan_says_what_changes_and_plan_refuses_what_it_would_ignore(tmp_path, caplog):
    """A re-plan that forgot a plan-time --set extended every finished run without a word ('2 updated');
    it names the change now. --set output.path (ignored: every run writes out.h5) and a grid of one
    value between two different ends are refused."""
    spec = write_spec(tmp_path / "s.toml", '"adhesion.sigma" = [0.5, 1.1]\n')
    d = tmp_path / "sw"
    sweep.plan(spec, d, overrides={"time.duration": 20.0})
    caplog.clear()
    res = sweep.plan(spec, d)
    assert len(res.updated) == 2
    base = Config.from_toml(d / "runs" / res.updated[0] / "config.toml").time.duration
    assert f"2 planned runs change (time.duration: 20.0 -> {base!r})" in caplog.text
    assert "extended" not in caplog.text                                   # no run has output
    sweep.plan(spec, d, overrides={"time.duration": 4.0})                # shorter: no run has output yet
    sweep.run_one(d, 0, handle_signals=False)
    caplog.clear()
    sweep.plan(spec, d)
    assert "; 1 with output are extended and continue from their last state" in caplog.text
    assert sweep.status(d).statuses[sweep.read_manifest(d)[1][0].id] == "extended"

    r = invoke("sweep", "plan", spec, "-d", tmp_path / "sw2", "--set", "output.path=x.h5")
    assert r.exit_code == 2 and "--set output.path=x.h5: every run of a sweep writes" in r.stderr
    assert not (tmp_path / "sw2").exists()
    with pytest.raises(sweep.ConfigError, match=r"num = 1 cannot hold both ends of lin = \[10, 1000.0\]"):
        sweep.parse_spec(write_spec(tmp_path / "g.toml", '"adhesion.tau" = {lin = [10, 1e3], num = 1}\n'))
    assert sweep.parse_spec(write_spec(tmp_path / "g1.toml", '"adhesion.tau" = {log = [10, 10], num = 1}\n')
                            ).axes[0][1] == (10.0,)


def test_sweep_logs_a_line_per_run_and_run_one_per_tenth(tmp_path):
    """With stderr to a file, `sweep run` printed nothing until its summary and `run-one` (each SLURM
    task) nothing until it ended; now a line per finished run and, per run, one per ~10 %."""
    spec = write_spec(tmp_path / "s.toml", '"adhesion.sigma" = [0.5, 1.1]\n')
    d = tmp_path / "sw"
    sweep.plan(spec, d, overrides={"time.duration": 20.0, "time.equilibrate": 4.0})
    env = {**os.environ, "NUMBA_NUM_THREADS": "1"}
    cmd = [sys.executable, "-m", "mpfield.cli", "sweep"]
    r = subprocess.run(cmd + ["run-one", str(d), "0"], capture_output=True, text=True, env=env, timeout=300)
    assert r.returncode == 0, r.stderr
    tenths = [ln for ln in r.stderr.splitlines() if "steps/s  ETA" in ln]
    assert len(tenths) >= 5 and tenths[-1].startswith("mpfield: 100%"), r.stderr
    r = subprocess.run(cmd + ["run", str(d), "--jobs", "1", "--threads", "1"], capture_output=True, text=True,
                       env=env, timeout=300)
    assert r.returncode == 0, r.stderr
    rid = sweep.read_manifest(d)[1][1].id
    assert f"mpfield: 2 of 2 runs done; {rid}: complete" in r.stderr, r.stderr      # run 0 was complete
    assert r.stderr.strip().splitlines()[-1] == "mpfield: 2 runs: 2 complete"


def test_plan_refuses_a_fixed_box_that_cannot_hold_a_cell(tmp_path):
    """`run` refuses box.size = 24 for R = 8; plan took it and every run of the sweep then failed: it
    is refused when planned, naming the point, and nothing is written."""
    spec = write_spec(tmp_path / "s.toml", '"adhesion.sigma" = [0.5, 1.1]\n', base=BASE.replace("size = 40", "size = 24"))
    with pytest.raises(sweep.ConfigError, match=r"sweep point 0 \(adhesion.sigma=0.5, seed=0\): box.size = 24 is too "
                                                r"small .* use box.size >= 32"):
        sweep.plan(spec, tmp_path / "d")
    assert not (tmp_path / "d").exists()


def test_box_refusal_covers_replans_and_run_set_and_slurm_checks_come_before_set(tmp_path):
    """A late review: a re-plan or `sweep run --set box.size=24` still put not-started runs on a box that
    cannot hold a cell, and a sweep directory with white space (or an unknown sbatch option, through the
    API) was refused only after --set had rewritten the runs."""
    spec = write_spec(tmp_path / "s.toml", '"adhesion.sigma" = [0.5, 1.1]\n')
    d = tmp_path / "with space"
    sweep.plan(spec, d)
    before = {p.name: (p / "config.toml").read_text() for p in (d / "runs").iterdir()}
    with pytest.raises(sweep.ConfigError, match=r"run .*: box.size = 24 is too small"):
        sweep.plan(spec, d, overrides={"box.size": 24})
    r = invoke("sweep", "run", d, "--set", "box.size=24", "--quiet")
    assert r.exit_code == 2 and "box.size = 24 is too small" in r.stderr, r.stderr
    r = invoke("sweep", "run", d, "--executor", "slurm", "--set", "time.substeps=10")
    assert r.exit_code == 2 and "has white space in its path" in r.stderr, r.stderr
    with pytest.raises(sweep.ConfigError, match=r"sbatch_options \['qos'\] unknown"):
        sweep.run(d, executor="slurm", sbatch_options={"qos": "long"}, overrides={"time.substeps": 10})
    assert before == {p.name: (p / "config.toml").read_text() for p in (d / "runs").iterdir()}
    assert not list(d.rglob("overrides.toml"))


def test_dask_scheduler_that_cannot_be_reached_and_bad_threads_are_one_line(tmp_path):
    """An address dask cannot use ended in a 27-frame traceback; --threads -1 with dask was not checked
    before --set wrote the runs' overrides."""
    pytest.importorskip("distributed")
    spec = write_spec(tmp_path / "s.toml", '"adhesion.sigma" = [0.5]\n')
    d = tmp_path / "sw"
    sweep.plan(spec, d)
    r = invoke("sweep", "run", d, "--executor", "dask", "--scheduler", "notaproto://x")
    assert r.exit_code == 2 and r.stderr.startswith("mpfield: error: --scheduler notaproto://x: cannot connect"), r.stderr
    assert len(r.stderr.strip().splitlines()) == 1
    r = invoke("sweep", "run", d, "--executor", "dask", "--scheduler", "tcp://127.0.0.1:9", "--threads", "-1",
               "--set", "time.substeps=10")
    assert r.exit_code == 2 and "--threads = -1 is invalid" in r.stderr, r.stderr
    assert not list(d.rglob("overrides.toml"))


def test_sweep_analyse_passes_on_each_runs_warnings(tmp_path, caplog):
    """`mpfield analyse` warns under a run's table (a first frame of cells without neighbours, an MSD
    that is no power law); `sweep analyse` of the same runs said nothing. Each is logged, with the run."""
    spec = write_spec(tmp_path / "s.toml", '"adhesion.sigma" = [0.5]\n')
    d = tmp_path / "sw"
    sweep.plan(spec, d, overrides={"time.equilibrate": 0.0, "time.duration": 8.0})
    sweep.run_one(d, 0, handle_signals=False)
    rid = sweep.read_manifest(d)[1][0].id
    caplog.clear()
    with caplog.at_level("WARNING", logger="mpfield"):
        sweep.analyse(d)
    assert any(m.startswith(f"run {rid}: at t = 0, the first frame,") and "not confluent" in m
               for m in caplog.messages), caplog.messages
    assert sweep.summarise_run(d / "runs" / rid / "out.h5") == sweep.summarise_run(d / "runs" / rid / "out.h5", [])
