"""Closed surfaces of a generated sample built from its particles, not from its voxels.

The voxel surface of a sample lies half a grid step outside the void points, with
chamfers, and misses every void thinner than the grid: on the default sample it
encloses a fifth less than the void it came from. Here:

1. the phase (void or matter of the window) is decided exactly at the points of a grid
   finer than the sample's (default twice as fine), with points exactly on the flat
   faces of the window (:func:`particle_grid`);
2. (``warp=True``, the default) lattice points are moved into the gaps that no lattice
   edge sees: the void between touching spheres thinner than the grid lies inside edges
   whose two ends are matter, where marching cubes never cuts. The lower end of such an
   edge moves along it into the middle of the gap, and is void
   (:mod:`isa_data.mesh._warp_kernels`, which says which points may move). Points move
   less than a step along their lattice line, so the lattice's topology is unchanged;
3. the package's binary marching cubes (:func:`isa_data.mesh.surface_from_field`)
   gives the closed, consistently oriented topology, with void corners that touch only
   diagonally joined (the thin void wedges at the contacts of touching spheres stay
   connected instead of falling apart into bubbles: see :func:`_void_joined`);
4. each vertex is moved along its lattice edge (for a moved end, the segment between the
   two ends) from the midpoint to the exact crossing of the sphere surface or of the
   window boundary (for an edge crossed several times, to the point that keeps the
   edge's void length), and labelled with the surface it lies on. Vertices only move
   along their edges, so the surface stays closed; the void and matter surfaces share
   their interface;
5. (``split=True``, an option: ``isa-data mesh --split``) every edge of that mesh is
   split at a point of the true surface found from the edge alone, so that the two
   triangles sharing it agree and the mesh stays closed (:func:`_split_on_surface`):
   the midpoint moved onto the sphere of both ends (the chord's sagitta), or the point
   nearest the midpoint on the crease where the two surfaces of its ends meet (the
   circle of two spheres, of a sphere and a face, the rim of the disc; for two touching
   surfaces, as the spheres of a plane are, the contact point), kept only on the phase
   boundary and within an edge of the midpoint; else the plain midpoint. Four
   triangles for one.

Error budget of the straight lattice (``warp=False``; ``benchmarks/budget_mesh_particles.py``;
% of the continuous void of :func:`isa_data.generator.geometry.void_fraction`, default
100 x 60 mm core, seed 1, refine 2, h = 0.2 mm). Along every lattice line the mesh is
exact, so its error is the void no lattice edge sees plus what the triangles do between
the lines:

=====================================================  ===========  =======
term                                                   split=False  split
=====================================================  ===========  =======
(c) void inside edges whose two ends are matter (gaps     -1.20      -1.20
    thinner than h at contacts; -0.09 at the mantle)
(e) matter inside edges whose two ends are void           +0.13      +0.13
(a) chords on the spheres (exact: Omega r^3/3 - tet)      +2.55
(b, d) creases, contact wedges, window rims               -4.21
(a, b, d) all between the lattice lines                   -1.66      -0.24
lattice quadrature of the truth                           +0.00      +0.00
total, straight lattice                                   -2.73      -1.32
total, warped lattice (the default)                       -1.85      -0.69
=====================================================  ===========  =======

So on the straight lattice the 1 % target at refine 2 was out of reach of any mesh cut on
it: the void that no lattice edge sees is -1.20 % (-1.07 % net of (e)) before any
triangle is drawn (DC or EMC with exact normals cut the same edges). The warped lattice
moves 176,000 points into those gaps and brings the split mesh within 0.7 % (the
unsplit one to -1.85 %). That void falls as about h^1.8 on the straight lattice: at
refine 3 it is -0.56 % on the default core. On small cores the mantle's thin wedges weigh
more (20 x 8 mm cores, seeds 1 and 2, split: -4.2 and -3.2 % straight, -2.7 and -1.9 %
warped; 16 x 16 x 8 mm boxes: -0.23 and -0.01 % straight, +0.44 and +0.70 % warped, where
the lattice's own quadrature along the flat faces adds +1.6 %).
Resolved spheres: within 0.2 %; two spheres meeting on a crease: the error falls
threefold; two touching spheres: on the straight lattice most of the wedge thinner than h
around the contact (about 0.4 pi R h^2, R = r1 r2 / (r1 + r2)) stays lost; the warp
brings back 0 to 60 % of it for an isolated pair (a point beside an oblique gap has a
neighbour in it and stays), 92 % in a lattice of touching spheres. The voxel surface gives
-14 % on the default core and -40 to -60 % on small ones. About 2 to 3 % of the split
triangles (1 to 1.7 % of the area, small cores) face against their parent (2.0 to 2.7 %
straight, 2.3 to 3.0 % warped): small folds, more often at small marching-cubes
triangles; the enclosed volume (divergence theorem over a closed, consistently oriented
mesh) counts them with their sign. Those folds (a surface that crosses itself locally,
which many volume meshers refuse) and the four times larger file are why the split is an
option and not the default.

Spheres and ellipsoids: the crossing along an edge is a quadratic in the particle's
frame, and the phase at the grid points comes from the generator's own exact test
(:func:`isa_data.generator.sampling.sample_particles`).
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np

from ..generator.geometry import Window, _in_window
from ..generator.particles import Particles
from .surface import TriangleMesh, surface_from_field, taubin_smooth

__all__ = ["particle_grid", "particle_surface", "particle_surface_mesh"]

Progress = Callable[[str, int, int], None]


def particle_grid(window: Window, spacing: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Grid axes (z, y, x), mm, of step about ``spacing``, one point beyond the window.

    Along the flat sides of the window (always z; x and y for a rectangle) the step is
    ``L / ceil(L / spacing)``, so that points lie exactly on both faces: the surface
    then meets a face without the chamfer marching cubes cuts where a boundary falls
    between points (there the triangles of the outer layer are flat, of zero volume).
    Across a disc the step is ``spacing``, centred, and the mantle falls between points.

    Examples
    --------
    >>> z, y, x = particle_grid(Window.rectangle(1.0, 1.0, 1.0), 0.4)
    >>> np.round(x, 4).tolist(), np.round(z, 4).tolist()
    ([-0.8333, -0.5, -0.1667, 0.1667, 0.5, 0.8333], [-0.3333, 0.0, 0.3333, 0.6667, 1.0, 1.3333])
    """
    if not np.isfinite(spacing) or spacing <= 0:
        raise ValueError(f"spacing = {spacing!r} must be a positive length in mm.")
    hx, hy = window.half_sides

    def faces(lo: float, length: float) -> np.ndarray:
        n = max(1, int(math.ceil(length / spacing - 1e-9)))
        step = length / n
        out = lo + np.arange(-1, n + 2) * step
        out[1], out[-2] = lo, lo + length  # exactly on the faces
        return out

    def centred(length: float) -> np.ndarray:
        n = int(math.floor(length / spacing + 1e-9)) + 2
        return (np.arange(n) - (n - 1) / 2.0) * spacing

    z = faces(0.0, window.height)
    if window.kind == "disc":
        return z, centred(2 * hy), centred(2 * hx)
    return z, faces(-hy, 2 * hy), faces(-hx, 2 * hx)


