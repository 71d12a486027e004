"""mpfield.sweep.peak: where a sweep metric peaks along a swept key (tau* of Fig. 3 / S1)."""

from __future__ import annotations

import csv
import math

import numpy as np
import pytest
from click.testing import CliRunner

from mpfield import sweep
from mpfield.cli import cli
from mpfield.errors import ConfigError
from mpfield.sweep.peak import _vertex, locate_peak, peaks
from runhelpers import SWEEP_BASE


def invoke(*args):
    return CliRunner().invoke(cli, [str(a) for a in args], catch_exceptions=False)


def log_parabola(tau, top=2.7, width=1.0, height=-3.0):
    return 10.0 ** (height - ((np.log10(tau) - top) / width) ** 2)


def test_vertex_of_a_log_parabola_is_recovered_exactly():
    taus = [1e1, 1e2, 1e3, 1e4]
    p = locate_peak(taus, [[log_parabola(t)] * 2 for t in taus])
    assert p.interior and p.x_max == 1e3
    assert p.estimate == pytest.approx(10 ** 2.7, rel=1e-9)
    assert p.bracket == (1e2, 1e4)
    # identical seeds: every resample is the same curve, the band collapses onto the estimate
    assert p.p_interior == 1.0
    assert p.lo == pytest.approx(p.estimate, rel=1e-9) and p.hi == pytest.approx(p.estimate, rel=1e-9)


def test_grid_order_does_not_matter():
    taus = [1e4, 1e2, 1e3]
    p = locate_peak(taus, [[log_parabola(t, top=3.2)] for t in taus])
    assert p.interior and p.estimate == pytest.approx(10 ** 3.2, rel=1e-9) and p.bracket == (1e2, 1e4)


def test_linear_axes():
    x = [2.0, 3.0, 4.0, 5.0]
    p = locate_peak(x, [[-(v - 3.3) ** 2 + 10] for v in x], log=False)
    assert p.interior and p.estimate == pytest.approx(3.3, abs=1e-12)


def test_monotonic_curve_has_no_interior_maximum():
    taus = [1e1, 1e2, 1e3]
    p = locate_peak(taus, [[1e-5, 2e-5], [1e-4, 1.2e-4], [2e-3, 2.5e-3]])
    assert not p.interior and p.x_max == 1e3 and math.isnan(p.estimate)
    assert p.bracket[0] == 1e2 and math.isnan(p.bracket[1])
    assert p.p_interior == 0.0 and math.isnan(p.lo)
    low = locate_peak(taus, [[3.0], [2.0], [1.0]])
    assert not low.interior and low.x_max == 1e1 and math.isnan(low.bracket[0])


def test_bootstrap_fraction_matches_the_combinatorics():
    # ends [0.6, 0.6]; middle seeds [1.0, 0.5]: a resample of the middle is (1,1), (1,.5), (.5,1) -> mean
    # >= 0.75 > 0.6, or (.5,.5) -> 0.5 < 0.6 (probability 1/4): interior in 3/4 of the resamples
    p = locate_peak([1.0, 2.0, 3.0], [[0.6, 0.6], [1.0, 0.5], [0.6, 0.6]], log=False, n_boot=4000, seed=1)
    assert p.interior
    assert p.p_interior == pytest.approx(0.75, abs=0.03)


@pytest.mark.parametrize("seed", range(20))
def test_grid_maximum_and_band_on_noisy_curves(seed):
    rng = np.random.default_rng(seed)
    taus = np.logspace(1, 5, 5)
    vals = [10 ** rng.normal(-3 - 0.3 * (np.log10(t) - 3) ** 2, 0.3, size=3) for t in taus]
    p = locate_peak(taus, vals, n_boot=300, seed=seed)
    means = np.array([v.mean() for v in vals])
    k = int(np.argmax(means))
    assert p.x_max == taus[k] and p.interior == (0 < k < 4)
    if not math.isnan(p.lo):
        assert taus[0] < p.lo <= p.hi < taus[-1]
    assert 0.0 <= p.p_interior <= 1.0


