"""``isa-data generate``: one virtual sample to a NetCDF file."""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path
from typing import Any

from ..params import ISAParams
from .progress import StageProgress

#: parameter -> (type, help). Units in every help text.
PARAM_OPTIONS: dict[str, tuple[Any, str]] = {
    "domain": (str, "cross-section: disc or rectangle (default disc)"),
    "diameter": (float, "disc diameter, mm (default 100)"),
    "width": (float, "rectangle side along x, mm"),
    "length": (float, "rectangle side along y, mm"),
    "height": (float, "height of the sampled window, mm (default 60)"),
    "n_first": (int, "seeds of the first generation (default 500 per 100 x 100 mm, by area)"),
    "schedule": (str, "later generations as 'pvr:seeds,...', e.g. '0.45:200,0.35:400,0:600' "
                      "(default the author's, scaled by area)"),
    "r0": (float, "initial particle radius, mm (default 0.01)"),
    "dr": (float, "growth step, mm (default 0.01)"),
    "r_max": (float, "largest particle radius, mm (default 70)"),
    "growth": (str, "exact (continuous limit, default) or stepwise (the paper's fixed-dr sweeps)"),
    "target_pvr": (float, "planar void ratio at which a plane stops, 0-1 (default 0.30)"),
    "mu": (float, "overlap factor of stacked planes, 0 <= mu < 1 (default 0.8)"),
    "eps": (float, "horizontal grid spacing, mm (default 0.4)"),
    "dz": (float, "spacing of sampling planes, mm (default eps)"),
    "shape": (str, "particle shape: circle (spheres, default) or ellipse (ellipsoids)"),
    "aspect_ratio": (float, "major / minor semi-axis of each ellipse, >= 1 (default 1)"),
    "aspect_ratio_max": (float, "draw each aspect ratio uniformly up to this (default: fixed)"),
    "orientation": (float, "preferred direction of major axes, degrees from x (default uniform)"),
    "orientation_spread": (float, "s.d. of the direction about --orientation, degrees (default 0)"),
    "third_axis": (str, "vertical semi-axis of an ellipsoid: minor (default), major or mean"),
    "packing": (str, "stacked (ISA planes, default) or direct3d (growth in the volume)"),
    "target_void_ratio": (float, "void ratio at which a direct3d packing stops, 0-1 "
                                 "(default target_pvr)"),
    "window": (str, "sampled window: complete (the complete stack, default) or stack (the "
                    "whole stack, floating end layers included: the bathtub profile)"),
    "stacking_rule": (str, "centred (particles centred on their plane, default) or resting "
                           "(particles resting on it)"),
}


def parse_schedule(text: str) -> tuple[tuple[float, int], ...]:
    """'0.45:200,0.35:400,0:600' -> ((0.45, 200), (0.35, 400), (0.0, 600))."""
    def count(n: str) -> int:
        value = float(n)  # '1e12' is a whole number too; its size is check_work's concern
        if not value.is_integer():
            raise ValueError(n)
        return int(value)

    try:
        rows = [item.split(":") for item in text.split(",") if item.strip()]
        return tuple((float(b), count(n)) for b, n in rows)
    except (ValueError, OverflowError):
        raise ValueError(
            f"--schedule {text!r} is not valid; give 'pvr:seeds' pairs such as "
            "'0.45:200,0.35:400,0:600'."
        ) from None


def add_param_options(parser: argparse.ArgumentParser) -> None:
    """Add ``--params FILE`` and one option per ISAParams field."""
    group = parser.add_argument_group("sample parameters (override --params)")
    group.add_argument("--params", metavar="FILE", type=Path,
                       help="parameters from a .toml or .json file")
    for name, (kind, text) in PARAM_OPTIONS.items():
        group.add_argument(f"--{name.replace('_', '-')}", dest=name, type=kind, default=None,
                           help=text)


def params_from_args(args: argparse.Namespace) -> ISAParams:
    """ISAParams from ``--params`` and the per-parameter options."""
    base = ISAParams.from_file(args.params).to_dict() if args.params else {}
    for name in PARAM_OPTIONS:
        value = getattr(args, name)
        if value is not None:
            base[name] = parse_schedule(value) if name == "schedule" else value
    return ISAParams.from_dict(base)


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "generate",
        help="generate one virtual sample",
        description="Generate one ISA virtual sample and save it to NetCDF4.",
    )
    add_param_options(p)
    p.add_argument("--seed", type=int, default=0, help="seed of the sample (default 0)")
    p.add_argument("-o", "--output", type=Path, required=True, metavar="FILE",
                   help="output NetCDF file (.nc)")
    p.add_argument("--threads", type=int, default=None, help="threads (default: all CPUs)")
    p.add_argument("-q", "--quiet", action="store_true", help="no progress, no summary")
    p.add_argument("--force", action="store_true",
                   help="run even if the estimated work (planes, particles) is above the limits")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from ..generator.generate import generate
    from ..io import save
    from ._output import check_output_file

    params = params_from_args(args)
    params.check_work(force=args.force)
    params.check_fits_memory()
    check_output_file(args.output, suffixes=(".nc", ".nc4", ".netcdf"))
    progress = None if args.quiet else StageProgress(sys.stderr)
    t0 = time.perf_counter()
    ds = generate(params, args.seed, threads=args.threads, progress=progress, force=args.force)
    t_gen = time.perf_counter() - t0
    path = save(ds, args.output)
    t_all = time.perf_counter() - t0
    if progress is not None:
        progress.close()
    if not args.quiet:
        nz, ny, nx = params.grid_shape
        print(summary_table([
            ("air voids", f"{100 * float(ds.air_voids):.2f} %"),
            # A direct 3D packing has no planes.
            ("planes", f"{ds.sizes['plane']}" if "plane" in ds.sizes else "none (direct3d)"),
            ("particles", f"{ds.sizes['particle']:,}"),
            ("grid", f"{nz} x {ny} x {nx} (eps {params.eps} mm, dz {params.dz_mm} mm)"),
            ("time", f"{t_gen:.2f} s generate, {t_all:.2f} s with saving"),
            ("file", f"{path} ({path.stat().st_size / 2**20:.1f} MiB)"),
        ]))
    return 0


def summary_table(rows: list[tuple[str, str]]) -> str:
    """Two aligned columns, one row per line."""
    width = max(len(k) for k, _ in rows)
    return "\n".join(f"{k:<{width}}  {v}" for k, v in rows)
