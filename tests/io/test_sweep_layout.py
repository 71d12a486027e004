"""mpfield.io.sweep_layout: the files of a sweep directory, id rounding, and the tables read back."""

from __future__ import annotations

import math

import numpy as np
import pytest

from mpfield.errors import ConfigError
from mpfield.io import sweep_layout as L
from mpfield.sweep.spec import plan, write_manifest
from runhelpers import SWEEP_BASE


def test_a_run_id_names_its_directory_and_trajectory(tmp_path):
    assert L.run_dir(tmp_path, "sigma0.5_s0-0033dc3a") == tmp_path / "runs" / "sigma0.5_s0-0033dc3a"
    assert L.run_output(str(tmp_path), "x-1") == tmp_path / "runs" / "x-1" / "out.h5"
    assert L.run_dir("d", "x") / L.CONFIG == L.run_dir("d", "x").parent / "x" / "config.toml"


def test_rounding_to_12_significant_digits():
    assert np.linspace(0.1, 1.5, 8)[5] != 1.1
    assert L.round_sig(np.linspace(0.1, 1.5, 8)[5]) == 1.1
    assert L.round_sig(0.1 + 0.2) == 0.3 and L.round_sig(0.1 + 0.2, digits=17) != 0.3
    assert L.round_sig(123456789.0123456) == 123456789.012
    x = L.round_sig(np.int64(7))
    assert x == 7 and type(x) is int
    assert L.round_sig(np.float64(2.5)) == 2.5 and type(L.round_sig(np.float64(2.5))) is float
    assert math.isnan(L.round_sig(math.nan)) and L.round_sig(math.inf) == math.inf
    assert L.round_sig("cell") == "cell" and L.round_sig(True) is True


def test_grid_values_match_after_rounding():
    assert L.same_value(1e3, 1000) and L.same_value(0.1 + 0.2, 0.3)
    assert not L.same_value(1.0, 1.000001)
    assert L.same_value("cell", "cell") and not L.same_value("cell", "medium")
    assert not L.same_value("1", 1.5)


def test_a_manifest_written_by_the_planner_reads_back(tmp_path):
    keys = ["adhesion.tau", "adhesion.sigma", "model.velocity", "box.auto"]
    rows = [L.Row(0, "a-1", {"adhesion.tau": 10.0, "adhesion.sigma": 0.1 + 0.2, "model.velocity": "cell",
                             "box.auto": True}, 0, "complete"),
            L.Row(1, "b-2", {"adhesion.tau": 1e4, "adhesion.sigma": 2, "model.velocity": "medium",
                             "box.auto": False}, 3, "failed")]
    p = write_manifest(tmp_path, keys, rows)
    assert p == tmp_path / L.MANIFEST
    assert p.read_text().splitlines()[0] == "index,id,adhesion.tau,adhesion.sigma,model.velocity,box.auto,seed,status"
    got_keys, got = L.read_manifest(tmp_path)
    assert got_keys == keys
    # values come back as written (repr of floats, 2 stays an int); status is from the runs' files
    assert [(r.index, r.id, r.values, r.seed) for r in got] == [(r.index, r.id, r.values, r.seed) for r in rows]
    assert type(got[1].values["adhesion.sigma"]) is int
    assert [r.status for r in got] == [L.PENDING, L.PENDING]       # no run directory yet
    table = L.read_table(p)
    assert L.swept_keys(table[0], table=L.MANIFEST) == keys
    assert table[0]["adhesion.sigma"] == 0.1 + 0.2


def test_a_planned_sweep_is_laid_out_as_named(tmp_path):
    spec = tmp_path / "s.toml"
    spec.write_text(SWEEP_BASE + '\n[sweep]\n"adhesion.sigma" = {lin = [0.1, 1.5], num = 8}\nseeds = [0]\n')
    res = plan(spec, tmp_path / "d")
    keys, rows = L.read_manifest(tmp_path / "d")
    assert keys == ["adhesion.sigma"] and [r.id for r in rows] == [p.id for p in res.points]
    assert rows[5].values["adhesion.sigma"] == 1.1                  # rounded as planned
    for r in rows:
        assert (L.run_dir(tmp_path / "d", r.id) / L.CONFIG).is_file()
    assert (tmp_path / "d" / L.SPEC_COPY).read_text() == f"# copied by mpfield sweep plan from {spec}\n" + spec.read_text()


