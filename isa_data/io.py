"""Lossless, compressed, atomic NetCDF4 storage of isa-data Datasets.

What a variable *is* lives in :mod:`isa_data.schema`; this module only decides how it
is stored: zlib compression, chunks of whole z slabs (so that reading one slice reads
one chunk row), no fill values on exact data, a mask that is the same in every slice
(every virtual sample's, most CT ROIs) stored as one slice and expanded again on
reading, and atomic replacement of the target file so that a killed process never
leaves a half-written sample behind.
"""

from __future__ import annotations

import json
import os
import threading
import uuid
from collections.abc import Iterator, Mapping
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import numpy as np
import xarray as xr

from ._errors import SampleFileError
from .schema import SCHEMA_VERSION

__all__ = ["SampleFileError", "atomic_path", "open_sample", "save"]

#: Target size of one chunk before compression, bytes: measured, chunks of 4 MiB wrote a
#: default sample's void and mask in about 180 ms, chunks of 256 KiB in about 140 ms
#: (tried from 4 to 149 slices a chunk).
_CHUNK_BYTES = 256 * 2**10
#: Variables other than voxel fields smaller than this are stored uncompressed.
_COMPRESS_BYTES = 16 * 2**10
#: Attribute marking a mask stored as one (y, x) slice because every z slice is equal.
_MASK_SLICE = "isa_storage"
_MASK_SLICE_TEXT = "the same in every z slice: one (y, x) slice stored"
#: The netCDF-C and HDF5 libraries are not thread-safe: two threads writing files at
#: once crash the process (seen with dask's threaded scheduler writing study members).
#: Every write and every eager read in this module holds this process-wide lock.
NETCDF_LOCK = threading.RLock()


@contextmanager
def atomic_path(path: str | os.PathLike[str]) -> Iterator[Path]:
    """Yield a temporary path beside ``path``; on success rename it onto ``path``.

    The rename is atomic on POSIX file systems, so readers see either the old file or
    the complete new one. On any error the temporary file is removed.
    """
    target = Path(path)
    target.parent.mkdir(parents=True, exist_ok=True)
    tmp = target.with_name(f".{target.name}.{uuid.uuid4().hex[:12]}.tmp")
    try:
        yield tmp
        with open(tmp, "rb") as fh:
            os.fsync(fh.fileno())
        os.replace(tmp, target)
    finally:
        if tmp.exists():
            tmp.unlink()


def _netcdf_attrs(attrs: Mapping[str, Any], where: str) -> dict[str, Any]:
    """Attributes NetCDF can store: numbers, strings and 1-d arrays; others as JSON."""
    out: dict[str, Any] = {}
    for key, value in attrs.items():
        if isinstance(value, bool | np.bool_):
            out[key] = int(value)
        elif isinstance(value, str | int | float | np.integer | np.floating):
            out[key] = value
        elif isinstance(value, np.ndarray) and value.ndim == 1 and value.dtype.kind in "iuf":
            out[key] = value
        elif isinstance(value, dict | list | tuple):
            out[key] = json.dumps(value)
        elif value is None:
            continue
        else:
            raise ValueError(
                f"attribute {key!r} of {where} is a {type(value).__name__}, which NetCDF "
                "cannot store; convert it to a string or number first."
            )
    return out


