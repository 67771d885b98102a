"""Specification of the warped lattice of the particle meshes (isa_data.mesh._warp_kernels).

Truth: the exact void of touching spheres that lie inside a box (the box minus the spheres'
volumes), an exact brute-force test of every moved point, the rules a move must keep, and
the invariants of the straight lattice (closed meshes, void + matter = window, thread
independence).
"""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import isa_data
from isa_data.cli import main
from isa_data.generator.geometry import Window, _in_window, void_fraction
from isa_data.generator.particles import Particles
from isa_data.generator.sampling import sample_particles
from isa_data.mesh import export_mesh, particle_surface, particle_surface_mesh
from isa_data.mesh.particles import (
    _hidden_gap_moves,
    _particle_cells,
    _void_of,
    particle_grid,
)


def _moves(p: Particles, w: Window, h: float, threads: int = 2):
    """The moves of the lattice of step h, with the grid and its void field."""
    q = _in_window(p, w)
    z, y, x = particle_grid(w, h)
    hx, hy = w.half_sides
    if w.kind == "disc":
        section = x[None, :] ** 2 + y[:, None] ** 2 <= hx * hx
    else:
        section = (np.abs(x)[None, :] <= hx) & (np.abs(y)[:, None] <= hy)
    inside_z = (z >= 0.0) & (z <= w.height)
    void = _void_of(sample_particles(z, y, x, q), section, inside_z)
    g_origin = np.array([x[0], y[0], z[0]])
    g_step = np.array([x[2] - x[1], y[2] - y[1], z[2] - z[1]])
    parts = (q.x, q.y, q.z, q.a, q.b, q.c, np.cos(q.angle), np.sin(q.angle), q.is_spherical)
    cells = _particle_cells(q, h)
    win = (w.height, w.code, hx, hy)
    moves = _hidden_gap_moves(void, g_origin, g_step, parts, q.bounding_radius, cells, win,
                              threads)
    return moves, (z, y, x), void, q


def _tilted_touching_spheres(r: float, side: float, tilt: float) -> Particles:
    """A simple cubic packing of touching spheres of radius r, turned by ``tilt`` about z
    and about x, keeping the spheres that lie wholly inside the box [-side/2, side/2]^2 x
    [0, side]: its void is the box minus their volumes, exactly."""
    ax = np.arange(-6, 7) * 2 * r
    c = np.stack(np.meshgrid(ax, ax, ax, indexing="ij"), -1).reshape(-1, 3)
    cz, sz = math.cos(tilt), math.sin(tilt)
    cx, sx = math.cos(0.6 * tilt), math.sin(0.6 * tilt)
    rot = np.array([[cz, -sz, 0], [sz, cz, 0], [0, 0, 1]]) @ np.array(
        [[1, 0, 0], [0, cx, -sx], [0, sx, cx]])
    c = c @ rot.T + np.array([0.0, 0.0, side / 2]) + 0.137
    inside = (np.abs(c[:, 0]) <= side / 2 - r) & (np.abs(c[:, 1]) <= side / 2 - r) & (
        c[:, 2] >= r) & (c[:, 2] <= side - r)
    c = c[inside]
    return Particles.spheres(c[:, 0], c[:, 1], c[:, 2], np.full(len(c), r))


