"""The campaign's statistics and verdict rules: pure functions of numbers (no files).

The rules, fixed on 2026-12-20 before any campaign run had finished (amended on 2026-12-21, with 4 of
the 24 core runs recorded and no verdict of theirs changed: the zero-error case of the τ rule, the
words for an end above every interior τ, and the bounds the boundary rule gives when some points are mixed;
and again on 2026-12-21, with 15 recorded, all at σ = 1.1, so before any σ growth verdict could be
read: the σ growth rule, and those of Fig. S2's β and of √MSD(T) > 4R, which had compared seed means
without their errors, given the errors):

- **Seed statistics** (:func:`seed_stats`): per point (σ, τ) the mean over its recorded seeds and the
  standard error s = std(ddof = 1) / √n (NaN with one seed).
- **Non-monotonic in τ** (:func:`tau_shape`, for D_diff and the final ⟨ΔN_i⟩ at σ = 1.1): with means m_k and
  standard errors s_k on the τ grid τ_0 < … < τ_K, and the combined error c(i, j) = √(s_i² + s_j²):
  *non-monotonic* (agrees with the paper) if some interior τ_k has m_k − m_0 > 2 c(k, 0) and
  m_k − m_K > 2 c(k, K); *no interior maximum* (differs) if one end e has m_e − m_k > 2 c(e, k) for every
  interior k; else *undecided*. A difference over a combined error of 0 counts as infinitely many errors
  only when it is positive. It is decided only when every τ of the grid has at least :data:`MIN_SEEDS` recorded seeds (else "undecided" with the count of runs recorded), and marked
  provisional while planned runs are missing.
- **D_diff grows with σ** (:func:`sigma_growth`, at τ = 1e3 and at τ = 1e4): on the σ with at least
  :data:`MIN_SEEDS` recorded seeds with a value (a σ with one value is shown, not used: it has no
  standard error; at τ = 1e4 the planned single-seed σ = 0.9 and 1.3 are such points),
  ascending: *grows* (agrees with the paper) if the largest σ's mean exceeds the smallest's by more than
  twice their combined standard error and no σ's mean lies below a smaller σ's by more than twice
  theirs (flat stretches, as between two solid points, are allowed; a significant fall is not);
  *does not grow* (differs) if some σ's mean lies below a smaller σ's by more than that; else
  *undecided*. Undecided while fewer than two σ have two seeds; provisional while planned runs are
  missing (a σ without a value yet is named).
- **A value against a bound or a band** (:func:`against`: Fig. S2's exponents β at τ = 1e4 within
  ``BETA_TOL`` of the paper's, and √MSD(T)/R > 4 at σ = 1.5, τ = 1e4): with two seeds or more, *agrees*
  if the seed mean ± twice its standard error lies wholly inside (above the bound, in the band),
  *differs* if it lies wholly outside, else *undecided*; with one value (the planned single-seed
  points σ = 0.9, 1.3 at τ = 1e4), the value alone decides, and the reading says "one value".
  Provisional while planned runs are missing.
- **Solid or fluid** (:func:`phase`, per point from its seed means): with the neighbour-change rate
  r = ⟨ΔN_i⟩(T) / T [changes per cell per unit time] and the final |ψ6|: *solid* if r < :data:`RATE`
  (fewer than 18 changes per cell over T = 1.8e5, a tenth of the paper-scale fluid's 1.3e-3 at σ = 1.1,
  τ = 1e3) and |ψ6| ≥ :data:`PSI6`; *fluid* if r ≥ RATE and |ψ6| < PSI6; else *mixed*.
- **The boundary along σ** (:func:`boundary`, at τ = 1e3): the σ ordered; if every solid point lies below
  every fluid one, the boundary lies between the largest solid σ and the smallest fluid σ (mixed points
  between them are named); no fluid point: above the largest solid σ; no solid point: below the smallest
  fluid σ; every point mixed, or a solid above a fluid: undecided. "located" needs a solid and a fluid point
  and every planned σ recorded.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

MIN_SEEDS = 2          # seeds per tau before the tau rule decides (a standard error needs two)
RATE = 1e-4            # neighbour changes per cell per unit time: solid below, fluid at or above
PSI6 = 0.5             # final |psi6|: solid at or above, fluid below
AGREES, DIFFERS, UNDECIDED, LOCATED = "agrees", "differs", "undecided", "located"


@dataclass(frozen=True)
class Stat:
    """Mean and standard error of one metric over the seeds of one point."""
    mean: float
    sem: float
    n: int
    values: tuple[float, ...]

    def text(self, fmt: str = ".3g") -> str:
        if self.n == 0:
            return "—"
        if self.n == 1 or math.isnan(self.sem):
            return f"{self.mean:{fmt}} (1 seed)"
        return f"{self.mean:{fmt}} ± {self.sem:{fmt}} ({self.n} seeds)"


def stat(values) -> Stat:
    """Mean and standard error std(ddof=1)/sqrt(n) of the finite ``values`` (NaN s.e. for one value)."""
    x = np.array([v for v in values if v is not None and math.isfinite(v)], dtype=np.float64)
    if not len(x):
        return Stat(math.nan, math.nan, 0, ())
    sem = float(np.std(x, ddof=1) / math.sqrt(len(x))) if len(x) > 1 else math.nan
    return Stat(float(np.mean(x)), sem, len(x), tuple(float(v) for v in x))


def seed_stats(rows, metrics) -> dict:
    """``{(sigma, tau): {metric: Stat}}`` from rows (dicts with ``sigma``, ``tau`` and the metrics)."""
    by = {}
    for r in rows:
        by.setdefault((r["sigma"], r["tau"]), []).append(r)
    return {k: {m: stat([r.get(m) for r in g]) for m in metrics} for k, g in sorted(by.items())}


def runs_recorded(n_recorded: int, n_planned: int) -> str:
    return f"{n_recorded} of {n_planned} runs recorded"


@dataclass(frozen=True)
class Decision:
    verdict: str        # agrees / differs / undecided
    reading: str        # what the rule found, in words
    provisional: bool = False

    def text(self) -> str:
        return f"**{self.verdict}**" + (" (provisional)" if self.provisional and self.verdict != UNDECIDED else "")


def _c(a: Stat, b: Stat) -> float:
    return math.sqrt(a.sem ** 2 + b.sem ** 2)


def _z(a: Stat, b: Stat) -> float:
    """(a.mean - b.mean) in combined standard errors; with a combined error of 0, +inf for a positive
    difference, -inf for a negative one and 0 for none (equal means are not "more than" anything)."""
    d, c = a.mean - b.mean, _c(a, b)
    if c > 0:
        return d / c
    return math.inf if d > 0 else (-math.inf if d < 0 else 0.0)


def tau_shape(taus, stats: list[Stat], n_recorded: int, n_planned: int) -> Decision:
    """The non-monotonicity rule of the module docstring on the means along ``taus`` (ascending)."""
    count = runs_recorded(n_recorded, n_planned)
    short = [f"{t:g}" for t, s in zip(taus, stats) if s.n < MIN_SEEDS]
    if len(taus) < 3:
        return Decision(UNDECIDED, f"undecided: fewer than three τ ({count})")
    if short:
        return Decision(UNDECIDED, f"undecided: fewer than {MIN_SEEDS} seeds at τ = {', '.join(short)} ({count})")
    provisional = n_recorded < n_planned
    first, last = stats[0], stats[-1]
    best = None
    for k in range(1, len(taus) - 1):
        s = stats[k]
        z = min(_z(s, first), _z(s, last))
        if best is None or z > best[1] or (z == best[1] and s.mean > stats[best[0]].mean):   # ties: the larger mean
            best = (k, z)
    k, z = best
    if z > 2:
        return Decision(AGREES, f"non-monotonic: the mean at τ = {taus[k]:g} exceeds both ends' by more than twice "
                                f"the combined standard error ({z:.1f} of them at the nearer end; {count})", provisional)
    ends = ((len(taus) - 1, "largest"), (0, "smallest"))
    for e, name in sorted(ends, key=lambda en: -stats[en[0]].mean):     # the higher end first
        end = stats[e]
        margin = min(_z(end, stats[k]) for k in range(1, len(taus) - 1))
        if margin > 2:
            return Decision(DIFFERS, f"no interior maximum: the {name} τ = {taus[e]:g} exceeds every interior τ "
                                     f"by more than twice the combined standard error ({margin:.1f} of them; {count})",
                            provisional)
    return Decision(UNDECIDED, f"undecided: no interior τ exceeds both ends, and no end every interior τ, by more than "
                               f"twice the combined standard error (best interior τ = {taus[k]:g}: {z:.1f}; {count})",
                    provisional)


def sigma_growth(sigmas, stats: list[Stat], n_recorded: int, n_planned: int) -> Decision:
    """The σ growth rule of the module docstring on the means along ``sigmas`` (ascending)."""
    count = runs_recorded(n_recorded, n_planned)
    used = [(g, s) for g, s in zip(sigmas, stats) if s.n >= MIN_SEEDS]
    single = [f"{g:g}" for g, s in zip(sigmas, stats) if 0 < s.n < MIN_SEEDS]
    missing = [f"{g:g}" for g, s in zip(sigmas, stats) if s.n == 0]
    aside = ((f"; σ = {', '.join(single)}: one value, shown, not used" if single else "")
             + (f"; no value yet at σ = {', '.join(missing)}" if missing else ""))
    if len(used) < 2:
        return Decision(UNDECIDED, f"undecided: fewer than two σ with {MIN_SEEDS} or more seeds ({count}{aside})")
    provisional = n_recorded < n_planned
    falls = [(_z(a, b), ga, gb) for i, (ga, a) in enumerate(used) for gb, b in used[i + 1:]]
    worst = max(falls)
    if worst[0] > 2:
        z, ga, gb = worst
        return Decision(DIFFERS, f"does not grow: the mean at σ = {gb:g} lies below that at σ = {ga:g} by more than "
                                 f"twice the combined standard error ({z:.1f} of them; {count}{aside})", provisional)
    (g0, first), (gk, last) = used[0], used[-1]
    rise = _z(last, first)
    steps = ", ".join(f"{_z(b, a):+.1f}" for (_, a), (_, b) in zip(used, used[1:]))
    if rise > 2:
        return Decision(AGREES, f"grows: the mean at σ = {gk:g} exceeds that at σ = {g0:g} by {rise:.1f} combined "
                                f"standard errors, and no σ lies below a smaller one by more than two (steps "
                                f"between neighbouring σ, in combined standard errors: {steps}; {count}{aside})",
                        provisional)
    return Decision(UNDECIDED, f"undecided: the mean at σ = {gk:g} exceeds that at σ = {g0:g} by {rise:.1f} combined "
                               f"standard errors, not more than two ({count}{aside})")


def against(x: Stat, *, above: float | None = None, centre: float | None = None, tol: float = 0.0,
            fmt: str = ".3g") -> Decision:
    """The rule of the module docstring for one point: ``x`` above the bound ``above``, or within ``tol``
    of ``centre`` (exactly one of the two). The reading is the seed mean ± s.e. and where it lies."""
    if x.n == 0:
        return Decision(UNDECIDED, "undecided: no value")
    one = x.n < MIN_SEEDS
    e = 0.0 if one else 2 * x.sem
    value = x.text(fmt) + (": one value, no standard error, the value alone decides" if one else "")
    if above is not None:
        inside, outside, where = x.mean - e > above, x.mean + e < above, f"the bound {above:g}"
    else:
        d = abs(x.mean - centre)
        inside, outside, where = d + e <= tol, d - e > tol, f"the band {centre:g} ± {tol:g}"
    margin = "" if one else ", with twice its standard error"
    if inside:
        return Decision(AGREES, f"{value}: inside {where}{margin}")
    if outside:
        return Decision(DIFFERS, f"{value}: outside {where}{margin}")
    if one:
        return Decision(UNDECIDED, f"undecided: {value}: at {where}")
    return Decision(UNDECIDED, f"undecided: {value}: twice its standard error reaches across {where}")


def phase(rate: float, psi6: float) -> str:
    """solid / fluid / mixed from a point's neighbour-change rate and final |psi6| (module docstring)."""
    if math.isnan(rate) or math.isnan(psi6):
        return "—"
    if rate < RATE and psi6 >= PSI6:
        return "solid"
    if rate >= RATE and psi6 < PSI6:
        return "fluid"
    return "mixed"