def test_the_spec_copy_plans_the_same_sweep_from_its_own_directory(tmp_path):
    """DIR/spec.toml kept a relative base = "q.toml" unchanged, so planning from the copy could not
    find the base; its base is now absolute, comments kept, and re-planning from it keeps every run."""
    (tmp_path / "q.toml").write_text(SWEEP_BASE.replace("[base.", "["))
    spec = tmp_path / "s.toml"
    spec.write_text('# my scan\nbase = "q.toml"   # the base\n[sweep]\n"adhesion.sigma" = [0.5, 1.1]\n')
    d = tmp_path / "d"
    res = plan(spec, d)
    copy = (d / L.SPEC_COPY).read_text()
    assert f'base = "{tmp_path / "q.toml"}"   # the base' in copy and "# my scan" in copy
    again = plan(d / L.SPEC_COPY, d)
    assert sorted(again.kept) == sorted(p.id for p in res.points) and not again.new and not again.updated
    assert (d / L.SPEC_COPY).read_text().count("# copied by mpfield sweep plan") == 1
    assert (d / L.SPEC_COPY).read_text().splitlines()[0] == f"# copied by mpfield sweep plan from {spec}"
    edited = tmp_path / "edited.toml"                  # a copy edited elsewhere names itself and its origin
    edited.write_text(copy.replace("[0.5, 1.1]", "[0.7]"))
    plan(edited, tmp_path / "e")
    assert (tmp_path / "e" / L.SPEC_COPY).read_text().splitlines()[0] == \
        f"# copied by mpfield sweep plan from {edited} (itself copied from {spec})"


def test_the_spec_copy_names_the_plans_set_and_a_replan_without_it_is_warned(tmp_path, caplog):
    """--set at plan time changes every run's config but not the spec's text: the copy says so in
    its header, a re-plan from the copy with the same --set keeps every run, one without is warned."""
    (tmp_path / "q.toml").write_text(SWEEP_BASE.replace("[base.", "["))
    spec = tmp_path / "s.toml"
    spec.write_text('base = "q.toml"\n[sweep]\n"adhesion.sigma" = [0.5, 1.1]\n')
    d = tmp_path / "d"
    res = plan(spec, d, {"time.duration": 40.0, "box.leak": 0.02})
    lines = (d / L.SPEC_COPY).read_text().splitlines()
    assert lines[1].startswith("# planned with --set box.leak=0.02 time.duration=40.0 (")
    with caplog.at_level("WARNING"):
        again = plan(d / L.SPEC_COPY, d, {"box.leak": 0.02, "time.duration": 40.0})
    assert sorted(again.kept) == sorted(p.id for p in res.points) and not again.updated
    assert "planned with" not in caplog.text
    text = (d / L.SPEC_COPY).read_text()
    assert text.count("# planned with --set") == 1 and text.count("# copied by") == 1
    caplog.clear()
    with caplog.at_level("WARNING"):
        bare = plan(d / L.SPEC_COPY, d)
    assert "says its sweep was planned with --set box.leak=0.02 time.duration=40.0; this plan has none" in caplog.text
    assert sorted(bare.updated) == sorted(p.id for p in res.points)     # not started: rewritten as planned now
    assert "# planned with" not in (d / L.SPEC_COPY).read_text()


def test_missing_tables_name_the_command_that_writes_them(tmp_path):
    with pytest.raises(ConfigError, match="not a planned sweep .*no manifest.csv.*sweep plan"):
        L.read_manifest(tmp_path)
    with pytest.raises(FileNotFoundError, match=f"summary_mean.csv not found; run 'mpfield sweep analyse {tmp_path}'"):
        L.read_table(tmp_path / L.SUMMARY_MEAN)


def test_tables_are_written_with_toml_spelling_and_float_repr(tmp_path):
    text = L.csv_text(["a", "b", "c", "d"], [[0.1 + 0.2, True, "x", 3]])
    assert text == "a,b,c,d\n0.30000000000000004,true,x,3\n"
    L.atomic_write(tmp_path / "t.csv", text)
    assert L.read_table(tmp_path / "t.csv") == [{"a": 0.30000000000000004, "b": True, "c": "x", "d": 3}]
    assert list(tmp_path.iterdir()) == [tmp_path / "t.csv"]         # no temporary file left
    header = ["adhesion.tau", "n_seeds", *[x for q in L.METRICS for x in (q, q + L.SEM_SUFFIX)]]
    assert L.swept_keys(header, table=L.SUMMARY_MEAN) == ["adhesion.tau"]
