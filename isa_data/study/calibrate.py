"""Calibration: which planar void ratio (``target_pvr``) gives a requested 3D air void content.

Users think in 3D air void content; the ISA packing stops at a *planar* void ratio, and
stacking with overlap ``mu`` turns one into the other along a monotone curve that depends
on every other parameter. :func:`calibrate` measures that curve: it generates a few
samples at trial values of ``target_pvr``, fits the monotone curve through the mean air
voids measured there, inverts it at each requested level, measures again at the inverse,
and stops once every level's mean over realizations lies within ``tolerance``.

The measured curve is returned (and cached) with the answer, so its quality can be seen.
Probe streams are keyed by the probed ``target_pvr`` itself, so the same probe always
gives the same measurement, whatever order or history led to it.
"""

from __future__ import annotations

import hashlib
import json
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ..io import atomic_path
from ..params import ISAParams
from .seeds import calibration_seed

__all__ = ["Calibration", "calibrate", "calibration_key", "measure_air_voids"]

#: Probed PVRs are rounded to this many decimals: keys of probe streams and of the curve.
_PVR_DECIMALS = 4
#: Probed PVRs stay in this range. Below 0.15 the air voids hardly move any more (one
#: 100 mm core at mu 0.8, 30 mm high: 10.8 % at 0.15, 10.7 % at 0.12 and at 0.10), because
#: the circles then added are too small to reach between the planes, while a plane
#: packs ever more of them; above 0.95 the packing has hardly started.
_PVR_RANGE = (0.15, 0.95)
#: First guesses of target_pvr for an air void level, measured on 50 mm cores with
#: mu = 0.8 (air voids, target_pvr). Only a starting point: the curve is then measured.
_PRIOR = ((0.0, 0.15), (0.09, 0.30), (0.20, 0.57), (0.27, 0.70), (0.30, 0.80),
          (0.45, 0.87), (0.68, 0.94), (1.0, 0.95))
#: Smallest and largest step beyond the measured curve when a level lies outside it.
_STEP = (0.04, 0.2)

MeasureFn = Callable[[ISAParams, np.random.SeedSequence], float]
MapFn = Callable[[Callable[..., Any], Sequence[tuple[Any, ...]]], list[Any]]


@dataclass(frozen=True)
class Calibration:
    """Result of :func:`calibrate` for one parameter set.

    Attributes
    ----------
    air_voids, target_pvr, achieved, achieved_std : tuple of float
        Requested levels (sorted), the ``target_pvr`` chosen for each, and the mean and
        standard deviation of the air voids measured there over ``realizations`` samples.
    curve_pvr, curve_air_voids, curve_std : tuple of float
        Every probed ``target_pvr`` (sorted) with the mean and standard deviation of
        the air voids measured there: the measured calibration curve.
    converged : bool
        Whether every level is within ``tolerance``.
    """

    key: str
    params: str  # JSON of the ISAParams the curve belongs to (target_pvr irrelevant)
    realizations: int
    tolerance: float
    seed: int
    air_voids: tuple[float, ...]
    target_pvr: tuple[float, ...]
    achieved: tuple[float, ...]
    achieved_std: tuple[float, ...]
    curve_pvr: tuple[float, ...]
    curve_air_voids: tuple[float, ...]
    curve_std: tuple[float, ...]
    converged: bool

    def target_for(self, air_voids: float) -> float:
        """The calibrated ``target_pvr`` of one requested level."""
        for level, pvr in zip(self.air_voids, self.target_pvr, strict=True):
            if abs(level - air_voids) < 1e-12:
                return pvr
        raise ValueError(
            f"air_voids = {air_voids} was not calibrated; calibrated levels: {self.air_voids}."
        )

    def shortfalls(self) -> list[str]:
        """One sentence for each level not within ``tolerance``, saying why."""
        out = []
        low, high = min(self.curve_air_voids), max(self.curve_air_voids)
        for level, pvr, got in zip(self.air_voids, self.target_pvr, self.achieved,
                                   strict=True):
            if abs(got - level) <= self.tolerance:
                continue
            text = f"air voids {level:.1%}: the closest probe (target_pvr {pvr:.4f}) gave {got:.2%}"
            if level < low and min(self.curve_pvr) <= _PVR_RANGE[0]:
                text += (
                    f"; {level:.1%} is below the lowest air voids measured down to "
                    f"target_pvr {_PVR_RANGE[0]}, the end of the probed range ({low:.2%}; "
                    "lower PVRs add mostly circles too small to reach between the planes, "
                    "so the air voids hardly fall further). A larger mu (more overlap "
                    "between planes) gives lower air voids."
                )
            elif level > high and max(self.curve_pvr) >= _PVR_RANGE[1]:
                text += f"; {level:.1%} is above the highest these parameters reach ({high:.2%})."
            else:
                text += "; more calibration realizations or rounds may close the gap."
            out.append(text)
        return out

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> Calibration:
        fields = {k: v for k, v in data.items() if not k.startswith("_")}
        for name in (
            "air_voids", "target_pvr", "achieved", "achieved_std",
            "curve_pvr", "curve_air_voids", "curve_std",
        ):
            fields[name] = tuple(float(v) for v in fields[name])
        return cls(**fields)


