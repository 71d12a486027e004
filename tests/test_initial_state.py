"""mpfield.initial_state: [init] from a checkpoint or a trajectory frame, into the same or another box mode.

Sources are the tiny 4 x 4 run (runhelpers.TINY, fixed 32-site boxes), the 2 x 2 AUTO run (adaptive
boxes that grow to 36 x 32) and the shortened extrusion demo, run once per pytest run (cell 5 removed).
"""

from __future__ import annotations

import numpy as np
import pytest

from mpfield import Config, ConfigError, open_trajectory
from mpfield import runner
from mpfield.initial_state import initial_state
from mpfield.io import checkpoint as C
from mpfield.io import schema as S

from runhelpers import auto, tiny, to_schema1


@pytest.fixture(scope="module")
def tiny_run(tmp_path_factory):
    """The TINY tissue run uninterrupted (fixed 32-site boxes, fields every 3rd frame)."""
    d = tmp_path_factory.mktemp("tiny")
    cfg = Config.from_dict(tiny())
    runner.run(cfg, d / "tiny.h5")
    return cfg, d / "tiny.h5"


@pytest.fixture(scope="module")
def extruded(tmp_path_factory):
    """The shortened extrusion demo (configs/extrusion_demo.toml, run once per pytest run): cell 5
    removed at t = 137.2."""
    from trajhelpers import EXTRUDED_OVERRIDES, REPO, extruded_trajectory
    cfg = Config.from_toml(REPO / "configs" / "extrusion_demo.toml", EXTRUDED_OVERRIDES)
    return cfg, extruded_trajectory(tmp_path_factory)


def _lattice(cfg, st):
    from mpfield.engine import boxes
    return boxes.to_lattice(np.asarray(st["phi"], float), st["origin"], cfg.domain.Lx, cfg.domain.Ly, st["shape"])


def _centres(st):
    from mpfield.engine import boxes
    return boxes.box_centres(np.asarray(st["phi"], float), st["origin"], st["shape"])


def _check_fitted(cfg, state, source_lattice):
    """Adaptive boxes fitted to the fields: sides on the box.min + k box.step grid, within the
    limits; the border rows of a side below its limit at most box.shrink (at the limit: box.leak);
    the fields on the lattice are the source's but for values dropped outside the new boxes, at
    most box.shrink (box.leak where a side is at its limit)."""
    shape, bx, lim = state["shape"], cfg.box, np.array(cfg.box_limits)
    assert np.all((shape - bx.min) % bx.step == 0) and np.all(shape <= lim)
    for i, (sx, sy) in enumerate(shape):
        box = np.abs(state["phi"][i, :sx, :sy])
        for rows, at_limit in (((box[0], box[-1]), sx == lim[0]), ((box[:, 0], box[:, -1]), sy == lim[1])):
            assert np.concatenate(rows).max() <= (bx.leak if at_limit else bx.shrink), i
    new = _lattice(cfg, state)
    kept = new != 0
    np.testing.assert_array_equal(new[kept], source_lattice[kept])
    dropped = np.abs(source_lattice[~kept]).max()
    assert dropped <= (bx.leak if np.any(shape == lim) else bx.shrink)


def test_init_from_trajectory_and_checkpoint(tiny_run, tmp_path):
    cfg0, src = tiny_run
    with open_trajectory(src) as tr:
        phi, origin = tr.boxes(18)
        pairs, omega = tr.neighbours(18)
        src_sha = tr.attrs[S.A_CONFIG_SHA]
    cfg = Config.from_dict(tiny(init={"from": str(src)}, adhesion={"sigma": 1.1},
                                time={"equilibrate": 0.0, "duration": 4.0},
                                output={"fields_every": 1, "equilibration_frames": False}))
    runner.run(cfg, tmp_path / "b.h5")
    with open_trajectory(tmp_path / "b.h5") as tr:
        assert tr.time[0] == 0.0 and tr.step[0] == 0
        p0, o0 = tr.boxes(0)
        np.testing.assert_array_equal(p0, phi)            # same fields and origins at t = 0
        np.testing.assert_array_equal(o0, origin)
        p, o = tr.neighbours(0)
        np.testing.assert_array_equal(p, pairs)
        np.testing.assert_array_equal(o, omega)            # omega carried over
        a = tr.attrs
        assert a[S.A_INIT_FROM] == str(src.resolve()) and a[S.A_INIT_KIND] == "trajectory"
        assert a[S.A_INIT_FRAME] == 18 and a[S.A_INIT_SHA] == src_sha
    # from a checkpoint: exact float64 state
    ck = C.read_checkpoint(C.checkpoint_path(src))
    cfg2 = cfg.replace({"init.from": str(C.checkpoint_path(src))})
    runner.run(cfg2, tmp_path / "c.h5")
    with open_trajectory(tmp_path / "c.h5") as tr:
        p0, o0 = tr.boxes(0)
        np.testing.assert_array_equal(p0, ck.state["phi"].astype(np.float32))
        np.testing.assert_array_equal(o0, ck.state["origin"])
        assert tr.attrs[S.A_INIT_KIND] == "checkpoint"
    # bad sources: nothing written
    for over, msg in (({"init.from": str(tmp_path / "nope.h5")}, "not found"),
                      ({"init.frame": 1}, r"init\] frame = 1"),
                      ({"cells.nx": 2}, "cells")):
        target = tmp_path / "x.h5"
        with pytest.raises(ConfigError, match=msg):
            runner.run(cfg.replace(over), target)
        assert not target.exists()


