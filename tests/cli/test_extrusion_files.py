"""Files with removed (extruded) cells and files of schema 2 (without the alive mask and the events)
through the reading commands: ``mpfield info``, ``analyse``, ``plot``, ``movie``, ``sweep``'s
per-run summary and :func:`mpfield.open_trajectory`.

The schema 2 file is made by :func:`runhelpers.to_schema2` from a copy of the session's quickstart
trajectory and must give the output of the file it came from; the file with a removal is the session's
shortened extrusion demo.
"""

from __future__ import annotations

import json

import numpy as np
import pytest

from mpfield import open_trajectory
from mpfield.sweep.summary import summarise_run

from runhelpers import to_schema2
from trajhelpers import extruded_trajectory, invoke, same_plot_and_movie, schema_pair


@pytest.fixture(scope="module")
def v2(quick, tmp_path_factory):
    """(schema 3 file, schema 2 file) of the same run, with the same file name in two directories."""
    return schema_pair(quick, tmp_path_factory, to_schema2, "v3", "v2")


@pytest.fixture(scope="module")
def extruded(tmp_path_factory):
    return extruded_trajectory(tmp_path_factory)


def test_schema_2_file_reads_and_analyses_like_schema_3(v2, tmp_path):
    new, old = v2
    with open_trajectory(old) as tr:
        assert tr.schema_version == 2 and tr.alive.all() and len(tr.extrusions) == 0
    out = []
    for p in (new, old):
        js = tmp_path / f"{p.parent.name}.json"
        r = invoke("analyse", p, "--json", js, "--csv", tmp_path / f"{p.parent.name}.csv")
        assert r.exit_code == 0, r.output
        out.append(json.loads(js.read_text()))
    a, b = out
    assert (a.pop("schema_version"), b.pop("schema_version")) == (3, 2)
    assert a.pop("input") != b.pop("input")
    assert a == b and a["n_extruded"] == 0
    assert (tmp_path / "v3.csv").read_text() == (tmp_path / "v2.csv").read_text()
    assert summarise_run(new) == summarise_run(old)
    r = invoke("info", old)
    assert r.exit_code == 0 and "extrusions:  none recorded (schema 2 file)" in r.stdout


def test_plot_and_movie_of_a_schema_2_file(v2, tmp_path):
    pytest.importorskip("matplotlib")
    same_plot_and_movie(v2, tmp_path)


def test_every_reader_takes_a_file_with_a_removal(extruded, tmp_path):
    """info, analyse, plot (before and after the removal), movie, the sweep summary."""
    pytest.importorskip("matplotlib")
    import imageio.v3 as iio
    r = invoke("info", extruded)
    assert r.exit_code == 0 and "extrusions:  1: t = 137.2 (cell 5)" in r.stdout
    assert "1 removed cell 0 x 0" in r.stdout
    r = invoke("analyse", extruded, "--json", tmp_path / "a.json")
    assert r.exit_code == 0 and "1 extruded" in r.stdout
    for frame in (10, 20):                                   # t = 100 (cell 5 there) and 200 (gone)
        assert invoke("plot", extruded, "-o", tmp_path / f"f{frame}.png", "--frame", frame,
                      "--labels").exit_code == 0
    a, b = iio.imread(tmp_path / "f10.png"), iio.imread(tmp_path / "f20.png")
    assert a.shape == b.shape and np.any(a != b)
    r = invoke("movie", extruded, "-o", tmp_path / "m.gif", "--every", 10, "--track", 5)   # tracked, then gone
    assert r.exit_code == 0, r.output
    assert iio.imread(tmp_path / "m.gif", index=None).shape[0] == 4
    s = summarise_run(extruded)
    assert s["n_extruded"] == 1.0 and all(np.isfinite(v) for v in s.values())
