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


# ---------------------------------------------------------------------- sampled window
@pytest.fixture(scope="module")
def windows():
    p = ISAParams(diameter=20, height=6, eps=0.4)
    return p, generate(p, seed=5, threads=2), generate(p.replace(window="stack"), seed=5,
                                                       threads=2)


def test_default_window_is_the_complete_one(windows):
    p, complete, _ = windows
    assert p.window == "complete"
    assert complete.attrs["sampled_window"] == (
        "[r_max, r_max + height] of the stack; z from its bottom")
    assert complete.sizes["z"] == p.grid_shape[0]


def test_stack_window_holds_the_whole_stack_and_the_complete_window(windows):
    p, complete, stack = windows
    assert stack.attrs["sampled_window"].startswith(
        "stack: [lowest particle bottom, highest particle top]")
    bottom = stack.particle_z.values - stack.particle_r.values
    top = stack.particle_z.values + stack.particle_r.values
    assert abs(bottom.min()) < 1e-12  # z from the lowest particle bottom
    z = stack.z.values
    assert 0.0 <= z[0] < p.dz_mm and top.max() - p.dz_mm < z[-1] <= top.max()
    np.testing.assert_allclose(np.diff(z), p.dz_mm, rtol=1e-9)
    # The same planes, the same particles, only shifted to the other origin.
    shift = stack.plane_height.values[0] - complete.plane_height.values[0]
    np.testing.assert_allclose(stack.plane_height.values, complete.plane_height.values + shift,
                               atol=1e-12)
    np.testing.assert_array_equal(stack.particle_r.values, complete.particle_r.values)
    # The complete window's slices are slices of the stack window.
    k = np.searchsorted(z, complete.z.values + shift - 1e-9)
    np.testing.assert_allclose(z[k], complete.z.values + shift, atol=1e-9)
    differ = np.count_nonzero(stack.void.values[k] != complete.void.values)
    assert differ <= 1e-4 * complete.void.size  # at most rounding on particle surfaces


def test_stack_window_shows_the_bathtub(windows):
    _, complete, stack = windows
    prof, z = stack.air_voids_profile.values, stack.z.values
    r_max = float(stack.plane_h_max.max())
    # The floating layers: within half the largest vertical semi-axis of either end.
    ends = np.concatenate([prof[z < r_max / 2], prof[z > z[-1] - r_max / 2]])
    shift = stack.plane_height.values[0] - complete.plane_height.values[0]
    middle = prof[(z > shift) & (z < shift + complete.z.values[-1])]
    assert ends.min() > middle.max()
    assert prof[0] > 0.9 and prof[-1] > 0.9  # the tips of the outermost particles
    # The default window measures the complete material only.
    assert float(complete.air_voids) < float(stack.air_voids)


def test_stack_window_needs_planes():
    with pytest.raises(ValueError, match="window = 'stack'"):
        ISAParams(packing="direct3d", window="stack")
    with pytest.raises(ValueError, match="window = 'box'"):
        ISAParams(window="box")


# ---------------------------------------------------------------------- packers
def test_ellipsoid_planes_are_sampled_as_ellipsoids(monkeypatch):
    """With a stand-in ellipse packer, generate writes the ellipsoid table and samples it."""
    import reference

    from isa_data.generator import stacking
    from isa_data.generator.packing import PlaneArrays
    from isa_data.generator.particles import Particles

    def fake(params, rng, *, warn=True):
        n = 12
        a = rng.uniform(1.0, 2.0, n)
        return PlaneArrays(x=rng.uniform(-4, 4, n), y=rng.uniform(-4, 4, n), a=a, b=a / 2,
                           angle=rng.uniform(0, np.pi, n), c=a / 2,
                           generation=np.zeros(n, np.int32), pvr=0.5, n_generations=1,
                           reached_target=True)

    monkeypatch.setattr(stacking, "plane_packer", lambda p: fake)
    p = ISAParams(diameter=10, height=3, eps=0.5, shape="ellipse", aspect_ratio=2)
    ds = generate(p, seed=1, threads=2)
    assert {"particle_a", "particle_b", "particle_c", "particle_angle"} <= set(ds)
    assert "particle_r" not in ds
    parts = Particles.from_variables(ds)
    matter = reference.sample_ellipsoids(ds.z.values, ds.y.values, ds.x.values, parts)
    np.testing.assert_array_equal(ds.void.values, ~matter & ds.mask.values)
    assert ds.plane_h_max.attrs["long_name"] == "largest vertical semi-axis in the plane"
    assert ds.particle_angle.attrs["units"] == "rad"


