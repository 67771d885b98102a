"""Output-file conventions shared by the mesh writers."""

from __future__ import annotations

from collections.abc import Iterable
from pathlib import Path

#: Surface formats and their suffixes (meshio/trimesh names are the keys).
SURFACE_FORMATS: dict[str, str] = {"stl": ".stl", "ply": ".ply", "obj": ".obj"}
#: Volume-mesh formats and their meshio writer names.
VOLUME_FORMATS: dict[str, str] = {"vtu": "vtu", "msh": "gmsh"}
#: Every format :func:`isa_data.mesh.export_mesh` writes (here, so that the CLI's
#: ``--help`` lists them without importing the meshing code).
FORMATS: tuple[str, ...] = (*SURFACE_FORMATS, *VOLUME_FORMATS, "vti")


def file_format(path: Path, format: str | None, allowed: Iterable[str], kind: str) -> str:
    """The format to write: ``format`` or the file suffix, checked against ``allowed``."""
    allowed = tuple(allowed)
    fmt = (format or path.suffix.lstrip(".")).lower()
    if fmt not in allowed:
        raise ValueError(f"{kind} {fmt!r} is not known; choose one of {', '.join(allowed)}.")
    return fmt
