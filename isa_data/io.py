"""Lossless, compressed, atomic NetCDF4 storage of isa-data Datasets.

What a variable *is* lives in :mod:`isa_data.schema`; this module only decides how it
is stored: zlib compression, chunks of whole z slabs (so that reading one slice reads
one chunk row), no fill values on exact data, a mask that is the same in every slice
(every virtual sample's, most CT ROIs) stored as one slice and expanded again on
reading, and atomic replacement of the target file so that a killed process never
leaves a half-written sample behind. The last thing written into a file before its
rename is a completion stamp (the variables, their shapes and CRC-32 checksums): a file
without it, or that disagrees with it, is not a complete isa-data file
(:func:`verify_sample` checks the metadata, :func:`open_sample` the values too, also when
it opens lazily).
"""

from __future__ import annotations

import contextlib
import errno
import functools
import glob
import hashlib
import json
import os
import re
import socket
import stat
import threading
import uuid
import zlib
from collections.abc import Iterator, Mapping
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import numpy as np
import xarray as xr

from ._errors import SampleFileError
from .schema import SCHEMA_VERSION

__all__ = ["SampleFileError", "atomic_path", "open_sample", "save", "verify_sample"]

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


# ---------------------------------------------------------------------- completion stamp
#: Global attribute :func:`save` writes last, into the finished file before its rename:
#: JSON ``{"schema_version": N, "variables": {name: [shape, crc32]}}``. A file is complete
#: only if it carries it and every variable it lists is there with that shape (cheap:
#: metadata only, see :func:`verify_sample`); reading the data checks the checksums too.
COMPLETION_STAMP = "isa_complete"
#: Bytes of one slab of a field fed to the checksum at a time (lazy fields never whole).
_CHECKSUM_SLAB_BYTES = 32 * 2**20


def _crc_of(values: np.ndarray, crc: int) -> int:
    """CRC-32 of values as a reader gets them back (native byte order; text by element)."""
    values = np.asarray(values)
    if values.dtype.kind in "OUS":
        text = "".join(
            (v.decode("utf-8", "replace") if isinstance(v, bytes) else str(v)) + "\0"
            for v in values.reshape(-1)
        )
        return zlib.crc32(text.encode("utf-8", "surrogatepass"), crc)
    flat = np.ascontiguousarray(values, dtype=values.dtype.newbyteorder("=")).reshape(-1)
    return zlib.crc32(flat.view(np.uint8), crc)