def test_vertex_is_the_parabola_vertex_and_lies_in_the_half_intervals():
    """The closed form against numpy's least-squares parabola (which is exact through 3 points and
    unclipped), on random concave triples: so the clip in _vertex never acts."""
    rng = np.random.default_rng(0)
    for _ in range(500):
        u = np.sort(rng.uniform(0, 5, size=3))
        v = rng.normal(size=3)
        v[1] = v.max() + rng.uniform(0.01, 1)                 # middle strictly highest
        a, b, _ = np.polyfit(u, v, 2)
        (w,) = _vertex(u, v[None, :], np.array([1]), log=False)
        assert w == pytest.approx(-b / (2 * a), abs=1e-9)
        assert (u[0] + u[1]) / 2 - 1e-12 <= w <= (u[1] + u[2]) / 2 + 1e-12


def test_ties_with_an_end_claim_no_interior_peak():
    up = locate_peak([1.0, 2.0, 3.0], [[1.0], [2.0], [2.0]], log=False)
    assert not up.interior and up.x_max == 3.0
    down = locate_peak([1.0, 2.0, 3.0], [[2.0], [2.0], [1.0]], log=False)
    assert not down.interior and down.x_max == 1.0
    plateau = locate_peak([1.0, 2.0, 3.0, 4.0], [[1.0], [2.0], [2.0], [1.0]], log=False)
    assert plateau.interior and plateau.estimate == pytest.approx(2.5)


def test_a_single_seed_gives_no_bootstrap():
    p = locate_peak([1e1, 1e2, 1e3], [[1.0, 1.1], [2.0], [1.0, 1.2]])
    assert p.interior and math.isnan(p.lo) and math.isnan(p.hi) and math.isnan(p.p_interior)


def test_grid_values_without_a_finite_metric_are_dropped():
    p = locate_peak([1e1, 1e2, 1e3, 1e4], [[1.0], [float("nan")], [3.0, float("nan")], [2.0]])
    assert p.interior and p.bracket == (1e1, 1e4)
    assert p.dropped == (1e2,) and p.n_values == 3 and p.n_runs == 3


def test_bad_input_is_a_clear_error():
    with pytest.raises(ConfigError, match="at least 3 grid values"):
        locate_peak([1.0, 2.0], [[1.0], [2.0]])
    with pytest.raises(ConfigError, match="at least 3 grid values"):
        locate_peak([1.0, 2.0, 3.0], [[1.0], [float("nan")], [2.0]])
    with pytest.raises(ConfigError, match="positive.*--linear"):
        locate_peak([1.0, 2.0, 3.0], [[0.0], [1.0], [0.5]])
    with pytest.raises(ValueError, match="distinct"):
        locate_peak([1.0, 1.0, 3.0], [[1.0], [2.0], [0.5]])


# ---- on a sweep directory -------------------------------------------------------------------------
SPEC = SWEEP_BASE + """
[sweep]
"adhesion.tau" = [10.0, 100.0, 1000.0]
"adhesion.sigma" = [0.5, 1.1]
seeds = [0, 1]
"""