def _encoding(ds: xr.Dataset, complevel: int) -> dict[str, dict[str, Any]]:
    enc: dict[str, dict[str, Any]] = {}
    for name, var in ds.variables.items():
        field = var.ndim == 3 and var.dims[0] == "z"
        if not field and var.nbytes < _COMPRESS_BYTES:
            # Profiles, histograms, tables: compressing them saves nothing worth the
            # chunked layout HDF5 needs for it (about 1 ms a variable, 40 of them). An
            # empty variable (no voids) cannot be contiguous in netCDF-C.
            e: dict[str, Any] = {"contiguous": True} if var.ndim and var.size else {}
        else:
            # Byte-wide fields (void, mask) gain nothing from the shuffle filter.
            e = {"zlib": True, "complevel": complevel, "shuffle": var.dtype.itemsize > 1}
        if var.dtype.kind in "fc":
            e["_FillValue"] = None
        if field:
            nz, ny, nx = var.shape
            per_slice = max(ny * nx * var.dtype.itemsize, 1)
            e["chunksizes"] = (int(max(1, min(nz, _CHUNK_BYTES // per_slice))), ny, nx)
        if var.dtype.kind in "OU":
            e = {}
        enc[str(name)] = e
    return enc


def save(ds: xr.Dataset, path: str | os.PathLike[str], *, complevel: int = 4) -> Path:
    """Write an isa-data Dataset to NetCDF4, losslessly, compressed and atomically.

    Parameters
    ----------
    ds : xarray.Dataset
        A sample, an analysed sample or a CT import.
    path : path-like
        Target file; its folder is created if needed. An existing file is replaced
        only once the new one is complete.
    complevel : int
        zlib level 1 (fast) to 9 (small); default 4.

    Returns
    -------
    pathlib.Path
        The path written.
    """
    if "isa_schema_version" not in ds.attrs:
        raise ValueError(
            "this Dataset carries no isa_schema_version attribute, so it is not an isa-data "
            "Dataset; build it with isa_data.generate, isa_data.read_ct or isa_data.analyse."
        )
    if not 1 <= complevel <= 9:
        raise ValueError(f"complevel = {complevel} is out of range; allowed 1 to 9.")
    out = ds.copy(deep=False)
    out.attrs = _netcdf_attrs(ds.attrs, "the Dataset")
    # The file is written in this version's layout, whatever the Dataset came from.
    out.attrs["isa_schema_version"] = SCHEMA_VERSION
    for name in out.variables:
        out[name].attrs = _netcdf_attrs(ds[name].attrs, f"variable {name!r}")
    _store_mask_as_slice(out)
    target = Path(path)
    with atomic_path(target) as tmp:
        with NETCDF_LOCK:
            out.to_netcdf(
                tmp, engine="netcdf4", format="NETCDF4", encoding=_encoding(out, complevel)
            )
    return target


def _store_mask_as_slice(ds: xr.Dataset) -> None:
    """Replace an in-memory (z, y, x) mask equal in every slice by its first slice."""
    mask = ds.variables.get("mask")
    if mask is None or mask.dims != ("z", "y", "x") or mask.chunks is not None:
        return
    values = mask.values
    if values.shape[0] < 2:
        return
    # The generator's mask is one slice broadcast along z (stride 0): equal by
    # construction. Otherwise compare slice by slice, never building a full-size temporary.
    if values.strides[0] != 0 and not all(np.array_equal(values[k], values[0])
                                          for k in range(1, values.shape[0])):
        return
    ds["mask"] = xr.Variable(("y", "x"), values[0], {**mask.attrs, _MASK_SLICE: _MASK_SLICE_TEXT})


def _expand_mask_slice(ds: xr.Dataset) -> xr.Dataset:
    """Undo :func:`_store_mask_as_slice` on a Dataset just opened."""
    mask = ds.variables.get("mask")
    if mask is None or mask.attrs.get(_MASK_SLICE) != _MASK_SLICE_TEXT:
        return ds
    attrs = {k: v for k, v in mask.attrs.items() if k != _MASK_SLICE}
    full = mask.set_dims({"z": ds.sizes["z"], "y": ds.sizes["y"], "x": ds.sizes["x"]})
    if full.chunks is None:
        full = full.copy(deep=True)  # writable, as an opened variable is
    elif "void" in ds and ds["void"].chunks is not None:
        full = full.chunk(dict(zip(ds["void"].dims, ds["void"].chunks, strict=True)))
    full.attrs = attrs
    full.encoding = {}
    out = ds.assign(mask=full)
    out.set_close(ds.close)  # assign() drops the file's closer: keep close() working
    return out


def open_sample(
    path: str | os.PathLike[str], *, chunks: Mapping[str, int] | None = None
) -> xr.Dataset:
    """Open an isa-data NetCDF file (sample, analysed sample or CT import).

    Parameters
    ----------
    path : path-like
        File written by :func:`save`.
    chunks : mapping, optional
        Open lazily with dask chunks (e.g. ``{"z": 16}``); by default the whole file is
        read into memory and closed, so that it may be replaced while in use.

    Raises
    ------
    FileNotFoundError
        If there is no such file.
    SampleFileError
        If the file is not NetCDF, is truncated, is not an isa-data file, or was
        written with a newer schema version than this isa-data reads.
    """
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"no such sample file: {str(path)!r}")
    with NETCDF_LOCK:
        return _open_sample(path, chunks)


def _open_sample(path: Path, chunks: Mapping[str, int] | None) -> xr.Dataset:
    try:
        ds = xr.open_dataset(path, engine="netcdf4", chunks=chunks)
    except (OSError, ValueError, RuntimeError) as exc:
        raise SampleFileError(
            f"{path} cannot be read as NetCDF4 (truncated, or not NetCDF at all): {exc}"
        ) from None
    version = ds.attrs.get("isa_schema_version")
    if version is None:
        ds.close()
        raise SampleFileError(
            f"{path} is a NetCDF file but not an isa-data one (no isa_schema_version "
            "attribute); import CT data with isa_data.read_ct."
        )
    if int(version) > SCHEMA_VERSION:
        ds.close()
        raise SampleFileError(
            f"{path} was written with isa-data schema version {int(version)}, newer than "
            f"this isa-data's {SCHEMA_VERSION}; upgrade isa-data to read it."
        )
    if chunks is None:
        try:
            ds.load()
        except (OSError, ValueError, RuntimeError) as exc:
            ds.close()
            raise SampleFileError(f"{path} is damaged (truncated?): {exc}") from None
        ds.close()
    return _expand_mask_slice(ds)
