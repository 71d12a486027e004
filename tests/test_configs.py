"""Every shipped config loads and validates; quickstart runs; the reduced T1 protocol completes; the
extrusion demonstration extrudes a cell and analyses; the README's config reference matches
mpfield.config.reference_table()."""

from __future__ import annotations

import tomllib
from pathlib import Path

import numpy as np
import pytest

from mpfield import Config, open_trajectory, runner
from mpfield.config import reference_table

ROOT = Path(__file__).resolve().parents[1]
ALL_TOML = sorted((ROOT / "configs").rglob("*.toml"))
SWEEPS = [p for p in ALL_TOML if "sweep" in tomllib.loads(p.read_text())]
CONFIGS = [p for p in ALL_TOML if p not in SWEEPS]


def test_configs_are_shipped():
    names = {p.name for p in CONFIGS}
    assert {"quickstart.toml", "paper_solid.toml", "paper_fluid.toml", "paper_t1.toml", "t1_small.toml",
            "extrusion_demo.toml"} <= names


@pytest.mark.parametrize("path", CONFIGS, ids=[str(p.relative_to(ROOT / "configs")) for p in CONFIGS])
def test_config_loads_and_round_trips(path):
    cfg = Config.from_toml(path)
    assert Config.from_toml_text(cfg.to_toml()) == cfg   # the resolved text reloads to the same config
    assert runner.schedule(cfg)[0].step <= cfg.time.n_total


@pytest.mark.parametrize("path", SWEEPS, ids=[p.stem for p in SWEEPS])
def test_sweep_spec_expands_to_valid_configs(path):
    from mpfield.sweep.spec import expand, parse_spec
    points = expand(parse_spec(path))
    assert points, f"{path.name} expands to no runs"
    for p in points:   # every point is a validated Config
        assert isinstance(p.config, Config)


def test_paper_configs():
    solid, fluid = Config.from_toml(ROOT / "configs/paper_solid.toml"), Config.from_toml(ROOT / "configs/paper_fluid.toml")
    assert (solid.adhesion.sigma, fluid.adhesion.sigma) == (0.1, 1.1)
    for c in (solid, fluid):
        assert c.adhesion.tau == 1e3 and c.output.fields_every == 1 and c.n_cells == 100
        assert (c.domain.Lx, c.domain.Ly) == (150, 130)
    t1 = Config.from_toml(ROOT / "configs/paper_t1.toml")
    assert t1.time.substeps == 20 and t1.model.D_phi == 0.1
    assert (t1.adhesion.mean, t1.adhesion.sigma) == (1.5, 0.0) and t1.n_cells == 100   # docs/reproduction.md §1


def test_quickstart_runs(tmp_path):
    cfg = Config.from_toml(ROOT / "configs/quickstart.toml")
    res = runner.run(cfg, tmp_path / "quickstart.h5")
    assert res.status == "complete"
    with open_trajectory(tmp_path / "quickstart.h5") as tr:
        assert tr.n_frames == res.n_frames and len(tr.field_frames) == tr.n_frames
        assert tr.fields(-1).shape == (16, 60, 52)


def _pin_pairs(cfg):
    """(red, blue): red is the pair with a negative pin (pushed apart), blue the pair pinned positive only."""
    by_pair = {}
    for p in cfg.adhesion.pins:
        by_pair.setdefault(p.pair, []).append(p.omega)
    red = next(k for k, v in by_pair.items() if min(v) < 0)
    blue = next(k for k, v in by_pair.items() if min(v) > 0)
    return red, blue


def test_t1_small_protocol_completes(tmp_path):
    """Reduced paper_t1: the red pair stops being neighbours and the blue pair becomes neighbours
    (asserted on the geometric neighbour graph in the file)."""
    cfg = Config.from_toml(ROOT / "configs/t1_small.toml")
    red, blue = _pin_pairs(cfg)
    runner.run(cfg, tmp_path / "t1.h5")
    with open_trajectory(tmp_path / "t1.h5") as tr:
        def has(k, pair):
            return pair in {tuple(map(int, p)) for p in tr.neighbours(k)[0]}
        assert has(0, red) and not has(0, blue)
        assert not has(tr.n_frames - 1, red) and has(tr.n_frames - 1, blue)
        # the protocol is visible in the data
        assert any(tuple(map(int, p)) == blue for k in range(tr.n_frames) for p in tr.pins_at(k)[0])


def _check_demo(out, cfg, tmp_path):
    import json
    from click.testing import CliRunner
    from mpfield.cli import cli
    with open_trajectory(out) as tr:
        assert tr.run_state == "complete" and tr.time[-1] == cfg.time.duration
        ex = tr.extrusions
        assert ex.cell.tolist() == [5] and 0 < ex.time[0] < 200.0      # while the ring is pinned
        assert ex.neighbours_of(0).tolist() == [1, 2, 4, 6, 9, 10]
        assert ex.area[0] < cfg.cells.extrude_area * np.pi * cfg.cells.R ** 2
        assert tr.alive[-1].sum() == 15
    r = CliRunner().invoke(cli, ["analyse", str(out), "--json", str(tmp_path / "a.json")])
    assert r.exit_code == 0, r.output
    s = json.loads((tmp_path / "a.json").read_text())
    assert s["n_extruded"] == 1 and s["n_cells_msd"] == 15
    for v in (s["D_diff"], s["fit"]["beta"], s["final_mean_dN"]):
        assert v is not None and np.isfinite(v) and v > 0


def test_extrusion_demo_extrudes_and_analyses(tmp_path_factory, tmp_path):
    """configs/extrusion_demo.toml (shortened to T = 300, the session's run shared with the run-layer
    tests): the pinned ring squeezes cell 5 out (its area below extrude_area) at t = 137.2, the run
    completes without it, and ``mpfield analyse`` gives finite D_diff, beta and <dN_i> over the 15
    cells left."""
    from trajhelpers import EXTRUDED_OVERRIDES, extruded_trajectory
    cfg = Config.from_toml(ROOT / "configs/extrusion_demo.toml", EXTRUDED_OVERRIDES)
    assert cfg.cells.on_collapse == "extrude" and cfg.n_cells == 16
    _check_demo(extruded_trajectory(tmp_path_factory), cfg, tmp_path)


@pytest.mark.slow
def test_extrusion_demo_full_length(tmp_path):
    """The demo as shipped (T = 1000, 6000 steps; 7 s on 2 idle cores, 10 s beside one other run)."""
    cfg = Config.from_toml(ROOT / "configs/extrusion_demo.toml")
    res = runner.run(cfg, tmp_path / "demo.h5")
    assert res.status == "complete" and res.n_frames == 101
    _check_demo(tmp_path / "demo.h5", cfg, tmp_path)


def test_readme_config_reference_matches_the_dataclasses():
    text = (ROOT / "README.md").read_text()
    for key, default, unit, doc in reference_table():
        row = [l for l in text.splitlines() if l.startswith(f"| `{key}` |")]
        assert len(row) == 1, f"README config reference lacks {key}"
        assert doc in row[0], key
