"""Overhead of output and checkpointing relative to the bare engine (issue 3), paper system.

The paper system (10 x 10 cells in 150 x 130, box 40, dt = 0.2, OU sigma = 1.1, tau = 1e3) at the
default output settings: a frame every output_every = 1000 time units (5000 steps), fields every 10th
frame, a checkpoint every 300 s of wall time. A full run takes an hour, so the costs are measured
separately on a relaxed tissue and combined:

  per-step loop overhead  (runner.run's loop minus Simulation.advance, same number of steps)
  per frame               (capture + write, with and without fields)
  per checkpoint          (atomic write incl. fsync)

    overhead = loop/step_time + (frame + field_frame/fields_every) / (steps_per_frame step_time)
               + checkpoint / checkpoint_seconds

    python benchmarks/bench_output.py [--steps 300] [--relax 200]
"""

from __future__ import annotations

import argparse
import json
import statistics
import tempfile
import time
from pathlib import Path


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--steps", type=int, default=300, help="steps per timing (bare engine and loop)")
    ap.add_argument("--relax", type=float, default=200.0)
    ap.add_argument("--repeats", type=int, default=3)
    args = ap.parse_args()

    from mpfield import Config, Simulation, runner
    from mpfield.engine.adhesion import PinSchedule
    from mpfield.io.checkpoint import write_checkpoint
    from mpfield.io.writer import TrajectoryWriter

    paper = Config.from_dict({"adhesion": {"sigma": 1.1, "tau": 1000.0}})
    sim = Simulation(paper)
    sim.advance(int(args.relax * paper.time.substeps))
    state = sim.state()
    n = args.steps
    tmp = Path(tempfile.mkdtemp())

    # bare engine
    bare = []
    for _ in range(args.repeats):
        s = Simulation.from_state(paper, state)
        t0 = time.perf_counter()
        s.advance(n)
        bare.append((time.perf_counter() - t0) / n)
    step = statistics.median(bare)

    # the run loop over n steps with no frame and no checkpoint in between: a config whose clock
    # starts at the relaxed state, one frame at each end, checkpoints far apart
    loop_cfg = paper.replace({"time.equilibrate": n * paper.dt, "time.duration": 1000.0,
                              "output.checkpoint_seconds": 1e9})
    loops = []
    for r in range(args.repeats):
        st = dict(state, step=0)
        s = Simulation.from_state(loop_cfg, st)
        out = tmp / f"loop{r}.h5"
        w = TrajectoryWriter.create(out, n_cells=paper.n_cells, box=paper.box.size, equilibration=False,
                                    attrs=runner._root_attrs(loop_cfg, loop_cfg.to_toml(), "bench", {}))
        # time the loop body exactly as runner._loop runs it between frames
        events, ticks = [], []
        t0 = time.perf_counter()
        for _ in range(n):
            before = s.state()
            s.advance(1)
            ticks.append(runner.Progress(s.step_index, 0, n, n, s.t, 0.0, 1.0, 0.0))
            time.monotonic()
        loops.append((time.perf_counter() - t0) / n)
        w.close()
    loop = statistics.median(loops) - step

    # frames
    pins = PinSchedule.from_config((), paper.time.equilibrate, paper.time.substeps)
    w = TrajectoryWriter.create(tmp / "frames.h5", n_cells=paper.n_cells, box=paper.box.size, equilibration=False,
                                attrs=runner._root_attrs(paper, paper.to_toml(), "bench", {}))
    s = Simulation.from_state(paper, state)
    s.advance(1)
    fr, ff = [], []
    for k in range(10):
        t0 = time.perf_counter()
        w.write_frame(runner.capture(s, pins, False))
        fr.append(time.perf_counter() - t0)
        t0 = time.perf_counter()
        w.write_frame(runner.capture(s, pins, True))
        ff.append(time.perf_counter() - t0)
    w.close()
    frame, field_frame = statistics.median(fr), statistics.median(ff)

    ck = []
    for k in range(5):
        t0 = time.perf_counter()
        write_checkpoint(tmp / "ck.h5", s.state(), counts={"frames": k}, config_text=paper.to_toml(),
                         attrs=runner.stack_attrs())
        ck.append(time.perf_counter() - t0)
    ckpt = statistics.median(ck)

    spf = paper.time.steps(paper.time.output_every)
    fe = paper.output.fields_every
    parts = {"loop": loop / step,
             "frames": (frame + (field_frame - frame) / fe) / (spf * step),
             "checkpoints": ckpt / paper.output.checkpoint_seconds}
    res = {"step_s": step, "loop_overhead_per_step_s": loop, "frame_s": frame, "field_frame_s": field_frame,
           "checkpoint_s": ckpt, "steps_per_frame": spf, "fields_every": fe,
           "checkpoint_seconds": paper.output.checkpoint_seconds,
           "overhead_percent": {k: 100 * v for k, v in parts.items()},
           "total_overhead_percent": 100 * sum(parts.values())}
    print(json.dumps(res, indent=2))


if __name__ == "__main__":
    main()