def hidden_void(p: Particles, w: Window, h: float) -> float:
    """Independent reference (numpy, spheres in a box): the void that lies inside lattice
    edges whose two ends are outside the void, in the lattice's quadrature (a third of
    each edge's void length times the cross section of its line, as every axis counts
    the volume once); the straight lattice's mesh cannot see it."""
    z, y, x = particle_grid(w, h)
    hx, hy = w.half_sides
    zz, yy, xx = np.meshgrid(z, y, x, indexing="ij")
    pts = np.stack([xx, yy, zz], -1)
    c = np.stack([p.x, p.y, p.z], 1)
    r = p.a
    inside = ((np.abs(xx) <= hx) & (np.abs(yy) <= hy) & (zz >= 0) & (zz <= w.height))
    in_ball = (((pts[..., None, :] - c) ** 2).sum(-1) <= r**2).any(-1)
    void = inside & ~in_ball
    steps = (x[2] - x[1], y[2] - y[1], z[2] - z[1])
    limits = (hx, hy)
    total = 0.0
    for a in range(3):
        lower = [slice(None)] * 3
        upper = [slice(None)] * 3
        lower[2 - a] = slice(0, -1)
        upper[2 - a] = slice(1, None)
        both = ~void[tuple(lower)] & ~void[tuple(upper)]
        q = pts[tuple(lower)][both]
        lo = np.zeros(len(q))
        hi = np.full(len(q), steps[a])
        for b in range(3):  # the part of the edge inside the window
            lim_lo, lim_hi = (-limits[b], limits[b]) if b < 2 else (0.0, w.height)
            if b == a:
                lo = np.maximum(lo, lim_lo - q[:, b])
                hi = np.minimum(hi, lim_hi - q[:, b])
            else:
                hi = np.where((q[:, b] >= lim_lo) & (q[:, b] <= lim_hi), hi, -1.0)
        d = q[:, None, :] - c
        along = d[:, :, a]
        w2 = r**2 - ((d**2).sum(-1) - along**2)
        sq = np.sqrt(np.maximum(w2, 0.0))
        s = np.clip(np.where(w2 >= 0, -along - sq, np.inf), lo[:, None], hi[:, None])
        e = np.clip(np.where(w2 >= 0, -along + sq, -np.inf), lo[:, None], hi[:, None])
        order = np.argsort(s, 1)
        s = np.take_along_axis(s, order, 1)
        e = np.take_along_axis(e, order, 1)
        reached = np.maximum.accumulate(np.concatenate([lo[:, None], e], 1), 1)[:, :-1]
        covered = np.maximum(0.0, e - np.maximum(s, reached)).sum(1)
        length = np.maximum(hi - lo, 0.0) - covered
        total += length.sum() * steps[(a + 1) % 3] * steps[(a + 2) % 3] / 3.0
    return float(total)


def test_warp_recovers_part_of_the_hidden_gaps_of_touching_spheres():
    """Touching spheres of radius 0.8 mm at h = 0.2, their contacts in every direction: the
    warp adds back the void that the straight lattice missed inside its edges, as the
    independent reference counts it, to within half of it (measured: 92 % of it, 72 % with
    the split)."""
    side, r = 8.0, 0.8
    p = _tilted_touching_spheres(r, side, 0.3)
    w = Window.rectangle(side, side, side)
    hidden = hidden_void(p, w, 0.2)
    assert len(p) > 60 and hidden > 0.3
    for split in (False, True):
        straight = particle_surface(p, w, phase="void", spacing=0.2, split=split, warp=False)
        warped = particle_surface(p, w, phase="void", spacing=0.2, split=split)
        assert warped.is_closed()
        gain = warped.volume - straight.volume
        assert 0.5 * hidden < gain < 1.5 * hidden


