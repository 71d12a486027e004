"""Config validation (issue "Bad input"): every invalid value raises a ConfigError whose one-line
message names the key and the value; an unknown key suggests the closest valid one."""

from __future__ import annotations

import math
import re

import pytest

from conftest import cfg_dict, make_cfg
from mpfield import Config, ConfigError


BAD = [
    ({"domain": {"Lx": 0}}, "Lx", "0"),
    ({"domain": {"Ly": -4}}, "Ly", "-4"),
    ({"cells": {"ny": 3}}, "ny", "3"),
    ({"cells": {"R": 0.0}}, "R", "0.0"),
    ({"model": {"lam": -1.0}}, "lam", "-1.0"),
    ({"model": {"velocity": "rigid"}}, "velocity", "rigid"),
    ({"box": {"size": 64}}, "size", "64"),                  # larger than min(Lx, Ly) = 52
    ({"box": {"size": 20}}, "size", "20"),                  # below 2R + 4 lam = 24
    ({"adhesion": {"form": "quartic"}}, "form", "quartic"),
    ({"adhesion": {"tau": 0.0}}, "tau", "0.0"),
    ({"adhesion": {"sigma": -1.0}}, "sigma", "-1.0"),
    ({"adhesion": {"pins": [{"cells": [0, 16], "omega": 1.0, "start": 0.0, "end": 1.0}]}}, "cells", "16"),
    ({"adhesion": {"pins": [{"cells": [0, 1], "omega": 1.0, "start": 2.0, "end": 2.0}]}}, "end", "2.0"),
    ({"adhesion": {"pins": [{"cells": [0, 1], "omega": 1.0, "start": 0.0, "end": 5.0},
                            {"cells": [1, 0], "omega": 2.0, "start": 4.0, "end": 6.0}]}}, "cells", "[0, 1]"),
    ({"time": {"equilibrate": 0.1}}, "equilibrate", "0.1"),   # not a multiple of dt = 0.2
    ({"time": {"substeps": 0}}, "substeps", "0"),
    ({"neighbours": {"overlap": 0.0}}, "overlap", "0.0"),
]


@pytest.mark.parametrize("tables, key, value", BAD)
def test_bad_values_raise_one_line_config_error(tables, key, value):
    with pytest.raises(ConfigError) as ei:
        Config.from_dict(cfg_dict(**tables))
    msg = str(ei.value)
    assert "\n" not in msg
    assert key in msg and value in msg, msg


@pytest.mark.parametrize("tables, typo, suggestion", [
    ({"adhesion": {"sigmaa": 1.0}}, "sigmaa", "sigma"),
    ({"box": {"sise": 40}}, "sise", "size"),
    ({"time": {"substep": 5}}, "substep", "substeps"),
])
def test_unknown_key_suggests_closest(tables, typo, suggestion):
    with pytest.raises(ConfigError) as ei:
        Config.from_dict(cfg_dict(**tables))
    msg = str(ei.value)
    assert "\n" not in msg and typo in msg and f"'{suggestion}'" in msg, msg


def test_unknown_table_suggests_closest():
    d = cfg_dict()
    d["adhesio"] = {"sigma": 1.0}
    with pytest.raises(ConfigError, match="adhesion"):
        Config.from_dict(d)


def test_replace_validates_and_roundtrips():
    cfg = make_cfg()
    c2 = cfg.replace({"adhesion.sigma": 1.1})
    assert c2.adhesion.sigma == 1.1 and cfg.adhesion.sigma == 0.0
    with pytest.raises(ConfigError):
        cfg.replace({"cells.ny": 5})
    assert Config.from_toml_text(c2.to_toml()) == c2


def test_defaults_are_the_papers():
    cfg = Config.from_dict({})
    assert (cfg.domain.Lx, cfg.domain.Ly, cfg.cells.nx, cfg.cells.ny) == (150, 130, 10, 10)
    m = cfg.model
    assert (m.gamma, m.lam, m.mu, m.kappa, m.xi, m.J0) == (1.4, 2.0, 120.0, 1.5, 3.0, 0.01)
    assert cfg.cells.init_radius == 4.0 and cfg.adhesion.smoothing == 1 and cfg.dt == 0.2
    # smoothing grows with lam^2 (MODEL §2): n = max(1, round((lam/2)^2))
    big = Config.from_dict({"model": {"lam": 4.0}, "cells": {"R": 16.0}, "box": {"size": 48},
                            "domain": {"Lx": 300, "Ly": 260}})
    assert big.adhesion.smoothing == 4 and big.halo == 9


