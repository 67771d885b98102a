"""``isa-data ct import``: a CT stack in, an isa-data sample file out.

The output is written with :func:`isa_data.io.save`, atomically: on any error no file
(not even a partial one) appears at the target path.
"""

from __future__ import annotations

import argparse
from typing import Any

__all__ = ["register"]


def _threshold(text: str) -> str | float:
    if text == "otsu":
        return text
    try:
        return float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"{text!r} is not 'otsu' nor a grey value"
        ) from None


def _void_value(text: str) -> float | int:
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number") from None
    return int(v) if v.is_integer() else v


def register(subparsers: Any) -> None:
    """Add ``ct`` with its ``import`` subcommand."""
    ct = subparsers.add_parser("ct", help="import real CT stacks as isa-data samples")
    sub = ct.add_subparsers(dest="ct_command", metavar="ACTION")
    sub.required = True
    p = sub.add_parser(
        "import",
        help="read, segment and mask a CT stack; write it as an isa-data NetCDF sample",
        description=(
            "Read a CT stack (multi-page TIFF, folder or glob of TIFF/PNG slices, raw, .npy "
            "or NetCDF), segment it into void and write it in the virtual sample's schema."
        ),
    )
    p.add_argument("path", nargs="+",
                   help="stack file, slice folder, quoted glob pattern or slice files")
    p.add_argument("-o", "--output", required=True, help="output NetCDF file (e.g. scan.nc)")
    p.add_argument("--voxel-size", type=float, nargs="+", metavar="MM",
                   help="voxel size in mm: one value (cubic) or three (dz dy dx); "
                        "overrides the file's calibration")
    p.add_argument("--void-value", type=_void_value, default=None,
                   help="binary stacks: the value that is void (e.g. 0)")
    p.add_argument("--threshold", type=_threshold, default=None,
                   help="grey stacks: 'otsu' or a grey value")
    p.add_argument("--nonfinite", choices=("void", "matter"), default=None,
                   help="float stacks: what NaN and inf voxels are (refused without it)")
    p.add_argument("--void-side", choices=("dark", "bright"), default="dark",
                   help="which side of the threshold is void (default dark: value <= t)")
    p.add_argument("--roi", default="auto",
                   help="auto (detect a core, default), whole, disc:X,Y,R or box:X0,X1,Y0,Y1 "
                        "(mm from the image's left edge and first row)")
    p.add_argument("--roi-margin", type=int, default=2,
                   help="voxels a detected core is shrunk by (default 2)")
    p.add_argument("--trim", type=int, nargs=2, default=(0, 0), metavar=("TOP", "BOTTOM"),
                   help="slices to drop at the top (last pages) and bottom (first pages)")
    p.add_argument("--shape", type=int, nargs=3, metavar=("NZ", "NY", "NX"),
                   help="raw volumes: shape")
    p.add_argument("--dtype", help="raw volumes: data type, e.g. uint8, uint16, float32")
    p.add_argument("--byte-order", choices=("little", "big", "native"), default="little",
                   help="raw volumes: byte order (default little)")
    p.add_argument("--offset", type=int, default=0, help="raw volumes: header bytes to skip")
    p.add_argument("--variable", help="plain NetCDF files: the 3-d variable holding the stack")
    lazy = p.add_mutually_exclusive_group()
    lazy.add_argument("--lazy", dest="lazy", action="store_const", const=True, default="auto",
                      help="always stream the stack by z slabs (default: above 64 MiB)")
    lazy.add_argument("--no-lazy", dest="lazy", action="store_const", const=False,
                      help="always read the whole stack into memory")
    p.add_argument("--complevel", type=int, default=4, help="zlib level 1-9 (default 4)")
    p.set_defaults(func=_import)


def _import(args: argparse.Namespace) -> int:
    from ..ct import read_ct
    from ..io import save
    from ._output import check_output_file

    check_output_file(args.output)
    voxel = args.voxel_size
    if voxel is not None and len(voxel) not in (1, 3):
        raise ValueError(f"--voxel-size takes one or three values in mm; got {len(voxel)}.")
    ds = read_ct(
        args.path[0] if len(args.path) == 1 else args.path,
        None if voxel is None else (voxel[0] if len(voxel) == 1 else tuple(voxel)),
        void_value=args.void_value,
        threshold=args.threshold,
        void_side=args.void_side,
        roi=args.roi,
        trim=tuple(args.trim),
        roi_margin=args.roi_margin,
        shape=args.shape,
        dtype=args.dtype,
        byte_order=args.byte_order,
        offset=args.offset,
        variable=args.variable,
        lazy=args.lazy,
        nonfinite=args.nonfinite,
    )
    out = save(ds, args.output, complevel=args.complevel)
    nz, ny, nx = ds.sizes["z"], ds.sizes["y"], ds.sizes["x"]
    dz, dy, dx = (float(v) for v in ds.attrs["voxel_size_mm"])
    voids = ds.attrs["ct_void_voxels"] / ds.attrs["ct_sample_voxels"]
    print(
        f"{out}: {nz} x {ny} x {nx} voxels of {dz:g} x {dy:g} x {dx:g} mm "
        f"({ds.attrs['voxel_size_origin']}), {ds.attrs['segmentation']}, roi {ds.attrs['roi']}, "
        f"air voids {voids:.4f}"
    )
    return 0
