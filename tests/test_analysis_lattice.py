"""Coordination numbers, directional connections and the lattice pass behind them."""

from __future__ import annotations

import numpy as np
import pytest
from analysis_reference import cn_counts, far, pair_counts
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from isa_data.analysis import (
    coordination,
    delta_anisotropy,
    directional_connections,
    lattice_counts,
)
from isa_data.analysis.lattice import (
    AXIS_INDEX,
    FAR_DIRECTIONS,
    FORWARD_DIRECTIONS,
    neighbour_offsets,
)


def random_field(shape, fraction, seed):
    rng = np.random.default_rng(seed)
    void = rng.random(shape) < fraction
    mask = rng.random(shape) < 0.85
    return void, mask


@pytest.mark.parametrize("connectivity", [6, 18, 26])
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_counts_equal_the_slow_reference_on_random_fields(connectivity, seed):
    void, mask = random_field((9, 11, 13), 0.4, seed)
    c = lattice_counts(void, mask, connectivity=connectivity, threads=3)
    np.testing.assert_array_equal(c.cn_counts, cn_counts(void, mask, connectivity))
    pairs, diffs = pair_counts(void, mask)
    np.testing.assert_array_equal(c.pairs, pairs)
    np.testing.assert_array_equal(c.interfaces, diffs)
    np.testing.assert_array_equal(c.far_interfaces, pair_counts(void, mask, far())[1])
    np.testing.assert_array_equal(c.void_per_z, (void & mask).sum(axis=(1, 2)))
    np.testing.assert_array_equal(c.mask_per_z, mask.sum(axis=(1, 2)))


@settings(max_examples=40, deadline=None)
@given(
    arrays(bool, st.tuples(st.integers(1, 6), st.integers(1, 6), st.integers(1, 6))),
    st.integers(1, 4),
)
def test_counts_match_reference_for_any_shape_and_thread_count(void, threads):
    mask = np.ones_like(void)
    mask[..., ::3] = False
    c = lattice_counts(void, mask, threads=threads)
    np.testing.assert_array_equal(c.cn_counts, cn_counts(void, mask, 26))
    pairs, diffs = pair_counts(void, mask)
    np.testing.assert_array_equal(c.pairs, pairs)
    np.testing.assert_array_equal(c.interfaces, diffs)
    np.testing.assert_array_equal(c.far_interfaces, pair_counts(void, mask, far())[1])
    # Every pair adds one to the coordination number of both its points.
    assert (np.arange(27) * c.cn_counts).sum() == 2 * c.pairs.sum()


def test_results_do_not_depend_on_thread_count():
    void, mask = random_field((17, 12, 10), 0.5, 7)
    one = lattice_counts(void, mask, threads=1)
    for threads in (2, 5, 17, 40):
        other = lattice_counts(void, mask, threads=threads)
        for a, b in zip(one[:6], other[:6], strict=True):
            np.testing.assert_array_equal(a, b)


def test_isolated_voxels_have_cn_zero_and_no_delta():
    void = np.zeros((9, 9, 9), bool)
    void[::2, ::2, ::2] = True
    mask = np.ones_like(void)
    c = coordination(void, mask)
    assert c.histogram[0] == 1.0 and c.mean == 0.0
    np.testing.assert_array_equal(directional_connections(void, mask), [0, 0, 0])


def test_lattice_of_cubic_pores_has_known_cn_and_delta():
    # 2x2x2 pores on a lattice of pitch 4: every point has 7 void neighbours (26-conn),
    # 3 (6-conn: one along each axis) and 6 (18-conn: 3 faces + 3 edges), and each pore
    # has 4 pairs per axis for 8 points: delta = 0.5 on every axis.
    void = np.zeros((16, 16, 16), bool)
    for z in range(0, 16, 4):
        for y in range(0, 16, 4):
            for x in range(0, 16, 4):
                void[z + 1 : z + 3, y + 1 : y + 3, x + 1 : x + 3] = True
    mask = np.ones_like(void)
    for conn, cn in ((26, 7), (18, 6), (6, 3)):
        c = coordination(void, mask, connectivity=conn)
        assert c.histogram[cn] == 1.0 and c.mean == cn
    np.testing.assert_allclose(directional_connections(void, mask), [0.5, 0.5, 0.5])
    np.testing.assert_allclose(delta_anisotropy([0.5, 0.5, 0.5]), [0, 0])


