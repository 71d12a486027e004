"""runner.run: frame schedule, layout, checkpoints, kill/resume bitwise, failure ([init] from:
tests/test_initial_state.py).

Runs use the tiny 4 x 4 tissue of runhelpers.TINY; the kill tests run ``mpfield run`` in a subprocess
and kill it at points chosen by what the run has written (frames, checkpoint files), not by wall
time, so they do not depend on the machine's speed.
"""

from __future__ import annotations

import os
import signal
import subprocess
import time

import h5py
import numpy as np
import pytest

from mpfield import Config, ConfigError, SimulationError, open_trajectory
from mpfield import runner
from mpfield.io import checkpoint as C
from mpfield.io import schema as S
from mpfield.io.lock import lock_path

from runhelpers import (AUTO_FIRST_RESIZE, assert_same_datasets, auto, checkpoint_to_schema1, datasets,
                         frames_written, interrupt_at, mpfield_cmd, popen, tiny, to_schema1, write_toml)

# the kill tests run the default adaptive boxes: 12 resizes between steps 710 and 2744 of 3020
KILL = tiny(time={"duration": 600.0, "output_every": 6.0}, output={"fields_every": 5}, box={"size": "auto"})


def test_schedule_is_integer_steps():
    cfg = Config.from_dict(tiny(time={"substeps": 5, "equilibrate": 5.0, "duration": 9.0, "output_every": 2.0}))
    ev = runner.schedule(cfg)
    eq = [e for e in ev if e.group == S.EQUILIBRATION]
    main = [e for e in ev if e.group == S.MAIN]
    assert [e.step for e in eq] == [5, 15]                      # t = -4, -2 (multiples of output_every)
    assert [e.step for e in main] == [25, 35, 45, 55, 65]        # t = 0 .. 8 <= duration
    assert [e.fields for e in main] == [True, False, False, True, False]   # fields_every = 3
    assert [e.index for e in main] == list(range(5))
    steps = [e.step for e in ev]
    assert steps == sorted(steps) and all(isinstance(s, int) for s in steps)


@pytest.fixture(scope="module")
def tiny_run(tmp_path_factory):
    d = tmp_path_factory.mktemp("tiny")
    cfg = Config.from_dict(tiny())
    seen = []
    res = runner.run(cfg, d / "tiny.h5", on_progress=seen.append, command="test")
    return cfg, d / "tiny.h5", res, seen


def test_run_writes_the_layout(tiny_run):
    cfg, out, res, seen = tiny_run
    assert res.status == "complete" and res.n_frames == 21 and res.n_field_frames == 7
    assert seen[0].step == 0 and seen[-1].step == cfg.time.n_total
    assert {p.phase for p in seen} == {"equilibration", "measurement"}
    with open_trajectory(out) as tr:
        np.testing.assert_array_equal(tr.step, cfg.time.n_equilibrate + 10 * np.arange(21))
        np.testing.assert_array_equal(tr.time, 2.0 * np.arange(21))
        np.testing.assert_array_equal(tr.field_frames, [0, 3, 6, 9, 12, 15, 18])
        assert tr.box_size == 32 and tr.describe_boxes() == "fixed 32 x 32"
        for k in tr.field_frames:
            np.testing.assert_array_equal(tr.box_shapes(k), np.full((16, 2), 32))
        assert tr.equilibration.n_frames == 2 and list(tr.equilibration.time) == [-4.0, -2.0]
        assert tr.status == "complete" and tr.run_state == "complete"
        a = tr.attrs
        assert a[S.A_CONFIG] == cfg.to_toml() and a[S.A_SEED] == 0 and a[S.A_COMMAND] == "test"
        for k in S.STACK_ATTRS + (S.A_CREATED, S.A_CONFIG_SHA):
            assert a[k], k
        # pins: active in the frames whose last step started in [2, 20); the graph stays geometric
        for k, t in enumerate(tr.time):
            pp, po = tr.pins_at(k)
            active = 2.0 <= t - cfg.dt < 20.0
            assert (len(pp) == 1) == active, t
            if active:
                assert pp.tolist() == [[5, 6]] and po.tolist() == [2.0]
        for k in range(tr.n_frames):
            pairs, omega = tr.neighbours(k)
            assert np.all(pairs[:, 0] < pairs[:, 1]) and len(pairs) == len(omega)
        assert np.all(np.isfinite(tr.energy["total"]))
        np.testing.assert_allclose(sum(tr.energy[t] for t in S.ENERGY_TERMS[:-1]), tr.energy["total"],
                                   rtol=1e-12)  # the terms add up to the total (float64 rounding)
    assert not lock_path(out).exists()
    ck = C.read_checkpoint(C.checkpoint_path(out))
    assert int(ck.state["step"]) == cfg.time.n_total and ck.counts["frames"] == 21


