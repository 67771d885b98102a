"""Void surface area by Crofton intersection counting, against analytic shapes."""

from __future__ import annotations

import numpy as np
import pytest
from analysis_reference import ball, cylinder
from skimage.measure import marching_cubes, mesh_surface_area

from isa_data.analysis import crofton_weights, face_count_area, surface_area

SPACINGS = [(1.0, 1.0, 1.0), (0.4, 0.4, 0.4), (0.7, 0.4, 0.4), (0.3, 0.5, 0.4)]


@pytest.mark.parametrize("spacing", SPACINGS)
@pytest.mark.parametrize("radius_vox", [10, 14])
def test_sphere_area_within_5_percent(spacing, radius_vox):
    r = radius_vox * max(spacing)  # at least radius_vox points along every axis
    v = ball(r, spacing)
    s = surface_area(v, np.ones_like(v), spacing)
    exact = 4 * np.pi * r**2
    assert abs(s.area / exact - 1) < 0.05
    assert abs(s.void_volume / (4 / 3 * np.pi * r**3) - 1) < 0.02
    assert s.surface_per_void_volume == pytest.approx(s.area / s.void_volume)


@pytest.mark.parametrize("spacing", SPACINGS)
def test_closed_cylinder_area_within_5_percent(spacing):
    r = 10 * max(spacing)
    h = 2.5 * r
    v = cylinder(r, h, spacing)
    s = surface_area(v, np.ones_like(v), spacing)
    exact = 2 * np.pi * r * h + 2 * np.pi * r**2
    assert abs(s.area / exact - 1) < 0.05


def test_face_counting_overestimates_a_sphere_by_about_half():
    v = ball(12.0, (1.0, 1.0, 1.0))
    exact = 4 * np.pi * 12.0**2
    assert 1.4 < face_count_area(v, np.ones_like(v)) / exact < 1.6


def union_of_two_balls_area(r1, r2, d):
    """Area of the union of two overlapping balls (centres d apart): minus the caps."""
    a = (d**2 + r1**2 - r2**2) / (2 * d)  # plane of the intersection circle from ball 1
    h1, h2 = r1 - a, r2 - (d - a)
    return 4 * np.pi * (r1**2 + r2**2) - 2 * np.pi * (r1 * h1 + r2 * h2)


@pytest.mark.parametrize("spacing", [(0.5, 0.5, 0.5), (0.6, 0.4, 0.5)])
def test_union_of_two_balls_with_a_crease(spacing):
    axes = [np.arange(int(32 / s)) * s - 13.0 for s in spacing]
    z, y, x = np.meshgrid(*axes, indexing="ij", sparse=True)
    v = ((z**2 + y**2 + x**2) < 64) | (((z - 6) ** 2 + (y - 5) ** 2 + x**2) < 36)
    s = surface_area(v, np.ones_like(v), spacing)
    exact = union_of_two_balls_area(8.0, 6.0, np.sqrt(61.0))
    assert abs(s.area / exact - 1) < 0.05


def test_closer_to_truth_than_marching_cubes_on_the_binary_field():
    # The usual tool (marching cubes + mesh area on the 0/1 field) is the slow reference
    # of the benchmark; on a ball it is itself several per cent off.
    sp = (0.5, 0.5, 0.5)
    v = ball(6.0, sp)
    exact = 4 * np.pi * 36
    verts, faces, *_ = marching_cubes(v.astype(np.float32), 0.5, spacing=sp)
    mc = mesh_surface_area(verts, faces)
    ours = surface_area(v, np.ones_like(v), sp).area
    assert abs(ours / exact - 1) < abs(mc / exact - 1)


def test_doubling_resolution_keeps_area_and_volume_in_mm():
    r = 6.0
    coarse, fine = (0.5, 0.5, 0.5), (0.25, 0.25, 0.25)
    a = surface_area(ball(r, coarse), np.ones_like(ball(r, coarse)), coarse)
    b = surface_area(ball(r, fine), np.ones_like(ball(r, fine)), fine)
    assert b.area == pytest.approx(a.area, rel=0.02)
    assert b.void_volume == pytest.approx(a.void_volume, rel=0.02)


def test_plane_interface_with_z_normal():
    # A void half-space below a matter half-space, in a mask that keeps every
    # oblique line inside (the mask is the whole field; edges have no void).
    n = 40
    void = np.zeros((n, n, n), bool)
    void[:20, 5:35, 5:35] = True
    mask = np.zeros_like(void)
    mask[:, 5:35, 5:35] = True
    s = surface_area(void, mask, (0.5, 1.0, 1.0))
    # The interface seen inside the mask: one 30 x 30 mm face; lines leaving the mask
    # sideways at its edge are lost (no edge correction): a rim of 1-2 points of 30.
    assert 0.85 * 900 < s.area < 1.03 * 900


def test_mask_boundary_is_not_void_surface():
    void = np.zeros((20, 20, 20), bool)
    void[5:15, 5:15, 5:15] = True
    full = surface_area(void, np.ones_like(void)).area
    # a mask that is exactly the void: no matter, so no interface at all
    assert surface_area(void, void.copy()).area == 0.0
    assert full > 0


def test_specific_surface_uses_the_mask_volume():
    void = ball(10.0, (1.0, 1.0, 1.0))
    mask = np.ones_like(void)
    mask[:2] = False
    s = surface_area(void, mask, (1.0, 1.0, 1.0))
    assert s.window_volume == mask.sum()
    assert s.specific_surface == pytest.approx(s.area / mask.sum())


def test_weights_follow_the_spacing_and_sum_to_one():
    iso = crofton_weights((1, 1, 1))
    flat = crofton_weights((3, 1, 1))  # tall voxels: oblique lines crowd about the z axis
    assert iso.sum() == pytest.approx(1) and flat.sum() == pytest.approx(1)
    x_axis, y_axis, z_axis = 0, 2, 8  # in FORWARD_DIRECTIONS
    assert iso[x_axis] == pytest.approx(iso[z_axis], abs=1e-4)
    assert flat[x_axis] == pytest.approx(flat[y_axis], abs=1e-4)
    assert flat[z_axis] < iso[z_axis]
    with pytest.raises(ValueError, match="positive"):
        crofton_weights((1, 0, 1))
