"""Every shipped config loads and validates; quickstart runs; the reduced T1 protocol completes;
the README's config reference matches mpfield.config.reference_table()."""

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
    assert {"quickstart.toml", "paper_solid.toml", "paper_fluid.toml", "paper_t1.toml", "t1_small.toml"} <= names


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


def test_readme_config_reference_matches_the_dataclasses():
    text = (ROOT / "README.md").read_text()
    for key, default, unit, doc in reference_table():
        row = [l for l in text.splitlines() if l.startswith(f"| `{key}` |")]
        assert len(row) == 1, f"README config reference lacks {key}"
        assert doc in row[0], key