# ---- cases found in review -------------------------------------------------------------------
@pytest.mark.parametrize("bad, key", [
    ({"domain": {"Lx": 40, "Ly": 52}, "cells": {"nx": 2, "ny": 2}, "box": {"size": 40}}, "size"),
    ({"adhesion": {"pins": [{"start": 0.0, "end": 1.0}]}}, "missing"),
    ({"adhesion": {"pins": [{"cells": [0, 1], "omega": 1.0, "start": 0.1, "end": 1.0}]}}, "start"),
    ({"cells": {"init_radius": 17.0}, "box": {"size": 40}}, "init_radius"),
    ({"cells": {"init_radius": 30.0}, "domain": {"Lx": 60, "Ly": 52}}, "init_radius"),   # auto: no box the domain allows
    ({"box": {"size": "large"}}, "size"),
    ({"box": {"size": True}}, "size"),
    ({"box": {"grow": 0.002}}, "grow"),
    ({"box": {"shrink": 0.0005}}, "shrink"),
    ({"box": {"min": 6}}, "min"),
    ({"box": {"max": 12}}, "max"),
    ({"box": {"max": 400}}, "max"),
    ({"box": {"step": 0}}, "step"),
    ({"box": {"min": 200}}, "min"),
])
def test_review_bad_inputs_raise_one_line_config_errors(bad, key):
    with pytest.raises(ConfigError) as ei:
        Config.from_dict(bad)
    msg = str(ei.value)
    assert key in msg and "\n" not in msg


def test_box_size_is_auto_by_default_and_an_integer_keeps_a_fixed_box():
    assert Config.from_dict({}).box.auto
    fixed = Config.from_dict({"box": {"size": 40.0}})          # an integral float, as from --set box.size=40.0
    assert fixed.box.size == 40 and isinstance(fixed.box.size, int) and not fixed.box.auto
    lim = Config.from_dict({"domain": {"Lx": 60, "Ly": 52}, "cells": {"nx": 4, "ny": 4}}).box_limits
    assert lim == (56, 48)                                     # min 16 + k 4, below the period
    assert Config.from_dict({"domain": {"Lx": 60, "Ly": 52}, "cells": {"nx": 4, "ny": 4}, "box": {"max": 40}}).box_limits == (40, 40)


def test_box_thresholds_follow_the_leak_and_matter_only_for_auto_boxes():
    assert Config.from_dict({"box": {"size": 40, "leak": 1e-4}}).box.leak == 1e-4   # fixed: grow/shrink unused
    b = Config.from_dict({"box": {"leak": 1e-4}}).box
    assert (b.grow, b.shrink) == (1e-4 / 5, 1e-4 / 50)
    assert Config.from_dict({}).replace({"box.leak": 1e-4}).box.grow == 1e-4 / 5       # follows a changed leak
    assert Config.from_dict({"box": {"max": 50}}).box_limits == (48, 48)              # rounded down to the grid
    with pytest.raises(ConfigError, match=r"\[box\] max = 24 .*initial disc"):
        Config.from_dict({"box": {"max": 24}})


def test_collapse_keys_defaults_threshold_and_old_config_texts():
    """cells.on_collapse = 'stop' and extrude_area = 0.05 by default (the behaviour before them); the
    threshold must lie in (0, 1) and below the area of the initial discs (0.175 pi R^2 for r0 = R/2,
    lam = 2; checked only for the hexagonal start, not for [init] from); a resolved config written
    before the keys existed loads with the defaults."""
    from mpfield.geometry import disc_area
    c = Config.from_dict({})
    assert (c.cells.on_collapse, c.cells.extrude_area) == ("stop", 0.05)
    assert disc_area(4.0, 2.0) / (math.pi * 64) == pytest.approx(0.17527, abs=1e-5)
    ok = Config.from_dict({"cells": {"on_collapse": "extrude", "extrude_area": 0.17}})
    assert Config.from_toml_text(ok.to_toml()) == ok
    for bad, msg in (({"on_collapse": "Extrude"}, "allowed: 'stop', 'extrude'"), ({"extrude_area": 1.0}, "(0, 1)"),
                     ({"extrude_area": -0.1}, "(0, 1)"), ({"extrude_area": 0.18}, "initial discs (0.175")):
        with pytest.raises(ConfigError, match=re.escape(msg)):
            Config.from_dict({"cells": bad})
    with pytest.raises(ConfigError, match="initial discs"):            # discs of r0 = 2 start below 0.05
        Config.from_dict({"cells": {"init_radius": 2.0}})               # (0.043 pi R^2): they would fail at once
    assert Config.from_dict({"cells": {"extrude_area": 0.5}, "init": {"from": "x.h5"}}).cells.extrude_area == 0.5
    old = c.to_toml().replace('on_collapse = "stop"\n', "").replace("extrude_area = 0.05\n", "")
    assert "on_collapse" not in old and Config.from_toml_text(old) == c
