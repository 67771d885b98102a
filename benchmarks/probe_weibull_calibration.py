"""Calibration of Weibull goodness-of-fit tests on voxel data drawn from a known law.

Each replicate draws n void sizes from a Weibull law in voxels (shape 0.6, scale 2
voxels), rounded to whole voxels and those under one voxel unseen, as
``isa_data.analysis.weibull_gof`` models voxel data, and asks three tests at 5 %:

* the valid test (``weibull_gof``: the discretised law fitted by maximum likelihood,
  the fit redone on every resample);
* the paper's naive KS (``fit_weibull(...).ks_pvalue``: continuous law fitted on the
  same tied data, asymptotic KS p-value);
* a parametric bootstrap of the paper's own statistic with the paper's continuous fit
  plugged in (resamples drawn from the fitted continuous law in voxels, rounded and
  truncated exactly as the data, refitted): the tempting shortcut.

A correct test accepts about 95 % of the time; with 200 replicates the central 99.9 %
binomial interval is [179, 198].

Usage (from the project root)::

    PYTHONPATH=$PWD python benchmarks/probe_weibull_calibration.py [--replicates 200]
        [--n 400] [--resamples 19]
"""

from __future__ import annotations

import argparse
import time

import numpy as np
from scipy import stats

from isa_data.analysis import fit_weibull, weibull_gof
from isa_data.analysis.weibull import _continuous_mle, _ks_continuous


def voxels(rng: np.random.Generator, n: int) -> np.ndarray:
    out = np.empty(0)
    while out.size < n:
        v = np.floor(2.0 * rng.weibull(0.6, 2 * n) + 0.5)
        out = np.concatenate((out, v[v >= 1]))
    return np.sort(out[:n])


def plug_in_pvalue(v: np.ndarray, rng: np.random.Generator, resamples: int) -> float:
    b, s = _continuous_mle(v)
    d = _ks_continuous(v, b, s)
    exceed = 0
    for _ in range(resamples):
        ua = (0.5 / s) ** b  # the fitted law in voxels, conditioned on v >= 1/2, rounded
        w = np.sort(np.floor(s * (ua + rng.standard_exponential(v.size)) ** (1 / b) + 0.5))
        bb, ss = _continuous_mle(w)
        exceed += _ks_continuous(w, bb, ss) >= d
    return (1 + exceed) / (resamples + 1)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--replicates", type=int, default=200)
    ap.add_argument("--n", type=int, default=400, help="voids per sample")
    ap.add_argument("--resamples", type=int, default=19)
    args = ap.parse_args()
    lo, hi = stats.binom.interval(0.999, args.replicates, 0.95)
    rng = np.random.default_rng(20150101)
    accepted = {"valid (weibull_gof)": 0, "naive KS (the paper's)": 0,
                "plug-in continuous bootstrap": 0}
    t0 = time.perf_counter()
    for r in range(args.replicates):
        v = voxels(rng, args.n)
        accepted["valid (weibull_gof)"] += weibull_gof(v, resamples=args.resamples,
                                                       seed=r).pvalue > 0.05
        accepted["naive KS (the paper's)"] += fit_weibull(v / v.max()).ks_pvalue > 0.05
        accepted["plug-in continuous bootstrap"] += plug_in_pvalue(
            v, rng, args.resamples) > 0.05
    print(f"{args.replicates} samples of {args.n} voids (Weibull 0.6, scale 2 voxels, "
          f"rounded), B = {args.resamples}, {time.perf_counter() - t0:.0f} s")
    print(f"a correct test accepts within [{lo:.0f}, {hi:.0f}] (99.9 % binomial interval)")
    for name, k in accepted.items():
        verdict = "calibrated" if lo <= k <= hi else "NOT calibrated"
        print(f"  {name:32s} accepted {k:3d}/{args.replicates}: {verdict}")


if __name__ == "__main__":
    main()