def boundary(sigmas, phases, n_recorded: int, n_planned: int) -> Decision:
    """Where the tissue turns fluid along ``sigmas`` (ascending), from each σ's :func:`phase`."""
    count = runs_recorded(n_recorded, n_planned)
    if n_recorded < n_planned or "—" in phases:
        return Decision(UNDECIDED, f"undecided: {count}")
    solid = [g for g, p in zip(sigmas, phases) if p == "solid"]
    fluid = [g for g, p in zip(sigmas, phases) if p == "fluid"]
    if solid and fluid and max(solid) > min(fluid):
        return Decision(UNDECIDED, f"undecided: a solid σ = {max(solid):g} above a fluid σ = {min(fluid):g} ({count})")
    if not solid and not fluid:
        return Decision(UNDECIDED, f"undecided: every point is mixed ({count})")
    if not fluid:
        return Decision(UNDECIDED, f"not located: no fluid point, the boundary lies above σ = {max(solid):g} ({count})")
    if not solid:
        return Decision(UNDECIDED, f"not located: no solid point, the boundary lies below σ = {min(fluid):g} ({count})")
    lo, hi = max(solid), min(fluid)
    mixed = [f"{g:g}" for g, p in zip(sigmas, phases) if p == "mixed" and lo < g < hi]
    return Decision(LOCATED, f"between σ = {lo:g} (solid) and σ = {hi:g} (fluid)"
                             + (f", σ = {', '.join(mixed)} mixed" if mixed else "") + f" ({count})")
