"""Matter distance: Euclidean distance of every matter point to the nearest void point.

Matter points are the sample points (mask) that are not void. The distance is
physical (mm) on the anisotropic grid and exact: the separable squared-distance
transform of Felzenszwalb & Huttenlocher (Theory of Computing 8, 2012), one 1-d pass per
axis (x by two sweeps, then the lower envelope of parabolas along y and along z). The
last pass along z feeds the statistics directly, so the distance field itself is
never stored. A large field is done in bands of columns along x (up to 8): the float32
squared distances of one band (at most 64 MiB or half a byte a grid point) are the
only large temporary. In each band, planes are processed by threads over z slabs (passes x, y),
then over y slabs (z).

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

from ._common import check_field, mask_plane_step, over_slabs

__all__ = ["MatterDistance", "matter_distance"]

_INF = np.float32(np.inf)


@njit(nogil=True, cache=True)
def _envelope(f, n, s, v, zb, g, xv, out):  # pragma: no cover - compiled
    # out[q] = min_p f[p] + ((q - p) s)^2 over the n samples of f (inf = no site).
    # For each parabola p on the stack, its position xv = p s and g = f[p] + (p s)^2
    # are kept next to it (scratch g, xv), not recomputed from a load of f[p] at each
    # comparison; the arithmetic is unchanged, so is every result to the bit.
    k = -1
    for q in range(n):
        fq = f[q]
        if fq == np.inf:
            continue
        xq = q * s
        gq = fq + xq * xq
        if k < 0:
            k = 0
            v[0] = q
            xv[0] = xq
            g[0] = gq
            zb[0] = -np.inf
            zb[1] = np.inf
            continue
        while True:
            cut = (gq - g[k]) / (2.0 * (xq - xv[k]))
            if cut <= zb[k]:
                k -= 1
            else:
                break
        k += 1
        v[k] = q
        xv[k] = xq
        g[k] = gq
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
        d = xq - xv[j]
        out[q] = d * d + f[v[j]]


#: Columns gathered together in the y and z passes: one 64-byte cache line of float32
#: per grid row instead of one per point, which matters once a plane outgrows the cache.
_BLOCK = 16
#: The field is done in up to this many bands of columns along x (each a multiple of
#: _BLOCK wide): the squared distances of one band (nz x ny x band width float32, about
#: 4 / _X_BANDS bytes a grid point) are the only large temporary, not a whole field ...
_X_BANDS = 8
#: ... but only as many bands as it takes to bring that temporary under this size (or
#: under half a byte a point): small fields are done in one band, which is quicker.
_BAND_BYTES = 64 * 2**20


@njit(nogil=True, cache=True)
def _planes_xy(void, mask, z0, z1, xa, xb, dy, dx, sq):  # pragma: no cover - compiled
    # Squared in-plane distances of columns xa..xb of planes z0..z1 into sq[z, y, x - xa].
    _, ny, nx = void.shape
    zs = mask_plane_step(mask)
    w = xb - xa
    row = np.empty(w, np.float32)
    fb = np.empty((_BLOCK, ny), np.float64)
    ob = np.empty((_BLOCK, ny), np.float64)
    v = np.empty(ny, np.int64)
    zb = np.empty(ny + 1, np.float64)
    g = np.empty(ny, np.float64)
    xv = np.empty(ny, np.float64)
    for z in range(z0, z1):
        zm = z * zs
        # along x: distance (in points) to the nearest void of the row, two sweeps,
        # each started from the nearest void outside the band
        for y in range(ny):
            last = -1
            for x in range(xa - 1, -1, -1):
                if void[z, y, x] and mask[zm, y, x]:
                    last = x
                    break
            for x in range(xa, xb):
                if void[z, y, x] and mask[zm, y, x]:
                    last = x
                row[x - xa] = np.inf if last < 0 else (x - last)
            last = -1
            for x in range(xb, nx):
                if void[z, y, x] and mask[zm, y, x]:
                    last = x
                    break
            for x in range(xb - 1, xa - 1, -1):
                if void[z, y, x] and mask[zm, y, x]:
                    last = x
                if last >= 0 and last - x < row[x - xa]:
                    row[x - xa] = last - x
            out = sq[z, y]
            for k in range(w):
                out[k] = row[k]
                if row[k] != np.inf:
                    out[k] = (row[k] * dx) ** 2
        # along y: lower envelope per column, columns gathered in blocks
        for x0 in range(0, w, _BLOCK):
            bw = min(_BLOCK, w - x0)
            for y in range(ny):
                for k in range(bw):
                    fb[k, y] = sq[z, y, x0 + k]
            for k in range(bw):
                _envelope(fb[k], ny, dy, v, zb, g, xv, ob[k])
            for y in range(ny):
                for k in range(bw):
                    sq[z, y, x0 + k] = ob[k, y]


@njit(nogil=True, cache=True)
def _columns_z(sq, void, mask, xa, xb, y0, y1, dz, inv_bw, hist, acc, row_sum):  # pragma: no cover
    # Along z for columns xa..xb (sq[z, y, x - xa]) of rows y0..y1: statistics only.
    nz = sq.shape[0]
    zs = mask_plane_step(mask)
    w = xb - xa
    fb = np.empty((_BLOCK, nz), np.float64)
    ob = np.empty((_BLOCK, nz), np.float64)
    v = np.empty(nz, np.int64)
    zb = np.empty(nz + 1, np.float64)
    g = np.empty(nz, np.float64)
    xv = np.empty(nz, np.float64)
    nb = hist.shape[0]
    top = 0.0
    n = 0
    for y in range(y0, y1):
        total = 0.0
        for x0 in range(0, w, _BLOCK):
            bw = min(_BLOCK, w - x0)
            for z in range(nz):
                for k in range(bw):
                    fb[k, z] = sq[z, y, x0 + k]
            for k in range(bw):
                _envelope(fb[k], nz, dz, v, zb, g, xv, ob[k])
            for z in range(nz):
                for k in range(bw):
                    x = xa + x0 + k
                    d2 = ob[k, z]
                    if mask[z * zs, y, x] == 0 or void[z, y, x] or d2 == np.inf:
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
        row_sum[y] = total
    acc[0] = top
    acc[1] = n


def _bands(nz: int, ny: int, nx: int) -> list[tuple[int, int]]:
    """Column bands along x, each a multiple of _BLOCK wide (the last may be narrower)."""
    points = nz * ny * nx
    wanted = -(-4 * points // max(_BAND_BYTES, points // 2))
    blocks = -(-nx // _BLOCK)
    per = -(-blocks // max(1, min(_X_BANDS, wanted))) * _BLOCK
    return [(a, min(a + per, nx)) for a in range(0, nx, per)]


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
    diag = float(np.sqrt(sum((k * s) ** 2 for k, s in zip(v.shape, sp, strict=True))))
    nb = int(diag / bin_width) + 2
    bands = _bands(nz, ny, nx)
    buf = np.empty(nz * ny * (bands[0][1] - bands[0][0]), np.float32)
    counts = np.zeros(nb, np.int64)
    row_sums = np.zeros((len(bands), ny))
    top, n = 0.0, 0
    for i, (xa, xb) in enumerate(bands):
        band = buf[: nz * ny * (xb - xa)].reshape(nz, ny, xb - xa)  # contiguous

        def xy(z0: int, z1: int, xa: int = xa, xb: int = xb, band: np.ndarray = band) -> None:
            _planes_xy(v, m, z0, z1, xa, xb, dy, dx, band)

        def run(
            y0: int, y1: int, xa: int = xa, xb: int = xb, band: np.ndarray = band, i: int = i
        ) -> tuple[np.ndarray, np.ndarray]:
            hist = np.zeros(nb, np.int64)
            acc = np.zeros(2)
            _columns_z(band, v, m, xa, xb, y0, y1, dz, 1.0 / bin_width, hist, acc, row_sums[i])
            return hist, acc

        over_slabs(xy, nz, threads)
        for hist, acc in over_slabs(run, ny, threads):
            counts += hist
            top = max(top, float(acc[0]))
            n += int(acc[1])
    # Row sums added in a fixed (pairwise) order: the mean does not depend on threads.
    total = float(row_sums.sum())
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
