"""``isa-data analyse``: measure a sample's void structure, print a summary, save it."""

from __future__ import annotations

import argparse
import math
import time
from typing import TYPE_CHECKING

if TYPE_CHECKING:  # imported where used: ``isa-data --help`` must not load xarray
    import xarray as xr

__all__ = ["register", "summary_table"]

#: (variable, label, format) rows of the summary table.
_ROWS: tuple[tuple[str, str, str], ...] = (
    ("air_voids", "air voids", "{:.4f}"),
    ("effective_air_voids", "effective (top-bottom) air voids", "{:.4f}"),
    ("percolates", "percolates", "{}"),
    ("void_count", "voids (6-connected)", "{:d}"),
    ("weibull_beta", "Weibull beta", "{:.4g}"),
    ("weibull_theta", "Weibull theta", "{:.4g}"),
    ("weibull_ks_pvalue", "Weibull KS p-value", "{:.3g}"),
    ("cn_mean", "mean coordination number", "{:.3f}"),
    ("surface_area", "void surface area", "{:.6g}"),
    ("specific_surface", "specific surface (per sample volume)", "{:.4g}"),
    ("surface_per_void_volume", "surface per void volume", "{:.4g}"),
    ("matter_distance_mean", "mean matter distance", "{:.4g}"),
    ("matter_distance_max", "max matter distance", "{:.4g}"),
)


def _value(da: xr.DataArray, fmt: str) -> str:
    v = da.values.item()
    if isinstance(v, float) and math.isnan(v):
        return "nan"
    if fmt == "{:d}":
        return fmt.format(int(v))
    if fmt == "{}":
        return "yes" if bool(v) else "no"
    return fmt.format(float(v))


def summary_table(ds: xr.Dataset) -> str:
    """A compact text table of the scalar results of :func:`isa_data.analyse`."""
    rows = []
    for name, label, fmt in _ROWS:
        if name in ds:
            units = ds[name].attrs.get("units", "1")
            value = _value(ds[name], fmt)
            if "z_measures" in ds[name].attrs:  # one slice: no bottom-to-top meaning
                value, units = "n/a", "(one slice: z needs two)"
            rows.append((label, value, "" if units == "1" else units))
    if "delta" in ds:
        d = ds["delta"]
        rows.append(
            (
                "delta x / y / z",
                " / ".join(f"{float(d.sel(axis=a)):.4f}" for a in ("x", "y", "z")),
                "",
            )
        )
    if "delta_anisotropy" in ds:
        a = ds["delta_anisotropy"].values
        rows.append(("delta anisotropy x-y / z-xy", f"{a[0]:+.2%} / {a[1]:+.2%}", ""))
    w0 = max(len(r[0]) for r in rows)
    w1 = max(len(r[1]) for r in rows)
    return "\n".join(f"{a:<{w0}}  {b:>{w1}}  {c}".rstrip() for a, b, c in rows)


def _run(args: argparse.Namespace) -> int:
    from ..analysis import analyse
    from ..io import open_sample, save
    from ._output import check_output_file

    if args.output:
        check_output_file(args.output)
    ds = open_sample(args.sample)
    start = time.perf_counter()
    out = analyse(
        ds,
        connectivity=args.connectivity,
        radial_bin_mm=args.radial_bin,
        distance_bin_mm=args.distance_bin,
        min_void_voxels=args.min_void_voxels,
        threads=args.threads,
    )
    seconds = time.perf_counter() - start
    nz, ny, nx = ds["void"].shape
    print(f"{args.sample}: {nz} x {ny} x {nx} points, analysed in {seconds:.2f} s")
    print(summary_table(out))
    if args.output:
        path = save(out, args.output)
        print(f"saved {path}")
    return 0


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add the ``analyse`` subcommand."""
    p = subparsers.add_parser(
        "analyse",
        help="measure the void structure of a sample (CT-style) and save the results",
        description=(
            "Measure air voids, profiles, coordination numbers, directional connections, "
            "voids and their Weibull fit, percolation, specific surface and matter distance "
            "of a sample file, print a summary and optionally save the analysed Dataset."
        ),
    )
    p.add_argument("sample", help="sample NetCDF file (from isa-data generate or a CT import)")
    p.add_argument("-o", "--output", help="write the analysed Dataset to this NetCDF file")
    p.add_argument(
        "--connectivity",
        type=int,
        choices=(6, 18, 26),
        default=26,
        help="neighbourhood of the coordination numbers (default 26)",
    )
    p.add_argument(
        "--radial-bin", type=float, default=2.0, help="annulus width, mm (default 2)"
    )
    p.add_argument(
        "--distance-bin",
        type=float,
        default=None,
        help="matter-distance histogram bin, mm (default: the largest grid step)",
    )
    p.add_argument(
        "--min-void-voxels",
        type=int,
        default=1,
        help="leave smaller voids out of the void table and Weibull fit (default 1: keep all)",
    )
    p.add_argument("--threads", type=int, default=None, help="worker threads (default: all CPUs)")
    p.set_defaults(func=_run)