def _fake_summary(directory, metric_of):
    """Write DIR/summary.csv for a planned sweep as analyse would, with metric values metric_of(tau, sigma, seed)."""
    keys, rows = sweep.read_manifest(directory)
    with open(directory / "summary.csv", "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["id", *keys, "seed", "D_diff", "beta", "dN_final", "psi6_final"])
        for r in rows:
            tau, sigma = r.values["adhesion.tau"], r.values["adhesion.sigma"]
            w.writerow([r.id, tau, sigma, r.seed, repr(float(metric_of(tau, sigma, r.seed))), 1.0, 0.0, 0.5])


def test_peaks_of_a_sweep_directory(tmp_path):
    spec = tmp_path / "spec.toml"
    spec.write_text(SPEC)
    d = tmp_path / "sw"
    sweep.plan(spec, d)
    # sigma 0.5: peak at 10^2.2; sigma 1.1: monotonic (largest at tau = 1000)
    _fake_summary(d, lambda tau, sigma, seed: log_parabola(tau, top=2.2) if sigma == 0.5 else 1e-5 * tau)
    rows = peaks(d, "adhesion.tau")
    by_sigma = {r["adhesion.sigma"]: r for r in rows}
    assert by_sigma[0.5]["interior"] and by_sigma[0.5]["estimate"] == pytest.approx(10 ** 2.2, rel=1e-9)
    assert by_sigma[0.5]["n_runs"] == 6 and by_sigma[0.5]["n_values"] == 3
    assert not by_sigma[1.1]["interior"] and by_sigma[1.1]["x_max"] == 1000.0
    first = (d / "peak.csv").read_bytes()
    text = first.decode().splitlines()
    assert text[0].startswith("along,metric,axes,adhesion.sigma,n_values,n_runs,x_max,interior,estimate")
    assert text[1].startswith("adhesion.tau,D_diff,log,0.5,3,6,100.0,true,")
    assert text[2].startswith("adhesion.tau,D_diff,log,1.1,3,6,1000.0,false,nan")
    peaks(d, "adhesion.tau")
    assert (d / "peak.csv").read_bytes() == first          # the bootstrap is seeded: same file
    # along sigma: only two values per curve -> every curve skipped -> one clear error
    with pytest.raises(ConfigError, match="no curve along adhesion.sigma.*at least 3 grid values"):
        peaks(d, "adhesion.sigma")
    with pytest.raises(ConfigError, match="does not sweep 'model.kappa'.*adhesion.tau, adhesion.sigma"):
        peaks(d, "model.kappa")
    with pytest.raises(ConfigError, match="metric 'msd'"):
        peaks(d, "adhesion.tau", "msd")


def test_peaks_needs_the_summary(tmp_path):
    spec = tmp_path / "spec.toml"
    spec.write_text(SPEC)
    sweep.plan(spec, tmp_path / "sw")
    with pytest.raises(FileNotFoundError, match="mpfield sweep analyse"):
        peaks(tmp_path / "sw", "adhesion.tau")


def test_cli_analyse_peak_on_real_runs(tmp_path):
    """Three tau x one sigma x one seed of a tiny tissue, run and analysed through the CLI."""
    spec = tmp_path / "spec.toml"
    spec.write_text(SPEC.replace('[0.5, 1.1]', '[1.1]').replace("seeds = [0, 1]", "seeds = [0]"))
    d = tmp_path / "sw"
    assert invoke("sweep", "plan", spec, "-d", d).exit_code == 0
    assert invoke("sweep", "run", d, "--jobs", "1", "--quiet").exit_code == 0
    r = invoke("sweep", "analyse", d, "--peak", "adhesion.tau")
    assert r.exit_code == 0, r.stderr
    with open(d / "summary.csv", newline="") as fh:
        D = {float(row["adhesion.tau"]): float(row["D_diff"]) for row in csv.DictReader(fh)}
    assert sorted(D) == [10.0, 100.0, 1000.0]
    expect = locate_peak(sorted(D), [[D[t]] for t in sorted(D)])        # the rule, on the files' numbers
    (row,) = list(csv.DictReader(open(d / "peak.csv", newline="")))
    assert float(row["x_max"]) == expect.x_max and (row["interior"] == "true") == expect.interior
    assert row["n_runs"] == "3" and row["p_interior"] == "nan"           # one seed: no bootstrap
    assert r.stdout.startswith("adhesion.sigma = 1.1: D_diff ") and "a single seed" in r.stdout
    bad = invoke("sweep", "analyse", d, "--peak", "adhesion.mean")
    assert bad.exit_code == 2 and "does not sweep 'adhesion.mean'" in bad.stderr


def test_lines_figure_marks_tau_star(tmp_path):
    pytest.importorskip("matplotlib")
    from mpfield.plotting.sweep import lines
    spec = tmp_path / "spec.toml"
    spec.write_text(SPEC)
    d = tmp_path / "sw"
    sweep.plan(spec, d)
    f = lambda tau, sigma, seed: log_parabola(tau, top=2.2) * (1 + 0.1 * seed) if sigma == 0.5 else 1e-5 * tau  # noqa: E731
    _fake_summary(d, f)
    with open(d / "summary_mean.csv", "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["adhesion.tau", "adhesion.sigma", "n_seeds", *[x for q in ("D_diff", "beta", "dN_final", "psi6_final")
                                                                   for x in (q, q + "_sem")]])
        for tau in (10.0, 100.0, 1000.0):
            for sigma in (0.5, 1.1):
                w.writerow([tau, sigma, 2, repr(float(f(tau, sigma, 0))), 0.0, 1.0, 0.0, 0.0, 0.0, 0.5, 0.0])
    def vlines(fig):
        ax = fig.axes[0]
        return [ln for ln in ax.get_lines() if ln.get_label().startswith(r"$\tau^*$")]
    assert vlines(lines(d)) == []                      # no peak.csv yet: nothing marked
    (row,) = [r for r in peaks(d, "adhesion.tau") if r["interior"]]
    (ln,) = vlines(lines(d))                           # sigma 1.1 is monotonic: one mark only
    assert ln.get_xdata()[0] == pytest.approx(row["estimate"])
    assert r"$\sigma$ = 0.5" in ln.get_label()
    # a peak file along another key or of another metric is not drawn on the D_diff(tau) panel
    good = (d / "peak.csv").read_text()
    (d / "peak.csv").write_text(good.replace("adhesion.tau,D_diff", "adhesion.tau,beta"))
    assert vlines(lines(d)) == []
    (d / "peak.csv").write_text(good.replace("adhesion.tau,D_diff", "adhesion.sigma,D_diff"))
    assert vlines(lines(d)) == []
    # the band of the bootstrap is drawn (seeds differ by 10 %, so it has a width)
    (d / "peak.csv").write_text(good)
    fig = lines(d)
    assert any(type(p).__name__ == "Rectangle" or type(p).__name__ == "Polygon" for p in fig.axes[0].patches)
    # re-analysing makes the peak file stale: analyse removes it, and nothing is marked
    sweep.analyse(d)
    assert not (d / "peak.csv").exists()
    # analysing again with nothing changed keeps a peak file located on this summary
    (d / "peak.csv").write_text(good)
    sweep.analyse(d)
    assert (d / "peak.csv").read_text() == good