def test_missing_packers_are_refused_clearly():
    import importlib.util

    if importlib.util.find_spec("isa_data.generator.ellipses") is None:
        with pytest.raises(ValueError, match="needs the ellipse packer"):
            generate(ISAParams(diameter=10, height=3, shape="ellipse", aspect_ratio=2))
    if importlib.util.find_spec("isa_data.generator.direct3d") is None:
        with pytest.raises(ValueError, match="needs the direct 3D packer"):
            generate(ISAParams(diameter=10, height=3, packing="direct3d"))


def test_direct3d_table_is_sampled_without_plane_records(monkeypatch):
    """generate() takes the table of a packer without planes (a stand-in direct3d)."""
    import importlib.machinery
    import sys
    import types

    from isa_data.generator.particles import Particles
    from isa_data.generator.sampling import sample_particles

    calls = []

    def pack_direct3d(params, seed, *, threads=1, progress=None, force=False):
        calls.append((seed, threads, force))
        rng = np.random.default_rng(seed)
        n = 40
        return Particles.spheres(rng.uniform(-5, 5, n), rng.uniform(-5, 5, n),
                                 rng.uniform(-1, 5, n), rng.uniform(0.5, 1.5, n))

    name = "isa_data.generator.direct3d"
    mod = types.ModuleType(name)
    mod.__spec__ = importlib.machinery.ModuleSpec(name, None)
    mod.pack_direct3d = pack_direct3d
    checked = []
    mod.check_work_3d = lambda params, *, force=False: checked.append(force)
    monkeypatch.setitem(sys.modules, name, mod)
    p = ISAParams(diameter=10, height=4, eps=0.5, packing="direct3d")
    ds = generate(p, seed=3, threads=2)
    assert calls == [(3, 2, False)] and checked == [False]  # the packer's work checked first
    assert not any(v.startswith("plane_") for v in ds.variables)
    assert ds.sizes["particle"] == 40
    parts = Particles.from_variables(ds)
    matter = sample_particles(ds.z.values, ds.y.values, ds.x.values, parts, threads=1)
    np.testing.assert_array_equal(ds.void.values, ~matter & ds.mask.values)
    assert ds.attrs["sampled_window"] == "[0, height] of the packed volume; z from its bottom"


# ---------------------------------------------------------------------- old files
def test_the_same_seed_gives_the_sample_of_version_4a2e36e():
    """tests/data/sample_v4a2e36e.nc was written by the code before the particle table;
    the same parameters and seed give the same voxels, particles and planes today."""
    from pathlib import Path

    from isa_data import open_sample

    old = open_sample(Path(__file__).parent / "data" / "sample_v4a2e36e.nc").load()
    params = ISAParams.from_json(old.attrs["isa_params"])
    new = generate(params, seed=int(old.attrs["seed"]), threads=2)
    assert set(old.variables) == set(new.variables)
    for name in old.variables:
        np.testing.assert_array_equal(new[name].values, old[name].values, err_msg=name)
    # The provenance names the version that wrote each (0.1.0 then); the rest is equal.
    from isa_data import __version__

    assert new.attrs["isa_data_version"] == __version__
    assert new.attrs["history"] == f"isa-data {__version__}: isa_data.generate"
    for key in set(old.attrs) - {"isa_params", "isa_data_version", "history"}:
        assert new.attrs[key] == old.attrs[key], key
