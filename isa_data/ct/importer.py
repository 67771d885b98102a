"""Import a CT stack as an isa-data sample: read, size, trim, segment, mask, label.

The result has the virtual sample's schema (:func:`isa_data.schema.voxel_dataset`),
so :func:`isa_data.analyse`, :func:`isa_data.save` and the figures take it unchanged.
"""

from __future__ import annotations

import json
import os
from collections.abc import Sequence
from typing import Any

import numpy as np
import xarray as xr

from .._version import __version__
from ..schema import annotate, voxel_dataset
from . import roi as roi_mod
from .readers import Stack, load_stack, sha256_file
from .segment import apply_segmentation, plan_segmentation

__all__ = ["read_ct", "resolve_voxel_size"]


def resolve_voxel_size(
    voxel_size: float | Sequence[float] | None, stack: Stack
) -> tuple[tuple[float, float, float], str]:
    """(dz, dy, dx) in mm and its origin: the user's value wins over the file's."""
    if voxel_size is None:
        if stack.voxel_size is None:
            raise ValueError(
                f"{stack.sources[0]} carries no voxel size (no ImageJ calibration or TIFF "
                "resolution tags); pass voxel_size=... in mm: one number for cubic voxels "
                "or (dz, dy, dx) (CLI: --voxel-size)."
            )
        return stack.voxel_size, stack.voxel_origin or "file"
    if isinstance(voxel_size, str):
        raise ValueError(f"voxel_size = {voxel_size!r} must be a number or three numbers in mm.")
    vals = np.atleast_1d(np.asarray(voxel_size, dtype=np.float64))
    if vals.size == 1:
        vals = np.repeat(vals, 3)
    if vals.size != 3 or not np.all(np.isfinite(vals)) or not np.all(vals > 0):
        raise ValueError(
            f"voxel_size = {voxel_size!r} is not allowed; give one positive size in mm or "
            "three (dz, dy, dx)."
        )
    return (float(vals[0]), float(vals[1]), float(vals[2])), "user"


def _trim(trim: Any) -> tuple[int, int]:
    if trim is None:
        return 0, 0
    if isinstance(trim, int | np.integer):
        trim = (trim, trim)
    try:
        top, bottom = (int(t) for t in trim)
    except (TypeError, ValueError):
        raise ValueError(f"trim = {trim!r} must be (top, bottom) numbers of slices.") from None
    if top < 0 or bottom < 0:
        raise ValueError(f"trim = {trim!r} must not be negative.")
    return top, bottom