def calibration_key(params: ISAParams, *, realizations: int, tolerance: float, seed: int) -> str:
    """Hash of everything a calibration depends on except ``target_pvr`` itself."""
    data = params.to_dict()
    data.pop("target_pvr")
    blob = json.dumps(
        {"params": data, "realizations": realizations, "tolerance": tolerance, "seed": seed},
        sort_keys=True,
    )
    return hashlib.sha256(blob.encode()).hexdigest()[:20]


def measure_air_voids(params: ISAParams, seed: np.random.SeedSequence, *,
                      force: bool = False) -> float:
    """Air void content of one generated sample (the default probe; ``force`` lifts the
    generator's work limits)."""
    from ..generator.generate import generate

    ds = generate(params, seed, threads=1, force=force)
    return _air_voids_of(ds)


def _air_voids_of(ds: Any) -> float:
    if "air_voids" in ds and ds["air_voids"].ndim == 0:
        return float(ds["air_voids"])
    void = np.asarray(ds["void"].values)
    mask = np.asarray(ds["mask"].values)
    return float(void.sum() / mask.sum())


def _serial_map(fn: Callable[..., Any], args: Sequence[tuple[Any, ...]]) -> list[Any]:
    return [fn(*a) for a in args]


def calibrate(
    air_voids: float | Iterable[float],
    params: ISAParams,
    *,
    realizations: int = 3,
    tolerance: float = 0.005,
    max_rounds: int = 8,
    seed: int = 0,
    cache: str | Path | None = None,
    measure: MeasureFn | None = None,
    map_fn: MapFn | None = None,
    keep_cached: bool = False,
    write_cache: bool = True,
) -> Calibration:
    """Find the ``target_pvr`` giving each requested 3D air void content.

    Parameters
    ----------
    air_voids : float or iterable of float
        Requested air void content(s), fractions in (0, 1) (0.09 for 9 %).
    params : ISAParams
        Every other parameter of the samples (its ``target_pvr`` is ignored).
    realizations : int
        Samples measured per probed ``target_pvr``; the criterion is on their mean.
    tolerance : float
        Allowed ``|mean measured - requested|`` (fraction: 0.005 is 0.5 percentage points).
    max_rounds : int
        Rounds of probing after the first before giving up (the result then says
        ``converged = False`` and holds the best probe found for each level).
    seed : int
        Root seed of the probe streams.
    cache : path-like, optional
        JSON file of calibrations keyed by :func:`calibration_key`; a cached result
        that converged and covers the levels is returned at once, measured points are
        reused otherwise (a cached result that did not converge is probed further).
    measure : callable, optional
        ``measure(params, seed) -> air voids`` of one sample (default: generate one
        sample and count its void points).
    map_fn : callable, optional
        ``map_fn(fn, [args, ...]) -> [results]``, to run the probes of one round in
        parallel (the study runner passes a dask one); default: one after the other.
    keep_cached : bool
        Take the cached result as it is, converged or not: the levels it holds keep
        their ``target_pvr`` and are not probed again; only levels it lacks are
        calibrated (from its measured points). Studies pass True, since members
        already written used the cached values, and a level whose members had
        different ``target_pvr`` would mix two designs. To calibrate anew, delete
        the cached record.
    write_cache : bool
        Store a new result in ``cache`` (False: read it only, as ``study member``
        does, which must not write into a study's folder beside a running study).

    Returns
    -------
    Calibration

    Examples
    --------
    A stand-in ``measure`` (air voids = 0.8 PVR - 0.05) shows the mechanics:

    >>> from isa_data import ISAParams
    >>> cal = calibrate([0.1, 0.2], ISAParams(diameter=12, height=4),
    ...                 measure=lambda p, s: 0.8 * p.target_pvr - 0.05)
    >>> [round(v, 3) for v in cal.target_pvr], cal.converged
    ([0.188, 0.312], True)
    """
    levels = sorted({float(a) for a in np.atleast_1d(np.asarray(air_voids, dtype=float))})
    if not levels:
        raise ValueError("calibrate: give at least one air void level.")
    for a in levels:
        if not 0 < a < 1:
            raise ValueError(
                f"calibrate: air_voids = {a} is out of range; give a fraction 0 < a < 1 "
                "(0.09 for 9 %)."
            )
    if realizations < 1:
        raise ValueError(f"calibrate: realizations = {realizations}; allowed >= 1.")
    if not 0 < tolerance < 0.5:
        raise ValueError(f"calibrate: tolerance = {tolerance}; allowed 0 < tolerance < 0.5.")
    measure = measure or measure_air_voids
    map_fn = map_fn or _serial_map
    key = calibration_key(params, realizations=realizations, tolerance=tolerance, seed=seed)

    # probe pvr -> measured air voids of each realization
    points: dict[float, list[float]] = {}
    requested = levels
    cached = _read_cache(cache).get(key) if cache is not None else None
    # Levels whose target_pvr is taken from the cache as it is (keep_cached).
    kept: dict[float, float] = {}
    if cached is not None:
        old = Calibration.from_dict(cached)
        covered = all(any(abs(a - b) < 1e-12 for b in old.air_voids) for a in levels)
        if covered and (old.converged or keep_cached):
            return _subset(old, levels)
        # Reuse what was measured and answer for the old levels too, so the cache
        # keeps one record per parameter set.
        points.update({float(k): list(v) for k, v in cached.get("_points", {}).items()})
        levels = sorted(set(levels) | set(old.air_voids))
        if keep_cached:
            kept = {a: p for a, p in zip(old.air_voids, old.target_pvr, strict=True)
                    if p in points}

    def run(pvrs: Iterable[float]) -> None:
        todo = sorted({round(float(p), _PVR_DECIMALS) for p in pvrs} - set(points))
        if not todo:
            return
        args = [
            (
                params.replace(target_pvr=p),
                calibration_seed(seed, round(p * 10**_PVR_DECIMALS), r),
            )
            for p in todo
            for r in range(realizations)
        ]
        values = map_fn(measure, args)
        for i, p in enumerate(todo):
            points[p] = [float(v) for v in values[i * realizations : (i + 1) * realizations]]

    def best(level: float) -> float:
        if level in kept:
            return kept[level]
        return min(points, key=lambda p: abs(np.mean(points[p]) - level))

    def ok(level: float) -> bool:
        return bool(points) and abs(np.mean(points[best(level)]) - level) <= tolerance

    # First round: the prior guess of each level, and one more so a slope is known.
    prior_a, prior_p = zip(*_PRIOR, strict=True)
    first = [_clip(float(np.interp(a, prior_a, prior_p))) for a in levels]
    if len(set(first)) == 1:
        first.append(_clip(first[0] + 0.05 if first[0] < 0.5 else first[0] - 0.05))
    if not points:
        run(first)
    for _ in range(max_rounds):
        missing = [a for a in levels if not ok(a) and a not in kept]
        if not missing:
            break
        run([_invert(points, a) for a in missing])
        # A probe that was already measured cannot improve the answer: break ties by
        # probing halfway to the nearest other side of the level.
        stuck = [
            a for a in missing
            if not ok(a) and round(_invert(points, a), _PVR_DECIMALS) in points
        ]
        if stuck:
            run([_bisect(points, a) for a in stuck])

    chosen = [best(a) for a in levels]
    curve = sorted(points)
    result = Calibration(
        key=key,
        params=params.to_json(),
        realizations=realizations,
        tolerance=tolerance,
        seed=seed,
        air_voids=tuple(levels),
        target_pvr=tuple(chosen),
        achieved=tuple(float(np.mean(points[p])) for p in chosen),
        achieved_std=tuple(_std(points[p]) for p in chosen),
        curve_pvr=tuple(curve),
        curve_air_voids=tuple(float(np.mean(points[p])) for p in curve),
        curve_std=tuple(_std(points[p]) for p in curve),
        converged=all(ok(a) for a in levels),
    )
    if cache is not None and write_cache:
        _write_cache(cache, key, result, points)
    return _subset(result, requested)