def particle_surface(
    particles: Particles,
    window: Window,
    *,
    phase: str = "void",
    spacing: float = 0.2,
    split: bool = False,
    warp: bool = True,
    threads: int | None = None,
    progress: Progress | None = None,
) -> TriangleMesh:
    """Closed surface of the void (or matter) of a window, from a particle table.

    Parameters
    ----------
    particles : Particles
        Spheres or ellipsoids, z from the window bottom (mm).
    window : Window
        The sample window; the phase is cut by its boundary (the surface is closed
        there, as the voxel surface is).
    phase : {"void", "matter"}
        ``"void"``: window outside every sphere; ``"matter"``: window inside some sphere.
    spacing : float
        Grid step of the phase decision and of the triangles, mm (default 0.2: twice
        the resolution of the default eps = 0.4 mm).
    split : bool
        Split every edge at a point of the surface (its sphere, or the crease where two
        surfaces meet: :func:`_split_on_surface`), four triangles for one, with 2 to
        3 % of them folded; default False: the marching-cubes triangles with exact
        vertices.
    warp : bool
        Move lattice points into the gaps no lattice edge sees (default True: on the
        default core at refine 2 the void error falls from -1.32 % to -0.69 % with the
        split, from -2.73 % to -1.85 % without, for about 1.5 times the time); False:
        the straight lattice.
    threads : int, optional
        Worker threads (default: all CPUs); the mesh does not depend on it.
    progress : callable, optional
        ``progress(stage, done, total)`` at the start of every step (``"particle mesh:
        sampling the phase"``, ... ``"particle mesh: done"`` with done = total); the
        default sample takes about 10 to 15 s.

    Returns
    -------
    TriangleMesh
        Closed, outward-oriented surface, vertices (x, y, z) in mm.

    Examples
    --------
    >>> import numpy as np
    >>> from isa_data.generator.particles import Particles
    >>> p = Particles.spheres(np.zeros(1), np.zeros(1), np.full(1, 2.0), np.full(1, 1.5))
    >>> m = particle_surface(p, Window.rectangle(4.0, 4.0, 4.0), phase="matter")
    >>> m.is_closed(), abs(m.volume / (4 / 3 * np.pi * 1.5**3) - 1) < 0.01
    (True, True)
    """
    from .._threads import resolve_threads

    if not isinstance(particles, Particles):
        raise ValueError(
            f"particles must be a Particles table; got {type(particles).__name__} "
            "(use Particles.from_variables(ds))."
        )
    if not isinstance(window, Window):
        raise ValueError(f"window must be a Window; got {type(window).__name__}.")
    if phase not in ("void", "matter"):
        raise ValueError(f"phase = {phase!r} is not known; choose 'void' or 'matter'.")
    threads = resolve_threads(threads)
    z, y, x = particle_grid(window, float(spacing))
    _check_memory(z.size * y.size * x.size, float(spacing), split)
    steps = ["sampling the phase"] + (["warping the lattice"] if warp else []) + [
        "marching cubes", "placing the vertices"] + (["splitting the edges"] if split else [])

    def step(name: str) -> None:
        if progress is not None:
            progress(f"particle mesh: {name}", steps.index(name) if name in steps
                     else len(steps), len(steps))

    mesh, labels, geometry = _placed_surface(particles, window, phase, float(spacing), threads,
                                             warp, step)
    if split:
        step("splitting the edges")
        mesh = _split_on_surface(mesh, labels, geometry, threads)
    step("done")
    return mesh


