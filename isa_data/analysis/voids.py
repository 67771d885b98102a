"""Void reconstruction: 6-connected voids, their sizes, extents, contacts and percolation.

Two void points belong to the same void only if they share a face (6-connectivity), as
in the ISA papers. Decisions, for any field (virtual or CT):

* Only void points inside the mask are labelled.
* "Top" and "bottom" are the highest and lowest z planes that hold sample points. A
  void touches the top (bottom) if it has a point in that plane.
* A void touches the side if one of its points has a lateral face neighbour (along y
  or x) outside the mask or outside the field: for a disc, it reaches the mantle.
* A void percolates if it touches both top and bottom; ``effective_air_voids`` is the
  content of such voids (their points / sample points), per sample and per z plane.
* ``min_voxels`` drops voids smaller than that many points from the per-void table
  and from the Weibull fit (default 1: keep all, as the paper); percolation always
  uses every void.

Memory: :func:`voids` (what :func:`isa_data.analyse` uses) never holds a label field of
the whole sample. It labels slabs of z planes (cc3d; about 16 slabs per thread), sums
each slab's pieces in a nogil kernel, and joins pieces that touch across a slab
boundary by union-find. A void's pieces can only meet through slab boundary planes, so
the points per plane of a percolating void are those of pieces that reach a boundary
plane (or the top or bottom), which are the only ones counted per plane.
:func:`label_voids` still returns the whole label field for those who want it.
"""

from __future__ import annotations

import threading
from collections.abc import Sequence
from concurrent.futures import ThreadPoolExecutor
from typing import NamedTuple

import cc3d
import numpy as np
from numba import njit

from ._common import check_field, mask_plane_step, n_threads, over_slabs, void_in_mask

__all__ = ["Voids", "end_planes", "label_voids", "percolating", "void_table", "voids"]


def _label6(void: np.ndarray) -> tuple[np.ndarray, int]:
    """The package's one 6-connected labelling of a boolean field.

    Labels (uint32, 0 = not void) number the components 1..n in raster order of
    their first point (cc3d's order); every void labelling of isa-data comes here.
    """
    labels, n = cc3d.connected_components(
        np.ascontiguousarray(void, dtype=bool), connectivity=6, return_N=True,
        out_dtype=np.uint32,
    )
    return labels, int(n)


def end_planes(mask: np.ndarray, nz: int) -> tuple[int, int]:
    """(bottom, top): the lowest and highest z planes of a field of ``nz`` planes that
    hold sample points, or (-1, -1) when the mask is empty.

    ``mask`` may be the field's mask or its one plane (shape (1, ny, nx)) when the
    mask is the same in every plane. These are the planes "top" and "bottom" mean
    in the definition of percolation (:func:`percolating`).
    """
    has_sample = np.asarray(mask).reshape(np.shape(mask)[0], -1).any(axis=1)
    if np.shape(mask)[0] != nz:  # one mask plane for all z
        has_sample = np.repeat(has_sample, nz)
    planes = np.flatnonzero(has_sample) if nz else np.array([], int)
    return (int(planes[0]), int(planes[-1])) if planes.size else (-1, -1)


def percolating(labels: np.ndarray, mask: np.ndarray) -> np.ndarray:
    """Labels of the percolating voids: the one definition of "percolates" in isa-data.

    A void percolates when it has a point in both the bottom and the top plane of the
    sample, the lowest and highest z planes holding sample points (:func:`end_planes`):
    a channel through which a fluid can cross the sample from bottom to top.

    Parameters
    ----------
    labels : numpy.ndarray of int, shape (nz, ny, nx)
        A void label field (0 = not void), e.g. from :func:`label_voids`.
    mask : numpy.ndarray of bool
        The sample mask (or its one plane when it is the same in every plane).

    Returns
    -------
    numpy.ndarray
        The labels, sorted, without 0.

    Examples
    --------
    >>> import numpy as np
    >>> void = np.zeros((4, 3, 3), bool); void[:, 0, 0] = True; void[1:, 2, 2] = True
    >>> labels, _ = label_voids(void, np.ones_like(void))
    >>> percolating(labels, np.ones_like(void)).tolist()
    [1]
    """
    bottom, top = end_planes(mask, labels.shape[0])
    if bottom < 0:
        return np.array([], labels.dtype)
    up, down = np.unique(labels[top]), np.unique(labels[bottom])
    return np.intersect1d(up[up > 0], down[down > 0])


