"""The 4 x 4 tissue at the paper's density with the default (adaptive) boxes: the fluid runs to its end
and the solid/fluid contrast holds (issue 15, "What it must show").

With fixed 40-site boxes the fluid run (sigma = 1.1, tau = 1e3, from the hexagonal start) stopped at
t = 776 ("the cell outgrew its 40 x 40 box"). Measured with adaptive boxes on an AMD EPYC (commit
5d9f0f0): fluid MSD(3000) = 7.7 sites^2, final <dN_i> = 4.25, beta = 1.01; solid (sigma = 0.1) MSD =
0.041, <dN_i> = 0, |psi6| = 0.997. About 20 s per run on one core, so both are ``slow``.
"""

from __future__ import annotations

import pytest

pytestmark = [pytest.mark.physics, pytest.mark.slow]

TISSUE = {"domain": {"Lx": 60, "Ly": 52}, "cells": {"nx": 4, "ny": 4},
          "adhesion": {"sigma": 1.1, "tau": 1000.0},
          "time": {"equilibrate": 200.0, "duration": 3000.0, "output_every": 10.0},
          "output": {"fields_every": 0}}


def _run(tmp_path, sigma):
    from mpfield import Config, open_trajectory, runner
    from mpfield.analysis import summarise
    cfg = Config.from_dict(TISSUE).replace({"adhesion.sigma": sigma})
    assert cfg.box.auto
    out = tmp_path / f"s{sigma}.h5"
    runner.run(cfg, out, handle_signals=False)      # raises SimulationError on any stop (box included)
    with open_trajectory(out) as tr:
        return summarise(tr)


def test_default_boxes_run_the_fluid_4x4_for_3000_and_keep_the_solid_fluid_contrast(tmp_path):
    fluid = _run(tmp_path, 1.1)
    solid = _run(tmp_path, 0.1)
    assert fluid["complete"] and solid["complete"] and fluid["T"] == 3000.0
    assert solid["final_mean_dN"] == 0.0                      # no neighbour change in the solid
    assert fluid["final_mean_dN"] > 0.0                       # neighbour changes in the fluid
    assert fluid["final_msd"] >= 10.0 * solid["final_msd"]    # an MSD at least ten times the solid's
