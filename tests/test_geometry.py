"""mpfield.geometry: the initial disc, the adhesion halo and the grid of box sides, defined once and
used by the config's checks and the engine's initial tissue."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from mpfield import Config, geometry
from mpfield.engine import initial

PKG = Path(geometry.__file__).parent


@pytest.mark.parametrize("r0, lam", [(4.0, 2.0), (8.0, 1.5)])
def test_the_disc_profile_is_half_one_minus_tanh(r0, lam):
    r = np.linspace(0.0, r0 + 10 * lam, 37)
    for x in r:
        assert geometry.disc_profile(x, r0, lam) == 0.5 * (1.0 - math.tanh((x - r0) / lam))
    np.testing.assert_array_equal(geometry.disc_profile_array(r, r0, lam), 0.5 * (1.0 - np.tanh((r - r0) / lam)))
    # the same values to rounding (1 - tanh cancels: not bitwise, hence the two functions)
    np.testing.assert_allclose(geometry.disc_profile_array(r, r0, lam),
                               [geometry.disc_profile(x, r0, lam) for x in r], rtol=0, atol=1e-15)
    assert geometry.disc_profile(r0, r0, lam) == 0.5
    assert geometry.disc_profile(0.0, r0, lam) > 0.98 and geometry.disc_profile(r0 + 10 * lam, r0, lam) < 1e-8


def test_the_radius_at_a_value_inverts_the_profile_and_sizes_the_box():
    r0, lam = 4.0, 2.0
    for phi in (2e-5, 1e-3, 0.5, 0.9):
        assert geometry.disc_profile(geometry.disc_radius_at(phi, r0, lam), r0, lam) == pytest.approx(phi, rel=1e-9)
    r = geometry.disc_radius_at(2e-5, r0, lam)
    side = geometry.disc_box_side(r0, lam, 2e-5)
    assert side % 2 == 0 and side / 2 - 1 >= r > side / 2 - 2


def test_the_disc_area_is_the_integral_of_phi_squared():
    assert geometry.disc_area(4.0, 2.0) / (math.pi * 64) == pytest.approx(0.17527, abs=1e-5)
    phi = initial.disc_boxes(np.array([[20.3, 20.7]]), 40, 4.0, 2.0)[0][0]
    assert geometry.disc_area(4.0, 2.0) == pytest.approx(float((phi ** 2).sum()), abs=1e-5 * math.pi * 64)


def test_the_halo_is_2n_plus_1():
    assert [geometry.halo_width(n) for n in (0, 1, 4)] == [1, 3, 9]
    cfg = Config.from_dict({"model": {"lam": 4.0}, "cells": {"R": 16.0}, "box": {"size": 48},
                            "domain": {"Lx": 300, "Ly": 260}})
    assert cfg.halo == geometry.halo_width(cfg.adhesion.n_smooth) == 9


def test_the_box_grid():
    assert geometry.largest_box_side(60, 3) == 59 and geometry.largest_box_side(20, 12) == 16   # period, halo
    assert [geometry.grid_floor(t, 16, 4) for t in (15, 16, 19, 20, 54)] == [15, 16, 16, 20, 52]
    assert [geometry.grid_ceil(n, 16, 4) for n in (2, 16, 16.5, 20, 21)] == [16, 16, 20, 20, 24]
    cfg = Config.from_dict({"domain": {"Lx": 60, "Ly": 52}, "cells": {"nx": 4, "ny": 4}})
    assert cfg.box_limits == (56, 48)
    assert cfg.initial_box_side == geometry.grid_ceil(geometry.disc_box_side(4.0, 2.0, cfg.box.shrink), 16, 4)


def test_the_config_and_the_engine_take_the_disc_and_the_halo_from_here():
    """No second copy of the formulas: the disc's tanh and the halo's 2n + 1 live only in geometry."""
    for name in ("config.py", "engine/initial.py"):
        text = (PKG / name).read_text()
        assert "tanh(" not in text and "n_smooth + 1" not in text, name
    from mpfield import config
    assert config.disc_profile is geometry.disc_profile and config.halo_width is geometry.halo_width
    assert initial.disc_profile_array is geometry.disc_profile_array
    centres = np.array([[10.0, 12.5], [30.25, 7.0]])
    phi, origin = initial.disc_boxes(centres, 24, 4.0, 2.0)
    a = np.arange(24, dtype=float)
    for i, (cx, cy) in enumerate(centres):
        dx, dy = origin[i, 0] + a - cx, origin[i, 1] + a - cy
        r = np.sqrt(dx[:, None] ** 2 + dy[None, :] ** 2)
        np.testing.assert_array_equal(phi[i], geometry.disc_profile_array(r, 4.0, 2.0))


def test_grid_ceil_is_the_integer_rounding_up_fit_boxes_used():
    """engine.boxes.fit_boxes rounded with -(-(need - min) // step) before it called grid_ceil: the
    same side for every integer need, grid and step (so adaptive boxes did not change)."""
    from mpfield.geometry import grid_ceil
    for smin in (4, 16, 24, 40):
        for step in (1, 2, 4, 8):
            for need in range(0, 400):
                assert grid_ceil(need, smin, step) == smin + max(0, -(-(need - smin) // step)) * step
