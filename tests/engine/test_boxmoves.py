"""The box-move kernels (mpfield/engine/kernels/boxmoves.py) on hand-made boxes; the rules they
follow in a running tissue are tested in test_adaptive_boxes.py and test_boxes.py."""

import numpy as np
import pytest

from mpfield.engine.kernels import N_DIAG, BoxLimits, BoxThresholds, boxmoves


def test_a_box_at_its_largest_size_moves_towards_the_side_that_must_grow():
    """adapt_plan at box.max: the -x border holds more than box.grow and the box cannot grow, the +x
    side's step outer rows hold at most box.grow -> the box moves by step towards -x (dropping them);
    with more than box.grow there it cannot move, and the leak check judges the -x border."""
    step, smax = 4, 24
    phi = np.zeros((1, 24, 20))
    phi[0, 4:20, 4:16] = 0.5
    phi[0, 0, 5:15] = 5e-4                         # -x border above grow (2e-4)
    shape = np.array([[24, 20]], np.int64)
    limits = BoxLimits(min_side=16, max_x=smax, max_y=40, step=step)
    thresholds = BoxThresholds(grow=2e-4, shrink=2e-5)
    diag, plan = np.zeros((1, N_DIAG)), np.zeros((1, 4), np.int64)
    boxmoves.adapt_plan(phi, shape, limits, thresholds, diag, plan, False)
    assert plan[0, 0] == step and plan[0, 1] == -step     # moved towards -x, size kept
    phi[0, 22, 5:15] = 1e-3                        # now the +x side holds more than grow: no move
    boxmoves.adapt_plan(phi, shape, limits, thresholds, diag, plan, False)
    assert plan[0, 0] == 0 and plan[0, 1] == 0
    assert diag[0, 4] == pytest.approx(5e-4)       # D_EDGE: the -x border, judged by the leak check