def test_frame_zero_matches_the_engine(tiny_run):
    """Frame 0 of the file is the engine's state at t = 0 (fields stored as float32)."""
    cfg, out, _, _ = tiny_run
    from mpfield import Simulation
    sim = Simulation(cfg)
    sim.advance(cfg.time.n_equilibrate)
    with open_trajectory(out) as tr:
        phi, origin = tr.boxes(0)
        np.testing.assert_array_equal(phi, sim.boxes().astype(np.float32))
        np.testing.assert_array_equal(origin, sim.origins())
        np.testing.assert_array_equal(tr.com[0], sim.centres())
        pairs, omega = tr.neighbours(0)
        np.testing.assert_array_equal(pairs, sim.neighbour_pairs())
        np.testing.assert_array_equal(omega, sim.omega())
        assert tr.energy["total"][0] == sim.free_energy()["total"]


def test_output_exists_is_refused_and_nothing_changes(tiny_run):
    cfg, out, _, _ = tiny_run
    before = out.stat().st_mtime_ns
    with pytest.raises(ConfigError, match="exists"):
        runner.run(cfg, out)
    assert out.stat().st_mtime_ns == before


def test_resume_refuses_a_different_config(tiny_run):
    cfg, out, _, _ = tiny_run
    with pytest.raises(ConfigError, match=r"adhesion\.sigma.*model\.kappa|model\.kappa"):
        runner.run(cfg.replace({"adhesion.sigma": 0.7, "model.kappa": 2.0}), out, resume=True)
    with pytest.raises(ConfigError, match="time.duration"):
        runner.run(cfg.replace({"time.duration": 20.0}), out, resume=True)
    with pytest.raises(ConfigError, match=r"box\.size: 32 -> 'auto'"):     # the box mode is part of the run
        runner.run(cfg.replace({"box.size": "auto"}), out, resume=True)


def test_resume_refusal_and_nothing_to_do_come_before_any_compile(tiny_run, compile_calls):
    """On a cold numba cache the kernels take about 30 s to compile: a refused resume and a complete
    run's resume are answered without that."""
    cfg, out, _, _ = tiny_run
    with pytest.raises(ConfigError, match="model.kappa"):
        runner.run(cfg.replace({"model.kappa": 2.0}), out, resume=True)
    assert runner.run(cfg, out, resume=True).status == "complete"
    assert compile_calls == []


@pytest.mark.parametrize("signum", [signal.SIGTERM, signal.SIGINT])
@pytest.mark.parametrize("mode", ["resume", "force"])
def test_a_signal_during_the_compile_writes_nothing_and_frees_the_lock(tmp_path, monkeypatch, signum, mode):
    """The compile runs under the output's lock: a signal there stops the run with every file as it
    was and no lock left, for a resume (extended) and for --force alike."""
    import hashlib
    from mpfield.engine import warmup
    cfg = Config.from_dict(tiny(time={"equilibrate": 0.0, "duration": 4.0, "output_every": 2.0}))
    out = tmp_path / "t.h5"
    runner.run(cfg, out)

    def files():
        return {p.name: hashlib.sha256(p.read_bytes()).hexdigest() for p in sorted(tmp_path.iterdir())}
    before, seen = files(), {}

    def compile_then_signal(*a, **k):
        seen["locked"] = lock_path(out).exists()
        os.kill(os.getpid(), signum)
    monkeypatch.setattr(warmup, "compile_kernels", compile_then_signal)
    kw = {"resume": True} if mode == "resume" else {"force": True}
    with pytest.raises(runner.StartupInterrupted):
        runner.run(cfg.replace({"time.duration": 8.0}) if mode == "resume" else cfg, out, **kw)
    assert seen == {"locked": True}
    assert files() == before and not lock_path(out).exists()


