"""Two-parameter Weibull fit of the relative void sizes lambda = V / V_max.

The paper fits f(l) = (beta/theta) (l/theta)^(beta-1) exp(-(l/theta)^beta) by maximum
likelihood and checks it with the Kolmogorov-Smirnov test at 5 %. The MLE is found on
the profile likelihood: for a shape beta the best scale is theta = mean(l^beta)^(1/beta),
and beta solves

    g(beta) = sum(l^beta ln l) / sum(l^beta) - 1/beta - mean(ln l) = 0,

g being increasing in beta, so a bracketing root finder is safe. This is the same
estimate as ``scipy.stats.weibull_min.fit(l, floc=0)``, only faster and deterministic.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

__all__ = ["WeibullFit", "fit_weibull"]


class WeibullFit(NamedTuple):
    """Result of :func:`fit_weibull` (NaN fields when the fit is undefined)."""

    beta: float
    theta: float
    ks_statistic: float
    ks_pvalue: float
    n: int


def fit_weibull(values: np.ndarray) -> WeibullFit:
    """Maximum-likelihood shape beta and scale theta of a Weibull law, with a KS test.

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
    scale = x.max()
    y = x / scale  # in (0, 1]: powers never overflow
    ly = np.log(y)
    mean_ly = ly.mean()

    def g(log_b: float) -> float:
        b = np.exp(log_b)
        w = y**b
        return float((w * ly).sum() / w.sum() - 1.0 / b - mean_ly)

    lo, hi = np.log(1e-3), np.log(1e3)
    while g(lo) > 0 and lo > -50:
        lo -= 2.0
    while g(hi) < 0 and hi < 50:
        hi += 2.0
    # scipy.optimize and scipy.stats take most of a second to import: only on use, so
    # that commands that never fit (study status, generate) start fast.
    from scipy import optimize, stats

    beta = float(np.exp(optimize.brentq(g, lo, hi, xtol=1e-12, rtol=1e-12)))
    theta = float(scale * np.mean(y**beta) ** (1.0 / beta))
    ks = stats.kstest(x, "weibull_min", args=(beta, 0.0, theta))
    return WeibullFit(beta, theta, float(ks.statistic), float(ks.pvalue), int(x.size))
