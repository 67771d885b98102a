"""The Weibull goodness of fit valid for voxel data (isa_data.analysis.weibull).

Truth it is checked against: an independent slow maximum-likelihood fit of the
discretised law (scipy's Weibull survival function and Nelder-Mead), the calibration of
the test on 200 samples of a known law (it must reject a true law about 5 % of the time
at 5 %), its power against a wrong law, and its determinism.

Binomial tolerance of the calibration: with 200 independent samples of a true law and a
test of exact size 5 %, the number accepted is Binomial(200, 0.95); its central 99.9 %
interval is [179, 198] (scipy.stats.binom.interval(0.999, 200, 0.95)), so a correct
test leaves it once in a thousand seeds. With B = 19 resamples the Monte Carlo test
rejects exactly when no resample is as far from its fit as the data (p = 1/20): B + 1 a
multiple of 20 keeps the level exact, and the few resamples keep the test fast.
"""

from __future__ import annotations

import json

import numpy as np
import pytest
from scipy import optimize, stats

from isa_data.analysis import analyse, fit_weibull, weibull_gof
from isa_data.analysis import weibull as W
from isa_data.schema import voxel_dataset

REPLICATES = 200
ACCEPT_RANGE = (179, 198)  # binom.interval(0.999, 200, 0.95)


def rounded_weibull(rng: np.random.Generator, n: int, beta: float, scale: float,
                    min_voxels: int = 1) -> np.ndarray:
    """n whole voxel counts: a continuous Weibull law (voxels) rounded, those >= m kept."""
    out = np.empty(0)
    while out.size < n:
        v = np.floor(scale * rng.weibull(beta, 2 * n) + 0.5)
        out = np.concatenate((out, v[v >= min_voxels]))
    return out[:n]


def test_binomial_tolerance_is_what_the_docstring_says() -> None:
    assert tuple(stats.binom.interval(0.999, REPLICATES, 0.95)) == ACCEPT_RANGE


@pytest.mark.parametrize(("beta", "scale", "m"), [(0.6, 2.0, 1), (0.4, 1.0, 1), (1.5, 10.0, 1),
                                                  (0.6, 2.0, 4)])
def test_discrete_fit_is_the_maximum_likelihood_of_the_rounded_truncated_law(beta, scale, m):
    v = rounded_weibull(np.random.default_rng(11), 5000, beta, scale, m)
    t = weibull_gof(v, min_voxels=m, resamples=1)
    k, c = np.unique(v, return_counts=True)
    a = m - 0.5

    def nll(p):  # independent: scipy's survival function, probabilities by difference
        b, s = np.exp(p)
        sf = stats.weibull_min(b, scale=s).sf
        return -(c * np.log(sf(k - 0.5) - sf(k + 0.5))).sum() + v.size * np.log(sf(a))

    ref = optimize.minimize(nll, [0.0, 0.0], method="Nelder-Mead",
                            options={"xatol": 1e-10, "fatol": 1e-12, "maxiter": 4000})
    b_ref, s_ref = np.exp(ref.x)
    assert t.beta == pytest.approx(b_ref, rel=1e-6)
    assert t.scale == pytest.approx(s_ref, rel=1e-5)
    assert t.theta == pytest.approx(s_ref / v.max(), rel=1e-5)
    assert t.beta == pytest.approx(beta, rel=0.15)  # and it finds the latent law


def test_calibrated_on_a_known_law_discretised_as_voxels() -> None:
    rng = np.random.default_rng(20150101)
    accepted = naive = 0
    for r in range(REPLICATES):
        v = rounded_weibull(rng, 300, 0.6, 2.0)
        accepted += weibull_gof(v, resamples=19, seed=r).pvalue > 0.05
        naive += fit_weibull(v / v.max()).ks_pvalue > 0.05
    assert ACCEPT_RANGE[0] <= accepted <= ACCEPT_RANGE[1], accepted
    # The paper's naive KS rejects the very law the data come from, on every sample.
    assert naive <= 10, naive