def _particle_cells(p: Particles, h: float):
    """Cell list of the particles for the crossings on a grid of step h: (start, items,
    origin, cell size, cells per axis). Cells are no smaller than two edges, so that the
    cells of an edge's two ends hold every particle that meets it."""
    from ..generator import _geometry_kernels as _gk

    r = p.bounding_radius
    cs = max(1.0, 2.0 * h)
    if len(p):
        c_lo = np.array([(p.x - r).min(), (p.y - r).min(), (p.z - r).min()])
        c_hi = np.array([(p.x + r).max(), (p.y + r).max(), (p.z + r).max()])
    else:
        c_lo, c_hi = np.zeros(3), np.ones(3)
    nc = np.maximum(np.ceil((c_hi - c_lo) / cs).astype(np.int64), 1)
    start, items = _gk.cell_lists_3d(p.x, p.y, p.z, r, c_lo, cs, nc)
    return start, items, c_lo, cs, nc


def _void_of(matter_field: np.ndarray, section: np.ndarray, inside_z: np.ndarray) -> np.ndarray:
    void = np.logical_not(matter_field)
    void &= section[None, :, :]
    void[~inside_z] = False
    return void


def _hidden_gap_moves(void, g_origin, g_step, parts, rb, cells, win, threads):
    """(linear index, axis, distance) of every lattice point moved into a hidden gap:
    the lower end of each edge that holds void while both its ends are outside it,
    moved along that edge to the middle of its widest void interval (the edge of the
    widest void when a point has several). Sorted by index; see
    :mod:`isa_data.mesh._warp_kernels`."""
    from .._threads import map_slabs, run_slabs
    from . import _warp_kernels as _wk

    n = parts[0].size
    min_len = 1e-6 * float(g_step.min())
    args = (void, g_origin, g_step, min_len, cells[0], cells[1], *parts, rb, *cells[2:], *win)
    found = map_slabs(lambda a, b: _wk.hidden_gaps(a, b, *args), n, threads,
                      4 * threads if threads > 1 else 1)
    idx, axis, t, length = (np.concatenate([f[q] for f in found]) for q in range(4))
    if idx.size == 0:
        return idx, axis, t
    geo = (g_origin, g_step, min_len, cells[0], cells[1], *parts, *cells[2:], *win)

    def hiding(i, ax, tt, moved, mv):
        keep = np.empty(i.size, bool)
        run_slabs(lambda a, b: _wk.keep_moves(a, b, keep, i, ax, tt, void, moved, *mv, *geo),
                  i.size, threads)
        return keep

    # One move a point: its widest gap (ties: the lowest axis), whatever the order found.
    order = np.lexsort((axis, -length, idx))
    idx_s = idx[order]
    first = np.ones(idx.size, bool)
    first[1:] = idx_s[1:] != idx_s[:-1]
    keep = order[first]
    idx, axis, t = idx[keep], axis[keep], t[keep]
    # A moved point's neighbours are all outside the void (see hidden_gaps); two moved
    # neighbours with matter between them would lose it (no vertex): neither moves.
    moved = np.zeros(void.shape, bool)
    moved.reshape(-1)[idx] = True
    k = hiding(idx, axis, t, moved, (idx, axis, t))
    return idx[k], axis[k], t[k]


