"""Compare a CT scan with virtual samples: a side-by-side table, distances, figures.

Every input is analysed with :func:`isa_data.analyse` unless it already carries the
results. The table is a Dataset with one row per sample along the dimension
``sample`` (the scan first), so it saves and prints like any isa-data Dataset. Where
two distributions are compared, the two-sample Kolmogorov-Smirnov test gives the
distance: void volumes (mm3) and relative void sizes lambda = V / V_max of each sample
against the scan's, and of the pooled virtual ensemble against the scan.

Matter distances depend on the resolution (the paper: compare only at equal
resolution); the table records every sample's grid spacing and the attribute
``equal_resolution`` says whether they all match.
"""

from __future__ import annotations

import json
import os
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
import xarray as xr

from .. import schema
from ..io import atomic_path

__all__ = ["SCALARS", "compare", "comparison_figures", "comparison_table"]

#: Scalar results compared side by side: (variable, label, format).
SCALARS: tuple[tuple[str, str, str], ...] = (
    ("air_voids", "air voids", "{:.4f}"),
    ("effective_air_voids", "effective (top-bottom) air voids", "{:.4f}"),
    ("percolates", "percolates", "{:.0f}"),
    ("void_count", "voids (6-connected)", "{:.0f}"),
    ("cn_mean", "mean coordination number <C_n>", "{:.3f}"),
    ("weibull_beta", "Weibull beta", "{:.4g}"),
    ("weibull_theta", "Weibull theta", "{:.4g}"),
    ("weibull_ks_statistic", "Weibull fit KS statistic", "{:.3g}"),
    ("weibull_ks_pvalue", "Weibull fit KS p-value", "{:.3g}"),
    ("specific_surface", "specific surface S_V (mm-1)", "{:.4g}"),
    ("surface_per_void_volume", "surface per void volume (mm-1)", "{:.4g}"),
    ("matter_distance_mean", "mean matter distance (mm)", "{:.4g}"),
    ("matter_distance_max", "max matter distance (mm)", "{:.4g}"),
)

_KS = ("ks_void_volume_statistic", "ks_void_volume_pvalue",
       "ks_void_lambda_statistic", "ks_void_lambda_pvalue")


def _analysed(ds: xr.Dataset, options: dict[str, Any]) -> xr.Dataset:
    if all(name in ds for name, _, _ in SCALARS) and "void_volume" in ds and "delta" in ds:
        return ds
    schema.require_voxel_field(ds)
    try:
        from ..analysis import analyse
    except ImportError:  # pragma: no cover - only before the analysis is merged
        raise ValueError(
            "this Dataset is not analysed and isa_data.analyse is not available; pass "
            "analysed Datasets."
        ) from None

    return analyse(ds, **options)


def _label(ds: xr.Dataset, default: str) -> str:
    src = ds.attrs.get("source")
    if ds.attrs.get("isa_kind") == "ct" and isinstance(src, str):
        return Path(src).name or default
    return default


def _ks(a: np.ndarray, b: np.ndarray) -> tuple[float, float]:
    a = np.asarray(a, dtype=np.float64)
    b = np.asarray(b, dtype=np.float64)
    if a.size == 0 or b.size == 0:
        return float("nan"), float("nan")
    from scipy import stats  # slow to import: only on use

    res = stats.ks_2samp(a, b)
    return float(res.statistic), float(res.pvalue)