def test_calibrated_with_small_voids_left_out() -> None:
    rng = np.random.default_rng(7)
    accepted = sum(
        weibull_gof(rounded_weibull(rng, 300, 0.6, 2.0, 3), min_voxels=3, resamples=19,
                    seed=r).pvalue > 0.05
        for r in range(REPLICATES)
    )
    assert ACCEPT_RANGE[0] <= accepted <= ACCEPT_RANGE[1], accepted


def test_calibrated_on_a_known_continuous_law() -> None:
    rng = np.random.default_rng(3)
    accepted = naive = 0
    for r in range(REPLICATES):
        x = 0.05 * rng.weibull(0.6, 200)
        accepted += weibull_gof(x, discrete=False, resamples=19, seed=r).pvalue > 0.05
        naive += fit_weibull(x).ks_pvalue > 0.05
    assert ACCEPT_RANGE[0] <= accepted <= ACCEPT_RANGE[1], accepted
    assert naive >= 198  # with fitted parameters the naive test hardly ever rejects


def test_rejects_a_wrong_law() -> None:
    rng = np.random.default_rng(5)
    v = np.floor(np.exp(rng.normal(1.0, 0.4, 3000)) + 0.5)  # rounded lognormal
    assert weibull_gof(v[v >= 1], resamples=39, seed=0).pvalue <= 0.05
    x = rng.uniform(0.5, 1.0, 500)
    assert weibull_gof(x, discrete=False, resamples=39, seed=0).pvalue <= 0.05


def test_deterministic_from_its_seed_and_invariant_to_the_scale() -> None:
    v = rounded_weibull(np.random.default_rng(2), 800, 0.7, 3.0)
    a, b = weibull_gof(v, resamples=49, seed=4), weibull_gof(v, resamples=49, seed=4)
    assert a == b
    x = 0.1 * np.random.default_rng(3).weibull(0.8, 300)
    c1 = weibull_gof(x, discrete=False, resamples=19, seed=1)
    c2 = weibull_gof(1000 * x, discrete=False, resamples=19, seed=1)
    assert c1.pvalue == c2.pvalue
    assert c1.statistic == pytest.approx(c2.statistic, rel=1e-9)
    assert c1.theta == pytest.approx(c2.theta, rel=1e-9)


def test_discrete_draws_follow_the_law() -> None:
    # The grouped multinomial-plus-tail sampler against the law's own probabilities.
    b, s, m = 0.5, 2.0, 2
    gamma = W._to_working(b, s, m - 0.5)[1]
    g = W._draw_discrete(np.random.default_rng(0), 200_000, b, gamma, m)
    assert g.c.sum() == 200_000 and g.k.min() >= m and np.all(np.diff(g.k) > 0)
    sf = stats.weibull_min(b, scale=s).sf
    for k in (2, 3, 10, 100):
        want = (sf(k - 0.5) - sf(k + 0.5)) / sf(m - 0.5)
        got = g.c[g.k == k].sum() / 200_000
        assert got == pytest.approx(want, abs=4 * np.sqrt(want / 200_000) + 1e-6)
    tail = (sf(5000.5) / sf(m - 0.5), g.c[g.k > 5000].sum() / 200_000)  # beyond the bins
    assert tail[1] == pytest.approx(tail[0], abs=4 * np.sqrt(tail[0] / 200_000))


def test_heavy_tails_reach_the_pareto_edge() -> None:
    # Sizes from a power law (the percolating void among many small ones) drive the
    # fit to the family's edge b = 0; the test still runs and is deterministic.
    rng = np.random.default_rng(8)
    v = np.floor(0.5 * np.exp(rng.standard_exponential(3000) / 0.6) + 0.5)
    t = weibull_gof(v[v >= 1], resamples=19, seed=0)
    assert t.beta < 0.02 and np.isfinite(t.pvalue)


