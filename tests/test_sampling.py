"""Sampling of a union of particles on the grid, against brute force and analytic cases."""

from __future__ import annotations

import numpy as np
import pytest
import reference
from hypothesis import example, given, settings
from hypothesis import strategies as st

from isa_data import ISAParams
from isa_data.generator.particles import Particles
from isa_data.generator.sampling import (
    grid_axes,
    sample_particles,
    sample_spheres,
    section_mask,
)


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


# ---------------------------------------------------------------------- particle tables
def _ellipsoids(rng, n, *, spheres=0):
    a = rng.uniform(0.1, 1.5, n)
    b = a / rng.uniform(1.0, 3.0, n)
    c = rng.uniform(0.1, 1.2, n)
    p = Particles(x=rng.uniform(-3, 3, n), y=rng.uniform(-3, 3, n), z=rng.uniform(-1, 5, n),
                  a=a, b=b, c=c, angle=rng.uniform(-np.pi, np.pi, n),
                  plane=np.zeros(n), generation=np.zeros(n))
    if not spheres:
        return p
    r = rng.uniform(0.05, 1.5, spheres)
    s = Particles.spheres(rng.uniform(-3, 3, spheres), rng.uniform(-3, 3, spheres),
                          rng.uniform(-1, 5, spheres), r)
    return Particles.concatenate([p, s])


GRID = (np.arange(0.1, 4.0, 0.3), np.arange(-2.0, 2.0, 0.25), np.arange(-2.5, 2.5, 0.2))


def test_a_table_of_spheres_samples_as_sample_spheres_bit_for_bit():
    rng = np.random.default_rng(7)
    n = 60
    parts = Particles.spheres(rng.uniform(-3, 3, n), rng.uniform(-3, 3, n),
                              rng.uniform(-1, 5, n), rng.uniform(0.05, 1.5, n))
    want = sample_spheres(*GRID, parts.centres, parts.r)
    np.testing.assert_array_equal(sample_particles(*GRID, parts, threads=2), want)


@pytest.mark.parametrize("seed", range(4))
def test_ellipsoids_match_brute_force_exactly(seed):
    parts = _ellipsoids(np.random.default_rng(seed), 30, spheres=10)
    sph = (parts.a == parts.b) & (parts.a == parts.c)
    assert sph.sum() == 10
    want = reference.sample_ellipsoids(*GRID, parts.select(~sph))
    want |= reference.sample_spheres(*GRID, parts.centres[sph], parts.a[sph])
    for threads in (1, 3):
        np.testing.assert_array_equal(sample_particles(*GRID, parts, threads=threads), want)


@settings(max_examples=80, deadline=None)
@given(
    cx=st.floats(-1, 1), cy=st.floats(-1, 1), cz=st.floats(-1, 1),
    a=st.floats(0.05, 2.5), ratio=st.floats(1.0, 6.0), c=st.floats(0.05, 2.5),
    angle=st.floats(-4.0, 4.0), h=st.sampled_from([0.1, 0.25, 0.4]),
)
def test_point_in_ellipsoid_against_brute_force(cx, cy, cz, a, ratio, c, angle, h):
    b = a / ratio
    if b == a == c:  # a sphere takes the sphere kernel, tested above
        c = c * 1.5
    parts = Particles(x=[cx], y=[cy], z=[cz], a=[a], b=[b], c=[c], angle=[angle],
                      plane=[-1], generation=[-1])
    ax = np.arange(-15, 16) * h
    got = sample_particles(ax, ax, ax, parts)
    # The same test in numpy: every point, no index bounds.
    np.testing.assert_array_equal(got, reference.sample_ellipsoids(ax, ax, ax, parts))
    # An independent formulation (the matrix of the quadratic form): agreement except
    # on points within rounding of the surface.
    q = reference.ellipsoid_form(ax, ax, ax, parts)[0]
    assert got[q < 1.0 - 1e-9].all()
    assert not got[q > 1.0 + 1e-9].any()


@pytest.mark.parametrize(("a", "b", "c", "angle"), [(2.0, 1.0, 1.5, 0.0), (2.0, 0.7, 0.9, 0.6),
                                                   (1.2, 1.2, 0.5, 2.0)])
def test_ellipsoid_volume_converges(a, b, c, angle):
    h = 0.04
    ax = np.arange(-55, 56) * h
    parts = Particles(x=[0.013], y=[-0.021], z=[0.007], a=[a], b=[b], c=[c], angle=[angle],
                      plane=[-1], generation=[-1])
    got = sample_particles(ax, ax, ax, parts, threads=2)
    assert got.sum() * h**3 == pytest.approx(4 / 3 * np.pi * a * b * c, rel=3e-3)


def test_ellipsoid_surface_points_are_matter_and_axes_are_oriented():
    ax = np.arange(-4, 5) * 0.5
    # a = 2 along 90 degrees (the y axis), b = 1 along -x, c = 1.5 along z.
    parts = Particles(x=[0.0], y=[0.0], z=[0.0], a=[2.0], b=[1.0], c=[1.5],
                      angle=[np.pi / 2], plane=[-1], generation=[-1])
    m = sample_particles(ax, ax, ax, parts)
    i0 = 4  # index of 0
    assert m[i0, i0 + 4, i0] and m[i0, i0 - 4, i0]  # (0, +-2, 0): on the surface
    assert m[i0, i0, i0 + 2] and not m[i0, i0, i0 + 3]  # x = 1 on it, 1.5 outside
    assert m[i0 + 3, i0, i0] and not m[i0 + 4, i0, i0]  # z = 1.5 on it, 2 outside


def test_bad_particle_semi_axes_are_refused():
    ax = np.arange(3.0)
    bad = Particles(x=[0.0], y=[0.0], z=[0.0], a=[1.0], b=[0.0], c=[1.0], angle=[0.0],
                    plane=[-1], generation=[-1])
    with pytest.raises(ValueError, match="semi-axis b"):
        sample_particles(ax, ax, ax, bad)
    empty = Particles.spheres(np.empty(0), np.empty(0), np.empty(0), np.empty(0))
    assert not sample_particles(ax, ax, ax, empty).any()
