"""Issue 25, the commands: one-line errors, honest messages and progress, the thread default, the
config template and where a shipped config writes its output. Runs are the tiny 4 x 4 tissue of
tests/runhelpers.py, shortened; interrupts are simulated (runner.run replaced), not sent."""

from __future__ import annotations

import datetime
import os
import signal
from pathlib import Path

import h5py
import pytest

from mpfield import Config, machine, runner
from mpfield.cli._common import SHIPPED_CONFIGS, output_path
from mpfield.cli.run import progress_text
from mpfield.config import reference_table, template_toml
from mpfield.io import schema as S
from mpfield.io.lock import lock_path
from mpfield.io.trajectory import open_trajectory
from runhelpers import SWEEP_BASE, tiny, write_toml
from trajhelpers import invoke, write_synthetic

SHORT = {"time": {"substeps": 5, "equilibrate": 0.0, "duration": 4.0, "output_every": 2.0},
         "adhesion": {"sigma": 0.5, "tau": 50.0, "pins": []}, "output": {"fields_every": 0}}


def one_line(r, code, *needles):
    lines = [ln for ln in r.stderr.strip().splitlines() if ln]
    assert r.exit_code == code and len(lines) == 1, r.output
    for n in needles:
        assert n in lines[0], lines[0]


def test_neighbours_of_a_missing_extrusion_names_the_range(tmp_path):
    p = write_synthetic(tmp_path / "r.h5", n_frames=2)
    with open_trajectory(p) as tr:
        with pytest.raises(IndexError, match="extrusion 0 does not exist: this run has 0 extrusions"):
            tr.extrusions.neighbours_of(0)
    q = write_synthetic(tmp_path / "x.h5", n_frames=6, removed={5: 3})
    with open_trajectory(q) as tr:
        assert sorted(tr.extrusions.neighbours_of(0).tolist()) == sorted(tr.extrusions.neighbours_of(-1).tolist())
        with pytest.raises(IndexError, match=r"this run has 1 extrusion \(0 .. 0\)"):
            tr.extrusions.neighbours_of(1)


def test_info_on_a_live_file_gives_t_of_T_percent_rate_and_eta(tmp_path):
    # synthetic: duration 50, 5 substeps -> 250 steps; 3 frames -> t = 20 at step 100 (40 %)
    p = write_synthetic(tmp_path / "live.h5", n_frames=3, status="running")
    written = 1_800_000_000.0
    with h5py.File(p, "r+") as f:        # started 10 s before its last write: 10 steps/s
        f.attrs[S.A_CREATED] = datetime.datetime.fromtimestamp(written - 10, datetime.timezone.utc).isoformat()
    os.utime(p, (written, written))
    with open_trajectory(p) as tr:
        text = progress_text(tr, now=written + 3)
    # no process holds it (interrupted): no ETA, what a resume would still take
    assert text.startswith("t = 20 of 50 (40 % of the 250 steps), 10.0 steps/s since the start, "
                           "15 s left at that rate once resumed"), text
    assert "(last frame written 3 s ago)" in text
    lock_path(p).write_text(f"{os.getpid()} {os.uname().nodename}\n")
    with open_trajectory(p) as tr:
        text = progress_text(tr, now=written + 3)
    assert text.startswith("t = 20 of 50 (40 % of the 250 steps), 10.0 steps/s since the start, ETA 15 s"), text
    r = invoke("info", p)
    assert r.exit_code == 0 and "state:       running" in r.stdout
    assert "progress:    t = 20 of 50 (40 % of the 250 steps)" in r.stdout
    done = write_synthetic(tmp_path / "done.h5", n_frames=3)
    assert "progress:" not in invoke("info", done).stdout


def test_info_on_a_resumed_live_file_gives_the_rate_since_the_resume(tmp_path):
    # resumed 10 s before the last write at step 50; the last frame is at step 100: 5 steps/s
    p = write_synthetic(tmp_path / "live.h5", n_frames=3, status="running")
    written = 1_800_000_000.0
    iso = lambda t: datetime.datetime.fromtimestamp(t, datetime.timezone.utc).isoformat()   # noqa: E731
    with h5py.File(p, "r+") as f:
        f.attrs[S.A_CREATED] = iso(written - 100)
        f.attrs[S.A_RESUMED] = iso(written - 50) + "\n" + iso(written - 10)
        f.attrs[S.A_RESUMED_STEPS] = "20\n50"
    os.utime(p, (written, written))
    with open_trajectory(p) as tr:
        text = progress_text(tr, now=written + 3)
    assert text.startswith("t = 20 of 50 (40 % of the 250 steps), resumed 13 s ago, 5.0 steps/s since, "
                           "30 s left at that rate once resumed"), text
    lock_path(p).write_text(f"{os.getpid()} {os.uname().nodename}\n")
    with open_trajectory(p) as tr:
        assert "5.0 steps/s since, ETA 30 s" in progress_text(tr, now=written + 3)
    lock_path(p).unlink()
    with h5py.File(p, "r+") as f:            # resumed once more by a version that did not record the step
        f.attrs[S.A_RESUMED] = f.attrs[S.A_RESUMED] + "\n" + iso(written - 5)
    with open_trajectory(p) as tr:
        assert "(no rate: the step it resumed at is not recorded)" in progress_text(tr, now=written + 3)