def test_skipped_curves_are_warned_and_the_cli_prints_one_line_per_curve(tmp_path, monkeypatch, caplog):
    import mpfield.cli.sweep as sweep_cli
    spec = tmp_path / "spec.toml"
    spec.write_text(SPEC.replace('[10.0, 100.0, 1000.0]', '[10.0, 100.0, 1000.0, 10000.0]')
                    .replace('[0.5, 1.1]', '[0.5, 1.1, 1.5]'))
    d = tmp_path / "sw"
    sweep.plan(spec, d)
    def D(tau, sigma, seed):
        if sigma == 1.5:
            return float("nan") if tau > 100 else 1e-4           # two finite tau only: skipped
        return log_parabola(tau, top=2.4) * (1 + 0.2 * seed) if sigma == 0.5 else 1e-6 * tau
    _fake_summary(d, D)
    monkeypatch.setattr(sweep_cli, "analyse", lambda directory, keep=None: sweep.Summary([], [], [], []))
    with caplog.at_level("WARNING", logger="mpfield"):
        r = invoke("sweep", "analyse", d, "--peak", "adhesion.tau")
    assert r.exit_code == 0, r.output
    out = r.stdout.splitlines()
    assert len(out) == 2
    assert out[0].startswith("adhesion.sigma = 0.5: D_diff peaks at tau* = 2") and "bracket 10 .. 1000" in out[0]
    assert "interior maximum in" in out[0] and "8 runs" in out[0]
    assert out[1].startswith("adhesion.sigma = 1.1: D_diff is largest at the largest tau of the grid (10000)")
    assert any("skipped at adhesion.sigma=1.5" in m and "at least 3 grid values" in m for m in caplog.messages)
    usage = invoke("sweep", "analyse", d, "--metric", "beta")
    assert usage.exit_code == 2 and "only apply with --peak" in usage.stderr
    log_zero = invoke("sweep", "analyse", d, "--peak", "adhesion.tau", "--metric", "dN_final")
    assert log_zero.exit_code == 2 and "--linear" in log_zero.stderr
    assert invoke("sweep", "analyse", d, "--peak", "adhesion.tau", "--metric", "dN_final", "--linear").exit_code == 0


def test_the_peak_line_says_when_the_band_leaves_out_the_estimate():
    """The band is of the resamples with an interior maximum only, so it can leave out the estimate
    (tau* = 310, band [227, 305]); the line said nothing and read as an estimate outside its error bar."""
    from mpfield.cli.sweep import _boot_text
    r = {"interior": True, "estimate": 310.0, "lo": 227.0, "hi": 305.0, "p_interior": 0.51}
    assert _boot_text(r) == ("bootstrap 16-84 % [227, 305] of the resamples with an interior maximum, which leaves "
                             "out the estimate (poorly determined), interior maximum in 51 % of resamples")
    assert "leaves out" not in _boot_text(dict(r, estimate=250.0))
