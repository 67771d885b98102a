"""Calibrate virtual samples to a scan's air void content (``--match-air-voids``).

The generator's control is the planar void ratio ``target_pvr`` of each packing plane;
the air void content of the stacked 3-d sample rises with it but is not equal to it
(planes overlap by ``mu``). :func:`match_air_voids` finds the ``target_pvr`` whose
sample has the wanted air void content by a bracketed secant search (Illinois
variant of regula falsi), every trial with the *same* seeds: common random numbers
make the trials differ only through ``target_pvr``, so the search sees a nearly
monotone curve instead of sample-to-sample noise; each trial averages a few pilot
samples so that the curve is the ensemble's rather than one seed's. The ensemble
is then generated with fresh seeds, and its spread is the method's own.
"""

from __future__ import annotations

import math
import warnings
from typing import Any

import xarray as xr

from ..params import ISAParams

__all__ = ["match_air_voids", "virtual_ensemble"]


def _air_voids(params: ISAParams, seed: int, threads: int | None) -> tuple[float, int]:
    """Air voids of one trial sample and how many planes stopped short of the PVR."""
    from ..generate import generate
    from ..packing import PackingWarning

    # A plane that cannot reach a low target PVR only stops early; for the search that
    # is part of the curve, so the warnings are counted instead of shown.
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", PackingWarning)
        av = float(generate(params, seed=seed, threads=threads)["air_voids"])
    return av, sum(issubclass(w.category, PackingWarning) for w in caught)


def match_air_voids(
    target: float,
    params: ISAParams,
    *,
    seed: int = 0,
    pilots: int = 3,
    tol: float = 0.002,
    max_iter: int = 12,
    bounds: tuple[float, float] = (0.15, 0.85),
    threads: int | None = None,
) -> tuple[ISAParams, dict[str, Any]]:
    """The parameters, with ``target_pvr`` set, whose sample has ``target`` air voids.

    Parameters
    ----------
    target : float
        Wanted air void content (0 to 1), e.g. a scan's ``air_voids``.
    params : ISAParams
        Everything else of the virtual samples (domain, eps, mu, ...).
    seed : int
        First seed of the trial samples; every trial uses the same seeds.
    pilots : int
        Samples per trial (seeds ``seed`` to ``seed + pilots - 1``), averaged: one
        seed's curve can sit a standard deviation away from the ensemble's.
    tol : float
        Accepted absolute difference of air void content (default 0.002 = 0.2 %).
    max_iter : int
        Trials after the two bracket ends.
    bounds : (float, float)
        Range of ``target_pvr`` searched.

    Returns
    -------
    (ISAParams, dict)
        The calibrated parameters and a record: achieved air voids, trials
        ``[(target_pvr, air_voids), ...]``, whether ``tol`` was reached.

    Raises
    ------
    ValueError
        If ``target`` lies outside what ``bounds`` can reach with these parameters.
    """
    if not 0.0 < target < 1.0:
        raise ValueError(f"target air voids = {target} is out of range; allowed 0 < target < 1.")
    lo, hi = (float(b) for b in bounds)
    if not 0.0 < lo < hi < 1.0:
        raise ValueError(f"bounds = {bounds} must satisfy 0 < low < high < 1.")
    trials: list[tuple[float, float]] = []
    short = [0]

    if pilots < 1:
        raise ValueError(f"pilots = {pilots} must be at least 1.")

    def f(pvr: float) -> float:
        runs = [_air_voids(params.replace(target_pvr=pvr), seed + k, threads)
                for k in range(pilots)]
        av = sum(r[0] for r in runs) / pilots
        trials.append((pvr, av))
        short[0] += sum(r[1] for r in runs)
        return av - target

    f_lo, f_hi = f(lo), f(hi)
    if f_lo > 0 or f_hi < 0:
        raise ValueError(
            f"air voids {target:.4f} are outside the range these parameters reach "
            f"({trials[0][1]:.4f} at target_pvr {lo} to {trials[1][1]:.4f} at {hi}); "
            "change eps, mu or the bounds."
        )
    best = min(trials, key=lambda t: abs(t[1] - target))
    side = 0
    for _ in range(max_iter):
        if abs(best[1] - target) <= tol:
            break
        mid = hi - f_hi * (hi - lo) / (f_hi - f_lo) if f_hi != f_lo else 0.5 * (lo + hi)
        if not (lo < mid < hi) or not math.isfinite(mid):
            mid = 0.5 * (lo + hi)
        f_mid = f(mid)
        if abs(f_mid) < abs(best[1] - target):
            best = (mid, f_mid + target)
        if f_mid > 0:
            hi, f_hi = mid, f_mid
            if side == -1:
                f_lo *= 0.5  # Illinois: keep the stale end from stalling the secant
            side = -1
        else:
            lo, f_lo = mid, f_mid
            if side == 1:
                f_hi *= 0.5
            side = 1
    record = {
        "target_air_voids": float(target),
        "achieved_air_voids": float(best[1]),
        "target_pvr": float(best[0]),
        "trials": [[float(p), float(a)] for p, a in trials],
        "converged": bool(abs(best[1] - target) <= tol),
        "tolerance": float(tol),
        "seed": int(seed),
        "pilots": int(pilots),
        "planes_short_of_target": int(short[0]),
    }
    return params.replace(target_pvr=best[0]), record


def virtual_ensemble(
    params: ISAParams, n: int, *, seed: int = 1, threads: int | None = None
) -> list[xr.Dataset]:
    """``n`` virtual samples of ``params`` with seeds ``seed, seed + 1, ...``."""
    from ..generate import generate

    if n < 1:
        raise ValueError(f"an ensemble needs at least one sample; got n = {n}.")
    return [generate(params, seed=seed + k, threads=threads) for k in range(n)]
