"""Without noise and with frozen omega the dynamics is a gradient flow: F never increases (MODEL §3).

Relaxed 16-cell tissue (fixture ``relaxed_4x4``), regularised form, dt = 0.2, 2000 steps. The
neighbour set must not change during a run (F jumps when it does, MODEL §5), and we assert it.
Tolerance: diff(F) <= 1e-12 |F| per step (issue). The free energy is a fixed-order sum of ~1e5
terms with |F| ~ 870; its round-off is ~1e-14 |F|, so a rise above 1e-12 |F| is a real rise.
"""

from __future__ import annotations

import numpy as np
import pytest

from conftest import AUTO, make_cfg, new_sim, pairs_set

pytestmark = pytest.mark.physics


def run_energy(sim, nsteps):
    pairs0 = pairs_set(sim)
    F = [sim.free_energy()["total"]]
    for _ in range(nsteps):
        sim.advance(1)
        assert pairs_set(sim) == pairs0, f"neighbour set changed at step {sim.step_index}"
        F.append(sim.free_energy()["total"])
    return np.array(F)


def assert_monotone(F):
    d = np.diff(F)
    worst = int(np.argmax(d))
    assert np.all(d <= 1e-12 * np.abs(F[1:])), f"F rose by {d[worst]:.3g} at step {worst + 1} (|F| = {F[worst]:.6g})"


@pytest.mark.parametrize("omega", [0.0, 0.5, -1.0, 2.0])
def test_local_velocity_energy_never_increases(relaxed_4x4, omega):
    sim = new_sim(make_cfg(box=AUTO, adhesion={"mean": omega, "sigma": 0.0}), relaxed_4x4)
    assert len(pairs_set(sim)) == 48
    F = run_energy(sim, 2000)
    assert_monotone(F)
    if omega != 0.0:
        assert F[-1] < F[0]     # and it does move


def test_local_velocity_energy_never_increases_per_pair_omega_from_pins(relaxed_4x4):
    """Per-pair omega ~ N(0, 1), held by pins on every neighbour pair for the whole run.

    Heterogeneous adhesion rearranges this tissue: measured, for 12 seeds the geometric neighbour set
    changes between step 282 and 1255, so it cannot be held fixed over 2000 steps. What makes F jump
    is a change of the partner sets P_i (MODEL §2), and those stay fixed here: a pinned pair stays in
    P_i when it stops touching, and a pair that starts touching enters at omega0 = 0 (sigma = 0), i.e.
    with no contribution. Both are asserted at every step. The fixed-set case is the first 280 steps.
    """
    rng = np.random.default_rng(7)
    sim0 = new_sim(make_cfg(box=AUTO), relaxed_4x4)
    pairs = sorted(pairs_set(sim0))
    pins = [{"cells": [i, j], "omega": float(w), "start": 0.0, "end": 1.0e4}
            for (i, j), w in zip(pairs, rng.standard_normal(len(pairs)))]
    pinned = {(p["cells"][0], p["cells"][1]): p["omega"] for p in pins}
    sim = new_sim(make_cfg(box=AUTO, adhesion={"pins": pins}), relaxed_4x4)

    def omega_now():
        return dict(zip(map(tuple, np.asarray(sim.neighbour_pairs()).reshape(-1, 2).tolist()), sim.omega()))

    assert omega_now() == pinned
    F = [sim.free_energy()["total"]]
    for k in range(2000):
        sim.advance(1)
        for p, w in omega_now().items():
            assert w == pinned.get(p, 0.0), (k, p, w)
        if k < 280:
            assert set(omega_now()) == set(pinned), f"neighbour set changed at step {k + 1}"
        F.append(sim.free_energy()["total"])
    assert_monotone(np.array(F))


# "cell" mode: MODEL §3 records F decreasing at every step for omega = -1 over 2000 steps and 0.5
# over 300 steps; omega = 0 (only the repulsion drives the rigid velocities) is run for 2000.
@pytest.mark.parametrize("omega, nsteps", [(0.0, 2000), (0.5, 300), (-1.0, 2000)])
def test_cell_velocity_energy_never_increases(relaxed_4x4, omega, nsteps):
    sim = new_sim(make_cfg(box=AUTO, model={"velocity": "cell"}, adhesion={"mean": omega}), relaxed_4x4)
    F = run_energy(sim, nsteps)
    assert_monotone(F)


def test_cell_velocity_is_stopped_by_health_check_at_omega_2(relaxed_4x4):
    """MODEL §3: rigid advection under Heun is not dissipative; 'cell' blows up at constant omega = 2.
    The run must end in a SimulationError, not run on into garbage."""
    from mpfield import SimulationError
    sim = new_sim(make_cfg(box=AUTO, model={"velocity": "cell"}, adhesion={"mean": 2.0}), relaxed_4x4)
    with pytest.raises(SimulationError) as ei:
        for _ in range(100):
            sim.advance(100)
            phi = sim.fields()
            assert np.all(np.isfinite(phi)) and phi.min() >= -0.5 and phi.max() <= 1.5
    assert ei.value.cause in ("nonfinite", "range", "leak", "area")
