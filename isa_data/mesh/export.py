"""One call from a sample to a mesh file: select, then mesh, then write (what the CLI runs)."""

from __future__ import annotations

import os
from collections.abc import Callable, Sequence
from pathlib import Path

import xarray as xr

from ._files import FORMATS, SURFACE_FORMATS, VOLUME_FORMATS, file_format
from .image import write_vti
from .select import PHASES, coarsen, crop, keep_voids, parse_keep
from .surface import check_smooth, surface_mesh, write_surface
from .volume import voxel_mesh, write_volume

__all__ = ["FORMATS", "export_mesh", "prepare"]



def prepare(
    ds: xr.Dataset,
    *,
    box: Sequence[float] | None = None,
    cylinder: Sequence[float] | None = None,
    coarsen_by: int = 1,
    coarsen_rule: str = "majority",
    keep: str | None = None,
) -> xr.Dataset:
    """Apply the selection options in the order crop -> coarsen -> keep."""
    if keep is not None:
        parse_keep(keep)  # fail on a bad option before any work
    if box is not None or cylinder is not None:
        ds = crop(ds, box=box, cylinder=cylinder)
    ds = coarsen(ds, coarsen_by, rule=coarsen_rule)
    if keep is not None:
        ds = keep_voids(ds, keep)
    return ds


def export_mesh(
    ds: xr.Dataset,
    path: str | os.PathLike[str],
    *,
    phase: str = "void",
    format: str | None = None,
    box: Sequence[float] | None = None,
    cylinder: Sequence[float] | None = None,
    coarsen_by: int = 1,
    coarsen_rule: str = "majority",
    keep: str | None = None,
    smooth: int = 0,
    decimate_to: float | None = None,
    force: bool = False,
    progress: Callable[[str, int, int], None] | None = None,
    source: str = "voxels",
    refine: int | None = None,
    split: bool = False,
    warp: bool = True,
) -> Path:
    """Mesh one phase of a sample and write it; every option is checked before any work.

    Parameters
    ----------
    ds : xarray.Dataset
        A sample.
    path : path-like
        Output file, written atomically (no file at all on error).
    phase : {"void", "matter"}
        Phase to mesh (the .vti image always holds both, with the chosen options).
    format : {"stl", "ply", "obj", "vtu", "msh", "vti"}, optional
        By default the file suffix.
    box, cylinder, coarsen_by, coarsen_rule, keep
        See :func:`isa_data.mesh.crop`, :func:`~isa_data.mesh.coarsen`,
        :func:`~isa_data.mesh.keep_voids`.
    smooth, decimate_to
        Surface formats only: Taubin iterations and fraction of triangles kept.
    force : bool
        Accept more than :data:`~isa_data.mesh.surface.MAX_SMOOTH_ITERATIONS` iterations.
    progress : callable, optional
        ``progress(stage, done, total)`` along the smoothing, and along the steps of a
        mesh from the particles.
    source : {"voxels", "particles"}
        ``"voxels"``: mesh the sample's voxel field (default). ``"particles"``: build
        the surface from the particle table on a grid ``refine`` times finer, with the
        vertices on the exact sphere surfaces (:func:`isa_data.mesh.particle_surface_mesh`);
        surface formats only, without crop, coarsen, keep or decimation.
    refine : int, optional
        Grid refinement of ``source="particles"`` (default 2); an error with
        ``source="voxels"``, which meshes the voxels as they are.
    split : bool
        ``source="particles"``: split every edge at a point of the true surface (four
        times the triangles, 2 to 3 % of them folded; the void within 0.7 % on the
        default core, against -1.85 % without); default False: the marching-cubes
        triangles.
    warp : bool
        ``source="particles"``: move lattice points into the gaps no lattice edge sees
        (default True; see :func:`isa_data.mesh.particle_surface`). False: the straight
        lattice.

    Returns
    -------
    pathlib.Path
        The path written.
    """
    path = Path(path)
    fmt = file_format(path, format, FORMATS, "format")
    if format is not None and path.suffix and path.suffix.lstrip(".").lower() != fmt:
        raise ValueError(
            f"output {path.name!r} does not end in .{fmt}; name it *.{fmt} or drop --format."
        )
    if phase not in PHASES:
        raise ValueError(f"phase = {phase!r} is not known; choose one of {', '.join(PHASES)}.")
    if fmt not in SURFACE_FORMATS and (smooth or decimate_to is not None):
        raise ValueError(
            f"smoothing and decimation apply to surfaces (stl, ply, obj), not to {fmt}."
        )
    if isinstance(smooth, bool) or not isinstance(smooth, int) or smooth < 0:
        raise ValueError(f"smooth must be an integer >= 0 (Taubin iterations); got {smooth!r}.")
    check_smooth(smooth, force=force)
    if decimate_to is not None and not 0 < decimate_to <= 1:
        raise ValueError(
            f"decimate must be in (0, 1] (fraction of triangles kept); got {decimate_to}."
        )
    if source not in ("voxels", "particles"):
        raise ValueError(f"source = {source!r} is not known; choose 'voxels' or 'particles'.")
    if source == "voxels":
        particle_options = {
            f"refine = {refine}": (refine is not None, ", which are meshed as they are"),
            "split = True": (split, ""),
            "warp = False": (not warp, ""),
        }
        for option, (used, why) in particle_options.items():
            if used:
                name = option.split()[0]
                raise ValueError(
                    f"{option} applies to meshes from the particles; this one is made from "
                    f"the voxels{why} (leave {name} out, or use the particles)."
                )
    if source == "particles":
        from .particles import particle_surface_mesh

        voxel_only = {
            "a crop": box is not None or cylinder is not None,
            "coarsening": coarsen_by != 1,
            "keep": keep is not None,
            "decimation": decimate_to is not None,
        }
        used = [name for name, on in voxel_only.items() if on]
        if fmt not in SURFACE_FORMATS or used:
            what = f"format {fmt}" if fmt not in SURFACE_FORMATS else ", ".join(used)
            raise ValueError(
                f"meshes from particles are surfaces (stl, ply, obj) without crop, coarsen, "
                f"keep or decimation; {what} needs the voxels (--from voxels)."
            )
        from .surface import taubin_smooth

        mesh = particle_surface_mesh(ds, phase, refine=2 if refine is None else refine,
                                     split=split, warp=warp, progress=progress)
        return write_surface(taubin_smooth(mesh, smooth, progress=progress), path, fmt)
    ds = prepare(
        ds, box=box, cylinder=cylinder, coarsen_by=coarsen_by, coarsen_rule=coarsen_rule, keep=keep
    )
    if fmt in SURFACE_FORMATS:
        mesh = surface_mesh(ds, phase, smooth=smooth, decimate_to=decimate_to,
                            progress=progress)
        return write_surface(mesh, path, fmt)
    if fmt in VOLUME_FORMATS:
        return write_volume(voxel_mesh(ds, phase), path, fmt)
    return write_vti(ds, path)
