"""The voxel field as VTK image data (.vti) for ParaView, and a reader for it.

Written as VTK XML with raw appended binary data (little endian, UInt64 headers),
zlib-compressed in blocks by default (``compress=False``: writing is a plain copy).
The grid points of the sample are the image's points (``PointData``), so the image's
origin is the first coordinate (x0, y0, z0) and its spacing the grid step (dx, dy, dz),
both in mm; VTK orders points x fastest, then y, then z, which is the C order of a (z, y, x) array.

Arrays: ``phase`` (UInt8: 0 outside the sample, 1 matter, 2 void) and, unless
disabled, ``void_label`` (Int32: 6-connected void number, 0 elsewhere).
"""

from __future__ import annotations

import os
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import xarray as xr

from ..io import atomic_path
from ..schema import require_voxel_field, spacing
from . import _vtkxml
from .select import void_labels
from .volume import PHASE_CODES

__all__ = ["phase_codes", "read_vti", "write_vti"]


def phase_codes(ds: xr.Dataset) -> np.ndarray:
    """The phase of every grid point as uint8: 0 outside the sample, 1 matter, 2 void."""
    require_voxel_field(ds)
    mask = np.asarray(ds["mask"].values, bool)
    void = np.asarray(ds["void"].values, bool) & mask
    out = mask.astype(np.uint8) * np.uint8(PHASE_CODES["matter"])
    out[void] = PHASE_CODES["void"]
    return out


def write_vti(
    ds: xr.Dataset, path: str | os.PathLike[str], *, labels: bool = True, compress: bool = True
) -> Path:
    """Write the voxel field of a sample as a VTK ImageData file (.vti), atomically.

    Parameters
    ----------
    ds : xarray.Dataset
        A sample (``void`` and ``mask`` on z, y, x in mm).
    path : path-like
        Target file.
    labels : bool
        Also write ``void_label`` (4 bytes per point; 1 byte per point without).
    compress : bool
        zlib-compress the arrays (VTK's ``vtkZLibDataCompressor``; ParaView reads it).

    Returns
    -------
    pathlib.Path
        The path written.

    Examples
    --------
    >>> import numpy as np, tempfile, os
    >>> from isa_data.schema import voxel_dataset
    >>> v = np.zeros((2, 3, 4), bool); v[1, 2, 3] = True
    >>> ds = voxel_dataset(v, np.ones_like(v), z=[0., .4], y=[0., .5, 1.], x=[0., .5, 1., 1.5])
    >>> p = write_vti(ds, os.path.join(tempfile.mkdtemp(), "s.vti"))
    >>> img = read_vti(p)
    >>> img["spacing"], int(img["phase"][1, 2, 3])
    ((0.5, 0.5, 0.4), 2)
    """
    require_voxel_field(ds)
    arrays: dict[str, np.ndarray] = {"phase": phase_codes(ds)}
    if labels:
        void = np.asarray(ds["void"].values, bool) & np.asarray(ds["mask"].values, bool)
        arrays["void_label"] = void_labels(void)[0].astype(np.int32)
    nz, ny, nx = arrays["phase"].shape
    dz, dy, dx = spacing(ds)
    z0, y0, x0 = (float(ds[n].values[0]) for n in ("z", "y", "x"))
    extent = f"0 {nx - 1} 0 {ny - 1} 0 {nz - 1}"
    compressor = f' compressor="{_vtkxml.COMPRESSOR}"' if compress else ""
    lines = [
        '<?xml version="1.0"?>',
        '<VTKFile type="ImageData" version="1.0" byte_order="LittleEndian" '
        f'header_type="UInt64"{compressor}>',
        f'  <ImageData WholeExtent="{extent}" Origin="{x0!r} {y0!r} {z0!r}" '
        f'Spacing="{dx!r} {dy!r} {dz!r}" Direction="1 0 0 0 1 0 0 0 1">',
        f'    <Piece Extent="{extent}">',
        '      <PointData Scalars="phase">',
    ]
    offsets, pieces = _vtkxml.encode(list(arrays.values()), compress)
    for (name, arr), offset in zip(arrays.items(), offsets, strict=True):
        lines.append(
            f'        <DataArray type="{_vtkxml.vtk_type(arr)}" Name="{name}" '
            f'NumberOfComponents="1" format="appended" offset="{offset}"/>'
        )
    lines += [
        "      </PointData>",
        "      <CellData/>",
        "    </Piece>",
        "  </ImageData>",
        '  <AppendedData encoding="raw">',
        "   _",
    ]
    target = Path(path)
    with atomic_path(target) as tmp, open(tmp, "wb") as fh:
        fh.write("\n".join(lines).encode("ascii"))
        for piece in pieces:
            fh.write(piece)
        fh.write(b"\n  </AppendedData>\n</VTKFile>\n")
    return target


def read_vti(path: str | os.PathLike[str]) -> dict:
    """Read a .vti file with raw appended data, compressed or not (as :func:`write_vti` writes).

    Returns
    -------
    dict
        ``origin`` and ``spacing`` as (x, y, z) tuples in mm, ``shape`` (nz, ny, nx),
        and every point array by name, shaped (nz, ny, nx).
    """
    raw = Path(path).read_bytes()
    start = raw.find(b"<AppendedData")
    if start < 0:
        raise ValueError(
            f"{path} has no raw AppendedData section; it was not written by write_vti."
        )
    under = raw.index(b"_", raw.index(b">", start)) + 1
    head = raw[:start].decode("ascii") + "</VTKFile>"
    root = ET.fromstring(head)
    if root.get("type") != "ImageData" or root.get("header_type") != "UInt64":
        raise ValueError(f"{path} is not VTK ImageData with UInt64 headers.")
    image = root.find("ImageData")
    if image is None:
        raise ValueError(f"{path} has no ImageData element.")
    e = [int(v) for v in image.get("WholeExtent", "").split()]
    shape = (e[5] - e[4] + 1, e[3] - e[2] + 1, e[1] - e[0] + 1)
    out: dict = {
        "origin": tuple(float(v) for v in image.get("Origin", "0 0 0").split()),
        "spacing": tuple(float(v) for v in image.get("Spacing", "1 1 1").split()),
        "shape": shape,
    }
    compressed = root.get("compressor") is not None
    if compressed and root.get("compressor") != _vtkxml.COMPRESSOR:
        raise ValueError(f"{path} uses compressor {root.get('compressor')!r}; only zlib is read.")
    for arr in image.iter("DataArray"):
        dtype = _vtkxml.NUMPY_TYPES[arr.get("type", "")]
        values = _vtkxml.decode(raw, under + int(arr.get("offset", "0")), dtype, compressed)
        out[arr.get("Name")] = values.reshape(shape)
    return out
