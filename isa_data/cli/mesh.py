"""``isa-data mesh``: a surface, volume mesh or image of one phase of a sample file."""

from __future__ import annotations

import argparse
import sys


def _numbers(text: str, what: str) -> list[float]:
    try:
        return [float(v) for v in text.split(",")]
    except ValueError:
        raise ValueError(
            f"--crop {what}: expected comma-separated numbers in mm, got {text!r}."
        ) from None


def parse_crop(text: str) -> dict[str, list[float]]:
    """``box:z0,z1,y0,y1,x0,x1`` or ``cyl:cx,cy,r[,z0,z1]`` (mm) -> keyword for the crop."""
    kind, sep, rest = text.partition(":")
    if not sep or kind not in ("box", "cyl"):
        raise ValueError(
            f"--crop {text!r} is not understood; "
            "use box:z0,z1,y0,y1,x0,x1 or cyl:cx,cy,r[,z0,z1] (mm)."
        )
    vals = _numbers(rest, kind)
    if kind == "box":
        if len(vals) != 6:
            raise ValueError(f"--crop box needs 6 numbers z0,z1,y0,y1,x0,x1 (mm); got {len(vals)}.")
        return {"box": vals}
    if len(vals) not in (3, 5):
        raise ValueError(
            f"--crop cyl needs cx,cy,r or cx,cy,r,z0,z1 (mm); got {len(vals)} numbers."
        )
    return {"cylinder": vals}


def choose_source(args: argparse.Namespace, ds) -> str:
    """``--from``: "auto" meshes the particles when the file has a particle table and
    the output is a plain surface (no crop, coarsen, keep or decimation: those work on
    voxels), else the voxels."""
    from ..analysis.continuous import has_particles
    from ..mesh.surface import SURFACE_FORMATS

    choice = getattr(args, "source", "auto")
    if choice != "auto":
        if choice == "particles" and not has_particles(ds):
            raise ValueError(
                f"--from particles: {args.sample} has no particle table (saved without "
                "particles, or a CT scan); use --from voxels."
            )
        return choice
    fmt = (args.format or args.output.rsplit(".", 1)[-1]).lower()
    plain = not (args.crop or args.coarsen != 1 or args.keep or args.decimate is not None)
    return "particles" if has_particles(ds) and fmt in SURFACE_FORMATS and plain else "voxels"


def run(args: argparse.Namespace) -> int:
    from ..mesh import export_mesh

    crop = parse_crop(args.crop) if args.crop else {}
    # Validate everything cheap before reading the sample.
    if args.coarsen < 1:
        raise ValueError(f"--coarsen must be an integer >= 1; got {args.coarsen}.")
    if args.smooth < 0:
        raise ValueError(f"--smooth must be an integer >= 0; got {args.smooth}.")
    if args.decimate is not None and not 0 < args.decimate <= 1:
        raise ValueError(
            f"--decimate must be in (0, 1] (fraction of triangles kept); got {args.decimate}."
        )
    if args.keep is not None:
        from ..mesh.select import parse_keep

        parse_keep(args.keep)
    if args.refine is not None and args.refine < 1:
        raise ValueError(f"--refine must be an integer >= 1; got {args.refine}.")
    from ..io import open_sample
    from ..mesh.surface import check_smooth
    from ._output import check_output_file
    from .progress import StageProgress

    check_smooth(args.smooth, force=args.force)
    check_output_file(args.output)
    ds = open_sample(args.sample)
    source = choose_source(args, ds)
    particle_options = {
        f"--refine {args.refine}": args.refine is not None,
        "--split": args.split,
        "--no-warp": args.no_warp,
    }
    for flag, used in particle_options.items():
        if source == "voxels" and used:
            raise ValueError(
                f"{flag} applies to meshes from the particles, but this one is made from the "
                "voxels (--from voxels, or an option or format only the voxels serve); leave "
                f"{flag.split()[0]} out."
            )
    progress = StageProgress(sys.stderr) if args.smooth or source == "particles" else None
    out = export_mesh(
        ds,
        args.output,
        phase=args.phase,
        format=args.format,
        coarsen_by=args.coarsen,
        coarsen_rule=args.coarsen_rule,
        keep=args.keep,
        smooth=args.smooth,
        decimate_to=args.decimate,
        source=source,
        refine=args.refine,
        split=args.split,
        warp=not args.no_warp,
        force=args.force,
        progress=progress,
        **crop,
    )
    if progress is not None:
        progress.close()
    print(f"wrote {out} ({out.stat().st_size / 2**20:.2f} MiB, from the {source})")
    return 0


def register(subparsers) -> None:
    from ..mesh import FORMATS

    p = subparsers.add_parser(
        "mesh",
        help="write a surface (stl, ply, obj), volume mesh (vtu, msh) or image (vti) of a phase",
        description=(
            "Mesh one phase of a sample for FEM/CFD: a closed marching-cubes surface in mm "
            "(stl, ply, obj), a hexahedral voxel mesh with phase and void-label cell data "
            "(vtu, msh), or the voxel field as VTK image data for ParaView (vti). Options are "
            "applied in the order crop, coarsen, keep."
        ),
    )
    p.add_argument("sample", help="sample file (.nc) written by isa-data")
    p.add_argument("-o", "--output", required=True, help="output file; its suffix gives the format")
    p.add_argument("--phase", choices=("void", "matter"), default="void", help="phase to mesh")
    p.add_argument(
        "--format", choices=FORMATS, default=None, help="output format (default: suffix)"
    )
    p.add_argument(
        "--crop",
        metavar="ROI",
        help="region in mm: box:z0,z1,y0,y1,x0,x1 or cyl:cx,cy,r[,z0,z1] (a sub-core)",
    )
    p.add_argument("--coarsen", type=int, default=1, metavar="N", help="merge N^3 blocks of points")
    p.add_argument(
        "--coarsen-rule",
        choices=("majority", "any"),
        default="majority",
        help="coarse point is void if most (majority) or any of its points are",
    )
    p.add_argument(
        "--keep",
        metavar="WHICH",
        help="keep only 'percolating' voids (bottom to top) or 'largest:N' voids",
    )
    p.add_argument(
        "--from",
        dest="source",
        choices=("auto", "particles", "voxels"),
        default="auto",
        help="build the surface from the particle table (exact sphere surfaces on a grid "
        "--refine times finer) or from the voxels; auto: particles when the file has them "
        "and the output is a plain surface, else voxels",
    )
    p.add_argument(
        "--refine", type=int, default=None, metavar="N",
        help="--from particles: grid N times finer than the sample's (default 2)",
    )
    p.add_argument(
        "--split", action="store_true",
        help="--from particles: split every edge at a point of the sphere or crease (void "
        "within 0.7 %% on the default core against -1.85 %% without; four times the "
        "triangles, 2 to 3 %% of them folded)",
    )
    p.add_argument(
        "--no-warp", action="store_true",
        help="--from particles: keep the lattice straight (by default lattice points are "
        "moved into the thin gaps at contacts that no lattice edge sees, which recovers most "
        "of that void)",
    )
    p.add_argument("--smooth", type=int, default=0, metavar="N",
                   help="Taubin smoothing iterations (10-50 are plenty; at most 1000 without "
                   "--force)")
    p.add_argument("--force", action="store_true",
                   help="accept more smoothing iterations than the limit")
    p.add_argument(
        "--decimate", type=float, default=None, metavar="F", help="keep fraction F of the triangles"
    )
    p.set_defaults(func=run)
