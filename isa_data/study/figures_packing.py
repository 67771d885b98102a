"""The figure of a study that sweeps ``packing``: stacked planes against the direct 3D
packing (matplotlib, Agg backend; no display needed).

:func:`fig_packing` has the signature of the ``fig_*`` functions of
:mod:`isa_data.study.figures` (the opened study, its computed aggregate, the
:class:`~isa_data.study.definition.Study`) and raises
:class:`~isa_data.study.figures.NotApplicable` when the study does not sweep
``packing``, so that it can be one more entry of ``FIGURES``. The helpers and
exceptions of :mod:`.figures` (and matplotlib) are imported when the figure is made, so
that :mod:`.figures` can import this module at its top.

Top row: the directional connections delta_x, delta_y, delta_z against the packing
(mean +- one standard deviation over realizations, one series per point of the other
swept parameters), and the anisotropy (delta_z - delta_xy) / delta_xy of each member.
Below, for realization 0 of each packing: a horizontal slice (x, y) and a vertical one
(x, z) through the middle of the sample, voids black; the vertical slice shows the
layers of stacked planes that the direct packing does not have.
"""

from __future__ import annotations

import itertools
from typing import TYPE_CHECKING, Any

import numpy as np

if TYPE_CHECKING:
    import xarray as xr
    from matplotlib.figure import Figure

    from .definition import Study

__all__ = ["PACKING", "fig_packing"]

#: The swept parameter this figure is about.
PACKING = "packing"


def _others(study: Study) -> list[dict[str, Any]]:
    """Every combination of the other swept parameters, as {dim: value} selections."""
    from .definition import sweep_dim

    names = [n for n in study.sweep if n != PACKING]
    combos = itertools.product(*(study.sweep[n] for n in names))
    return [{sweep_dim(n): v for n, v in zip(names, combo, strict=True)} for combo in combos]


def _label(sel: dict[str, Any]) -> str:
    return ", ".join(f"{k} = {v:g}" if isinstance(v, int | float) else f"{k} = {v}"
                     for k, v in sel.items())


def _first_member(study: Study, packing_pos: int) -> xr.Dataset | None:
    """Realization 0 of the first sweep point with this packing that holds voxels."""
    from .archive import open_member

    names = list(study.sweep)
    ranges = [range(len(study.sweep[n])) if n != PACKING else [packing_pos] for n in names]
    for point in itertools.product(*ranges):
        if study.member_path(study.member((*point, 0))).is_file():
            m = open_member(study, (*point, 0))
            if "void" in m:
                return m
    return None


def _slice_image(void: np.ndarray, mask: np.ndarray) -> np.ndarray:
    return np.where(mask, np.where(void, 0.0, 1.0), 0.8)


