"""Closed surfaces of a generated sample built from its particles, not from its voxels.

The voxel surface of a sample lies half a grid step outside the void points, with
chamfers, and misses every void thinner than the grid: on the default sample it
encloses 20 % less than the void it came from. Here the phase (void or matter of the
window) is decided exactly at the points of a grid finer than the sample's (default
twice as fine), the package's binary marching cubes gives the closed, consistently
oriented topology (:func:`isa_data.mesh.surface_from_field`), and each vertex is then
moved from its edge midpoint to the exact crossing of the phase boundary along that
edge: the first sphere surface (or the window boundary) met walking from the edge's
phase end. Moving vertices along their edges keeps the surface closed; the enclosed
volume is that of the continuous geometry up to the chord error of the triangles and
the features smaller than the finer grid (tested: within 1 % of
:func:`isa_data.generator.geometry.void_fraction`).

Spheres only for now (the exact crossing along an edge is written for balls);
ellipsoid tables are refused with a clear error.
"""

from __future__ import annotations

import math

import numpy as np

from ..generator.geometry import Window, _in_window
from ..generator.particles import Particles
from .surface import TriangleMesh, surface_from_field, taubin_smooth

__all__ = ["particle_grid", "particle_surface", "particle_surface_mesh"]


def particle_grid(window: Window, spacing: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Grid axes (z, y, x), mm, of spacing ``spacing`` reaching just beyond the window.

    ``floor(L / spacing) + 2`` points centred on the window along each side L, so the
    outermost points lie outside it: every window boundary falls between grid points
    and is met by lattice edges, whose crossings are then placed exactly.

    Examples
    --------
    >>> z, y, x = particle_grid(Window.rectangle(1.0, 1.0, 1.0), 0.5)
    >>> x.tolist(), z.tolist()
    [[-0.75, -0.25, 0.25, 0.75], [-0.25, 0.25, 0.75, 1.25]]
    """
    if not np.isfinite(spacing) or spacing <= 0:
        raise ValueError(f"spacing = {spacing!r} must be a positive length in mm.")
    hx, hy = window.half_sides

    def axis(length: float) -> np.ndarray:
        n = int(math.floor(length / spacing + 1e-9)) + 2
        return (np.arange(n) - (n - 1) / 2.0) * spacing

    return window.height / 2.0 + axis(window.height), axis(2 * hy), axis(2 * hx)


def particle_surface(
    particles: Particles,
    window: Window,
    *,
    phase: str = "void",
    spacing: float = 0.2,
    threads: int | None = None,
) -> TriangleMesh:
    """Closed surface of the void (or matter) of a window, from a table of spheres.

    Parameters
    ----------
    particles : Particles
        Spheres, z from the window bottom (mm).
    window : Window
        The sample window; the phase is cut by its boundary (the surface is closed
        there, as the voxel surface is).
    phase : {"void", "matter"}
        ``"void"``: window outside every sphere; ``"matter"``: window inside some sphere.
    spacing : float
        Grid step of the phase decision and of the triangles, mm (default 0.2: twice
        the resolution of the default eps = 0.4 mm).
    threads : int, optional
        Worker threads (default: all CPUs); the mesh does not depend on it.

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
    from .._threads import resolve_threads, run_slabs
    from ..generator import _geometry_kernels as _gk
    from ..generator.sampling import sample_spheres

    if not isinstance(particles, Particles):
        raise ValueError(
            f"particles must be a Particles table; got {type(particles).__name__} "
            "(use Particles.from_variables(ds))."
        )
    if not isinstance(window, Window):
        raise ValueError(f"window must be a Window; got {type(window).__name__}.")
    if phase not in ("void", "matter"):
        raise ValueError(f"phase = {phase!r} is not known; choose 'void' or 'matter'.")
    if not particles.is_spherical:
        raise ValueError(
            "meshes from particles need spheres; this table holds ellipsoids. Mesh the "
            "voxels instead (--from voxels)."
        )
    threads = resolve_threads(threads)
    z, y, x = particle_grid(window, float(spacing))
    h = float(spacing)
    p = _in_window(particles, window)
    matter = sample_spheres(z, y, x, p.centres, p.a, threads=threads)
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
    mesh = surface_from_field(
        field, spacing_zyx=(h, h, h), origin_zyx=(z[0], y[0], x[0]), threads=threads
    )
    # Cell list of the spheres for the crossings: cells no smaller than an edge, so that
    # the cells of an edge's two ends hold every sphere that meets it.
    r = p.a
    cs = max(1.0, 2.0 * h)
    if len(p):
        c_lo = np.array([(p.x - r).min(), (p.y - r).min(), (p.z - r).min()])
        c_hi = np.array([(p.x + r).max(), (p.y + r).max(), (p.z + r).max()])
    else:
        c_lo, c_hi = np.zeros(3), np.ones(3)
    nc = np.maximum(np.ceil((c_hi - c_lo) / cs).astype(np.int64), 1)
    start, items = _gk.cell_lists_3d(p.x, p.y, p.z, r, c_lo, cs, nc)
    verts = mesh.vertices
    g_origin = np.array([x[0], y[0], z[0]])
    g_step = np.array([h, h, h])
    run_slabs(
        lambda a, b: _gk.place_vertices(
            a, b, verts, field, g_origin, g_step, phase == "void", start, items,
            p.x, p.y, p.z, r, c_lo, cs, nc, window.height, window.code, hx, hy,
        ),
        verts.shape[0], threads,
    )
    return mesh


def particle_surface_mesh(
    ds,
    phase: str = "void",
    *,
    refine: int = 2,
    spacing: float | None = None,
    smooth: int = 0,
    threads: int | None = None,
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
    smooth : int
        Taubin smoothing iterations after the exact placement (default 0; the
        vertices already lie on the surface, so smoothing is rarely wanted).
    threads : int, optional
        Worker threads.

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
    mesh = particle_surface(particles, window, phase=phase, spacing=float(spacing), threads=threads)
    return taubin_smooth(mesh, smooth)