def test_resume_of_a_complete_run_does_nothing(tiny_run):
    cfg, out, _, _ = tiny_run
    before = out.stat().st_mtime_ns
    res = runner.run(cfg, out, resume=True)
    assert res.status == "complete" and out.stat().st_mtime_ns == before


def test_extending_duration_equals_the_longer_run(tmp_path):
    cfg = Config.from_dict(tiny(output={"equilibration_frames": False}))
    longer = cfg.replace({"time.duration": 60.0})
    runner.run(cfg, tmp_path / "a.h5")
    runner.run(longer, tmp_path / "a.h5", resume=True)
    runner.run(longer, tmp_path / "b.h5")
    assert_same_datasets(tmp_path / "a.h5", tmp_path / "b.h5")
    with open_trajectory(tmp_path / "a.h5") as tr:
        assert tr.config.time.duration == 60.0 and tr.attrs[S.A_RESUMED]


@pytest.mark.parametrize("duration, warned", [(15.0, True), (20.0, False)])
def test_a_duration_that_is_no_multiple_of_output_every_is_reported(caplog, tmp_path, duration, warned):
    """The end of the run is in no frame when time.duration is no multiple of output_every: said at
    the start, with the time of the last frame, which is the T the trajectory ends at."""
    base = tiny()
    cfg = Config.from_dict({**base, "time": {**base["time"], "equilibrate": 0.0, "duration": duration,
                                             "output_every": 10.0}})
    with caplog.at_level("WARNING", logger="mpfield.runner"):
        runner.run(cfg, tmp_path / "a.h5", handle_signals=False)
    msgs = [r.getMessage() for r in caplog.records if "not a multiple" in r.getMessage()]
    with open_trajectory(tmp_path / "a.h5") as tr:
        assert tr.time[-1] == 10.0 if warned else tr.time[-1] == 20.0
    assert len(msgs) == int(warned)
    if warned:
        assert "time.duration = 15 is not a multiple of time.output_every = 10: the last frame is at t = 10" in msgs[0]


def test_pins_outside_the_run_are_reported(caplog, tmp_path):
    base = tiny()
    t0, t1 = -base["time"]["equilibrate"], base["time"]["duration"]
    pins = [{"cells": [0, 1], "omega": 2.0, "start": t1, "end": t1 + 10.0},       # after the run
            {"cells": [1, 2], "omega": 2.0, "start": t0 - 10.0, "end": t0},       # before it
            {"cells": [2, 3], "omega": 2.0, "start": t0, "end": t0 + 1.0}]        # inside: fine
    cfg = Config.from_dict({**base, "adhesion": {"pins": pins}})
    with caplog.at_level("WARNING", logger="mpfield.runner"):
        runner.run(cfg, tmp_path / "a.h5", handle_signals=False)
    msgs = [r.getMessage() for r in caplog.records if "never active" in r.getMessage()]
    assert len(msgs) == 2
    assert "[0, 1]" in msgs[0] and "[1, 2]" in msgs[1]
    caplog.clear()
    with caplog.at_level("WARNING", logger="mpfield.runner"):     # a complete run: nothing to say again
        runner.run(cfg, tmp_path / "a.h5", resume=True, handle_signals=False)
    assert not [r for r in caplog.records if "never active" in r.getMessage()]


def test_failure_keeps_frames_and_a_checkpoint(tmp_path):
    # the literal squared adhesion with omega = 1 is ill-posed (MODEL §2): it blows up at t ~ 9
    cfg = Config.from_dict(tiny(adhesion={"form": "squared", "mean": 1.0, "sigma": 0.0, "pins": []},
                                time={"equilibrate": 0.0, "duration": 100.0}))
    out = tmp_path / "f.h5"
    with pytest.warns(RuntimeWarning, match="squared"), pytest.raises(SimulationError) as ei:
        runner.run(cfg, out)
    with open_trajectory(out) as tr:
        assert tr.status.startswith("failed: ") and str(ei.value) in tr.status
        assert tr.run_state == "failed" and tr.n_frames >= 1
        n = tr.n_frames
        assert tr.step[-1] <= ei.value.step
    ck = C.latest_checkpoint(out)
    assert int(ck.state["step"]) == ei.value.step - 1 and ck.counts["frames"] == n
    assert not lock_path(out).exists()