def compare(
    scan: xr.Dataset,
    samples: Sequence[xr.Dataset],
    *,
    names: Sequence[str] | None = None,
    analyse_options: dict[str, Any] | None = None,
    figures: str | os.PathLike[str] | None = None,
) -> xr.Dataset:
    """Compare a scan with one or more samples, side by side.

    Parameters
    ----------
    scan : xarray.Dataset
        The reference (usually a CT import from :func:`isa_data.read_ct`), analysed
        or not.
    samples : sequence of xarray.Dataset
        Samples to compare with it (virtual or other scans), analysed or not.
    names : sequence of str, optional
        One name per Dataset, scan first; default: the scan's file name, then
        "sample 1", "sample 2", ...
    analyse_options : dict, optional
        Keyword arguments for :func:`isa_data.analyse` on inputs not yet analysed.
    figures : path-like, optional
        Folder to write the overlay figures to (:func:`comparison_figures`); their
        paths are listed in the attribute ``figures``.

    Returns
    -------
    xarray.Dataset
        Dimension ``sample`` (scan first): every variable of :data:`SCALARS`,
        ``delta`` (sample, axis), ``grid_spacing`` (sample, spacing_axis),
        ``sample_kind``, and the two-sample KS distances to the scan of the void
        volumes and of lambda (NaN on the scan's own row). The attributes hold the
        pooled virtual ensemble's KS distances to the scan, the ensemble's mean and
        standard deviation of each scalar, and ``equal_resolution``.
    """
    if not samples:
        raise ValueError("compare needs at least one sample besides the scan.")
    options = dict(analyse_options or {})
    data = [_analysed(scan, options), *(_analysed(s, options) for s in samples)]
    if names is None:
        names = [_label(scan, "scan"), *(f"sample {k + 1}" for k in range(len(samples)))]
    names = [str(n) for n in names]
    if len(names) != len(data):
        raise ValueError(f"names has {len(names)} entries for {len(data)} Datasets.")
    if len(set(names)) != len(names):
        raise ValueError(f"names must be unique; got {names}.")

    out = xr.Dataset(coords={"sample": ("sample", np.array(names, dtype=object))})
    for name, _, _ in SCALARS:
        out[name] = ("sample", np.array([float(d[name].values) for d in data]))
    out["delta"] = (("sample", "axis"),
                    np.array([[float(d["delta"].sel(axis=a)) for a in ("x", "y", "z")]
                              for d in data]))
    out = out.assign_coords(axis=("axis", np.array(["x", "y", "z"], dtype=object)))
    spacing = np.array([schema.spacing(d) for d in data])
    out["grid_spacing"] = (("sample", "spacing_axis"), spacing)
    out = out.assign_coords(spacing_axis=("spacing_axis", np.array(["z", "y", "x"],
                                                                   dtype=object)))
    out["sample_kind"] = ("sample", np.array([str(d.attrs.get("isa_kind", "unknown"))
                                              for d in data], dtype=object))
    ref_v = data[0]["void_volume"].values
    ref_l = data[0]["void_lambda"].values
    ks = np.full((len(data), 4), np.nan)
    for k, d in enumerate(data[1:], start=1):
        ks[k, :2] = _ks(ref_v, d["void_volume"].values)
        ks[k, 2:] = _ks(ref_l, d["void_lambda"].values)
    for j, name in enumerate(_KS):
        out[name] = ("sample", ks[:, j])

    attrs: dict[str, Any] = {
        "title": "comparison of a scan with samples",
        "isa_kind": "comparison",
        "reference": names[0],
        "equal_resolution": int(bool(np.allclose(spacing, spacing[0], rtol=1e-6))),
        "ks_method": "scipy.stats.ks_2samp, two-sided, against the reference's voids",
    }
    pooled_v = np.concatenate([d["void_volume"].values for d in data[1:]])
    pooled_l = np.concatenate([d["void_lambda"].values for d in data[1:]])
    attrs["pooled_ks_void_volume_statistic"], attrs["pooled_ks_void_volume_pvalue"] = _ks(
        ref_v, pooled_v)
    attrs["pooled_ks_void_lambda_statistic"], attrs["pooled_ks_void_lambda_pvalue"] = _ks(
        ref_l, pooled_l)
    for name, _, _ in SCALARS:
        vals = out[name].values[1:]
        attrs[f"ensemble_mean_{name}"] = float(np.mean(vals))
        attrs[f"ensemble_std_{name}"] = float(np.std(vals, ddof=1)) if vals.size > 1 else 0.0
    if figures is not None:
        attrs["figures"] = json.dumps([str(p) for p in comparison_figures(data, names, figures)])
    out.attrs.update(attrs)
    out.attrs["isa_schema_version"] = schema.SCHEMA_VERSION
    out.attrs["Conventions"] = schema.CONVENTIONS
    # Results keep the analysis' units where they have them (delta, Weibull, ...).
    for name in (*(n for n, _, _ in SCALARS), "delta"):
        units = data[0][name].attrs.get("units")
        if units is not None:
            out[name].attrs["units"] = units
    return schema.annotate(out)


