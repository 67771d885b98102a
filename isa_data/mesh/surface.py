"""Watertight triangulated surfaces of a phase: marching cubes in mm, smoothing, decimation.

How closure is guaranteed: the phase field is padded with one layer of "not phase",
so the surface never runs into the edge of the grid and every component closes. On a
0/1 field every vertex is the midpoint of a lattice edge whose ends differ, and every
ambiguous cube face (phase on one diagonal) is a tie; it is resolved the same way in
both cubes sharing the face: phase points that touch only diagonally are separated,
as in the 6-connected labelling of voids (the complement is then 18-connected). The
result is a closed, consistently oriented 2-manifold with outward normals, checked by
:meth:`TriangleMesh.is_closed`; its closed pieces are one per 6-connected phase
component plus one per enclosed 18-connected cavity (tested).

Two engines give that surface. The default is this package's binary marching cubes:
a triangle table generated from the tie rule (:mod:`isa_data.mesh._mc_table`), numba
kernels that number the crossing edges and write the triangles slab by slab on
threads, about 8 times faster than scikit-image on the default sample. The other is
``skimage.measure.marching_cubes`` (Lewiner) run at a level just above 0.5, which
breaks the ties the same way, with vertices snapped back onto the edge midpoints.
Both have the same vertices; they may split a non-planar polygon into triangles
differently (volume and area agree within 1 %).

Geometry of the raw (unsmoothed) surface: its faces lie half a grid step outside the
outermost phase points, with 45-degree chamfers along edges. For an a x b x c box of
points on a unit grid the enclosed volume is exactly ``abc - (a+b+c)/2 + 2/3`` and
the area ``2[(a-1)(b-1) + (b-1)(c-1) + (c-1)(a-1)] + 2*sqrt(2)*(a+b+c-3) + sqrt(3)``
(tested). For a digitised sphere of radius R grid steps the volume is within about
1 % of 4/3 pi R^3 and the area some 3 to 9 % above 4 pi R^2 (the staircase);
Taubin smoothing brings the area within a few per cent.

Decimation (:func:`reduced_surface_from_field`) re-extracts the surface from the
phase resampled on a coarser grid, so that it too is closed by construction; quadric
edge collapse (tried with the fast-simplification package) left non-manifold edges
on real samples wherever two void channels nearly touch.
"""

from __future__ import annotations

import os
import struct
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import xarray as xr
from scipy import ndimage
from skimage.measure import marching_cubes

from ..io import atomic_path
from ..schema import spacing
from . import _kernels as _k
from ._files import SURFACE_FORMATS, file_format
from .select import phase_field

__all__ = [
    "SURFACE_FORMATS",
    "TriangleMesh",
    "reduced_surface_from_field",
    "surface_from_field",
    "surface_mesh",
    "taubin_smooth",
    "write_surface",
]

#: Surface file formats and their usual file suffix.

