"""The papers' figures and tables from a study (matplotlib, Agg backend; no display needed).

Each ``fig_*`` function takes the opened study (:func:`open_study`), its aggregate
(:func:`aggregate`, computed) and the :class:`Study`, and returns a matplotlib Figure,
or raises :class:`MissingQuantity` if the members do not hold what it needs (reported)
or :class:`NotApplicable` if it does not fit the study's design (a plot against the
swept parameter needs exactly one; the same-samples table needs
``same_samples_across``). :func:`write_figures` writes every figure as PNG and the
tables as CSV and Markdown, and reports what it could not make and why.

Figure numbers follow Chiarelli, Dawson & García (2015): slices with voids black
(Fig 2), vertical profiles (Fig 4), normalised C_n histograms (Fig 5), radial profiles
(Fig 6), void channels (Fig 7), Weibull probability plot and CDF (Figs 8, 9),
specific surface both ways (Figs 11, 12) and matter distance (Fig 13); beyond the
papers, air voids and anisotropy against the swept parameter. Every "level"
is one point of the sweep (all realizations of it); bands and error bars are
+- one standard deviation over realizations.
"""

from __future__ import annotations

import csv
import json
import math
import re
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")  # files only; never a display
import matplotlib.pyplot as plt
import numpy as np
import xarray as xr
from matplotlib.figure import Figure

from ..io import atomic_path
from .archive import aggregate, open_member, open_study, resolve_study
from .definition import AIR_VOIDS, Study, sweep_dim
from .figures_grid import fig_grid_dependence, table_grid_dependence
from .figures_packing import fig_packing
from .figures_shapes import fig_aspect_ratio

__all__ = ["MissingQuantity", "NotApplicable", "levels", "write_figures"]

_MAX_LEVELS_SLICES = 5
_UNITS = {"eps": "mm", "dz": "mm", "diameter": "mm", "height": "mm", "width": "mm",
          "length": "mm", "r0": "mm", "dr": "mm", "r_max": "mm"}


class MissingQuantity(ValueError):
    """The members do not hold a quantity a figure or table needs."""


class NotApplicable(ValueError):
    """A figure or table that does not apply to the study's design (not written)."""


@dataclass(frozen=True)
class Level:
    """One sweep point: its positions, its selection in the opened study and a label."""

    point: tuple[int, ...]
    select: dict[str, Any]
    label: str


def _text(value: Any) -> str:
    return f"{value:g}" if isinstance(value, int | float) else str(value)


def _value_label(name: str, value: Any) -> str:
    if name == AIR_VOIDS:
        return f"{100 * value:g} % air voids"
    unit = _UNITS.get(name, "")
    return f"{name} = {_text(value)}{' ' + unit if unit else ''}"


def levels(study: Study) -> list[Level]:
    """Every sweep point of a study, with a label for legends."""
    out = []
    names = list(study.sweep)
    import itertools

    for point in itertools.product(*(range(len(v)) for v in study.sweep.values())):
        select = {sweep_dim(n): study.sweep[n][i] for n, i in zip(names, point, strict=True)}
        label = ", ".join(_value_label(n, study.sweep[n][i]) for n, i in zip(names, point,
                                                                            strict=True))
        out.append(Level(tuple(point), select, label or "all members"))
    return out


def _need(ds: xr.Dataset, *names: str) -> None:
    missing = [n for n in names if n not in ds]
    if missing:
        raise MissingQuantity(
            f"the members hold no {', '.join(missing)} (run the analysis on them: the "
            "study's member pipeline is generate + analyse)"
        )


def _colors(n: int) -> list[Any]:
    cmap = plt.get_cmap("viridis")
    return [cmap(0.9 * i / max(n - 1, 1)) for i in range(n)]


def _measured_av(agg: xr.Dataset, level: Level) -> str:
    if "air_voids_mean" not in agg:
        return ""
    m = float(agg["air_voids_mean"].sel(level.select))
    s = float(agg["air_voids_std"].sel(level.select))
    return f" (measured {100 * m:.1f} ± {100 * s:.1f} %)" if np.isfinite(s) else (
        f" (measured {100 * m:.1f} %)")


def _units(da: xr.DataArray, default: str = "1") -> str:
    u = da.attrs.get("units", default)
    return {"1": "", "mm-1": "mm⁻¹", "mm2": "mm²", "mm3": "mm³"}.get(u, u)


# ---------------------------------------------------------------------- figures
def fig_slices(ds: xr.Dataset, agg: xr.Dataset, study: Study) -> Figure:
    """Fig 2: one horizontal slice of realization 0 at each level; voids black."""
    lv = levels(study)[:_MAX_LEVELS_SLICES]
    shown = []
    for level in lv:
        path = study.member_path(study.member((*level.point, 0)))
        if path.is_file():
            m = open_member(study, (*level.point, 0))
            if "void" in m:
                shown.append((level, m))
    if not shown:
        raise MissingQuantity(
            "no member of realization 0 holds its voxel field (set keep_voxels = true)"
        )
    fig, axes = plt.subplots(1, len(shown), figsize=(3.4 * len(shown), 3.8), squeeze=False)
    for ax, (level, m) in zip(axes[0], shown, strict=True):
        k = m.sizes["z"] // 2
        void = m["void"].isel(z=k).values
        mask = m["mask"].isel(z=k).values
        image = np.where(mask, np.where(void, 0.0, 1.0), 0.8)
        x, y = m["x"].values, m["y"].values
        ax.imshow(image, cmap="gray", vmin=0, vmax=1, origin="lower", interpolation="nearest",
                  extent=(x[0], x[-1], y[0], y[-1]))
        av = float(void[mask].mean()) if mask.any() else float("nan")
        ax.set_title(f"{level.label}\nslice z = {float(m['z'][k]):.1f} mm: {100 * av:.1f} % voids",
                     fontsize=9)
        ax.set_xlabel("x (mm)")
        ax.set_ylabel("y (mm)")
    fig.suptitle(f"{study.name}: horizontal slices (voids black, matter white)", fontsize=10)
    fig.tight_layout()
    return fig


