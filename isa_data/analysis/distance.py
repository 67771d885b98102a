"""Matter distance: Euclidean distance of every matter point to the nearest void point.

Matter points are the sample points (mask) that are not void. The distance is
physical (mm) on the anisotropic grid and exact: the separable squared-distance
transform of Felzenszwalb & Huttenlocher (Theory of Computing 8, 2012), one 1-d pass per
axis (x by two sweeps, then the lower envelope of parabolas along y and along z). The
last pass along z feeds the statistics directly, so the distance field itself is
never stored: one float32 field of squared distances is the only large temporary.
Planes are processed by threads over z slabs (passes x, y), then over y slabs (z).

Only void points inside the mask are targets; points outside the mask or the field
are never void, so a matter point near the sample boundary measures to the nearest
void of the sample, not to the air around. Compare samples only at equal resolution,
or with relative measures (paper).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import NamedTuple

import numpy as np
from numba import njit

from ._common import check_field, over_slabs

__all__ = ["MatterDistance", "matter_distance"]

_INF = np.float32(np.inf)


@njit(nogil=True, cache=True)
def _envelope(f, n, s, v, zb, out):  # pragma: no cover - compiled
    # out[q] = min_p f[p] + ((q - p) s)^2 over the n samples of f (inf = no site).
    k = -1
    for q in range(n):
        fq = f[q]
        if fq == np.inf:
            continue
        if k < 0:
            k = 0
            v[0] = q
            zb[0] = -np.inf
            zb[1] = np.inf
            continue
        xq = q * s
        while True:
            p = v[k]
            xp = p * s
            cut = ((fq + xq * xq) - (f[p] + xp * xp)) / (2.0 * (xq - xp))
            if cut <= zb[k]:
                k -= 1
            else:
                break
        k += 1
        v[k] = q
        zb[k] = cut
        zb[k + 1] = np.inf
    if k < 0:
        for q in range(n):
            out[q] = np.inf
        return
    j = 0
    for q in range(n):
        xq = q * s
        while zb[j + 1] < xq:
            j += 1
        d = xq - v[j] * s
        out[q] = d * d + f[v[j]]


#: Columns gathered together in the y and z passes: one 64-byte cache line of float32
#: per grid row instead of one per point, which matters once a plane outgrows the cache.
_BLOCK = 16


@njit(nogil=True, cache=True)
def _planes_xy(void, mask, z0, z1, dy, dx, sq):  # pragma: no cover - compiled
    _, ny, nx = void.shape
    fb = np.empty((_BLOCK, ny), np.float64)
    ob = np.empty((_BLOCK, ny), np.float64)
    v = np.empty(ny, np.int64)
    zb = np.empty(ny + 1, np.float64)
    for z in range(z0, z1):
        # along x: distance (in points) to the nearest void of the row, two sweeps
        for y in range(ny):
            row = sq[z, y]
            last = -1
            for x in range(nx):
                if void[z, y, x] and mask[z, y, x]:
                    last = x
                row[x] = np.inf if last < 0 else (x - last)
            last = -1
            for x in range(nx - 1, -1, -1):
                if void[z, y, x] and mask[z, y, x]:
                    last = x
                if last >= 0 and last - x < row[x]:
                    row[x] = last - x
            for x in range(nx):
                if row[x] != np.inf:
                    row[x] = (row[x] * dx) ** 2
        # along y: lower envelope per column, columns gathered in blocks
        for x0 in range(0, nx, _BLOCK):
            w = min(_BLOCK, nx - x0)
            for y in range(ny):
                for k in range(w):
                    fb[k, y] = sq[z, y, x0 + k]
            for k in range(w):
                _envelope(fb[k], ny, dy, v, zb, ob[k])
            for y in range(ny):
                for k in range(w):
                    sq[z, y, x0 + k] = ob[k, y]


@njit(nogil=True, cache=True)
def _columns_z(sq, void, mask, y0, y1, dz, inv_bw, hist, acc):  # pragma: no cover - compiled
    nz, _, nx = sq.shape
    fb = np.empty((_BLOCK, nz), np.float64)
    ob = np.empty((_BLOCK, nz), np.float64)
    v = np.empty(nz, np.int64)
    zb = np.empty(nz + 1, np.float64)
    nb = hist.shape[0]
    total = 0.0
    top = 0.0
    n = 0
    for y in range(y0, y1):
        for x0 in range(0, nx, _BLOCK):
            w = min(_BLOCK, nx - x0)
            for z in range(nz):
                for k in range(w):
                    fb[k, z] = sq[z, y, x0 + k]
            for k in range(w):
                _envelope(fb[k], nz, dz, v, zb, ob[k])
            for z in range(nz):
                for k in range(w):
                    x = x0 + k
                    d2 = ob[k, z]
                    if mask[z, y, x] == 0 or void[z, y, x] or d2 == np.inf:
                        continue  # not matter, or no void anywhere to measure to
                    d = np.sqrt(d2)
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
        Worker threads (default: all usable CPUs).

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
    nan = float("nan")
    empty = MatterDistance(
        nan, nan, np.array([0.0, bin_width]), np.zeros(1), np.zeros(1, np.int64), float(bin_width)
    )
    nz, ny, nx = v.shape
    if v.size == 0:
        return empty
    dz, dy, dx = sp
    sq = np.empty((nz, ny, nx), np.float32)
    over_slabs(lambda z0, z1: _planes_xy(v, m, z0, z1, dy, dx, sq), nz, threads)
    diag = float(np.sqrt(sum((k * s) ** 2 for k, s in zip(v.shape, sp, strict=True))))
    nb = int(diag / bin_width) + 2

    def run(y0: int, y1: int) -> tuple[np.ndarray, np.ndarray]:
        hist = np.zeros(nb, np.int64)
        acc = np.zeros(3)
        _columns_z(sq, v, m, y0, y1, dz, 1.0 / bin_width, hist, acc)
        return hist, acc

    parts = over_slabs(run, ny, threads)
    counts = np.sum([p[0] for p in parts], axis=0)
    total = sum(p[1][0] for p in parts)
    top = max(p[1][1] for p in parts)
    n = sum(p[1][2] for p in parts)
    if n == 0 or not np.isfinite(top):  # no matter point, or no void to measure to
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
