"""generate(): the labelled sample Dataset, reproducibility, consistency of its parts."""

from __future__ import annotations

import json

import numpy as np
import pytest

import isa_data
from isa_data import ISAParams, generate
from isa_data.schema import SCHEMA_VERSION


@pytest.fixture(scope="module")
def sample(small_params):
    return generate(small_params, seed=7)


def test_schema(sample, small_params):
    ds = sample
    assert ds.void.dims == ds.mask.dims == ("z", "y", "x")
    assert ds.void.dtype == bool and ds.mask.dtype == bool
    assert (ds.sizes["z"], ds.sizes["y"], ds.sizes["x"]) == small_params.grid_shape
    for name in ("z", "y", "x"):
        assert ds[name].attrs["units"] == "mm"
    for name in ("particle_x", "particle_y", "particle_z", "particle_r"):
        assert ds[name].dims == ("particle",) and ds[name].attrs["units"] == "mm"
    for name in ("particle_plane", "particle_generation"):
        assert ds[name].dtype.kind == "i"
    for name in ("plane_height", "plane_h_max", "plane_pvr", "plane_circle_count"):
        assert ds[name].dims == ("plane",)
    assert ds.air_voids.dims == () and ds.air_voids_profile.dims == ("z",)
    for name in ds.data_vars:
        assert "units" in ds[name].attrs and "long_name" in ds[name].attrs, name
    assert ISAParams.from_json(ds.attrs["isa_params"]) == small_params
    assert ds.attrs["seed"] == 7
    assert ds.attrs["isa_schema_version"] == SCHEMA_VERSION
    assert ds.attrs["isa_data_version"] == isa_data.__version__
    assert "isa-data" in ds.attrs["history"]


def test_same_seed_bit_identical_any_threads(small_params):
    a = generate(small_params, seed=3, threads=1)
    b = generate(small_params, seed=3, threads=2)
    assert a.identical(b)
    c = generate(small_params, seed=4, threads=2)
    assert not np.array_equal(a.void.values, c.void.values)


def test_seed_sequence_is_recorded(small_params):
    seq = np.random.SeedSequence(12, spawn_key=(1, 2))
    ds = generate(small_params, seed=seq)
    assert ds.attrs["seed_entropy"] == "12"
    assert json.loads(ds.attrs["seed_spawn_key"]) == [1, 2]
    assert "seed" not in ds.attrs
    again = generate(small_params, seed=np.random.SeedSequence(12, spawn_key=(1, 2)))
    assert ds.identical(again)


def test_air_voids_agree_with_the_field(sample):
    void, mask = sample.void.values, sample.mask.values
    assert not np.any(void & ~mask)
    assert float(sample.air_voids) == pytest.approx(void.sum() / mask.sum(), rel=1e-12)
    prof = void.sum(axis=(1, 2)) / mask.sum(axis=(1, 2))
    np.testing.assert_allclose(sample.air_voids_profile.values, prof, rtol=1e-12)
    assert 0.0 < float(sample.air_voids) < 0.6


def test_field_is_the_union_of_the_particles(sample):
    """Every matter point lies in a particle of the table; every void point in none."""
    ds = sample
    px, py, pz, pr = (ds[f"particle_{c}"].values for c in "xyzr")
    rng = np.random.default_rng(0)
    zi, yi, xi = np.nonzero(ds.mask.values)
    pick = rng.choice(zi.size, 400, replace=False)
    for k in pick:
        x, y, z = ds.x.values[xi[k]], ds.y.values[yi[k]], ds.z.values[zi[k]]
        inside = np.any((px - x) ** 2 + (py - y) ** 2 + (pz - z) ** 2 <= pr**2)
        assert inside != bool(ds.void.values[zi[k], yi[k], xi[k]])


def test_plane_records(sample, small_params):
    ds = sample
    counts = np.bincount(ds.particle_plane.values, minlength=ds.sizes["plane"])
    np.testing.assert_array_equal(counts, ds.plane_circle_count.values)
    np.testing.assert_allclose(ds.plane_pvr.values, small_params.target_pvr, atol=1e-3)
    assert ds.plane_height.values[0] < 0 < ds.plane_height.values[-1] - small_params.height


def test_mu_moves_the_void_content():
    """More overlap packs more spheres per height: fewer air voids."""
    base = ISAParams(diameter=16, height=6, eps=0.4)
    low = float(generate(base.replace(mu=0.2), seed=1).air_voids)
    high = float(generate(base.replace(mu=0.9), seed=1).air_voids)
    assert high < low


def test_refuses_grids_beyond_memory(monkeypatch):
    import isa_data.params as params_module

    monkeypatch.setattr(params_module, "_available_memory", lambda: 1000)
    with pytest.raises(ValueError, match="GiB, but only"):
        generate(ISAParams(diameter=16, height=6), seed=0)


def test_rejects_non_params():
    with pytest.raises(ValueError, match="params must be an ISAParams"):
        generate({"diameter": 3}, seed=0)  # type: ignore[arg-type]
