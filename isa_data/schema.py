"""The isa-data Dataset schema: names, dimensions, units and attributes, defined once.

Every producer (the generator, the CT importer, the analysis) builds its variables
through :func:`annotate`, so that a name always means the same quantity with the
same units, and every consumer (saving, figures, comparison) can rely on it.
Units follow the CF conventions' UDUNITS spelling (``mm``, ``mm2``, ``mm-1``, ``1``).
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np
import xarray as xr

__all__ = [
    "SCHEMA_VERSION",
    "VARIABLES",
    "annotate",
    "require_voxel_field",
    "voxel_dataset",
]

#: Version of the on-disk layout. Bump it when a name, dimension or meaning changes;
#: readers refuse files with a newer version than theirs. 2: a mask equal in every z
#: slice is stored as one (y, x) slice (see :mod:`isa_data.io`); version 1 files open.
SCHEMA_VERSION = 2
CONVENTIONS = "CF-1.10"

#: name -> (units, long_name). Dimensions are those the producer gives.
VARIABLES: dict[str, tuple[str, str]] = {
    # --- coordinates
    "z": ("mm", "height above the bottom of the sampled window"),
    "y": ("mm", "position along y from the sample axis"),
    "x": ("mm", "position along x from the sample axis"),
    # --- voxel field (generator and CT importer)
    "void": ("1", "air void indicator (true where the grid point is void)"),
    "mask": ("1", "sample indicator (true where the grid point belongs to the sample)"),
    # --- particles of the stack (generator)
    "particle_x": ("mm", "particle centre x"),
    "particle_y": ("mm", "particle centre y"),
    "particle_z": ("mm", "particle centre height above the bottom of the sampled window"),
    "particle_r": ("mm", "particle radius"),
    "particle_a": ("mm", "particle major horizontal semi-axis"),
    "particle_b": ("mm", "particle minor horizontal semi-axis"),
    "particle_c": ("mm", "particle vertical semi-axis"),
    "particle_angle": ("rad", "direction of the major semi-axis, counter-clockwise from x"),
    "particle_plane": ("1", "index of the packing plane the particle belongs to"),
    "particle_generation": ("1", "generation (0 = first) in its plane, or in the volume "
                                 "(direct3d)"),
    # --- packing planes (generator)
    "plane_height": ("mm", "height of the packing plane above the bottom of the sampled window"),
    "plane_h_max": ("mm", "largest particle radius in the plane"),
    "plane_pvr": ("1", "planar void ratio reached by the packing"),
    "plane_circle_count": ("1", "number of circles in the plane"),
    "plane_generations": ("1", "number of generations seeded in the plane"),
    "plane_reached_target": ("1", "whether the plane's packing reached the target PVR"),
    # --- basic measures (generator and analysis)
    "air_voids": ("1", "air void content (void points / sample points)"),
    "air_voids_profile": ("1", "air void content of each sampling plane"),
    # --- analysis (isa_data.analysis) adds its names below
    "radius": ("mm", "distance from the sample axis (annulus centre)"),
    "radial_air_voids": ("1", "air void content of each annulus about the sample axis, per plane"),
    "radial_air_voids_mean": ("1", "air void content of each annulus over the whole height"),
    # Short: xarray's plot() writes "long_name [units]" as the axis label, and wraps
    # (then cuts at the figure's edge) a longer one. The meaning is in the docs table.
    "cn": ("1", "void coordination number"),
    "cn_histogram": ("1", "fraction of void points"),
    "cn_mean": ("1", "mean void coordination number"),
    "axis": ("1", "lattice axis"),
    "delta": ("1", "void-void neighbour pairs along the axis per void point"),
    "anisotropy": ("1", "pair of directions compared"),
    "delta_anisotropy": ("1", "relative difference of delta: (x - y) / xy and (z - xy) / xy"),
    "void_label": ("1", "label of the 6-connected void"),
    "void_voxels": ("1", "grid points of the void"),
    "void_volume": ("mm3", "volume of the void"),
    "void_lambda": ("1", "relative void size V / V_max"),
    "void_extent": ("mm", "bounding-box size of the void along the axis"),
    "void_touches_top": ("1", "whether the void reaches the top plane of the sample"),
    "void_touches_bottom": ("1", "whether the void reaches the bottom plane of the sample"),
    "void_touches_side": ("1", "whether the void reaches the lateral boundary of the sample"),
    "void_count": ("1", "number of 6-connected voids"),
    "weibull_beta": ("1", "Weibull shape of the relative void sizes (maximum likelihood)"),
    "weibull_theta": ("1", "Weibull scale of the relative void sizes (maximum likelihood)"),
    "void_points": ("1", "number of void points in the sample"),
    "largest_void_share": ("1", "share of the void points held by the largest void"),
    "weibull_ks_statistic": ("1", "KS distance of the void sizes to the fitted discretised "
                             "Weibull law (voxels)"),
    "weibull_ks_pvalue": ("1", "Weibull goodness of fit: parametric-bootstrap p-value of the "
                          "KS distance, valid for voxel data"),
    "weibull_ks_statistic_naive": ("1", "paper's naive KS statistic of lambda against the "
                                   "fitted continuous Weibull law"),
    "weibull_ks_pvalue_naive": ("1", "paper's naive KS p-value (continuous law fitted on the "
                                "same data: invalid for tied voxel data)"),
    "weibull_discrete_beta": ("1", "Weibull shape of the void sizes, maximum likelihood of "
                              "the discretised law"),
    "weibull_discrete_theta": ("1", "Weibull scale (V_max units) of the void sizes, maximum "
                               "likelihood of the discretised law"),
    "percolates": ("1", "whether a void connects the top and bottom of the sample"),
    "effective_air_voids": ("1", "content of the voids connecting top and bottom"),
    "effective_air_voids_profile": ("1", "content of top-to-bottom connected voids per plane"),
    "surface_area": ("mm2", "void-matter interface area inside the sample"),
    "specific_surface": ("mm-1", "void surface area per sample volume"),
    "surface_per_void_volume": ("mm-1", "void surface area per void volume"),
    "matter_distance": ("mm", "matter-to-void distance (histogram bin centre)"),
    "matter_distance_mean": ("mm", "mean distance of matter points to the nearest void"),
    "matter_distance_max": ("mm", "largest distance of a matter point to the nearest void"),
    "matter_distance_histogram": ("1", "fraction of matter points in each distance bin"),
    # --- continuous measures from the particles (isa_data.analysis.continuous)
    "continuous_air_voids": ("1", "void volume fraction of the window, from the particles"),
    "continuous_air_voids_se": ("1", "standard error of continuous_air_voids"),
    "continuous_surface_area": (
        "mm2", "particle surface inside the window covered by no particle"),
    "continuous_surface_area_se": ("mm2", "standard error of continuous_surface_area"),
    "continuous_specific_surface": (
        "mm-1", "continuous void surface area per window volume"),
    "continuous_surface_per_void_volume": (
        "mm-1", "continuous void surface area per void volume"),
    # --- CT import (isa_data.ct) adds its names below
    # The import itself adds no variable beyond the core fields; its comparison table
    # (isa_data.ct.compare) has one row per sample:
    "sample": ("1", "name of the compared sample (the reference first)"),
    "sample_kind": ("1", "kind of the compared sample (ct, virtual, ...)"),
    "spacing_axis": ("1", "grid axis of the spacing"),
    "grid_spacing": ("mm", "grid spacing of the sample along the axis"),
    "ks_void_volume_statistic": ("1", "KS statistic of void volumes against the reference"),
    "ks_void_volume_pvalue": ("1", "KS p-value of void volumes against the reference"),
    "ks_void_lambda_statistic": ("1", "KS statistic of relative void sizes against the reference"),
    "ks_void_lambda_pvalue": ("1", "KS p-value of relative void sizes against the reference"),
}


def annotate(ds: xr.Dataset) -> xr.Dataset:
    """Set ``units`` and ``long_name`` of every variable the schema knows, in place.

    Attributes already present are kept, so a producer may refine a long name.
    Returns the same Dataset for chaining.
    """
    for name in list(ds.variables):
        if name in VARIABLES:
            units, long_name = VARIABLES[name]
            attrs = ds[name].attrs
            attrs.setdefault("units", units)
            attrs.setdefault("long_name", long_name)
    return ds


def axis_coordinate(name: str, values: np.ndarray) -> xr.DataArray:
    """A 1-d coordinate in mm with CF attributes."""
    units, long_name = VARIABLES[name]
    attrs = {"units": units, "long_name": long_name}
    if name == "z":
        attrs["positive"] = "up"
    attrs["axis"] = name.upper()
    return xr.DataArray(np.asarray(values, dtype=np.float64), dims=(name,), attrs=attrs)


def voxel_dataset(
    void: np.ndarray,
    mask: np.ndarray,
    *,
    z: np.ndarray,
    y: np.ndarray,
    x: np.ndarray,
    attrs: Mapping[str, Any] | None = None,
    trusted: bool = False,
) -> xr.Dataset:
    """Build the core of a sample Dataset: ``void`` and ``mask`` on z, y, x in mm.

    Parameters
    ----------
    void, mask : numpy.ndarray of bool, shape (nz, ny, nx)
        Void indicator and sample indicator. ``void`` is forced to false outside
        the mask, so that no air around a core ever counts as void.
    z, y, x : numpy.ndarray
        Coordinates in mm, strictly increasing.
    attrs : mapping, optional
        Global attributes (provenance); the schema version and conventions are added.
    trusted : bool
        Skip the checks that read the whole field (for producers that guarantee
        ``void`` is false outside ``mask``; saves two field-sized temporaries).
    """
    void = np.asarray(void)
    mask = np.asarray(mask)
    if void.dtype != bool or mask.dtype != bool:
        raise ValueError(
            f"void and mask must be boolean arrays; got {void.dtype} and {mask.dtype}."
        )
    if void.ndim != 3 or void.shape != mask.shape:
        raise ValueError(
            f"void and mask must be 3-d arrays of one shape; got {void.shape} and {mask.shape}."
        )
    expected = (len(z), len(y), len(x))
    if void.shape != expected:
        raise ValueError(f"void has shape {void.shape} but the coordinates give {expected}.")
    for name, c in (("z", z), ("y", y), ("x", x)):
        if len(c) > 1 and not np.all(np.diff(c) > 0):
            raise ValueError(f"coordinate {name} must be strictly increasing.")
    if not trusted and np.any(void & ~mask):
        void = void & mask
    ds = xr.Dataset(
        {
            "void": (("z", "y", "x"), void),
            "mask": (("z", "y", "x"), mask),
        },
        coords={n: axis_coordinate(n, c) for n, c in (("z", z), ("y", y), ("x", x))},
    )
    ds.attrs.update(dict(attrs or {}))
    ds.attrs["Conventions"] = CONVENTIONS
    ds.attrs["isa_schema_version"] = SCHEMA_VERSION
    return annotate(ds)


def spacing(ds: xr.Dataset) -> tuple[float, float, float]:
    """Grid spacing (dz, dy, dx) in mm, from the coordinates of a sample Dataset."""
    out = []
    for name in ("z", "y", "x"):
        c = np.asarray(ds[name].values, dtype=np.float64)
        if c.size < 2:
            out.append(float(ds.attrs.get(f"spacing_{name}", 1.0)))
            continue
        steps = np.diff(c)
        if not np.allclose(steps, steps[0], rtol=1e-6, atol=0):
            raise ValueError(f"coordinate {name} is not evenly spaced; resample the field first.")
        out.append(float(steps.mean()))
    return (out[0], out[1], out[2])


def require_voxel_field(ds: Any) -> None:
    """Raise ValueError unless ``ds`` is a Dataset with ``void`` and ``mask`` on (z, y, x)."""
    if not isinstance(ds, xr.Dataset):
        raise ValueError(
            f"expected an isa-data sample (xarray.Dataset), got {type(ds).__name__}; "
            "open files with isa_data.open_sample."
        )
    for name in ("void", "mask"):
        if name not in ds:
            raise ValueError(
                f"the Dataset has no {name!r} variable, so it is not an isa-data sample; "
                "make one with isa_data.generate or isa_data.read_ct."
            )
        if ds[name].dims != ("z", "y", "x"):
            raise ValueError(f"{name!r} must have dims ('z', 'y', 'x'); got {ds[name].dims}.")
