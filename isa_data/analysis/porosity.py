"""Air void content: of the whole sample, of each z plane, and of annuli about the axis.

The sample's points are those of the mask; void points outside the mask are ignored.
The radial profile is taken about the sample axis, a vertical line through the
centroid of the mask (for a generated disc that is x = y = 0; for a CT core, the
centre of the core as it stands in the stack), unless a centre is given.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import NamedTuple

import numpy as np
from numba import njit

from ._common import check_field, mask_plane_step, over_slabs
from .lattice import LatticeCounts

__all__ = [
    "RadialProfile",
    "air_voids",
    "air_voids_profile",
    "mask_centroid",
    "radial_air_voids",
]


@njit(nogil=True, cache=True)
def _plane_counts(void, mask, z0, z1, vz, mz, column):  # pragma: no cover - compiled
    _, ny, nx = void.shape
    zs = mask_plane_step(mask)
    for z in range(z0, z1):
        nv = 0
        nm = 0
        for y in range(ny):
            vr = void[z, y]
            mr = mask[z * zs, y]
            cr = column[y]
            for x in range(nx):
                m = mr[x]
                nm += m
                nv += vr[x] & m
                cr[x] += m
        vz[z] = nv
        mz[z] = nm


@njit(nogil=True, cache=True)
def _radial_counts(void, mask, bins, z0, z1, vcount, mcount):  # pragma: no cover - compiled
    _, ny, nx = void.shape
    zs = mask_plane_step(mask)
    for z in range(z0, z1):
        for y in range(ny):
            for x in range(nx):
                b = bins[y, x]
                if b < 0 or mask[z * zs, y, x] == 0:
                    continue
                mcount[z, b] += 1
                if void[z, y, x]:
                    vcount[z, b] += 1


def _plane_and_column_counts(
    v: np.ndarray, m: np.ndarray, threads: int | None
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    nz, ny, nx = v.shape
    vz = np.zeros(nz, np.int64)
    mz = np.zeros(nz, np.int64)

    def run(z0: int, z1: int) -> np.ndarray:
        column = np.zeros((ny, nx), np.int64)
        _plane_counts(v, m, z0, z1, vz, mz, column)
        return column

    column = sum(over_slabs(run, nz, threads))
    return vz, mz, np.asarray(column)


def _ratio(num: np.ndarray, den: np.ndarray) -> np.ndarray:
    """num / den with NaN where den is 0 (no sample points: content undefined)."""
    num = np.asarray(num, dtype=np.float64)
    den = np.asarray(den, dtype=np.float64)
    out = np.full(np.broadcast(num, den).shape, np.nan)
    np.divide(num, den, out=out, where=den > 0)
    return out


def air_voids(void: np.ndarray, mask: np.ndarray, *, counts: LatticeCounts | None = None) -> float:
    """Air void content: void points / sample points (NaN for an empty mask).

    Examples
    --------
    >>> import numpy as np
    >>> void = np.zeros((2, 2, 2), bool); void[0, 0, 0] = True
    >>> air_voids(void, np.ones_like(void))
    0.125
    """
    if counts is None:
        v, m, _ = check_field(void, mask)
        vz, mz, _ = _plane_and_column_counts(v, m, None)
    else:
        vz, mz = counts.void_per_z, counts.mask_per_z
    return float(_ratio(vz.sum(), mz.sum()))


def air_voids_profile(
    void: np.ndarray, mask: np.ndarray, *, counts: LatticeCounts | None = None
) -> np.ndarray:
    """Air void content of each z plane, shape (nz,); NaN on planes without sample points.

    Examples
    --------
    >>> import numpy as np
    >>> void = np.zeros((2, 2, 2), bool); void[1] = True
    >>> air_voids_profile(void, np.ones_like(void)).tolist()
    [0.0, 1.0]
    """
    if counts is None:
        v, m, _ = check_field(void, mask)
        vz, mz, _ = _plane_and_column_counts(v, m, None)
    else:
        vz, mz = counts.void_per_z, counts.mask_per_z
    return _ratio(vz, mz)


def mask_centroid(mask: np.ndarray, *, threads: int | None = None) -> tuple[float, float]:
    """Centroid (y, x) of the mask's points, in grid index units.

    For a core standing upright in a CT stack this is the point the sample axis
    passes through. Raises ValueError for an empty mask.
    """
    _, m, _ = check_field(mask, mask)
    column = _plane_and_column_counts(m, m, threads)[2]
    total = column.sum()
    if total == 0:
        raise ValueError("the mask has no sample points; there is no sample axis to use.")
    ny, nx = column.shape
    cy = float((column.sum(axis=1) * np.arange(ny)).sum() / total)
    cx = float((column.sum(axis=0) * np.arange(nx)).sum() / total)
    return cy, cx


class RadialProfile(NamedTuple):
    """Air void content in annuli about the sample axis.

    Attributes
    ----------
    radius : ndarray, shape (nr,)
        Bin centres, mm from the axis.
    per_plane : ndarray, shape (nz, nr)
        Content of each annulus in each z plane (NaN where the annulus has no sample
        points in that plane).
    mean : ndarray, shape (nr,)
        Content of each annulus pooled over all planes (void points / sample points of
        the annulus over the whole height); equal to the mean over z of ``per_plane``
        when every plane has the same mask, as in a core.
    centre : tuple of float
        Axis position (y, x) in grid index units.
    bin_width : float
        Annulus width, mm.
    void_points, sample_points : ndarray, shape (nz, nr)
        The counts behind ``per_plane``.
    """

    radius: np.ndarray
    per_plane: np.ndarray
    mean: np.ndarray
    centre: tuple[float, float]
    bin_width: float
    void_points: np.ndarray
    sample_points: np.ndarray


def radial_air_voids(
    void: np.ndarray,
    mask: np.ndarray,
    spacing: Sequence[float] = (1.0, 1.0, 1.0),
    *,
    bin_width: float = 2.0,
    centre: tuple[float, float] | None = None,
    threads: int | None = None,
) -> RadialProfile:
    """Air void content in concentric annuli of each z plane about the sample axis.

    Parameters
    ----------
    void, mask : ndarray of bool, shape (nz, ny, nx)
    spacing : (dz, dy, dx)
        Grid steps in mm; dy and dx may differ (distances are physical).
    bin_width : float
        Annulus width in mm (default 2 mm). Annulus k holds the points whose
        distance r from the axis satisfies ``k * bin_width <= r < (k + 1) * bin_width``;
        the last annulus is closed: it also holds the outermost points lying exactly
        on its outer edge (the rim of a disc whose radius is a multiple of the width).
    centre : (y, x), optional
        Axis position in grid index units; default :func:`mask_centroid`.
    threads : int, optional
        Worker threads over z slabs.

    Returns
    -------
    RadialProfile

    Examples
    --------
    >>> import numpy as np
    >>> mask = np.ones((1, 5, 5), bool); void = np.zeros_like(mask); void[0, 2, 2] = True
    >>> p = radial_air_voids(void, mask, bin_width=1.0)
    >>> p.radius.tolist(), p.mean.tolist()
    ([0.5, 1.5, 2.5], [1.0, 0.0, 0.0])
    """
    v, m, (_, dy, dx) = check_field(void, mask, spacing)
    if not (np.isfinite(bin_width) and bin_width > 0):
        raise ValueError(f"bin_width = {bin_width!r} mm must be a positive length.")
    cy, cx = mask_centroid(mask, threads=threads) if centre is None else map(float, centre)
    nz, ny, nx = v.shape
    ry = (np.arange(ny) - cy) * dy
    rx = (np.arange(nx) - cx) * dx
    r = np.hypot(ry[:, None], rx[None, :])
    bins = np.floor(r / bin_width).astype(np.int32)
    column_has_sample = np.asarray(m.any(axis=0)) if nz else np.zeros((ny, nx), bool)
    if column_has_sample.any():
        # The outermost sample points close the last annulus: a disc's points lying
        # exactly on its rim (r = D / 2, a multiple of the bin width) belong to the last
        # annulus, not to one of their own outside the sample. The tolerance keeps
        # 50.00000000000001 (a rounding of 125 x 0.4) on the rim.
        r_out = float(r[column_has_sample].max())
        nr = max(1, math.ceil(r_out / bin_width - 1e-9))
        np.minimum(bins, nr - 1, out=bins)
    else:
        nr = 0
    bins[~column_has_sample] = -1
    vcount = np.zeros((nz, nr), np.int64)
    mcount = np.zeros((nz, nr), np.int64)
    over_slabs(lambda z0, z1: _radial_counts(v, m, bins, z0, z1, vcount, mcount), nz, threads)
    radius = (np.arange(nr) + 0.5) * bin_width
    return RadialProfile(
        radius=radius,
        per_plane=_ratio(vcount, mcount),
        mean=_ratio(vcount.sum(axis=0), mcount.sum(axis=0)),
        centre=(cy, cx),
        bin_width=float(bin_width),
        void_points=vcount,
        sample_points=mcount,
    )