# Iso level for 0/1 fields, just above the tie value 0.5 (see the module docstring).
_LEVEL = 0.51


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Row-wise cross product of (n, 3) arrays (several times faster than numpy.cross)."""
    out = np.empty_like(a)
    out[:, 0] = a[:, 1] * b[:, 2] - a[:, 2] * b[:, 1]
    out[:, 1] = a[:, 2] * b[:, 0] - a[:, 0] * b[:, 2]
    out[:, 2] = a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0]
    return out


@dataclass(frozen=True)
class TriangleMesh:
    """A triangulated surface in mm.

    Attributes
    ----------
    vertices : numpy.ndarray of float64, shape (n, 3)
        Vertex positions (x, y, z) in mm.
    faces : numpy.ndarray of int32 or int64, shape (m, 3)
        Vertex indices of each triangle, counter-clockwise seen from outside the phase.
    """

    vertices: np.ndarray
    faces: np.ndarray

    @property
    def n_faces(self) -> int:
        return int(self.faces.shape[0])

    @property
    def area(self) -> float:
        """Total surface area, mm2."""
        return float(_k.area_volume(self.vertices, self.faces)[0])

    @property
    def volume(self) -> float:
        """Enclosed volume, mm3 (divergence theorem; positive for outward orientation)."""
        return float(_k.area_volume(self.vertices, self.faces)[1])

    def is_closed(self) -> bool:
        """True if every edge is shared by exactly two faces, in opposite directions.

        That is a watertight surface with consistent orientation (each directed edge
        appears once and its reverse once).
        """
        f = self.faces
        if f.size == 0:
            return False
        # numba, a few bytes per edge (sorting all directed edges took ~30 bytes per
        # half-edge: 10 GB on the 88 M triangles of a split particle mesh)
        return bool(_k.is_closed(np.asarray(f), np.int64(self.vertices.shape[0])))


def _bounds(field: np.ndarray) -> tuple[list[int], list[int]]:
    """Index bounding box [lo, hi) of the true points of a non-empty 3-d field."""
    lo, hi = [], []
    for axis in range(3):
        other = tuple(a for a in range(3) if a != axis)
        nz = np.flatnonzero(field.any(axis=other))
        lo.append(int(nz[0]))
        hi.append(int(nz[-1]) + 1)
    return lo, hi


def _binary_marching_cubes(
    padded: np.ndarray,
    lo: list[int],
    spacing_zyx: tuple[float, float, float],
    origin_zyx: tuple[float, float, float],
    threads: int,
) -> TriangleMesh:
    """Marching cubes of a padded 0/1 uint8 field with the generated table, on threads."""
    from .._threads import slabs
    from . import _mc_table as T

    nz = padded.shape[0]
    lo_a = np.asarray(lo, np.float64)
    step = np.asarray(spacing_zyx, np.float64)
    origin = np.asarray(origin_zyx, np.float64)
    parts = slabs(nz, max(1, threads) * 4 if threads > 1 else 1)
    cube_parts = slabs(nz - 1, max(1, threads) * 4 if threads > 1 else 1)

    def run(fn, items):
        if threads == 1 or len(items) == 1:
            return [fn(*it) for it in items]
        with ThreadPoolExecutor(max_workers=threads) as pool:
            return list(pool.map(lambda it: fn(*it), items))

    counts = run(lambda a, b: _k.mc_count_vertices(padded, a, b), parts)
    starts = np.concatenate([[0], np.cumsum(counts)]).astype(np.int64)
    n_vert = int(starts[-1])
    if n_vert >= 2**31:
        raise ValueError("the surface has over 2**31 vertices; crop or coarsen the sample.")
    vid = np.empty((*padded.shape, 3), dtype=np.int32)  # only crossing edges are read
    verts = np.empty((n_vert, 3), dtype=np.float64)
    run(
        lambda a, b, s: _k.mc_number_vertices(padded, a, b, s, vid, verts, lo_a, step, origin),
        [(a, b, starts[i]) for i, (a, b) in enumerate(parts)],
    )
    tcounts = run(lambda a, b: _k.mc_count_triangles(padded, a, b, T.COUNT), cube_parts)
    tstarts = np.concatenate([[0], np.cumsum(tcounts)]).astype(np.int64)
    faces = np.empty((int(tstarts[-1]), 3), dtype=np.int32)
    run(
        lambda a, b, s: _k.mc_fill_triangles(
            padded, a, b, s, vid, T.TRIANGLES, T.COUNT, T.EDGE_CORNER, T.EDGE_AXIS, faces
        ),
        [(a, b, tstarts[i]) for i, (a, b) in enumerate(cube_parts)],
    )
    return TriangleMesh(verts, faces)


def surface_from_field(
    field: np.ndarray,
    *,
    spacing_zyx: tuple[float, float, float] = (1.0, 1.0, 1.0),
    origin_zyx: tuple[float, float, float] = (0.0, 0.0, 0.0),
    engine: str = "isa_data",
    threads: int | None = None,
) -> TriangleMesh:
    """Closed marching-cubes surface of a boolean field on a regular grid.

    Parameters
    ----------
    field : numpy.ndarray of bool, shape (nz, ny, nx)
        True on the phase.
    spacing_zyx, origin_zyx : tuple of float
        Grid step and position of point (0, 0, 0), in mm, in (z, y, x) order.
    engine : {"isa_data", "skimage"}
        ``"isa_data"``: this package's binary marching cubes (generated table, numba,
        threads over z slabs). ``"skimage"``: ``skimage.measure.marching_cubes``
        (Lewiner) at a level just above 0.5, vertices snapped to edge midpoints. Both
        give closed, outward surfaces with the same vertices and the same tie rule;
        they may triangulate a polygon differently.
    threads : int, optional
        Threads for the ``"isa_data"`` engine (default: all CPUs).

    Returns
    -------
    TriangleMesh
        Vertices in (x, y, z) order, outward orientation.

    Examples
    --------
    >>> import numpy as np
    >>> m = surface_from_field(np.ones((2, 3, 4), bool))
    >>> m.is_closed(), round(m.volume, 4)
    (True, 20.1667)
    """
    field = np.asarray(field, dtype=bool)
    if field.ndim != 3:
        raise ValueError(f"field must be 3-d (z, y, x); got shape {field.shape}.")
    if not field.any():
        raise ValueError("the phase has no grid point, so it has no surface; check phase and crop.")
    # Work on the bounding box of the phase only: far less to scan on sparse phases.
    lo, hi = _bounds(field)
    sub = field[lo[0] : hi[0], lo[1] : hi[1], lo[2] : hi[2]]
    if engine == "isa_data":
        from .._threads import resolve_threads

        padded8 = np.zeros(tuple(s + 2 for s in sub.shape), dtype=np.uint8)
        padded8[1:-1, 1:-1, 1:-1] = sub
        return _binary_marching_cubes(
            padded8, lo, spacing_zyx, origin_zyx, resolve_threads(threads)
        )
    if engine != "skimage":
        raise ValueError(f"engine = {engine!r} is not known; choose 'isa_data' or 'skimage'.")
    padded = np.zeros(tuple(s + 2 for s in sub.shape), dtype=np.float32)
    padded[1:-1, 1:-1, 1:-1] = sub
    verts, faces, _, _ = marching_cubes(
        padded, level=_LEVEL, method="lewiner", allow_degenerate=True
    )
    xyz = _k.snap_to_mm(
        verts,
        np.asarray(lo, np.float64),
        np.asarray(spacing_zyx, np.float64),
        np.asarray(origin_zyx, np.float64),
    )
    # skimage orients triangles counter-clockwise seen from the high-value side in index
    # (z, y, x) space; the change to (x, y, z) is a reflection, which makes them
    # counter-clockwise seen from outside the phase: outward, as STL and FEM expect.
    # (Checked by the tests on every case: positive volume, consistent winding.)
    mesh = TriangleMesh(xyz, faces)
    return mesh


#: Taubin iterations refused unless forced: 10 to 50 remove the staircase of a voxel
#: surface; beyond a thousand the surface only drifts, for minutes on a large mesh.
MAX_SMOOTH_ITERATIONS = 1000


def check_smooth(iterations: int, *, force: bool = False) -> None:
    """Raise ValueError unless ``iterations`` is a sensible number of Taubin iterations."""
    if (
        isinstance(iterations, bool)
        or not isinstance(iterations, int | np.integer)
        or iterations < 0
    ):
        raise ValueError(f"smoothing iterations must be an integer >= 0; got {iterations!r}.")
    if iterations > MAX_SMOOTH_ITERATIONS and not force:
        from ..params import WorkLimitError

        raise WorkLimitError(
            f"smooth = {iterations:,} Taubin iterations is above the limit of "
            f"{MAX_SMOOTH_ITERATIONS:,} (10 to 50 remove the voxel staircase; each "
            "iteration passes over every vertex twice); use fewer, or pass force=True "
            "(CLI --force) to run anyway."
        )


def taubin_smooth(
    mesh: TriangleMesh,
    iterations: int,
    *,
    lamb: float = 0.5,
    mu: float = -0.53,
    progress: Callable[[str, int, int], None] | None = None,
) -> TriangleMesh:
    """Taubin (lambda|mu) smoothing: removes the staircase without shrinking the surface.

    Each iteration is a Laplacian step with ``lamb`` (shrinks) and one with ``mu``
    (inflates back), with the uniform umbrella operator. Only vertices move, so the
    surface stays closed and consistently oriented. ``progress(stage, done, total)``,
    if given, is called about a hundred times along the iterations.

    Examples
    --------
    >>> import numpy as np
    >>> m = surface_from_field(np.ones((6, 6, 6), bool))
    >>> s = taubin_smooth(m, 10)
    >>> s.is_closed(), abs(s.volume / m.volume - 1) < 0.05
    (True, True)
    """
    check_smooth(iterations, force=True)
    if iterations == 0:
        return mesh
    ptr, nb = _k.neighbours(np.asarray(mesh.faces, np.int64), mesh.vertices.shape[0])
    v = np.ascontiguousarray(mesh.vertices, dtype=np.float64).copy()
    tmp = np.empty_like(v)
    total = int(iterations)
    every = max(1, total // 100)
    for i in range(total):
        _k.umbrella_step(v, ptr, nb, lamb, tmp)
        _k.umbrella_step(tmp, ptr, nb, mu, v)
        if progress is not None and ((i + 1) % every == 0 or i + 1 == total):
            progress("smoothing", i + 1, total)
    f = mesh.faces
    return TriangleMesh(v, f)


def reduced_surface_from_field(
    field: np.ndarray,
    keep: float,
    *,
    spacing_zyx: tuple[float, float, float] = (1.0, 1.0, 1.0),
    origin_zyx: tuple[float, float, float] = (0.0, 0.0, 0.0),
) -> TriangleMesh:
    """Closed surface with about ``keep`` times the triangles of :func:`surface_from_field`.

    Decimation by resampling: the phase indicator is low-pass filtered (Gaussian,
    sigma = k/2 grid steps) and resampled on a grid k = 1/sqrt(keep) times coarser
    (trilinear), and an iso-surface of that continuous field is extracted, at the level
    (0.3 to 0.7) that keeps the phase's volume. The
    triangle count falls as 1/k^2; the surface is closed and consistently oriented by
    construction, which quadric edge collapse does not guarantee (on real samples the
    fast-simplification package left edges shared by 4 and 6 triangles where channels
    touch). Features thinner than about k grid steps may vanish, as with any decimation.

    Examples
    --------
    >>> import numpy as np
    >>> c = np.arange(30) - 14.5
    >>> z, y, x = np.meshgrid(c, c, c, indexing="ij")
    >>> ball = x**2 + y**2 + z**2 <= 144
    >>> full, half = surface_from_field(ball), reduced_surface_from_field(ball, 0.5)
    >>> half.is_closed(), 0.35 < half.n_faces / full.n_faces < 0.65
    (True, True)
    """
    if not 0 < keep <= 1:
        raise ValueError(
            f"decimate fraction must be in (0, 1] (fraction of triangles kept); got {keep}."
        )
    field = np.asarray(field, dtype=bool)
    if keep == 1:
        return surface_from_field(field, spacing_zyx=spacing_zyx, origin_zyx=origin_zyx)
    if not field.any():
        raise ValueError("the phase has no grid point, so it has no surface; check phase and crop.")
    k = 1.0 / np.sqrt(keep)
    sigma = 0.5 * k
    lo, hi = _bounds(field)
    pad = int(np.ceil(3 * sigma)) + 1  # zeros all round survive the filter: closure
    sub = np.zeros(tuple(h - lo_ + 2 * pad for lo_, h in zip(lo, hi, strict=True)), np.float32)
    sub[pad:-pad, pad:-pad, pad:-pad] = field[lo[0] : hi[0], lo[1] : hi[1], lo[2] : hi[2]]
    smooth = ndimage.gaussian_filter(sub, sigma, mode="constant", truncate=3.0)
    shape = [max(2, int(round((n - 1) / k)) + 1) for n in smooth.shape]
    # zoom(m / n) gives exactly m points; with grid_mode=False it puts coarse point j at
    # fine index j * (n - 1) / (m - 1), the end points on the end points.
    zooms = [m / n for m, n in zip(shape, smooth.shape, strict=True)]
    coarse = ndimage.zoom(smooth, zooms, order=1, grid_mode=False, mode="nearest")
    assert list(coarse.shape) == shape
    factors = [(m - 1) / (n - 1) for m, n in zip(shape, smooth.shape, strict=True)]
    coarse = np.pad(coarse, 1)  # exact zeros on the border
    # Iso level that keeps the phase's volume: as many coarse points above it as the
    # phase has points, in coarse cells (blur and trilinear resampling shrink convex
    # grains at a fixed 0.5, by 2 to 4 % in volume at keep = 0.5 to 0.25).
    n_target = int(round(field.sum() * np.prod(factors)))
    flat = coarse.ravel()
    if 0 < n_target < flat.size:
        level = float(np.partition(flat, flat.size - n_target)[flat.size - n_target])
    else:
        level = 0.5
    level = min(max(level, 0.3), 0.7)
    # Never exactly a data value: a vertex on a grid node makes degenerate triangles,
    # and dropping them would open the surface.
    while np.any(coarse == np.float32(level)):
        level = float(np.nextafter(np.float32(level), np.float32(0))) - 1e-7
    if coarse.max() <= level:
        raise ValueError(
            f"decimating to {keep:g} of the triangles removes the whole phase (its features are "
            "thinner than the coarser grid); keep more triangles."
        )
    verts, faces, _, _ = marching_cubes(
        coarse, level=level, method="lewiner", allow_degenerate=False
    )
    # coarse padded index -> fine grid index -> mm, then (z, y, x) -> (x, y, z).
    fine = (verts.astype(np.float64) - 1.0) / np.asarray(factors) - pad + np.asarray(lo)
    mm = np.asarray(origin_zyx, float) + fine * np.asarray(spacing_zyx, float)
    # Same orientation rule as surface_from_field (reflection makes it outward).
    return TriangleMesh(np.ascontiguousarray(mm[:, ::-1]), faces)


def surface_mesh(
    ds: xr.Dataset,
    phase: str = "void",
    *,
    smooth: int = 0,
    decimate_to: float | None = None,
    progress: Callable[[str, int, int], None] | None = None,
) -> TriangleMesh:
    """Watertight surface of one phase of a sample, in mm.

    Parameters
    ----------
    ds : xarray.Dataset
        A sample (``void`` and ``mask`` on z, y, x in mm); crop, coarsen or keep voids
        first with :mod:`isa_data.mesh.select`.
    phase : {"void", "matter"}
        The phase whose boundary is meshed (``"matter"`` is mask and not void).
    smooth : int
        Taubin smoothing iterations (0: the raw marching-cubes surface).
    decimate_to : float, optional
        Keep about this fraction of the triangles, by extracting the surface from the
        phase resampled on a coarser grid (:func:`reduced_surface_from_field`); closed by
        construction. Smoothing comes after.
    progress : callable, optional
        ``progress(stage, done, total)`` along the smoothing.

    Returns
    -------
    TriangleMesh
        Closed surface with outward normals, vertices (x, y, z) in mm.

    Examples
    --------
    >>> import numpy as np
    >>> from isa_data.schema import voxel_dataset
    >>> c = np.arange(8) * 0.5
    >>> v = np.zeros((8, 8, 8), bool); v[2:6, 2:6, 2:6] = True
    >>> m = surface_mesh(voxel_dataset(v, np.ones_like(v), z=c, y=c, x=c), "void")
    >>> m.is_closed(), round(m.volume, 4)    # 4**3 - 6 + 2/3 grid cells of 0.125 mm3
    (True, 7.3333)
    """
    field = phase_field(ds, phase)
    origin = tuple(float(ds[n].values[0]) for n in ("z", "y", "x"))
    grid = {"spacing_zyx": spacing(ds), "origin_zyx": origin}
    if decimate_to is None or decimate_to == 1:
        mesh = surface_from_field(field, **grid)  # type: ignore[arg-type]
    else:
        mesh = reduced_surface_from_field(field, float(decimate_to), **grid)  # type: ignore[arg-type]
    return taubin_smooth(mesh, smooth, progress=progress)


def _write_stl(mesh: TriangleMesh, fh) -> None:
    v, f = mesh.vertices, mesh.faces
    rec = np.zeros((f.shape[0], 50), dtype=np.uint8)  # 12 float32 + a zero uint16 each
    rec[:, :48] = _k.stl_floats(v, f).astype("<f4", copy=False).view(np.uint8)
    header = b"isa-data surface mesh, units mm".ljust(80, b" ")
    fh.write(header)
    fh.write(struct.pack("<I", f.shape[0]))
    fh.write(rec.tobytes())


def _write_ply(mesh: TriangleMesh, fh) -> None:
    v, f = mesh.vertices, mesh.faces
    header = (
        "ply\nformat binary_little_endian 1.0\ncomment isa-data surface mesh, units mm\n"
        f"element vertex {v.shape[0]}\nproperty double x\nproperty double y\nproperty double z\n"
        f"element face {f.shape[0]}\nproperty list uchar int vertex_indices\nend_header\n"
    )
    fh.write(header.encode("ascii"))
    fh.write(np.ascontiguousarray(v, dtype="<f8").tobytes())
    rec = np.empty(f.shape[0], dtype=[("n", "u1"), ("i", "<i4", (3,))])
    rec["n"] = 3
    rec["i"] = f
    fh.write(rec.tobytes())


def _write_obj(mesh: TriangleMesh, fh) -> None:
    fh.write(b"# isa-data surface mesh, units mm\n")
    np.savetxt(fh, mesh.vertices, fmt="v %.9g %.9g %.9g")
    np.savetxt(fh, mesh.faces + 1, fmt="f %d %d %d")


_WRITERS = {"stl": _write_stl, "ply": _write_ply, "obj": _write_obj}


def write_surface(
    mesh: TriangleMesh, path: str | os.PathLike[str], format: str | None = None
) -> Path:
    """Write a surface to binary STL, binary PLY or OBJ, atomically.

    Parameters
    ----------
    mesh : TriangleMesh
        The surface.
    path : path-like
        Target file.
    format : {"stl", "ply", "obj"}, optional
        By default taken from the file suffix.

    Returns
    -------
    pathlib.Path
        The path written.
    """
    path = Path(path)
    fmt = file_format(path, format, SURFACE_FORMATS, "surface format")
    with atomic_path(path) as tmp, open(tmp, "wb") as fh:
        _WRITERS[fmt](mesh, fh)
    return path