def _band(ax: Any, x: np.ndarray, mean: np.ndarray, std: np.ndarray, color: Any, label: str,
          *, vertical: bool = False) -> None:
    std = np.nan_to_num(std)
    if vertical:
        ax.plot(mean, x, color=color, label=label)
        ax.fill_betweenx(x, mean - std, mean + std, color=color, alpha=0.25, lw=0)
    else:
        ax.plot(x, mean, color=color, label=label)
        ax.fill_between(x, mean - std, mean + std, color=color, alpha=0.25, lw=0)


#: Short names of the generator's sampled windows (the ``window`` parameter), for titles.
_WINDOWS = {
    "complete": "complete window (floating end layers cut: flat by design)",
    "stack": "whole stack (floating end layers kept: the paper's bathtub)",
}


def sampled_window(study: Study) -> tuple[str, str]:
    """(short name, description) of the window the study's members were sampled in.

    Read from the members themselves: the ``sampled_window`` attribute the generator
    writes and the ``window`` of their ``isa_params``. Samples written before the
    generator offered a choice hold the complete window. Members with different windows
    (a swept ``window``) give ("mixed", ...).
    """
    from ..io import NETCDF_LOCK

    found: dict[str, str] = {}
    for m in study.members():
        path = study.member_path(m)
        if not path.is_file():
            continue
        with NETCDF_LOCK, xr.open_dataset(path, engine="netcdf4") as raw:
            attrs = dict(raw.attrs)
        # The generic description: a stack window's extent in mm is one member's own.
        text = re.sub(r" = \[[^\]]*\] mm", "", str(attrs.get("sampled_window", "")))
        try:
            name = json.loads(attrs.get("isa_params", "{}")).get("window")
        except (TypeError, ValueError):
            name = None
        if name is None:
            name = "stack" if text.startswith("stack") else "complete"
        found.setdefault(str(name), text)
        if "window" not in study.sweep:
            break  # one window for the whole study
    if not found:
        return "unknown", "no member file found"
    if len(found) > 1:
        return "mixed", "; ".join(f"{k}: {v}" for k, v in found.items())
    (name, text), = found.items()
    return name, text or _WINDOWS.get(name, name)


def _level_profile(ds: xr.Dataset, agg: xr.Dataset,
                   level: Level) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(z, mean, s.d.) of a level's vertical profile over realizations.

    Members on one z grid: the aggregate itself. Members on grids offset from each other
    (the whole-stack window starts at each stack's lowest particle, so the opened study
    holds the union of their heights, each from one member): every profile is
    interpolated onto one grid of the members' spacing, NaN outside its own range, so
    that the mean is over realizations and not a zigzag from member to member.
    """
    mean = agg["air_voids_profile_mean"].sel(level.select)
    std = agg["air_voids_profile_std"].sel(level.select)
    count = agg["air_voids_profile_count"].sel(level.select).values
    ok = np.isfinite(mean.values)
    if "air_voids_profile" in ds:
        members = ds["air_voids_profile"].sel(level.select).notnull().any("z")
        n_real = int(members.sum())
    else:
        n_real = int(count[ok].max()) if ok.any() else 0
    shared = ok.any() and np.mean(count[ok] >= n_real) > 0.5
    if shared or "air_voids_profile" not in ds:
        return mean["z"].values[ok], mean.values[ok], np.nan_to_num(std.values[ok])
    prof = ds["air_voids_profile"].sel(level.select).transpose("realization", "z")
    z_all = prof["z"].values.astype(float)
    rows = [(z_all[np.isfinite(r)], r[np.isfinite(r)]) for r in prof.values.astype(float)]
    rows = [(zr, vr) for zr, vr in rows if zr.size >= 2]
    step = min(float(np.min(np.diff(zr))) for zr, _ in rows)
    grid = np.arange(min(zr[0] for zr, _ in rows), max(zr[-1] for zr, _ in rows) + step / 2,
                     step)
    values = np.array([np.where((grid >= zr[0]) & (grid <= zr[-1]), np.interp(grid, zr, vr),
                                np.nan) for zr, vr in rows])
    n = np.isfinite(values).sum(axis=0)
    keep = n > 0
    cols = values[:, keep]
    m = np.array([c[np.isfinite(c)].mean() for c in cols.T])
    sd = np.array([c[np.isfinite(c)].std(ddof=1) if k > 1 else 0.0
                   for c, k in zip(cols.T, n[keep], strict=True)])
    return grid[keep], m, sd


def fig_vertical_profile(ds: xr.Dataset, agg: xr.Dataset, study: Study) -> Figure:
    """Fig 4: air voids of each sampling plane against height, per level.

    The title says which window the members were sampled in (:func:`sampled_window`):
    the complete window (the default, for measurements) is flat by design; the whole
    stack (``window = "stack"``) keeps the floating end layers and shows the paper's
    bathtub.
    """
    _need(agg, "air_voids_profile_mean")
    lv = levels(study)
    window, text = sampled_window(study)
    fig, ax = plt.subplots(figsize=(5.5, 6.5))
    for level, c in zip(lv, _colors(len(lv)), strict=True):
        z, mean, std = _level_profile(ds, agg, level)
        _band(ax, z, 100 * mean, 100 * std, c, level.label + _measured_av(agg, level),
              vertical=True)
    ax.set_xlabel("air void content of the plane (%)")
    ax.set_ylabel("height z (mm)")
    ax.set_title(f"{study.name}: vertical air void profile (mean ± 1 s.d. over realizations)\n"
                 f"sampled window: {_WINDOWS.get(window, window)}", fontsize=9)
    ax.legend(fontsize=7, loc="upper center", bbox_to_anchor=(0.5, -0.12), ncol=1,
              title=_wrap(f"window: {text}", 70), title_fontsize=6)
    ax.grid(alpha=0.3)
    fig.tight_layout()
    return fig


def _two_levels(agg: xr.Dataset, study: Study) -> list[Level]:
    """The papers' 9 % and 25 % levels if the sweep spans them, else the extremes."""
    lv = levels(study)
    if "air_voids_mean" not in agg or len(lv) <= 2:
        return lv[:2]
    av = np.array([float(agg["air_voids_mean"].sel(level.select)) for level in lv])
    if np.nanmin(av) <= 0.14 and np.nanmax(av) >= 0.23:
        picks = [int(np.nanargmin(np.abs(av - t))) for t in (0.09, 0.25)]
    else:
        picks = [int(np.nanargmin(av)), int(np.nanargmax(av))]
    return [lv[i] for i in dict.fromkeys(picks)]