def read_ct(
    path: str | os.PathLike[str] | Sequence[str | os.PathLike[str]],
    voxel_size: float | Sequence[float] | None = None,
    *,
    void_value: Any = None,
    threshold: float | str | None = None,
    void_side: str = "dark",
    roi: Any = "auto",
    trim: int | tuple[int, int] = (0, 0),
    roi_margin: int = 2,
    shape: Sequence[int] | None = None,
    dtype: Any = None,
    byte_order: str = "little",
    offset: int = 0,
    variable: str | None = None,
    lazy: bool | str = "auto",
    checksum: bool = True,
    nonfinite: str | None = None,
) -> xr.Dataset:
    """Read a CT stack and segment it into an isa-data sample.

    Parameters
    ----------
    path : path-like or list of path-like
        Multi-page TIFF, folder, glob or list of single-slice TIFF/PNG files (natural order),
        raw volume (with ``shape``, ``dtype``, ``byte_order``, ``offset``), ``.npy`` or
        NetCDF (isa-data sample, or plain file with one 3-d variable: ``variable``).
        Page 0 is the bottom of the stack (smallest z).
    voxel_size : float or (dz, dy, dx), optional
        Voxel size in mm. Overrides the file's calibration (ImageJ metadata, TIFF
        resolution tags, NetCDF coordinates); required when the file has none.
    void_value : optional
        For binary stacks: the value that is void. Detected without it only for the
        values {0, 255} and {0, 65535} (void = the value on ``void_side``).
    threshold : "otsu" or float, optional
        For grey stacks: Otsu's global threshold or a given grey value.
    void_side : {"dark", "bright"}
        Which side of the threshold is void: dark means value <= threshold.
    roi : "auto", "whole", Disc, Box, "disc:X,Y,R" or "box:X0,X1,Y0,Y1"
        Region of interest (mm, field frame: from the image's left edge and first row).
        "auto" detects a core surrounded by air and falls back to the whole field when
        there is none (see :mod:`isa_data.ct.roi`); the attributes say which happened.
    trim : int or (top, bottom)
        Slices to drop at the top (last pages) and bottom (first pages).
    roi_margin : int
        Voxels an automatically detected core is shrunk by (its blurred rim).
    lazy : bool or "auto"
        Stream the grey values by z slabs with dask (auto: above 64 MiB).
    checksum : bool
        Record the sha256 of every source file (reads them once more).
    nonfinite : {"void", "matter"}, optional
        What NaN and inf grey values of a float stack are. Without it such a stack is
        refused: they have no side of a threshold (one +inf makes a whole-stack Otsu
        threshold call everything void; NaN would silently be matter). With it they
        are left out of the histogram and their count is recorded (``nonfinite_voxels``).

    Returns
    -------
    xarray.Dataset
        ``void`` and ``mask`` (bool) on z, y, x in mm; z is the height above the
        bottom of the kept slices, x and y are measured from the ROI's axis. Void is
        false outside the mask. Provenance attributes record the sources, checksums,
        voxel size and its origin, segmentation, ROI and trim; ``isa_kind = "ct"``.

    Raises
    ------
    FileNotFoundError
        If the file or folder does not exist.
    ValueError
        For unreadable files, slices of mixed sizes, an unsupported dtype, no voxel
        size, an ambiguous segmentation, an empty mask, or a segmentation leaving no
        void (or no matter) in the sample.

    Examples
    --------
    >>> import numpy as np, tempfile, pathlib, tifffile
    >>> from isa_data import read_ct
    >>> grey = np.full((8, 32, 32), 200, np.uint8); grey[:, 10:14, 10:14] = 20
    >>> f = pathlib.Path(tempfile.mkdtemp()) / "scan.tif"; tifffile.imwrite(f, grey)
    >>> ds = read_ct(f, voxel_size=0.1, threshold="otsu", roi="whole")
    >>> float(ds.void.sum() / ds.mask.sum())
    0.015625
    >>> ds.attrs["voxel_size_origin"], ds.attrs["segmentation"]
    ('user', 'otsu')
    """
    top, bottom = _trim(trim)
    if not isinstance(roi_margin, int | np.integer) or roi_margin < 0:
        raise ValueError(f"roi_margin = {roi_margin!r} must be a non-negative whole number.")
    spec = roi_mod.parse_roi(roi)
    stack = load_stack(path, shape=shape, dtype=dtype, byte_order=byte_order, offset=offset,
                       variable=variable, lazy=lazy)
    (dz, dy, dx), origin = resolve_voxel_size(voxel_size, stack)
    data = stack.data
    nz, ny, nx = (int(n) for n in data.shape)
    z_lo, z_hi = bottom, nz - top
    if z_hi <= z_lo:
        raise ValueError(
            f"trim = (top {top}, bottom {bottom}) removes all {nz} slices; the mask would be "
            "empty. Trim fewer slices."
        )
    attrs: dict[str, Any] = {}

    # A given disc or box decides the crop before anything is read: only its bounding
    # box of the field is segmented.
    if isinstance(spec, roi_mod.Disc | roi_mod.Box):
        full_region = roi_mod.region_mask(spec, ny, nx, dy, dx)
        if not full_region.any():
            raise ValueError(
                f"the ROI {spec} holds no voxel of the {nx} x {ny} field ({nx * dx:g} x "
                f"{ny * dy:g} mm); the mask would be empty. Check its position in mm."
            )
        y0, y1, x0, x1 = roi_mod.bounding_box(full_region)
        region = full_region[y0:y1, x0:x1]
        centre = roi_mod.roi_centre(spec)
        if isinstance(spec, roi_mod.Disc):
            attrs.update(roi="disc", roi_centre_mm=np.array(spec.centre),
                         roi_radius_mm=float(spec.radius))
        else:
            attrs.update(roi="box", roi_box_mm=np.array([*spec.x, *spec.y]))
    else:
        y0, y1, x0, x1 = 0, ny, 0, nx
        region = np.ones((ny, nx), dtype=bool)
        centre = (0.5 * nx * dx, 0.5 * ny * dy)
        if spec == "whole":
            attrs.update(roi="whole")

    sub = data[z_lo:z_hi, y0:y1, x0:x1]
    given_void = void_value if void_value is not None else stack.void_value
    if threshold is not None and void_value is None:
        given_void = None
    seg = plan_segmentation(sub, region, void_value=given_void, threshold=threshold,
                            void_side=void_side, nonfinite=nonfinite)
    void = apply_segmentation(sub, seg, region)
    if seg.threshold is not None:
        attrs["segmentation_region"] = "whole field" if spec in ("auto", "whole") else "roi"

    prior = None
    if stack.prior_mask is not None:
        prior = stack.prior_mask[z_lo:z_hi, y0:y1, x0:x1]
        void &= prior

    auto_trim = pre_trim = (0, 0)
    if spec == "auto":
        disc, core, info = roi_mod.detect_core(void, dy, dx, margin=int(roi_margin))
        attrs.update(info)
        if core is not None:
            if not core.any():
                raise ValueError("the detected core is empty after the margin; lower roi_margin.")
            cy0, cy1, cx0, cx1 = roi_mod.bounding_box(core)
            region = core[cy0:cy1, cx0:cx1]
            if prior is not None:
                prior = prior[:, cy0:cy1, cx0:cx1]
            y0, y1, x0, x1 = cy0, cy1, cx0, cx1
            if seg.method == "otsu":
                # The air around a core is a third grey mode that drags a whole-field Otsu
                # threshold towards the dark side; the sample's own histogram is the right
                # one, so threshold again inside the detected core.
                # Air slices above or below the core go first, for the same reason.
                lead, trail = roi_mod.end_slices_without_matter(void[:, cy0:cy1, cx0:cx1], region)
                del void
                if lead + trail < sub.shape[0]:
                    sub = sub[lead:sub.shape[0] - trail]
                    if prior is not None:
                        prior = prior[lead:prior.shape[0] - trail]
                    z_lo, z_hi = z_lo + lead, z_hi - trail
                    pre_trim = (trail, lead)
                sub = sub[:, cy0:cy1, cx0:cx1]
                seg = plan_segmentation(sub, region, threshold="otsu", void_side=void_side,
                                        nonfinite=nonfinite)
                void = apply_segmentation(sub, seg, region)
                if prior is not None:
                    void &= prior
                attrs["segmentation_region"] = "detected core (second Otsu pass)"
            else:
                void = np.ascontiguousarray(void[:, cy0:cy1, cx0:cx1])
                _mask_in_place(void, region)
            if disc is not None:
                centre = disc.centre
                attrs.update(roi_centre_mm=np.array(disc.centre), roi_radius_mm=disc.radius)
            else:
                jj, ii = np.nonzero(core)
                centre = ((ii.mean() + 0.5) * dx, (jj.mean() + 0.5) * dy)
                attrs.update(roi_centre_mm=np.array(centre))
        lead, trail = roi_mod.end_slices_without_matter(void, region)
        if lead + trail >= void.shape[0]:
            raise ValueError(
                "no slice holds matter inside the sample; check the segmentation "
                "(void_side, threshold) or pass roi='whole'."
            )
        if lead or trail:
            void = void[lead:void.shape[0] - trail]
            if prior is not None:
                prior = prior[lead:prior.shape[0] - trail]
            z_lo, z_hi = z_lo + lead, z_hi - trail
        auto_trim = (pre_trim[0] + trail, pre_trim[1] + lead)

    del sub
    if prior is None:
        # A prism: every slice has the same ROI, so the mask is a read-only broadcast
        # view of it (as the generator does) and costs no field-sized memory.
        mask = np.broadcast_to(region, void.shape)
    else:
        mask = np.empty(void.shape, dtype=bool)
        mask[...] = region
        mask &= prior
    n_mask = int(np.count_nonzero(mask))
    if n_mask == 0:
        raise ValueError("the mask is empty: no voxel of the stack belongs to the sample; "
                         "check roi, trim and the file's mask.")
    n_void = int(np.count_nonzero(void))
    rule = seg.attrs().get("segmentation_rule", seg.method)
    if n_void == 0:
        raise ValueError(
            f"the segmentation ({rule}) leaves no void voxel in the sample; check threshold, "
            "void_side or void_value."
        )
    if n_void == n_mask:
        raise ValueError(
            f"the segmentation ({rule}) makes every sample voxel void; check threshold, "
            "void_side or void_value."
        )

    sources = [str(p.resolve()) for p in stack.sources]
    attrs.update(
        isa_kind="ct",
        title=f"CT import of {_describe(path)}",
        source=_describe(path),
        source_format=stack.fmt,
        source_files=json.dumps(sources),
        source_shape=np.array([nz, ny, nx], dtype=np.int64),
        source_dtype=str(np.dtype(data.dtype)),
        voxel_size_mm=np.array([dz, dy, dx]),
        voxel_size_origin=origin,
        trim_top=int(top),
        trim_bottom=int(bottom),
        roi_offset_voxels=np.array([z_lo, y0, x0], dtype=np.int64),
        roi_margin=int(roi_margin) if spec == "auto" else 0,
        lazy=int(stack.lazy),
        **seg.attrs(),
    )
    if spec == "auto":
        attrs["roi_auto_trim_top"], attrs["roi_auto_trim_bottom"] = auto_trim
    if stack.voxel_size is not None and origin == "user":
        attrs["voxel_size_file_mm"] = np.array(stack.voxel_size)
        attrs["voxel_size_file_origin"] = stack.voxel_origin or "file"
    if checksum:
        attrs["source_sha256"] = json.dumps([sha256_file(p) for p in stack.sources])
    if stack.notes:
        attrs["import_notes"] = "; ".join(stack.notes)

    z = (np.arange(void.shape[0], dtype=np.float64) + 0.5) * dz
    y = roi_mod.field_positions(ny, dy)[y0:y1] - centre[1]
    x = roi_mod.field_positions(nx, dx)[x0:x1] - centre[0]
    attrs["ct_void_voxels"] = n_void
    attrs["ct_sample_voxels"] = n_mask
    attrs["isa_data_version"] = __version__
    attrs["history"] = f"isa-data {__version__}: isa_data.read_ct"
    # void was built inside the mask (segmented & region & prior), so the whole-field
    # check of voxel_dataset, and its two field-sized temporaries, are not needed.
    ds = voxel_dataset(void, mask, z=z, y=y, x=x, attrs=attrs, trusted=True)
    # The same basic measures the generator records, so that a scan and a virtual
    # sample carry the same variables.
    per_slice_void = np.array([np.count_nonzero(void[k]) for k in range(void.shape[0])])
    if prior is None:
        per_slice_mask = np.full(void.shape[0], np.count_nonzero(region), dtype=np.int64)
    else:
        per_slice_mask = np.array([np.count_nonzero(mask[k]) for k in range(mask.shape[0])])
    with np.errstate(invalid="ignore", divide="ignore"):
        profile = np.where(per_slice_mask > 0, per_slice_void / per_slice_mask, np.nan)
    ds["air_voids"] = ((), n_void / n_mask)
    ds["air_voids_profile"] = ("z", profile)
    return annotate(ds)


def _describe(path: Any) -> str:
    if isinstance(path, list | tuple):
        return os.fspath(path[0]) if len(path) == 1 else f"{len(path)} slice files"
    return os.fspath(path)


def _mask_in_place(void: np.ndarray, region: np.ndarray) -> None:
    for k in range(void.shape[0]):
        void[k] &= region
