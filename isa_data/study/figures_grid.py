"""Every measure against grid spacing: one figure and one table for a grid study.

A grid study shares its samples across a grid parameter (``same_samples_across =
["eps"]`` or ``["dz"]``): realization r is one stack of particles sampled on every
grid, so any change of a measure along the sweep is the grid's doing alone. For each
measure this module gives its value at every grid step (mean and s.d. over the
stacks) and says whether it is grid independent, by one criterion for all measures:

* ``within``: the spread of one stack's values across the grids (s.d. across the
  sweep, averaged over stacks) -- the grid effect;
* ``between``: the spread between stacks at one grid (s.d. over realizations,
  averaged over the grids) -- the sampling noise of a study;
* a measure is **grid independent** when ``within <= between``: changing the grid
  moves it less than drawing another sample does (the paper's claim for air voids,
  8.75 % with 0.52 % s.d. across eps). Otherwise it **depends on the grid**, and the
  table gives its change from the finest to the coarsest grid.

Measures: air voids, <C_n> with 6, 18 and 26 neighbours (those not stored in the
members are counted again from their voxel fields, if kept), delta along x, y, z and
the z excess, void count, the largest void's share of the void, percolation (share of
stacks), Weibull beta, both specific surfaces, the matter distances, and every scalar
``continuous_*`` variable the members hold (grid-free values from the particles; they
must come out grid independent, which checks the design).

Hooking it into ``isa-data study figures`` (:mod:`isa_data.study.figures`)::

    from .figures_grid import fig_grid_dependence, table_grid_dependence
    FIGURES["grid_dependence"] = fig_grid_dependence
    TABLES["table_grid_dependence"] = table_grid_dependence
    # title: "Every measure at each grid step (same stacks): mean and s.d. over stacks,
    #         spread within a stack across grids, verdict"
"""

from __future__ import annotations

import math
import warnings
from typing import Any

import numpy as np
import xarray as xr

from .archive import open_member
from .definition import Study

__all__ = [
    "GRID_NAMES",
    "fig_grid_dependence",
    "grid_dependence",
    "grid_measures",
    "table_grid_dependence",
]

#: Swept names that change only the sampling grid of the same stack.
GRID_NAMES = ("eps", "dz")

#: (name, units, description) of the measures every grid table reports.
_MEASURES: tuple[tuple[str, str, str], ...] = (
    ("air_voids", "1", "air void content"),
    ("cn_mean_6", "1", "<C_n>, 6 neighbours"),
    ("cn_mean_18", "1", "<C_n>, 18 neighbours"),
    ("cn_mean_26", "1", "<C_n>, 26 neighbours"),
    ("delta_x", "1", "delta_x"),
    ("delta_y", "1", "delta_y"),
    ("delta_z", "1", "delta_z"),
    ("delta_z_excess", "1", "(delta_z - delta_xy) / delta_xy"),
    ("void_count", "1", "number of 6-connected voids"),
    ("largest_void_share", "1", "share of void points in the largest void"),
    ("percolates", "1", "share of stacks with a void connected top to bottom"),
    ("weibull_beta", "1", "Weibull shape beta of lambda"),
    ("specific_surface", "mm-1", "void surface / window volume"),
    ("surface_per_void_volume", "mm-1", "void surface / void volume"),
    ("matter_distance_mean", "mm", "mean matter distance to the void"),
    ("matter_distance_max", "mm", "largest matter distance to the void"),
)


class _NotApplicable(ValueError):
    pass


def _errors() -> tuple[type[Exception], type[Exception]]:
    """(NotApplicable, MissingQuantity) of the figures module, if it can be imported."""
    try:
        from .figures import MissingQuantity, NotApplicable
    except ImportError:  # pragma: no cover - matplotlib missing
        return _NotApplicable, ValueError
    return NotApplicable, MissingQuantity


def _grid_sweep(study: Study) -> tuple[str, list[float]]:
    not_applicable, _ = _errors()
    shared = [n for n in study.same_samples_across if n in GRID_NAMES]
    if len(study.sweep) != 1 or not shared:
        raise not_applicable(
            "the grid figure needs one swept grid parameter (eps or dz) in "
            "same_samples_across, so that each realization is one stack on every grid"
        )
    name = shared[0]
    return name, [float(v) for v in study.sweep[name]]


def _scalar(ds: xr.Dataset, name: str) -> float:
    return float(ds[name].values) if name in ds else math.nan