def fig_cn_histogram(ds: xr.Dataset, agg: xr.Dataset, study: Study) -> Figure:
    """Fig 5: C_n histogram normalised by the void points, two levels, with error bars."""
    _need(ds, "cn_histogram")
    hist = ds["cn_histogram"]
    cn_dim = next(d for d in hist.dims if d not in study.dims)
    # Normalise each member by its void points (a no-op if the analysis already did).
    norm = hist / hist.sum(cn_dim)
    stats = aggregate(xr.Dataset({"h": norm})).compute()
    pick = _two_levels(agg, study)
    # The members' neighbourhood (the paper study counts 6, the default 26): C_n cannot
    # exceed it, so the bars stop there and the axis says which it is.
    nbrs = int(hist.attrs.get("connectivity", 26))
    keep = hist[cn_dim].values <= nbrs
    stats = stats.isel({cn_dim: keep})
    fig, ax = plt.subplots(figsize=(7, 4.2))
    cn = hist[cn_dim].values[keep]
    width = 0.8 / len(pick)
    for j, (level, c) in enumerate(zip(pick, _colors(len(pick)), strict=True)):
        mean = stats["h_mean"].sel(level.select).values
        std = np.nan_to_num(stats["h_std"].sel(level.select).values)
        ax.bar(cn + (j - (len(pick) - 1) / 2) * width, mean, width, yerr=std, color=c,
               capsize=2, label=level.label + _measured_av(agg, level), alpha=0.85)
    ax.set_xlabel(f"void coordination number C$_n$ (void neighbours of {nbrs})")
    ax.set_ylabel("fraction of void points")
    ax.set_xticks(cn[:: 2 if nbrs > 6 else 1])
    shown = len(pick)
    total = len(levels(study))
    which = "" if shown == total else f"; {shown} of the {total} levels shown"
    ax.set_title(f"{study.name}: normalised C$_n$ histogram (mean ± 1 s.d.{which})",
                 fontsize=9)
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3, axis="y")
    fig.tight_layout()
    return fig


def fig_radial_profile(ds: xr.Dataset, agg: xr.Dataset, study: Study) -> Figure:
    """Fig 6: air voids in concentric annuli against the distance from the axis."""
    _need(agg, "radial_air_voids_mean_mean")
    var = agg["radial_air_voids_mean_mean"]
    rdim = next(d for d in var.dims if d not in study.dims)
    lv = levels(study)
    fig, ax = plt.subplots(figsize=(6, 4.2))
    for level, c in zip(lv, _colors(len(lv)), strict=True):
        mean = var.sel(level.select)
        std = agg["radial_air_voids_mean_std"].sel(level.select)
        ok = np.isfinite(mean.values)
        _band(ax, mean[rdim].values[ok], 100 * mean.values[ok], 100 * std.values[ok], c,
              level.label + _measured_av(agg, level))
    unit = _units(ds[rdim], "mm") if rdim in ds else "mm"
    ax.set_xlabel(f"distance from the sample axis ({unit})")
    ax.set_ylabel("air void content of the annulus (%)")
    ax.set_title(f"{study.name}: radial air void profile (mean ± 1 s.d.)", fontsize=9)
    ax.legend(fontsize=7)
    ax.grid(alpha=0.3)
    fig.tight_layout()
    return fig


def _densest_porous_member(agg: xr.Dataset, study: Study) -> tuple[int, ...]:
    """Realization 0 of the level nearest 20 % air voids (the papers' 21 % sample shows
    channels that still read as channels; at 45 % the void is one block)."""
    lv = levels(study)
    if "air_voids_mean" in agg:
        av = np.array([float(agg["air_voids_mean"].sel(level.select)) for level in lv])
        return (*lv[int(np.nanargmin(np.abs(av - 0.20)))].point, 0)
    return (*lv[-1].point, 0)


def _member_label(study: Study, index: tuple[int, ...]) -> str:
    """'20 % air voids, realization 0' for a member index (not its bare positions)."""
    level = next(lv for lv in levels(study) if lv.point == tuple(index[:-1]))
    return f"{level.label}, realization {index[-1]}"


