"""``mpfield analyse`` and :func:`mpfield.analysis.summarise` (issue 4, item 2).

The physics of the observables is tested against known answers in tests/analysis/; here: the
summary equals the analysis API applied to the file's datasets, the CLI wiring (table, JSON, CSV,
options, exit codes) and interrupted files. JSON floats are written with repr, so "equal" is exact.
"""

from __future__ import annotations

import csv
import hashlib
import json
import shutil

import numpy as np
import pytest

from mpfield.analysis import (d_diff, hexatic, msd, neighbour_changes, power_law_fit, summarise)
from mpfield.analysis.report import CSV_COLUMNS, N_BOOT, analyse, format_table
from mpfield.analysis.shape import Q_BIN_EDGES, Q_THRESHOLD, shape_index_frames
from mpfield.io import schema as S
from mpfield.io.trajectory import open_trajectory
from trajhelpers import invoke, synthetic_config, write_synthetic




def api_numbers(path, drift=False):
    """The summary's numbers computed directly with the analysis API."""
    with open_trajectory(path) as tr:
        t, com, off, pairs = tr.time, tr.com, tr.offsets, tr.pairs
        n, Lx, Ly, text = tr.n_cells, tr.Lx, tr.Ly, tr.config_text
    lag = t - t[0]
    m = msd(com, drift=drift)
    fit = power_law_fit(lag, m, n_boot=N_BOOT, rng=0)
    return {"D_diff": d_diff(lag, m), "alpha": fit.alpha, "beta": fit.beta,
            "beta_stderr_lsq": fit.beta_stderr_lsq, "beta_stderr_boot": fit.beta_stderr_boot,
            "final_mean_dN": neighbour_changes(off, pairs, n).mean(axis=1)[-1],
            "final_psi6": hexatic(com, off, pairs, Lx, Ly).order[-1], "n_cells": n,
            "n_frames": len(t), "T": lag[-1], "sha": hashlib.sha256(text.encode()).hexdigest(),
            "final_msd": m[-1], "fit_range": [fit.t_min, fit.t_max]}


def test_analyse_prints_table_and_json_equals_api(quick, tmp_path):
    js = tmp_path / "s.json"
    r = invoke("analyse", quick, "--json", js)
    assert r.exit_code == 0, r.output
    for label in ("N (cells)", "D_diff", "alpha", "beta", "least-squares s.e.", "final <dN_i>", "final |psi6|"):
        assert label in r.stdout
    s = json.loads(js.read_text())
    ref = api_numbers(quick)
    for k in ("D_diff", "final_mean_dN", "final_psi6", "T", "final_msd", "fit_range"):
        assert s[k] == ref[k], k
    for k in ("alpha", "beta", "beta_stderr_lsq", "beta_stderr_boot"):
        assert s["fit"][k] == ref[k], k
    assert (s["n_cells"], s["n_frames"]) == (ref["n_cells"], ref["n_frames"]) == (16, 11)
    assert s["schema_version"] == S.SCHEMA_VERSION
    assert s["config_sha256"] == ref["sha"]
    with open_trajectory(quick) as tr:
        assert s["config_sha256"] == tr.attrs["config_sha256"]   # the writer's hash of the same text
    assert s["complete"] is True and s["note"] is None
    assert s["msd_origin"] == "first" and s["drift_subtracted"] is False
    assert "note" not in r.stdout


def test_summarise_is_the_cli_summary_without_click(quick, tmp_path):
    js = tmp_path / "s.json"
    assert invoke("analyse", quick, "--json", js).exit_code == 0
    with open_trajectory(quick) as tr:
        s = summarise(tr)
    assert json.loads(json.dumps(s)) == json.loads(js.read_text())


def test_default_json_path_beside_the_input(quick, tmp_path):
    copy = tmp_path / "run.h5"
    shutil.copy(quick, copy)
    r = invoke("analyse", copy)
    assert r.exit_code == 0, r.output
    assert json.loads((tmp_path / "run.analysis.json").read_text())["n_frames"] == 11


