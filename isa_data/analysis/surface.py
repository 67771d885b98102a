"""Void-matter interface area by Crofton intersection counting over 49 lattice directions.

Method (Ohser & Mücklich, *Statistical Analysis of Microstructures*, 2000, ch. 4; the
Crofton formula of integral geometry). A surface of area S in a window of volume V is
hit by test lines of direction u at P_L(u) points per unit line length, and the mean of
P_L over all directions is S / (2 V). On the lattice, the test lines run along
primitive lattice vectors d_i: the 13 neighbour directions and the 36 further ones with
components in -2..2 (such as (0, 1, 2)), 49 in all, with their opposites. Every point p
starts a segment p -> p + d_i of physical length |d_i| (no lattice point lies between),
and a void-matter pair (one end void, the other matter) is one intersection. Hence,
with N_i the number of such pairs along d_i and v = dz dy dx the voxel volume,

    S = 2 v sum_i w_i N_i / |d_i|,

where w_i is the fraction of the sphere of directions closer to ±d_i than to any other
of the 49 (the Voronoi solid angle; computed for the actual, possibly anisotropic,
spacing). The response of this estimator to a plane of any orientation is within 2 %
of the truth on a cubic grid (13 directions alone: 7 %, worst for planes facing a grid
axis) and within about 5 % on grids up to 2:1 anisotropic; on spheres and cylinders of
radius >= 10 voxels it is within about 1 to 3 %. Counting voxel faces overestimates a
sphere by about 50 %. Void layers thinner than about two grid steps are partly missed
by the longer segments.

Decisions: only pairs with both points in the mask count, so the outer boundary of the
sample (void against the air around a core, or the edge of the field) is not void
surface. The window volume is the mask volume (sample points times voxel volume). No
edge correction is applied: the area is that of the interface seen inside the mask,
exact in expectation for surfaces away from the mask boundary; where void meets the
boundary, the oblique test lines that leave the mask there are lost, which
underestimates the area of such surfaces by a fraction of order (one or two voxels /
sample size), about 1 to 2 % on the default sample.
"""

from __future__ import annotations

import itertools
from collections.abc import Sequence
from functools import lru_cache
from typing import NamedTuple

import numpy as np

from ._common import check_field
from .lattice import (
    AXIS_INDEX,
    FAR_DIRECTIONS,
    FORWARD_DIRECTIONS,
    LatticeCounts,
    lattice_counts,
)

#: All lines of the estimator: the 13 neighbour directions, then the 36 further ones.
DIRECTIONS = np.concatenate([FORWARD_DIRECTIONS, FAR_DIRECTIONS])

__all__ = [
    "DIRECTIONS",
    "Surface",
    "crofton_weights",
    "face_count_area",
    "surface_area",
    "surface_from_counts",
]

#: Points of the Fibonacci sphere used to measure the Voronoi solid angles.
_SPHERE_POINTS = 100_000


@lru_cache(maxsize=64)
def _weights(dz: float, dy: float, dx: float) -> tuple[float, ...]:
    d = DIRECTIONS * np.array([dz, dy, dx])
    u = d / np.linalg.norm(d, axis=1, keepdims=True)
    n = _SPHERE_POINTS
    w = np.zeros(len(u))
    for start in range(0, n, 25_000):  # in chunks: a few MB of temporaries
        k = np.arange(start, min(n, start + 25_000)) + 0.5
        cos_t = 1.0 - 2.0 * k / n  # equal-area spiral: each point stands for 4 pi / n sr
        sin_t = np.sqrt(1.0 - cos_t**2)
        phi = np.pi * (1.0 + 5**0.5) * k
        # |p . u| without BLAS (a matmul of this shape is slow with busy BLAS threads)
        dots = np.abs(
            cos_t[:, None] * u[:, 0]
            + (sin_t * np.sin(phi))[:, None] * u[:, 1]
            + (sin_t * np.cos(phi))[:, None] * u[:, 2]
        )
        nearest = dots.argmax(axis=1)  # ±d_i is one direction of test lines
        w += np.bincount(nearest, minlength=len(u))
    w /= n
    # The spiral is not exactly symmetric: average over the symmetries of the grid
    # (reflection of each axis, exchange of axes of equal spacing), so that mirrored or
    # rotated fields give identical areas.
    index = {tuple(v): i for i, v in enumerate(DIRECTIONS)}
    steps = (dz, dy, dx)
    perms = [
        p
        for p in itertools.permutations(range(3))
        if all(steps[p[k]] == steps[k] for k in range(3))
    ]
    w_sym = np.zeros_like(w)
    count = 0
    for perm in perms:
        for signs in itertools.product((1, -1), repeat=3):
            mapped = DIRECTIONS[:, list(perm)] * np.array(signs)
            canon = [tuple(v) if tuple(v) > (0, 0, 0) else tuple(-v) for v in mapped]
            w_sym += w[[index[c] for c in canon]]
            count += 1
    w = w_sym / count
    return tuple(float(x) for x in w)