def comparison_table(cmp: xr.Dataset) -> str:
    """The comparison as a text table: one row per measure, one column per sample."""
    names = [str(n) for n in cmp["sample"].values]
    ensemble = len(names) > 2
    header = ["measure", *names] + (["samples mean ± sd"] if ensemble else [])
    rows = [header]

    def cells(values: np.ndarray, fmt: str) -> list[str]:
        return ["nan" if not np.isfinite(v) else fmt.format(v) for v in values]

    for name, label, fmt in SCALARS:
        row = [label, *cells(cmp[name].values, fmt)]
        if ensemble:
            m = cmp.attrs[f"ensemble_mean_{name}"]
            s = cmp.attrs[f"ensemble_std_{name}"]
            row.append(f"{fmt.format(m)} ± {fmt.format(s)}")
        rows.append(row)
    for j, a in enumerate(("x", "y", "z")):
        rows.append([f"delta_{a}", *cells(cmp["delta"].values[:, j], "{:.4f}")]
                    + ([""] if ensemble else []))
    for name, label in (("ks_void_volume_statistic", "KS distance to scan: void volume"),
                        ("ks_void_volume_pvalue", "  p-value"),
                        ("ks_void_lambda_statistic", "KS distance to scan: lambda"),
                        ("ks_void_lambda_pvalue", "  p-value")):
        pooled = cmp.attrs.get(f"pooled_{name}")
        rows.append([label, "-", *cells(cmp[name].values[1:], "{:.3g}")]
                    + ([f"pooled {pooled:.3g}"] if ensemble else []))
    widths = [max(len(r[i]) for r in rows) for i in range(len(header))]
    lines = ["  ".join(c.ljust(w) if i == 0 else c.rjust(w)
                       for i, (c, w) in enumerate(zip(r, widths, strict=True))).rstrip()
             for r in rows]
    lines.insert(1, "-" * len(lines[0]))
    if not cmp.attrs.get("equal_resolution", 1):
        lines.append("note: grid spacings differ; matter distances are not comparable "
                     "(the paper compares them only at equal resolution).")
    return "\n".join(lines)


def _savefig(fig: Any, path: Path) -> Path:
    with atomic_path(path) as tmp:
        fig.savefig(tmp, format="png", dpi=110)
    return path


