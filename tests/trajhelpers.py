"""Trajectories for the analysis/plotting command tests.

``quick_trajectory(tmp_path_factory)``: one short real run of configs/quickstart.toml per test
session (memoised here, so every test module shares it): 4 x 4 cells, box 32, 40 time units of
equilibration and 30 of measurement, a frame with fields every 3 time units (11 frames, ~10 s on
2 cores).

``write_synthetic(path, ...)``: a hand-built trajectory written through the io writer in well
under a second: 16 disc-shaped cells on a jittered hexagonal lattice in 60 x 52, any run status
(``running`` without a lock reads as ``interrupted``), optional fields and pins, and optional removed
cells (``removed={cell: frame}``: gone from that frame on, with an extrusion event).

``extruded_trajectory(tmp_path_factory)``: one real run per session of configs/extrusion_demo.toml
shortened to T = 300 (cell 5 extruded at t = 137.2; about 10 s on 2 cores).
"""

from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np

from mpfield import Config
from mpfield.io import schema as S
from mpfield.io.schema import sha256
from mpfield.io.writer import Frame, TrajectoryWriter

REPO = Path(__file__).resolve().parents[1]
QUICK_OVERRIDES = {"box.size": 32, "time.equilibrate": 40.0, "time.duration": 30.0,
                   "time.output_every": 3.0}
EXTRUDED_OVERRIDES = {"time.duration": 300.0, "output.checkpoint_seconds": 1e6}
_SESSION_RUNS: dict[str, Path] = {}


def _session_run(tmp_path_factory, config: str, overrides: dict, name: str) -> Path:
    """Path of one real run of ``configs/<config>`` with ``overrides``, made once per test session
    (memoised by config name) and reused; read-only for tests."""
    if config not in _SESSION_RUNS:
        from mpfield import runner
        cfg = Config.from_toml(REPO / "configs" / config, overrides)
        out = tmp_path_factory.mktemp(Path(name).stem) / name
        runner.run(cfg, out, handle_signals=False)
        _SESSION_RUNS[config] = out
    return _SESSION_RUNS[config]


def quick_trajectory(tmp_path_factory) -> Path:
    """Path of the session's quickstart trajectory (run once, then reused; read-only for tests)."""
    return _session_run(tmp_path_factory, "quickstart.toml", QUICK_OVERRIDES, "quick.h5")


def extruded_trajectory(tmp_path_factory) -> Path:
    """Path of the session's shortened extrusion demo (run once, then reused; read-only for tests)."""
    return _session_run(tmp_path_factory, "extrusion_demo.toml", EXTRUDED_OVERRIDES, "demo.h5")


def schema_pair(src: Path, tmp_path_factory, convert, new: str, old: str) -> tuple[Path, Path]:
    """(copy of ``src``, ``convert(copy, older file)``): the same run in the current and an older
    schema, with the same file name in two directories ``new`` and ``old``."""
    d = tmp_path_factory.mktemp("schemas")
    (d / new).mkdir()
    (d / old).mkdir()
    current = d / new / "run.h5"
    shutil.copy(src, current)
    return current, convert(current, d / old / "run.h5")


def synthetic_config(*, pins=(), fields_every=1, duration=50.0) -> Config:
    d = {"domain": {"Lx": 60, "Ly": 52}, "cells": {"nx": 4, "ny": 4}, "box": {"size": 32},
         "time": {"substeps": 5, "equilibrate": 0.0, "duration": duration, "output_every": 10.0},
         "output": {"fields_every": fields_every}}
    if pins:
        d["adhesion"] = {"pins": [dict(p) for p in pins]}
    return Config.from_dict(d)


T1_PINS = ({"cells": [9, 10], "omega": 10.0, "start": 0.0, "end": 20.0},
           {"cells": [9, 10], "omega": -10.0, "start": 20.0, "end": 50.0},
           {"cells": [5, 13], "omega": 10.0, "start": 20.0, "end": 50.0})


def hex_centres(Lx=60, Ly=52, nx=4, ny=4) -> np.ndarray:
    """(nx*ny, 2) cell centres of a hexagonal lattice, cell i = iy*nx + ix."""
    ax, ay = Lx / nx, Ly / ny
    return np.array([[(ix + 0.5 * (iy % 2) + 0.25) * ax, (iy + 0.5) * ay]
                     for iy in range(ny) for ix in range(nx)])


def disc_boxes(com, B, R=7.0, Lx=60, Ly=52):
    """Box fields (n, B, B) of tanh-profile discs of radius R centred at com, and origins (n, 2)."""
    com = np.asarray(com, dtype=float)
    origin = np.floor(com).astype(np.int64) - B // 2
    a = np.arange(B)
    phi = np.empty((len(com), B, B))
    for i, (o, c) in enumerate(zip(origin, com)):
        x = o[0] + a[:, None] - c[0]
        y = o[1] + a[None, :] - c[1]
        phi[i] = 0.5 * (1.0 - np.tanh((np.hypot(x, y) - R) / 1.5))
    return phi, origin