def fig_void_channels(ds: xr.Dataset, agg: xr.Dataset, study: Study) -> Figure:
    """Fig 7 (fallback view): the face-connected voids of a central block, as voxels.

    Used when :func:`isa_data.mesh.render_core` is not available. The block (at most 24
    grid points each way) is cut from realization 0 of the level nearest 20 % voids; each
    of its eight largest 6-connected voids has its own colour, smaller ones are grey.
    Beside it, the void fraction through the block along y shows where channels run.
    """
    from ..analysis.voids import label_voids

    index = _densest_porous_member(agg, study)
    m = open_member(study, index)
    if "void" not in m:
        raise MissingQuantity("the member holds no voxel field (set keep_voxels = true)")
    void = m["void"].values
    nz, ny, nx = void.shape
    n = min(24, nz, ny, nx)
    z0, y0, x0 = (nz - n) // 2, (ny - n) // 2, (nx - n) // 2
    block = void[z0 : z0 + n, y0 : y0 + n, x0 : x0 + n]
    z, y, x = (m[c].values for c in ("z", "y", "x"))
    dz, dy, dx = (float(np.diff(c[:2])[0]) if c.size > 1 else 1.0 for c in (z, y, x))
    labels, _ = label_voids(block, np.ones_like(block))
    counts = np.bincount(labels.ravel())
    counts[0] = 0
    order = np.argsort(counts)[::-1]
    top = [int(k) for k in order[:8] if counts[k] > 0]
    palette = plt.get_cmap("tab10")
    colors = np.zeros((*block.shape, 4))
    colors[block] = (0.6, 0.6, 0.6, 0.25)
    for j, lab in enumerate(top):
        colors[labels == lab] = (*palette(j % 10)[:3], 0.85)
    fig = plt.figure(figsize=(11, 5))
    ax = fig.add_subplot(1, 2, 1, projection="3d")
    # voxels() takes (x, y, z) order; edges in mm so the axes carry units.
    gx = x[x0] - dx / 2 + dx * np.arange(n + 1)
    gy = y[y0] - dy / 2 + dy * np.arange(n + 1)
    gz = z[z0] - dz / 2 + dz * np.arange(n + 1)
    X, Y, Z = np.meshgrid(gx, gy, gz, indexing="ij")
    ax.voxels(X, Y, Z, block.transpose(2, 1, 0), facecolors=colors.transpose(2, 1, 0, 3),
              edgecolor=None, linewidth=0)
    from matplotlib.patches import Patch

    handles = [Patch(color=palette(j % 10), label=f"void {j + 1}: "
                     f"{counts[lab] * dx * dy * dz:.3g} mm³") for j, lab in enumerate(top)]
    handles.append(Patch(color=(0.6, 0.6, 0.6), alpha=0.4, label="smaller voids"))
    ax.legend(handles=handles, fontsize=6, loc="upper left")
    ax.set_xlabel("x (mm)")
    ax.set_ylabel("y (mm)")
    ax.set_zlabel("z (mm)")
    ax.set_title(f"face-connected voids of a central {n}³ block", fontsize=9)
    ax2 = fig.add_subplot(1, 2, 2)
    side = block.mean(axis=1)
    im = ax2.imshow(side, origin="lower", cmap="Greys", aspect="equal", vmin=0, vmax=1,
                    extent=(gx[0], gx[-1], gz[0], gz[-1]))
    fig.colorbar(im, ax=ax2, label="void fraction along y (1)")
    ax2.set_xlabel("x (mm)")
    ax2.set_ylabel("z (mm)")
    ax2.set_title("the same block seen along y (dark: void all through)", fontsize=9)
    av = float(void[m["mask"].values].mean())
    fig.suptitle(f"{study.name}: void channels of {_member_label(study, index)} "
                 f"(this sample: {100 * av:.1f} % air voids)", fontsize=10)
    fig.tight_layout()
    return fig


def _void_table(ds: xr.Dataset, study: Study) -> tuple[xr.DataArray, str]:
    _need(ds, "void_lambda")
    lam = ds["void_lambda"]
    vdim = next(d for d in lam.dims if d not in study.dims)
    return lam, vdim


def _weibull_levels(ds: xr.Dataset, agg: xr.Dataset, study: Study) -> list[Level]:
    lv = levels(study)
    return lv if len(lv) <= 5 else [lv[i] for i in np.linspace(0, len(lv) - 1, 5).astype(int)]


def fig_weibull_probability(ds: xr.Dataset, agg: xr.Dataset, study: Study) -> Figure:
    """Fig 8: Weibull probability plot of the relative void sizes lambda (realization 0)."""
    lam, _ = _void_table(ds, study)
    _need(agg, "weibull_beta_mean", "weibull_theta_mean")
    lv = _weibull_levels(ds, agg, study)
    fig, ax = plt.subplots(figsize=(6, 4.8))
    for level, c in zip(lv, _colors(len(lv)), strict=True):
        values = lam.sel(level.select).isel(realization=0).values
        values = np.sort(values[np.isfinite(values) & (values > 0)])
        if values.size < 2:
            continue
        n = values.size
        f = (np.arange(1, n + 1) - 0.3) / (n + 0.4)  # Bernard's median ranks
        ax.plot(np.log(values), np.log(-np.log1p(-f)), "o", ms=2.5, color=c, alpha=0.6)
        beta = float(agg["weibull_beta_mean"].sel(level.select))
        theta = float(agg["weibull_theta_mean"].sel(level.select))
        bs = float(np.nan_to_num(agg["weibull_beta_std"].sel(level.select)))
        # The fit only over the range of the data shown: beyond it a fit is no evidence.
        line = np.linspace(np.log(values[0]), np.log(values[-1]), 50)
        test = ""
        if "weibull_ks_pvalue" in ds:
            p0 = float(ds["weibull_ks_pvalue"].sel(level.select).isel(realization=0))
            test = f", GOF p = {p0:.2g}" if np.isfinite(p0) else ""
        ax.plot(line, beta * (line - np.log(theta)), color=c,
                label=f"{level.label}: β = {beta:.3f} ± {bs:.1g}, θ = {theta:.3g}{test}")
    ax.set_xlabel("ln λ  (λ = V_void / V_max, 1)")
    ax.set_ylabel("ln(−ln(1 − F))")
    ax.set_title(f"{study.name}: Weibull probability plot (points: realization 0; "
                 "lines: mean ML fit, over the range of the data)", fontsize=9)
    ax.legend(fontsize=7)
    ax.grid(alpha=0.3)
    fig.tight_layout()
    return fig


