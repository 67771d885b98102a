"""Step 3 of the ISA method: sample the union of particles on a grid of spacing eps.

See ``docs/method.md`` section 3. A grid point is matter when it lies in any particle
(closed: on the surface counts as matter), void otherwise; points outside the
sample's cross-section are not part of the sample (``mask`` false, ``void`` false).

:func:`sample_particles` takes the particle table of any packer. Its spheres go
through the sphere kernel (the test dx^2 + dy^2 + dz^2 <= r^2, bit for bit the
sampling of isa-data before ellipsoids), its other particles through the exact
point-in-ellipsoid kernel.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np

from .._threads import resolve_threads, run_slabs
from . import _sampling_kernels as _k

if TYPE_CHECKING:
    from ..params import ISAParams, SamplingParams
    from .particles import Particles

__all__ = ["grid_axes", "sample_particles", "sample_spheres", "section_mask", "window_z"]


def _centred_axis(length: float, spacing: float, n: int) -> np.ndarray:
    """n points of ``spacing`` centred on 0 (all strictly inside (-L/2, L/2))."""
    return (np.arange(n, dtype=np.float64) - (n - 1) / 2.0) * spacing


def grid_axes(params: SamplingParams | ISAParams) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Coordinates (z, y, x) in mm of the sampling grid of the complete window.

    x and y are centred on the sample axis with ``side / eps - 1`` points; z runs over
    the window (0, height) with ``height / dz - 1`` points, centred in it.
    """
    nz, ny, nx = params.grid_shape
    sx, sy = params.extent
    z = params.height / 2.0 + _centred_axis(params.height, params.dz_mm, nz)
    return z, _centred_axis(sy, params.eps, ny), _centred_axis(sx, params.eps, nx)


def window_z(params: SamplingParams | ISAParams, shift: float, length: float) -> np.ndarray:
    """z axis of a window of ``length`` mm on the complete window's lattice.

    The lattice of :func:`grid_axes` (points ``height / 2 + (m - (nz - 1) / 2) dz``,
    computed the same way for every integer m) moved up by ``shift`` mm and kept
    where it lies in [0, length]: the z of a window that holds the complete one with
    its bottom ``shift`` mm above its own.

    Examples
    --------
    >>> from isa_data import ISAParams
    >>> window_z(ISAParams(diameter=10, height=2, eps=0.5), shift=0.75, length=3.5).tolist()
    [0.25, 0.75, 1.25, 1.75, 2.25, 2.75, 3.25]
    """
    nz = params.grid_shape[0]
    dz = params.dz_mm
    m_lo = math.floor((-shift - params.height / 2.0) / dz + (nz - 1) / 2.0) - 1
    m_hi = math.ceil((length - shift - params.height / 2.0) / dz + (nz - 1) / 2.0) + 1
    m = np.arange(m_lo, m_hi + 1, dtype=np.float64)
    z = (params.height / 2.0 + (m - (nz - 1) / 2.0) * dz) + shift
    return np.ascontiguousarray(z[(z >= 0.0) & (z <= length)])


def section_mask(params: SamplingParams | ISAParams, y: np.ndarray, x: np.ndarray) -> np.ndarray:
    """2-d mask (y, x) of grid points inside the cross-section (closed disc or box)."""
    if params.domain == "disc":
        rad = params.diameter / 2.0
        return (x[None, :] ** 2 + y[:, None] ** 2) <= rad * rad
    return np.ones((y.size, x.size), dtype=bool)


def sample_spheres(
    z: np.ndarray,
    y: np.ndarray,
    x: np.ndarray,
    centres: np.ndarray,
    radii: np.ndarray,
    *,
    threads: int | None = None,
) -> np.ndarray:
    """Matter indicator of a union of spheres on the grid z x y x x.

    Parameters
    ----------
    z, y, x : numpy.ndarray
        Increasing, evenly spaced grid coordinates, mm.
    centres : numpy.ndarray, shape (n, 3)
        Sphere centres as (x, y, z), mm.
    radii : numpy.ndarray, shape (n,)
        Sphere radii, mm.
    threads : int, optional
        Threads working on z slabs (default: all CPUs). The result does not depend on it.

    Returns
    -------
    numpy.ndarray of bool, shape (len(z), len(y), len(x))
        True where the point lies inside or on a sphere.

    Examples
    --------
    >>> import numpy as np
    >>> ax = np.linspace(-2, 2, 5)
    >>> m = sample_spheres(ax, ax, ax, np.zeros((1, 3)), np.array([1.0]))
    >>> int(m.sum())  # the centre and its 6 face neighbours at distance 1
    7
    """
    threads = resolve_threads(threads)
    centres = np.asarray(centres, dtype=np.float64).reshape(-1, 3)
    radii = np.asarray(radii, dtype=np.float64).ravel()
    if radii.size != centres.shape[0]:
        raise ValueError(f"{centres.shape[0]} centres but {radii.size} radii.")
    order = np.argsort(centres[:, 2], kind="stable")
    px, py, pz = (np.ascontiguousarray(centres[order, i]) for i in range(3))
    pr = np.ascontiguousarray(radii[order])
    zs, ys, xs = (np.ascontiguousarray(a, dtype=np.float64) for a in (z, y, x))
    out = np.zeros((zs.size, ys.size, xs.size), dtype=bool)
    rmax = float(pr.max()) if pr.size else 0.0

    def work(lo: int, hi: int) -> None:
        _k.rasterize_slab(out, lo, hi, zs, ys, xs, pz, py, px, pr, rmax)

    if pr.size:
        run_slabs(work, zs.size, threads)
    return out


