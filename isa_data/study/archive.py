"""Opening a study's archive as one labelled Dataset, and statistics over realizations.

:func:`open_study` combines every member file into one Dataset with a dimension per
swept quantity (``air_voids`` is swept on ``air_voids_target``, since the measured
``air_voids`` is a data variable) and ``realization``, backed by dask arrays so that
what is computed from it is computed lazily. Each member file is read once, for its
analysed quantities only (kilobytes; the voxel field, the bulk of the file, is never
read), and closed at once, so that no file stays open behind the Dataset (see
:func:`_read_shared` for why).

What is kept: the analysed quantities (scalars such as ``cn_mean``, profiles on ``z`` or
``radius``, histograms on ``cn``, ``void_lambda`` on ``void_label``). What is dropped: the voxel
field (``void``, ``mask``; members of different ``eps`` have different grids, and a study
of voxel fields would not fit in memory anyway; open one member with :func:`open_member`)
and particle/plane tables. Quantities on a coordinate that differs between members
(``z`` when ``eps`` or ``height`` is swept) are aligned on the union of coordinates and
are NaN where a member has no value. Of the per-void tables only ``void_lambda`` is
kept, by position along ``void_label`` (labels differ between members), padded with NaN
to the longest; the others would weigh hundreds of MB in a large study. Booleans
(``percolates``) become floats 0/1 so that a mean is the fraction of realizations, and
missing members are NaN throughout.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
import xarray as xr

from ..io import NETCDF_LOCK, SampleFileError, open_sample
from ..params import ISAParams
from .definition import AIR_VOIDS, Study, load_study, study_from_dict, sweep_dim

__all__ = ["aggregate", "open_member", "open_study", "resolve_study"]


def resolve_study(source: Study | str | Path) -> Study:
    """A Study from itself, its TOML file, or its output folder (which holds study.json)."""
    if isinstance(source, Study):
        return source
    path = Path(source)
    if path.is_dir():
        record = path / "study.json"
        if not record.is_file():
            raise FileNotFoundError(
                f"{path} is not a study output folder (no study.json); give the study's "
                "TOML file or the folder a run wrote."
            )
        from .runner import _read_definition

        data = _read_definition(record)
        tables = {
            "study": {
                k: data[k]
                for k in ("name", "realizations", "seed", "keep_particles", "keep_voxels",
                          "same_samples_across")
                if k in data
            },
            "fixed": data["fixed"],
            "sweep": data["sweep"],
            "calibration": data["calibration"],
            "analysis": data.get("analysis", {}),
        }
        return study_from_dict(tables, source=None, output=path)
    return load_study(path)


def open_member(source: Study | str | Path, index: tuple[int, ...]) -> xr.Dataset:
    """One member of a study, loaded in full (voxel field included if it was kept).

    Raises SampleFileError, one line naming the file, if the member file is corrupt
    (as :func:`open_study` does): a member without its completion stamp is not done.
    """
    from ..io import verify_sample

    study = resolve_study(source)
    member = study.member(index)
    path = study.member_path(member)
    try:
        verify_sample(path)
        return open_sample(path)
    except SampleFileError as exc:
        raise _corrupt_member(study, member.name, exc) from None


def _corrupt_member(study: Study, name: str, exc: SampleFileError) -> SampleFileError:
    return SampleFileError(
        f"member {name} of study {study.name!r} is corrupt: {exc}; run 'isa-data study run' "
        "on the study again to regenerate it ('isa-data study status' lists every corrupt "
        "member)."
    )


#: Per-void tables: of these only ``void_lambda`` is kept (the Weibull figures need it);
#: the others (voxels, volume, extent, touches) of every member of a large study would
#: take hundreds of MB. :func:`open_member` gives a member's full table.
_VOID_DIM = "void_label"
_KEPT_VOID_TABLES = ("void_lambda",)


def _drop_unshared(ds: xr.Dataset) -> xr.Dataset:
    drop = [
        n
        for n, v in ds.variables.items()
        if set(v.dims) == {"z", "y", "x"} or n in ("void", "mask")
        or str(n).startswith(("particle_", "plane_"))
        or any(d in ("particle", "plane") for d in v.dims)
        or (_VOID_DIM in v.dims and n not in _KEPT_VOID_TABLES and n != _VOID_DIM)
    ]
    ds = ds.drop_vars(drop)
    if _VOID_DIM in ds.dims:
        # Labels differ from member to member: align per-void tables by position.
        ds = ds.drop_vars(_VOID_DIM, errors="ignore")
        ds = ds.assign_coords({_VOID_DIM: np.arange(ds.sizes[_VOID_DIM])})
    used = {d for v in ds.data_vars.values() for d in v.dims}
    return ds.drop_vars([c for c in ds.coords if c in ds.dims and c not in used])


def _check_archive(study: Study) -> None:
    """Refuse to label an archive with a definition that did not write it."""
    from .runner import _definition_record, _read_definition

    record = study.output / "study.json"
    if record.is_file():
        old = _read_definition(record)
        new = _definition_record(study)
        diff = sorted(k for k in set(old) | set(new) if old.get(k) != new.get(k))
        if diff and diff != ["realizations"]:
            raise ValueError(
                f"{study.output} was written by a different definition of study "
                f"{old.get('name')!r} (changed: {', '.join(diff)}); run the study again "
                "into a new output folder, or open the folder itself."
            )


def _check_same_params(
    study: Study,
    point: tuple[int, ...],
    name: str,
    params: ISAParams,
    seen: dict[tuple[int, ...], tuple[ISAParams, str]],
) -> None:
    """Refuse a sweep point whose members were generated with different parameters.

    The realizations of a point are one design; members of two calibrations of it
    (written by versions that re-calibrated on resume) would be averaged as one level
    and labelled with the ``target_pvr`` of whichever was read last.
    """
    first = seen.setdefault(point, (params, name))
    if first[0] == params:
        return
    old, new = first[0].to_dict(), params.to_dict()
    changed = ", ".join(f"{k} {old[k]!r} in {first[1]} but {new[k]!r} in {name}"
                        for k in old if old[k] != new.get(k))
    raise ValueError(
        f"members of study {study.name!r} at one sweep point were generated with different "
        f"parameters ({changed}); delete the members of that point (or the whole output "
        "folder) and run the study again."
    )


def _read_shared(path: Path) -> tuple[xr.Dataset, dict[str, Any]]:
    """The analysed quantities of one member file, read, and the file closed.

    Files are not left open lazily: with netCDF-C/HDF5, a member file held open by a
    lazy Dataset and opened again eagerly (open_member, figures) crashed the process
    (segmentation fault, reproducible in the figure tests). The analysed quantities are
    small (the voxel field is never read), and the combined result is dask-backed.
    """
    from ..io import (
        COMPLETION_STAMP,
        _check_isa_version,
        _check_shapes,
        _check_values,
        _load_values,
        _parse_stamp,
        _unreadable,
    )

    with NETCDF_LOCK:
        try:
            raw = xr.open_dataset(path, engine="netcdf4")
        except (OSError, ValueError, RuntimeError) as exc:
            raise SampleFileError(_unreadable(path, exc)) from None
        with raw:
            attrs = dict(raw.attrs)
            # The same test as study status: a member without its stamp is not done.
            _check_isa_version(path, attrs)
            stamp = _parse_stamp(path, attrs)
            _check_shapes(path, stamp, {str(n): v.shape for n, v in raw.variables.items()})
            ds = _load_values(path, _drop_unshared(raw))
            _check_values(path, stamp, {n: raw.variables[n] for n in ds.variables
                                        if n in raw.variables})
    attrs.pop(COMPLETION_STAMP, None)
    return ds, attrs


def open_study(source: Study | str | Path) -> xr.Dataset:
    """Every completed member of a study as one lazy Dataset.

    Parameters
    ----------
    source : Study or path-like
        The study, its TOML file, or its output folder.

    Returns
    -------
    xarray.Dataset
        Dimensions: one per swept quantity (in the file's order; ``air_voids`` as
        ``air_voids_target``), then ``realization``, then those of the analysed
        quantities. Values are dask arrays; missing members are NaN. Calibrated
        studies carry ``target_pvr`` as a coordinate on the sweep dimensions. The
        attribute ``members_done`` counts the members found.

    Raises
    ------
    FileNotFoundError
        If no member is done yet.
    SampleFileError
        If a member file is corrupt (truncated, empty, without its completion stamp, or
        with values that differ from their checksums): one line naming the file.
    ValueError
        If the members of one sweep point were generated with different parameters
        (e.g. two calibrations of one level): one line naming them.
    """
    study = resolve_study(source)
    _check_archive(study)
    pieces = []
    pvr: dict[tuple[int, ...], float] = {}
    # The parameters of each sweep point, and the member they were first read from.
    point_params: dict[tuple[int, ...], tuple[ISAParams, str]] = {}
    for m in study.members():
        path = study.member_path(m)
        if not path.is_file():
            continue
        try:
            ds, member_attrs = _read_shared(path)
        except SampleFileError as exc:
            raise _corrupt_member(study, m.name, exc) from None
        for d in ds.dims:  # dims without coordinates (e.g. void) get integer positions
            if d not in ds.coords:
                ds = ds.assign_coords({d: np.arange(ds.sizes[d])})
        for name, var in ds.data_vars.items():
            if var.dtype == bool:
                ds[name] = var.astype(np.float64)
        coords = {sweep_dim(k): v for k, v in m.values.items()}
        coords["realization"] = m.realization
        ds = ds.expand_dims("member").assign_coords(
            {k: ("member", np.asarray([v])) for k, v in coords.items()}
        )
        ds.attrs = {}
        pieces.append(ds)
        if "isa_params" in member_attrs:
            try:
                params = ISAParams.from_json(member_attrs["isa_params"])
            except ValueError as exc:
                raise SampleFileError(
                    f"{path}: its isa_params attribute is not a parameter record ({exc}); "
                    f"delete the file and run the study again to regenerate member {m.name}."
                ) from None
            _check_same_params(study, m.point, m.name, params, point_params)
            pvr[m.point] = params.target_pvr
    if not pieces:
        raise FileNotFoundError(
            f"study {study.name!r} has no completed member in {study.members_dir}; run it "
            "first (isa-data study run FILE)."
        )
    dims = list(study.dims)
    combined = xr.concat(
        pieces,
        dim="member",
        join="outer",
        coords="minimal",
        compat="override",
        data_vars="all",
        combine_attrs="drop",
    )
    if len(dims) > 1:
        combined = combined.set_index(member=dims).unstack("member")
    else:  # no sweep: the realizations alone, a plain index that cannot be unstacked
        combined = combined.swap_dims({"member": "realization"})
    # Complete the grid (members never run are absent from the unstacked index).
    full = {sweep_dim(k): list(v) for k, v in study.sweep.items()}
    full["realization"] = list(range(study.realizations))
    combined = combined.reindex(full)
    other = [d for d in combined.dims if d not in dims]
    # One chunk along the study dims: analysed quantities are small, and one task per
    # member and variable would make aggregation slow for large studies.
    combined = combined.transpose(*dims, *other).chunk({d: -1 for d in dims})
    for name, var in combined.data_vars.items():
        source_var = pieces[0][name] if name in pieces[0] else None
        if source_var is not None:
            var.attrs.update(source_var.attrs)
    if study.calibrated and pvr:
        sweep_dims = dims[:-1]
        values = np.full(study.shape[:-1], np.nan)
        for point, p in pvr.items():
            values[point] = p
        combined = combined.assign_coords(
            target_pvr=(sweep_dims, values, {"units": "1", "long_name": "calibrated target PVR"})
        )
    if AIR_VOIDS in study.sweep:
        combined["air_voids_target"].attrs.update(
            units="1", long_name="requested air void content"
        )
    combined["realization"].attrs.update(long_name="realization number")
    combined.attrs.update(
        study_name=study.name,
        study_dims=json.dumps(dims),
        members_done=len(pieces),
        members_total=study.size,
    )
    return combined


def aggregate(ds: xr.Dataset, dim: str = "realization") -> xr.Dataset:
    """Mean, standard deviation and count over realizations of every quantity.

    Every data variable with ``dim`` gives ``<name>_mean``, ``<name>_std`` (sample
    standard deviation, ddof = 1; NaN with fewer than two values) and ``<name>_count``
    (realizations with a value). NaN (a missing member, a padded void) is skipped.
    Profiles and histograms are aggregated point by point. Lazy inputs stay lazy.

    Examples
    --------
    >>> import numpy as np, xarray as xr
    >>> ds = xr.Dataset({"a": (("level", "realization"), [[1.0, 3.0], [2.0, np.nan]])})
    >>> agg = aggregate(ds)
    >>> agg["a_mean"].values.tolist(), agg["a_count"].values.tolist()
    ([2.0, 2.0], [2, 1])
    """
    if dim not in ds.dims:
        raise ValueError(
            f"aggregate: the Dataset has no {dim!r} dimension; dims: {tuple(ds.dims)}."
        )
    out = {}
    for name, var in ds.data_vars.items():
        if dim not in var.dims:
            continue
        var = var.astype(np.float64) if var.dtype.kind in "biu" else var
        long_name = var.attrs.get("long_name", str(name))
        units = var.attrs.get("units", "1")
        n = var.count(dim)
        # Sample standard deviation written out, so that fewer than two values give NaN
        # by dividing by NaN (no division-by-zero warnings from dask at compute time).
        mean = var.sum(dim, skipna=True) / n.where(n > 0)
        squares = ((var - mean) ** 2).sum(dim, skipna=True)
        std = np.sqrt(squares / (n - 1).where(n > 1))
        out[f"{name}_mean"] = mean.assign_attrs(
            units=units, long_name=f"mean over realizations of {long_name}"
        )
        out[f"{name}_std"] = std.assign_attrs(
            units=units, long_name=f"standard deviation over realizations of {long_name}"
        )
        out[f"{name}_count"] = n.assign_attrs(
            units="1", long_name=f"realizations with a value of {long_name}"
        )
    result = xr.Dataset(out)
    result.attrs.update(ds.attrs)
    return result