def test_csv_time_series(quick, tmp_path):
    c = tmp_path / "series.csv"
    r = invoke("analyse", quick, "--json", tmp_path / "s.json", "--csv", c)
    assert r.exit_code == 0, r.output
    rows = list(csv.reader(c.open()))
    assert tuple(rows[0]) == CSV_COLUMNS == ("t", "msd", "msd_window", "mean_dN", "psi6", "shape_index", "n_alive",
                                             "mean_dN_removal")
    data = np.array(rows[1:], dtype=float)
    np.testing.assert_array_equal(data[:, 6], 16)          # no removal: every cell alive, nothing lost to one
    np.testing.assert_array_equal(data[:, 7], 0)
    with open_trajectory(quick) as tr:
        t, com, off, pairs = tr.time, tr.com, tr.offsets, tr.pairs
        np.testing.assert_array_equal(data[:, 0], t)
        np.testing.assert_array_equal(data[:, 1], msd(com))
        np.testing.assert_array_equal(data[:, 2], msd(com, origin="window"))
        np.testing.assert_array_equal(data[:, 3], neighbour_changes(off, pairs, tr.n_cells).mean(axis=1))
        np.testing.assert_array_equal(data[:, 4], hexatic(com, off, pairs, tr.Lx, tr.Ly).order)
        shape = shape_index_frames(tr)
    np.testing.assert_array_equal(shape.frames, np.arange(11))       # quickstart stores every frame's fields
    np.testing.assert_array_equal(data[:, 5], np.nanmean(shape.q, axis=1))


def test_shape_index_in_the_summary_equals_the_api(quick, tmp_path):
    js = tmp_path / "s.json"
    r = invoke("analyse", quick, "--json", js, "--q-threshold", 3.8)
    assert r.exit_code == 0, r.output
    s = json.loads(js.read_text())
    q = s["shape_index"]
    assert s["shape_index_error"] is None
    with open_trajectory(quick) as tr:
        ref = shape_index_frames(tr)
    x = ref.q.ravel()
    assert np.isfinite(x).all() and q["n"] == x.size == 16 * 11 and q["n_empty"] == 0
    assert q["n_field_frames"] == 11 and q["t_first"] == 0.0 and q["t_last"] == 30.0
    assert q["mean"] == float(np.mean(x)) and q["median"] == float(np.median(x))
    assert q["final_mean"] == float(np.mean(ref.q[-1]))
    assert q["threshold"] == 3.8 and q["fraction_above"] == float(np.mean(x > 3.8))
    assert q["histogram"]["edges"] == [float(e) for e in Q_BIN_EDGES]
    assert q["histogram"]["counts"] == np.histogram(x, Q_BIN_EDGES)[0].tolist()
    assert 3.5 < q["min"] <= q["median"] <= q["max"] < 5.0           # compact cells of a 4 x 4 tissue
    assert "shape index q" in r.stdout and "above 3.8" in r.stdout
    with open_trajectory(quick) as tr:
        assert summarise(tr)["shape_index"]["threshold"] == Q_THRESHOLD == 4.5
    r = invoke("analyse", quick, "--json", js, "--q-threshold", "nan")
    assert r.exit_code == 2 and "--q-threshold" in r.stderr


def test_a_file_without_fields_analyses_without_shape(tmp_path):
    p = write_synthetic(tmp_path / "nofields.h5", with_fields=False)
    js, c = tmp_path / "s.json", tmp_path / "s.csv"
    r = invoke("analyse", p, "--json", js, "--csv", c)
    assert r.exit_code == 0, r.output
    s = json.loads(js.read_text())
    assert s["shape_index"] is None and "stores no fields" in s["shape_index_error"]
    assert s["D_diff"] is not None and s["final_psi6"] is not None
    assert "shape index q" in r.stdout and "n/a (no stored fields)" in r.stdout
    rows = list(csv.DictReader(c.open()))
    assert len(rows) == 6 and all(row["shape_index"] == "nan" for row in rows)


def test_shape_index_on_every_other_frame(tmp_path):
    """Fields every second frame: the mean q series is NaN at the frames without fields; the
    synthetic cells are tanh discs of radius 7, q close to 2 sqrt(pi)."""
    p = write_synthetic(tmp_path / "half.h5", fields_every=2)
    with open_trajectory(p) as tr:
        a = analyse(tr, n_boot=0)
    assert np.isnan(a.shape_index[1::2]).all() and np.isfinite(a.shape_index[::2]).all()
    np.testing.assert_array_equal(a.shape.frames, [0, 2, 4])
    s = a.summary()["shape_index"]
    assert s["n"] == 3 * 16 and s["fraction_above"] == 0.0
    assert s["mean"] == pytest.approx(2 * np.sqrt(np.pi), rel=2e-3)
    with open_trajectory(p) as tr:
        b = analyse(tr, n_boot=0, shape=False)          # callers that need only the MSD skip the fields
    assert b.shape is None and np.isnan(b.shape_index).all()
    assert b.summary()["shape_index"] is None and "not computed" in b.summary()["shape_index_error"]
    np.testing.assert_array_equal(b.msd, a.msd)