def fig_weibull_cdf(ds: xr.Dataset, agg: xr.Dataset, study: Study) -> Figure:
    """Fig 9: empirical CDF of lambda and the fitted Weibull CDF (band over realizations)."""
    lam, _ = _void_table(ds, study)
    _need(ds, "weibull_beta", "weibull_theta")
    lv = _weibull_levels(ds, agg, study)
    fig, ax = plt.subplots(figsize=(6, 4.5))
    for level, c in zip(lv, _colors(len(lv)), strict=True):
        values = lam.sel(level.select).isel(realization=0).values
        values = np.sort(values[np.isfinite(values) & (values > 0)])
        if values.size < 2:
            continue
        ax.step(values, np.arange(1, values.size + 1) / values.size, where="post",
                color=c, lw=0.8, alpha=0.7)
        # The fits only over the range of the data shown: beyond it a fit is no evidence.
        grid = np.logspace(np.log10(values[0]), np.log10(values[-1]), 300)
        beta = ds["weibull_beta"].sel(level.select).values
        theta = ds["weibull_theta"].sel(level.select).values
        ok = np.isfinite(beta) & np.isfinite(theta)
        curves = 1 - np.exp(-((grid[None, :] / theta[ok, None]) ** beta[ok, None]))
        if curves.shape[0]:
            mean, std = curves.mean(0), curves.std(0, ddof=1) if curves.shape[0] > 1 else 0 * grid
            _band(ax, grid, mean, std, c, f"{level.label} (fit, {curves.shape[0]} realizations)")
    ax.set_xscale("log")
    ax.set_xlabel("relative void size λ = V_void / V_max (1)")
    ax.set_ylabel("cumulative probability F(λ)")
    ax.set_title(f"{study.name}: Weibull CDF (steps: realization 0; band: fits ± 1 s.d., "
                 "over the range of the data)", fontsize=9)
    ax.legend(fontsize=7)
    ax.grid(alpha=0.3)
    fig.tight_layout()
    return fig


def _against_air_voids(ds: xr.Dataset, agg: xr.Dataset, study: Study, ax: Any, name: str,
                       *, fit_power: bool = False) -> None:
    _need(ds, name, "air_voids")
    x_all = 100 * ds["air_voids"].values.ravel()
    y_all = ds[name].values.ravel()
    ok = np.isfinite(x_all) & np.isfinite(y_all)
    ax.plot(x_all[ok], y_all[ok], ".", color="0.6", ms=4, label="members")
    lv = levels(study)
    xm = [100 * float(agg["air_voids_mean"].sel(level.select)) for level in lv]
    xs = [100 * float(np.nan_to_num(agg["air_voids_std"].sel(level.select))) for level in lv]
    ym = [float(agg[f"{name}_mean"].sel(level.select)) for level in lv]
    ys = [float(np.nan_to_num(agg[f"{name}_std"].sel(level.select))) for level in lv]
    ax.errorbar(xm, ym, xerr=xs, yerr=ys, fmt="o", color="C0", capsize=3,
                label="level mean ± 1 s.d.")
    if fit_power and ok.sum() >= 3 and np.all(y_all[ok] > 0) and np.all(x_all[ok] > 0):
        lx, ly = np.log(x_all[ok]), np.log(y_all[ok])
        b, log_a = np.polyfit(lx, ly, 1)
        # How well it fits: R^2 of the log-log fit over the members, and how far the
        # level means lie from the curve (a power law may miss them).
        r2 = 1.0 - np.sum((ly - (log_a + b * lx)) ** 2) / np.sum((ly - ly.mean()) ** 2)
        fit_at = np.exp(log_a) * np.asarray(xm) ** b
        off = np.nanmax(np.abs(np.asarray(ym) / fit_at - 1.0)) if len(xm) else np.nan
        grid = np.linspace(x_all[ok].min(), x_all[ok].max(), 100)
        ax.plot(grid, np.exp(log_a) * grid**b, "--", color="C3",
                label=f"power law {np.exp(log_a):.3g} · AV^{b:.2f} (AV in %)\n"
                f"fit on members: R² = {r2:.3f}; level means up to {100 * off:.0f} % off")
    units = _units(ds[name])
    ax.set_xlabel("air void content (%)")
    ax.set_ylabel(f"{ds[name].attrs.get('long_name', name)}" + (f" ({units})" if units else ""))
    ax.legend(fontsize=7)
    ax.grid(alpha=0.3)


def _wrap(text: str, width: int = 45) -> str:
    import textwrap

    return "\n".join(textwrap.wrap(text, width))


def fig_specific_surface(ds: xr.Dataset, agg: xr.Dataset, study: Study) -> Figure:
    """Fig 11: void surface per volume of the window, S_V, against air voids."""
    fig, ax = plt.subplots(figsize=(5.5, 4.2))
    _against_air_voids(ds, agg, study, ax, "specific_surface")
    ax.set_ylabel(_wrap(ax.get_ylabel()))
    ax.set_title(f"{study.name}: specific surface S_V against air voids", fontsize=9)
    fig.tight_layout()
    return fig


def fig_surface_per_void_volume(ds: xr.Dataset, agg: xr.Dataset, study: Study) -> Figure:
    """Fig 12: void surface per void volume against air voids."""
    fig, ax = plt.subplots(figsize=(5.5, 4.2))
    _against_air_voids(ds, agg, study, ax, "surface_per_void_volume")
    ax.set_ylabel(_wrap(ax.get_ylabel()))
    ax.set_title(f"{study.name}: void surface / void volume against air voids", fontsize=9)
    fig.tight_layout()
    return fig


def fig_matter_distance(ds: xr.Dataset, agg: xr.Dataset, study: Study) -> Figure:
    """Fig 13: mean and largest distance from matter to the nearest void, with power laws."""
    fig, axes = plt.subplots(1, 2, figsize=(10, 4.2))
    _against_air_voids(ds, agg, study, axes[0], "matter_distance_mean", fit_power=True)
    _against_air_voids(ds, agg, study, axes[1], "matter_distance_max", fit_power=True)
    for ax in axes:
        ax.set_ylabel(_wrap(ax.get_ylabel()))
    axes[0].set_title("mean matter distance", fontsize=9)
    axes[1].set_title("largest matter distance", fontsize=9)
    fig.suptitle(f"{study.name}: matter distance against air voids "
                 f"(grid eps = {_eps_text(study)})", fontsize=10)
    fig.tight_layout()
    return fig


def _eps_text(study: Study) -> str:
    if "eps" in study.sweep:
        return "swept"
    return f"{study.fixed.get('eps', 0.4):g} mm"


