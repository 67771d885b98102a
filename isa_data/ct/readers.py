"""Read CT stacks from disk into a (possibly lazy) 3-d array plus what the file says.

Every reader returns a :class:`Stack`: the grey values as a numpy array (small stacks)
or a dask array chunked by z slabs (large ones), the source files with their sha256
checksums, and the voxel size the file carries, if any, with where it came from.
Segmentation, region of interest and the Dataset are built elsewhere
(:mod:`isa_data.ct.segment`, :mod:`isa_data.ct.roi`, :mod:`isa_data.ct.importer`).

Slice order: page (or file, or first-axis index) 0 is the bottom of the stack, z smallest.
"""

from __future__ import annotations

import glob
import hashlib
import os
import re
import warnings
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

__all__ = [
    "LAZY_BYTES",
    "Stack",
    "load_stack",
    "natural_key",
    "sha256_file",
]

#: Stacks larger than this many bytes are read lazily (dask, by z slabs) unless told.
LAZY_BYTES = 64 * 2**20
#: Target bytes of one z slab of grey values when reading lazily.
SLAB_BYTES = 32 * 2**20

#: dtype kinds a CT stack may have: bool, unsigned and signed integers, floats.
_SUPPORTED_KINDS = "buif"

#: Length units in metadata -> millimetres per unit.
_UNIT_MM = {
    "mm": 1.0,
    "millimeter": 1.0,
    "millimetre": 1.0,
    "cm": 10.0,
    "centimeter": 10.0,
    "centimetre": 10.0,
    "m": 1000.0,
    "meter": 1000.0,
    "metre": 1000.0,
    "inch": 25.4,
    "in": 25.4,
    "um": 1e-3,
    "µm": 1e-3,  # micro sign, as ImageJ writes it
    "μm": 1e-3,  # Greek mu
    "micron": 1e-3,
    "microns": 1e-3,
    "micrometer": 1e-3,
    "micrometre": 1e-3,
    "nm": 1e-6,
}
#: TIFF ResolutionUnit tag values -> millimetres per unit (1 = no absolute unit).
_TIFF_RESUNIT_MM = {2: 25.4, 3: 10.0}

_SLICE_SUFFIXES = (".tif", ".tiff", ".png")


@dataclass
class Stack:
    """Grey values of a CT stack and what its file says about it.

    Attributes
    ----------
    data : numpy.ndarray or dask.array.Array
        Grey values, shape (nz, ny, nx); page 0 is the bottom.
    fmt : str
        "tiff", "slices", "raw", "npy" or "netcdf".
    sources : list of pathlib.Path
        The files read, in slice order.
    voxel_size : tuple of float or None
        (dz, dy, dx) in mm found in the file, or None.
    voxel_origin : str or None
        Where ``voxel_size`` came from ("imagej metadata", "tiff resolution tags", ...).
    void_value : Any
        The void value the file itself declares (an isa-data file's ``void``), else None.
    prior_mask : numpy.ndarray or None
        Sample indicator the file carries (an isa-data file's ``mask``), else None.
    lazy : bool
        Whether ``data`` is a dask array.
    notes : list of str
        Remarks about the reading worth keeping in the provenance.
    """

    data: Any
    fmt: str
    sources: list[Path]
    voxel_size: tuple[float, float, float] | None = None
    voxel_origin: str | None = None
    void_value: Any = None
    prior_mask: np.ndarray | None = None
    lazy: bool = False
    notes: list[str] = field(default_factory=list)


def natural_key(path: str | os.PathLike[str]) -> list[Any]:
    """Sort key putting ``slice_2`` before ``slice_10``: digit runs compare as numbers."""
    name = Path(path).name
    return [int(tok) if tok.isdigit() else tok.lower() for tok in re.split(r"(\d+)", name)]