def test_fit_range_window_and_drift_options(quick, tmp_path):
    js = tmp_path / "s.json"
    r = invoke("analyse", quick, "--json", js, "--fit-range", 9, 30, "--window")
    assert r.exit_code == 0, r.output
    s = json.loads(js.read_text())
    assert s["fit_range_requested"] == [9.0, 30.0]
    assert s["fit_range"] == [9.0, 30.0]                 # frames every 3: 9 .. 30 inclusive
    assert s["fit"]["n_points"] == 8
    assert s["msd_origin"] == "window"
    assert "time-averaged" in r.stdout
    with open_trajectory(quick) as tr:
        t, com = tr.time, tr.com
    ref = power_law_fit(t, msd(com, origin="window"), 9.0, 30.0, n_boot=N_BOOT, rng=0)
    assert s["fit"]["beta"] == ref.beta
    for flag in ("--no-drift", "--subtract-drift"):     # the spelling and the clear one
        r = invoke("analyse", quick, "--json", js, flag)
        assert r.exit_code == 0, r.output
        s = json.loads(js.read_text())
        assert s["drift_subtracted"] is True
        assert s["final_msd"] == api_numbers(quick, drift=True)["final_msd"]
        assert "centre-of-mass motion subtracted" in r.stdout


def test_bad_fit_range_exit_2(quick, tmp_path):
    r = invoke("analyse", quick, "--json", tmp_path / "s.json", "--fit-range", 30, 9)
    assert r.exit_code == 2
    assert len(r.stderr.strip().splitlines()) == 1 and "T0 < T1" in r.stderr


def test_fit_range_without_points_reports_no_fit(quick, tmp_path):
    js = tmp_path / "s.json"
    r = invoke("analyse", quick, "--json", js, "--fit-range", 100, 200)
    assert r.exit_code == 0, r.output
    s = json.loads(js.read_text())
    assert s["fit"] is None and "holds 0 point" in s["fit_error"]
    assert "n/a" in r.stdout


def test_interrupted_file_analyses_frames_present(tmp_path):
    # status "running" and no lock file: the writer was killed after 4 of the planned 6 frames
    p = write_synthetic(tmp_path / "cut.h5", n_frames=4, status="running")
    js = tmp_path / "cut.json"
    r = invoke("analyse", p, "--json", js)
    assert r.exit_code == 0, r.output
    s = json.loads(js.read_text())
    assert s["complete"] is False and s["run_state"] == "interrupted"
    assert s["n_frames"] == 4 and s["T"] == 30.0
    assert "interrupted" in s["note"] and "4 frame(s)" in s["note"] and "of 50" in s["note"]
    assert "note: run interrupted: analysed the" in r.stdout
    with open_trajectory(p) as tr:
        assert s["D_diff"] == d_diff(tr.time, msd(tr.com))


def test_failed_run_and_single_frame(tmp_path):
    p = write_synthetic(tmp_path / "one.h5", n_frames=1, status="failed: NaN in phi")
    with open_trajectory(p) as tr:
        s = summarise(tr)
    assert s["run_state"] == "failed" and s["D_diff"] is None and s["fit"] is None
    assert s["final_mean_dN"] == 0.0
    assert "n/a" in format_table(s)


def test_empty_file_exit_2_one_line(tmp_path):
    """No frame yet: bad input for analyse, exit 2 as for export and plot (it was 1, the code of a run
    that stopped); the line says how the run stands."""
    p = write_synthetic(tmp_path / "empty.h5", n_frames=0, status="running")
    r = invoke("analyse", p, "--json", tmp_path / "s.json")
    assert r.exit_code == 2
    assert len(r.stderr.strip().splitlines()) == 1 and "no frames written yet (run interrupted)" in r.stderr
    assert not (tmp_path / "s.json").exists()


@pytest.mark.parametrize("make", ["missing", "not_hdf5"])
def test_bad_input_exit_2_one_line(tmp_path, make):
    p = tmp_path / "x.h5"
    if make == "not_hdf5":
        p.write_text("not a trajectory")
    r = invoke("analyse", p)
    assert r.exit_code == 2
    assert len(r.stderr.strip().splitlines()) == 1 and r.stderr.startswith("mpfield: error:")