def _grid(z: np.ndarray, y: np.ndarray, x: np.ndarray) -> tuple[np.ndarray, ...]:
    return tuple(np.ascontiguousarray(a, dtype=np.float64) for a in (z, y, x))


def _ellipsoid_arrays(parts: Particles) -> tuple[np.ndarray, ...]:
    """The ellipsoid kernel's per-particle arrays, sorted by centre height.

    cos and sin of the angles are taken here with numpy, so that a reference in
    numpy computes the same numbers to the last bit.
    """
    order = np.argsort(parts.z, kind="stable")
    a, b, c, angle = parts.a[order], parts.b[order], parts.c[order], parts.angle[order]
    ct, st = np.cos(angle), np.sin(angle)
    ia, ib, ic = 1.0 / a, 1.0 / b, 1.0 / c
    # The cut of a slice at height dz is the ellipse qa dx^2 + 2 qb dx dy + qc dy^2 <= s2,
    # s2 = 1 - (dz / c)^2; its half-height along y is sqrt(s2 (a^2 st^2 + b^2 ct^2)).
    qa = (ct * ia) ** 2 + (st * ib) ** 2
    qb = ct * st * (ia * ia - ib * ib)
    qc = (st * ia) ** 2 + (ct * ib) ** 2
    ey2 = (a * st) ** 2 + (b * ct) ** 2
    return tuple(np.ascontiguousarray(v) for v in (
        parts.z[order], parts.y[order], parts.x[order], ia, ib, ic, ct, st, qa, qb, qc, ey2))


def sample_particles(
    z: np.ndarray,
    y: np.ndarray,
    x: np.ndarray,
    particles: Particles,
    *,
    threads: int | None = None,
) -> np.ndarray:
    """Matter indicator of the union of a particle table on the grid z x y x x.

    Parameters
    ----------
    z, y, x : numpy.ndarray
        Increasing, evenly spaced grid coordinates, mm.
    particles : Particles
        The particles: spheres (a = b = c) and ellipsoids of semi-axes a, b in the
        plane, turned by ``angle`` about z, and c along z.
    threads : int, optional
        Threads working on z slabs (default: all CPUs). The result does not depend on it.

    Returns
    -------
    numpy.ndarray of bool, shape (len(z), len(y), len(x))
        True where the point lies inside or on a particle. A point at offset
        (dx, dy, dz) from a sphere's centre is inside when dx^2 + dy^2 + dz^2 <= r^2
        (as :func:`sample_spheres`); from an ellipsoid's, when
        (u / a)^2 + (v / b)^2 + (dz / c)^2 <= 1 with (u, v) the offset turned into the
        ellipsoid's axes (computed with the reciprocals 1/a, 1/b, 1/c).

    Raises
    ------
    ValueError
        If a semi-axis is not a positive finite number.

    Examples
    --------
    >>> import numpy as np
    >>> from isa_data.generator.particles import Particles
    >>> ax = np.linspace(-2, 2, 5)
    >>> p = Particles(x=[0.0], y=[0.0], z=[0.0], a=[2.0], b=[1.0], c=[1.0], angle=[0.0],
    ...               plane=[-1], generation=[-1])
    >>> m = sample_particles(ax, ax, ax, p)
    >>> int(m.sum()), bool(m[2, 2, 4]), bool(m[2, 4, 2])  # 5 points along x, 3 along y
    (9, True, False)
    """
    threads = resolve_threads(threads)
    for name in ("a", "b", "c"):
        v = getattr(particles, name)
        if v.size and not (np.all(np.isfinite(v)) and v.min() > 0.0):
            raise ValueError(
                f"sample_particles: semi-axis {name} has a value {v[~(v > 0)][:1]} that is "
                "not a positive finite number; every semi-axis must be > 0 mm."
            )
    zs, ys, xs = _grid(z, y, x)
    out = np.zeros((zs.size, ys.size, xs.size), dtype=bool)
    sphere = (particles.a == particles.b) & (particles.a == particles.c)
    spheres = particles if sphere.all() else particles.select(sphere)
    others = None if sphere.all() else particles.select(~sphere)
    if len(spheres):
        order = np.argsort(spheres.z, kind="stable")
        pz, py, px, pr = (np.ascontiguousarray(v[order]) for v in
                          (spheres.z, spheres.y, spheres.x, spheres.a))
        rmax = float(pr.max())

        def work(lo: int, hi: int) -> None:
            _k.rasterize_slab(out, lo, hi, zs, ys, xs, pz, py, px, pr, rmax)

        run_slabs(work, zs.size, threads)
    if others is not None and len(others):
        arrays = _ellipsoid_arrays(others)
        cmax = float(others.c.max())

        def work_e(lo: int, hi: int) -> None:
            _k.rasterize_ellipsoid_slab(out, lo, hi, zs, ys, xs, *arrays, cmax)

        run_slabs(work_e, zs.size, threads)
    return out