def comparison_figures(
    datasets: Sequence[xr.Dataset],
    names: Sequence[str],
    folder: str | os.PathLike[str],
) -> list[Path]:
    """Overlay figures of analysed Datasets (reference first), written as PNG files.

    Vertical profile (against relative height, since heights may differ), radial
    profile, C_n histogram, Weibull probability plot and CDF of lambda, and the middle
    slice of each sample side by side at one mm scale. Each file is written atomically.
    """
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    written: list[Path] = []
    styles = [dict(color="k", lw=2.0)] + [dict(lw=1.0, alpha=0.8)] * (len(datasets) - 1)

    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(10, 4))
    for d, n, st in zip(datasets, names, styles, strict=True):
        z = d["z"].values
        h = (z - z[0]) / max(z[-1] - z[0], 1e-12)
        ax1.plot(d["air_voids_profile"].values, h, label=n, **st)
        # Markers too: a small scan may have a single annulus, which a line would hide.
        ax2.plot(d["radius"].values, d["radial_air_voids_mean"].values, marker="o", ms=3,
                 label=n, **st)
    ax1.set(xlabel="air void content", ylabel="relative height z / H",
            title="vertical profile")
    ax2.set(xlabel="distance from the axis (mm)", ylabel="air void content",
            title="radial profile")
    ax1.legend(fontsize=8)
    fig.tight_layout()
    written.append(_savefig(fig, folder / "profiles.png"))
    plt.close(fig)

    fig, ax = plt.subplots(figsize=(6, 4))
    for d, n, st in zip(datasets, names, styles, strict=True):
        ax.plot(d["cn"].values, d["cn_histogram"].values, marker="o", ms=3, label=n, **st)
    ax.set(xlabel="void coordination number C_n", ylabel="fraction of void points",
           title="C_n histogram")
    ax.legend(fontsize=8)
    fig.tight_layout()
    written.append(_savefig(fig, folder / "cn_histogram.png"))
    plt.close(fig)

    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(10, 4))
    for d, n, st in zip(datasets, names, styles, strict=True):
        lam = np.sort(d["void_lambda"].values)
        lam = lam[lam > 0]
        if lam.size == 0:
            continue
        f = (np.arange(1, lam.size + 1) - 0.3) / (lam.size + 0.4)  # median ranks
        line = ax1.plot(np.log(lam), np.log(-np.log1p(-f)), ".", ms=3, label=n,
                        color=st.get("color"))[0]
        beta, theta = float(d["weibull_beta"]), float(d["weibull_theta"])
        if np.isfinite(beta) and np.isfinite(theta):
            xs = np.linspace(np.log(lam[0]), np.log(lam[-1]), 50)
            ax1.plot(xs, beta * (xs - np.log(theta)), "-", color=line.get_color(), lw=0.8)
            grid = np.geomspace(lam[0], lam[-1], 200)
            ax2.plot(grid, 1 - np.exp(-((grid / theta) ** beta)), "-",
                     color=line.get_color(), lw=0.8)
        ax2.step(lam, f, where="post", label=n, color=line.get_color(),
                 lw=st.get("lw", 1.0))
    ax1.set(xlabel="ln lambda", ylabel="ln(-ln(1 - F))", title="Weibull probability plot")
    ax2.set(xscale="log", xlabel="lambda = V / V_max", ylabel="F",
            title="CDF of relative void size (steps: data, lines: fit)")
    ax1.legend(fontsize=8)
    fig.tight_layout()
    written.append(_savefig(fig, folder / "weibull.png"))
    plt.close(fig)

    fig, axes = plt.subplots(1, len(datasets), figsize=(3.2 * len(datasets), 3.4),
                             squeeze=False)
    half = max(max(abs(float(d["x"].values[0])), abs(float(d["x"].values[-1])),
                   abs(float(d["y"].values[0])), abs(float(d["y"].values[-1])))
               for d in datasets)
    for ax, d, n in zip(axes[0], datasets, names, strict=True):
        k = d.sizes["z"] // 2
        img = np.where(d["mask"].values[k], d["void"].values[k].astype(float), np.nan)
        x, y = d["x"].values, d["y"].values
        dx, dy = schema.spacing(d)[2], schema.spacing(d)[1]
        ax.imshow(img, cmap="gray_r", vmin=0, vmax=1, origin="lower", interpolation="nearest",
                  extent=(x[0] - dx / 2, x[-1] + dx / 2, y[0] - dy / 2, y[-1] + dy / 2))
        ax.set(xlim=(-half, half), ylim=(-half, half), xlabel="x (mm)",
               title=f"{n}\nz = {float(d['z'].values[k]):.2f} mm")
    axes[0][0].set_ylabel("y (mm)")
    fig.tight_layout()
    written.append(_savefig(fig, folder / "slices.png"))
    plt.close(fig)
    return written