def test_analyse_object_series_shapes(tmp_path):
    p = write_synthetic(tmp_path / "s.h5", cfg=synthetic_config(), n_frames=5)
    with open_trajectory(p) as tr:
        a = analyse(tr, window=True)
    for arr in (a.t, a.msd, a.msd_window, a.mean_dn, a.psi6):
        assert arr.shape == (5,)
    assert a.msd_fitted is a.msd_window
    with pytest.raises(ValueError, match="T0 < T1|fit range"):
        with open_trajectory(p) as tr:
            analyse(tr, fit_range=(5.0, 1.0))


def test_analyse_a_run_with_an_extrusion(tmp_path_factory, tmp_path):
    """JSON and CSV of the shortened demo: MSD and fits over the 15 cells left, the extrusion listed,
    neighbours lost to it apart; every number finite."""
    from trajhelpers import extruded_trajectory
    path = extruded_trajectory(tmp_path_factory)
    js, c = tmp_path / "s.json", tmp_path / "s.csv"
    r = invoke("analyse", path, "--json", js, "--csv", c)
    assert r.exit_code == 0, r.output
    assert "16  (1 extruded at t = 137.2; 15 alive at the end, MSD and fit over 15)" in r.stdout
    assert "neighbours lost to removals apart" in r.stdout
    s = json.loads(js.read_text())
    assert s["n_extruded"] == 1 and s["n_cells_msd"] == 15 and s["n_cells_alive"] == 15
    assert s["extrusions"] == [{"step": 1686, "t": 137.2, "cell": 5, "neighbours": [1, 2, 4, 6, 9, 10]}]
    for v in (s["D_diff"], s["fit"]["beta"], s["final_mean_dN"], s["final_psi6"], s["final_mean_dN_removal"]):
        assert v is not None and np.isfinite(v)
    assert s["final_mean_dN_removal"] == pytest.approx(6 / 15)     # the six ring cells lost cell 5
    rows = list(csv.DictReader(c.open()))
    with open_trajectory(path) as tr:
        gone = tr.step >= 1686
    assert [int(r["n_alive"]) for r in rows] == [15 if g else 16 for g in gone]
    assert all(float(r["mean_dN_removal"]) == 0.0 for r, g in zip(rows, gone) if not g)


def _digest(p):
    return hashlib.sha256(p.read_bytes()).hexdigest()


def test_analyse_never_writes_over_its_input_or_any_hdf5_file(quick, tmp_path):
    """--json / --csv naming the trajectory itself, its checkpoint or any other HDF5 file (also one
    with a user block, whose signature sits at byte 512) is refused in one line, exit 2, even with
    --force, and the file is left byte for byte."""
    import h5py
    victim = tmp_path / "victim.h5"
    shutil.copy(quick, victim)
    ckpt = tmp_path / "victim.ckpt.h5"
    shutil.copy(quick, ckpt)
    other = tmp_path / "other.dat"                     # HDF5 under a name that does not say so
    with h5py.File(other, "w", userblock_size=512) as f:
        f["x"] = np.arange(3)
    before = {p: _digest(p) for p in (victim, ckpt, other)}
    for args in (["--json", victim], ["--csv", victim], ["--json", ckpt], ["--csv", ckpt, "--force"],
                 ["--json", victim, "--force"], ["--json", other, "--force"]):
        r = invoke("analyse", victim, *args)
        assert r.exit_code == 2, (args, r.output)
        assert len(r.stderr.strip().splitlines()) == 1 and r.stderr.startswith("mpfield: error:"), r.stderr
        assert "input" in r.stderr or "HDF5" in r.stderr
    assert {p: _digest(p) for p in before} == before
    assert not (tmp_path / "victim.analysis.json").exists()          # refused before any work