def crofton_weights(spacing: Sequence[float]) -> np.ndarray:
    """Voronoi solid-angle weights of the 49 line directions for a grid spacing.

    Returns shape (49,), summing to 1, in the order of :data:`DIRECTIONS` (the 13
    neighbour directions of ``lattice.FORWARD_DIRECTIONS`` first).

    Examples
    --------
    >>> w = crofton_weights((1.0, 1.0, 1.0))
    >>> round(float(w.sum()), 6), bool(abs(w[0] - w[2]) < 1e-12)   # (0,0,1), (0,1,0) alike
    (1.0, True)
    """
    sp = tuple(float(s) for s in spacing)
    if len(sp) != 3 or not all(s > 0 for s in sp):
        raise ValueError(f"spacing must be three positive steps (dz, dy, dx); got {spacing!r}.")
    return np.array(_weights(*sp))


class Surface(NamedTuple):
    """Void-matter interface of a sample.

    Attributes
    ----------
    area : float
        Interface area, mm^2.
    specific_surface : float
        area / window volume (mm^-1); the window is the mask volume.
    surface_per_void_volume : float
        area / void volume (mm^-1); NaN without void.
    window_volume, void_volume : float
        mm^3.
    """

    area: float
    specific_surface: float
    surface_per_void_volume: float
    window_volume: float
    void_volume: float


def surface_from_counts(counts: LatticeCounts, spacing: Sequence[float]) -> Surface:
    """The :class:`Surface` of already made lattice counts (see :func:`surface_area`)."""
    dz, dy, dx = (float(s) for s in spacing)
    voxel = dz * dy * dx
    lengths = np.linalg.norm(DIRECTIONS * np.array([dz, dy, dx]), axis=1)
    n = np.concatenate([counts.interfaces, counts.far_interfaces])
    area = float(2.0 * voxel * (crofton_weights((dz, dy, dx)) * n / lengths).sum())
    window = float(counts.mask_per_z.sum()) * voxel
    void_volume = float(counts.void_per_z.sum()) * voxel
    return Surface(
        area=area,
        specific_surface=area / window if window > 0 else float("nan"),
        surface_per_void_volume=area / void_volume if void_volume > 0 else float("nan"),
        window_volume=window,
        void_volume=void_volume,
    )


def surface_area(
    void: np.ndarray,
    mask: np.ndarray,
    spacing: Sequence[float] = (1.0, 1.0, 1.0),
    *,
    threads: int | None = None,
) -> Surface:
    """Void-matter interface area and specific surfaces (Crofton, 49 directions).

    Parameters
    ----------
    void, mask : ndarray of bool, shape (nz, ny, nx)
    spacing : (dz, dy, dx)
        Grid steps in mm, anisotropic allowed (the weights follow the spacing).
    threads : int, optional
        Worker threads over z slabs.

    Returns
    -------
    Surface

    Examples
    --------
    A ball of radius 10 mm on a 1 mm grid (area 4 pi r^2 = 1256.6 mm^2):

    >>> import numpy as np
    >>> z, y, x = np.ogrid[-12:13, -12:13, -12:13]
    >>> ball = z**2 + y**2 + x**2 <= 100
    >>> s = surface_area(ball, np.ones_like(ball))
    >>> bool(abs(s.area / (4 * np.pi * 100) - 1) < 0.02)
    True
    """
    check_field(void, mask, spacing)
    counts = lattice_counts(void, mask, connectivity=6, threads=threads)
    return surface_from_counts(counts, spacing)


def face_count_area(
    void: np.ndarray,
    mask: np.ndarray,
    spacing: Sequence[float] = (1.0, 1.0, 1.0),
    *,
    counts: LatticeCounts | None = None,
) -> float:
    """Area of the void-matter voxel faces, mm^2: the naive estimate (for comparison).

    It overestimates smooth surfaces (a sphere by about 50 %), which is why
    :func:`surface_area` does not use it.
    """
    _, _, (dz, dy, dx) = check_field(void, mask, spacing)
    if counts is None:
        counts = lattice_counts(void, mask, connectivity=6)
    n = counts.interfaces
    return float(
        n[AXIS_INDEX["x"]] * dy * dz + n[AXIS_INDEX["y"]] * dx * dz + n[AXIS_INDEX["z"]] * dx * dy
    )