def _checksum(var: xr.Variable) -> int:
    """CRC-32 of a variable's values, read slab by slab along its first dimension."""
    if var.ndim == 0 or var.shape[0] == 0:
        return _crc_of(var.values, 0)
    per_row = max(1, var.dtype.itemsize * int(np.prod(var.shape[1:], dtype=np.int64)))
    step = max(1, _CHECKSUM_SLAB_BYTES // per_row)
    crc = 0
    for k in range(0, var.shape[0], step):
        crc = _crc_of(var[k:k + step].values, crc)
    return crc


def _stamp_text(variables: Mapping[Any, xr.Variable]) -> str:
    return json.dumps({
        "schema_version": SCHEMA_VERSION,
        "variables": {str(n): [list(v.shape), _checksum(v)] for n, v in variables.items()},
    })


def _parse_stamp(path: Path, attrs: Mapping[str, Any]) -> dict[str, list[Any]]:
    """The stamp's ``{name: [shape, crc32]}``, or SampleFileError if absent or malformed."""
    text = attrs.get(COMPLETION_STAMP)
    if text is None:
        raise SampleFileError(
            f"{path} carries no completion stamp ({COMPLETION_STAMP!r}, written last by "
            "isa_data.save): it was never finished (interrupted, a cut copy) or was written "
            "by an older isa-data"
        )
    try:
        variables = json.loads(str(text))["variables"]
        out = {str(n): [[int(k) for k in shape], int(crc)] for n, (shape, crc) in
               variables.items()}
    except (ValueError, TypeError, KeyError, AttributeError, RecursionError):
        raise SampleFileError(
            f"{path}: its completion stamp ({COMPLETION_STAMP!r}) is not readable: the "
            "file is damaged"
        ) from None
    return out


def _check_shapes(path: Path, stamp: Mapping[str, list[Any]],
                  shapes: Mapping[str, tuple[int, ...]]) -> None:
    for name, (shape, _) in stamp.items():
        if name not in shapes:
            raise SampleFileError(
                f"{path} is incomplete: variable {name!r}, written with it, is missing"
            )
        if list(shapes[name]) != shape:
            raise SampleFileError(
                f"{path} is damaged: variable {name!r} has shape {tuple(shapes[name])}, "
                f"written with shape {tuple(shape)}"
            )


def _unreadable_values(path: Path, name: Any, exc: Exception) -> str:
    return f"{path} is damaged: the values of {str(name)!r} cannot be read ({exc})"


def _load_values(path: Path, ds: xr.Dataset) -> xr.Dataset:
    """``ds.load()``, one variable at a time, so that a damaged chunk (netCDF-C says only
    "HDF error") is reported naming the variable it is in."""
    for name, var in ds.variables.items():
        try:
            var.load()
        except (OSError, ValueError, RuntimeError) as exc:
            raise SampleFileError(_unreadable_values(path, name, exc)) from None
    return ds


def _check_values(path: Path, stamp: Mapping[str, list[Any]],
                  variables: Mapping[Any, xr.Variable]) -> None:
    """Compare the checksums of ``variables`` (read from ``path``) with the stamp's.

    Lazily opened variables are read here, slab by slab: a damaged compressed chunk
    fails in the reading itself, and is reported as damage too.
    """
    for name, var in variables.items():
        entry = stamp.get(str(name))
        if entry is None:
            continue
        try:
            crc = _checksum(var)
        except (OSError, ValueError, RuntimeError) as exc:
            raise SampleFileError(_unreadable_values(path, name, exc)) from None
        if crc != entry[1]:
            raise SampleFileError(
                f"{path} is damaged: the values of {str(name)!r} differ from those written "
                "(checksum mismatch)"
            )


def verify_sample(path: str | os.PathLike[str]) -> None:
    """Raise SampleFileError unless ``path`` is a complete isa-data file.

    Complete means: it opens as NetCDF4, its schema version is one this isa-data reads,
    and it carries the completion stamp :func:`save` writes last, every variable of
    which is in the file with its shape. Only metadata is read (a few ms a file); the
    checksums of the values are checked whenever :func:`open_sample` reads them.

    Raises
    ------
    FileNotFoundError
        If there is no such file.
    SampleFileError
        Saying what is wrong (one line, naming the file).
    """
    import netCDF4

    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"no such sample file: {str(path)!r}")
    with NETCDF_LOCK:
        try:
            nc = netCDF4.Dataset(path, "r")
        except (OSError, ValueError, RuntimeError) as exc:
            raise SampleFileError(_unreadable(path, exc)) from None
        try:
            attrs = {k: nc.getncattr(k) for k in nc.ncattrs()}
            _check_isa_version(path, attrs)
            shapes = {str(n): tuple(v.shape) for n, v in nc.variables.items()}
        finally:
            nc.close()
    _check_shapes(path, _parse_stamp(path, attrs), shapes)


def _unreadable(path: Path, exc: BaseException) -> str:
    size = path.stat().st_size if path.exists() else 0
    what = "empty: 0 bytes" if size == 0 else "truncated, or not NetCDF at all"
    # netCDF4's OSError repeats the path: its strerror alone says what the library saw.
    reason = getattr(exc, "strerror", None) or str(exc)
    return f"{path} cannot be read as NetCDF4 ({what}; {reason})"


#: Temporary files are named ``.<target>.isa-data-<host>-<pid>-<random>.tmp``: a name no
#: other program writes, that says which machine and process own it, so that a later
#: write can tell a leftover of a killed isa-data process (owner gone) from a file being
#: written right now, or from somebody else's ``.something.tmp``, which is never touched.
_TMP_RE = re.compile(
    r"^\.(?P<stem>.+)\.isa-data-(?P<host>[0-9a-f]{8})-(?P<pid>[0-9]+)-[0-9a-f]{12}\.tmp$",
    re.DOTALL,  # a target name may hold any character but "/", even a newline
)
#: Longest target name kept whole in a temporary's name (file names end at 255 bytes).
_TMP_STEM_MAX = 160