def _placed_surface(particles: Particles, window: Window, phase: str, h: float, threads: int,
                    warp: bool = True, step: Callable[[str], None] = lambda name: None):
    """Marching cubes with exact vertices; also each vertex's surface label (particle
    index into the window's particles, or a window part: ``_geometry_kernels.LABEL_*``)
    and the geometry tuple of :func:`_split_on_surface`."""
    from .._threads import run_slabs
    from ..generator import _geometry_kernels as _gk
    from ..generator.sampling import sample_particles
    from . import _warp_kernels as _wk

    z, y, x = particle_grid(window, h)
    p = _in_window(particles, window)
    step("sampling the phase")
    matter = sample_particles(z, y, x, p, threads=threads)
    hx, hy = window.half_sides
    if window.kind == "disc":
        section = x[None, :] ** 2 + y[:, None] ** 2 <= hx * hx
    else:
        section = (np.abs(x)[None, :] <= hx) & (np.abs(y)[:, None] <= hy)
    inside_z = (z >= 0.0) & (z <= window.height)
    if phase == "void":
        np.logical_not(matter, out=matter)  # in place: one field of the fine grid
    field = matter
    field &= section[None, :, :]
    field[~inside_z] = False
    if not field.any():
        raise ValueError(f"the {phase} phase has no point on the {h} mm grid; nothing to mesh.")
    spacing_zyx = (z[2] - z[1], y[2] - y[1], x[2] - x[1])
    cells = _particle_cells(p, h)
    start, items, c_lo, cs, nc = cells
    r = p.bounding_radius
    cos, sin = np.cos(p.angle), np.sin(p.angle)
    g_origin = np.array([x[0], y[0], z[0]])
    g_step = np.array(spacing_zyx[::-1])
    parts = (p.x, p.y, p.z, p.a, p.b, p.c, cos, sin, p.is_spherical)
    win = (window.height, window.code, hx, hy)
    moves = None
    if warp and len(p):
        step("warping the lattice")
        void = field if phase == "void" else _void_of(field, section, inside_z)
        moves = _hidden_gap_moves(void, g_origin, g_step, parts, r, cells, win, threads)
        del void
        field.reshape(-1)[moves[0]] = phase == "void"
    grid = {"spacing_zyx": spacing_zyx, "origin_zyx": (z[0], y[0], x[0]), "threads": threads}
    step("marching cubes")
    if phase == "matter":
        mesh = surface_from_field(field, **grid)
    else:
        mesh = _void_joined(field, (x, y, z), grid)
    verts = mesh.vertices
    labels = np.empty(verts.shape[0], np.int32)
    step("placing the vertices")
    warped = mids = None
    if moves is not None and moves[0].size:
        moved = np.zeros(field.shape, bool)
        moved.reshape(-1)[moves[0]] = True
        flag = np.empty(verts.shape[0], bool)
        run_slabs(lambda a, b: _wk.warped_vertices(a, b, verts, g_origin, g_step, moved, flag),
                  verts.shape[0], threads)
        warped = np.flatnonzero(flag)
        mids = verts[warped]
    run_slabs(
        lambda a, b: _gk.place_vertices(
            a, b, verts, field, g_origin, g_step, phase == "void", start, items,
            *parts, c_lo, cs, nc, window.height, window.code, hx, hy, labels,
        ),
        verts.shape[0], threads,
    )
    if warped is not None and warped.size:
        run_slabs(
            lambda a, b: _wk.place_warped(
                a, b, warped, mids, verts, labels, field, g_origin, g_step, phase == "void",
                moved, *moves, start, items, *parts, c_lo, cs, nc, *win,
            ),
            warped.size, threads,
        )
    geometry = (start, items, p.x, p.y, p.z, p.a, p.b, p.c, cos, sin, p.is_spherical,
                c_lo, cs, nc, window.code, window.height, hx, hy)
    return mesh, labels, geometry


