"""kill -9 at 20 random points of a run with box resizes and an extrusion, each resumed: bitwise equal
to the uninterrupted run every time (issue 27). Slow: about 20 x 2 short runs of the extrusion demo."""

from __future__ import annotations

import os
import signal
import subprocess
import time

import numpy as np
import pytest

from mpfield import runner
from mpfield.config import Config
from mpfield.io import checkpoint as C

from runhelpers import assert_same_datasets, datasets, frames_written, mpfield_cmd, popen
from trajhelpers import EXTRUDED_OVERRIDES, REPO

N_KILLS = 20
OVERRIDES = {**EXTRUDED_OVERRIDES, "output.checkpoint_seconds": 0.3}   # checkpoints between the kills


@pytest.fixture(scope="module")
def demo(tmp_path_factory):
    d = tmp_path_factory.mktemp("kill_random")
    cfg = Config.from_toml(REPO / "configs" / "extrusion_demo.toml", OVERRIDES)
    cfg_path = d / "demo.toml"
    cfg_path.write_text(cfg.to_toml())
    ref = d / "ref.h5"
    runner.run(cfg, ref, handle_signals=False)
    return cfg_path, ref


@pytest.mark.slow
def test_kill9_at_20_random_points_then_resume_is_bitwise(demo, tmp_path):
    cfg_path, ref = demo
    r = datasets(ref)
    assert len(r["events/extrusions/cell"]) == 1                     # the run has an extrusion ...
    assert len({tuple(s.ravel()) for s in r["fields/shape"]}) > 2     # ... and box resizes
    n = len(r["time"])
    rng = np.random.default_rng(27)
    points = sorted(zip(rng.integers(1, n - 1, N_KILLS).tolist(), rng.uniform(0, 0.2, N_KILLS).tolist()))
    env = {"NUMBA_NUM_THREADS": "1"}
    for trial, (frame, delay) in enumerate(points):
        out = tmp_path / f"kill{trial}.h5"
        p = popen("run", cfg_path, "-o", out, "--quiet", env=env)
        t0 = time.monotonic()
        while not (C.checkpoint_path(out).exists() and frames_written(out) >= frame):
            assert p.poll() is None, f"trial {trial}: run ended before frame {frame}: {p.communicate()}"
            assert time.monotonic() - t0 < 300, f"trial {trial}: frame {frame} not reached"
            time.sleep(0.005)
        time.sleep(delay)                                            # somewhere between two frames
        os.kill(p.pid, signal.SIGKILL)
        p.communicate(timeout=60)
        if p.returncode == 0:                                        # finished inside the delay
            continue
        assert p.returncode == -signal.SIGKILL
        res = subprocess.run(mpfield_cmd("run", cfg_path, "-o", out, "--resume", "--quiet"),
                             capture_output=True, text=True, env={**os.environ, **env}, timeout=300)
        assert res.returncode == 0, f"trial {trial} (frame {frame} + {delay:.3f} s): {res.stderr}"
        assert_same_datasets(out, ref)
        for f in (out, C.checkpoint_path(out), C.previous_path(out)):
            f.unlink(missing_ok=True)