@functools.cache
def _host_id() -> str:
    return hashlib.sha1(socket.gethostname().encode()).hexdigest()[:8]


def _tmp_stem(name: str) -> str:
    """The target's name as a temporary's name carries it (shortened, if long, so that
    the temporary's name stays a legal file name wherever the target's is)."""
    if len(name.encode()) <= _TMP_STEM_MAX:
        return name
    digest = hashlib.sha1(name.encode()).hexdigest()[:12]
    return name.encode()[: _TMP_STEM_MAX - 13].decode(errors="ignore") + "~" + digest


def temporary_path(target: str | os.PathLike[str]) -> Path:
    """A new temporary path beside ``target`` in isa-data's own naming (not created)."""
    target = Path(target)
    token = uuid.uuid4().hex[:12]
    return target.with_name(
        f".{_tmp_stem(target.name)}.isa-data-{_host_id()}-{os.getpid()}-{token}.tmp"
    )


def owned_temporary(path: str | os.PathLike[str]) -> tuple[str, str, int] | None:
    """``(target stem, host id, pid)`` if ``path`` is named as isa-data's temporaries
    are, else None (a file isa-data did not write)."""
    match = _TMP_RE.match(Path(path).name)
    if match is None:
        return None
    return match["stem"], match["host"], int(match["pid"])


def _process_alive(pid: int) -> bool:
    if pid == os.getpid():
        return True
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except OSError:
        return True  # exists, but another user's (PermissionError)
    try:  # a killed process not yet reaped by its parent is a zombie: gone for our purpose
        fields = Path(f"/proc/{pid}/stat").read_text()
        return fields[fields.rindex(")") + 2] != "Z"
    except (OSError, ValueError, IndexError):
        return True


def is_leftover(path: str | os.PathLike[str]) -> bool:
    """Whether ``path`` is a temporary file of an isa-data process of this machine that
    no longer runs (killed mid-write): safe to delete."""
    owner = owned_temporary(path)
    return owner is not None and owner[1] == _host_id() and not _process_alive(owner[2])


def clean_leftovers(target: str | os.PathLike[str]) -> list[Path]:
    """Delete the leftover temporaries of earlier writes of ``target`` (see
    :func:`is_leftover`); those of live processes and other files are left alone."""
    target = Path(target)
    stem = _tmp_stem(target.name)
    removed = []
    for path in target.parent.glob(f".{glob.escape(stem)}.isa-data-*.tmp"):
        owner = owned_temporary(path)
        # The glob may match a longer target's name: only this target's temporaries.
        if owner is not None and owner[0] == stem and is_leftover(path):
            with contextlib.suppress(OSError):
                path.unlink()
                removed.append(path)
    return removed


@contextmanager
def atomic_path(path: str | os.PathLike[str]) -> Iterator[Path]:
    """Yield a temporary path beside ``path``; on success rename it onto ``path``.

    The rename is atomic on POSIX file systems, so readers see either the old file or
    the complete new one. On any error the temporary file is removed; one left by a
    killed process is removed by the next write of the same target. A replaced file
    keeps its permission bits (a 0600 file stays 0600).
    """
    target = Path(path)
    target.parent.mkdir(parents=True, exist_ok=True)
    clean_leftovers(target)
    try:
        old_mode: int | None = stat.S_IMODE(target.stat().st_mode)
    except FileNotFoundError:
        old_mode = None
    tmp = temporary_path(target)
    # Created here, exclusively, so that the name is ours; with the old file's mode (the
    # umask applies: never more open than it) so that its content is never more exposed
    # while written than it was.
    os.close(os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL,
                     0o666 if old_mode is None else old_mode))
    try:
        yield tmp
        if old_mode is not None:
            os.chmod(tmp, old_mode)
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

    Raises
    ------
    OSError
        If the file cannot be written, naming ``path`` and the cause (``errno.ENOSPC``
        for a full disk); no temporary file is left behind.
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
    out.attrs.pop(COMPLETION_STAMP, None)  # a stale stamp is never written, not even first
    target = Path(path)
    try:
        with atomic_path(target) as tmp:
            with NETCDF_LOCK:
                try:
                    out.to_netcdf(tmp, engine="netcdf4", format="NETCDF4",
                                  encoding=_encoding(out, complevel))
                    _write_stamp(out, tmp)
                except (OSError, RuntimeError) as exc:
                    # Judged before atomic_path removes the temporary, freeing its space.
                    raise _write_error(target, tmp, exc, out.nbytes) from None
    except OSError as exc:
        # Creating, syncing or renaming the temporary: name the file the caller asked for.
        if exc.errno and (exc.filename is None or owned_temporary(exc.filename)):
            raise OSError(exc.errno, exc.strerror, str(target)) from None
        raise
    return target


