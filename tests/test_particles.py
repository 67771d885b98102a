"""The particle table: construction, views, Dataset variables, and old sample files."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from isa_data.generator.particles import Particles

OLD_SAMPLE = Path(__file__).parent / "data" / "sample_v4a2e36e.nc"


def _ellipsoids(n: int = 5) -> Particles:
    rng = np.random.default_rng(1)
    a = rng.uniform(1, 2, n)
    return Particles(x=rng.normal(size=n), y=rng.normal(size=n), z=rng.normal(size=n),
                     a=a, b=a / 2, c=a / 3, angle=rng.uniform(0, np.pi, n),
                     plane=np.arange(n), generation=np.zeros(n))


def test_spheres_are_ellipsoids_with_equal_axes():
    p = Particles.spheres(np.zeros(3), np.ones(3), np.arange(3.0), np.array([1.0, 2.0, 3.0]))
    assert p.is_spherical and len(p) == 3
    np.testing.assert_array_equal(p.r, [1.0, 2.0, 3.0])
    np.testing.assert_array_equal(p.angle, 0.0)
    np.testing.assert_array_equal(p.plane, -1)
    assert p.plane.dtype == np.int32 and p.x.dtype == np.float64
    np.testing.assert_allclose(p.volume(), 4 / 3 * np.pi * np.array([1.0, 8.0, 27.0]))
    np.testing.assert_array_equal(p.centres, np.column_stack([p.x, p.y, p.z]))


def test_ellipsoids_views():
    e = _ellipsoids()
    assert not e.is_spherical
    with pytest.raises(ValueError, match="holds ellipsoids"):
        _ = e.r
    np.testing.assert_array_equal(e.bounding_radius, e.a)
    np.testing.assert_allclose(e.volume(), 4 / 3 * np.pi * e.a * e.b * e.c)
    np.testing.assert_array_equal(e.shifted(2.0).z, e.z + 2.0)
    sub = e.select(e.plane >= 3)
    assert len(sub) == 2 and sub.plane.tolist() == [3, 4]
    both = Particles.concatenate([e, sub])
    assert len(both) == 7 and both.a[5] == e.a[3]
    assert len(Particles.concatenate([])) == 0


def test_rows_must_have_one_value_per_particle():
    with pytest.raises(ValueError, match="b has 1 values but x has 2"):
        Particles(x=[0.0, 1.0], y=[0.0, 0.0], z=[0.0, 0.0], a=[1.0, 1.0], b=[1.0],
                  c=[1.0, 1.0], angle=[0.0, 0.0], plane=[0, 0], generation=[0, 0])


@pytest.mark.parametrize("table", [_ellipsoids(),
                                   Particles.spheres(np.zeros(2), np.zeros(2), np.zeros(2),
                                                     np.ones(2))])
def test_dataset_variables_round_trip_through_a_file(table, tmp_path):
    from isa_data import open_sample, save
    from isa_data.schema import annotate, voxel_dataset

    c = np.arange(3.0)
    ds = voxel_dataset(np.zeros((3, 3, 3), bool), np.ones((3, 3, 3), bool), z=c, y=c, x=c)
    for name, values in table.to_variables().items():
        ds[f"particle_{name}"] = ("particle", values)
    annotate(ds)
    assert ("particle_r" in ds) == table.is_spherical
    assert ("particle_angle" in ds) != table.is_spherical
    back = Particles.from_variables(open_sample(save(ds, tmp_path / "s.nc")).load())
    for name in ("x", "y", "z", "a", "b", "c", "angle", "plane", "generation"):
        np.testing.assert_array_equal(getattr(back, name), getattr(table, name), err_msg=name)


def test_a_file_without_particles_is_refused_clearly():
    with pytest.raises(ValueError, match="has no particle table"):
        Particles.from_variables({"void": np.zeros(1)})
    with pytest.raises(ValueError, match="neither particle_r nor particle_a"):
        Particles.from_variables({"x": np.zeros(1), "y": np.zeros(1), "z": np.zeros(1)})


def test_a_sample_file_of_version_4a2e36e_still_opens_and_analyses():
    """tests/data/sample_v4a2e36e.nc (31 kB) was written by the code before the particle
    table and the parameter views."""
    from isa_data import ISAParams, analyse, open_sample

    ds = open_sample(OLD_SAMPLE).load()
    params = ISAParams.from_json(ds.attrs["isa_params"])  # no 'window': the default
    assert params.window == "complete" and params.shape == "circle"
    parts = Particles.from_variables(ds)
    assert parts.is_spherical and len(parts) == ds.sizes["particle"] == 57
    np.testing.assert_array_equal(parts.r, ds.particle_r.values)
    np.testing.assert_array_equal(np.bincount(parts.plane), ds.plane_circle_count.values)
    out = analyse(ds)
    void, mask = ds.void.values, ds.mask.values
    assert float(out.air_voids) == pytest.approx(void.sum() / mask.sum(), rel=1e-12)
    assert "percolates" in out and "void_volume" in out


def test_a_table_of_spheres_keeps_one_radius_array():
    r = np.array([1.0, 2.0, 3.0])
    p = Particles.spheres(np.zeros(3), np.zeros(3), np.zeros(3), r)
    assert p.a is p.b and p.a is p.c
    q = p.select(np.array([True, False, True]))
    assert q.a is q.c and q.r.tolist() == [1.0, 3.0]
    with pytest.raises(ValueError, match="a mask of 2 values for 3 particles"):
        p.select(np.array([True, False]))
    # Equal values in separate arrays are spheres too (compared, not by identity).
    s = Particles(x=[0.0], y=[0.0], z=[0.0], a=[1.0], b=[1.0], c=[1.0], angle=[0.0],
                  plane=[0], generation=[0])
    assert s.is_spherical and s.a is not s.b
