"""Sampling of a union of spheres on the grid, against brute force and analytic cases."""

from __future__ import annotations

import numpy as np
import pytest
import reference
from hypothesis import example, given, settings
from hypothesis import strategies as st

from isa_data import ISAParams
from isa_data.generator.sampling import grid_axes, sample_spheres, section_mask


@pytest.mark.parametrize("seed", range(5))
def test_matches_brute_force_exactly(seed):
    rng = np.random.default_rng(seed)
    z = np.arange(0.1, 4.0, 0.3)
    y = np.arange(-2.0, 2.0, 0.25)
    x = np.arange(-2.5, 2.5, 0.2)
    n = 40
    centres = np.column_stack([rng.uniform(-3, 3, n), rng.uniform(-3, 3, n), rng.uniform(-1, 5, n)])
    radii = rng.uniform(0.05, 1.5, n)
    want = reference.sample_spheres(z, y, x, centres, radii)
    for threads in (1, 3):
        got = sample_spheres(z, y, x, centres, radii, threads=threads)
        np.testing.assert_array_equal(got, want)


@settings(max_examples=60, deadline=None)
@example(cx=0.0, cy=0.0, cz=1.0, r=1.0, h=0.1)  # r^2 - dz^2 - dy^2 rounds below zero
@example(cx=0.0, cy=0.0, cz=2.0972384888415122e-104, r=1.0, h=0.1)  # z - cz rounds to -r
@given(
    cx=st.floats(-1, 1),
    cy=st.floats(-1, 1),
    cz=st.floats(-1, 1),
    r=st.floats(0.01, 2.5),
    h=st.sampled_from([0.1, 0.25, 0.4]),
)
def test_single_sphere_counts_its_lattice_points(cx, cy, cz, r, h):
    ax = np.arange(-15, 16) * h
    got = sample_spheres(ax, ax, ax, np.array([[cx, cy, cz]]), np.array([r]))
    want = reference.sample_spheres(ax, ax, ax, [(cx, cy, cz)], [r])
    assert got.sum() == want.sum()
    np.testing.assert_array_equal(got, want)


def test_sphere_volume_converges():
    h = 0.05
    ax = np.arange(-40, 41) * h
    got = sample_spheres(ax, ax, ax, np.zeros((1, 3)), np.array([1.7]))
    assert got.sum() * h**3 == pytest.approx(4 / 3 * np.pi * 1.7**3, rel=2e-3)


def test_surface_points_are_matter():
    ax = np.array([-1.0, 0.0, 1.0])
    got = sample_spheres(ax, ax, ax, np.zeros((1, 3)), np.array([1.0]))
    assert got[0, 1, 1] and got[1, 1, 2] and not got[0, 0, 0]


def test_grid_follows_the_paper():
    p = ISAParams(diameter=100, height=60, eps=0.4)
    z, y, x = grid_axes(p)
    assert (z.size, y.size, x.size) == (149, 249, 249)
    assert x[0] == pytest.approx(-49.6) and x[-1] == pytest.approx(49.6)
    np.testing.assert_allclose(np.diff(x), 0.4)
    np.testing.assert_allclose(x, -x[::-1], atol=1e-12)  # centred on the axis
    assert z[0] == pytest.approx(0.4) and z[-1] == pytest.approx(59.6)
    rect = ISAParams(domain="rectangle", width=10, length=6, eps=0.5, dz=0.25, height=2)
    z, y, x = grid_axes(rect)
    assert (z.size, y.size, x.size) == (7, 11, 19)
    assert section_mask(rect, y, x).all()


def test_disc_mask():
    p = ISAParams(diameter=10, eps=1.0, height=4)
    _, y, x = grid_axes(p)
    m = section_mask(p, y, x)
    want = np.array([[xx**2 + yy**2 <= 25 for xx in x] for yy in y])
    np.testing.assert_array_equal(m, want)
    assert not m[0, 0] and m[4, 4]


def test_bad_input():
    ax = np.arange(3.0)
    with pytest.raises(ValueError, match="2 centres but 1 radii"):
        sample_spheres(ax, ax, ax, np.zeros((2, 3)), np.ones(1))
    with pytest.raises(ValueError, match="threads = 0"):
        sample_spheres(ax, ax, ax, np.zeros((1, 3)), np.ones(1), threads=0)
    assert not sample_spheres(ax, ax, ax, np.zeros((0, 3)), np.ones(0)).any()
