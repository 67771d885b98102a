"""Specification of isa_data.mesh.particles: closed surfaces built from the particle table.

Truth: closed forms for resolved shapes (one sphere, a lens, a sphere cut by the window,
an empty disc window), the invariant that every vertex lies on a sphere surface or on
the window boundary, and the continuous void volume of isa_data.generator.geometry.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st

import isa_data
from isa_data import io
from isa_data.cli import main
from isa_data.generator.geometry import Window, void_fraction
from isa_data.generator.particles import Particles
from isa_data.mesh import export_mesh, particle_surface, particle_surface_mesh, surface_mesh
from isa_data.mesh.particles import particle_grid

BOX = Window.rectangle(5.0, 5.0, 5.0)


def spheres(rows):
    a = np.asarray(rows, dtype=float).reshape(-1, 4)
    return Particles.spheres(a[:, 0], a[:, 1], a[:, 2], a[:, 3])


def cap_volume(r, h):
    return math.pi * h * h * (3 * r - h) / 3


def test_grid_reaches_beyond_the_window():
    z, _, x = particle_grid(Window.disc(3.0, 2.0), 0.4)
    assert x[0] < -1.5 < x[1] and x[-2] < 1.5 < x[-1]  # the mantle between points
    assert z[0] < 0 and z[1] == 0.0 and z[-2] == 2.0 and z[-1] > 2.0  # points on the faces
    assert np.allclose(np.diff(x), 0.4) and np.allclose(np.diff(z), 0.4)
    _, y, x = particle_grid(Window.rectangle(1.0, 2.2, 1.0), 0.5)
    assert (x[1], x[-2], y[1], y[-2]) == (-0.5, 0.5, -1.1, 1.1)
    with pytest.raises(ValueError, match="spacing"):
        particle_grid(BOX, 0.0)


@pytest.mark.parametrize("phase", ["matter", "void"])
def test_one_sphere_volume_and_area(phase):
    # Vertices lie on the sphere, so the triangles are chords: the volume falls short
    # by about 0.47 (h / r)^2 (measured: 1.9 % at r = 5 h, 0.5 % at r = 10 h).
    r = 1.4
    m = particle_surface(spheres([0.1, -0.2, 2.4, r]), BOX, phase=phase, spacing=0.14)
    assert m.is_closed()
    ball = 4 / 3 * math.pi * r**3
    truth = ball if phase == "matter" else BOX.volume - ball
    assert m.volume == pytest.approx(truth, rel=0.01)
    if phase == "matter":
        assert m.area == pytest.approx(4 * math.pi * r * r, rel=0.01)


def test_lens_and_cut_sphere_volumes():
    r1, r2, d = 1.2, 0.9, 1.3
    d1 = (d * d + r1 * r1 - r2 * r2) / (2 * d)
    h1, h2 = r1 - d1, r2 - (d - d1)
    union = 4 / 3 * math.pi * (r1**3 + r2**3) - cap_volume(r1, h1) - cap_volume(r2, h2)
    p = spheres([[-0.5, -0.3, 2.5, r1], [-0.5 + d * 0.6, -0.3 + d * 0.8, 2.5, r2]])
    m = particle_surface(p, BOX, phase="matter", spacing=0.1)
    assert m.is_closed() and m.volume == pytest.approx(union, rel=0.01)
    # cut by the window top: only the part inside is matter
    cut = particle_surface(spheres([0, 0, 5.0 - 0.4, 1.0]), BOX, phase="matter", spacing=0.1)
    assert cut.is_closed()
    assert cut.volume == pytest.approx(4 / 3 * math.pi - cap_volume(1.0, 0.6), rel=0.01)


def test_empty_disc_window_is_the_cylinder():
    w = Window.disc(6.0, 2.0)
    m = particle_surface(spheres([0, 0, 50.0, 1.0]), w, phase="void", spacing=0.25)
    assert m.is_closed()
    # Crossings on the mantle and the faces are exact; marching cubes still chamfers
    # the two rims (a sliver of about h^2 / 8 per unit length) and the polygon's chords.
    assert m.volume == pytest.approx(w.volume, rel=0.01)
    assert m.volume < w.volume
    with pytest.raises(ValueError, match="matter phase has no point"):
        particle_surface(spheres([0, 0, 50.0, 1.0]), w, phase="matter", spacing=0.25)


def test_vertices_lie_on_spheres_or_the_window():
    rng = np.random.default_rng(4)
    rows = np.column_stack([
        rng.uniform(-2, 2, 25), rng.uniform(-2, 2, 25), rng.uniform(0, 5, 25),
        rng.uniform(0.3, 1.0, 25),
    ])
    p = spheres(rows)
    for phase in ("void", "matter"):
        m = particle_surface(p, BOX, phase=phase, spacing=0.25, split=False, threads=2)
        v = m.vertices
        gap = np.abs(np.linalg.norm(v[:, None, :] - p.centres[None], axis=2) - p.a).min(axis=1)
        wall = np.minimum.reduce([2.5 - np.abs(v[:, 0]), 2.5 - np.abs(v[:, 1]),
                                  v[:, 2], 5.0 - v[:, 2]])
        assert np.all(np.minimum(gap, np.abs(wall)) < 1e-9)
        assert m.is_closed()
    same = particle_surface(p, BOX, phase="void", spacing=0.25, threads=1)
    assert np.array_equal(same.vertices, particle_surface(p, BOX, spacing=0.25).vertices)


def test_resolved_random_spheres_volume_within_one_percent():
    """Overlapping spheres some 8 grid steps across: the void volume is the continuous one."""
    rng = np.random.default_rng(8)
    rows = np.column_stack([
        rng.uniform(-2.5, 2.5, 12), rng.uniform(-2.5, 2.5, 12), rng.uniform(0, 5, 12),
        rng.uniform(0.8, 1.4, 12),
    ])
    p = spheres(rows)
    f = void_fraction(p, BOX, line_spacing=0.02)
    m = particle_surface(p, BOX, phase="void", spacing=0.15)
    assert m.is_closed()
    assert m.volume == pytest.approx(f.void_volume, rel=0.01)


def test_generated_sample_closer_than_the_voxel_surface():
    """On an ISA core the voids thinner than the finer grid (wedges at the contacts of
    touching spheres, and along the mantle) are still missed: the error falls as h^2,
    and the particle surface encloses far closer to the continuous void than the voxel
    one (measured here: voxel -37 %, refine 2 -7.8 %, refine 4 -2.0 %)."""
    ds = isa_data.generate(isa_data.ISAParams(diameter=14, height=5, eps=0.4), seed=3)
    f = void_fraction(Particles.from_variables(ds), Window.from_attrs(ds.attrs),
                      line_spacing=0.05)
    voxel = surface_mesh(ds, "void")
    two = particle_surface_mesh(ds, "void")
    four = particle_surface_mesh(ds, "void", refine=4)
    assert two.is_closed() and four.is_closed()
    err = [abs(m.volume / f.void_volume - 1) for m in (voxel, two, four)]
    assert err[2] < err[1] < err[0]
    assert err[2] < 0.03


def test_generated_box_void_volume_within_one_percent_at_refine_4():
    """A rectangular ISA sample (faces on grid planes, no mantle): the void and matter
    surfaces share their interface, and at four times the voxel resolution the void
    volume is the continuous one within 1 % (the marching-cubes triangles alone)."""
    prm = isa_data.ISAParams(domain="rectangle", width=12, length=12, height=6, eps=0.4)
    ds = isa_data.generate(prm, seed=3)
    f = void_fraction(Particles.from_variables(ds), Window.from_attrs(ds.attrs),
                      line_spacing=0.05)
    void = particle_surface_mesh(ds, "void", refine=4, split=False)
    matter = particle_surface_mesh(ds, "matter", refine=4, split=False)
    assert void.is_closed() and matter.is_closed()
    assert void.volume == pytest.approx(f.void_volume, rel=0.01)
    assert void.volume + matter.volume == pytest.approx(f.window_volume, rel=1e-9)
    # Split on the surface, the two still share every edge their marching cubes share;
    # on ambiguous cube faces the two phases cut different edges, whose new points differ
    # (measured: 6e-7 of the window).
    void = particle_surface_mesh(ds, "void", refine=2, split=True)
    matter = particle_surface_mesh(ds, "matter", refine=2, split=True)
    assert void.is_closed() and matter.is_closed()
    assert void.volume + matter.volume == pytest.approx(f.window_volume, rel=1e-5)
    # and on a box the split surface meets 1 % already at refine 2 (measured +0.13 %;
    # seeds 4 and 5: +0.66 %, +0.32 %; the marching-cubes triangles alone -1.05 %)
    assert void.volume == pytest.approx(f.void_volume, rel=0.01)


def ellipsoids(rows):
    a = np.asarray(rows, dtype=float).reshape(-1, 7)
    none = np.full(a.shape[0], -1)
    return Particles(x=a[:, 0], y=a[:, 1], z=a[:, 2], a=a[:, 3], b=a[:, 4], c=a[:, 5],
                     angle=a[:, 6], plane=none, generation=none)


def test_ellipsoid_volume_and_vertices_on_it():
    a, b, c, ang = 1.8, 1.2, 1.0, 0.6
    e = ellipsoids([0.2, -0.1, 2.5, a, b, c, ang])
    m = particle_surface(e, BOX, phase="matter", spacing=0.1, split=False)
    assert m.is_closed()
    assert m.volume == pytest.approx(4 / 3 * math.pi * a * b * c, rel=0.01)
    d = m.vertices - np.array([0.2, -0.1, 2.5])
    u = (d[:, 0] * math.cos(ang) + d[:, 1] * math.sin(ang)) / a
    v = (-d[:, 0] * math.sin(ang) + d[:, 1] * math.cos(ang)) / b
    assert np.allclose(u * u + v * v + (d[:, 2] / c) ** 2, 1.0, atol=1e-9)
    # two overlapping ellipsoids: void and matter surfaces share their interface
    two = ellipsoids([[0.2, -0.1, 2.5, a, b, c, ang], [-0.9, 0.8, 2.0, 1.1, 0.7, 0.9, 2.0]])
    f = void_fraction(two, BOX, line_spacing=0.02)
    void = particle_surface(two, BOX, phase="void", spacing=0.1, split=False)
    matter = particle_surface(two, BOX, phase="matter", spacing=0.1, split=False)
    assert void.is_closed() and matter.is_closed()
    assert void.volume + matter.volume == pytest.approx(BOX.volume, rel=1e-9)
    assert BOX.volume - matter.volume == pytest.approx(f.void_volume, rel=0.01)


def test_memory_is_checked_before_any_work(monkeypatch):
    from isa_data import params

    monkeypatch.setattr(params, "_available_memory", lambda: 10_000)
    with pytest.raises(ValueError, match="smaller --refine"):
        particle_surface(spheres([0, 0, 2, 1.0]), BOX, spacing=0.2)


def test_bad_input_is_refused():
    with pytest.raises(ValueError, match="phase"):
        particle_surface(spheres([0, 0, 2, 1.0]), BOX, phase="air")
    with pytest.raises(ValueError, match="Particles"):
        particle_surface(np.zeros(4), BOX)
    with pytest.raises(ValueError, match="spacing"):
        particle_surface(spheres([0, 0, 2, 1.0]), BOX, spacing=-1.0)


def test_cli_from_particles_or_voxels(tmp_path, capsys):
    ds = isa_data.generate(isa_data.ISAParams(diameter=8, height=3, eps=0.5), seed=1)
    path = io.save(ds, tmp_path / "s.nc")
    assert main(["mesh", str(path), "-o", str(tmp_path / "a.stl")]) == 0
    assert "from the particles" in capsys.readouterr().out
    assert main(["mesh", str(path), "-o", str(tmp_path / "b.stl"), "--crop", "cyl:0,0,3"]) == 0
    assert "from the voxels" in capsys.readouterr().out
    assert main(["mesh", str(path), "-o", str(tmp_path / "c.vtu")]) == 0
    assert "from the voxels" in capsys.readouterr().out
    assert main(["mesh", str(path), "-o", str(tmp_path / "d.stl"), "--from", "voxels"]) == 0
    assert "from the voxels" in capsys.readouterr().out
    assert main(["mesh", str(path), "-o", str(tmp_path / "e.vtu"), "--from", "particles"]) != 0
    assert "needs the voxels" in capsys.readouterr().err
    bare = io.save(ds.drop_vars([v for v in ds.variables if str(v).startswith("particle_")]),
                   tmp_path / "bare.nc")
    assert main(["mesh", str(bare), "-o", str(tmp_path / "f.stl")]) == 0
    assert "from the voxels" in capsys.readouterr().out
    assert main(["mesh", str(bare), "-o", str(tmp_path / "g.stl"), "--from", "particles"]) != 0
    assert "no particle table" in capsys.readouterr().err
    # --refine means the particle grid: refused, not ignored, when the voxels are meshed
    for extra in (["--from", "voxels"], ["--crop", "cyl:0,0,3"]):
        out = tmp_path / "h.stl"
        assert main(["mesh", str(path), "-o", str(out), "--refine", "3", *extra]) == 2
        assert "--refine 3 applies to meshes from the particles" in capsys.readouterr().err
        assert not out.exists()
    with pytest.raises(ValueError, match="refine = 3 applies to meshes from the particles"):
        export_mesh(ds, tmp_path / "i.stl", source="voxels", refine=3)


# ---- every edge split at a point of the true surface (split=True, an option)


def on_surface(v, p, window, tol=1e-9):
    """True where a vertex lies on a sphere of ``p`` or on the window boundary."""
    gap = np.abs(np.linalg.norm(v[:, None, :] - p.centres[None], axis=2) - p.a).min(axis=1)
    hx, hy = window.half_sides
    if window.kind == "disc":
        side = np.abs(np.hypot(v[:, 0], v[:, 1]) - hx)
    else:
        side = np.minimum(np.abs(np.abs(v[:, 0]) - hx), np.abs(np.abs(v[:, 1]) - hy))
    wall = np.minimum.reduce([side, np.abs(v[:, 2]), np.abs(v[:, 2] - window.height)])
    return np.minimum(gap, wall) < tol


def sphere_error(r, h, split, phase="matter"):
    p = spheres([0.1, -0.2, 2.4, r])
    m = particle_surface(p, BOX, phase=phase, spacing=h, split=split)
    ball = 4 / 3 * math.pi * r**3
    truth = ball if phase == "matter" else BOX.volume - ball
    return m, m.volume - truth


@pytest.mark.parametrize("phase", ["matter", "void"])
def test_split_sphere_vertices_on_it_and_the_chord_error_quartered(phase):
    # One sphere: every edge has both ends on it, so every new vertex is the midpoint
    # moved radially onto it; the triangles are half as long, their chords' volume
    # (second order in the edge) falls about fourfold (measured 3.95 at r = 10 h).
    r, h = 1.4, 0.14
    old, e_old = sphere_error(r, h, False, phase)
    new, e_new = sphere_error(r, h, True, phase)
    assert new.is_closed() and new.n_faces == 4 * old.n_faces
    p = spheres([0.1, -0.2, 2.4, r])
    assert on_surface(new.vertices, p, BOX).all()
    # chords lie inside the ball: the matter short, the void over, both by less now
    sign = -1 if phase == "matter" else 1
    assert sign * e_old > 0 and sign * e_new > 0
    assert abs(e_new) < 0.35 * abs(e_old)
    assert abs(e_new) / (4 / 3 * math.pi * r**3) < 0.002


def lens_union(r1, r2, d):
    d1 = (d * d + r1 * r1 - r2 * r2) / (2 * d)
    h1, h2 = r1 - d1, r2 - (d - d1)
    return 4 / 3 * math.pi * (r1**3 + r2**3) - cap_volume(r1, h1) - cap_volume(r2, h2)


def test_split_puts_points_on_the_crease_of_two_spheres():
    # The chord across the crease of two intersecting spheres cuts off the void's wedge
    # (the union comes out short); split edges with one end on each sphere get the
    # crease point nearest their midpoint, on the circle where the spheres meet.
    r1, r2, d = 1.2, 0.9, 1.3
    c1 = np.array([-0.5, -0.3, 2.5])
    axis = np.array([0.6, 0.8, 0.0])
    c2 = c1 + d * axis
    p = spheres([[*c1, r1], [*c2, r2]])
    union = lens_union(r1, r2, d)
    for h in (0.2, 0.1):
        old = particle_surface(p, BOX, phase="matter", spacing=h, split=False)
        new = particle_surface(p, BOX, phase="matter", spacing=h, split=True)
        assert new.is_closed()
        assert abs(new.volume - union) < 0.4 * abs(old.volume - union)
        assert new.volume == pytest.approx(union, rel=0.005)
        # points on both spheres: on the circle of radius a about the axis at d1
        d1 = (d * d + r1 * r1 - r2 * r2) / (2 * d)
        a = math.sqrt(r1 * r1 - d1 * d1)
        v = new.vertices[old.vertices.shape[0]:] - c1
        along = v @ axis
        rad = np.linalg.norm(v - along[:, None] * axis, axis=1)
        on_circle = (np.abs(along - d1) < 1e-9) & (np.abs(rad - a) < 1e-9)
        assert on_circle.sum() > 2 * math.pi * a / h  # at least one per crease edge
        assert on_surface(new.vertices, p, BOX).mean() > 0.99


def test_split_touching_spheres():
    # Two spheres touching at a point: their surfaces meet only there (the crease
    # shrunk to a point), so an edge with one end on each gets the contact point when
    # it is within an edge of the midpoint, else keeps its midpoint; the void wedge
    # thinner than the grid around the contact stays lost (about 0.4 pi R h^2,
    # R = r/2, measured at r = 7.5 h).
    r, h = 1.5, 0.2
    c = np.array([0.05, -0.07, 4.0])
    u = np.array([2.0, 1.0, 2.0]) / 3.0
    p = spheres([[*(c - r * u), r], [*(c + r * u), r]])
    box = Window.rectangle(8.0, 8.0, 8.0)
    two_balls = 8 / 3 * math.pi * r**3
    for phase in ("void", "matter"):
        old = particle_surface(p, box, phase=phase, spacing=h, split=False)
        new = particle_surface(p, box, phase=phase, spacing=h, split=True)
        assert new.is_closed()
        truth = two_balls if phase == "matter" else box.volume - two_balls
        assert abs(new.volume - truth) < abs(old.volume - truth)
        assert new.volume == pytest.approx(truth, rel=0.003)


def test_split_box_and_cylinder_of_known_void():
    # An empty box window is exact with or without the split (faces on grid planes,
    # the outer layer's triangles flat); an empty disc window's polygon chords and rim
    # chamfers are split on the cylinder and on the rim circles (the crease of the
    # mantle and a face): the error falls fourfold (measured -0.12 % -> -0.03 %).
    p = spheres([0, 0, 50.0, 1.0])
    box = Window.rectangle(3.0, 2.0, 1.5)
    for split in (False, True):
        m = particle_surface(p, box, phase="void", spacing=0.25, split=split)
        assert m.is_closed() and m.volume == pytest.approx(box.volume, rel=1e-12)
        assert on_surface(m.vertices, p, box).all()
    disc = Window.disc(6.0, 2.0)
    old = particle_surface(p, disc, phase="void", spacing=0.25, split=False)
    new = particle_surface(p, disc, phase="void", spacing=0.25, split=True)
    assert new.is_closed()
    assert old.volume < new.volume < disc.volume
    assert (disc.volume - new.volume) < 0.3 * (disc.volume - old.volume)
    assert on_surface(new.vertices, p, disc).all()


def test_split_is_invariant_under_grid_translation():
    # Moving the particles by whole grid steps in a large enough box moves the mesh
    # with them: same triangles, same volume.
    rng = np.random.default_rng(5)
    rows = np.column_stack([rng.uniform(-1, 1, 6), rng.uniform(-1, 1, 6),
                            rng.uniform(2, 3, 6), rng.uniform(0.5, 0.9, 6)])
    box = Window.rectangle(6.0, 6.0, 5.0)
    h = 0.25
    shift = np.array([2 * h, -3 * h, 0.0])
    a = particle_surface(spheres(rows), box, phase="matter", spacing=h, split=True)
    moved = rows.copy()
    moved[:, :3] += shift
    b = particle_surface(spheres(moved), box, phase="matter", spacing=h, split=True)
    assert a.is_closed() and b.is_closed() and a.n_faces == b.n_faces
    assert b.volume == pytest.approx(a.volume, rel=1e-10)
    assert np.allclose(np.sort((a.vertices + shift).round(9), axis=0),
                       np.sort(b.vertices.round(9), axis=0), atol=1e-8)


def test_split_new_vertices_on_a_surface_or_the_midpoint():
    # Each new vertex is a point of the phase boundary or, where none is found near
    # the edge, exactly its midpoint; whatever the thread count.
    rng = np.random.default_rng(4)
    rows = np.column_stack([rng.uniform(-2, 2, 25), rng.uniform(-2, 2, 25),
                            rng.uniform(0, 5, 25), rng.uniform(0.3, 1.0, 25)])
    p = spheres(rows)
    old = particle_surface(p, BOX, phase="void", spacing=0.25, split=False)
    new = particle_surface(p, BOX, phase="void", spacing=0.25, split=True, threads=2)
    nv = old.vertices.shape[0]
    assert np.array_equal(new.vertices[:nv], old.vertices)
    # the corner triangles (first of each four) give each new vertex's edge
    f = new.faces.reshape(-1, 4, 3)
    mid = np.full((new.vertices.shape[0], 3), np.nan)
    a, b, c = f[:, 0, 0], f[:, 1, 1], f[:, 2, 2]
    for (i, j), m in (((a, b), f[:, 0, 1]), ((b, c), f[:, 1, 2]), ((c, a), f[:, 0, 2])):
        mid[m] = 0.5 * (new.vertices[i] + new.vertices[j])
    extra = new.vertices[nv:]
    at_mid = np.all(np.abs(extra - mid[nv:]) < 1e-12, axis=1)
    surf = on_surface(extra, p, BOX)
    assert np.all(surf | at_mid)
    assert surf.mean() > 0.9
    # no new vertex inside a sphere it is not on, or outside the window
    inside = np.linalg.norm(extra[:, None, :] - p.centres[None], axis=2) < p.a - 1e-9
    assert not inside[surf].any()
    one = particle_surface(p, BOX, phase="void", spacing=0.25, split=True, threads=1)
    assert np.array_equal(one.vertices, new.vertices) and np.array_equal(one.faces, new.faces)


def test_split_ellipsoid_vertices_on_it():
    a, b, c, ang = 1.8, 1.2, 1.0, 0.6
    e = ellipsoids([0.2, -0.1, 2.45, a, b, c, ang])
    old = particle_surface(e, BOX, phase="matter", spacing=0.1, split=False)
    new = particle_surface(e, BOX, phase="matter", spacing=0.1, split=True)
    truth = 4 / 3 * math.pi * a * b * c
    assert new.is_closed()
    assert abs(new.volume - truth) < 0.35 * abs(old.volume - truth)
    d = new.vertices - np.array([0.2, -0.1, 2.45])
    u = (d[:, 0] * math.cos(ang) + d[:, 1] * math.sin(ang)) / a
    v = (-d[:, 0] * math.sin(ang) + d[:, 1] * math.cos(ang)) / b
    assert np.allclose(u * u + v * v + (d[:, 2] / c) ** 2, 1.0, atol=1e-9)


def test_split_generated_core_closer_than_marching_cubes():
    """An ISA core: split at refine 2 is closer to the continuous void than the
    marching-cubes triangles at refine 2 (measured on this 14 x 5 mm core, seed 3:
    -7.8 % before, -5.6 % split; the error budget is in the module docstring)."""
    ds = isa_data.generate(isa_data.ISAParams(diameter=14, height=5, eps=0.4), seed=3)
    f = void_fraction(Particles.from_variables(ds), Window.from_attrs(ds.attrs),
                      line_spacing=0.05)
    old = particle_surface_mesh(ds, "void")
    new = particle_surface_mesh(ds, "void", split=True)
    assert new.is_closed()
    assert abs(new.volume / f.void_volume - 1) < abs(old.volume / f.void_volume - 1)


def test_split_refused_for_voxels(tmp_path, capsys):
    ds = isa_data.generate(isa_data.ISAParams(diameter=8, height=3, eps=0.5), seed=1)
    path = io.save(ds, tmp_path / "s.nc")
    out = tmp_path / "a.stl"
    assert main(["mesh", str(path), "-o", str(out), "--split"]) == 0
    assert "from the particles" in capsys.readouterr().out
    plain = tmp_path / "plain.stl"
    assert main(["mesh", str(path), "-o", str(plain)]) == 0
    # four triangles for one: a binary STL is 84 + 50 bytes a triangle
    assert out.stat().st_size - 84 == 4 * (plain.stat().st_size - 84)
    assert main(["mesh", str(path), "-o", str(tmp_path / "b.stl"), "--from", "voxels",
                 "--split"]) == 2
    assert "--split applies to meshes from the particles" in capsys.readouterr().err
    with pytest.raises(ValueError, match="split = True applies to meshes from the particles"):
        export_mesh(ds, tmp_path / "c.stl", source="voxels", split=True)


def test_split_memory_is_checked_before_any_work(monkeypatch):
    from isa_data import params

    z, y, x = particle_grid(BOX, 0.25)
    points = z.size * y.size * x.size
    monkeypatch.setattr(params, "_available_memory", lambda: 30 * points)  # 24 < 30 < 40
    p = spheres([0, 0, 2, 1.0])
    with pytest.raises(ValueError, match="no split"):
        particle_surface(p, BOX, spacing=0.25, split=True)
    assert particle_surface(p, BOX, spacing=0.25).is_closed()


def test_split_contact_points_of_touching_spheres_and_of_the_mantle():
    # Small spheres, whose contact wedge opens within a grid step: some edges across it
    # end exactly at the contact point, and the void comes out closer.
    r, h = 0.5, 0.2
    c = np.array([0.013, -0.021, 1.5])
    u = np.array([2.0, 1.0, 2.0]) / 3.0
    p = spheres([[*(c - r * u), r], [*(c + r * u), r]])
    box = Window.rectangle(3.0, 3.0, 3.0)
    truth = box.volume - 8 / 3 * math.pi * r**3
    old = particle_surface(p, box, phase="void", spacing=h, split=False)
    new = particle_surface(p, box, phase="void", spacing=h, split=True)
    assert new.is_closed()
    assert (np.linalg.norm(new.vertices - c, axis=1) < 1e-9).sum() > 0
    assert abs(new.volume - truth) < 0.4 * abs(old.volume - truth)
    # a sphere touching the disc's mantle: the same at the point where it touches
    w = Window.disc(3.0, 3.0)
    centre = np.array([0.6, 0.8, 0.0]) * 1.0 + np.array([0, 0, 1.52])
    touch = np.array([0.9, 1.2, 1.52])
    q = spheres([*centre, r])
    truth = w.volume - 4 / 3 * math.pi * r**3
    old = particle_surface(q, w, phase="void", spacing=0.1, split=False)
    new = particle_surface(q, w, phase="void", spacing=0.1, split=True)
    assert new.is_closed()
    assert (np.linalg.norm(new.vertices - touch, axis=1) < 1e-9).sum() > 0
    assert abs(new.volume - truth) < abs(old.volume - truth)


@settings(max_examples=200, deadline=None)
@given(
    c2=st.tuples(*[st.floats(-1.0, 1.0)] * 3),
    r1=st.floats(0.5, 1.5),
    r2=st.floats(0.5, 1.5),
    start=st.tuples(*[st.floats(-0.2, 0.2)] * 3),
)
def test_crease_newton_finds_the_nearest_point_of_two_spheres_circle(c2, r1, r2, start):
    # The generic minimum-norm Newton iteration (used for ellipsoids, the cylinder and
    # triple points) against the closed form of the circle where two spheres meet.
    from isa_data.mesh import _particle_kernels as pk

    c2 = np.asarray(c2)
    d = float(np.linalg.norm(c2))
    assume(abs(r1 - r2) + 0.05 < d < r1 + r2 - 0.05)
    n = c2 / d
    d1 = (d * d + r1 * r1 - r2 * r2) / (2 * d)
    a = math.sqrt(r1 * r1 - d1 * d1)
    centre = d1 * n
    # a start near the circle, off it by up to 0.2 in each coordinate but never by more
    # than half the circle's radius: near its axis every point of the circle is about as
    # near, and the iteration may rightly find none (NaNs; seen with a = 0.19 and the
    # start 0.04 from the axis)
    perp = np.cross(n, [1.0, 0.0, 0.0] if abs(n[0]) < 0.9 else [0.0, 1.0, 0.0])
    perp /= np.linalg.norm(perp)
    m = centre + a * perp + min(1.0, 0.5 * a / math.sqrt(3 * 0.2**2)) * np.asarray(start)
    W = np.zeros((3, 21))
    W[0, 0] = W[1, 0] = 0.0  # spheres
    W[0, 4], W[1, 1:4], W[1, 4] = r1, c2, r2
    x = np.array(pk._nearest_on(W, 2, *m, 1.0))  # scale: the start is within 0.35
    q = m - centre
    q -= (q @ n) * n
    nearest = centre + a * q / np.linalg.norm(q)
    assert abs(np.linalg.norm(x) - r1) < 1e-9 and abs(np.linalg.norm(x - c2) - r2) < 1e-9
    assert np.allclose(x, nearest, atol=1e-6)
