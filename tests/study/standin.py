"""A small stand-in member pipeline, to test the study machinery apart from the science.

It is deterministic in (params, seed), builds a real isa-data voxel Dataset whose void
fraction follows target_pvr, and adds variables with the names and dimensions of the
analysis contract (values drawn at random: only the machinery is under test here).
"""

from __future__ import annotations

import numpy as np

from isa_data.analysis.coordination import delta_anisotropy
from isa_data.params import ISAParams
from isa_data.schema import voxel_dataset


def standin_member(params: ISAParams, seed: np.random.SeedSequence, threads=None):
    rng = np.random.default_rng(seed)
    nz, ny, nx = (min(n, 16) for n in params.grid_shape)
    z = (np.arange(nz) + 1) * params.dz_mm
    y = (np.arange(ny) - (ny - 1) / 2) * params.eps
    x = (np.arange(nx) - (nx - 1) / 2) * params.eps
    yy, xx = np.meshgrid(y, x, indexing="ij")
    mask = np.broadcast_to(xx**2 + yy**2 <= (x.max()) ** 2, (nz, ny, nx)).copy()
    void = (rng.random((nz, ny, nx)) < 0.8 * params.target_pvr - 0.05) & mask
    ds = voxel_dataset(void, mask, z=z, y=y, x=x, attrs={"isa_params": params.to_json()})
    av = float(void[mask].mean())
    ds["air_voids"] = ((), av)
    ds["air_voids_profile"] = (("z",), void.sum(axis=(1, 2)) / mask.sum(axis=(1, 2)))
    ds["radial_air_voids_mean"] = (("radius",), av + 0.02 * rng.random(5))
    ds = ds.assign_coords(radius=("radius", np.linspace(0.5, 2.5, 5), {"units": "mm"}))
    hist = rng.random(27)
    ds["cn_histogram"] = (("cn",), hist / hist.sum())
    ds = ds.assign_coords(cn=np.arange(27))
    ds["cn_mean"] = ((), float((np.arange(27) * hist).sum() / hist.sum()))
    ds["delta"] = (("axis",), 1 + 0.01 * rng.random(3))
    ds = ds.assign_coords(axis=["x", "y", "z"])
    with_anisotropy(ds)
    n = int(rng.integers(8, 30))
    ds["void_lambda"] = (("void_label",), np.sort(rng.weibull(0.8, n) / 3).clip(1e-4, 1))
    ds["void_volume"] = (("void_label",), rng.random(n))
    ds = ds.assign_coords(void_label=2 * np.arange(n) + 1)  # labels, not positions
    ds["weibull_beta"] = ((), 0.8 + 0.05 * rng.random())
    ds["weibull_theta"] = ((), 0.3 + 0.02 * rng.random())
    ds["weibull_ks_pvalue"] = ((), rng.random())
    ds["percolates"] = ((), av > 0.3)
    ds["specific_surface"] = ((), 2 * av + 0.01 * rng.random())
    ds["surface_per_void_volume"] = ((), 1 / max(av, 1e-3))
    ds["matter_distance_mean"] = ((), 0.5 * av**-0.7)
    ds["matter_distance_max"] = ((), 2 * av**-0.6)
    for name, units in (("specific_surface", "mm-1"), ("surface_per_void_volume", "mm-1"),
                        ("matter_distance_mean", "mm"), ("matter_distance_max", "mm")):
        ds[name].attrs.update(units=units, long_name=name.replace("_", " "))
    return ds


def failing_member(params: ISAParams, seed: np.random.SeedSequence, threads=None):
    if params.mu > 0.75:
        raise RuntimeError("deliberate failure for mu > 0.75")
    return standin_member(params, seed, threads)


def recording_member(log_path: str, params: ISAParams, seed: np.random.SeedSequence,
                     threads=None):
    """The stand-in, appending each member's target_pvr and mu to a file as it starts (a file,
    so that it works wherever the scheduler runs the function)."""
    with open(log_path, "a") as fh:
        fh.write(f"{params.target_pvr!r} {params.mu!r}\n")
    return standin_member(params, seed, threads)


def with_anisotropy(ds):
    """Set ``delta_anisotropy`` from ``delta`` as the analysis does (in place; returns ds)."""
    ds["delta_anisotropy"] = (("anisotropy",), delta_anisotropy(ds["delta"].values))
    ds.coords["anisotropy"] = ["x_y", "z_xy"]
    return ds