def _std(values: Sequence[float]) -> float:
    return float(np.std(values, ddof=1)) if len(values) > 1 else 0.0


def _clip(p: float) -> float:
    return float(min(max(p, _PVR_RANGE[0]), _PVR_RANGE[1]))


def _curve(points: Mapping[float, Sequence[float]]) -> tuple[np.ndarray, np.ndarray]:
    """Probed PVRs and mean air voids, made monotone (pool adjacent violators)."""
    x = np.array(sorted(points))
    y = np.array([np.mean(points[p]) for p in x])
    # Pool-adjacent-violators: the least-squares non-decreasing fit of y(x).
    blocks: list[list[float]] = []  # [sum, count]
    for v in y:
        blocks.append([v, 1])
        while len(blocks) > 1 and blocks[-2][0] / blocks[-2][1] > blocks[-1][0] / blocks[-1][1]:
            s, n = blocks.pop()
            blocks[-1][0] += s
            blocks[-1][1] += n
    fit = np.concatenate([[s / n] * int(n) for s, n in blocks])
    return x, fit


def _invert(points: Mapping[float, Sequence[float]], level: float) -> float:
    """Next PVR to probe for ``level``: interpolate inside the curve, step out beyond it."""
    x, y = _curve(points)
    if len(x) == 1:
        return _clip(x[0] + np.clip(level - y[0], -_STEP[1], _STEP[1]))
    if level > y[-1] or level < y[0]:
        # Beyond the measured curve: a secant step from the end, at least _STEP[0] so
        # that the level is bracketed quickly, at most _STEP[1] to stay near the curve.
        i, j = (0, 1) if level < y[0] else (len(x) - 2, len(x) - 1)
        slope = (y[j] - y[i]) / (x[j] - x[i])
        anchor = 0 if level < y[0] else len(x) - 1
        step = (level - y[anchor]) / slope if slope > 0 else np.inf
        step = float(np.clip(abs(step), *_STEP)) * np.sign(level - y[anchor])
        return _clip(x[anchor] + step)
    # Inside: linear interpolation between the probes bracketing the level (raw means,
    # not the pooled fit, so that a flat pooled stretch still points somewhere new).
    raw = np.array([np.mean(points[p]) for p in x])
    below = np.nonzero(raw < level)[0]
    above = np.nonzero(raw >= level)[0]
    if below.size == 0 or above.size == 0:
        return _clip(float(np.interp(level, y, x)))
    lo = below[below < above.max()].max() if (below < above.max()).any() else below.max()
    hi = above[above > lo].min() if (above > lo).any() else above.min()
    if raw[hi] == raw[lo]:
        return _clip(0.5 * (x[lo] + x[hi]))
    t = (level - raw[lo]) / (raw[hi] - raw[lo])
    return _clip(x[lo] + t * (x[hi] - x[lo]))