def label_voids(void: np.ndarray, mask: np.ndarray) -> tuple[np.ndarray, int]:
    """Label the 6-connected voids inside the mask.

    Returns the label field (uint32, 0 = not void, voids 1..n in raster order of their
    first point) and n. The field costs 4 bytes a point; :func:`voids` measures the
    voids without it.

    Examples
    --------
    >>> import numpy as np
    >>> void = np.zeros((1, 3, 3), bool); void[0, 0, 0] = void[0, 1, 1] = True
    >>> label_voids(void, np.ones_like(void))[1]   # corner contact does not connect
    2
    """
    v8, m8, _ = check_field(void, mask)
    return _label6(void_in_mask(v8, m8))


@njit(nogil=True, cache=True, inline="always")
def _count_point(count, lo, hi, lab, z, y, x):  # pragma: no cover - compiled
    """Add point (z, y, x) to label ``lab``'s size and bounding box."""
    count[lab] += 1
    for axis, c in enumerate((z, y, x)):
        if c < lo[lab, axis]:
            lo[lab, axis] = c
        if c > hi[lab, axis]:
            hi[lab, axis] = c


@njit(nogil=True, cache=True, inline="always")
def _on_side(mask, zm, y, x):  # pragma: no cover - compiled
    """Whether (y, x) lies on the field's edge or next to a point outside the mask."""
    _, ny, nx = mask.shape
    return (
        y == 0
        or y == ny - 1
        or x == 0
        or x == nx - 1
        or mask[zm, y - 1, x] == 0
        or mask[zm, y + 1, x] == 0
        or mask[zm, y, x - 1] == 0
        or mask[zm, y, x + 1] == 0
    )


@njit(nogil=True, cache=True)
def _void_slab(labels, mask, z0, z1, perc, count, lo, hi, side, perc_z, mask_z):  # pragma: no cover
    _, ny, nx = labels.shape
    zs = mask_plane_step(mask)
    for z in range(z0, z1):
        zm = z * zs
        pz = 0
        mz = 0
        for y in range(ny):
            for x in range(nx):
                mz += mask[zm, y, x]
                lab = labels[z, y, x]
                if lab == 0:
                    continue
                _count_point(count, lo, hi, lab, z, y, x)
                if perc[lab]:
                    pz += 1
                if side[lab] == 0 and _on_side(mask, zm, y, x):
                    side[lab] = 1
        perc_z[z] = pz
        mask_z[z] = mz


class Voids(NamedTuple):
    """The voids of a sample and its percolation.

    Per-void arrays (length n_kept, voids ordered by label) and sample-level values.

    Attributes
    ----------
    label : ndarray of int64
        Label of each kept void in the label field.
    voxels : ndarray of int64
        Points of each void.
    volume : ndarray of float
        Volume, mm^3 (points times voxel volume).
    lam : ndarray of float
        lambda = V / V_max (V_max: the largest kept void).
    extent : ndarray of float, shape (n_kept, 3)
        Bounding-box size along x, y, z in mm (points spanned times spacing).
    touches_top, touches_bottom, touches_side : ndarray of bool
    count : int
        Number of kept voids.
    total_count : int
        Number of voids before ``min_voxels``.
    percolates : bool
        Some void connects top and bottom.
    effective_air_voids : float
        Points of percolating voids / sample points.
    effective_profile : ndarray, shape (nz,)
        The same per z plane (NaN on planes without sample points).
    min_voxels : int
    """

    label: np.ndarray
    voxels: np.ndarray
    volume: np.ndarray
    lam: np.ndarray
    extent: np.ndarray
    touches_top: np.ndarray
    touches_bottom: np.ndarray
    touches_side: np.ndarray
    count: int
    total_count: int
    percolates: bool
    effective_air_voids: float
    effective_profile: np.ndarray
    min_voxels: int


