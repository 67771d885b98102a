"""Air void content, its vertical and radial profiles, and the matter distance."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.ndimage as ndi
from analysis_reference import matter_distance_bruteforce
from hypothesis import given, settings
from hypothesis import strategies as st

from isa_data.analysis import (
    air_voids,
    air_voids_profile,
    mask_centroid,
    matter_distance,
    radial_air_voids,
)


def disc_mask(nz, n):
    y, x = np.ogrid[:n, :n]
    c = (n - 1) / 2
    return np.broadcast_to((y - c) ** 2 + (x - c) ** 2 <= c**2, (nz, n, n)).copy()


def test_air_voids_and_profile_count_only_sample_points():
    rng = np.random.default_rng(0)
    void = rng.random((6, 9, 9)) < 0.3
    mask = disc_mask(6, 9)
    mask[5] = False  # an empty plane: profile undefined there
    assert air_voids(void, mask) == pytest.approx((void & mask).sum() / mask.sum())
    p = air_voids_profile(void, mask)
    np.testing.assert_allclose(p[:5], (void & mask).sum(axis=(1, 2))[:5] / mask[0].sum())
    assert np.isnan(p[5])


def test_radial_profile_of_a_void_annulus():
    n = 41
    mask = disc_mask(3, n)
    y, x = np.ogrid[:n, :n]
    r = np.hypot(y - 20, x - 20) * 0.5  # mm at dy = dx = 0.5
    void = np.broadcast_to((r >= 4) & (r < 6), mask.shape) & mask
    p = radial_air_voids(void, mask, (1.0, 0.5, 0.5), bin_width=2.0)
    assert p.centre == (20.0, 20.0)
    np.testing.assert_allclose(p.radius[:5], [1, 3, 5, 7, 9])
    np.testing.assert_allclose(p.mean[:5], [0, 0, 1, 0, 0])
    np.testing.assert_allclose(p.per_plane, np.broadcast_to(p.mean, p.per_plane.shape))


def test_radial_profile_equals_a_brute_force_count():
    rng = np.random.default_rng(3)
    void = rng.random((4, 15, 17)) < 0.4
    mask = rng.random((4, 15, 17)) < 0.9
    sp = (1.0, 0.4, 0.3)
    p = radial_air_voids(void, mask, sp, bin_width=0.7)
    cy, cx = np.argwhere(mask)[:, 1:].mean(axis=0)
    assert p.centre == pytest.approx((cy, cx))
    yy, xx = np.meshgrid(np.arange(15), np.arange(17), indexing="ij")
    b = np.floor(np.hypot((yy - cy) * 0.4, (xx - cx) * 0.3) / 0.7).astype(int)
    for z in range(4):
        for k in range(len(p.radius)):
            sel = mask[z] & (b == k)
            if sel.sum():
                assert p.per_plane[z, k] == pytest.approx((void[z] & sel).sum() / sel.sum())
            else:
                assert np.isnan(p.per_plane[z, k])


def test_rotation_about_z_keeps_the_radial_profile():
    rng = np.random.default_rng(4)
    void = rng.random((5, 21, 21)) < 0.3
    mask = disc_mask(5, 21)
    a = radial_air_voids(void, mask, bin_width=1.5)
    b = radial_air_voids(np.rot90(void, axes=(1, 2)), np.rot90(mask, axes=(1, 2)), bin_width=1.5)
    np.testing.assert_allclose(a.per_plane, b.per_plane)


def test_centroid_of_an_offset_disc():
    mask = np.zeros((2, 30, 30), bool)
    mask[:, 5:16, 10:21] = disc_mask(1, 11)[0]
    assert mask_centroid(mask) == pytest.approx((10.0, 15.0))
    with pytest.raises(ValueError, match="no sample points"):
        mask_centroid(np.zeros((2, 3, 3), bool))


def test_bad_bin_width_is_refused():
    m = np.ones((2, 3, 3), bool)
    with pytest.raises(ValueError, match="bin_width"):
        radial_air_voids(m, m, bin_width=0)
    with pytest.raises(ValueError, match="spacing"):
        radial_air_voids(m, m, (1.0, -1.0, 1.0))


def test_matter_distance_to_a_void_plane_is_the_height():
    void = np.zeros((8, 5, 6), bool)
    void[0] = True
    d = matter_distance(void, np.ones_like(void), (0.25, 1.0, 1.0), bin_width=0.25)
    heights = np.arange(1, 8) * 0.25
    assert d.mean == pytest.approx(heights.mean()) and d.max == pytest.approx(1.75)
    np.testing.assert_allclose(d.histogram[1:8], 1 / 7)
    assert d.histogram.sum() == pytest.approx(1.0)


@settings(max_examples=25, deadline=None)
@given(st.integers(0, 2**31 - 1), st.sampled_from([(1, 1, 1), (0.5, 0.3, 0.4), (2, 1, 1)]))
def test_matter_distance_equals_brute_force(seed, spacing):
    rng = np.random.default_rng(seed)
    shape = tuple(rng.integers(2, 8, 3))
    void = rng.random(shape) < 0.2
    mask = rng.random(shape) < 0.8
    if not (void & mask).any() or not (mask & ~void).any():
        return
    ref = matter_distance_bruteforce(void, mask, spacing)
    d = matter_distance(void, mask, spacing)
    assert d.mean == pytest.approx(ref.mean(), rel=1e-5)
    assert d.max == pytest.approx(ref.max(), rel=1e-5)
    assert d.counts.sum() == ref.size


def test_matter_distance_agrees_with_scipy_on_an_anisotropic_grid():
    rng = np.random.default_rng(7)
    void = ndi.gaussian_filter(rng.random((20, 30, 25)), 2) > 0.53
    mask = np.ones_like(void)
    sp = (0.7, 0.4, 0.5)
    ref = ndi.distance_transform_edt(~void, sampling=sp)[~void]
    d = matter_distance(void, mask, sp, threads=2)
    assert d.mean == pytest.approx(ref.mean(), rel=1e-5)
    assert d.max == pytest.approx(ref.max(), rel=1e-5)


def test_matter_distance_without_void_is_nan():
    m = np.ones((3, 3, 3), bool)
    assert np.isnan(matter_distance(np.zeros_like(m), m).mean)
