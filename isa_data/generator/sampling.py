"""Step 3 of the ISA method: sample the union of spheres on a grid of spacing eps.

See ``ISA-METHOD.md`` section 3. A grid point is matter when it lies in any sphere
(closed ball: on the surface counts as matter), void otherwise; points outside the
sample's cross-section are not part of the sample (``mask`` false, ``void`` false).
"""

from __future__ import annotations

import numpy as np

from .._threads import resolve_threads, run_slabs
from ..params import ISAParams
from . import _sampling_kernels as _k

__all__ = ["grid_axes", "sample_spheres", "section_mask"]


def _centred_axis(length: float, spacing: float, n: int) -> np.ndarray:
    """n points of ``spacing`` centred on 0 (all strictly inside (-L/2, L/2))."""
    return (np.arange(n, dtype=np.float64) - (n - 1) / 2.0) * spacing


def grid_axes(params: ISAParams) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Coordinates (z, y, x) in mm of the sampling grid.

    x and y are centred on the sample axis with ``side / eps - 1`` points; z runs over
    the sampled window (0, height) with ``height / dz - 1`` points, centred in it.
    """
    nz, ny, nx = params.grid_shape
    sx, sy = params.extent
    z = params.height / 2.0 + _centred_axis(params.height, params.dz_mm, nz)
    return z, _centred_axis(sy, params.eps, ny), _centred_axis(sx, params.eps, nx)


def section_mask(params: ISAParams, y: np.ndarray, x: np.ndarray) -> np.ndarray:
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