#: Free bytes below which a failed write is put down to a full disk: room for no more
#: than a few chunks of a field (each at most ``_CHUNK_BYTES`` before compression).
_FULL_BYTES = 4 * _CHUNK_BYTES


def _write_error(target: Path, tmp: Path, exc: OSError | RuntimeError, need: int) -> OSError:
    """A failed write of ``target`` as an OSError naming it and the cause.

    netCDF-C reports any failed write, a full disk too, as "NetCDF: HDF error" (a
    RuntimeError) or as an OSError naming the temporary file ("Permission denied", for
    one): the file system's free space and inodes tell whether the disk is full. With
    less room than a few chunks it is (ENOSPC); with less than the Dataset's ``need``
    bytes before compression (an upper bound of its file) it probably is, which the
    message says with the writer's own words.
    """
    # netCDF4's own OSErrors carry the library's (negative) status as errno.
    code = getattr(exc, "errno", None)
    code = code if isinstance(code, int) and code > 0 else None
    reason = getattr(exc, "strerror", None) or str(exc)  # without the temporary's name
    if code in (errno.ENOSPC, errno.EDQUOT):
        return OSError(code, os.strerror(code), str(target))
    try:
        fs = os.statvfs(tmp.parent)
    except OSError:
        fs = None
    if fs is not None:
        free = fs.f_bavail * fs.f_frsize
        if free < _FULL_BYTES or (fs.f_files > 0 and fs.f_favail == 0):
            return OSError(errno.ENOSPC, os.strerror(errno.ENOSPC), str(target))
        if free < need:
            return OSError(
                errno.ENOSPC,
                f"the disk is probably full: {_bytes(free)} free in {tmp.parent}, less than "
                f"the {_bytes(need)} the Dataset takes before compression (free some space "
                f"or write elsewhere); writing failed with {type(exc).__name__}: {reason}",
                str(target),
            )
    if code is not None:
        return OSError(code, os.strerror(code), str(target))
    return OSError(f"{str(target)!r} could not be written: {reason}")


def _bytes(n: float) -> str:
    """n bytes in the largest binary unit below it, e.g. "512 bytes", "3.2 MiB"."""
    for unit in ("bytes", "KiB", "MiB", "GiB"):
        if n < 1024 or unit == "GiB":
            return f"{n} {unit}" if unit == "bytes" else f"{n:.1f} {unit}"
        n /= 1024
    return f"{n:.1f} TiB"  # not reached


