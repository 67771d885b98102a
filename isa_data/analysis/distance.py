"""Matter distance: Euclidean distance of every matter point to the nearest void point.

Matter points are the sample points (mask) that are not void. The distance is
physical (mm) on the anisotropic grid, computed with the exact separable Euclidean
distance transform of the ``edt`` package. Only void points inside the mask are
targets; points outside the mask or the field are never void, so a matter point near
the sample boundary measures to the nearest void of the sample, not to the air around.
Compare samples only at equal resolution, or with relative measures (paper).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import NamedTuple

import edt
import numpy as np
from numba import njit

from ._common import check_field, n_threads, over_slabs, void_in_mask

__all__ = ["MatterDistance", "matter_distance"]


@njit(nogil=True, cache=True)
def _stats_slab(dist, void, mask, z0, z1, inv_bw, hist, acc):  # pragma: no cover - compiled
    _, ny, nx = dist.shape
    total = 0.0
    top = 0.0
    n = 0
    nb = hist.shape[0]
    for z in range(z0, z1):
        for y in range(ny):
            for x in range(nx):
                if mask[z, y, x] == 0 or void[z, y, x]:
                    continue
                d = dist[z, y, x]
                total += d
                if d > top:
                    top = d
                n += 1
                b = int(d * inv_bw)
                if b >= nb:
                    b = nb - 1
                hist[b] += 1
    acc[0] = total
    acc[1] = top
    acc[2] = n


class MatterDistance(NamedTuple):
    """Distance statistics of the matter points.

    Attributes
    ----------
    mean, max : float
        mm (NaN if there is no void or no matter point).
    bin_edges : ndarray, shape (nb + 1,)
        Histogram bin edges, mm (``[k w, (k + 1) w)``).
    histogram : ndarray, shape (nb,)
        Fraction of matter points in each bin (sums to 1).
    counts : ndarray of int64, shape (nb,)
    bin_width : float
    """

    mean: float
    max: float
    bin_edges: np.ndarray
    histogram: np.ndarray
    counts: np.ndarray
    bin_width: float


def matter_distance(
    void: np.ndarray,
    mask: np.ndarray,
    spacing: Sequence[float] = (1.0, 1.0, 1.0),
    *,
    bin_width: float | None = None,
    threads: int | None = None,
) -> MatterDistance:
    """Mean, maximum and histogram of the matter-to-void distance, mm.

    Parameters
    ----------
    void, mask : ndarray of bool, shape (nz, ny, nx)
    spacing : (dz, dy, dx)
        Grid steps in mm, anisotropic allowed.
    bin_width : float, optional
        Histogram bin width in mm; default the largest grid step.
    threads : int, optional
        Threads for the transform and the statistics.

    Examples
    --------
    >>> import numpy as np
    >>> void = np.zeros((4, 1, 1), bool); void[0] = True
    >>> d = matter_distance(void, np.ones_like(void), (0.5, 1.0, 1.0))
    >>> d.mean, d.max
    (1.0, 1.5)
    """
    v, m, sp = check_field(void, mask, spacing)
    if bin_width is None:
        bin_width = max(sp)
    if not (np.isfinite(bin_width) and bin_width > 0):
        raise ValueError(f"bin_width = {bin_width!r} mm must be a positive length.")
    vm = void_in_mask(np.asarray(void), np.asarray(mask))
    nan = float("nan")
    empty = MatterDistance(
        nan, nan, np.array([0.0, bin_width]), np.zeros(1), np.zeros(1, np.int64), float(bin_width)
    )
    if v.size == 0 or not vm.any():
        return empty
    not_void = np.logical_not(vm)
    dist = edt.edt(not_void, anisotropy=sp, black_border=False, parallel=n_threads(threads))
    del not_void
    diag = float(np.sqrt(sum((n * s) ** 2 for n, s in zip(v.shape, sp, strict=True))))
    nb = int(diag / bin_width) + 2
    nz = v.shape[0]
    vu = vm.view(np.uint8)

    def run(z0: int, z1: int) -> tuple[np.ndarray, np.ndarray]:
        hist = np.zeros(nb, np.int64)
        acc = np.zeros(3)
        _stats_slab(dist, vu, m, z0, z1, 1.0 / bin_width, hist, acc)
        return hist, acc

    parts = over_slabs(run, nz, threads)
    counts = np.sum([p[0] for p in parts], axis=0)
    total = sum(p[1][0] for p in parts)
    top = max(p[1][1] for p in parts)
    n = sum(p[1][2] for p in parts)
    if n == 0:
        return empty
    last = int(np.flatnonzero(counts)[-1]) + 1
    counts = counts[:last]
    return MatterDistance(
        mean=float(total / n),
        max=float(top),
        bin_edges=np.arange(last + 1) * float(bin_width),
        histogram=counts / n,
        counts=counts,
        bin_width=float(bin_width),
    )