def _bisect(points: Mapping[float, Sequence[float]], level: float) -> float:
    """Halfway between the probes just below and just above ``level``."""
    x = np.array(sorted(points))
    y = np.array([np.mean(points[p]) for p in x])
    below = x[y < level]
    above = x[y >= level]
    lo = below.max() if below.size else x.min() - 0.05
    hi = above.min() if above.size else x.max() + 0.05
    return _clip(0.5 * (lo + hi))


def is_cached(
    air_voids: Iterable[float],
    params: ISAParams,
    *,
    realizations: int = 3,
    tolerance: float = 0.005,
    seed: int = 0,
    cache: str | Path | None = None,
    keep_cached: bool = False,
) -> bool:
    """Whether :func:`calibrate` would answer these levels from ``cache`` without a probe
    (``keep_cached`` as given to it)."""
    if cache is None:
        return False
    key = calibration_key(params, realizations=realizations, tolerance=tolerance, seed=seed)
    cached = _read_cache(cache).get(key)
    if cached is None:
        return False
    old = Calibration.from_dict(cached)
    return (old.converged or keep_cached) and all(
        any(abs(float(a) - b) < 1e-12 for b in old.air_voids) for a in air_voids)


def _read_cache(path: str | Path) -> dict[str, Any]:
    path = Path(path)
    if not path.is_file():
        return {}
    try:
        data = json.loads(path.read_text())
    except (OSError, json.JSONDecodeError, RecursionError) as exc:
        raise ValueError(
            f"calibration cache {str(path)!r} is not readable JSON ({exc}); delete it to "
            "recalibrate."
        ) from None
    return data if isinstance(data, dict) else {}


def _write_cache(
    path: str | Path, key: str, result: Calibration, points: Mapping[float, Sequence[float]]
) -> None:
    data = _read_cache(path)
    record = result.to_dict()
    record["_points"] = {repr(p): list(v) for p, v in sorted(points.items())}
    data[key] = record
    with atomic_path(path) as tmp:
        tmp.write_text(json.dumps(data, indent=1, sort_keys=True))


def _subset(cal: Calibration, levels: Sequence[float]) -> Calibration:
    idx = [next(i for i, b in enumerate(cal.air_voids) if abs(a - b) < 1e-12) for a in levels]
    pick = lambda seq: tuple(seq[i] for i in idx)  # noqa: E731
    return Calibration(
        **{
            **cal.to_dict(),
            "air_voids": pick(cal.air_voids),
            "target_pvr": pick(cal.target_pvr),
            "achieved": pick(cal.achieved),
            "achieved_std": pick(cal.achieved_std),
        }
    )