def fig_packing(ds: xr.Dataset, agg: xr.Dataset, study: Study) -> Figure:
    """Delta per axis and anisotropy against the packing, and slices of each packing.

    Raises
    ------
    NotApplicable
        If the study does not sweep ``packing``.
    MissingQuantity
        If the members hold no ``delta`` (not analysed).
    """
    from .definition import sweep_dim
    from .figures import MissingQuantity, NotApplicable, plt  # plt: Agg, set up there

    if PACKING not in study.sweep:
        raise NotApplicable("the study does not sweep packing")
    for name, where in (("delta_mean", agg), ("delta_std", agg), ("delta", ds),
                        ("delta_anisotropy", ds)):
        if name not in where:
            raise MissingQuantity(f"the members hold no {name.split('_')[0]!r} (analyse them)")
    dim = sweep_dim(PACKING)
    packings = [str(v) for v in study.sweep[PACKING]]
    pos = np.arange(len(packings), dtype=float)
    others = _others(study)
    n_cols = max(2, len(packings))
    fig = plt.figure(figsize=(3.6 * n_cols, 10.5))
    grid = fig.add_gridspec(3, n_cols)
    ax_d = fig.add_subplot(grid[0, : n_cols // 2 if n_cols > 2 else 1])
    ax_a = fig.add_subplot(grid[0, n_cols // 2 if n_cols > 2 else 1:])
    swept = {sweep_dim(n) for n in study.sweep}
    adim = next(d for d in agg["delta_mean"].dims if d not in swept)  # the lattice axis
    width = 0.6 / max(3 * len(others), 1)
    for j, sel in enumerate(others):
        mean = agg["delta_mean"].sel(sel) if sel else agg["delta_mean"]
        std = agg["delta_std"].sel(sel) if sel else agg["delta_std"]
        for k, a in enumerate(mean[adim].values):
            shift = (3 * j + k - (3 * len(others) - 1) / 2) * width
            suffix = f" ({_label(sel)})" if sel else ""
            ax_d.errorbar(pos + shift, mean.sel({adim: a}).sel({dim: packings}).values,
                          yerr=np.nan_to_num(std.sel({adim: a}).sel({dim: packings}).values),
                          fmt="os^"[k % 3], capsize=3, color=f"C{k}",
                          alpha=1.0 if j == 0 else 0.6, label=f"delta_{a}{suffix}")
        rel = 100 * ds["delta_anisotropy"].sel(anisotropy="z_xy")
        rel = (rel.sel(sel) if sel else rel).sel({dim: packings})
        for i in range(len(packings)):
            vals = np.ravel(rel.isel({dim: i}).values)
            vals = vals[np.isfinite(vals)]
            ax_a.plot(np.full(vals.size, pos[i] + (j - (len(others) - 1) / 2) * 0.1), vals,
                      "o", color=f"C{j}", alpha=0.7,
                      label=(_label(sel) or "members") if i == 0 else None)
    for ax in (ax_d, ax_a):
        ax.set_xticks(pos, packings)
        ax.set_xlabel("packing (stacked planes or direct 3D)")
        ax.grid(alpha=0.3)
    ax_d.set_ylabel("void-void pairs per void point along the axis")
    ax_d.set_title("directional connections (mean ± 1 s.d.; equal: isotropic)", fontsize=9)
    ax_d.legend(fontsize=7)
    ax_a.axhline(0, color="0.5", lw=0.8)
    ax_a.set_ylabel("(delta_z - delta_xy) / delta_xy (%)")
    ax_a.set_title("anisotropy of each member: z against the mean of x and y", fontsize=9)
    ax_a.legend(fontsize=7)
    shown = 0
    for i, packing in enumerate(packings):
        m = _first_member(study, i)
        if m is None:
            continue
        shown += 1
        void, mask = m["void"].values, np.broadcast_to(m["mask"].values, m["void"].shape)
        x, y, z = (m[c].values for c in ("x", "y", "z"))
        k, j = void.shape[0] // 2, void.shape[1] // 2
        ax = fig.add_subplot(grid[1, i])
        ax.imshow(_slice_image(void[k], mask[k]), cmap="gray", vmin=0, vmax=1, origin="lower",
                  interpolation="nearest", extent=(x[0], x[-1], y[0], y[-1]))
        ax.set_title(f"{packing}: horizontal slice z = {z[k]:.1f} mm", fontsize=9)
        ax.set_xlabel("x (mm)")
        ax.set_ylabel("y (mm)")
        ax = fig.add_subplot(grid[2, i])
        ax.imshow(_slice_image(void[:, j, :], mask[:, j, :]), cmap="gray", vmin=0, vmax=1,
                  origin="lower", interpolation="nearest", extent=(x[0], x[-1], z[0], z[-1]))
        ax.set_title(f"{packing}: vertical slice y = {y[j]:.1f} mm", fontsize=9)
        ax.set_xlabel("x (mm)")
        ax.set_ylabel("z (mm)")
    if not shown:
        fig.text(0.5, 0.3, "no member of realization 0 holds its voxel field "
                 "(keep_voxels = true): no slices", ha="center", fontsize=9)
    fig.suptitle(f"{study.name}: stacked planes against the direct 3D packing "
                 f"(voids black, matter white)", fontsize=10)
    fig.tight_layout()
    return fig