def void_table(
    labels: np.ndarray,
    n: int,
    mask: np.ndarray,
    spacing: Sequence[float] = (1.0, 1.0, 1.0),
    *,
    min_voxels: int = 1,
    threads: int | None = None,
) -> Voids:
    """Per-void properties and percolation from a label field (see :func:`label_voids`).

    Parameters
    ----------
    labels : ndarray of unsigned int, shape (nz, ny, nx)
        0 = not void, 1..n = voids.
    n : int
        Number of labels.
    mask : ndarray of bool
        The sample mask the labels were made in.
    spacing : (dz, dy, dx)
        Grid steps, mm.
    min_voxels : int
        Keep only voids with at least this many points in the table (default 1: all).
    threads : int, optional
        Worker threads over z slabs.
    """
    _, m, (dz, dy, dx) = check_field(mask, mask, spacing)
    labels = np.ascontiguousarray(labels)
    if labels.shape != np.shape(mask) or labels.dtype.kind != "u":
        raise ValueError(
            f"labels must be an unsigned integer field of the mask's shape {np.shape(mask)}; "
            f"got {labels.dtype} {labels.shape}."
        )
    if int(min_voxels) < 1:
        raise ValueError(f"min_voxels = {min_voxels} must be at least 1 (1 keeps all voids).")
    nz = labels.shape[0]
    lowest, highest = end_planes(m, nz)
    perc = np.zeros(n + 1, np.uint8)
    if lowest >= 0:
        top = np.unique(labels[highest])
        bottom = np.unique(labels[lowest])
        top, bottom = top[top > 0], bottom[bottom > 0]
        perc[percolating(labels, m)] = 1
    else:
        top = bottom = np.array([], labels.dtype)
    perc_z = np.zeros(nz, np.int64)
    mask_z = np.zeros(nz, np.int64)
    big = np.iinfo(np.int64).max

    def run(z0: int, z1: int) -> tuple[np.ndarray, ...]:
        count = np.zeros(n + 1, np.int64)
        lo = np.full((n + 1, 3), big, np.int64)
        hi = np.full((n + 1, 3), -1, np.int64)
        side = np.zeros(n + 1, np.uint8)
        _void_slab(labels, m, z0, z1, perc, count, lo, hi, side, perc_z, mask_z)
        return count, lo, hi, side

    parts = over_slabs(run, nz, threads)
    count = np.sum([p[0] for p in parts], axis=0)
    lo = np.min([p[1] for p in parts], axis=0)
    hi = np.max([p[2] for p in parts], axis=0)
    side = np.max([p[3] for p in parts], axis=0).astype(bool)

    return _table(count, lo, hi, side, top, bottom, perc_z, mask_z, int(n), bool(perc.any()),
                  (dz, dy, dx), int(min_voxels))


def _table(
    count: np.ndarray,
    lo: np.ndarray,
    hi: np.ndarray,
    side: np.ndarray,
    top: np.ndarray,
    bottom: np.ndarray,
    perc_z: np.ndarray,
    mask_z: np.ndarray,
    n: int,
    percolates: bool,
    spacing: tuple[float, float, float],
    min_voxels: int,
) -> Voids:
    """The :class:`Voids` of per-label sums (index = label, 0 = not void)."""
    dz, dy, dx = spacing
    keep = np.flatnonzero(count >= int(min_voxels))
    keep = keep[keep > 0]
    voxels = count[keep]
    vmax = voxels.max() if voxels.size else 0
    extent = ((hi[keep] - lo[keep] + 1) * np.array([dz, dy, dx]))[:, ::-1]  # z,y,x -> x,y,z
    total = mask_z.sum()
    perc_points = perc_z.sum()
    with np.errstate(invalid="ignore", divide="ignore"):
        profile = np.where(mask_z > 0, perc_z / np.maximum(mask_z, 1), np.nan)
    return Voids(
        label=keep.astype(np.int64),
        voxels=voxels.astype(np.int64),
        volume=voxels * (dz * dy * dx),
        lam=voxels / vmax if vmax else voxels.astype(np.float64),
        extent=np.ascontiguousarray(extent, dtype=np.float64),
        touches_top=np.isin(keep, top),
        touches_bottom=np.isin(keep, bottom),
        touches_side=side[keep],
        count=int(keep.size),
        total_count=int(n),
        percolates=percolates,
        effective_air_voids=float(perc_points / total) if total else float("nan"),
        effective_profile=profile,
        min_voxels=int(min_voxels),
    )


@njit(nogil=True, cache=True)
def _piece_slab(labels, mask, z0, count, lo, hi, side, mask_z, bidx, bcount):  # pragma: no cover
    # As _void_slab, for the labels of one slab (planes z0...; local labels): sums per
    # local label, and points per plane of the labels listed in bidx (index >= 0).
    nzs, ny, nx = labels.shape
    zs = mask_plane_step(mask)
    for zl in range(nzs):
        z = z0 + zl
        zm = z * zs
        mz = 0
        for y in range(ny):
            for x in range(nx):
                mz += mask[zm, y, x]
                lab = labels[zl, y, x]
                if lab == 0:
                    continue
                _count_point(count, lo, hi, lab, z, y, x)
                b = bidx[lab]
                if b >= 0:
                    bcount[b, zl] += 1
                if side[lab] == 0 and _on_side(mask, zm, y, x):
                    side[lab] = 1
        mask_z[z] = mz


@njit(nogil=True, cache=True)
def _find(parent, i):  # pragma: no cover - compiled
    while parent[i] != i:
        parent[i] = parent[parent[i]]
        i = parent[i]
    return i