def test_refuses_bad_input() -> None:
    with pytest.raises(ValueError, match="whole voxel counts"):
        weibull_gof([0.5, 1.0, 2.0])
    with pytest.raises(ValueError, match="resamples"):
        weibull_gof([1, 2, 3], resamples=0)
    with pytest.raises(ValueError, match="min_voxels"):
        weibull_gof([1, 2, 3], min_voxels=0)
    with pytest.raises(ValueError, match="discrete=True"):
        weibull_gof([0.1, 0.2, 0.3], discrete=False, min_voxels=2)
    with pytest.raises(ValueError, match="positive"):
        weibull_gof([0, 1, 2])
    assert np.isnan(weibull_gof([1, 1, 2, 2]).pvalue)  # two sizes: the fit is undefined
    assert weibull_gof([1, 1, 2, 2]).n == 4


def test_analyse_reports_both_tests_and_records_the_protocol() -> None:
    rng = np.random.default_rng(1)
    void = rng.random((12, 20, 20)) < 0.3
    c = np.arange(20) * 0.5
    ds = voxel_dataset(void, np.ones_like(void), z=c[:12], y=c, x=c)
    out = analyse(ds, weibull_resamples=39, weibull_seed=3)
    opts = json.loads(out.attrs["analysis_options"])
    assert opts["weibull_resamples"] == 39 and opts["weibull_seed"] == 3
    assert opts["weibull_min_voxels"] == 1 and "bootstrap" in opts["weibull_test"]
    assert "invalid for tied voxel data" in out["weibull_ks_pvalue_naive"].attrs["long_name"]
    voxels = out["void_voxels"].values
    want = weibull_gof(voxels, resamples=39, seed=3)
    assert float(out["weibull_ks_pvalue"]) == want.pvalue
    assert float(out["weibull_discrete_beta"]) == want.beta
    naive = fit_weibull(out["void_lambda"].values)
    assert float(out["weibull_ks_pvalue_naive"]) == naive.ks_pvalue
    assert float(out["weibull_beta"]) == naive.beta
    assert int(out["void_points"]) == void.sum()
    assert float(out["largest_void_share"]) == voxels.max() / void.sum()
    again = analyse(ds, weibull_resamples=39, weibull_seed=3)
    assert float(again["weibull_ks_pvalue"]) == float(out["weibull_ks_pvalue"])
    # Leaving the smallest voids out of the fit, recorded; lambda keeps the table's V_max.
    big = analyse(ds, weibull_min_voxels=3, weibull_resamples=19)
    assert json.loads(big.attrs["analysis_options"])["weibull_min_voxels"] == 3
    assert int(big["weibull_beta"].attrs["voids_fitted"]) == int((voxels >= 3).sum())
    assert float(big["weibull_beta"]) == fit_weibull(
        out["void_lambda"].values[voxels >= 3]).beta
    none = analyse(ds, weibull_test="none")
    assert np.isnan(float(none["weibull_ks_pvalue"]))
    assert json.loads(none.attrs["analysis_options"])["weibull_test"] == "none"
    with pytest.raises(ValueError, match="weibull_min_voxels"):
        analyse(ds, min_void_voxels=2, weibull_min_voxels=1)
    with pytest.raises(ValueError, match="weibull_test"):
        analyse(ds, weibull_test="ks")


def test_each_sample_draws_its_own_bootstrap_seed() -> None:
    """Members of a study run independent tests: the default seed comes from the sample's
    own seed (the same sample, the same seed), and 0 for a sample without one."""
    rng = np.random.default_rng(2)
    void = rng.random((10, 16, 16)) < 0.3
    c = np.arange(16) * 0.5
    base = voxel_dataset(void, np.ones_like(void), z=c[:10], y=c, x=c)

    def seed_of(ds):
        return json.loads(analyse(ds, weibull_resamples=9).attrs["analysis_options"])[
            "weibull_seed"]

    a, b = base.copy(), base.copy()
    a.attrs.update(seed_entropy="20150101", seed_spawn_key="[0, 1]")
    b.attrs.update(seed_entropy="20150101", seed_spawn_key="[0, 2]")
    assert seed_of(base) == 0
    assert seed_of(a) != seed_of(b)
    assert seed_of(a) == seed_of(a.copy())
    explicit = analyse(a, weibull_resamples=9, weibull_seed=5)
    assert json.loads(explicit.attrs["analysis_options"])["weibull_seed"] == 5
    with pytest.raises(ValueError, match="weibull_seed"):
        analyse(a, weibull_seed=-1)