def test_init_from_a_source_with_another_box_size(tiny_run, tmp_path):
    """[init] from a checkpoint with 32-site boxes into 40-site boxes: the same fields on the lattice,
    re-boxed around the same centres of mass (values move unchanged, nothing is interpolated)."""
    cfg0, src = tiny_run
    ck = C.latest_checkpoint(src)
    cfg = Config.from_dict(tiny(init={"from": str(ck.path)}, box={"size": 40}))
    state, _ = initial_state(cfg, tmp_path)
    assert state["phi"].shape == (16, 40, 40)
    np.testing.assert_array_equal(state["shape"], np.full((16, 2), 40))
    np.testing.assert_array_equal(_lattice(cfg, state), _lattice(cfg0, ck.state))
    np.testing.assert_allclose(_centres(state), _centres(ck.state), atol=1e-12)


def test_init_from_fixed_into_auto_boxes(tiny_run, tmp_path):
    """Sources with fixed boxes into box.size = "auto": every cell gets the adaptive box fitted to
    its field. From 40-site boxes (a checkpoint) the fitted boxes are smaller (32 x 32); from the
    32-site boxes of a trajectory frame too (values at most box.shrink dropped, the centres kept);
    the run starts from them."""
    from mpfield import Simulation
    cfg0, src = tiny_run
    big = Config.from_dict(tiny(box={"size": 40}))
    sim = Simulation(big)
    sim.advance(50)
    C.write_checkpoint(tmp_path / "big.h5", sim.state(), counts={}, config_text=big.to_toml(), attrs={})
    cfg = Config.from_dict(tiny(init={"from": str(C.checkpoint_path(tmp_path / "big.h5"))}, box={"size": "auto"}))
    state, _ = initial_state(cfg, tmp_path)
    _check_fitted(cfg, state, sim.fields())
    assert np.all(state["shape"] < 40)

    cfg = Config.from_dict(tiny(init={"from": str(src)}, box={"size": "auto"},
                                time={"equilibrate": 0.0, "duration": 2.0},
                                output={"fields_every": 1, "equilibration_frames": False}))
    state, attrs = initial_state(cfg, tmp_path)
    with open_trajectory(src) as tr:
        phi, origin, shape = tr.box_fields(tr.field_frames[-1])
        st0 = {"phi": phi, "origin": origin, "shape": shape}
        assert attrs[S.A_INIT_FRAME] == tr.field_frames[-1]
    _check_fitted(cfg, state, _lattice(cfg0, st0))
    np.testing.assert_allclose(_centres(state), _centres(st0), atol=1e-4)
    runner.run(cfg, tmp_path / "b.h5")
    with open_trajectory(tmp_path / "b.h5") as tr:
        phi, origin, shape = tr.box_fields(0)
        np.testing.assert_array_equal(shape, state["shape"])
        np.testing.assert_array_equal(origin, state["origin"])
        np.testing.assert_array_equal(tr.fields(0), _lattice(cfg, state).astype(np.float32))
        assert tr.box_size == "auto" and tr.attrs[S.A_INIT_KIND] == "trajectory"


def test_init_from_auto_into_fixed_boxes_and_too_small_a_box(auto_run, tmp_path):
    """A source with adaptive boxes (36 x 32) into fixed boxes: 32 x 32 boxes around the same centres
    cut off only values below box.leak (allowed, the rest unchanged); 24 x 24 boxes would cut off
    more: a ConfigError naming the cell and the boxes, nothing written."""
    cfg0, src = auto_run
    ck = C.latest_checkpoint(src)
    cfg = Config.from_dict(auto(init={"from": str(ck.path)}, box={"size": 32}))
    state, _ = initial_state(cfg, tmp_path)
    np.testing.assert_array_equal(state["shape"], np.full((4, 2), 32))
    assert state["phi"].shape == (4, 32, 32)
    new, old = _lattice(cfg, state), _lattice(cfg0, ck.state)
    kept = new != 0
    np.testing.assert_array_equal(new[kept], old[kept])
    assert 0 < np.abs(old[~kept]).max() <= cfg.box.leak
    runner.run(cfg.replace({"time.duration": 2.0}), tmp_path / "fixed.h5")
    with open_trajectory(tmp_path / "fixed.h5") as tr:
        assert tr.box_size == 32 and np.all(tr.box_shapes(0) == 32)
    small = cfg.replace({"box.size": 24})
    with pytest.raises(ConfigError, match=r"\[init\] from .* is invalid: cell \d+'s 24 x 24 box cuts off phi = "
                                          r".* > box.leak = 0.001 of its field \(a 36 x 32 box in the source\); "
                                          r"use a larger box.size"):
        runner.run(small, tmp_path / "small.h5")
    assert not (tmp_path / "small.h5").exists()