def fig_calibration(ds: xr.Dataset, agg: xr.Dataset, study: Study) -> Figure:
    """The measured calibration curves: air voids against target PVR."""
    if not study.calibration_path.is_file():
        raise MissingQuantity("the study has no calibration (it gives target_pvr directly)")
    data = json.loads(study.calibration_path.read_text())
    fig, ax = plt.subplots(figsize=(5.5, 4.2))
    for j, (key, rec) in enumerate(sorted(data.items())):
        x = 100 * np.array(rec["curve_pvr"])
        y = 100 * np.array(rec["curve_air_voids"])
        s = 100 * np.array(rec["curve_std"])
        ax.errorbar(x, y, yerr=s, fmt="o-", ms=3, color=f"C{j % 10}", capsize=2,
                    label=f"measured ({rec['realizations']} samples per probe)"
                    + (f", parameter set {key[:6]}" if len(data) > 1 else ""))
        ax.plot(100 * np.array(rec["target_pvr"]), 100 * np.array(rec["air_voids"]), "x",
                color="k", ms=8, label="requested levels" if j == 0 else None)
    ax.set_xlabel("target planar void ratio (%)")
    ax.set_ylabel("3D air void content (%)")
    ax.set_title(f"{study.name}: calibration curve (mean ± 1 s.d.)", fontsize=9)
    ax.legend(fontsize=7)
    ax.grid(alpha=0.3)
    fig.tight_layout()
    return fig


def _single_sweep(study: Study) -> tuple[str, str, list[Any]]:
    """(swept name, its dimension in the opened study, its values) of a 1-D sweep."""
    if len(study.sweep) != 1:
        raise NotApplicable(
            f"this figure plots against one swept parameter; the study sweeps "
            f"{len(study.sweep)} ({', '.join(study.sweep) or 'none'})"
        )
    (name, values), = study.sweep.items()
    return name, sweep_dim(name), list(values)



def fig_sweep_anisotropy(ds: xr.Dataset, agg: xr.Dataset, study: Study) -> Figure:
    """Air voids and the directional connections delta_x, delta_y, delta_z against the
    swept parameter (mu: how the stacking overlap moves the anisotropy)."""
    _need(agg, "air_voids_mean", "delta_mean")
    _need(ds, "delta", "delta_anisotropy")
    name, dim, values = _single_sweep(study)
    if not all(isinstance(v, int | float) for v in values):
        raise NotApplicable(f"{name} is not numeric: nothing to plot against")
    # In the order of the values, whatever the order of the sweep list.
    ds, agg = ds.sortby(dim), agg.sortby(dim)
    x = np.sort(np.asarray(values, dtype=float))
    scale = 100.0 if name == AIR_VOIDS else 1.0
    xlabel = ("requested air voids (%)" if name == AIR_VOIDS
              else f"{name} ({_UNITS.get(name, 'dimensionless')})")
    fig, axes = plt.subplots(1, 3, figsize=(14, 4.2))
    av_m = 100 * agg["air_voids_mean"].values
    av_s = 100 * np.nan_to_num(agg["air_voids_std"].values)
    axes[0].errorbar(scale * x, av_m, yerr=av_s, fmt="o-", capsize=3, color="C0",
                     label="mean ± 1 s.d. over realizations")
    axes[0].set_xlabel(xlabel)
    axes[0].set_ylabel("air void content (%)")
    axes[0].set_title("air voids", fontsize=9)
    delta, spread = agg["delta_mean"], agg["delta_std"]
    adim = next(d for d in delta.dims if d != dim)
    for k, a in enumerate(delta[adim].values):
        axes[1].errorbar(scale * x + (k - 1) * 0.004 * np.ptp(scale * x),
                         delta.sel({adim: a}).values,
                         yerr=np.nan_to_num(spread.sel({adim: a}).values), fmt="o-",
                         capsize=3, color=f"C{k}", label=f"delta_{a}")
    axes[1].set_xlabel(xlabel)
    axes[1].set_ylabel("connections per void point along the axis")
    axes[1].set_title("directional connections (equal: isotropic)", fontsize=9)
    # Per member, then over realizations: the spread of the anisotropy itself.
    rel = 100 * ds["delta_anisotropy"].sel(anisotropy="z_xy")
    axes[2].errorbar(scale * x, rel.mean("realization").values,
                     yerr=np.nan_to_num(rel.std("realization", ddof=1).values), fmt="o-",
                     capsize=3, color="C2", label="mean ± 1 s.d. over realizations")
    axes[2].axhline(0, color="0.5", lw=0.8)
    axes[2].set_xlabel(xlabel)
    axes[2].set_ylabel("(delta_z - delta_xy) / delta_xy (%)")
    axes[2].set_title("anisotropy: z against the mean of x and y", fontsize=9)
    for ax in axes:
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7)
    fig.suptitle(f"{study.name}: air voids and anisotropy against {name} "
                 f"({int(agg['air_voids_count'].max())} realizations per point)", fontsize=10)
    fig.tight_layout()
    return fig


FIGURES: dict[str, Callable[[xr.Dataset, xr.Dataset, Study], Figure]] = {
    "fig02_slices": fig_slices,
    "fig04_vertical_profile": fig_vertical_profile,
    "fig05_cn_histogram": fig_cn_histogram,
    "fig06_radial_profile": fig_radial_profile,
    "fig07_void_channels": fig_void_channels,
    "fig08_weibull_probability": fig_weibull_probability,
    "fig09_weibull_cdf": fig_weibull_cdf,
    "fig11_specific_surface": fig_specific_surface,
    "fig12_surface_per_void_volume": fig_surface_per_void_volume,
    "fig13_matter_distance": fig_matter_distance,
    "calibration": fig_calibration,
    "sweep_anisotropy": fig_sweep_anisotropy,
    "shapes_aspect_ratio": fig_aspect_ratio,
    "grid_dependence": fig_grid_dependence,
    "packing_comparison": fig_packing,
}