def _split_on_surface(mesh: TriangleMesh, labels: np.ndarray, geometry, threads: int
                      ) -> TriangleMesh:
    """Every edge split at a point of the true surface: four triangles for each one.

    The marching-cubes triangles are chords of the spheres (they add void of about
    0.47 (h/r)^2 of each sphere's volume) and cut across the creases where two
    spheres (or a sphere and the window) meet, the void wedge's tip lost along
    every crease. Each edge gets one new vertex that depends on the edge alone (its two
    ends and the surfaces they lie on), so the two triangles sharing it agree and the
    mesh stays closed and consistently oriented: on the one surface of both ends (the
    chord's sagitta removed), or on the crease of the two surfaces nearest the edge's
    midpoint (see :mod:`isa_data.mesh._particle_kernels`). Both errors fall about
    fourfold; what is left is the void thinner than the grid between grid points.
    """
    from .._threads import map_slabs, run_slabs
    from . import _particle_kernels as _pk

    v, f = mesh.vertices, mesh.faces
    nv = v.shape[0]
    ptr, nbr = _pk.edge_table(f, nv)
    ne = int(ptr[-1])
    if 2 * ne != 3 * f.shape[0]:
        raise RuntimeError("the marching-cubes surface is not closed; please report this.")
    if nv + ne >= 2**31:
        raise ValueError("the split surface has over 2**31 vertices; use split=False or a "
                         "coarser grid.")
    out = np.empty((nv + ne, 3), np.float64)
    out[:nv] = v
    run_slabs(lambda a, b: _pk.edge_points(a, b, ptr, nbr, v, labels, out[nv:], *geometry),
              nv, threads)
    faces = np.empty((4 * f.shape[0], 3), np.int32)
    bad = sum(map_slabs(lambda a, b: _pk.split_faces(a, b, f, ptr, nbr, nv, faces),
                        f.shape[0], threads, 4 * threads))
    if bad:
        raise RuntimeError(f"{bad} faces have an edge without its twin; please report this.")
    return TriangleMesh(out, faces)


#: Peak bytes per fine-grid point: phase fields and the marching cubes' edge numbers
#: (15), and the mesh itself (measured on the warped lattice: +1.69 GiB for the 76.7 M
#: points of the default sample at refine 2); with every edge split, four times the
#: triangles and the edge table (measured +3.01 GiB: 42 bytes per point).
_BYTES_PER_POINT = 24
_BYTES_PER_POINT_SPLIT = 42


def _check_memory(points: int, spacing: float, split: bool = False) -> None:
    from .. import params

    need = points * (_BYTES_PER_POINT_SPLIT if split else _BYTES_PER_POINT)
    available = params._available_memory()
    if need > available:
        raise ValueError(
            f"a particle mesh on a {spacing:g} mm grid ({points:,} points) needs about "
            f"{need / 2**30:.1f} GiB but {available / 2**30:.1f} GiB is available; use a "
            "coarser grid (a smaller --refine), no split (leave out --split) or a smaller sample."
        )


