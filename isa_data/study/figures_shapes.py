"""Study figures for particle shapes: ellipses (ellipsoids in 3D) swept by aspect ratio.

:func:`fig_aspect_ratio` follows the conventions of :mod:`isa_data.study.figures`
(same signature ``(ds, agg, study) -> Figure``, same exceptions): one horizontal slice
of realization 0 at each aspect ratio (voids black), and the directional connections
delta_x, delta_y, delta_z with the anisotropies against the aspect ratio, mean +- one
standard deviation over realizations. Elongated particles lying flat (c = b) leave
voids elongated in the plane, so delta_z should fall against delta_xy as the aspect
ratio rises; a preferred orientation also splits delta_x from delta_y.

The helpers and exceptions of :mod:`.figures` are imported when the figure is made,
so that :mod:`.figures` can import this module at its top.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np

if TYPE_CHECKING:
    import xarray as xr
    from matplotlib.figure import Figure

    from .definition import Study

__all__ = ["fig_aspect_ratio"]

#: Slices shown at most (the first values of the sweep, in increasing order).
_MAX_SLICES = 5
SWEPT = "aspect_ratio"


def _slice_members(study: Study, values: list[float], others: dict[str, int]) -> list[Any]:
    """(aspect ratio, member of realization 0) for up to _MAX_SLICES sweep values,
    in increasing aspect ratio, where the member holds its voxel field."""
    from .archive import open_member

    names = list(study.sweep)
    order = np.argsort(values)[:_MAX_SLICES]
    shown = []
    for pos in order:
        point = tuple(int(pos) if n == SWEPT else others[n] for n in names)
        if not study.member_path(study.member((*point, 0))).is_file():
            continue
        m = open_member(study, (*point, 0))
        if "void" in m:
            shown.append((float(values[pos]), m))
    return shown


def fig_aspect_ratio(ds: xr.Dataset, agg: xr.Dataset, study: Study) -> Figure:
    """Slices and directional connections of a study that sweeps ``aspect_ratio``.

    Top row: the middle horizontal slice of realization 0 at each aspect ratio
    (voids black, matter white, outside the sample grey). Bottom row: delta per axis
    against the aspect ratio (mean +- 1 s.d. over realizations), and the relative
    differences (delta_z - delta_xy) / delta_xy and (delta_x - delta_y) / delta_xy per
    member, then over realizations. If the study sweeps other parameters too, their
    first values are shown (and named in the title).

    Raises
    ------
    NotApplicable
        If the study does not sweep ``aspect_ratio``.
    MissingQuantity
        If the members hold no ``delta`` or no voxel field of realization 0.
    """
    import matplotlib.pyplot as plt

    from .definition import sweep_dim
    from .figures import MissingQuantity, NotApplicable, _need

    if SWEPT not in study.sweep:
        raise NotApplicable(f"the study does not sweep {SWEPT} "
                            f"(it sweeps {', '.join(study.sweep) or 'nothing'})")
    _need(ds, "delta", "delta_anisotropy")
    _need(agg, "delta_mean", "delta_std")
    dim = sweep_dim(SWEPT)
    values = [float(v) for v in study.sweep[SWEPT]]
    others = {n: 0 for n in study.sweep if n != SWEPT}
    pick = {sweep_dim(n): 0 for n in others}
    ds = ds.isel(pick).sortby(dim)
    agg = agg.isel(pick).sortby(dim)
    x = np.sort(np.asarray(values))
    shown = _slice_members(study, values, others)
    if not shown:
        raise MissingQuantity(
            "no member of realization 0 holds its voxel field (set keep_voxels = true)")

    ncol = max(len(shown), 2)
    fig = plt.figure(figsize=(3.3 * ncol, 7.4))
    grid = fig.add_gridspec(2, ncol * 2)
    for k, (value, m) in enumerate(shown):
        ax = fig.add_subplot(grid[0, 2 * k:2 * k + 2])
        z = m.sizes["z"] // 2
        void = m["void"].isel(z=z).values
        mask = m["mask"].isel(z=z).values
        image = np.where(mask, np.where(void, 0.0, 1.0), 0.8)
        xs, ys = m["x"].values, m["y"].values
        ax.imshow(image, cmap="gray", vmin=0, vmax=1, origin="lower", interpolation="nearest",
                  extent=(xs[0], xs[-1], ys[0], ys[-1]))
        av = float(void[mask].mean()) if mask.any() else float("nan")
        ax.set_title(f"aspect ratio {value:g}\nz = {float(m['z'][z]):.1f} mm: "
                     f"{100 * av:.1f} % voids", fontsize=9)
        ax.set_xlabel("x (mm)")
        ax.set_ylabel("y (mm)")

    half = ncol
    ax_d = fig.add_subplot(grid[1, :half])
    ax_a = fig.add_subplot(grid[1, half:])
    delta, spread = agg["delta_mean"], agg["delta_std"]
    adim = next(d for d in delta.dims if d != dim)
    width = 0.004 * max(np.ptp(x), 1e-9)
    for k, a in enumerate(delta[adim].values):
        ax_d.errorbar(x + (k - 1) * width, delta.sel({adim: a}).values,
                      yerr=np.nan_to_num(spread.sel({adim: a}).values), fmt="o-", capsize=3,
                      color=f"C{k}", label=f"delta_{a}")
    ax_d.set_xlabel("aspect ratio a / b (1)")
    ax_d.set_ylabel("connections per void point along the axis")
    ax_d.set_title("directional connections (mean ± 1 s.d. over realizations)", fontsize=9)
    rels = 100 * ds["delta_anisotropy"]
    for k, (rel, label) in enumerate((
            (rels.sel(anisotropy="z_xy"), "(delta_z - delta_xy) / delta_xy"),
            (rels.sel(anisotropy="x_y"), "(delta_x - delta_y) / delta_xy"))):
        ax_a.errorbar(x, rel.mean("realization").values,
                      yerr=np.nan_to_num(rel.std("realization", ddof=1).values), fmt="o-",
                      capsize=3, color=f"C{k + 3}", label=label)
    ax_a.axhline(0, color="0.5", lw=0.8)
    ax_a.set_xlabel("aspect ratio a / b (1)")
    ax_a.set_ylabel("relative difference (%)")
    ax_a.set_title("anisotropy: z against x-y, and x against y", fontsize=9)
    for ax in (ax_d, ax_a):
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7)
    also = "".join(f", {n} = {study.sweep[n][0]}" for n in others)
    count = int(agg[next(n for n in agg if n.endswith("_count"))].max())
    fig.suptitle(f"{study.name}: ellipsoids by aspect ratio{also} ({count} realizations per "
                 "point)", fontsize=10)
    fig.tight_layout()
    return fig