# ---------------------------------------------------------------------- tables
def _level_columns(level: Level, agg: xr.Dataset) -> dict[str, Any]:
    row: dict[str, Any] = {k: v for k, v in level.select.items()}
    if "air_voids_mean" in agg:
        row["air_voids_mean"] = float(agg["air_voids_mean"].sel(level.select))
        row["air_voids_std"] = float(agg["air_voids_std"].sel(level.select))
    row["realizations"] = int(agg[next(n for n in agg if n.endswith("_count"))].sel(
        level.select).max()) if any(n.endswith("_count") for n in agg) else 0
    return row


def table_cn(ds: xr.Dataset, agg: xr.Dataset, study: Study) -> list[dict[str, Any]]:
    """<C_n> per level: mean and standard deviation over realizations."""
    _need(agg, "cn_mean_mean")
    rows = []
    for level in levels(study):
        row = _level_columns(level, agg)
        row["cn_mean"] = float(agg["cn_mean_mean"].sel(level.select))
        row["cn_mean_std"] = float(agg["cn_mean_std"].sel(level.select))
        rows.append(row)
    return rows


def table_delta(ds: xr.Dataset, agg: xr.Dataset, study: Study) -> list[dict[str, Any]]:
    """delta_x, delta_y, delta_z per level with relative differences (%)."""
    _need(agg, "delta_mean")
    var = agg["delta_mean"]
    adim = next(d for d in var.dims if d not in study.dims)
    rows = []
    for level in levels(study):
        row = _level_columns(level, agg)
        d = {str(a): float(var.sel(level.select).sel({adim: a})) for a in var[adim].values}
        s = {str(a): float(agg["delta_std"].sel(level.select).sel({adim: a}))
             for a in var[adim].values}
        for a in ("x", "y", "z"):
            row[f"delta_{a}"] = d.get(a, float("nan"))
            row[f"delta_{a}_std"] = s.get(a, float("nan"))
        dx, dy, dz = row["delta_x"], row["delta_y"], row["delta_z"]
        row["rel_diff_x_y_pct"] = 100 * (dx - dy) / (0.5 * (dx + dy))
        row["rel_diff_z_xy_pct"] = 100 * (dz - 0.5 * (dx + dy)) / (0.5 * (dx + dy))
        rows.append(row)
    return rows


def table_weibull(ds: xr.Dataset, agg: xr.Dataset, study: Study) -> list[dict[str, Any]]:
    """Weibull beta, theta and the KS p-values per level (mean, spread, share accepted).

    ``ks_p_*`` is the valid test (parametric bootstrap, :func:`isa_data.analysis.weibull_gof`);
    ``naive_ks_*`` the paper's KS (invalid for tied voxel data), where the members hold it.
    """
    _need(ds, "weibull_beta", "weibull_theta", "weibull_ks_pvalue")
    rows = []
    for level in levels(study):
        row = _level_columns(level, agg)
        for name in ("weibull_beta", "weibull_theta", "weibull_discrete_beta"):
            if f"{name}_mean" in agg:
                row[name] = float(agg[f"{name}_mean"].sel(level.select))
                row[f"{name}_std"] = float(agg[f"{name}_std"].sel(level.select))
        for var, prefix in (("weibull_ks_pvalue", "ks"), ("weibull_ks_pvalue_naive", "naive_ks")):
            if var not in ds:
                continue
            p = ds[var].sel(level.select).values
            p = p[np.isfinite(p)]
            row[f"{prefix}_p_mean"] = float(p.mean()) if p.size else float("nan")
            row[f"{prefix}_p_min"] = float(p.min()) if p.size else float("nan")
            row[f"{prefix}_p_max"] = float(p.max()) if p.size else float("nan")
            row[f"{prefix}_accepted_5pct"] = f"{int((p > 0.05).sum())}/{p.size}"
        rows.append(row)
    return rows


def table_same_samples(ds: xr.Dataset, agg: xr.Dataset, study: Study) -> list[dict[str, Any]]:
    """Air voids of each realization at every point of a ``same_samples_across`` sweep
    (one stack sampled on several grids, say), with its mean and spread across them:
    the paper's grid independence (8.75 % mean, 0.52 % s.d. across eps)."""
    _need(ds, "air_voids")
    if not study.same_samples_across:
        raise NotApplicable("the study shares no samples across a swept parameter "
                              "(same_samples_across is empty)")
    name, dim, x = _single_sweep(study)
    av = ds["air_voids"].transpose("realization", dim).values
    rows = []
    for r, row_values in enumerate(av):
        row: dict[str, Any] = {"realization": r}
        row.update({f"air_voids_{name}_{_text(v)}": float(a)
                    for v, a in zip(x, row_values, strict=True)})
        ok = row_values[np.isfinite(row_values)]
        row["mean_across"] = float(ok.mean()) if ok.size else float("nan")
        row["std_across"] = float(ok.std(ddof=1)) if ok.size > 1 else float("nan")
        rows.append(row)
    summary: dict[str, Any] = {"realization": "mean"}
    summary.update({k: float(np.nanmean([r[k] for r in rows])) for k in rows[0]
                    if k != "realization"})
    spread = {"realization": "s.d. over realizations"}
    spread.update({k: float(np.nanstd([r[k] for r in rows], ddof=1)) for k in rows[0]
                   if k != "realization"})
    return [*rows, summary, spread]


def table_paper_comparison(ds: xr.Dataset, agg: xr.Dataset,
                           study: Study) -> list[dict[str, Any]]:
    """Every number of the paper's data file beside ours, with tolerance and verdict
    (:func:`isa_data.study.paper.paper_comparison`)."""
    from .paper import paper_comparison

    _need(ds, "air_voids")
    return paper_comparison(ds, agg, study)


TABLES: dict[str, Callable[[xr.Dataset, xr.Dataset, Study], list[dict[str, Any]]]] = {
    "table_cn_mean": table_cn,
    "table_delta": table_delta,
    "table_weibull": table_weibull,
    "table_same_samples": table_same_samples,
    "paper_comparison": table_paper_comparison,
    "table_grid_dependence": table_grid_dependence,
}


