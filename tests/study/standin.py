"""A small stand-in member pipeline for testing the study machinery without the generator.

It is deterministic in (params, seed) and builds a real isa-data voxel Dataset whose void
fraction follows target_pvr, plus a few analysed-like quantities computed from the field.
"""

from __future__ import annotations

import numpy as np

from isa_data.params import ISAParams
from isa_data.schema import voxel_dataset


def standin_member(params: ISAParams, seed: np.random.SeedSequence, threads=None):
    rng = np.random.default_rng(seed)
    nz, ny, nx = (min(n, 12) for n in params.grid_shape)
    z = (np.arange(nz) + 1) * params.dz_mm
    y = (np.arange(ny) - (ny - 1) / 2) * params.eps
    x = (np.arange(nx) - (nx - 1) / 2) * params.eps
    mask = np.ones((nz, ny, nx), bool)
    void = rng.random((nz, ny, nx)) < 0.8 * params.target_pvr - 0.05
    ds = voxel_dataset(void, mask, z=z, y=y, x=x, attrs={"isa_params": params.to_json()})
    ds["air_voids"] = ((), void.mean())
    ds["air_voids_profile"] = (("z",), void.mean(axis=(1, 2)))
    ds["percolates"] = ((), bool(void.mean() > 0.3))
    n = int(rng.integers(3, 9))
    ds["void_lambda"] = (("pore",), rng.random(n))
    return ds


def failing_member(params: ISAParams, seed: np.random.SeedSequence, threads=None):
    if params.mu > 0.75:
        raise RuntimeError("deliberate failure for mu > 0.75")
    return standin_member(params, seed, threads)