def sha256_file(path: Path, block: int = 4 * 2**20) -> str:
    """Hex sha256 checksum of a file, read in blocks (constant memory)."""
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        while chunk := fh.read(block):
            h.update(chunk)
    return h.hexdigest()


def _slab_len(slice_bytes: int) -> int:
    return int(max(1, SLAB_BYTES // max(slice_bytes, 1)))


def _check_dtype(dtype: np.dtype, where: str) -> np.dtype:
    dtype = np.dtype(dtype)
    if dtype.kind not in _SUPPORTED_KINDS or dtype.itemsize > 8:
        raise ValueError(
            f"{where} has data type {dtype}, which a CT stack cannot have; supported are "
            "bool, unsigned/signed integers and floats (e.g. uint8, uint16, float32). "
            "Convert colour or complex data to one grey channel first."
        )
    return dtype


def _working_dtype(dtype: np.dtype) -> np.dtype:
    """The dtype grey values are handed on in: float16 is widened to float32.

    The segmentation's kernels are compiled for float32 and float64, and every float16
    value is exact in float32. The widened values take twice the memory: the choice of
    lazy reading and the size of the slabs go by them, not by the file's float16.
    """
    dtype = np.dtype(dtype)
    return np.dtype(np.float32) if dtype.kind == "f" and dtype.itemsize == 2 else dtype


#: Provenance note of a stack read as float32 from float16.
_FLOAT16_NOTE = "float16 grey values widened to float32 (exactly) for the segmentation"


def _want_lazy(lazy: bool | str, nbytes: int) -> bool:
    if lazy == "auto":
        return nbytes > LAZY_BYTES
    if isinstance(lazy, bool):
        return lazy
    raise ValueError(f"lazy = {lazy!r} is not allowed; use True, False or 'auto'.")


def _readable_file(path: Path) -> Path:
    if not path.exists():
        raise FileNotFoundError(f"no such CT file: {str(path)!r}")
    if not path.is_file():
        raise ValueError(f"{str(path)!r} is not a file.")
    if not os.access(path, os.R_OK):
        raise ValueError(f"{str(path)!r} cannot be read (permission denied); check its rights.")
    return path


def _unit_mm(unit: Any) -> float | None:
    if not isinstance(unit, str):
        return None
    u = unit.strip().lower().replace("\\u00b5", "µ")
    return _UNIT_MM.get(u)


# --------------------------------------------------------------------------- TIFF


def _tiff_voxel_size(tif: Any) -> tuple[tuple[float, float, float] | None, str | None, list[str]]:
    """Voxel size from ImageJ metadata or the resolution tags of the first page.

    TIFF stores resolution as pixels per unit, so the size of a pixel is 1 / resolution.
    ImageJ writes ResolutionUnit = none and puts the unit and the z spacing in its
    description; other writers use ResolutionUnit inch or centimetre and carry no z
    spacing, in which case z is taken equal to x (cubic voxels, as micro-CT gives).
    """
    notes: list[str] = []
    page = tif.pages[0]
    tags = page.tags

    def per_unit(name: str) -> float | None:
        tag = tags.get(name)
        if tag is None:
            return None
        value = tag.value
        num, den = (value if isinstance(value, tuple) else (value, 1))[:2]
        if not num or not den:
            return None
        return float(num) / float(den)

    xres, yres = per_unit("XResolution"), per_unit("YResolution")
    resunit_tag = tags.get("ResolutionUnit")
    resunit = int(resunit_tag.value) if resunit_tag is not None else 2  # TIFF default: inch
    ij = tif.imagej_metadata if tif.is_imagej else None
    if ij and _unit_mm(ij.get("unit")) is not None and xres:
        mm = _unit_mm(ij.get("unit"))
        assert mm is not None
        dx = mm / xres
        dy = mm / (yres or xres)
        spacing = ij.get("spacing")
        if spacing:
            dz = float(spacing) * mm
        else:
            dz = dx
            notes.append("imagej metadata has no z spacing; z spacing taken equal to x")
        return (dz, dy, dx), "imagej metadata", notes
    if xres and resunit in _TIFF_RESUNIT_MM:
        mm = _TIFF_RESUNIT_MM[resunit]
        if resunit == 2 and xres in (72.0, 96.0, 300.0):
            warnings.warn(
                f"the TIFF says {xres:g} pixels per inch, a typical screen or print default "
                "rather than a scan resolution; pass voxel_size=... in mm if it is wrong.",
                UserWarning,
                stacklevel=4,
            )
        dx = mm / xres
        dy = mm / (yres or xres)
        notes.append("tiff resolution tags give no z spacing; z spacing taken equal to x")
        return (dx, dy, dx), "tiff resolution tags", notes
    return None, None, notes


#: What :func:`_check_tiff_data` needs of a page: index, shape, bytes per value, where
#: its strips or tiles lie (offsets, byte counts) and its compression tag.
_PageLayout = tuple[int, tuple[int, ...], int, tuple[int, ...], tuple[int, ...], int]


def _tiff_layout(tif: Any) -> list[_PageLayout]:
    """The layout of the first and the last page, as the header declares it."""
    pages = tif.pages
    out = []
    for index in sorted({0, len(pages) - 1}):
        page = pages[index]
        itemsize = np.dtype(page.dtype).itemsize if page.dtype else 0
        out.append((index, tuple(int(n) for n in page.shape), itemsize,
                    tuple(page.dataoffsets), tuple(page.databytecounts),
                    int(page.compression)))
    return out


def _check_tiff_data(layout: Sequence[_PageLayout], path: Path) -> None:
    """Refuse a TIFF whose header declares more image data than the file holds.

    A header is a few bytes: a forged or truncated one may declare a 60000 x 60000
    page in a 272-byte file. Checked on the first and the last page (the others are
    written alike): every strip or tile must lie inside the file, and an uncompressed
    page must hold all the bytes its shape needs.
    """
    size = os.path.getsize(path)
    for index, shape, itemsize, offsets, counts, compression in layout:
        declared = int(np.prod(shape)) * itemsize
        held = int(sum(counts))
        beyond = any(o + c > size for o, c in zip(offsets, counts, strict=False))
        dims = " x ".join(f"{n:,}" for n in shape)
        if beyond or (compression == 1 and held < declared):
            raise ValueError(
                f"{path}: the TIFF header of page {index} declares an image of {dims} "
                f"({declared / 2**20:,.1f} MiB) but the file holds only "
                f"{min(held, size):,} bytes of image data ({size:,} bytes in all): the "
                "file is truncated or its header is wrong."
            )


@contextmanager
def _tiff_errors(path: Path) -> Iterator[None]:
    """tifffile's errors on a damaged or foreign file as one ValueError naming it.

    tifffile raises many kinds on a damaged header, not only TiffFileError: a header
    followed by 0xFF bytes (no page at all) gives ZeroDivisionError. Only isa-data's
    own refusals, raised outside this block, say more precisely what is wrong.
    """
    import tifffile

    try:
        yield
    except MemoryError:
        raise
    except OSError as exc:
        raise ValueError(f"{path} cannot be read: {exc}") from None
    except Exception as exc:
        cause = (str(exc) if isinstance(exc, tifffile.TiffFileError) else
                 f"its header is damaged ({type(exc).__name__}: {exc})")
        raise ValueError(f"{path} is not a readable TIFF file: {cause}") from None


def _read_tiff(path: Path, lazy: bool | str) -> Stack:
    import tifffile

    with _tiff_errors(path), tifffile.TiffFile(path) as tif:
        layout = _tiff_layout(tif)
        series = tif.series[0]
        shape, axes, dtype = tuple(series.shape), series.axes, series.dtype
        voxel, origin, notes = _tiff_voxel_size(tif)
    _check_tiff_data(layout, path)
    if "S" in axes:
        raise ValueError(
            f"{path} is a colour (RGB) TIFF with axes {axes!r}; convert it to one "
            "grey channel first."
        )
    if len(shape) == 2:
        shape = (1, *shape)
    if len(shape) != 3:
        raise ValueError(
            f"{path} holds a {len(shape)}-d image series with axes {axes!r}; a CT stack "
            "is 3-d (slices, rows, columns). Export one channel and time point."
        )
    _check_dtype(dtype, str(path))
    work = _working_dtype(dtype)
    use_lazy = _want_lazy(lazy, int(np.prod(shape)) * work.itemsize)
    if use_lazy:
        data = _lazy_pages(path, shape, work)
    else:
        with _tiff_errors(path):
            data = tifffile.imread(path, series=0).reshape(shape).astype(work, copy=False)
    if work != dtype:
        notes.append(_FLOAT16_NOTE)
    return Stack(data, "tiff", [path], voxel, origin, lazy=use_lazy, notes=notes)


def _lazy_pages(path: Path, shape: tuple[int, ...], dtype: np.dtype) -> Any:
    """A dask array reading the TIFF's pages slab by slab (one task per slab), as
    ``dtype`` (the working dtype, see :func:`_working_dtype`)."""
    import dask
    import dask.array as da
    import tifffile

    nz, ny, nx = shape
    step = _slab_len(ny * nx * dtype.itemsize)

    def read(z0: int, z1: int) -> np.ndarray:
        out = tifffile.imread(path, series=0, key=range(z0, z1))
        return np.asarray(out).reshape(z1 - z0, ny, nx).astype(dtype, copy=False)

    blocks = [
        da.from_delayed(dask.delayed(read)(z0, min(z0 + step, nz)),
                        shape=(min(z0 + step, nz) - z0, ny, nx), dtype=dtype)
        for z0 in range(0, nz, step)
    ]
    return da.concatenate(blocks, axis=0)


# --------------------------------------------------------------------------- slices


def _slice_files(path: Any) -> list[Path]:
    if isinstance(path, list | tuple):
        files = [Path(f) for f in path]
        for f in files:
            _readable_file(f)
        bad = [f for f in files if f.suffix.lower() not in _SLICE_SUFFIXES]
        if bad:
            raise ValueError(
                f"{bad[0].name!r} is not a .tif, .tiff or .png slice; a list of files must be "
                "single-slice images."
            )
        return sorted(files, key=natural_key)
    text = os.fspath(path)
    p = Path(text)
    if p.is_dir():
        files = [f for f in p.iterdir() if f.is_file() and f.suffix.lower() in _SLICE_SUFFIXES]
        if not files:
            raise ValueError(
                f"the folder {text!r} holds no .tif, .tiff or .png slice files."
            )
    elif glob.has_magic(text):
        files = [Path(f) for f in glob.glob(text) if Path(f).is_file()]
        if not files:
            raise FileNotFoundError(f"no file matches the pattern {text!r}")
        bad = [f for f in files if f.suffix.lower() not in _SLICE_SUFFIXES]
        if bad:
            raise ValueError(
                f"the pattern {text!r} matches {bad[0].name!r}, which is not a .tif, .tiff or "
                ".png slice; narrow the pattern."
            )
    elif p.is_file():
        files = [p]
    else:
        raise FileNotFoundError(f"no such CT file or folder: {text!r}")
    suffixes = {f.suffix.lower().replace(".tiff", ".tif") for f in files}
    if len(suffixes) > 1:
        raise ValueError(
            f"{text!r} mixes slice formats {sorted(suffixes)}; keep one format per stack."
        )
    return sorted(files, key=natural_key)


def _png_mode_dtype(mode: str, path: Path) -> np.dtype:
    modes = {"1": np.bool_, "L": np.uint8, "I;16": np.uint16, "I;16B": np.uint16,
             "I;16L": np.uint16, "I": np.int32, "F": np.float32}
    if mode not in modes:
        raise ValueError(
            f"{path} is a PNG in mode {mode!r} (colour or palette); convert it to grey first."
        )
    return np.dtype(modes[mode])


def _slice_header(path: Path) -> tuple[tuple[int, int], np.dtype]:
    """Shape and dtype of one slice file without reading its pixels."""
    _readable_file(path)
    try:
        if path.suffix.lower() == ".png":
            from PIL import Image

            with Image.open(path) as im:
                dtype = _png_mode_dtype(im.mode, path)
                return (im.size[1], im.size[0]), dtype
        import tifffile

        with tifffile.TiffFile(path) as tif:
            series = tif.series[0]
            shape = tuple(series.shape)
            if len(shape) != 2:
                raise ValueError(
                    f"{path} is not a single grey slice (shape {shape}, axes {series.axes!r}); "
                    "a slice folder needs one 2-d grey image per file."
                )
            return (int(shape[0]), int(shape[1])), np.dtype(series.dtype)
    except ValueError:
        raise
    except Exception as exc:  # PIL and tifffile raise many kinds for damaged files
        raise ValueError(f"{path} is not a readable image file: {exc}") from None


def _read_slice(path: Path) -> np.ndarray:
    try:
        if path.suffix.lower() == ".png":
            from PIL import Image

            with Image.open(path) as im:
                return np.asarray(im)
        import tifffile

        return tifffile.imread(path)
    except Exception as exc:
        raise ValueError(f"{path} cannot be read: {exc}") from None


def _read_slices(path: Any, lazy: bool | str) -> Stack:
    files = _slice_files(path)
    shape0, dtype0 = _slice_header(files[0])
    for f in files[1:]:
        shape, dtype = _slice_header(f)
        if shape != shape0:
            raise ValueError(
                f"slices differ in size: {files[0].name} is {shape0[0]} x {shape0[1]} but "
                f"{f.name} is {shape[0]} x {shape[1]}; every slice of a stack must have one size."
            )
        if dtype != dtype0:
            raise ValueError(
                f"slices differ in data type: {files[0].name} is {dtype0} but {f.name} is "
                f"{dtype}; export all slices with one bit depth."
            )
    _check_dtype(dtype0, str(files[0]))
    work = _working_dtype(dtype0)
    voxel, origin, notes = None, None, []
    if files[0].suffix.lower() != ".png":
        import tifffile

        with tifffile.TiffFile(files[0]) as tif:
            voxel, origin, notes = _tiff_voxel_size(tif)
        if origin is not None:
            origin = f"{origin} of the first slice"
    if work != dtype0:
        notes.append(_FLOAT16_NOTE)
    nz, (ny, nx) = len(files), shape0
    use_lazy = _want_lazy(lazy, nz * ny * nx * work.itemsize)
    if use_lazy:
        import dask
        import dask.array as da

        step = _slab_len(ny * nx * work.itemsize)

        def read(group: Sequence[Path]) -> np.ndarray:
            return np.stack([_read_slice(f) for f in group]).astype(work, copy=False)

        blocks = [
            da.from_delayed(dask.delayed(read)(files[z0:z0 + step]),
                            shape=(len(files[z0:z0 + step]), ny, nx), dtype=work)
            for z0 in range(0, nz, step)
        ]
        data: Any = da.concatenate(blocks, axis=0)
    else:
        data = np.empty((nz, ny, nx), dtype=work)
        for k, f in enumerate(files):
            data[k] = _read_slice(f)
    return Stack(data, "slices", files, voxel, origin, lazy=use_lazy, notes=notes)


# --------------------------------------------------------------------------- raw, npy


def _raw_dtype(dtype: Any, byte_order: str) -> np.dtype:
    if dtype is None:
        raise ValueError(
            "a raw volume needs its data type: pass dtype=... (e.g. 'uint8', 'uint16')."
        )
    orders = {"little": "<", "<": "<", "big": ">", ">": ">", "native": "=", "=": "="}
    if byte_order not in orders:
        raise ValueError(
            f"byte_order = {byte_order!r} is not allowed; use 'little', 'big' or 'native'."
        )
    try:
        dt = np.dtype(dtype)
    except TypeError:
        raise ValueError(f"dtype = {dtype!r} is not a numpy data type name.") from None
    _check_dtype(dt, f"the raw volume (dtype {dtype!r})")
    return dt.newbyteorder(orders[byte_order]) if dt.itemsize > 1 else dt


def _from_memmap(arr: np.ndarray, lazy: bool | str) -> tuple[Any, bool]:
    """The memory-mapped values, whole or as a dask array by slabs, in the working dtype
    (float16 widened slab by slab, or straight from the map: never a float16 copy)."""
    work = _working_dtype(arr.dtype)
    use_lazy = _want_lazy(lazy, arr.size * work.itemsize)
    if use_lazy:
        import dask.array as da

        step = _slab_len(int(np.prod(arr.shape[1:])) * work.itemsize)
        data = da.from_array(arr, chunks=(step, *arr.shape[1:]), lock=False)
        return (data if work == arr.dtype else data.astype(work)), True
    return np.array(arr, dtype=work), False


def _read_raw(
    path: Path,
    shape: Sequence[int] | None,
    dtype: Any,
    byte_order: str,
    offset: int,
    lazy: bool | str,
) -> Stack:
    if shape is None or len(shape) != 3 or any(int(n) < 1 for n in shape):
        raise ValueError(
            f"a raw volume needs its shape as three positive sizes (nz, ny, nx); got {shape!r}."
        )
    shape = tuple(int(n) for n in shape)
    dt = _raw_dtype(dtype, byte_order)
    expected = offset + int(np.prod(shape)) * dt.itemsize
    size = path.stat().st_size
    if size != expected:
        raise ValueError(
            f"{path} has {size} bytes but shape {shape} of {dt} after a {offset}-byte header "
            f"needs {expected}; check shape, dtype and offset."
        )
    arr = np.memmap(path, dtype=dt, mode="r", offset=offset, shape=shape)
    data, use_lazy = _from_memmap(arr, lazy)
    if not use_lazy and data.dtype.byteorder not in ("=", "|"):
        data = data.astype(data.dtype.newbyteorder("="))
    notes = [_FLOAT16_NOTE] if _working_dtype(dt) != dt else []
    return Stack(data, "raw", [path], lazy=use_lazy, notes=notes)


def _read_npy(path: Path, lazy: bool | str) -> Stack:
    try:
        arr = np.load(path, mmap_mode="r", allow_pickle=False)
    except (ValueError, OSError) as exc:
        raise ValueError(f"{path} is not a readable .npy array: {exc}") from None
    _check_dtype(arr.dtype, str(path))
    if arr.ndim == 2:
        arr = arr[np.newaxis]
    if arr.ndim != 3:
        raise ValueError(f"{path} holds a {arr.ndim}-d array; a CT stack is 3-d (nz, ny, nx).")
    data, use_lazy = _from_memmap(arr, lazy)
    notes = [_FLOAT16_NOTE] if _working_dtype(arr.dtype) != arr.dtype else []
    return Stack(data, "npy", [path], lazy=use_lazy, notes=notes)


# --------------------------------------------------------------------------- NetCDF


def _coord_spacing(ds: Any, dims: Sequence[str]) -> tuple[float, float, float] | None:
    """(dz, dy, dx) in mm from evenly spaced 1-d coordinates with a length unit, else None."""
    out = []
    for d in dims:
        if d not in ds.coords or ds[d].ndim != 1 or ds[d].size < 2:
            return None
        mm = _unit_mm(ds[d].attrs.get("units"))
        c = np.asarray(ds[d].values, dtype=np.float64)
        steps = np.diff(c)
        if mm is None or not np.allclose(steps, steps[0], rtol=1e-6) or steps[0] <= 0:
            return None
        out.append(float(steps[0]) * mm)
    return (out[0], out[1], out[2])


def _netcdf_values(var: Any, path: Path, name: str) -> np.ndarray:
    """All values of a NetCDF variable; a chunk the library cannot read (damaged, cut
    short) is a one-line ValueError naming the file, not netCDF4's RuntimeError."""
    try:
        return np.asarray(var.values)
    except (OSError, RuntimeError) as exc:
        raise ValueError(
            f"{path} is damaged: the values of {name!r} cannot be read ({exc}); import "
            "a good copy of the file."
        ) from None


class _NetcdfSlabs:
    """A NetCDF variable read lazily, slab by slab, for ``dask.array.from_array``: a
    chunk that cannot be read when a slab is computed (during the segmentation, long
    after the file was opened) is the same one-line ValueError as for an eager read."""

    def __init__(self, var: Any, path: Path, name: str) -> None:
        self.var, self.path, self.name = var, path, name
        self.shape, self.dtype, self.ndim = var.shape, var.dtype, var.ndim

    def __getitem__(self, key: Any) -> np.ndarray:
        return _netcdf_values(self.var[key], self.path, self.name)


def _lazy_netcdf(var: Any, path: Path, name: str) -> Any:
    import dask.array as da

    step = _slab_len(int(np.prod(var.shape[1:])) * var.dtype.itemsize)
    return da.from_array(_NetcdfSlabs(var, path, name), chunks=(step, -1, -1), asarray=False,
                         meta=np.empty((0, 0, 0), dtype=var.dtype))


def _read_netcdf(path: Path, variable: str | None, lazy: bool | str) -> Stack:
    import xarray as xr

    try:
        ds = xr.open_dataset(path, engine="netcdf4", chunks={})
    except (OSError, ValueError, RuntimeError) as exc:
        raise ValueError(f"{path} cannot be read as NetCDF: {exc}") from None
    if "isa_schema_version" in ds.attrs and "void" in ds and variable in (None, "void"):
        from ..io import open_sample

        ds.close()
        # Lazily, in the stored chunks; open_sample checks every value against the
        # file's stamp first, so that damage is refused, not imported under a new stamp.
        sample = open_sample(path, chunks={})
        void = sample["void"]
        voxel = _coord_spacing(sample, ("z", "y", "x"))
        use_lazy = _want_lazy(lazy, void.size)
        try:
            # A file of an older isa-data carries no stamp: its values were not checked.
            data = (_lazy_netcdf(void, path, "void") if use_lazy
                    else _netcdf_values(void, path, "void"))
            mask = _netcdf_values(sample["mask"], path, "mask")
        except ValueError:
            sample.close()
            raise
        return Stack(data, "netcdf", [path], voxel, "netcdf coordinates" if voxel else None,
                     void_value=True, prior_mask=mask,
                     lazy=use_lazy, notes=["isa-data sample file: void and mask taken as stored"])
    three_d = [str(n) for n, v in ds.data_vars.items() if v.ndim == 3]
    if variable is None:
        if len(three_d) != 1:
            ds.close()
            found = ", ".join(three_d) or "none"
            raise ValueError(
                f"{path} has {len(three_d)} 3-d variables ({found}); say which one holds the "
                "stack with variable=... (CLI: --variable)."
            )
        variable = three_d[0]
    if variable not in ds:
        ds.close()
        raise ValueError(
            f"{path} has no variable {variable!r}; its 3-d variables are {three_d or 'none'}."
        )
    var = ds[variable]
    if var.ndim != 3:
        ds.close()
        raise ValueError(f"variable {variable!r} of {path} is {var.ndim}-d; a CT stack is 3-d.")
    _check_dtype(var.dtype, f"variable {variable!r} of {path}")
    voxel = _coord_spacing(ds, var.dims)
    use_lazy = _want_lazy(lazy, var.size * var.dtype.itemsize)
    if use_lazy:
        data: Any = _lazy_netcdf(var, path, variable)
    else:
        try:
            data = _netcdf_values(var, path, variable)
        finally:
            ds.close()
    return Stack(data, "netcdf", [path], voxel, "netcdf coordinates" if voxel else None,
                 lazy=use_lazy, notes=[f"netcdf variable {variable!r} with dims {var.dims}"])


# --------------------------------------------------------------------------- dispatch


def load_stack(
    path: str | os.PathLike[str] | Sequence[str | os.PathLike[str]],
    *,
    shape: Sequence[int] | None = None,
    dtype: Any = None,
    byte_order: str = "little",
    offset: int = 0,
    variable: str | None = None,
    lazy: bool | str = "auto",
) -> Stack:
    """Read a CT stack of any supported format.

    Parameters
    ----------
    path : path-like or list of path-like
        A multi-page TIFF (``.tif``/``.tiff``), a folder of single-slice TIFF or PNG
        files, a glob pattern or a list of them (natural sort: ``s2`` before ``s10``), a
        raw binary volume (any other suffix; needs ``shape`` and ``dtype``), a ``.npy``
        array, or a NetCDF file (``.nc``; an isa-data sample or a plain file with one
        3-d variable, chosen by ``variable``).
    shape, dtype, byte_order, offset
        Layout of a raw volume: (nz, ny, nx), numpy dtype, "little"/"big"/"native",
        header bytes to skip.
    variable : str, optional
        The variable of a plain NetCDF file holding the stack.
    lazy : bool or "auto"
        Read as a dask array chunked by z slabs; "auto" does so above
        :data:`LAZY_BYTES`.

    Raises
    ------
    ValueError
        For unreadable files, an unsupported dtype, or a stack without a voxel (no
        slices, or slices of no pixels).
    """
    stack = _read_any(path, shape, dtype, byte_order, offset, variable, lazy)
    if 0 in stack.data.shape:
        # Said here: every later step (trim, ROI, segmentation) would blame itself.
        nz, ny, nx = (int(n) for n in stack.data.shape)
        where = (stack.sources[0] if len(stack.sources) == 1
                 else f"the {len(stack.sources)} slice files")
        what = "no slices" if nz == 0 else "slices of no pixels"
        raise ValueError(
            f"{where} holds a stack of {what} (shape {nz} x {ny} x {nx}); a CT stack needs "
            "at least one slice of at least one pixel."
        )
    return stack


def _read_any(
    path: Any, shape: Sequence[int] | None, dtype: Any, byte_order: str, offset: int,
    variable: str | None, lazy: bool | str,
) -> Stack:
    """Read ``path`` with the reader its suffix (or its being a folder) calls for."""
    if isinstance(path, list | tuple):
        if len(path) == 1:
            path = path[0]
        elif not path:
            raise ValueError("no CT file given.")
        else:
            return _read_slices(list(path), lazy)
    text = os.fspath(path)
    p = Path(text)
    if p.is_dir() or (glob.has_magic(text) and not p.exists()):
        return _read_slices(text, lazy)
    _readable_file(p)
    suffix = p.suffix.lower()
    if suffix in (".tif", ".tiff"):
        if shape is not None or dtype is not None:
            raise ValueError("shape and dtype describe raw volumes; a TIFF carries its own.")
        return _read_tiff(p, lazy)
    if suffix == ".png":
        return _read_slices(p, lazy)
    if suffix == ".npy":
        return _read_npy(p, lazy)
    if suffix in (".nc", ".nc4", ".netcdf", ".cdf"):
        return _read_netcdf(p, variable, lazy)
    return _read_raw(p, shape, dtype, byte_order, offset, lazy)