def test_lattice_of_rods_along_x_connects_only_along_x():
    # Rods of length 6 along x: 5 pairs per 6 points along x, none across.
    void = np.zeros((9, 9, 8), bool)
    void[1::3, 1::3, 1:7] = True
    mask = np.ones_like(void)
    np.testing.assert_allclose(directional_connections(void, mask), [5 / 6, 0, 0])
    c = coordination(void, mask)
    # ends have 1 neighbour, interior points 2
    assert c.counts[1] == 2 * 9 and c.counts[2] == 4 * 9


def test_a_full_ball_of_26_neighbours():
    void = np.zeros((5, 5, 5), bool)
    void[1:4, 1:4, 1:4] = True
    c = coordination(void, np.ones_like(void))
    # centre 26, face centres 17, edge centres 11, corners 7 (counted by hand)
    assert c.counts[26] == 1 and c.counts[17] == 6 and c.counts[11] == 12 and c.counts[7] == 8


def test_neighbours_outside_the_mask_count_as_non_void():
    void = np.ones((3, 3, 3), bool)
    mask = np.ones_like(void)
    mask[1, 1, 2] = False  # a void point outside the sample is not void
    c = coordination(void, mask)
    assert c.counts.sum() == 26
    assert c.counts[25] == 1  # the centre lost one neighbour
    inner = lattice_counts(void, mask)
    assert inner.void_per_z.sum() == 26


def test_rotation_about_z_swaps_delta_x_and_delta_y():
    void, mask = random_field((10, 12, 14), 0.5, 3)
    void[:, :, ::2] |= True  # make it anisotropic in the plane
    d = directional_connections(void, mask)
    r = directional_connections(np.rot90(void, axes=(1, 2)), np.rot90(mask, axes=(1, 2)))
    assert d[0] != d[1]
    np.testing.assert_allclose(r, [d[1], d[0], d[2]])


def test_flipping_z_keeps_every_count():
    void, mask = random_field((10, 12, 14), 0.45, 4)
    a = lattice_counts(void, mask)
    b = lattice_counts(void[::-1], mask[::-1])
    np.testing.assert_array_equal(a.cn_counts, b.cn_counts)
    np.testing.assert_array_equal(a.void_per_z, b.void_per_z[::-1])
    # directions map onto mirrored ones: axis counts are kept
    for axis in "xyz":
        assert a.pairs[AXIS_INDEX[axis]] == b.pairs[AXIS_INDEX[axis]]
    assert a.interfaces.sum() == b.interfaces.sum()


def test_empty_void_gives_nan_not_an_error():
    void = np.zeros((4, 4, 4), bool)
    c = coordination(void, np.ones_like(void))
    assert np.isnan(c.mean) and np.isnan(directional_connections(void, np.ones_like(void))).all()


def test_bad_input_is_refused_clearly():
    void = np.zeros((4, 4, 4), bool)
    with pytest.raises(ValueError, match="connectivity"):
        lattice_counts(void, void, connectivity=8)
    with pytest.raises(ValueError, match="boolean"):
        lattice_counts(void.astype(np.uint8), void)
    with pytest.raises(ValueError, match="one shape"):
        lattice_counts(void, void[:2])


def test_direction_tables_are_consistent():
    assert len(FORWARD_DIRECTIONS) == 13 and len(FAR_DIRECTIONS) == 36
    assert {len(neighbour_offsets(c)) for c in (6, 18, 26)} == {6, 18, 26}