def test_analyse_overwrites_only_its_own_outputs_unless_forced(quick, tmp_path):
    """An existing --json / --csv that analyse wrote is replaced (a rerun); any other existing file needs
    --force; one file for both options is refused."""
    js, cs = tmp_path / "s.json", tmp_path / "s.csv"
    assert invoke("analyse", quick, "--json", js, "--csv", cs).exit_code == 0
    assert json.loads(js.read_text())["msd_origin"] == "first"
    assert invoke("analyse", quick, "--json", js, "--csv", cs, "--window").exit_code == 0   # rerun: replaced
    assert json.loads(js.read_text())["msd_origin"] == "window"
    assert not list(tmp_path.glob(".*.tmp"))                          # no temporary file left behind
    table = tmp_path / "cells.csv"
    table.write_text("frame,cell,x,y\n0,0,1.0,2.0\n")
    notes = tmp_path / "notes.json"
    notes.write_text('{"my": "notes"}\n')
    for opt, p in (("--csv", table), ("--json", notes)):
        keep = p.read_text()
        r = invoke("analyse", quick, opt, p)
        assert r.exit_code == 2 and "--force" in r.stderr and p.read_text() == keep, r.output
    older = tmp_path / "older.csv"                    # the 5-column series of versions before the shape columns
    older.write_text("t,msd,msd_window,mean_dN,psi6\n0.0,0.0,0.0,0.0,1.0\n")
    assert invoke("analyse", quick, "--csv", older).exit_code == 0
    assert older.read_text().splitlines()[0] == ",".join(CSV_COLUMNS)
    r = invoke("analyse", quick, "--csv", table, "--json", notes, "--force")
    assert r.exit_code == 0, r.output
    assert table.read_text().splitlines()[0] == ",".join(CSV_COLUMNS) and "run_state" in json.loads(notes.read_text())
    r = invoke("analyse", quick, "--json", tmp_path / "same", "--csv", tmp_path / "same")
    assert r.exit_code == 2 and "same file" in r.stderr and not (tmp_path / "same").exists()


@pytest.mark.parametrize("dx, flagged", [([0, 1, 2, 3, 4, 1, 1.5, 2], True),     # MSD 16 -> 1: falls 94 %
                                         ([0, 1, 1.4, 1.7, 2, 2.2, 2.4, 2.6], False)])  # MSD ~ t
def test_analyse_warns_when_the_msd_is_no_power_law(tmp_path, dx, flagged):
    """The summary's warnings (and the table) flag a fit over an MSD that falls by more than 20 % inside
    the fit range, as mpfield plot does; a growing MSD is not flagged. Every cell is moved by dx(t)
    along x, so MSD(t) = dx(t)^2."""
    import h5py
    p = write_synthetic(tmp_path / "f.h5", n_frames=len(dx), step=0.0)
    with h5py.File(p, "r+") as f:
        com = f[S.COM][...]
        com[..., 0] += np.asarray(dx, float)[:, None]
        f[S.COM][...] = com
    r = invoke("analyse", p, "--json", tmp_path / "s.json")
    assert r.exit_code == 0, r.output
    w = json.loads((tmp_path / "s.json").read_text())["warnings"]
    doubts = [x for x in w if "not a power law" in x]
    if flagged:
        assert len(doubts) == 1 and "falls by 94 %" in doubts[0] and doubts[0].startswith("MSD fit β = ")
        assert "warning: MSD fit" in r.stdout
    else:
        assert doubts == [] and "not a power law" not in r.stdout


def test_a_tissue_not_yet_confluent_at_t0_is_warned(tmp_path):
    """With time.equilibrate too short the cells have not met when the measurement begins: the MSD and
    beta of the spreading looked like a solid's or a ballistic run's, without a word. A first frame
    with cells that have no neighbour is now a warning; a confluent start (the quickstart's) is not."""
    from mpfield.config import Config
    from mpfield.runner import run
    from runhelpers import tiny
    warned = "the first frame, 16 of 16 cells have no neighbour: the tissue was not confluent"
    short = tmp_path / "short.h5"
    run(Config.from_dict(tiny(time={"equilibrate": 0.0, "duration": 10.0, "output_every": 2.0})), short,
        handle_signals=False)
    with open_trajectory(short) as tr:
        s = summarise(tr)
    assert any(warned in w for w in s["warnings"]), s["warnings"]
    r = invoke("analyse", short)
    assert r.exit_code == 0 and "warning: at t = 0, " + warned in r.stdout, r.stdout
    long = tmp_path / "long.h5"
    run(Config.from_dict(tiny(time={"equilibrate": 60.0, "duration": 10.0, "output_every": 2.0})), long,
        handle_signals=False)
    with open_trajectory(long) as tr:
        p, _ = tr.neighbours(0)
        assert len(np.unique(p)) == 16                       # every cell has a neighbour at t = 0
        assert not any("not confluent" in w for w in summarise(tr)["warnings"])
