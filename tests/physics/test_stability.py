"""Stability of the regularised adhesion and failure of the literal one (MODEL §2).

From the relaxed 4x4 tissue, dt = 0.2. A run "without any health error" means advance() never raises
SimulationError (NaN/Inf, phi outside [-0.5, 1.5], leak, area outside [0.05, 3] pi R^2); we also
check the final fields directly against the same bounds.
"""

from __future__ import annotations

import warnings

import numpy as np
import pytest

from conftest import AUTO, make_cfg, new_sim

pytestmark = pytest.mark.physics

# MODEL's stability claims were measured on the full lattice (no boxes). At large omega cells spread
# to A ~ 1.7 pi R^2 and elongate: with fixed 40-site boxes the leak check fired (measured: OU
# sigma = 1.5 at t = 1151, omega = 10 at t = 96) and these runs needed fixed 50-site boxes; with the
# default adaptive boxes (AUTO) they need no box size.


def run_clean(sim, time_units, substeps=5):
    n = int(round(time_units * substeps))
    for _ in range(10):
        sim.advance(n // 10)
    sim.advance(n - 10 * (n // 10))
    phi = sim.fields()
    assert np.all(np.isfinite(phi)) and -0.5 <= phi.min() and phi.max() <= 1.5
    a = np.asarray(sim.areas()) / (np.pi * 64.0)
    assert np.all((a > 0.05) & (a < 3.0))
    return sim


# the lengths MODEL §2 records as measured (T = 300 for constant omega)
@pytest.mark.parametrize("omega", [1.0, 2.0, 5.0])   # 1500 steps each: a few seconds
def test_regularised_constant_omega_runs_300(relaxed_4x4, omega):
    sim = new_sim(make_cfg(box=AUTO, adhesion={"mean": omega}), relaxed_4x4)
    run_clean(sim, 300.0)
    assert sim.t == 300.0


@pytest.mark.slow
def test_regularised_constant_omega_10_runs_300_with_dt_005(relaxed_4x4):
    cfg = make_cfg(box=AUTO, adhesion={"mean": 10.0}, time={"substeps": 20})
    run_clean(new_sim(cfg, relaxed_4x4), 300.0, substeps=20)


@pytest.mark.parametrize("sigma", [1.5, pytest.param(1.1, marks=pytest.mark.slow)])
def test_regularised_ou_runs_2000(relaxed_4x4, sigma):
    """The measured length (MODEL §2): 10^4 steps (~20 s on 2 idle cores, 2-3 min on busy ones).
    sigma = 1.5 is the issue's acceptance case and runs by default; sigma = 1.1 is slow."""
    sim = new_sim(make_cfg(box=AUTO, adhesion={"sigma": sigma, "tau": 1000.0}), relaxed_4x4)
    run_clean(sim, 2000.0)
    om = np.asarray(sim.omega())
    assert om.std() > 0.3 * sigma    # the adhesions did fluctuate (std after 2000 = sigma sqrt(1 - e^-4))


def test_regularised_ou_sigma_15_runs_400(relaxed_4x4):
    """Reduced variant of the above for the default suite: 400 time units (2000 steps). Still a strong
    test: after 400 the OU std is sigma sqrt(1 - e^-0.8) = 0.82 sigma = 1.2, so several pairs sit
    beyond |omega| = 2, where the literal form blows up within t ~ 3."""
    sim = new_sim(make_cfg(box=AUTO, adhesion={"sigma": 1.5, "tau": 1000.0}), relaxed_4x4)
    run_clean(sim, 400.0)
    assert np.abs(np.asarray(sim.omega())).max() > 2.0


def test_squared_form_at_omega_1_is_stopped_by_health_check(relaxed_4x4):
    """The literal form is ill-posed above omega ~ 0.65; measured blow-up at t ~ 9 (MODEL §2). The run
    must warn (|omega| > 0.6) and end in a SimulationError, not in silent garbage."""
    from mpfield import SimulationError
    cfg = make_cfg(box=AUTO, adhesion={"form": "squared", "mean": 1.0})
    with pytest.warns(Warning):
        sim = new_sim(cfg, relaxed_4x4)
        sim.advance(1)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        with pytest.raises(SimulationError) as ei:
            for _ in range(100):          # up to t = 100, an order of magnitude past the blow-up
                sim.advance(5)
                phi = sim.fields()
                # until the check fires, the state must be healthy (no garbage gets through)
                assert np.all(np.isfinite(phi)) and -0.5 <= phi.min() and phi.max() <= 1.5
    e = ei.value
    assert e.cause in ("range", "nonfinite") and e.t < 50.0, (e.cause, e.t)


def test_squared_form_below_threshold_does_not_warn(relaxed_4x4):
    cfg = make_cfg(box=AUTO, adhesion={"form": "squared", "mean": 0.5})
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        sim = new_sim(cfg, relaxed_4x4)
        sim.advance(10)
