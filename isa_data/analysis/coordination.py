"""Void coordination numbers and directional connections (delta_x, delta_y, delta_z).

The coordination number C_n of a void point is the number of its lattice neighbours
(26, 18 or 6 of them) that are void. Neighbours outside the field or outside the mask
count as non-void. The histogram is normalised by the number of void points so that
samples of any size or resolution compare.

delta_a is the number of void-void neighbour pairs along lattice axis a (points one
step apart along a, both void, both in the mask) divided by the number of void points.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from .lattice import AXIS_INDEX, LatticeCounts, lattice_counts

__all__ = [
    "Coordination",
    "coordination",
    "delta_anisotropy",
    "directional_connections",
]


class Coordination(NamedTuple):
    """Coordination-number statistics of the void points.

    Attributes
    ----------
    histogram : ndarray, shape (27,)
        Fraction of void points with C_n = 0..26 (sums to 1; zeros above the
        connectivity; NaN if there is no void point).
    mean : float
        Mean coordination number <C_n>.
    counts : ndarray of int64, shape (27,)
        Void points with each C_n.
    connectivity : int
    """

    histogram: np.ndarray
    mean: float
    counts: np.ndarray
    connectivity: int


def coordination(
    void: np.ndarray,
    mask: np.ndarray,
    *,
    connectivity: int = 26,
    counts: LatticeCounts | None = None,
    threads: int | None = None,
) -> Coordination:
    """Histogram and mean of the void coordination numbers.

    Parameters
    ----------
    void, mask : ndarray of bool, shape (nz, ny, nx)
    connectivity : {26, 18, 6}
        Which neighbours count (default 26, the paper's).
    counts : LatticeCounts, optional
        Counts already made by :func:`~isa_data.analysis.lattice.lattice_counts`
        (with the same connectivity); saves a pass over the field.

    Examples
    --------
    >>> import numpy as np
    >>> void = np.zeros((4, 4, 4), bool); void[1:3, 1:3, 1:3] = True
    >>> c = coordination(void, np.ones_like(void))
    >>> float(c.mean), float(c.histogram[7])
    (7.0, 1.0)
    """
    if counts is None:
        counts = lattice_counts(void, mask, connectivity=connectivity, threads=threads)
    elif counts.connectivity != connectivity:
        raise ValueError(
            f"the counts were made with connectivity {counts.connectivity}, "
            f"not the requested {connectivity}."
        )
    n = counts.cn_counts.sum()
    if n == 0:
        return Coordination(np.full(27, np.nan), float("nan"), counts.cn_counts, connectivity)
    hist = counts.cn_counts / n
    mean = float((np.arange(27) * counts.cn_counts).sum() / n)
    return Coordination(hist, mean, counts.cn_counts, connectivity)


def directional_connections(
    void: np.ndarray,
    mask: np.ndarray,
    *,
    counts: LatticeCounts | None = None,
    threads: int | None = None,
) -> np.ndarray:
    """delta along (x, y, z): void-void axis neighbour pairs / void points.

    Returns an array of shape (3,) in the order x, y, z (NaN without void points).

    Examples
    --------
    >>> import numpy as np
    >>> void = np.zeros((3, 3, 5), bool); void[1, 1, 1:4] = True   # a rod along x
    >>> directional_connections(void, np.ones_like(void)).round(4).tolist()
    [0.6667, 0.0, 0.0]
    """
    if counts is None:
        counts = lattice_counts(void, mask, threads=threads)
    n = counts.void_per_z.sum()
    pairs = np.array([counts.pairs[AXIS_INDEX[a]] for a in ("x", "y", "z")], dtype=np.float64)
    if n == 0:
        return np.full(3, np.nan)
    return pairs / n


def delta_anisotropy(delta: np.ndarray) -> np.ndarray:
    """Relative differences of delta: ``[(dx - dy) / dxy, (dz - dxy) / dxy]``, dxy = (dx + dy) / 2.

    The first measures anisotropy within the plane, the second cross-anisotropy
    (z against the plane), the paper's under 0.3 % and up to about 2.8 %.

    Examples
    --------
    >>> delta_anisotropy([1.0, 1.0, 1.1]).round(3).tolist()
    [0.0, 0.1]
    """
    dx, dy, dz = (float(d) for d in delta)
    dxy = 0.5 * (dx + dy)
    if not dxy > 0:
        return np.full(2, np.nan)
    return np.array([(dx - dy) / dxy, (dz - dxy) / dxy])
