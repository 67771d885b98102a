"""The memory-saving paths of the analysis give the same results as the plain ones.

* A z-broadcast mask (the generator's and the CT importer's) is read as one plane and
  never materialised; every measure must equal the one on the materialised mask.
* The matter distance runs in bands of columns; any banding must give the same counts
  and maximum (exactly) and the same mean (to rounding: the sum runs in another order).
* Voids are labelled slab by slab and merged across slab boundaries; the result must
  equal labelling the whole field at once (same labels, same table, exactly).
"""

from __future__ import annotations

import importlib
import itertools

import numpy as np
import pytest
import xarray as xr

import isa_data
from isa_data.analysis import (
    distance,
    label_voids,
    lattice_counts,
    matter_distance,
    radial_air_voids,
    void_table,
    voids,
)
from isa_data.schema import voxel_dataset

# The module, not the function isa_data.analysis.voids of the same name.
voids_module = importlib.import_module("isa_data.analysis.voids")


def random_field(seed: int, shape=(11, 17, 23), porosity=0.3):
    rng = np.random.default_rng(seed)
    void = rng.random(shape) < porosity
    region = rng.random(shape[1:]) < 0.85
    region[:, :2] = False
    return void, region


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_broadcast_mask_gives_the_results_of_the_materialised_mask(seed):
    void, region = random_field(seed)
    prism = np.broadcast_to(region, void.shape)
    full = np.ascontiguousarray(prism)
    sp = (0.4, 0.3, 0.2)
    for connectivity in (6, 18, 26):
        a = lattice_counts(void, prism, connectivity=connectivity, threads=2)
        b = lattice_counts(void, full, connectivity=connectivity, threads=2)
        for x, y in zip(a, b, strict=True):
            np.testing.assert_array_equal(x, y)
    a, b = radial_air_voids(void, prism, sp, bin_width=0.5), radial_air_voids(void, full, sp,
                                                                              bin_width=0.5)
    assert a.centre == b.centre
    np.testing.assert_array_equal(a.void_points, b.void_points)
    np.testing.assert_array_equal(a.sample_points, b.sample_points)
    a, b = voids(void, prism, sp, threads=2), voids(void, full, sp, threads=2)
    for x, y in zip(a, b, strict=True):
        np.testing.assert_array_equal(x, y)
    a, b = matter_distance(void, prism, sp, threads=2), matter_distance(void, full, sp, threads=2)
    for x, y in zip(a, b, strict=True):
        np.testing.assert_array_equal(x, y)
    c = np.arange(void.shape[0]) * 0.4
    y, x = np.arange(void.shape[1]) * 0.3, np.arange(void.shape[2]) * 0.2
    ds_prism = voxel_dataset(void & prism, prism, z=c, y=y, x=x)
    ds_full = voxel_dataset(void & full, full, z=c, y=y, x=x)
    out_prism, out_full = isa_data.analyse(ds_prism), isa_data.analyse(ds_full)
    assert out_prism["mask"].values.strides[0] == 0  # still a view: nothing materialised
    xr.testing.assert_identical(out_prism.drop_vars("mask"), out_full.drop_vars("mask"))


@pytest.mark.parametrize("bands", [1, 2, 3, 50])
def test_matter_distance_does_not_depend_on_the_bands(monkeypatch, bands):
    rng = np.random.default_rng(bands)
    void = rng.random((19, 21, 150)) < 0.02
    mask = rng.random(void.shape) < 0.97
    sp = (0.3, 0.5, 0.2)
    ref = matter_distance(void, mask, sp, threads=3)
    assert len(distance._bands(*void.shape)) == 1  # a small field: one band
    monkeypatch.setattr(distance, "_BAND_BYTES", 1)
    monkeypatch.setattr(distance, "_X_BANDS", bands)
    edges = distance._bands(*void.shape)
    assert (len(edges) > 1) == (bands > 1)
    assert edges[0][0] == 0 and edges[-1][1] == 150
    assert all(a[1] == b[0] and (a[1] - a[0]) % distance._BLOCK == 0
               for a, b in itertools.pairwise(edges))
    got = matter_distance(void, mask, sp, threads=1)
    np.testing.assert_array_equal(got.counts, ref.counts)
    assert got.max == ref.max
    assert got.mean == pytest.approx(ref.mean, rel=1e-13)


def whole_field_voids(void, mask, sp, min_voxels=1):
    labels, n = label_voids(void, mask)
    return void_table(labels, n, mask, sp, min_voxels=min_voxels, threads=1)


def assert_same_voids(a, b):
    for name, x, y in zip(a._fields, a, b, strict=True):
        np.testing.assert_array_equal(x, y, err_msg=name)


@pytest.mark.parametrize("seed", range(6))
@pytest.mark.parametrize("slab", [1, 2, 3, 7])
def test_voids_by_slabs_equal_the_whole_field_labelling(monkeypatch, seed, slab):
    rng = np.random.default_rng(seed)
    shape = (int(rng.integers(2, 16)), int(rng.integers(2, 14)), int(rng.integers(2, 14)))
    porosity = (0.2, 0.3, 0.45)[seed % 3]  # below, near and above 6-connected percolation
    void = rng.random(shape) < porosity
    if seed % 2:
        mask = np.broadcast_to(rng.random(shape[1:]) < 0.9, shape)
    else:
        mask = rng.random(shape) < 0.9  # void outside the mask is ignored, not labelled
        mask[0] = False  # the bottom of the sample is plane 1
    sp = (0.5, 0.3, 0.2)
    ref = whole_field_voids(void, mask, sp)
    monkeypatch.setattr(voids_module, "_slab_planes", lambda *_: slab)
    got = voids(void, mask, sp, threads=2)
    assert_same_voids(got, ref)
    assert_same_voids(voids(void, mask, sp, min_voxels=3),
                      whole_field_voids(void, mask, sp, min_voxels=3))


def test_a_void_that_winds_through_slabs_is_one_void_with_its_first_label(monkeypatch):
    # A U: two columns joined at the top; and a comb whose teeth meet in the lowest plane.
    void = np.zeros((9, 6, 9), bool)
    void[1:, 1, 1] = void[1:, 1, 4] = True
    void[8, 1, 1:5] = True
    void[0, 4, :] = True
    void[:, 4, 0:9:2] = True
    void[3, 2, 7] = True  # a lone pore whose first point comes between the two
    mask = np.ones_like(void)
    ref = whole_field_voids(void, mask, (1, 1, 1))
    assert ref.count == 3 and ref.percolates
    for slab in (1, 2, 4):
        monkeypatch.setattr(voids_module, "_slab_planes", lambda *_, k=slab: k)
        assert_same_voids(voids(void, mask, (1, 1, 1)), ref)