@njit(nogil=True, cache=True)
def _join(a, b, off_a, off_b, parent):  # pragma: no cover - compiled
    # Face contacts across a slab boundary: local label a[i] of the slab below touches
    # b[i] of the slab above. The smaller global id becomes the root, so a root is its
    # void's first piece.
    for i in range(a.size):
        ra = _find(parent, off_a + np.int64(a[i]))
        rb = _find(parent, off_b + np.int64(b[i]))
        if ra < rb:
            parent[rb] = ra
        elif rb < ra:
            parent[ra] = rb


@njit(nogil=True, cache=True)
def _roots(parent):  # pragma: no cover - compiled
    out = np.empty_like(parent)
    for g in range(parent.size):
        out[g] = _find(parent, g)
    return out


@njit(nogil=True, cache=True)
def _merge_pieces(final, count, lo, hi, side, gcount, glo, ghi, gside):  # pragma: no cover
    for g in range(1, final.size):
        f = final[g]
        gcount[f] += count[g]
        for k in range(3):
            if lo[g, k] < glo[f, k]:
                glo[f, k] = lo[g, k]
            if hi[g, k] > ghi[f, k]:
                ghi[f, k] = hi[g, k]
        if side[g] > gside[f]:
            gside[f] = side[g]


#: Voids are labelled in slabs of z planes: about this many slabs per worker thread
#: (the label field of a slab, 4 bytes a point, is the largest temporary) ...
_SLABS_PER_THREAD = 16
#: ... but not slabs of fewer points than this (the fixed cost of a slab).
_MIN_SLAB_POINTS = 1 << 21