def member_measures(ds: xr.Dataset) -> dict[str, float]:
    """The measures of one analysed member (NaN for what it does not hold).

    <C_n> for a connectivity other than the member's own is counted from the voxel
    field when the member holds it.
    """
    out: dict[str, float] = {"air_voids": _scalar(ds, "air_voids")}
    own = None
    if "cn_mean" in ds:
        own = int(ds["cn_mean"].attrs.get("connectivity", 26))
    for c in (6, 18, 26):
        if own == c:
            out[f"cn_mean_{c}"] = _scalar(ds, "cn_mean")
        elif "void" in ds and "mask" in ds:
            from ..analysis.coordination import coordination

            out[f"cn_mean_{c}"] = coordination(
                np.ascontiguousarray(ds["void"].values), np.asarray(ds["mask"].values),
                connectivity=c, threads=1).mean
        else:
            out[f"cn_mean_{c}"] = math.nan
    if "delta" in ds:
        d = {str(a): float(ds["delta"].sel(axis=a)) for a in ("x", "y", "z")}
        excess = (float(ds["delta_anisotropy"].sel(anisotropy="z_xy"))
                  if "delta_anisotropy" in ds else math.nan)
        out.update(delta_x=d["x"], delta_y=d["y"], delta_z=d["z"], delta_z_excess=excess)
    else:
        out.update(delta_x=math.nan, delta_y=math.nan, delta_z=math.nan,
                   delta_z_excess=math.nan)
    if "largest_void_share" in ds:  # the member's own: largest void / all void points
        out["largest_void_share"] = _scalar(ds, "largest_void_share")
    elif "void_voxels" in ds and ds["void_voxels"].size:  # members analysed before it existed
        sizes = ds["void_voxels"].values.astype(np.float64)
        out["largest_void_share"] = float(sizes.max() / sizes.sum())
    else:
        out["largest_void_share"] = math.nan
    for name in ("void_count", "percolates", "weibull_beta", "specific_surface",
                 "surface_per_void_volume", "matter_distance_mean", "matter_distance_max"):
        out[name] = _scalar(ds, name)
    for name in sorted(str(n) for n in ds.data_vars):
        if name.startswith("continuous_") and ds[name].ndim == 0:
            out[name] = _scalar(ds, name)
    return out


def grid_measures(study: Study) -> xr.Dataset:
    """Every measure of every member of a grid study, dims (grid name, realization).

    Missing members are NaN. Units and descriptions are in the attributes.
    """
    name, values = _grid_sweep(study)
    rows: dict[tuple[int, int], dict[str, float]] = {}
    for m in study.members():
        if study.member_path(m).is_file():
            with open_member(study, m.index) as ds:
                rows[m.index] = member_measures(ds)
    if not rows:
        _, missing = _errors()
        raise missing("no member of the grid study is done yet")
    names = [n for n, _, _ in _MEASURES]
    names += sorted({k for r in rows.values() for k in r if k not in names})
    shape = (len(values), study.realizations)
    data = {}
    for key in names:
        arr = np.full(shape, np.nan)
        for (i, r), row in rows.items():
            arr[i, r] = row.get(key, math.nan)
        units = next((u for n, u, _ in _MEASURES if n == key), _continuous_units(key))
        text = next((t for n, _, t in _MEASURES if n == key), key.replace("_", " "))
        data[key] = ((name, "realization"), arr, {"units": units, "long_name": text})
    return xr.Dataset(data, coords={name: (name, np.asarray(values)),
                                    "realization": np.arange(study.realizations)})


def _continuous_units(name: str) -> str:
    if "surface_area" in name:
        return "mm2"
    if "specific_surface" in name or "per_void_volume" in name:
        return "mm-1"
    return "1"


def grid_dependence(values: np.ndarray) -> dict[str, Any]:
    """Grid dependence of one measure from its values, shape (n_grids, n_stacks).

    Returns the mean and s.d. over stacks at each grid, ``within`` (s.d. across grids
    of one stack, averaged over stacks), ``between`` (s.d. over stacks at one grid,
    averaged over grids), ``change`` (mean at the last grid over the mean at the first,
    minus one) and ``independent`` (``within <= between``; None if either is undefined).

    Examples
    --------
    >>> import numpy as np
    >>> stacks = np.array([1.0, 2.0, 3.0])            # three stacks, no grid effect
    >>> g = grid_dependence(np.vstack([stacks, stacks]))
    >>> g["within"], g["between"], g["independent"]
    (0.0, 1.0, True)
    >>> g = grid_dependence(np.vstack([stacks, stacks + 10]))   # a grid shift of 10
    >>> round(g["within"], 3), g["independent"], round(g["change"], 1)
    (7.071, False, 5.0)
    """
    v = np.asarray(values, dtype=np.float64)
    # An all-NaN grid (no member done there) has no mean: NaN, without a warning.
    with np.errstate(invalid="ignore", divide="ignore"), warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        mean = np.nanmean(v, axis=1)
        std = np.array([_std(row) for row in v])
        within = _mean([_std(col) for col in v.T])
        between = _mean(list(std))
        first, last = mean[0], mean[-1]
        change = last / first - 1.0 if first != 0.0 else math.nan
    independent = None if not (math.isfinite(within) and math.isfinite(between)) else bool(
        within <= between)
    return {"mean": mean, "std": std, "within": within, "between": between,
            "change": float(change), "independent": independent}