# ---- kill / resume ------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    d = tmp_path_factory.mktemp("ref")
    runner.run(Config.from_dict(KILL), d / "ref.h5")
    return d / "ref.h5"


def _wait(p, cond, timeout=180.0):
    t0 = time.monotonic()
    while not cond():
        assert p.poll() is None, f"run ended before the kill point: {p.communicate()}"
        assert time.monotonic() - t0 < timeout, "kill point not reached"
        time.sleep(0.01)


def _kill_points():
    n = int(KILL["time"]["duration"] / KILL["time"]["output_every"]) + 1
    return [("kill9-early", signal.SIGKILL, n // 5, None), ("kill9-late", signal.SIGKILL, 3 * n // 4, None),
            ("kill9-in-checkpoint", signal.SIGKILL, None, "2"), ("sigterm", signal.SIGTERM, n // 2, None),
            ("sigint", signal.SIGINT, n // 3, None)]


@pytest.mark.parametrize("name,sig,at_frame,pause", _kill_points(), ids=[k[0] for k in _kill_points()])
def test_kill_and_resume_is_bitwise(reference, tmp_path, name, sig, at_frame, pause):
    cfg_path = write_toml(tmp_path / "kill.toml", KILL)
    out = tmp_path / "kill.h5"
    env = {"NUMBA_NUM_THREADS": "1"}
    if pause:
        env[C.PAUSE_ENV] = pause
    p = popen("run", cfg_path, "--quiet", env=env)
    ckpt, tmp = C.checkpoint_path(out), C.temp_path(out)
    if pause:   # first checkpoint complete, the next one caught while its temp file is open
        _wait(p, lambda: ckpt.exists())
        _wait(p, lambda: tmp.exists())
    else:
        _wait(p, lambda: ckpt.exists() and frames_written(out) >= at_frame)
    os.kill(p.pid, sig)
    _, err = p.communicate(timeout=120)
    assert p.returncode == {signal.SIGKILL: -9, signal.SIGTERM: 143, signal.SIGINT: 130}[sig], err
    if sig != signal.SIGKILL:
        assert "--resume" in err.splitlines()[-1]
        ck = C.read_checkpoint(ckpt)
        assert ck.counts["frames"] == frames_written(out)         # the checkpoint is of the last state
    # the interrupted file opens with h5py and holds a prefix of the uninterrupted run (its box
    # axes those of the frames it holds: the reference's later, larger boxes pad with zeros)
    part, ref = datasets(out), datasets(reference)
    n = len(part["time"])
    assert 0 < n < len(ref["time"])
    np.testing.assert_array_equal(part["com"], ref["com"][:n])
    k, _, X, Y = part["fields/phi"].shape
    np.testing.assert_array_equal(part["fields/phi"], ref["fields/phi"][:k, :, :X, :Y])
    assert not ref["fields/phi"][:k, :, X:].any() and not ref["fields/phi"][:k, :, :, Y:].any()
    np.testing.assert_array_equal(part["fields/shape"], ref["fields/shape"][:k])
    # the resumed stretch holds a resize: a field frame after the checkpoint has other box shapes
    ck = C.latest_checkpoint(out)
    later = ref["fields/frame"][ref["step"][ref["fields/frame"]] > int(ck.state["step"])]
    assert any(not np.array_equal(ref["fields/shape"][list(ref["fields/frame"]).index(f)], ck.state["shape"])
               for f in later), "no resize after the checkpoint"
    info = subprocess.run(mpfield_cmd("info", out), capture_output=True, text=True)
    assert info.returncode == 0 and "state:       interrupted" in info.stdout
    r = subprocess.run(mpfield_cmd("run", cfg_path, "--resume", "--quiet"), capture_output=True, text=True,
                       env={**os.environ, "NUMBA_NUM_THREADS": "1"})
    assert r.returncode == 0, r.stderr
    assert_same_datasets(out, reference)
    with open_trajectory(out) as tr:
        assert tr.run_state == "complete"
    assert not tmp.exists() or pause   # a temp file of the killed write may remain; it is ignored


# ---- adaptive boxes: frames, resume across a resize ---------------------------------------------


def test_auto_frames_hold_the_engine_boxes(auto_run):
    """Every field frame of a run whose boxes resize holds the engine's boxes: the same shapes and
    origins, the windows as float32, and the same fields on the lattice as Simulation.fields()."""
    from mpfield import Simulation
    cfg, out = auto_run
    sim = Simulation(cfg)
    seen = set()
    with open_trajectory(out) as tr:
        assert tr.box_size == "auto" and len(tr.field_frames) == tr.n_frames == 21
        for k in tr.field_frames:
            sim.advance(int(tr.step[k]) - sim.step_index)
            shape = sim.box_shapes()
            seen.add(tuple(map(tuple, shape)))
            phi, origin, stored = tr.box_fields(k)
            np.testing.assert_array_equal(stored, shape)
            np.testing.assert_array_equal(origin, sim.origins())
            mx, my = shape.max(axis=0)
            np.testing.assert_array_equal(phi, sim.boxes()[:, :mx, :my].astype(np.float32))
            np.testing.assert_array_equal(tr.fields(k), sim.fields().astype(np.float32).astype(float))
        assert tr.describe_boxes() == "auto, 36 x 32 sites at frame 20 (the last with fields)"
    assert len(seen) >= 2                                  # the boxes resized during the run
    with h5py.File(out, "r") as f:
        assert f["fields/phi"].shape == (21, 4, 36, 32)      # the largest sides, not the engine's buffer
        assert f.attrs[S.A_BOX] == "auto" and f.attrs[S.A_SCHEMA] == S.SCHEMA_VERSION


def test_resume_across_a_resize_is_bitwise(auto_run, tmp_path):
    """Stopped (SIGINT, checkpoint) at step 30, before the boxes grow at step 56, and resumed: the
    file equals the uninterrupted run's, dataset by dataset."""
    cfg, ref = auto_run
    out = tmp_path / "a.h5"
    with pytest.raises(runner.RunInterrupted):
        runner.run(cfg, out, on_progress=interrupt_at(25))
    ck = C.latest_checkpoint(out)
    step = int(ck.state["step"])
    assert 0 < step < AUTO_FIRST_RESIZE
    np.testing.assert_array_equal(ck.state["shape"], np.full((4, 2), 32))        # before the resize
    with open_trajectory(ref) as tr:
        assert np.all(tr.box_shapes(-1) == [36, 32])                             # after it
        assert np.all(tr.box_shapes(int(np.searchsorted(tr.step, AUTO_FIRST_RESIZE)) - 1) == 32)
    runner.run(cfg, out, resume=True)
    assert_same_datasets(out, ref)


def test_resume_with_a_resized_buffer_is_bitwise(auto_run, tmp_path):
    """Stopped after the resize (the engine's buffer grown, boxes 36 x 32), resumed: bitwise."""
    cfg, ref = auto_run
    out = tmp_path / "a.h5"
    with pytest.raises(runner.RunInterrupted):
        runner.run(cfg, out, on_progress=interrupt_at(AUTO_FIRST_RESIZE + 20))
    ck = C.latest_checkpoint(out)
    assert np.any(ck.state["shape"] != 32) and ck.state["phi"].shape[1:] != (32, 32)
    runner.run(cfg, out, resume=True)
    assert_same_datasets(out, ref)


def test_resume_with_the_pressure_reading_is_bitwise(tmp_path):
    """model.velocity = "pressure" (MODEL §3) with OU adhesion and resizing boxes: stopped between two
    steps and resumed, the file equals the uninterrupted run's; and `[init] from` takes its fields."""
    cfg = Config.from_dict(auto(model={"J0": 0.05, "velocity": "pressure"}))
    ref = tmp_path / "ref.h5"
    runner.run(cfg, ref)
    out = tmp_path / "a.h5"
    with pytest.raises(runner.RunInterrupted):
        runner.run(cfg, out, on_progress=interrupt_at(AUTO_FIRST_RESIZE + 10))
    assert 0 < int(C.latest_checkpoint(out).state["step"]) < cfg.time.n_total
    runner.run(cfg, out, resume=True)
    assert_same_datasets(out, ref)
    with open_trajectory(ref) as tr:
        assert not np.array_equal(tr.box_shapes(0), tr.box_shapes(-1))      # the boxes resized
    d = auto(model={"J0": 0.05, "velocity": "local"}, init={"from": str(ref)})
    res = runner.run(Config.from_dict(d), tmp_path / "b.h5")
    assert res.status == "complete"
    with open_trajectory(ref) as a, open_trajectory(tmp_path / "b.h5") as b:
        # the new run starts from the pressure run's last fields (stored as float32)
        np.testing.assert_allclose(b.com[0], a.com[-1], atol=1e-4)


# ---- schema 1 ------------------------------------------------------------------------------------
def test_schema_1_file_and_checkpoint_resume(tiny_run, tmp_path):
    """A run of the previous schema (file and checkpoint without shapes) stopped half-way resumes to
    the datasets of an uninterrupted run (the file rebuilt in schema 2); as an [init] from source:
    tests/test_initial_state.py."""
    cfg, ref, _, _ = tiny_run
    out = tmp_path / "old.h5"
    with pytest.raises(runner.RunInterrupted):
        runner.run(cfg, out, on_progress=interrupt_at(100))
    to_schema1(out, tmp_path / "v1.h5")
    (tmp_path / "v1.h5").replace(out)
    checkpoint_to_schema1(C.checkpoint_path(out))
    with open_trajectory(out) as tr:
        assert tr.schema_version == 1
    assert "shape" not in C.latest_checkpoint(out).state
    runner.run(cfg, out, resume=True)
    assert_same_datasets(out, ref)
    with open_trajectory(out) as tr:
        assert tr.schema_version == S.SCHEMA_VERSION


# ---- extrusion (cells.on_collapse = "extrude") ---------------------------------------------------
def _extrude_cfg(**over):
    from trajhelpers import EXTRUDED_OVERRIDES, REPO
    return Config.from_toml(REPO / "configs" / "extrusion_demo.toml", {**EXTRUDED_OVERRIDES, **over})


@pytest.fixture(scope="module")
def extruded(tmp_path_factory):
    from trajhelpers import extruded_trajectory
    return _extrude_cfg(), extruded_trajectory(tmp_path_factory)


def test_an_extrusion_is_in_the_file_and_the_run_goes_on(extruded):
    """The shortened demo: cell 5 is removed at step 1686 (t = 137.2); the run completes; from the
    first frame after the removal the cell is not alive, its centre and area are NaN, its box 0 x 0,
    no pair names it; a frame after the removal is the engine's state (energy of the tissue without
    the cell), replayed bitwise."""
    from mpfield import Simulation
    cfg, out = extruded
    with open_trajectory(out) as tr:
        assert tr.run_state == "complete" and tr.n_frames == 31
        ex = tr.extrusions
        assert len(ex) == 1 and ex.cell.tolist() == [5] and ex.step.tolist() == [1686]
        assert ex.time.tolist() == [137.2] and ex.neighbours_of(0).tolist() == [1, 2, 4, 6, 9, 10]
        assert ex.area[0] < 0.05 * np.pi * 64
        gone = tr.step >= 1686
        alive = tr.alive
        assert alive[~gone].all() and not alive[gone, 5].any() and alive[gone][:, np.arange(16) != 5].all()
        assert np.isnan(tr.com[gone, 5]).all() and np.isnan(tr.area[gone, 5]).all()
        assert np.isfinite(tr.com[:, np.arange(16) != 5]).all()
        k = int(np.flatnonzero(gone)[0])
        for f in range(k, tr.n_frames):
            assert 5 not in tr.neighbours(f)[0]
        assert np.all(tr.box_shapes(k)[5] == 0) and "1 removed cell 0 x 0" in tr.describe_boxes()
        assert "extrusions:  1: t = 137.2 (cell 5)" in tr.describe()
        sim = Simulation(cfg)
        sim.advance(int(tr.step[k]))
        np.testing.assert_array_equal(tr.com[k], sim.centres())
        np.testing.assert_array_equal(tr.area[k], sim.areas())
        np.testing.assert_array_equal(tr.neighbours(k)[0], sim.neighbour_pairs())
        for term in S.ENERGY_TERMS:
            assert tr.energy[term][k] == sim.free_energy()[term]
        assert [e.cell for e in sim.extrusions] == [5]


def test_resume_across_an_extrusion_is_bitwise(extruded, tmp_path, caplog):
    """Stopped (SIGINT, checkpoint) before the removal and again after it, resumed each time: the
    file equals the uninterrupted run's, dataset by dataset; the removal is logged once."""
    cfg, ref = extruded
    out = tmp_path / "a.h5"
    with caplog.at_level("INFO", logger="mpfield.runner"):
        with pytest.raises(runner.RunInterrupted):
            runner.run(cfg, out, on_progress=interrupt_at(1600))
        ck = C.latest_checkpoint(out)
        assert int(ck.state["step"]) < 1686 and ck.counts["extrusions"] == 0
        with pytest.raises(runner.RunInterrupted):
            runner.run(cfg, out, resume=True, on_progress=interrupt_at(1800))
        ck = C.latest_checkpoint(out)
        assert int(ck.state["step"]) > 1686 and ck.counts["extrusions"] == 1
        assert np.all(ck.state["shape"][5] == 0)
        runner.run(cfg, out, resume=True)
    assert_same_datasets(out, ref)
    logged = [r.getMessage() for r in caplog.records if "extruded" in r.getMessage()]
    assert logged == ["step 1686 (t = 137.2): cell 5 extruded (area 0.0492 pi R^2; neighbours [1, 2, 4, 6, 9, 10]); "
                      "15 cells left"]


def test_each_removal_logs_the_cells_left_after_it(caplog):
    """Two removals in one chunk of steps: the log lines count 15, then 14 (the engine's count after the
    chunk is 14), and both go to the file in order."""
    from mpfield.engine.state import Extrusion

    class Writer:
        def __init__(self):
            self.cells = []

        def write_extrusion(self, step, t, cell, area, neighbours):
            self.cells.append(cell)

    events = [Extrusion(step=10, t=0.5, cell=3, area=2.0, area_ratio=0.01, neighbours=(1, 2)),
              Extrusion(step=10, t=0.5, cell=7, area=3.0, area_ratio=0.015, neighbours=(6,))]
    w = Writer()
    with caplog.at_level("INFO", logger="mpfield.runner"):
        runner.write_extrusions(w, events, 14)
    assert w.cells == [3, 7]
    logged = [r.getMessage() for r in caplog.records if "extruded" in r.getMessage()]
    assert [m.rsplit("; ", 1)[1] for m in logged] == ["15 cells left", "14 cells left"]


def test_kill9_after_an_extrusion_resumes_bitwise(extruded, tmp_path):
    """mpfield run killed (SIGKILL) once the removal is in the file, with checkpoints every 0.3 s: the
    resumed file drops what the checkpoint does not count (the event too, if it came after) and
    equals the uninterrupted run's."""
    cfg, ref = extruded
    cfg_path = tmp_path / "x.toml"
    cfg_path.write_text(cfg.replace({"output.checkpoint_seconds": 0.3}).to_toml())
    out = tmp_path / "x.h5"

    def extruded_in_file():
        try:
            with open_trajectory(out) as tr:
                return len(tr.extrusions) > 0
        except Exception:
            return False
    p = popen("run", cfg_path, "--quiet", env={"NUMBA_NUM_THREADS": "1"})
    _wait(p, lambda: C.checkpoint_path(out).exists() and extruded_in_file())
    os.kill(p.pid, signal.SIGKILL)
    p.communicate(timeout=120)
    assert frames_written(out) < 31
    r = subprocess.run(mpfield_cmd("run", cfg_path, "--resume", "--quiet"), capture_output=True, text=True,
                       env={**os.environ, "NUMBA_NUM_THREADS": "1"})
    assert r.returncode == 0, r.stderr
    assert_same_datasets(out, ref)


def test_a_fixed_box_that_cannot_hold_a_relaxed_cell_is_refused_before_the_run(tmp_path):
    """box.size = 24 passed validation (2R + 4 lam) but every run stopped at its first steps on the leak
    check (the relaxed disc of R = 8 has phi = 0.047 on a 24-box border); a new run is refused, naming
    the smallest size that holds it, and nothing is written."""
    from mpfield.runner import check_fixed_box
    out = tmp_path / "b.h5"
    cfg = Config.from_dict(tiny(box={"size": 24}))
    with pytest.raises(ConfigError, match=r"box.size = 24 is too small for cells of radius R = 8 .* phi = 0.047 > "
                                          r"box.leak = 0.001 .* use box.size >= 32, or box.size = 'auto'"):
        runner.run(cfg, out, handle_signals=False)
    assert not out.exists()
    check_fixed_box(Config.from_dict(tiny(box={"size": 32})))
    check_fixed_box(Config.from_dict(tiny(box={"size": 24, "leak": 0.05})))      # a looser leak holds it