def _slab_planes(nz: int, plane: int, workers: int) -> int:
    by_count = -(-nz // (_SLABS_PER_THREAD * workers))
    by_size = -(-_MIN_SLAB_POINTS // max(plane, 1))
    return max(1, min(nz, max(by_count, by_size)))


def voids(
    void: np.ndarray,
    mask: np.ndarray,
    spacing: Sequence[float] = (1.0, 1.0, 1.0),
    *,
    min_voxels: int = 1,
    threads: int | None = None,
) -> Voids:
    """Label the 6-connected voids and measure them (see :func:`void_table`).

    The same result as ``void_table(*label_voids(void, mask), mask, ...)``, labels
    included, without a label field of the whole sample: the voids are labelled in
    slabs of z planes (in threads), the pieces of a void in neighbouring slabs are
    joined through their face contacts across the slab boundary, and the voids are
    numbered in raster order of their first point, as :func:`label_voids` does (that
    is cc3d's order; the first piece of a void holds its first point). cc3d keeps the
    GIL, so the threads overlap one slab's labelling with other slabs' sums.

    Examples
    --------
    A vertical channel through the sample percolates; a small pore does not.

    >>> import numpy as np
    >>> void = np.zeros((5, 6, 6), bool)
    >>> void[:, 1, 1] = True; void[2, 3:5, 3:5] = True
    >>> v = voids(void, np.ones_like(void), (0.5, 1.0, 1.0))
    >>> v.count, v.voxels.tolist(), v.percolates, v.touches_side.tolist()
    (2, [5, 4], True, [False, False])
    """
    v8, m8, sp = check_field(void, mask, spacing)
    if int(min_voxels) < 1:
        raise ValueError(f"min_voxels = {min_voxels} must be at least 1 (1 keeps all voids).")
    nz, ny, nx = v8.shape
    if v8.size == 0:
        labels, n = label_voids(void, mask)
        return void_table(labels, n, mask, sp, min_voxels=min_voxels, threads=threads)
    ends = end_planes(m8, nz)
    workers = n_threads(threads)
    step = _slab_planes(nz, ny * nx, workers)
    bounds = [(z0, min(z0 + step, nz)) for z0 in range(0, nz, step)]
    mask_z = np.zeros(nz, np.int64)
    big = np.iinfo(np.int64).max

    # Face contacts across each slab boundary, as pairs (label below, label above) of
    # slab-local labels, made as soon as both slabs are done; a slab's end planes are
    # dropped once both of its boundaries are made (not kept for every slab).
    ends_of_slabs: dict[int, list[np.ndarray]] = {}
    contacts: dict[int, np.ndarray] = {}
    lock = threading.Lock()

    def keep_contacts(i: int, first: np.ndarray, last: np.ndarray) -> None:
        with lock:
            ends_of_slabs[i] = [first, last]
            for j in (i - 1, i):
                if j in ends_of_slabs and j + 1 in ends_of_slabs and j not in contacts:
                    a, b = ends_of_slabs[j][1], ends_of_slabs[j + 1][0]
                    both = (a != 0) & (b != 0)
                    contacts[j] = np.stack([a[both], b[both]])
            for j in (i - 1, i, i + 1):
                below = j == 0 or j - 1 in contacts
                above = j == len(bounds) - 1 or j in contacts
                if j in ends_of_slabs and below and above:
                    del ends_of_slabs[j]

    def piece(i: int, z0: int, z1: int) -> dict:
        ms = m8 if m8.shape[0] != nz else m8[z0:z1]
        vs = void_in_mask(v8[z0:z1], ms)
        lab, k = _label6(vs)
        del vs
        out: dict = {"k": k}
        # Labels present in a plane: flags, not np.unique (a sort of every plane).
        present = np.zeros(k + 1, bool)
        present[lab[0].ravel()] = True
        present[lab[-1].ravel()] = True
        for key, z in zip(("bottom", "top"), ends, strict=True):
            if z0 <= z < z1:
                here = np.zeros(k + 1, bool)
                here[lab[z - z0].ravel()] = True
                here[0] = False
                out[key] = np.flatnonzero(here)
                present |= here
        present[0] = False
        blabels = np.flatnonzero(present)
        bidx = np.full(k + 1, -1, np.int64)
        bidx[blabels] = np.arange(blabels.size)
        bcount = np.zeros((blabels.size, z1 - z0), np.int64)
        count = np.zeros(k + 1, np.int64)
        lo = np.full((k + 1, 3), big, np.int64)
        hi = np.full((k + 1, 3), -1, np.int64)
        side = np.zeros(k + 1, np.uint8)
        _piece_slab(lab, m8, z0, count, lo, hi, side, mask_z, bidx, bcount)
        out.update(count=count, lo=lo, hi=hi, side=side, blabels=blabels, bcount=bcount)
        keep_contacts(i, lab[0].copy(), lab[-1].copy())
        return out

    jobs = [(i, *b) for i, b in enumerate(bounds)]
    if len(bounds) == 1 or workers == 1:
        parts = [piece(*job) for job in jobs]
    else:
        with ThreadPoolExecutor(max_workers=min(workers, len(bounds))) as pool:
            parts = list(pool.map(lambda job: piece(*job), jobs))

    # Global ids: slab by slab, local labels in order (0 stays "not void").
    offsets = np.cumsum([0] + [p["k"] for p in parts])
    total = int(offsets[-1])
    parent = np.arange(total + 1, dtype=np.int64)
    for i in range(len(parts) - 1):
        _join(contacts[i][0], contacts[i][1], offsets[i], offsets[i + 1], parent)
    root = _roots(parent)
    is_root = root == np.arange(total + 1)
    is_root[0] = False
    rank = np.cumsum(is_root)  # voids numbered by their first piece = first point
    final = rank[root]
    final[0] = 0
    n = int(rank[-1])

    def stacked(key: str) -> np.ndarray:
        return np.concatenate([p[key][1:] for p in parts])

    gcount = np.zeros(n + 1, np.int64)
    glo = np.full((n + 1, 3), big, np.int64)
    ghi = np.full((n + 1, 3), -1, np.int64)
    gside = np.zeros(n + 1, np.uint8)
    lead = np.zeros((1, 3), np.int64)
    _merge_pieces(
        final,
        np.concatenate([[0], stacked("count")]),
        np.concatenate([lead, stacked("lo")]),
        np.concatenate([lead, stacked("hi")]),
        np.concatenate([[0], stacked("side")]).astype(np.uint8),
        gcount, glo, ghi, gside,
    )

    def ends_of(key: str) -> np.ndarray:
        got = [final[offsets[i] + p[key]] for i, p in enumerate(parts) if key in p]
        return np.unique(np.concatenate(got)) if got else np.array([], np.int64)

    # percolating() on the pieces: its definition (a point in both end planes) without
    # a label field of the whole sample.
    top, bottom = ends_of("top"), ends_of("bottom")
    perc = np.zeros(n + 1, bool)
    perc[np.intersect1d(top, bottom)] = True
    perc_z = np.zeros(nz, np.int64)
    for i, ((z0, z1), p) in enumerate(zip(bounds, parts, strict=True)):
        sel = perc[final[offsets[i] + p["blabels"]]]
        if sel.any():
            perc_z[z0:z1] += p["bcount"][sel].sum(axis=0)
    return _table(gcount, glo, ghi, gside.astype(bool), top, bottom, perc_z, mask_z, n,
                  bool(perc.any()), sp, int(min_voxels))