def _std(x: np.ndarray) -> float:
    x = np.asarray(x, dtype=np.float64)
    x = x[np.isfinite(x)]
    return float(x.std(ddof=1)) if x.size > 1 else math.nan


def _mean(xs: list[float]) -> float:
    ok = [x for x in xs if math.isfinite(x)]
    return float(np.mean(ok)) if ok else math.nan


_CACHE: dict[tuple[str, tuple[float, ...]], xr.Dataset] = {}


def _measures_cached(study: Study) -> xr.Dataset:
    """grid_measures, once per state of the archive (the figure and table share it)."""
    stamps = tuple(study.member_path(m).stat().st_mtime if study.member_path(m).is_file()
                   else -1.0 for m in study.members())
    key = (str(study.output), stamps)
    if key not in _CACHE:
        _CACHE.clear()
        _CACHE[key] = grid_measures(study)
    return _CACHE[key]


def table_grid_dependence(ds: xr.Dataset | None, agg: xr.Dataset | None,
                          study: Study) -> list[dict[str, Any]]:
    """One row per measure: its mean (and s.d. over stacks) at each grid step, the spread
    within a stack across grids, the spread between stacks, the change from the finest
    to the coarsest grid and the verdict. ``ds`` and ``agg`` are not used (the members
    are read for their voxel fields and void tables); the signature is that of
    :data:`isa_data.study.figures.TABLES`."""
    name, values = _grid_sweep(study)
    gm = _measures_cached(study)
    order = np.argsort(values)  # finest first, whatever the order of the sweep list
    rows = []
    for key in gm.data_vars:
        v = gm[key].values[order]
        if not np.isfinite(v).any():
            continue
        g = grid_dependence(v)
        row: dict[str, Any] = {"measure": str(key), "units": gm[key].attrs["units"]}
        for k, x in enumerate(np.asarray(values)[order]):
            row[f"{name}_{x:g}"] = float(g["mean"][k])
            row[f"{name}_{x:g}_sd"] = float(g["std"][k])
        row["within_stack_sd"] = g["within"]
        row["between_stacks_sd"] = g["between"]
        row["change_finest_to_coarsest_pct"] = 100.0 * g["change"]
        row["grid_independent"] = {True: "yes", False: "no", None: "undefined"}[
            g["independent"]]
        rows.append(row)
    return rows


def fig_grid_dependence(ds: xr.Dataset | None, agg: xr.Dataset | None, study: Study) -> Any:
    """Every measure against the grid step: one thin line per stack, the mean +- 1 s.d.
    over stacks, and the verdict in each panel's title."""
    import matplotlib.pyplot as plt

    name, values = _grid_sweep(study)
    gm = _measures_cached(study)
    keys = [k for k in gm.data_vars if np.isfinite(gm[k].values).any()]
    ncol = 4
    nrow = math.ceil(len(keys) / ncol)
    fig, axes = plt.subplots(nrow, ncol, figsize=(4 * ncol, 2.9 * nrow), squeeze=False)
    order = np.argsort(values)
    x = np.asarray(values)[order]
    for ax, key in zip(axes.flat, keys, strict=False):
        v = gm[key].values[order]
        g = grid_dependence(v)
        ax.plot(x, v, color="0.75", lw=0.7)
        ax.errorbar(x, g["mean"], yerr=np.nan_to_num(g["std"]), fmt="o-", color="C0",
                    capsize=3, ms=4)
        verdict = {True: "grid independent", False: "depends on the grid",
                   None: "undefined"}[g["independent"]]
        ax.set_title(f"{gm[key].attrs['long_name']}\n{verdict} "
                     f"({100 * g['change']:+.0f} % finest to coarsest)", fontsize=8)
        units = gm[key].attrs["units"]
        ax.set_ylabel(key + ("" if units == "1" else f" ({units})"), fontsize=7)
        ax.set_xlabel(f"{name} (mm)", fontsize=7)
        ax.tick_params(labelsize=7)
        ax.grid(alpha=0.3)
    for ax in list(axes.flat)[len(keys):]:
        ax.set_visible(False)
    n = int(np.isfinite(gm["air_voids"].values).sum(axis=1).max())
    fig.suptitle(f"{study.name}: every measure against {name} for the same {n} stacks "
                 "(grey: one stack; blue: mean ± 1 s.d. over stacks). Grid independent: "
                 "spread within a stack across grids <= spread between stacks", fontsize=9)
    fig.tight_layout()
    return fig