def test_init_from_auto_into_auto_keeps_or_refits_the_boxes(auto_run, tmp_path):
    """Same [box] settings: the source's boxes as they are (the checkpoint's state exactly); other
    settings (box.step = 8): boxes fitted on the config's grid, 32 x 32 (the largest on it in
    40 x 36) instead of 36 x 32."""
    cfg0, src = auto_run
    ck = C.latest_checkpoint(src)
    cfg = Config.from_dict(auto(init={"from": str(ck.path)}))
    state, _ = initial_state(cfg, tmp_path)
    for k in ("phi", "shape", "origin", "pairs", "omega"):
        assert state[k].tobytes() == ck.state[k].tobytes(), k
    other = cfg.replace({"box.step": 8})
    state, _ = initial_state(other, tmp_path)
    _check_fitted(other, state, _lattice(cfg0, ck.state))
    assert np.all(ck.state["shape"] == [36, 32]) and np.all(state["shape"] == 32)


def test_a_schema_1_trajectory_is_a_source_like_a_schema_2_one(tiny_run, tmp_path):
    """The previous schema's file (no box shapes) gives the same initial state as the current one."""
    cfg, ref = tiny_run
    old = to_schema1(ref, tmp_path / "ref_v1.h5")
    a, _ = initial_state(cfg.replace({"init.from": str(old)}), tmp_path)
    b, _ = initial_state(cfg.replace({"init.from": str(ref)}), tmp_path)
    for k in a:
        assert np.asarray(a[k]).tobytes() == np.asarray(b[k]).tobytes(), k


def test_init_from_a_tissue_with_a_removed_cell(extruded, tmp_path):
    """[init] from the last frame of a run that extruded cell 5: the cell stays removed (its box
    0 x 0), both when the boxes are kept (same adaptive settings) and when they are re-boxed (fixed
    50: the ring cells spread to 48 sites); the new run records no extrusion of its own."""
    cfg0, src = extruded
    for box in ("auto", 50):
        cfg = Config.from_dict({**cfg0.to_dict(include_output_path=False),
                                "init": {"from": str(src)}, "box": {"size": box},
                                "time": {"equilibrate": 0.0, "duration": 10.0, "output_every": 10.0},
                                "adhesion": {"sigma": 0.5, "tau": 100.0, "pins": []}})
        state, _ = initial_state(cfg, tmp_path)
        assert np.all(state["shape"][5] == 0) and not np.any(state["phi"][5])
        out = tmp_path / f"from_{box}.h5"
        runner.run(cfg, out)
        with open_trajectory(out) as tr:
            assert not tr.alive[:, 5].any() and tr.alive[:, np.arange(16) != 5].all()
            assert len(tr.extrusions) == 0 and np.isnan(tr.com[:, 5]).all()


def test_init_from_warns_of_pins_on_a_removed_cell(extruded, tmp_path, caplog):
    """A pin of the new config that names a cell the source had extruded has no effect: said once, by
    name; a pin on two living cells is not mentioned."""
    cfg0, src = extruded
    pins = [{"cells": [5, 6], "omega": 1.0, "start": 0.0, "end": 5.0},
            {"cells": [1, 2], "omega": 1.0, "start": 0.0, "end": 5.0}]
    cfg = Config.from_dict({**cfg0.to_dict(include_output_path=False), "init": {"from": str(src)},
                            "adhesion": {"sigma": 0.5, "tau": 100.0, "pins": pins}})
    with caplog.at_level("WARNING", logger="mpfield.initial_state"):
        initial_state(cfg, tmp_path)
    said = [r.getMessage() for r in caplog.records if "has no effect" in r.getMessage()]
    assert len(said) == 1 and "the pin on cells [5, 6] has no effect: cell 5 was extruded" in said[0]