def test_moved_points_are_void_and_keep_the_rules():
    """Every moved point: moved forward along its axis by less than a step, into the
    void of the window (exact brute-force test over every particle), from a point
    outside the void whose six neighbours are outside it too, never on the outer layer."""
    ds = isa_data.generate(isa_data.ISAParams(diameter=12, height=5), seed=2)
    p, w = Particles.from_variables(ds), Window.from_attrs(ds.attrs)
    (idx, axis, t), (z, y, x), void, q = _moves(p, w, 0.2)
    assert idx.size > 100
    assert np.all(np.diff(idx) > 0)  # one move a point, sorted
    nz, ny, nx = void.shape
    i, j, k = idx % nx, (idx // nx) % ny, idx // (nx * ny)
    step = np.array([x[2] - x[1], y[2] - y[1], z[2] - z[1]])
    assert np.all((t > 0) & (t < step[axis]))
    assert np.all((i > 0) & (j > 0) & (k > 0) & (i < nx - 1) & (j < ny - 1) & (k < nz - 1))
    assert not void[k, j, i].any()
    for a, d in ((0, 1), (0, -1), (1, 1), (1, -1), (2, 1), (2, -1)):
        shift = [0, 0, 0]
        shift[a] = d
        assert not void[k + shift[2], j + shift[1], i + shift[0]].any()
    pos = np.stack([x[i], y[j], z[k]], 1)
    pos[np.arange(idx.size), axis] += t
    d2 = ((pos[:, None, 0] - q.x) ** 2 + (pos[:, None, 1] - q.y) ** 2
          + (pos[:, None, 2] - q.z) ** 2)
    assert np.all(d2.min(axis=1) > (q.a**2)[d2.argmin(axis=1)])  # outside every sphere
    assert np.all(np.sqrt((pos[:, None, 0] - q.x) ** 2 + (pos[:, None, 1] - q.y) ** 2
                          + (pos[:, None, 2] - q.z) ** 2) > q.a)
    hx, _ = w.half_sides
    assert np.all(pos[:, 0] ** 2 + pos[:, 1] ** 2 <= hx * hx)
    assert np.all((pos[:, 2] >= 0) & (pos[:, 2] <= w.height))


def test_moves_and_meshes_do_not_depend_on_the_threads():
    ds = isa_data.generate(isa_data.ISAParams(domain="rectangle", width=8, length=8,
                                              height=4), seed=1)
    p, w = Particles.from_variables(ds), Window.from_attrs(ds.attrs)
    one, _, _, _ = _moves(p, w, 0.2, threads=1)
    three, _, _, _ = _moves(p, w, 0.2, threads=3)
    for a, b in zip(one, three, strict=True):
        np.testing.assert_array_equal(a, b)
    m1 = particle_surface(p, w, spacing=0.2, split=True, threads=1)
    m3 = particle_surface(p, w, spacing=0.2, split=True, threads=3)
    np.testing.assert_array_equal(m1.vertices, m3.vertices)
    np.testing.assert_array_equal(m1.faces, m3.faces)


@pytest.mark.parametrize("kind", ["disc", "rectangle"])
def test_warped_void_and_matter_share_their_interface(kind):
    """On the warped lattice, as on the straight one, the void and matter surfaces share
    their interface: on a box they enclose the window exactly (to rounding). In a disc the
    straight lattice cuts the mantle between grid points; points moved into the wedges at
    the mantle bring both closer to the window. The warp adds void, split or not (on so
    small a box the lattice's own quadrature error along the flat faces, about +1.6 %,
    outweighs the void it misses, so "closer to the continuous void" is not the test)."""
    if kind == "disc":
        prm = isa_data.ISAParams(diameter=10, height=4)
    else:
        prm = isa_data.ISAParams(domain="rectangle", width=10, length=10, height=4)
    ds = isa_data.generate(prm, seed=4)
    f = void_fraction(Particles.from_variables(ds), Window.from_attrs(ds.attrs),
                      line_spacing=0.05)
    total = {}
    for warp in (False, True):
        void = particle_surface_mesh(ds, "void", warp=warp)
        matter = particle_surface_mesh(ds, "matter", warp=warp)
        assert void.is_closed() and matter.is_closed()
        total[warp] = void.volume + matter.volume
    if kind == "rectangle":
        assert total[True] == pytest.approx(f.window_volume, rel=1e-9)
    else:
        assert total[False] <= total[True] <= f.window_volume
    for split in (False, True):
        straight, warped = (particle_surface_mesh(ds, "void", split=split, warp=warp).volume
                            for warp in (False, True))
        assert warped > straight


def _true_void_near_moves(p: Particles, w: Window, h: float, fine: int = 8) -> float:
    """The exact void (midpoint rule on a grid ``fine`` times finer, spheres) of the lattice
    cells that a move can change: those with a moved point, before or after its move, as a
    corner."""
    (idx, axis, _), (z, y, x), void, _ = _moves(p, w, h)
    _, ny, nx = void.shape
    cells = set()
    for lin, a in zip(idx.tolist(), axis.tolist(), strict=True):
        i, j, k = lin % nx, (lin // nx) % ny, lin // (nx * ny)
        for up in (0, 1):
            ci, cj, ck = i + up * (a == 0), j + up * (a == 1), k + up * (a == 2)
            for di in (-1, 0):
                for dj in (-1, 0):
                    for dk in (-1, 0):
                        cells.add((ci + di, cj + dj, ck + dk))
    c = np.stack([p.x, p.y, p.z], 1)
    u = (np.arange(fine) + 0.5) / fine
    sub = np.stack(np.meshgrid(u, u, u, indexing="ij"), -1).reshape(-1, 3)
    hx, hy = w.half_sides
    total = 0.0
    for i, j, k in cells:
        lo = np.array([x[i], y[j], z[k]])
        size = np.array([x[i + 1] - x[i], y[j + 1] - y[j], z[k + 1] - z[k]])
        q = lo + sub * size
        inside = (np.abs(q[:, 0]) <= hx) & (np.abs(q[:, 1]) <= hy) & (q[:, 2] >= 0) & (
            q[:, 2] <= w.height)
        free = ~((((q[:, None, :] - c) ** 2).sum(-1) <= p.a**2).any(1))
        total += (inside & free).mean() * size.prod()
    return total


@settings(max_examples=15, deadline=None)
@given(
    r1=st.floats(1.0, 2.5), r2=st.floats(1.0, 2.5), gap=st.floats(0.0, 0.1),
    theta=st.floats(0.0, math.pi), phi=st.floats(0.0, 2 * math.pi),
)
def test_two_near_touching_spheres_mesh_closed_and_never_over(r1, r2, gap, theta, phi):
    """Two spheres a gap apart (0: touching) in any direction, inside a box: the warped
    meshes are closed, void + matter is the box, and the void the warp adds is at most
    the true void of the cells its moves change (it may exceed the void inside the edges,
    :func:`hidden_void`: the straight mesh also cuts off void of the contact wedge between
    the lattice lines, which the moved points bring back)."""
    n = np.array([math.sin(theta) * math.cos(phi), math.sin(theta) * math.sin(phi),
                  math.cos(theta)])
    d = r1 + r2 + gap
    c1 = -n * d * r1 / (r1 + r2) + np.array([0.013, -0.021, 4.0])
    c2 = c1 + n * d
    p = Particles.spheres(np.array([c1[0], c2[0]]), np.array([c1[1], c2[1]]),
                          np.array([c1[2], c2[2]]), np.array([r1, r2]))
    w = Window.rectangle(8.0, 8.0, 8.0)
    void = particle_surface(p, w, phase="void", spacing=0.2)
    matter = particle_surface(p, w, phase="matter", spacing=0.2)
    straight = particle_surface(p, w, phase="void", spacing=0.2, warp=False)
    assert void.is_closed() and matter.is_closed()
    assert void.volume + matter.volume == pytest.approx(512.0, rel=1e-9)
    gain = void.volume - straight.volume
    assert gain >= -1e-9
    if gain > 1e-9:
        assert gain <= _true_void_near_moves(p, w, 0.2)


def test_no_warp_option_of_the_cli_and_export(tmp_path, capsys):
    ds = isa_data.generate(isa_data.ISAParams(diameter=8, height=3), seed=1)
    path = tmp_path / "s.nc"
    isa_data.io.save(ds, path)
    for flag, warp in (([], True), (["--no-warp"], False)):
        out = tmp_path / f"v{int(warp)}.stl"
        assert main(["mesh", str(path), "-o", str(out), "--from", "particles", *flag]) == 0
        ref = tmp_path / f"r{int(warp)}.stl"
        export_mesh(ds, ref, source="particles", warp=warp)
        assert out.read_bytes() == ref.read_bytes()
    assert (tmp_path / "v0.stl").read_bytes() != (tmp_path / "v1.stl").read_bytes()
    code = main(["mesh", str(path), "-o", str(tmp_path / "x.stl"), "--from", "voxels",
                 "--no-warp"])
    assert code != 0
    assert "--no-warp applies to meshes from the particles" in capsys.readouterr().err
    with pytest.raises(ValueError, match="warp = False applies to meshes from the particles"):
        export_mesh(ds, tmp_path / "y.stl", source="voxels", warp=False)


def test_warp_on_ellipsoids_closed_and_adds_void():
    """Ellipsoid samples (aspect ratio 2) take the same warp: the meshes stay closed, void
    and matter still enclose the box, and the warp adds void (measured, split: -0.90 % ->
    +0.92 % on this small box, whose lattice over-counts along the flat faces; -2.17 % ->
    -0.39 % on a 12 x 12 x 6 mm one, -7.1 % -> -4.7 % on a 16 x 6 mm core)."""
    prm = isa_data.ISAParams(domain="rectangle", width=10, length=10, height=4,
                             shape="ellipse", aspect_ratio=2.0)
    ds = isa_data.generate(prm, seed=1)
    f = void_fraction(Particles.from_variables(ds), Window.from_attrs(ds.attrs),
                      line_spacing=0.05)
    straight = particle_surface_mesh(ds, "void", split=True, warp=False)
    warped = particle_surface_mesh(ds, "void", split=True)
    matter = particle_surface_mesh(ds, "matter")
    void = particle_surface_mesh(ds, "void")
    assert warped.is_closed() and matter.is_closed()
    assert void.volume + matter.volume == pytest.approx(f.window_volume, rel=1e-9)
    assert warped.volume > straight.volume


def test_particle_mesh_reports_its_steps(tmp_path, capsys):
    ds = isa_data.generate(isa_data.ISAParams(diameter=8, height=3), seed=1)
    seen = []
    particle_surface_mesh(ds, split=True, progress=lambda *a: seen.append(a))
    assert [s for s, _, _ in seen] == [
        "particle mesh: " + name for name in ("sampling the phase", "warping the lattice",
                                              "marching cubes", "placing the vertices",
                                              "splitting the edges", "done")]
    assert [d for _, d, _ in seen] == [0, 1, 2, 3, 4, 5] and {t for *_, t in seen} == {5}
    seen.clear()
    particle_surface_mesh(ds, warp=False, progress=lambda *a: seen.append(a))
    assert [d for _, d, _ in seen] == [0, 1, 2, 3] and seen[-1][0] == "particle mesh: done"
    path = tmp_path / "s.nc"
    isa_data.io.save(ds, path)
    assert main(["mesh", str(path), "-o", str(tmp_path / "v.stl"), "--from", "particles"]) == 0
    assert "particle mesh: done: 4/4" in capsys.readouterr().err


@settings(max_examples=200, deadline=None)
@given(st.lists(st.tuples(st.floats(-0.5, 1.5), st.floats(1e-6, 1.0)), max_size=6),
       st.floats(0.0, 0.4), st.floats(0.6, 1.0))
def test_widest_gap_is_the_widest_uncovered_part(pairs, w0, w1):
    """The gap search's interval kernel against a brute-force sweep of the same intervals
    (of positive length, as the chords its callers pass are)."""
    from isa_data.mesh._warp_kernels import _widest_gap

    s = np.array([a for a, _ in pairs], float)
    e = np.array([a + b for a, b in pairs], float)
    g0, g1 = _widest_gap(s.copy(), e.copy(), len(pairs), w0, w1)
    # brute force: the uncovered pieces of [w0, w1] between all interval ends
    cuts = np.unique(np.clip(np.concatenate([[w0, w1], s, e]), w0, w1))
    best = 0.0
    run_start = None
    for a, b in itertools.pairwise(cuts):
        free = not np.any((s <= a) & (e >= b))
        if free and run_start is None:
            run_start = a
        if not free and run_start is not None:
            best = max(best, a - run_start)
            run_start = None
    if run_start is not None:
        best = max(best, cuts[-1] - run_start)
    assert g1 - g0 == pytest.approx(best, abs=1e-12)
    assert w0 <= g0 <= g1 <= w1
    mid = 0.5 * (g0 + g1)
    if g1 > g0:
        assert not np.any((s < mid) & (e > mid))  # the middle is uncovered