def _fmt(v: Any, nan: str = "nan") -> str:
    if isinstance(v, float):
        return nan if not math.isfinite(v) else f"{v:.4g}"
    return str(v)


def _write_table(rows: list[dict[str, Any]], stem: Path, title: str,
                 notes: tuple[str, ...] | list[str] = (), nan: str = "nan") -> list[Path]:
    cols = list(rows[0])
    csv_path, md_path = stem.with_suffix(".csv"), stem.with_suffix(".md")
    with atomic_path(csv_path) as tmp, open(tmp, "w", newline="") as fh:
        w = csv.DictWriter(fh, cols)
        w.writeheader()
        for r in rows:
            w.writerow({k: (repr(v) if isinstance(v, float) else v) for k, v in r.items()})
    lines = [f"# {title}", ""]
    lines += [f"{n}\n" for n in notes]
    lines += ["| " + " | ".join(cols) + " |", "|" + "---|" * len(cols)]
    lines += ["| " + " | ".join(_fmt(r[c], nan) for c in cols) + " |" for r in rows]
    with atomic_path(md_path) as tmp:
        tmp.write_text("\n".join(lines) + "\n")
    return [csv_path, md_path]


# ---------------------------------------------------------------------- all of it
def iter_figures(
    study: Study, ds: xr.Dataset | None = None, agg: xr.Dataset | None = None
) -> Iterator[tuple[str, Figure | None, str | None]]:
    """(name, figure, None) for each figure made, (name, None, reason) for each not made.

    ``ds`` and ``agg`` (the opened study and its aggregate) are computed here if not given.
    """
    if ds is None:
        ds = open_study(study)
    if agg is None:
        agg = aggregate(ds).compute()
    ds = ds.compute()
    render = _render_core()
    for name, fn in FIGURES.items():
        if name == "fig07_void_channels" and render is not None:
            yield name, None, "render_core"
            continue
        try:
            yield name, fn(ds, agg, study), None
        except MissingQuantity as exc:
            yield name, None, str(exc)
        except NotApplicable as exc:
            yield name, None, f"does not apply to this study ({exc})"


def _render_core() -> Callable[..., Any] | None:
    try:
        from ..mesh import render_core  # type: ignore[attr-defined]
    except ImportError:
        return None
    return render_core


def write_figures(source: Study | str | Path, out: str | Path | None = None,
                  *, log: Callable[[str], None] | None = None) -> list[Path]:
    """Write every figure (PNG, 150 dpi) and table (CSV + Markdown) of a study.

    Figures or tables that are not made are reported through ``log`` (default:
    stderr) with the reason, never skipped silently: those whose quantities the members
    lack, and those that do not fit the study's design (:class:`NotApplicable`: a plot
    against the swept parameter for a 2-D or non-numeric sweep, the aspect-ratio figure
    without an aspect-ratio sweep, the same-samples table without
    ``same_samples_across``).

    Returns
    -------
    list of pathlib.Path
        The files written.
    """
    import sys

    study = resolve_study(source)
    out = Path(out) if out is not None else study.output / "figures"
    out.mkdir(parents=True, exist_ok=True)
    log = log or (lambda msg: print(msg, file=sys.stderr))
    written: list[Path] = []
    ds = open_study(study).compute()
    agg = aggregate(ds)
    for name, fig, reason in iter_figures(study, ds, agg):
        path = out / f"{name}.png"
        if reason == "render_core":
            index = _densest_porous_member(agg, study)
            m = open_member(study, index)
            if "void" not in m:
                log(f"not written: {name}: the member holds no voxel field")
                continue
            render = _render_core()
            assert render is not None
            av = float(m["void"].values[m["mask"].values].mean())
            # The wall inset (voids near the side left out) must leave a core to show.
            width = float(m["x"].max() - m["x"].min())
            try:
                render(m, path, phase="void", inset=min(4.0, 0.1 * width),
                       title=f"{study.name}: void channels of "
                       f"{_member_label(study, index)} (this sample: {100 * av:.1f} % "
                       "air voids)")
            except ValueError as exc:  # e.g. a sample too small to render
                log(f"{name}: render_core failed ({exc}); writing the voxel view instead")
                fig = fig_void_channels(ds, agg, study)
            else:
                written.append(path)
                continue
        if fig is None:
            log(f"not written: {name}: {reason}")
            continue
        with atomic_path(path) as tmp:
            fig.savefig(tmp, dpi=150, format="png", bbox_inches="tight")
        plt.close(fig)
        written.append(path)
    titles = {"table_cn_mean": "Mean void coordination number <C_n> per level",
              "table_delta": "Directional connections delta per level; relative differences "
                             "(x vs y, z vs mean of x and y) in %",
              "table_weibull": "Weibull fit of relative void sizes per level: the "
                               "valid goodness of fit (ks_: parametric bootstrap) and the "
                               "paper's naive KS (naive_ks_: invalid for tied voxel data)",
              "table_same_samples": "Air voids of each realization (one stack) at every "
                                    "swept value, with mean and s.d. across them",
              "paper_comparison": "The paper's numbers (Granular Matter 2015) beside this "
                                  "study's",
              "table_grid_dependence": "Every measure at each grid step (same stacks): mean "
                                       "and s.d. over stacks, spread within a stack across "
                                       "grids, verdict"}
    for name, fn in TABLES.items():
        try:
            rows = fn(ds, agg, study)
        except MissingQuantity as exc:
            log(f"not written: {name}: {exc}")
            continue
        except NotApplicable as exc:
            log(f"not written: {name}: does not apply to this study ({exc})")
            continue
        notes: list[str] = []
        nan = "nan"
        if name == "paper_comparison":
            from .paper import notes as paper_notes

            notes, nan = paper_notes(), ""  # most cells are empty: blank reads better
        written += _write_table(rows, out / name, titles[name], notes, nan)
    return written
