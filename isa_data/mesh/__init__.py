"""Meshes of a sample's phases for FEM and CFD, the voxel field for ParaView, and a virtual core.

* :func:`surface_mesh` -> :class:`TriangleMesh` (closed marching-cubes surface in mm),
  :func:`write_surface` to STL, PLY or OBJ;
* :func:`voxel_mesh` -> hexahedral :class:`meshio.Mesh`, :func:`write_volume` to .vtu / .msh;
* :func:`write_vti` / :func:`read_vti`: the voxel field as VTK image data;
* :func:`crop`, :func:`coarsen`, :func:`keep_voids`: choose what to mesh;
* :func:`export_mesh`: all of it in one call (what ``isa-data mesh`` runs);
* :func:`render_core`: a PNG of the virtual core (matter, or its void channels).
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from .._lazy import attach
from ._files import FORMATS

#: Public name -> submodule; imported on first use so that ``isa-data --help`` (which
#: lists FORMATS) does not load the meshing kernels.
_LAZY: dict[str, str] = {
    "PHASES": "select", "PHASE_CODES": "volume", "TriangleMesh": "surface",
    "coarsen": "select", "crop": "select", "export_mesh": "export",
    "keep_voids": "select", "phase_codes": "image", "phase_field": "select",
    "prepare": "export", "read_vti": "image", "reduced_surface_from_field": "surface",
    "render_core": "render", "surface_from_field": "surface", "surface_mesh": "surface",
    "taubin_smooth": "surface", "void_labels": "select", "voxel_mesh": "volume",
    "write_surface": "surface", "write_volume": "volume", "write_vti": "image",
}

if TYPE_CHECKING:
    from .export import export_mesh, prepare
    from .image import phase_codes, read_vti, write_vti
    from .render import render_core
    from .select import PHASES, coarsen, crop, keep_voids, phase_field, void_labels
    from .surface import (
        TriangleMesh,
        reduced_surface_from_field,
        surface_from_field,
        surface_mesh,
        taubin_smooth,
        write_surface,
    )
    from .volume import PHASE_CODES, voxel_mesh, write_volume

__getattr__, __dir__ = attach(__name__, globals(), _LAZY)

__all__ = [
    "FORMATS",
    "PHASES",
    "PHASE_CODES",
    "TriangleMesh",
    "coarsen",
    "crop",
    "export_mesh",
    "keep_voids",
    "phase_codes",
    "phase_field",
    "prepare",
    "read_vti",
    "reduced_surface_from_field",
    "render_core",
    "surface_from_field",
    "surface_mesh",
    "taubin_smooth",
    "void_labels",
    "voxel_mesh",
    "write_surface",
    "write_volume",
    "write_vti",
]
