"""power_law_fit: recovery of known exponents, calibration of its errors, fit range, seeds."""

import math

import numpy as np
import pytest

from mpfield.analysis import PowerLawFit, msd, power_law_fit, power_law_fit_runs

T = np.arange(101) * 10.0                      # t[0] = 0, as written by a run


def noisy_power_law(rng, alpha, beta, sigma=0.05, t=T):
    """alpha t^beta with independent log-normal noise; MSD(0) = 0 as in a real MSD curve."""
    m = alpha * t**beta * np.exp(sigma * rng.standard_normal(t.shape))
    m[t == 0] = 0.0
    return m


def test_exact_power_law_is_recovered_exactly():
    fit = power_law_fit(T, 3.0 * T**1.5)
    assert fit.beta == pytest.approx(1.5, abs=1e-12)
    assert fit.alpha == pytest.approx(3.0, rel=1e-10)
    assert fit.beta_stderr_lsq < 1e-12
    assert (fit.t_min, fit.t_max, fit.n_points) == (10.0, 1000.0, 100)   # t = 0 excluded
    np.testing.assert_allclose(fit(T[1:]), 3.0 * T[1:] ** 1.5, rtol=1e-10)


@pytest.mark.parametrize("beta", [0.5, 1.0, 2.0])
def test_recovers_beta_within_reported_error(beta):
    rng = np.random.default_rng([20240101, int(10 * beta)])     # an independent draw per beta
    fit = power_law_fit(T, noisy_power_law(rng, 0.7, beta))
    # the residuals are independent here, so beta_stderr_lsq is the true standard error and a
    # 3-sigma bound fails with probability 0.3 % (the seed is fixed, so the test is deterministic)
    assert abs(fit.beta - beta) < 3 * fit.beta_stderr_lsq
    assert 0 < fit.beta_stderr_lsq < 0.05
    assert abs(math.log(fit.alpha / 0.7)) < 3 * fit.log_alpha_stderr_lsq


def test_lsq_error_is_calibrated_for_independent_noise():
    rng = np.random.default_rng(1)
    z = []
    for _ in range(300):
        fit = power_law_fit(T, noisy_power_law(rng, 2.0, 1.0))
        z.append((fit.beta - 1.0) / fit.beta_stderr_lsq)
    inside = np.mean(np.abs(z) < 1)
    # a t-statistic with 98 dof: 68.3 % inside ±1; binomial sd over 300 fits is 2.7 %, so ±8 %
    assert 0.60 < inside < 0.77, inside


def test_bootstrap_matches_lsq_for_independent_noise_and_is_reproducible():
    rng = np.random.default_rng(2)
    m = noisy_power_law(rng, 1.0, 1.0)
    fit = power_law_fit(T, m, n_boot=4000, block=1, rng=7)
    # with block = 1 and iid residuals the bootstrap estimates the same quantity as the OLS
    # formula (up to a factor sqrt((n-2)/n) ~ 0.99); Monte Carlo error of a std from 4000
    # resamples is ~1 %, so 10 % is generous
    assert fit.beta_stderr_boot == pytest.approx(fit.beta_stderr_lsq, rel=0.1)
    assert (fit.block, fit.n_boot) == (1, 4000)
    again = power_law_fit(T, m, n_boot=4000, block=1, rng=np.random.default_rng(7))
    assert again.beta_stderr_boot == fit.beta_stderr_boot
    default = power_law_fit(T, m, n_boot=200)
    assert default.block == 10 and default.beta_stderr_boot > 0      # ceil(sqrt(100))
    assert power_law_fit(T, m).beta_stderr_boot is None


def _random_walk_msds(n_runs, n_cells=20, n_frames=101, seed=3):
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(n_runs):
        com = np.cumsum(rng.normal(size=(n_frames, n_cells, 2)), axis=0)
        out.append(msd(com))
    return np.arange(n_frames, dtype=float), np.array(out)


def test_seed_spread_exceeds_lsq_error_on_real_msd_curves():
    # why the seeds helper exists: one MSD curve's points are correlated, so the OLS error of a
    # single run underestimates how much beta varies from seed to seed
    t, msds = _random_walk_msds(12)
    runs = power_law_fit_runs(t, msds)
    lsq = np.mean([f.beta_stderr_lsq for f in runs.fits])
    assert runs.beta_std_seeds > 2 * lsq
    assert abs(runs.beta_mean - 1.0) < 3 * runs.beta_sem_seeds + 0.02   # diffusive on average
    assert runs.n_runs == 12 and runs.beta.shape == (12,)
    assert runs.beta_sem_seeds == pytest.approx(runs.beta_std_seeds / math.sqrt(12))
    # the block bootstrap sees part of the correlation
    boot = power_law_fit(t, msds[0], n_boot=500, rng=0)
    assert boot.beta_stderr_boot > boot.beta_stderr_lsq


def test_seed_spread_for_independent_noise():
    rng = np.random.default_rng(4)
    msds = np.array([noisy_power_law(rng, 1.0, 0.5) for _ in range(40)])
    runs = power_law_fit_runs(T, msds)
    lsq = np.mean([f.beta_stderr_lsq for f in runs.fits])
    # sample std of 40 values: relative sd 1/sqrt(78) = 11 %; 35 % is 3 sigma
    assert runs.beta_std_seeds == pytest.approx(lsq, rel=0.35)
    assert abs(runs.beta_mean - 0.5) < 3 * runs.beta_sem_seeds


def test_fit_range():
    m = 2.0 * T**1.0
    m[T >= 500] = 2.0 * 500 * (T[T >= 500] / 500) ** 0.5          # crossover at t = 500
    early = power_law_fit(T, m, t_max=500.0)
    late = power_law_fit(T, m, t_min=500.0)
    assert early.beta == pytest.approx(1.0, abs=1e-12)
    assert late.beta == pytest.approx(0.5, abs=1e-12)
    assert (early.t_min, early.t_max, early.n_points) == (10.0, 500.0, 50)
    # stored float times need not equal the requested bounds bit for bit
    fuzzy = power_law_fit(T * (1 + 1e-13), m, t_min=500.0)
    assert fuzzy.n_points == late.n_points == 51


def test_times_must_increase():
    with pytest.raises(ValueError, match="increasing"):
        power_law_fit([0.0, 2.0, 1.0, 3.0], [0.0, 1.0, 2.0, 3.0])


def test_two_points_give_nan_lsq_error():
    fit = power_law_fit([0.0, 1.0, 2.0], [0.0, 1.0, 4.0])
    assert fit.beta == pytest.approx(2.0) and math.isnan(fit.beta_stderr_lsq)


@pytest.mark.parametrize("kwargs, match", [
    (dict(t_min=0.0), "t <= 0"),
    (dict(t_min=500.0, t_max=100.0), "t_max > t_min"),
    (dict(t_min=501.0, t_max=505.0), "need at least 2"),
    (dict(n_boot=-1), "n_boot"),
    (dict(n_boot=10, block=1000), "block"),
])
def test_bad_fit_arguments(kwargs, match):
    with pytest.raises(ValueError, match=match):
        power_law_fit(T, 1.0 + T, **kwargs)


def test_nonpositive_msd_in_range_raises():
    m = T.copy()
    m[5] = 0.0
    with pytest.raises(ValueError, match="MSD <= 0"):
        power_law_fit(T, m)
    with pytest.raises(ValueError, match="at least 2 runs"):
        power_law_fit_runs(T, T[None])


def test_result_is_frozen():
    fit = power_law_fit(T, 1.0 + T)
    assert isinstance(fit, PowerLawFit)
    with pytest.raises(AttributeError):
        fit.beta = 3.0