def _write_stamp(ds: xr.Dataset, path: Path) -> None:
    """Append the completion stamp to the finished file (the last thing written to it).

    Checksums come from memory for in-memory variables, and from the file itself for
    dask-backed ones (read back slab by slab), so that nothing is computed twice.
    """
    import netCDF4

    lazy = [n for n, v in ds.variables.items() if v.chunks is not None]
    variables = dict(ds.variables)
    back = xr.open_dataset(path, engine="netcdf4", cache=False) if lazy else None
    try:
        for name in lazy:
            variables[name] = back.variables[name]
        text = _stamp_text(variables)
    finally:
        if back is not None:
            back.close()
    with netCDF4.Dataset(path, "a") as nc:
        nc.setncattr(COMPLETION_STAMP, text)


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
        read into memory and closed, so that it may be replaced while in use. Opened
        lazily, the values are still checked against their checksums before this
        returns: every variable is read once, slab by slab (a few tens of MiB of memory
        at a time, whatever the size of the field; one pass over the file). What is
        computed from the Dataset later is read again and not checked again.

    Raises
    ------
    FileNotFoundError
        If there is no such file.
    SampleFileError
        If the file is not NetCDF, is truncated, is not an isa-data file, was written
        with a newer schema version than this isa-data reads, or disagrees with its
        completion stamp (a variable missing, or values that differ from their
        checksums or cannot be read). Files of older isa-data, which carry no stamp,
        open unchecked.
    """
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"no such sample file: {str(path)!r}")
    with NETCDF_LOCK:
        return _open_sample(path, chunks)


def _check_schema_version(path: Path, version: Any) -> int:
    """The file's schema version as an int, or SampleFileError saying what is wrong.

    isa-data writes a whole number from 1 up; anything else ("abc", 1.5, -1, a list) is
    a damaged or forged file, refused here rather than read on a guess.
    """
    value = version
    if isinstance(value, np.ndarray) and value.size == 1:
        value = value.reshape(()).item()
    if isinstance(value, bool | np.bool_) or not isinstance(value, int | np.integer):
        raise SampleFileError(
            f"{path}: isa_schema_version = {version!r} is not a schema version (a whole "
            f"number from 1 to {SCHEMA_VERSION}); the file is damaged or not written by "
            "isa-data: write it again with isa_data.save."
        )
    value = int(value)
    if value < 1:
        raise SampleFileError(
            f"{path}: isa_schema_version = {value} is not a schema version (a whole number "
            f"from 1 to {SCHEMA_VERSION}); the file is damaged or not written by isa-data: "
            "write it again with isa_data.save."
        )
    if value > SCHEMA_VERSION:
        raise SampleFileError(
            f"{path} was written with isa-data schema version {value}, newer than "
            f"this isa-data's {SCHEMA_VERSION}; upgrade isa-data to read it."
        )
    return value


def _check_isa_version(path: Path, attrs: Mapping[str, Any]) -> int:
    version = attrs.get("isa_schema_version")
    if version is None:
        raise SampleFileError(
            f"{path} is a NetCDF file but not an isa-data one (no isa_schema_version "
            "attribute); import CT data with isa_data.read_ct."
        )
    return _check_schema_version(path, version)


def _open_sample(path: Path, chunks: Mapping[str, int] | None) -> xr.Dataset:
    try:
        ds = xr.open_dataset(path, engine="netcdf4", chunks=chunks)
    except (OSError, ValueError, RuntimeError) as exc:
        raise SampleFileError(_unreadable(path, exc)) from None
    try:
        _check_isa_version(path, ds.attrs)
        # Files of older isa-data carry no stamp; one that does is checked against it.
        stamp = (_parse_stamp(path, ds.attrs) if COMPLETION_STAMP in ds.attrs else None)
        if stamp is not None:
            _check_shapes(path, stamp, {str(n): v.shape for n, v in ds.variables.items()})
        if chunks is None:
            # The header's sizes, before a byte of data is read (issue 12 item 5).
            from ._memory import load_refusal

            slice_mask = "mask" in ds.variables and (
                ds["mask"].attrs.get(_MASK_SLICE) == _MASK_SLICE_TEXT)
            refusal = load_refusal(ds, str(path), expanded=("mask",) if slice_mask else ())
            if refusal is not None:
                raise SampleFileError(refusal)
            _load_values(path, ds)
            if stamp is not None:
                _check_values(path, stamp, ds.variables)
        elif stamp is not None:
            # A checksum is of a whole variable, and dask computes any part of one: the
            # values are checked here, each variable read once slab by slab (the memory
            # of one slab, never of a field), not when (or whether) they are computed.
            _check_values(path, stamp, ds.variables)
    except SampleFileError:
        ds.close()
        raise
    if chunks is None:
        ds.close()
    ds.attrs.pop(COMPLETION_STAMP, None)  # how the file was stored, not what it holds
    return _expand_mask_slice(ds)
