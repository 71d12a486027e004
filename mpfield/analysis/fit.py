"""Power-law fit ``MSD = α t^β`` (MODEL §7) and its uncertainties.

Three error estimates, for different questions:

``beta_stderr_lsq``
    The ordinary least-squares standard error of the log–log slope. It assumes independent
    residuals; the points of one MSD curve are strongly correlated (each is built from the same
    trajectory), so it usually **underestimates** the real uncertainty. Labelled as such.
``beta_stderr_boot`` (optional, ``n_boot > 0``)
    A moving-block residual bootstrap over the fitted points, which keeps correlations shorter
    than the block length. Still a single-trajectory estimate.
:func:`power_law_fit_runs`
    The spread of β over independent runs (seeds): the honest error bar for a run-to-run
    comparison.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from ._util import check_array

__all__ = ["power_law_fit", "power_law_fit_runs", "power_law_doubt", "PowerLawFit", "PowerLawFitRuns"]

FALL = 0.20                   # an MSD falling by more than this fraction in the fit range is no power law


@dataclass(frozen=True)
class PowerLawFit:
    """Result of :func:`power_law_fit`: ``MSD ≈ alpha · t**beta`` on ``t_min <= t <= t_max``.

    Attributes
    ----------
    alpha : float
        Prefactor α [sites² / time**β] (``exp`` of the fitted log intercept).
    beta : float
        Exponent β [dimensionless]: 1 diffusive, 2 ballistic, < 1 sub-diffusive.
    beta_stderr_lsq : float
        Least-squares standard error of β, ``sqrt(s² / Σ (x − x̄)²)`` with ``x = log t`` and
        ``s² = RSS / (n − 2)``; NaN when only two points are fitted. Assumes independent
        residuals, which the points of one MSD curve are not (see the module docstring).
    log_alpha_stderr_lsq : float
        Least-squares standard error of ``log α`` (same caveat).
    t_min, t_max : float
        Times of the first and last fitted points [time].
    n_points : int
        Number of fitted points.
    beta_stderr_boot : float or None
        Moving-block residual-bootstrap standard deviation of β, or None when not requested.
    block : int or None
        Block length of the bootstrap [points], or None.
    n_boot : int
        Number of bootstrap resamples (0: none).
    """

    alpha: float
    beta: float
    beta_stderr_lsq: float
    log_alpha_stderr_lsq: float
    t_min: float
    t_max: float
    n_points: int
    beta_stderr_boot: float | None = None
    block: int | None = None
    n_boot: int = 0

    def __call__(self, t):
        """The fitted law ``alpha * t**beta``; t: array_like of float [time]."""
        return self.alpha * np.asarray(t, dtype=np.float64) ** self.beta


def _select(t, msd, t_min, t_max):
    """Boolean mask of the fitted points; see power_law_fit for the rules."""
    if t_min is None:
        if t.shape[0] < 2:
            raise ValueError("power_law_fit needs at least 2 frames after the first")
        t_min = t[1]
    if t_max is None:
        t_max = t[-1]
    if not t_max > t_min:
        raise ValueError(f"fit range must have t_max > t_min, got [{t_min!r}, {t_max!r}]")
    slack = 1e-9 * float(np.max(np.abs(t))) if t.size else 0.0   # never compare float times with ==
    sel = (t >= t_min - slack) & (t <= t_max + slack)
    if np.any(t[sel] <= 0):
        raise ValueError(f"the fit range [{t_min!r}, {t_max!r}] includes t <= 0, where log t is "
                         "undefined; choose t_min > 0")
    if np.any(msd[sel] <= 0):
        bad = t[sel][msd[sel] <= 0][0]
        raise ValueError(f"MSD <= 0 at t = {bad!r} inside the fit range; a log-log fit needs MSD > 0")
    n = int(sel.sum())
    if n < 2:
        raise ValueError(f"fit range [{t_min!r}, {t_max!r}] holds {n} point(s); need at least 2")
    return sel


def _lsq(x, y):
    """Slope, intercept and their OLS standard errors of y = a + b x; x, y: (n,) float64."""
    n = x.shape[0]
    xm = x.mean()
    dx = x - xm
    sxx = float(dx @ dx)
    b = float(dx @ (y - y.mean())) / sxx
    a = float(y.mean() - b * xm)
    resid = y - (a + b * x)
    if n > 2:
        s2 = float(resid @ resid) / (n - 2)
        b_err = math.sqrt(s2 / sxx)
        a_err = math.sqrt(s2 * (1.0 / n + xm**2 / sxx))
    else:
        b_err = a_err = math.nan
    return b, a, b_err, a_err, resid


def power_law_fit(t, msd, t_min=None, t_max=None, *, n_boot=0, block=None, rng=None):
    """Fit ``MSD = α t^β`` by least squares on ``log MSD = log α + β log t``.

    Parameters
    ----------
    t : (n_frames,) array_like of float
        Measurement times [time], increasing; normally ``t[0] = 0``.
    msd : (n_frames,) array_like of float
        ``MSD(t)`` [sites²], e.g. from :func:`mpfield.analysis.msd`.
    t_min, t_max : float, optional
        Fit range, inclusive (with a relative slack of 1e-9 so that stored float times match).
        Default ``t_min = t[1]``: **the first frame is excluded**, because at ``t = 0`` the MSD
        is zero by definition and ``log t`` is undefined. Default ``t_max = t[-1]``.
    n_boot : int
        Number of moving-block bootstrap resamples for ``beta_stderr_boot`` (0: skip).
    block : int, optional
        Bootstrap block length [points]; default ``ceil(sqrt(n_points))``.
    rng : numpy.random.Generator or int, optional
        Random source of the bootstrap; an int is a seed. Default: seed 0, so that results are
        reproducible.

    Returns
    -------
    fit : PowerLawFit
        α, β, ``beta_stderr_lsq`` (least-squares error, assumes independent points),
        ``log_alpha_stderr_lsq``, the fit range actually used, and ``beta_stderr_boot`` if
        requested.

    Raises
    ------
    ValueError
        Fewer than 2 points in range, ``t <= 0`` or ``MSD <= 0`` inside the range, ``t`` not
        strictly increasing.

    Notes
    -----
    The bootstrap resamples residuals of the log–log fit in blocks of ``block`` consecutive
    points (moving-block bootstrap), adds them to the fitted line and refits; the standard
    deviation of the refitted slopes is ``beta_stderr_boot``. It captures correlations shorter than
    a block, not the whole-curve correlation of a single trajectory; use
    :func:`power_law_fit_runs` over seeds for that.
    """
    t = check_array(t, ndim=1, dtype=np.float64, name="t", finite=True)
    m = check_array(msd, shape=(t.shape[0],), dtype=np.float64, name="msd", finite=True)
    if np.any(np.diff(t) <= 0):
        raise ValueError("t must be strictly increasing")
    sel = _select(t, m, t_min, t_max)
    x, y = np.log(t[sel]), np.log(m[sel])
    b, a, b_err, a_err, resid = _lsq(x, y)
    n = x.shape[0]
    boot_err, used_block, n_boot = None, None, int(n_boot)
    if n_boot < 0:
        raise ValueError(f"n_boot must be >= 0, got {n_boot}")
    if n_boot > 0:
        used_block = int(block) if block is not None else max(1, math.ceil(math.sqrt(n)))
        if not 1 <= used_block <= n:
            raise ValueError(f"block must be in [1, {n}], got {used_block}")
        if not isinstance(rng, np.random.Generator):
            rng = np.random.default_rng(0 if rng is None else rng)
        n_blocks = math.ceil(n / used_block)
        starts = rng.integers(0, n - used_block + 1, size=(n_boot, n_blocks))
        idx = (starts[:, :, None] + np.arange(used_block)).reshape(n_boot, -1)[:, :n]
        y_star = (a + b * x) + resid[idx]                                  # (n_boot, n)
        dx = x - x.mean()
        slopes = (y_star - y_star.mean(axis=1, keepdims=True)) @ dx / float(dx @ dx)
        boot_err = float(np.std(slopes, ddof=1)) if n_boot > 1 else math.nan
    return PowerLawFit(alpha=math.exp(a), beta=b, beta_stderr_lsq=b_err, log_alpha_stderr_lsq=a_err,
                       t_min=float(t[sel][0]), t_max=float(t[sel][-1]), n_points=n,
                       beta_stderr_boot=boot_err, block=used_block, n_boot=n_boot)


@dataclass(frozen=True, eq=False)
class PowerLawFitRuns:
    """Result of :func:`power_law_fit_runs`: one fit per run and their spread over seeds.

    Attributes
    ----------
    fits : tuple of PowerLawFit
        One fit per run, in input order.
    beta : (n_runs,) ndarray of float64
        β of each run [dimensionless].
    alpha : (n_runs,) ndarray of float64
        α of each run [sites² / time**β].
    beta_mean : float
        Mean of ``beta`` over runs.
    beta_std_seeds : float
        Sample standard deviation (ddof = 1) of β over runs: the run-to-run spread.
    beta_sem_seeds : float
        ``beta_std_seeds / sqrt(n_runs)``: standard error of ``beta_mean``.
    """

    fits: tuple
    beta: np.ndarray = field(repr=False)
    alpha: np.ndarray = field(repr=False)
    beta_mean: float
    beta_std_seeds: float
    beta_sem_seeds: float

    @property
    def n_runs(self):
        """Number of runs (int)."""
        return len(self.fits)


def power_law_fit_runs(t, msds, t_min=None, t_max=None, **kwargs):
    """Fit every run's MSD and report the spread of β over runs (seeds).

    Parameters
    ----------
    t : (n_frames,) array_like of float
        Measurement times [time], shared by all runs.
    msds : (n_runs, n_frames) array_like of float
        One MSD curve per run [sites²]; ``n_runs >= 2``.
    t_min, t_max : float, optional
        Fit range, as in :func:`power_law_fit`.
    **kwargs
        Passed to :func:`power_law_fit` (``n_boot``, ``block``, ``rng``).

    Returns
    -------
    runs : PowerLawFitRuns
        Per-run fits, ``beta_mean``, ``beta_std_seeds`` and ``beta_sem_seeds``.
    """
    t = check_array(t, ndim=1, dtype=np.float64, name="t", finite=True)
    msds = check_array(msds, shape=(None, t.shape[0]), dtype=np.float64, name="msds", finite=True)
    if msds.shape[0] < 2:
        raise ValueError(f"power_law_fit_runs needs at least 2 runs, got {msds.shape[0]}")
    fits = tuple(power_law_fit(t, m, t_min, t_max, **kwargs) for m in msds)
    beta = np.array([f.beta for f in fits])
    alpha = np.array([f.alpha for f in fits])
    std = float(np.std(beta, ddof=1))
    return PowerLawFitRuns(fits=fits, beta=beta, alpha=alpha, beta_mean=float(beta.mean()),
                           beta_std_seeds=std, beta_sem_seeds=std / math.sqrt(len(fits)))


def power_law_doubt(t, msd, fit) -> str | None:
    """Why the MSD is not a power law over the fit's range, or None.

    A power law α t^β with β > 0 never falls, so a curve that falls by more than ``FALL`` (20 %)
    below an earlier value inside ``[fit.t_min, fit.t_max]`` is not one (the wobble of a 16-cell
    tissue's MSD, about 10 % in configs/quickstart.toml, is allowed); a fitted β <= 0 says the same.
    """
    t, m = np.asarray(t, float), np.asarray(msd, float)
    sel = (t >= fit.t_min) & (t <= fit.t_max) & np.isfinite(m)
    m = m[sel]
    if len(m) < 3:
        return None
    peak = np.maximum.accumulate(m)
    drop = 1.0 - m / np.where(peak > 0, peak, np.inf)
    k = int(np.argmax(drop))
    if drop[k] > FALL:
        return (f"not a power law: the MSD falls by {100 * drop[k]:.0f} % (at t = {t[sel][k]:.3g}) "
                "inside the fit range")
    if not fit.beta > 0:
        return f"not a power law: fitted β = {fit.beta:.3g} <= 0"
    return None
