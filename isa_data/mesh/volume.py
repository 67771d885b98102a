"""Voxel (hexahedral) volume meshes of a phase, for finite-element and finite-volume models.

Each grid point of the phase becomes one hexahedron of the grid step's size centred on
it (the point is the sample's measurement; its cell is the volume it stands for).
Corners shared by neighbouring cells are one mesh point, so the mesh is conforming.
Node order is VTK's (and Gmsh's) linear hexahedron: the four corners of the lower-z
face counter-clockwise seen from +z, then the four above them, which gives a positive
Jacobian. Cell data: ``phase`` (1 matter, 2 void, as in the .vti image) and
``void_label`` (6-connected void number, 1..n; 0 on matter cells).
"""

from __future__ import annotations

import os
from pathlib import Path

import meshio
import numpy as np
import xarray as xr

from ..io import atomic_path
from ..schema import spacing
from .select import phase_field, void_labels

__all__ = ["PHASE_CODES", "VOLUME_FORMATS", "voxel_mesh", "write_volume"]

#: Integer code of each phase in cell data and images (0 is "outside the sample").
PHASE_CODES: dict[str, int] = {"outside": 0, "matter": 1, "void": 2}

#: Volume mesh formats and the meshio format name used to write them.
VOLUME_FORMATS: dict[str, str] = {"vtu": "vtu", "msh": "gmsh"}

# Corner offsets (dz, dy, dx) of a VTK hexahedron, in node order.
_HEX_CORNERS = (
    (0, 0, 0),
    (0, 0, 1),
    (0, 1, 1),
    (0, 1, 0),
    (1, 0, 0),
    (1, 0, 1),
    (1, 1, 1),
    (1, 1, 0),
)


def voxel_mesh(ds: xr.Dataset, phase: str = "void") -> meshio.Mesh:
    """Hexahedral mesh of one phase: one cell per grid point, shared corners merged.

    Parameters
    ----------
    ds : xarray.Dataset
        A sample (``void`` and ``mask`` on z, y, x in mm).
    phase : {"void", "matter"}
        The phase to mesh.

    Returns
    -------
    meshio.Mesh
        Points (x, y, z) in mm, one ``hexahedron`` block, cell data ``phase`` and
        ``void_label`` (int32).

    Examples
    --------
    >>> import numpy as np
    >>> from isa_data.schema import voxel_dataset
    >>> v = np.zeros((2, 2, 2), bool); v[0, 0, :] = True
    >>> c = np.arange(2.0)
    >>> m = voxel_mesh(voxel_dataset(v, np.ones_like(v), z=c, y=c, x=c), "void")
    >>> len(m.points), len(m.cells[0].data)     # two cells sharing a face
    (12, 2)
    """
    field = phase_field(ds, phase)
    if not field.any():
        raise ValueError(f"the {phase} phase has no grid point, so there is nothing to mesh.")
    nz, ny, nx = field.shape
    # Mark every corner some cell of the phase uses, and number those only.
    used = np.zeros((nz + 1, ny + 1, nx + 1), dtype=bool)
    for dz in (0, 1):
        for dy in (0, 1):
            for dx in (0, 1):
                used[dz : dz + nz, dy : dy + ny, dx : dx + nx] |= field
    index = np.full(used.shape, -1, dtype=np.int64)
    n_points = int(used.sum())
    index[used] = np.arange(n_points)
    kk, jj, ii = np.nonzero(used)
    sz, sy, sx = spacing(ds)
    z0, y0, x0 = (float(ds[n].values[0]) for n in ("z", "y", "x"))
    points = np.column_stack([x0 + (ii - 0.5) * sx, y0 + (jj - 0.5) * sy, z0 + (kk - 0.5) * sz])
    ck, cj, ci = np.nonzero(field)
    cells = np.empty((ck.size, 8), dtype=np.int64)
    for col, (dz, dy, dx) in enumerate(_HEX_CORNERS):
        cells[:, col] = index[ck + dz, cj + dy, ci + dx]
    void = phase_field(ds, "void")
    if phase == "void":
        labels, _ = void_labels(void)
        label = labels[ck, cj, ci]
    else:
        label = np.zeros(ck.size, dtype=np.int32)
    code = np.full(ck.size, PHASE_CODES[phase], dtype=np.int32)
    return meshio.Mesh(
        points,
        [("hexahedron", cells)],
        cell_data={"phase": [code], "void_label": [label.astype(np.int32)]},
    )


def write_volume(
    mesh: meshio.Mesh,
    path: str | os.PathLike[str],
    format: str | None = None,
    *,
    compression: str | None = "zlib",
) -> Path:
    """Write a volume mesh to VTK unstructured grid (.vtu) or Gmsh (.msh 4.1, binary), atomically.

    Parameters
    ----------
    mesh : meshio.Mesh
        From :func:`voxel_mesh`.
    path : path-like
        Target file.
    format : {"vtu", "msh"}, optional
        By default taken from the file suffix.
    compression : {"zlib", None}
        Compression of the .vtu arrays (ignored for .msh).
    """
    path = Path(path)
    fmt = (format or path.suffix.lstrip(".")).lower()
    if fmt not in VOLUME_FORMATS:
        raise ValueError(
            f"volume format {fmt!r} is not known; choose one of {', '.join(VOLUME_FORMATS)}."
        )
    with atomic_path(path) as tmp:
        if fmt == "vtu":
            meshio.write(tmp, mesh, file_format="vtu", binary=True, compression=compression)
        else:
            data = mesh.cell_data
            # Gmsh reads physical groups from "gmsh:physical"; the phase code is the natural one.
            out = meshio.Mesh(
                mesh.points,
                mesh.cells,
                cell_data={
                    "gmsh:physical": data["phase"],
                    "gmsh:geometrical": data["phase"],
                    "void_label": data["void_label"],
                },
            )
            meshio.write(tmp, out, file_format="gmsh", binary=True)
    return path
