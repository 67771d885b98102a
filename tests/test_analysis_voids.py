"""Void labelling, per-void table, percolation and the Weibull fit."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.ndimage as ndi
from analysis_reference import labels_bruteforce
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays
from scipy import stats

from isa_data.analysis import fit_weibull, label_voids, void_table, voids


def same_partition(a: np.ndarray, b: np.ndarray) -> bool:
    """Two label fields define the same components (labels equal up to permutation)."""
    if not np.array_equal(a > 0, b > 0):
        return False
    pairs = np.unique(np.stack([a[a > 0], b[b > 0]]), axis=1)
    return len(np.unique(pairs[0])) == pairs.shape[1] == len(np.unique(pairs[1]))


@settings(max_examples=40, deadline=None)
@given(arrays(bool, st.tuples(st.integers(1, 7), st.integers(1, 7), st.integers(1, 7))))
def test_labels_equal_a_flood_fill_up_to_permutation(void):
    labels, n = label_voids(void, np.ones_like(void))
    ref = labels_bruteforce(void)
    assert n == ref.max()
    assert same_partition(labels, ref)


@pytest.mark.parametrize("seed", [0, 1])
def test_table_equals_a_slow_reference_on_random_fields(seed):
    rng = np.random.default_rng(seed)
    void = rng.random((12, 13, 14)) < 0.35
    mask = np.ones_like(void)
    mask[:, :2] = False  # the side of the sample is at y = 2
    sp = (0.5, 0.3, 0.2)
    v = voids(void, mask, sp, threads=3)
    ref, n = ndi.label(void & mask)  # default structure: 6-connectivity
    assert v.total_count == n == v.count
    sizes = np.bincount(ref.ravel())[1:]
    np.testing.assert_array_equal(np.sort(v.voxels), np.sort(sizes))
    np.testing.assert_allclose(v.volume.sum(), (void & mask).sum() * 0.5 * 0.3 * 0.2)
    assert v.lam.max() == 1.0
    labels, _ = label_voids(void, mask)
    for i, lab in enumerate(v.label):
        pts = np.argwhere(labels == lab)
        span = (pts.max(axis=0) - pts.min(axis=0) + 1) * np.array(sp)
        np.testing.assert_allclose(v.extent[i], span[::-1])  # x, y, z
        assert v.touches_bottom[i] == (pts[:, 0].min() == 0)
        assert v.touches_top[i] == (pts[:, 0].max() == 11)
        side = (pts[:, 1] == 2) | (pts[:, 1] == 12) | (pts[:, 2] == 0) | (pts[:, 2] == 13)
        assert v.touches_side[i] == side.any()


def test_one_spherical_void_volume_and_lambda():
    z, y, x = np.ogrid[-12:13, -12:13, -12:13]
    void = z**2 + y**2 + x**2 <= 100
    v = voids(void, np.ones_like(void), (0.5, 0.5, 0.5))
    assert v.count == 1 and v.voxels[0] == void.sum()
    assert v.volume[0] == pytest.approx(4 / 3 * np.pi * 5.0**3, rel=0.02)
    np.testing.assert_allclose(v.extent[0], [10.5, 10.5, 10.5])
    assert not (v.touches_top[0] or v.touches_bottom[0] or v.touches_side[0])
    assert not v.percolates and v.effective_air_voids == 0


def test_corner_and_edge_contacts_do_not_connect():
    void = np.zeros((3, 3, 3), bool)
    void[0, 0, 0] = void[1, 1, 1] = void[2, 2, 1] = True
    assert label_voids(void, np.ones_like(void))[1] == 3


def test_vertical_channel_percolates_and_defines_effective_voids():
    void = np.zeros((10, 8, 8), bool)
    void[:, 2, 2] = True  # channel through the sample
    void[4, 5:7, 5:7] = True  # a closed pore
    void[0, 6, 0] = True  # a pore at the bottom, on the side
    mask = np.ones_like(void)
    v = voids(void, mask)
    assert v.percolates
    assert v.effective_air_voids == pytest.approx(10 / void.size)
    np.testing.assert_allclose(v.effective_profile, 1 / 64)
    assert v.touches_top.tolist() == [True, False, False]
    assert v.touches_bottom.tolist() == [True, True, False]
    assert v.touches_side.tolist() == [False, True, False]


def test_top_and_bottom_are_the_planes_of_the_mask_not_of_the_field():
    void = np.zeros((10, 5, 5), bool)
    void[2:8, 2, 2] = True
    mask = np.zeros_like(void)
    mask[2:8] = True  # a CT stack with empty slices around the core
    assert voids(void, mask).percolates


def test_void_outside_the_mask_is_ignored():
    void = np.ones((4, 4, 4), bool)
    mask = np.zeros_like(void)
    mask[1:3, 1:3, 1:3] = True
    v = voids(void, mask)
    assert v.count == 1 and v.voxels[0] == 8 and v.touches_side[0]


def test_min_voxels_drops_small_voids_but_not_from_percolation():
    void = np.zeros((6, 8, 8), bool)
    void[:, 1, 1] = True  # 6 points, percolating
    void[2, 4, 4] = True  # 1 point
    void[2, 6, 5:7] = True  # 2 points
    all_ = voids(void, np.ones_like(void))
    big = voids(void, np.ones_like(void), min_voxels=2)
    assert all_.count == 3 and big.count == 2 and big.total_count == 3
    assert sorted(big.voxels.tolist()) == [2, 6]
    assert big.percolates
    with pytest.raises(ValueError, match="min_voxels"):
        voids(void, np.ones_like(void), min_voxels=0)


def test_flipping_z_swaps_top_and_bottom_and_keeps_sizes():
    rng = np.random.default_rng(5)
    void = rng.random((10, 10, 10)) < 0.3
    mask = np.ones_like(void)
    a = voids(void, mask)
    b = voids(void[::-1], mask[::-1])
    assert sorted(a.voxels) == sorted(b.voxels)
    assert a.touches_top.sum() == b.touches_bottom.sum()
    assert a.effective_air_voids == b.effective_air_voids


def test_void_table_refuses_a_label_field_of_the_wrong_kind():
    mask = np.ones((3, 3, 3), bool)
    with pytest.raises(ValueError, match="unsigned"):
        void_table(np.zeros((3, 3, 3), np.int32), 0, mask)


@pytest.mark.parametrize(("beta", "theta"), [(0.6, 0.02), (1.0, 0.1), (2.5, 0.5)])
def test_weibull_fit_recovers_known_parameters(beta, theta):
    x = stats.weibull_min.rvs(beta, scale=theta, size=4000, random_state=np.random.default_rng(1))
    f = fit_weibull(x)
    assert f.beta == pytest.approx(beta, rel=0.05)
    assert f.theta == pytest.approx(theta, rel=0.05)
    assert f.ks_pvalue > 0.05  # the right law is accepted
    # the same estimate as scipy's MLE with the location fixed at 0
    b, _, t = stats.weibull_min.fit(x, floc=0)
    assert f.beta == pytest.approx(b, rel=1e-3) and f.theta == pytest.approx(t, rel=1e-3)


def test_weibull_ks_rejects_a_wrong_law():
    x = np.random.default_rng(2).uniform(0.5, 1.0, 3000)
    assert fit_weibull(x).ks_pvalue < 0.05


def test_weibull_degenerate_input_gives_nan():
    assert np.isnan(fit_weibull([1.0]).beta)
    assert np.isnan(fit_weibull([0.5, 0.5, 0.5]).theta)
    with pytest.raises(ValueError, match="positive"):
        fit_weibull([0.0, 1.0])


# ------------------------------------------------ one labelling, one "percolates"
def _ct_like(seed: int) -> tuple[np.ndarray, np.ndarray]:
    """A random field whose mask leaves the first and last planes empty (a CT ROI)."""
    rng = np.random.default_rng(seed)
    void = rng.random((10, 9, 11)) < 0.45
    mask = np.ones_like(void)
    mask[0] = mask[-1] = False
    mask[:, :, :2] = False
    return void, mask


@pytest.mark.parametrize("seed", range(3))
def test_percolating_is_what_the_void_table_calls_percolates(seed):
    from isa_data.analysis.voids import end_planes, percolating

    void, mask = _ct_like(seed)
    assert end_planes(mask, 10) == (1, 8)
    labels, _ = label_voids(void, mask)
    perc = percolating(labels, mask)
    for threads in (1, 3):
        v = voids(void, mask, threads=threads)
        np.testing.assert_array_equal(v.label[v.touches_top & v.touches_bottom], perc)
        assert v.percolates == bool(perc.size)
    # Independently: the components (flood fill) with a point in plane 1 and in plane 8.
    ref = labels_bruteforce(void & mask)
    want = {int(a) for a in np.unique(ref[1]) if a and a in set(np.unique(ref[8]).tolist())}
    assert len(want) == perc.size
    assert {int(labels[ref == w].max()) for w in want} == set(perc.tolist())


def test_end_planes_of_an_empty_mask_and_a_one_plane_mask():
    from isa_data.analysis.voids import end_planes, percolating

    assert end_planes(np.zeros((4, 2, 2), bool), 4) == (-1, -1)
    assert end_planes(np.ones((1, 2, 2), bool), 5) == (0, 4)
    assert percolating(np.ones((4, 2, 2), np.uint32), np.zeros((4, 2, 2), bool)).size == 0


@pytest.mark.parametrize("seed", range(2))
def test_the_mesh_uses_the_same_labels_and_percolation(seed):
    from isa_data.mesh import keep_voids, void_labels
    from isa_data.schema import voxel_dataset

    void, mask = _ct_like(seed)
    labels, n = label_voids(void, mask)
    mlabels, mn = void_labels(void & mask)
    assert mn == n and mlabels.dtype == np.int32
    np.testing.assert_array_equal(mlabels, labels)
    c = [np.arange(s, dtype=float) for s in void.shape]
    ds = voxel_dataset(void & mask, mask, z=c[0], y=c[1], x=c[2])
    v = voids(void, mask)
    kept = np.isin(labels, v.label[v.touches_top & v.touches_bottom])
    np.testing.assert_array_equal(keep_voids(ds, "percolating").void.values, kept)