def test_a_resume_records_the_step_it_starts_from(tmp_path):
    out = tmp_path / "r.h5"
    cfg = Config.from_dict(tiny(**SHORT))
    runner.run(cfg, out, handle_signals=False)
    longer = cfg.replace({"time.duration": 2 * cfg.time.duration})
    runner.run(longer, out, resume=True, handle_signals=False)
    with open_trajectory(out) as tr:
        assert len(str(tr.attrs[S.A_RESUMED]).splitlines()) == 1
        assert str(tr.attrs[S.A_RESUMED_STEPS]) == str(cfg.time.n_total)


def test_a_resume_after_unrecorded_resumes_keeps_one_step_line_per_resume(tmp_path):
    """A file resumed by a version that recorded no step: the next resume pads the step list with "?"
    so that its last line is this resume's step, and info gives the rate since it."""
    out = tmp_path / "r.h5"
    cfg = Config.from_dict(tiny(**SHORT))
    runner.run(cfg, out, handle_signals=False)
    with h5py.File(out, "r+") as f:          # as a resume by a version before resumed_steps left it
        f.attrs[S.A_RESUMED] = "2026-12-19T10:00:00+00:00"
        del f.attrs[S.A_RESUMED_STEPS]
    longer = cfg.replace({"time.duration": 2 * cfg.time.duration})
    runner.run(longer, out, resume=True, handle_signals=False)
    with open_trajectory(out) as tr:
        assert len(str(tr.attrs[S.A_RESUMED]).splitlines()) == 2
        assert str(tr.attrs[S.A_RESUMED_STEPS]) == f"?\n{cfg.time.n_total}"
        assert "no rate" not in progress_text(tr)


def test_resuming_a_complete_run_says_so(tmp_path):
    cfg = write_toml(tmp_path / "c.toml", tiny(**SHORT))
    assert invoke("run", cfg, "--quiet").exit_code == 0
    r = invoke("run", cfg, "--resume", "--quiet")
    assert r.exit_code == 0
    assert "is already complete (3 frames" in r.stderr and "nothing to do" in r.stderr
    assert "nan" not in r.stderr and "0 steps in" not in r.stderr     # before: "0 steps in 0.0 s (nan steps/s)"


def test_sigint_hint_gives_the_real_command(tmp_path, monkeypatch):
    cfg = write_toml(tmp_path / "c.toml", tiny(**SHORT))

    def interrupted(cfg_, out, **kw):
        raise runner.RunInterrupted(signal.SIGINT, Path(out))
    monkeypatch.setattr(runner, "run", interrupted)
    out = tmp_path / "o.h5"
    r = invoke("run", cfg, "--set", "adhesion.sigma=0.3", "--set", "run.seed=2", "-o", out)
    one_line(r, 130, f"continue with: mpfield run {cfg} --set adhesion.sigma=0.3 --set run.seed=2 "
                     f"-o {out} --resume")
    assert "CONFIG" not in r.stderr


def test_a_failed_health_check_is_printed_once(tmp_path, monkeypatch):
    from mpfield.errors import SimulationError
    from mpfield.engine.simulation import Simulation
    cfg = write_toml(tmp_path / "c.toml", tiny(**SHORT))

    def collapse(self, n):
        raise SimulationError("step 3 (t = 0.6): cell 2 area collapsed", step=3, t=0.6, cell=2, cause="area")
    monkeypatch.setattr(Simulation, "advance", collapse)
    r = invoke("run", cfg, "--quiet")
    assert r.exit_code == 1
    assert sum("area collapsed" in ln for ln in r.stderr.splitlines()) == 1, r.stderr   # before: twice


def test_run_takes_the_default_threads_for_that_run_only(tmp_path, monkeypatch):
    import numba
    before = numba.get_num_threads()
    seen = []
    monkeypatch.setattr(machine, "default_threads", lambda: 1)
    cfg = Config.from_dict(tiny(**SHORT))
    runner.run(cfg, tmp_path / "a.h5", handle_signals=False,
               on_progress=lambda p: seen.append(numba.get_num_threads()))
    assert set(seen) == {1} and numba.get_num_threads() == before


