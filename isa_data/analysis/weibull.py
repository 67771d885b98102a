"""Two-parameter Weibull law of the relative void sizes lambda = V / V_max, and its test.

The paper fits f(l) = (beta/theta) (l/theta)^(beta-1) exp(-(l/theta)^beta) by maximum
likelihood and checks it with the Kolmogorov-Smirnov test at 5 %. :func:`fit_weibull`
does exactly that (the paper's protocol). The MLE is found on the profile likelihood:
for a shape beta the best scale is theta = mean(l^beta)^(1/beta), and beta solves

    g(beta) = sum(l^beta ln l) / sum(l^beta) - 1/beta - mean(ln l) = 0,

g being increasing in beta, so a bracketing root finder is safe. This is the same
estimate as ``scipy.stats.weibull_min.fit(l, floc=0)``, only faster and deterministic.

Why the paper's KS p-value is not a test on voxel data
------------------------------------------------------
The KS p-value assumes a continuous law fixed in advance. Here the law is fitted on the
same data (which alone makes the p-value far too large, Lilliefors' point), and the
data are whole numbers of voxels: 60 to 80 % of a sample's voids are single voxels, all
tied at the smallest lambda. The empirical CDF jumps there by most of its height, a
continuous CDF cannot, so the KS distance stays of order 0.1 - 0.5 however many voids
there are, and the p-value falls to 1e-100 for a law that is perfectly Weibull before
it is sampled on the grid. :func:`weibull_gof` replaces it with a test that is valid
for such data (and for continuous data as well).

The valid test (:func:`weibull_gof`)
------------------------------------
Model. A void has a latent volume v (in voxels) from a Weibull law of shape beta and
scale s; on the grid it shows as V = round(v) voxels (bins [k - 1/2, k + 1/2)): the
number of grid points in a body of volume v has mean v, so rounding is the
deterministic discretisation with the right size, and a void of under half a voxel
is seen as nothing. Only voids with V >= m enter the fit (m = ``min_voxels``; 1, the
default, keeps every void seen, as the paper), so the law is conditioned on v >= m - 1/2
(left truncation: the likelihood of a void is P(V = k) / P(V >= m)). Ceiling instead of
rounding would give every latent void, however small, one voxel; with beta < 1 the
Weibull density is infinite at 0, and that would pile onto V = 1 a mass that sampling
never produces.

Fit. beta and s are the maximum-likelihood estimates of that discretised, truncated law
(Newton's method on the grouped counts, from the continuous MLE). In lambda units the
scale is theta = s / V_max.

Statistic. The KS distance between the empirical CDF of the voxel counts and the CDF of
the fitted discretised law, sup_k |F_n(k) - F(k)| over the whole numbers k >= m. Unlike
the paper's distance it tends to 0 under the null as the number of voids grows, so the
test is consistent; it is the same whether computed on V or on lambda = V / V_max (a
common rescaling of the values and of the law's scale).

p-value (parametric bootstrap). B resamples of n voids are drawn from the fitted law,
discretised and truncated exactly as the data (whole voxels in bins of one voxel, at
least m); each resample is refitted, its distance computed the same way, and
p = (1 + #{D* >= D}) / (B + 1). A resample's lambdas are V* / V*_max with its own
largest void: that is why resamples are drawn and fitted in voxels, where the grid is
the same one voxel for all, and not in lambda, whose grid 1/V_max changes from sample
to sample. The fitted law's parameters are not known in advance, and the bootstrap
carries their estimation into the null distribution: the test rejects a true null at
its level (about 5 % of the time at 5 %, checked in the tests on 200 samples of a known
law), which the paper's p-value does not. With B + 1 a multiple of 20 (B = 19, 39, 199,
...) the 5 % level is exact up to the approximation of the parameters. For continuous
data (``discrete=False``) the same bootstrap with the continuous law is Lilliefors'
test for the Weibull law; its null distribution does not depend on beta or theta.

The random stream is ``numpy.random.default_rng(seed)``: one seed gives one p-value, on
any machine and thread count, so that an analysis stays bit-reproducible.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

__all__ = ["WeibullFit", "WeibullTest", "fit_weibull", "weibull_gof"]


class WeibullFit(NamedTuple):
    """Result of :func:`fit_weibull` (NaN fields when the fit is undefined).

    ``ks_statistic`` and ``ks_pvalue`` are the paper's naive KS test against the law
    fitted on the same data: not a valid test for voxel data (see the module notes).
    """

    beta: float
    theta: float
    ks_statistic: float
    ks_pvalue: float
    n: int


class WeibullTest(NamedTuple):
    """Result of :func:`weibull_gof` (NaN fields when the fit is undefined).

    Attributes
    ----------
    beta : float
        Shape of the fitted (for voxel data: latent, discretised) Weibull law.
    theta : float
        Its scale relative to the largest value (lambda units: s / V_max).
    scale : float
        Its scale in the units of the values (voxels for voxel data).
    statistic : float
        KS distance of the data to the fitted law.
    pvalue : float
        Parametric-bootstrap p-value, (1 + #{D* >= D}) / (resamples + 1).
    n : int
        Values that entered the fit (those >= ``min_voxels`` for voxel data).
    resamples : int
    discrete : bool
    min_voxels : int
        Smallest void size entering the fit (1 for continuous data).
    seed : int
    """

    beta: float
    theta: float
    scale: float
    statistic: float
    pvalue: float
    n: int
    resamples: int
    discrete: bool
    min_voxels: int
    seed: int


def _continuous_mle(y: np.ndarray, w: np.ndarray | None = None) -> tuple[float, float]:
    """Weibull MLE (beta, scale) of positive values ``y`` with weights ``w`` (counts).

    Needs at least two distinct values. Solved on the profile likelihood (module notes).
    """
    scale = float(y.max())
    y = y / scale  # in (0, 1]: powers never overflow
    ly = np.log(y)
    w = np.ones_like(y) if w is None else w.astype(np.float64)
    mean_ly = float((w * ly).sum() / w.sum())
    wly = w * ly

    def g(log_b: float) -> float:
        yb = y ** np.exp(log_b)
        return float((wly * yb).sum() / (w * yb).sum() - np.exp(-log_b) - mean_ly)

    lo, hi = np.log(1e-3), np.log(1e3)
    while g(lo) > 0 and lo > -50:
        lo -= 2.0
    while g(hi) < 0 and hi < 50:
        hi += 2.0
    # scipy.optimize takes a while to import: only on use, so that commands that never
    # fit (study status, generate) start fast.
    from scipy import optimize

    beta = float(np.exp(optimize.brentq(g, lo, hi, xtol=1e-12, rtol=1e-12)))
    return beta, float(scale * ((w * y**beta).sum() / w.sum()) ** (1.0 / beta))


def _ks_continuous(x_sorted: np.ndarray, beta: float, scale: float) -> float:
    """KS distance of sorted values to the Weibull CDF (the textbook two-sided D_n)."""
    n = x_sorted.size
    cdf = -np.expm1(-((x_sorted / scale) ** beta))
    i = np.arange(1, n + 1)
    return float(max((i / n - cdf).max(), (cdf - (i - 1) / n).max()))


def fit_weibull(values: np.ndarray) -> WeibullFit:
    """Maximum-likelihood shape beta and scale theta of a Weibull law, with a naive KS test.

    This is the paper's protocol. Its KS p-value is kept for comparison with the paper
    only: against a law fitted on the same data it is optimistic, and on voxel data
    (tied whole-voxel values) it is not a test at all; use :func:`weibull_gof`.

    Parameters
    ----------
    values : array_like of positive floats
        Samples (here the void lambdas). Needs at least 2 values that are not all equal;
        otherwise every field is NaN.

    Returns
    -------
    WeibullFit
        ``ks_pvalue`` is that of the KS test against the fitted law (parameters
        estimated from the same data, as the paper did, so the p-value is optimistic).

    Examples
    --------
    >>> import numpy as np
    >>> x = np.random.default_rng(0).weibull(0.8, 5000) * 0.1
    >>> f = fit_weibull(x)
    >>> round(f.beta, 1), round(f.theta, 2)
    (0.8, 0.1)
    """
    x = np.asarray(values, dtype=np.float64).ravel()
    if x.size and (not np.all(np.isfinite(x)) or np.any(x <= 0)):
        raise ValueError("Weibull values must be finite and positive (void sizes are).")
    nan = float("nan")
    if x.size < 2 or np.all(x == x[0]):
        return WeibullFit(nan, nan, nan, nan, int(x.size))
    beta, theta = _continuous_mle(x)
    from scipy import stats

    ks = stats.kstest(x, "weibull_min", args=(beta, 0.0, theta))
    return WeibullFit(beta, theta, float(ks.statistic), float(ks.pvalue), int(x.size))


# ------------------------------------------------------------ the discretised law
class _Grouped(NamedTuple):
    """Voxel counts as distinct values k (sorted) with their multiplicities c."""

    k: np.ndarray
    c: np.ndarray
    n: int


def _group(v: np.ndarray) -> _Grouped:
    k, c = np.unique(v, return_counts=True)
    return _Grouped(k.astype(np.float64), c.astype(np.float64), int(v.size))


# The truncated law in working parameters (b, gamma). Conditioned on v >= a, the Weibull
# survival is exp(-G(v)) with G(v) = (v/s)^b - (a/s)^b = c E_b(ln(v/a)), where
# c = b (a/s)^b = exp(gamma) and E_b(t) = (e^(bt) - 1) / b. As b -> 0 at fixed c this
# tends to c ln(v/a): a Pareto law of exponent c, the edge of the family, which sizes
# with a heavier tail than any Weibull law reach (a percolating void of a million voxels
# among thousands of single voxels: cluster sizes near percolation follow a power law).
# (b, gamma) are smooth through b = 0, so the fit can stop on that edge (b = 0) instead
# of crawling towards it while s = a (b/c)^(1/b) underflows.


def _expo(t: np.ndarray, b: float) -> np.ndarray:
    """E_b(t) = expm1(b t) / b (t itself on the edge b = 0)."""
    return np.expm1(b * t) / b if b > 0 else np.array(t, dtype=np.float64)


def _loglik(b: float, gamma: float, g: _Grouped, a: float):
    """(log-likelihood, gradient, Hessian) of the rounded, truncated law in (b, gamma).

    A void of k voxels has latent volume in [k - 1/2, k + 1/2); with A = G(k - 1/2),
    B = G(k + 1/2) its log-likelihood is -A + ln(1 - e^-(B - A)). Compiled (numba):
    imported here, so that importing this module stays light.
    """
    from ._weibull_kernels import loglik

    return loglik(g.k, g.c, a, b, gamma)


def _discrete_mle(g: _Grouped, a: float, start: tuple[float, float],
                  max_iter: int = 100) -> tuple[float, float]:
    """(b, gamma) maximising the discretised likelihood over b >= 0: damped Newton.

    Levenberg-Marquardt damping keeps every step uphill where the likelihood is not
    concave; on the edge b = 0, when the likelihood would rise for b < 0, only gamma
    moves (the Pareto law's exponent). The iteration cap makes the result a
    deterministic function of the data in every case, which is all the bootstrap needs.
    """
    b, gamma = start
    ll, grad, hess = _loglik(b, gamma, g, a)
    damping = 0.0
    for _ in range(max_iter):
        edge = b == 0.0 and grad[0] <= 0.0
        while True:
            if edge:
                h = -hess[1, 1] * (1.0 + damping) + 1e-300
                step = np.array([0.0, grad[1] / h])
            else:
                m = -hess + damping * np.diag(np.abs(np.diag(hess)) + 1e-12)
                try:
                    step = np.linalg.solve(m, grad)
                except np.linalg.LinAlgError:
                    step = np.array([np.nan, np.nan])
            if np.all(np.isfinite(step)):
                nb, ng = max(b + step[0], 0.0), gamma + step[1]
                new = _loglik(nb, ng, g, a)[0]
                if np.isfinite(new) and new >= ll - 1e-12 * abs(ll):
                    break
            damping = 1e-3 if damping == 0.0 else damping * 10.0
            if damping > 1e12:
                return b, gamma
        damping = damping / 10.0 if damping > 1e-6 else 0.0
        done = abs(nb - b) <= 1e-10 * max(1.0, b) and abs(ng - gamma) <= 1e-10 * max(
            1.0, abs(gamma))
        b, gamma = float(nb), float(ng)
        ll, grad, hess = _loglik(b, gamma, g, a)
        if done:
            break
    return b, gamma


def _to_working(beta: float, scale: float, a: float) -> tuple[float, float]:
    """(beta, s) -> (b, gamma): c = b (a/s)^b."""
    return beta, float(np.log(beta) + beta * np.log(a / scale))


def _scale(b: float, gamma: float, a: float) -> float:
    """s = a (b / c)^(1/b); 0 on the Pareto edge (b = 0)."""
    return float(a * np.exp((np.log(b) - gamma) / b)) if b > 0 else 0.0


def _discrete_cdf(k: np.ndarray, b: float, gamma: float, a: float) -> np.ndarray:
    """P(V <= k | V >= m) of the rounded, truncated law (a = m - 1/2)."""
    return -np.expm1(-np.exp(gamma) * _expo(np.log((k + 0.5) / a), b))


def _ks_discrete(g: _Grouped, b: float, gamma: float, a: float, m: int) -> float:
    """sup over whole k >= m of |F_n(k) - F(k)|.

    Between two observed sizes F_n is flat and F rises, so the supremum is reached at an
    observed size or one below the next: those are the only points evaluated.
    """
    fn = np.cumsum(g.c) / g.n
    before = np.concatenate(([0.0], fn[:-1]))
    d = np.abs(fn - _discrete_cdf(g.k, b, gamma, a)).max()
    below = g.k - 1 >= m
    if below.any():
        d = max(d, np.abs(before[below] - _discrete_cdf(g.k[below] - 1, b, gamma, a)).max())
    return float(d)


#: Largest ln(size / a) a resample may draw (sizes stay finite floats on the Pareto edge).
_LOG_SIZE_CAP = 700.0
_BINS = 4096  # sizes drawn as one multinomial; larger ones one by one


def _inverse_t(x: np.ndarray | float, b: float, c: float) -> np.ndarray:
    """t = ln(v/a) with G(v) = x: log1p(b x / c) / b (x / c on the edge b = 0)."""
    return np.log1p(b * x / c) / b if b > 0 else np.asarray(x) / c


def _draw_discrete(rng: np.random.Generator, n: int, b: float, gamma: float, m: int) -> _Grouped:
    """n voids of the rounded law conditioned on V >= m, grouped by size.

    Sizes up to K (where the tail holds 1/1000 of the mass, at most 4096 bins) are drawn
    as one multinomial; the few in the tail are drawn one by one from the truncated law
    (inverse CDF: G(v) = G(K + 1/2) + E, E standard exponential) and rounded. Exact,
    and the cost does not grow with n.
    """
    a = m - 0.5
    c = float(np.exp(gamma))
    t_top = min(float(_inverse_t(np.log(1000.0), b, c)), np.log((m + _BINS) / a))
    kmax = int(max(np.ceil(a * np.exp(t_top) - 0.5), m))
    ks = np.arange(m, kmax + 1, dtype=np.float64)
    edges = np.append(ks - 0.5, kmax + 0.5)
    surv = np.exp(-c * _expo(np.log(edges / a), b))
    p = np.append(-np.diff(surv), surv[-1])
    p[0] = max(0.0, 1.0 - p[1:].sum())  # sum exactly 1 for numpy's check
    counts = rng.multinomial(n, p)
    in_tail = int(counts[-1])
    kept = counts[:-1] > 0
    k, cnt = ks[kept], counts[:-1][kept].astype(np.float64)
    if in_tail:
        g_top = c * float(_expo(np.array([np.log((kmax + 0.5) / a)]), b)[0])
        t = _inverse_t(g_top + rng.standard_exponential(in_tail), b, c)
        v = a * np.exp(np.minimum(t, _LOG_SIZE_CAP))
        tk, tc = np.unique(np.maximum(np.floor(v + 0.5), kmax + 1), return_counts=True)
        k, cnt = np.concatenate((k, tk)), np.concatenate((cnt, tc.astype(np.float64)))
    return _Grouped(k, cnt, n)


def weibull_gof(
    values: np.ndarray,
    *,
    discrete: bool = True,
    min_voxels: int = 1,
    resamples: int = 199,
    seed: int = 0,
) -> WeibullTest:
    """Weibull goodness of fit valid for voxel data: a parametric bootstrap of KS.

    The fit is redone on every resample, and resamples are discretised exactly as the
    data (see the module notes for the model, the statistic and why).

    Parameters
    ----------
    values : array_like
        With ``discrete=True`` (default): the voids' sizes in whole voxels (the
        ``void_voxels`` of :func:`isa_data.analyse`); values under ``min_voxels`` are
        left out. With ``discrete=False``: positive continuous values (lambda or
        volumes of continuous bodies); the test is then Lilliefors' for the Weibull law.
    discrete : bool
        Whether the values are whole voxel counts.
    min_voxels : int
        Smallest void that enters the fit (default 1: every void seen, as the paper).
        The law is conditioned on it (truncated likelihood), not merely cut. Larger
        values leave out the smallest voids, whose counts depend most on how the grid
        met them, at the cost of fewer voids. Only for ``discrete=True``.
    resamples : int
        Bootstrap resamples B (default 199: the p-value in steps of 1/200, and the 5 %
        level exact in Monte Carlo terms). The cost is about 1 ms per resample for voxel
        data of any size (resamples are drawn grouped by size).
    seed : int
        Seed of the resamples' random stream (``numpy.random.default_rng(seed)``).

    Returns
    -------
    WeibullTest
        NaN fields if fewer than 2 values enter the fit or they are all equal (3
        distinct sizes are needed for voxel data: a 2-parameter discrete law fits 2
        exactly, and the maximum is then at infinity).

    Examples
    --------
    Sizes of a known Weibull law, sampled on a grid, are accepted; the paper's naive
    test rejects the same data:

    >>> import numpy as np
    >>> rng = np.random.default_rng(3)
    >>> v = np.floor(2.0 * rng.weibull(0.6, 4000) + 0.5)
    >>> voxels = v[v >= 1]
    >>> t = weibull_gof(voxels, resamples=99, seed=1)
    >>> round(t.beta, 1), t.pvalue > 0.05
    (0.6, True)
    >>> fit_weibull(voxels / voxels.max()).ks_pvalue < 1e-10
    True
    """
    if int(resamples) != resamples or resamples < 1:
        raise ValueError(f"resamples must be a whole number >= 1; got {resamples!r}.")
    if int(min_voxels) != min_voxels or min_voxels < 1:
        raise ValueError(f"min_voxels must be a whole number >= 1; got {min_voxels!r}.")
    if not discrete and min_voxels != 1:
        raise ValueError(
            f"min_voxels={min_voxels!r} applies to voxel counts only; pass discrete=True, "
            "or leave small values out of continuous data yourself."
        )
    resamples, min_voxels, seed = int(resamples), int(min_voxels), int(seed)
    x = np.asarray(values, dtype=np.float64).ravel()
    if x.size and (not np.all(np.isfinite(x)) or np.any(x <= 0)):
        raise ValueError("Weibull values must be finite and positive (void sizes are).")
    if discrete and np.any(x != np.round(x)):
        raise ValueError(
            "discrete=True needs whole voxel counts (void_voxels), not lambda or volumes; "
            "pass the counts, or discrete=False for continuous values."
        )
    if discrete:
        x = x[x >= min_voxels]
    nan = float("nan")
    distinct = np.unique(x).size
    if x.size < 2 or distinct < (3 if discrete else 2):
        return WeibullTest(nan, nan, nan, nan, nan, int(x.size), resamples, discrete,
                           min_voxels, seed)
    rng = np.random.default_rng(seed)
    n = x.size
    if discrete:
        a = min_voxels - 0.5
        data = _group(x)
        start = _to_working(*_continuous_mle(data.k, data.c), a)
        beta, gamma = _discrete_mle(data, a, start)
        stat = _ks_discrete(data, beta, gamma, a, min_voxels)
        exceed = 0
        for _ in range(resamples):
            g = _draw_discrete(rng, n, beta, gamma, min_voxels)
            b, gm = _discrete_mle(g, a, (beta, gamma))
            exceed += _ks_discrete(g, b, gm, a, min_voxels) >= stat
        scale = _scale(beta, gamma, a)
    else:
        xs = np.sort(x)
        beta, scale = _continuous_mle(xs)
        stat = _ks_continuous(xs, beta, scale)
        exceed = 0
        for _ in range(resamples):
            v = np.sort(scale * rng.standard_exponential(n) ** (1.0 / beta))
            v = np.maximum(v, np.finfo(np.float64).tiny)
            b, s = _continuous_mle(v)
            exceed += _ks_continuous(v, b, s) >= stat
    return WeibullTest(float(beta), float(scale / x.max()), float(scale), stat,
                       (1.0 + exceed) / (resamples + 1.0), int(n), resamples, discrete,
                       min_voxels, seed)
