"""A single isolated cell relaxes to a stationary disc whose area follows the Laplace balance.

Derivation (MODEL §2 free energy, one cell, no neighbours). A stationary state of the
non-conserved flow d phi/dt = -mu (J0 + |grad phi|^2/xi) has mu = 0 everywhere, i.e.

    dF_CH/dphi = 2 Pi phi,     Pi = (2 mu / pi R^2) (1 - a),     a = A / (pi R^2),  A = sum phi^2,

which is the Euler-Lagrange equation of F_CH - Pi A at fixed Pi: Pi is the pressure conjugate to A
(envelope theorem: Pi = dF*_CH/dA along the minimisers F*_CH(A)). For a disc of area A much larger
than lam^2, F*_CH(A) = s * 2 pi r_eff with r_eff = sqrt(A/pi) and the line tension s of the flat
tanh profile phi = (1 + tanh(x/lam))/2:

    s = (gamma/lam) * integral [4 phi^2 (1-phi)^2 + lam^2 phi'^2] dx = (gamma/lam)(1/2)(4 lam/3) = 2 gamma/3

(both terms equal sech^4(x/lam)/4 and integral sech^4 = 4/3). Hence the Laplace law Pi = s / r_eff:

    2 mu (1 - a) / (pi R^2) = (2 gamma / 3) / (R sqrt(a))   <=>   (1 - a) sqrt(a) = pi gamma R / (3 mu).

Using A = sum phi^2 (not the geometric disc) absorbs both the interface deficit
(A = pi r^2 (1 + 2 eps) - pi r lam with the bulk overshoot eps = Pi lam / (4 gamma)) to first order:
a sharp-interface force balance on G(r) = 2 pi r (s + Pi lam/2) + pi r^2 g_bulk gives the same law
with r_eff = r (1 + eps) - lam/2. Paper parameters (gamma = 1.4, R = 8, mu = 120): the right-hand side
is 0.0977 and a = 0.8975, the deficit the soft area constraint leaves.

Tolerance 1 %: the neglected terms are O((lam/r)^2) ~ 5 % times an O(0.1) coefficient of the line
tension and the lattice anisotropy of s; a relative error e in s moves a by ~0.1 e, so 1 % in a
allows 10 % in the tension while a wrong tension (e.g. gamma instead of 2 gamma/3, or a missing factor
2 in the area pressure) shifts a by 3-10 %.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.optimize import brentq

from conftest import AUTO, make_cfg, new_sim, pairs_set

pytestmark = pytest.mark.physics


def laplace_area_fraction(gamma, R, mu):
    rhs = math.pi * gamma * R / (3.0 * mu)
    return brentq(lambda a: (1.0 - a) * math.sqrt(a) - rhs, 1.0 / 3.0, 1.0)   # the large-area root


@pytest.mark.parametrize("model", [{}, {"mu": 60.0}])
def test_isolated_cell_relaxes_to_laplace_area(model):
    # nx = 1, ny = 2 (ny must be even): two cells 44.7 sites apart, boxes disjoint: both isolated
    cfg = make_cfg(box=AUTO, domain={"Lx": 40, "Ly": 80}, cells={"nx": 1, "ny": 2}, model=model)
    sim = new_sim(cfg)
    for _ in range(30):                       # up to 3000 time units; measured: max|mu| < 1e-6 by t = 700
        sim.advance(500)
        mu = np.abs(sim.chemical_potential()).max()
        if mu < 1e-6:
            break
    assert mu < 1e-6, f"not stationary after t = {sim.t}: max|mu| = {mu:.3g}"
    assert pairs_set(sim) == set()
    m = cfg.model
    a_theory = laplace_area_fraction(m.gamma, cfg.cells.R, m.mu)
    a = np.asarray(sim.areas()) / (math.pi * cfg.cells.R ** 2)
    assert np.allclose(a, a_theory, rtol=0.01), (a, a_theory)
    # A = sum phi^2 from the fields, independently of areas()
    assert np.allclose(np.sum(sim.fields() ** 2, axis=(1, 2)), sim.areas(), rtol=1e-12)