def test_sweep_plan_refuses_set_of_a_swept_key(tmp_path):
    spec = tmp_path / "s.toml"
    spec.write_text(SWEEP_BASE + '\n[sweep]\n"adhesion.sigma" = [0.5, 1.5]\nseeds = [0]\n')
    d = tmp_path / "d"
    r = invoke("sweep", "plan", spec, "-d", d, "--set", "adhesion.sigma=0.3")
    one_line(r, 2, "adhesion.sigma is swept by", "0.5, 1.5")
    r = invoke("sweep", "plan", spec, "-d", d, "--set", "run.seed=3")
    one_line(r, 2, "[sweep] seeds")
    assert not d.exists()
    assert invoke("sweep", "plan", spec, "-d", d, "--set", "adhesion.tau=20").exit_code == 0


def test_sweep_progress_bar_writes_no_carriage_returns_into_a_log(tmp_path, monkeypatch):
    import mpfield.cli.sweep as cs
    from mpfield.sweep.execute import Outcome
    spec = tmp_path / "s.toml"
    spec.write_text(SWEEP_BASE + '\n[sweep]\n"adhesion.sigma" = [0.5, 1.5]\nseeds = [0]\n')
    d = tmp_path / "d"
    assert invoke("sweep", "plan", spec, "-d", d).exit_code == 0

    class Report:
        not_done = []

        def summary(self):
            return "2 complete"

        def count(self, status):
            return 0

    def fake_run(directory, on_finished=None, **kw):
        import inspect
        fields = inspect.signature(Outcome).parameters
        for row in cs.select(directory, {}):
            on_finished(Outcome(**{k: (row.id if k == "id" else "complete" if k == "status" else "")
                                   for k in fields if fields[k].default is inspect.Parameter.empty}))
        return Report()
    monkeypatch.setattr(cs, "run", fake_run)
    r = invoke("sweep", "run", d)                         # CliRunner: stderr is not a terminal
    assert r.exit_code == 0, r.output
    assert "\r" not in r.stderr and "2 complete" in r.stderr


def test_config_template_is_commented_and_loads_to_the_defaults(tmp_path):
    r = invoke("config", "template")
    assert r.exit_code == 0
    text = r.stdout
    assert Config.from_toml_text(text, source="template").to_toml() == Config.from_dict({}).to_toml()
    for name, default, unit, doc in reference_table():
        key = name.split(".")[-1]
        assert name == "adhesion.pins" or f"# {doc}" in text, name
        if default is not None and "pins" not in name:
            assert any(ln.startswith(f"{key} = ") for ln in text.splitlines()), name
    assert text == template_toml()
    out = tmp_path / "my.toml"
    assert invoke("config", "template", "-o", out).exit_code == 0 and out.read_text() == text
    one_line(invoke("config", "template", "-o", out), 2, "exists", "--force")


def test_a_shipped_config_writes_into_the_current_directory(tmp_path):
    cfg = Config.from_toml(SHIPPED_CONFIGS / "quickstart.toml")
    out = output_path(cfg, SHIPPED_CONFIGS / "quickstart.toml", None)
    assert out == Path("quickstart.h5") and not out.is_absolute()           # before: configs/quickstart.h5
    mine = write_toml(tmp_path / "mine.toml", tiny(**SHORT))
    assert output_path(Config.from_toml(mine), mine, None) == tmp_path / "mine.h5"   # beside a user's config


def test_model_doc_is_self_contained():
    """docs/model.md is the specification users get: no pointer to a file they never see, and every
    "MODEL §n" the code and docs cite is a numbered section of it."""
    text = (Path(__file__).resolve().parents[2] / "docs" / "model.md").read_text()
    assert "shared project folder" not in text and "../shared" not in text and "MODEL.md" not in text
    for n in range(1, 8):
        assert f"\n## {n}. " in text and f"(MODEL §{n})" in text, n
    for needle in ("Hexatic order", "Hexagonal lattice", "x-major", "5-point Laplacian", "white in time"):
        assert needle in text, needle


def test_a_config_of_any_clone_writes_into_the_current_directory(tmp_path, monkeypatch):
    """After `pip install .` the package runs from site-packages, so the clone is recognised by its
    layout (configs/ beside pyproject.toml and mpfield/), not by the package's own path; a config
    elsewhere still writes beside itself."""
    clone = tmp_path / "clone"
    (clone / "configs").mkdir(parents=True)
    (clone / "mpfield").mkdir()
    (clone / "mpfield" / "__init__.py").write_text("")
    (clone / "pyproject.toml").write_text("[project]\nname = 'mpfield'\n")
    cfg_path = clone / "configs" / "quickstart.toml"
    cfg_path.write_text((SHIPPED_CONFIGS / "quickstart.toml").read_text())
    cfg = Config.from_toml(cfg_path)
    assert output_path(cfg, cfg_path, None) == Path("quickstart.h5")
    other = tmp_path / "mine" / "q.toml"
    other.parent.mkdir()
    other.write_text(cfg_path.read_text())
    assert output_path(cfg, other, None) == other.parent / "q.h5"