def neighbour_pairs(com, Lx, Ly, cutoff=16.0) -> np.ndarray:
    """(n_pairs, 2) pairs i < j with minimum-image centre distance < cutoff, sorted."""
    com = np.asarray(com, dtype=float)
    n = len(com)
    L = np.array([Lx, Ly], dtype=float)
    out = []
    for i in range(n):
        for j in range(i + 1, n):
            d = com[j] - com[i]
            d -= L * np.round(d / L)
            if np.hypot(*d) < cutoff:
                out.append((i, j))
    return np.array(out, dtype=np.int64).reshape(-1, 2)


def write_synthetic(path, cfg=None, *, n_frames=6, with_fields=True, fields_every=1, status="complete",
                    seed=1, step=0.4, removed=None) -> Path:
    """Write a hand-built trajectory (see the module docstring); returns ``path``.

    removed : {cell: frame}, optional: the cell is gone from that frame on (NaN centre and area,
    alive False, in no pair, a 0 x 0 box), with an extrusion event at that frame's step and time
    naming its neighbours of the frame before."""
    removed = dict(removed or {})
    cfg = cfg or synthetic_config()
    rng = np.random.default_rng(seed)
    Lx, Ly, B, n = cfg.domain.Lx, cfg.domain.Ly, cfg.box.size, cfg.n_cells
    text = cfg.to_toml()
    attrs = {S.A_FORMAT: S.TRAJECTORY_FORMAT, S.A_SCHEMA: S.SCHEMA_VERSION, S.A_CONFIG: text,
             S.A_CONFIG_SHA: sha256(text), S.A_SEED: 0, S.A_COMMAND: "tests: write_synthetic",
             S.A_CREATED: "2024-01-01T00:00:00+00:00", S.A_N_CELLS: n, S.A_BOX: B, S.A_LX: Lx,
             S.A_LY: Ly, S.A_DT: cfg.dt, S.A_EQ_FRAMES: False}
    com = hex_centres(Lx, Ly, cfg.cells.nx, cfg.cells.ny)
    w = TrajectoryWriter.create(path, n_cells=n, box=B, equilibration=False, attrs=attrs)
    try:
        prev_pairs = None
        for k in range(n_frames):
            if k:
                com = com + step * rng.standard_normal(com.shape)
            alive = np.array([not (c in removed and k >= removed[c]) for c in range(n)])
            pairs = neighbour_pairs(com, Lx, Ly)
            pairs = pairs[alive[pairs].all(axis=1)]
            for c, f in sorted(removed.items(), key=lambda x: (x[1], x[0])):
                if f == k:
                    nb = sorted({int(b) for a, b in prev_pairs if a == c} | {int(a) for a, b in prev_pairs if b == c})
                    w.write_extrusion(50 * k, 10.0 * k, c, 9.0, nb)
            phi = origin = shape = None
            if with_fields and k % fields_every == 0:
                phi, origin = disc_boxes(com, B, Lx=Lx, Ly=Ly)
                shape = np.full((n, 2), B, np.int64)
                phi[~alive], shape[~alive] = 0.0, 0
            pins = [p.pair for p in cfg.adhesion.pins if p.start <= 10.0 * k < p.end and alive[list(p.pair)].all()]
            w.write_frame(Frame(time=10.0 * k, step=50 * k, com=np.where(alive[:, None], com, np.nan),
                                area=np.where(alive, 150.0, np.nan),
                                energy={t: 0.0 for t in S.ENERGY_TERMS}, pairs=pairs,
                                omega=np.zeros(len(pairs)), pin_pairs=np.array(pins, np.int64).reshape(-1, 2),
                                pin_omega=np.zeros(len(pins)), phi=phi, origin=origin, shape=shape,
                                alive=alive))
            prev_pairs = pairs
        w.set_status(status)
    finally:
        w.close()
    return Path(path)


def invoke(*args):
    """Run the mpfield CLI in-process (click's CliRunner) with string arguments."""
    from click.testing import CliRunner
    from mpfield.cli import cli
    return CliRunner().invoke(cli, [str(a) for a in args])


def same_plot_and_movie(files, tmp_path):
    """``mpfield plot`` (frame 3) and ``mpfield movie`` (every 5th field frame) of each file: asserts the
    pictures of all files are identical and returns the movies' frames (one array per file)."""
    import imageio.v3 as iio
    images, movies = [], []
    for p in files:
        png, gif = tmp_path / f"{p.parent.name}.png", tmp_path / f"{p.parent.name}.gif"
        assert invoke("plot", p, "-o", png, "--frame", 3).exit_code == 0
        assert invoke("movie", p, "-o", gif, "--every", 5).exit_code == 0
        images.append(iio.imread(png))
        movies.append(iio.imread(gif, index=None))
    for im, mv in zip(images[1:], movies[1:]):
        np.testing.assert_array_equal(images[0], im)
        np.testing.assert_array_equal(movies[0], mv)
    return movies