def test_the_stored_config_pins_the_source_state_it_started_from(tmp_path):
    """A run from [init] from writes the frame it read and the sha256 of that state into its stored
    config: `info --config` then reproduces the run bitwise after the source trajectory has grown
    (it used to start from the new last frame), a checkpoint source that has changed is refused in one
    line, and --resume with the original, unpinned config is no change."""
    src = tmp_path / "eq.h5"
    base = tiny(time={"equilibrate": 0.0, "duration": 12.0, "output_every": 2.0}, output={"fields_every": 1})
    runner.run(Config.from_dict(base), src)
    cfg = Config.from_dict(tiny(init={"from": str(src)}, time={"equilibrate": 0.0, "duration": 4.0},
                                output={"fields_every": 1, "equilibration_frames": False}))
    runner.run(cfg, tmp_path / "b.h5")
    with open_trajectory(tmp_path / "b.h5") as tr:
        stored, a = tr.config, tr.attrs
        frame0 = tr.boxes(0)
    assert stored.init.frame == 6 == a[S.A_INIT_FRAME] and stored.init.sha256 == a[S.A_INIT_STATE_SHA]
    assert len(stored.init.sha256) == 64
    runner.run(cfg, tmp_path / "b.h5", resume=True)                  # the unpinned config continues it
    runner.run(Config.from_dict(base).replace({"time.duration": 20.0}), src, resume=True)   # the source grows
    runner.run(stored, tmp_path / "again.h5")
    with open_trajectory(tmp_path / "again.h5") as tr:
        np.testing.assert_array_equal(tr.boxes(0)[0], frame0[0])
    with open_trajectory(tmp_path / "b.h5") as t1, open_trajectory(tmp_path / "again.h5") as t2:
        np.testing.assert_array_equal(t1.com, t2.com)
    # a checkpoint source: the pin is its state's digest
    ck_src = C.checkpoint_path(src)
    ck_cfg = cfg.replace({"init.from": str(ck_src)})
    runner.run(ck_cfg, tmp_path / "c.h5")
    with open_trajectory(tmp_path / "c.h5") as tr:
        pinned = tr.config
    assert pinned.init.frame is None and pinned.init.sha256 is not None
    runner.run(Config.from_dict(base).replace({"time.duration": 24.0}), src, resume=True)   # new checkpoint
    with pytest.raises(ConfigError, match=r"has changed since this config was written \(\[init\] sha256 = "):
        runner.run(pinned, tmp_path / "d.h5")
    assert not (tmp_path / "d.h5").exists()


def test_a_malformed_init_sha256_is_refused():
    with pytest.raises(ConfigError, match=r"\[init\] sha256 = 'abc' is invalid: must be 64 lower-case hex"):
        Config.from_dict(tiny(init={"from": "x.h5", "sha256": "abc"}))


def test_resuming_a_run_from_a_source_is_no_change_however_its_config_names_the_source(tmp_path):
    """--resume with the config a run from [init] from was started with continues it: a frame counted
    from the end (-1, stored as the frame it named), and a relative path stored by versions before
    2026-12-21 now given absolute. A pin the stored config lacks is taken only if it is what the run
    read (the file's init_frame / init_state_sha256), else refused."""
    from mpfield.runner import check_resumable
    src = tmp_path / "eq.h5"
    runner.run(Config.from_dict(tiny(time={"equilibrate": 0.0, "duration": 8.0, "output_every": 2.0},
                                     output={"fields_every": 1})), src)
    cfg = Config.from_dict(tiny(init={"from": str(src), "frame": -1}, time={"equilibrate": 0.0, "duration": 4.0},
                                output={"fields_every": 1, "equilibration_frames": False}))
    runner.run(cfg, tmp_path / "b.h5")
    with open_trajectory(tmp_path / "b.h5") as tr:
        stored, a = tr.config, tr.attrs
    assert stored.init.frame == 4 and a[S.A_INIT_FRAME] == 4
    runner.run(cfg.replace({"time.duration": 6.0}), tmp_path / "b.h5", resume=True)    # -1 is no change
    # the stored config of an older version: no pins, the source relative to the config's folder
    old = stored.replace({"init.from": "eq.h5"})
    d = old.to_dict()
    d["init"].pop("frame"), d["init"].pop("sha256")
    old = Config.from_dict(d)
    from mpfield.runner import _with_source_pins_of
    new = _with_source_pins_of(cfg.replace({"init.frame": None}), old, tmp_path)
    assert new.init.from_ == "eq.h5"                     # the old spelling, the same file
    check_resumable(old, new.replace({"time.duration": 6.0}), tmp_path / "b.h5")
    check_resumable(old, new.replace({"init.frame": 4}), tmp_path / "b.h5")           # what it read: taken
    check_resumable(old, new.replace({"init.sha256": a[S.A_INIT_STATE_SHA]}), tmp_path / "b.h5")
    for wrong in ({"init.frame": 3}, {"init.sha256": "0" * 64}):                       # not what it read
        with pytest.raises(ConfigError, match="refused"):
            check_resumable(old, new.replace(wrong), tmp_path / "b.h5")
