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
from . import _vtkxml
from ._files import VOLUME_FORMATS, file_format
from .select import phase_field, void_labels

__all__ = ["PHASE_CODES", "VOLUME_FORMATS", "voxel_mesh", "write_volume"]

#: Integer code of each phase in cell data and images (0 is "outside the sample").
PHASE_CODES: dict[str, int] = {"outside": 0, "matter": 1, "void": 2}

#: Volume mesh formats and the meshio format name used to write them.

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


def _write_vtu_hex(mesh: meshio.Mesh, fh, compress: bool) -> None:
    """VTK XML unstructured grid of one hexahedron block, raw appended, zlib level 1.

    meshio's own .vtu writer compresses at zlib's default level in 32 KiB blocks on one
    thread and base64-encodes; for a million cells that takes several seconds, this a
    fraction of it (see benchmarks/bench_mesh.py). The tests read these files back with
    meshio.
    """
    (block,) = mesh.cells
    if block.type != "hexahedron":
        raise ValueError(f"the fast .vtu writer takes hexahedra only; got {block.type!r}.")
    points = np.asarray(mesh.points, dtype=np.float64)
    cells = np.asarray(block.data)
    index_type = np.int32 if points.shape[0] < 2**31 else np.int64
    n_cells = cells.shape[0]
    arrays = [
        points,
        cells.astype(index_type, copy=False),
        np.arange(8, 8 * n_cells + 1, 8, dtype=index_type),
        np.full(n_cells, 12, dtype=np.uint8),  # VTK_HEXAHEDRON
    ]
    names = list(mesh.cell_data)
    arrays += [np.asarray(mesh.cell_data[n][0]) for n in names]
    offsets, pieces = _vtkxml.encode(arrays, compress)
    compressor = f' compressor="{_vtkxml.COMPRESSOR}"' if compress else ""

    def tag(arr, name, off, comps=""):
        return (
            f'<DataArray type="{_vtkxml.vtk_type(arr)}" Name="{name}"{comps} '
            f'format="appended" offset="{off}"/>'
        )

    head = [
        '<?xml version="1.0"?>',
        '<VTKFile type="UnstructuredGrid" version="1.0" byte_order="LittleEndian" '
        f'header_type="UInt64"{compressor}>',
        "<UnstructuredGrid>",
        f'<Piece NumberOfPoints="{points.shape[0]}" NumberOfCells="{n_cells}">',
        "<Points>",
        tag(arrays[0], "Points", offsets[0], ' NumberOfComponents="3"'),
        "</Points>",
        "<Cells>",
        tag(arrays[1], "connectivity", offsets[1]),
        tag(arrays[2], "offsets", offsets[2]),
        tag(arrays[3], "types", offsets[3]),
        "</Cells>",
        "<CellData>",
        *(tag(a, n, o) for a, n, o in zip(arrays[4:], names, offsets[4:], strict=True)),
        "</CellData>",
        "</Piece>",
        "</UnstructuredGrid>",
        '<AppendedData encoding="raw">',
        "_",
    ]
    fh.write("\n".join(head).encode("ascii"))
    for piece in pieces:
        fh.write(piece)
    fh.write(b"\n</AppendedData>\n</VTKFile>\n")


def write_volume(
    mesh: meshio.Mesh,
    path: str | os.PathLike[str],
    format: str | None = None,
    *,
    compress: bool = True,
    engine: str = "isa_data",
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
    compress : bool
        zlib-compress the .vtu arrays (ignored for .msh).
    engine : {"isa_data", "meshio"}
        .vtu writer: this package's raw-appended one (zlib level 1 on threads, fast) or
        meshio's (base64, zlib default level, one thread). .msh is always meshio's.

    Returns
    -------
    pathlib.Path
        The path written.
    """
    path = Path(path)
    fmt = file_format(path, format, VOLUME_FORMATS, "volume format")
    if engine not in ("isa_data", "meshio"):
        raise ValueError(f"engine = {engine!r} is not known; choose 'isa_data' or 'meshio'.")
    with atomic_path(path) as tmp:
        if fmt == "vtu" and engine == "isa_data":
            with open(tmp, "wb") as fh:
                _write_vtu_hex(mesh, fh, compress)
        elif fmt == "vtu":
            comp = "zlib" if compress else None
            meshio.write(tmp, mesh, file_format="vtu", binary=True, compression=comp)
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