def _void_joined(void: np.ndarray, axes, grid) -> TriangleMesh:
    """Surface of the void with void corners touching diagonally joined, not separated.

    The package's marching cubes separates phase corners that touch only diagonally.
    For the void of a packing that is the wrong way round: the void between two
    touching spheres is a wedge thinner than any grid near the contact, and its points
    meet only diagonally; separated, each becomes a small closed bubble and the wedge
    loses most of its volume. Meshing the complement (matter and the outside of the
    window) with the same rule joins them. The complement's surface has one more piece,
    around the grid's outer layer (all outside the window), which is dropped; the
    orientation is then flipped so that the normals point out of the void. Matter and
    void surfaces then share the same interface, with opposite orientation.
    """
    comp = np.logical_not(void)
    mesh = surface_from_field(comp, **grid)
    del comp
    v, f = mesh.vertices, mesh.faces
    tol = 1e-6 * grid["spacing_zyx"][0]
    outer = np.zeros(v.shape[0], bool)
    for a, ax in enumerate(axes):  # vertices half a step beyond the outermost points
        outer |= (v[:, a] < ax[0] - tol) | (v[:, a] > ax[-1] + tol)
    keep_face = ~outer[f].any(axis=1)
    new_index = np.cumsum(~outer) - 1
    faces = new_index[f[keep_face]].astype(f.dtype)
    faces[:, [1, 2]] = faces[:, [2, 1]]  # outward from the void
    return TriangleMesh(np.ascontiguousarray(v[~outer]), np.ascontiguousarray(faces))


def particle_surface_mesh(
    ds,
    phase: str = "void",
    *,
    refine: int = 2,
    spacing: float | None = None,
    split: bool = False,
    warp: bool = True,
    smooth: int = 0,
    threads: int | None = None,
    progress: Progress | None = None,
) -> TriangleMesh:
    """Closed surface of one phase of a generated sample, from its particle table.

    Parameters
    ----------
    ds : xarray.Dataset
        A generated sample with its particle table (``particle_x/y/z/r``) and
        ``isa_params`` (the window).
    phase : {"void", "matter"}
        Phase to mesh.
    refine : int
        The mesh grid is ``refine`` times finer than the sample's horizontal grid
        (default 2). Ignored when ``spacing`` is given.
    spacing : float, optional
        Grid step of the mesh, mm.
    split : bool
        Split every edge at a point of the true surface (default False; four times the
        triangles, 2 to 3 % of them folded; on the default core at refine 2 the void
        within 0.7 % of the continuous one, against -1.85 % without): see
        :func:`particle_surface`.
    warp : bool
        Move lattice points into the gaps no lattice edge sees (default True); see
        :func:`particle_surface`.
    smooth : int
        Taubin smoothing iterations after the exact placement (default 0; the
        vertices already lie on the surface, so smoothing is rarely wanted).
    threads : int, optional
        Worker threads.
    progress : callable, optional
        ``progress(stage, done, total)``: the steps of :func:`particle_surface`, then the
        smoothing.

    Returns
    -------
    TriangleMesh

    Examples
    --------
    >>> import isa_data
    >>> ds = isa_data.generate(isa_data.ISAParams(diameter=8, height=3, eps=0.5), seed=1)
    >>> m = particle_surface_mesh(ds, "void")
    >>> m.is_closed()
    True
    """
    particles = Particles.from_variables(ds)
    window = Window.from_attrs(ds.attrs)
    if spacing is None:
        if isinstance(refine, bool) or not isinstance(refine, int) or refine < 1:
            raise ValueError(f"refine = {refine!r} must be a whole number >= 1.")
        if ds.sizes.get("x", 0) < 2:
            raise ValueError("the sample's grid has one point across; give spacing= in mm.")
        eps = float(abs(ds["x"].values[1] - ds["x"].values[0]))
        spacing = eps / refine
    mesh = particle_surface(particles, window, phase=phase, spacing=float(spacing), split=split,
                            warp=warp, threads=threads, progress=progress)
    return taubin_smooth(mesh, smooth, progress=progress)
