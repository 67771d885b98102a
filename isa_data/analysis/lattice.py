"""One pass over the lattice: every neighbour count the local measures need.

Coordination numbers, directional connections and the intersection counts of the
surface estimator all look at a point and its lattice neighbours. Doing them in one
pass of one numba kernel reads the field once, which matters at 10^9 points.

Conventions (shared by every measure built on these counts):

* A point counts only inside the mask. Neighbours outside the field or outside the
  mask count as non-void **and** as not being part of the sample: a void point on the
  mask border is not given an interface with the air around a core, and the outer
  boundary of the sample is not void surface.
* The 13 "forward" lattice directions ``(dz, dy, dx)`` below, together with their
  opposites, are the 26 neighbour offsets. Each unordered pair of neighbouring points
  is visited once, from its first point along a forward direction.
* The surface estimator also needs void-matter pairs two steps apart along the 36
  ``FAR_DIRECTIONS``. Those only need counting, so they are counted on rows packed
  64 points to a machine word (xor, and, popcount), right after the byte pass over
  the same slab while it is in cache.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
from numba import njit

from ._common import check_field, mask_plane_step, over_slabs

__all__ = [
    "FAR_DIRECTIONS",
    "FORWARD_DIRECTIONS",
    "LatticeCounts",
    "lattice_counts",
    "neighbour_offsets",
]

#: The 13 lattice directions (dz, dy, dx) with a positive first non-zero component.
FORWARD_DIRECTIONS = np.array(
    [
        (dz, dy, dx)
        for dz in (-1, 0, 1)
        for dy in (-1, 0, 1)
        for dx in (-1, 0, 1)
        if (dz, dy, dx) > (0, 0, 0)
    ],
    dtype=np.int64,
)
#: The 36 further primitive lattice directions with components in -2..2 (at least one
#: of size 2), positive first: lines of the surface estimator only.
FAR_DIRECTIONS = np.array(
    [
        (dz, dy, dx)
        for dz in range(-2, 3)
        for dy in range(-2, 3)
        for dx in range(-2, 3)
        if (dz, dy, dx) > (0, 0, 0)
        and max(abs(dz), abs(dy), abs(dx)) == 2
        and math.gcd(abs(dz), abs(dy), abs(dx)) == 1
    ],
    dtype=np.int64,
)
#: Index in FORWARD_DIRECTIONS of the axis directions x, y, z.
AXIS_INDEX = {
    "x": int(np.flatnonzero((FORWARD_DIRECTIONS == (0, 0, 1)).all(axis=1))[0]),
    "y": int(np.flatnonzero((FORWARD_DIRECTIONS == (0, 1, 0)).all(axis=1))[0]),
    "z": int(np.flatnonzero((FORWARD_DIRECTIONS == (1, 0, 0)).all(axis=1))[0]),
}


def neighbour_offsets(connectivity: int) -> np.ndarray:
    """The neighbour offsets (dz, dy, dx) of 6-, 18- or 26-connectivity, shape (n, 3).

    6: faces; 18: faces and edges; 26: faces, edges and corners.
    """
    if connectivity not in (6, 18, 26):
        raise ValueError(
            f"connectivity = {connectivity!r} is not a 3-d lattice connectivity; "
            "use 6 (faces), 18 (faces, edges) or 26 (faces, edges, corners; the paper's)."
        )
    full = np.concatenate([FORWARD_DIRECTIONS, -FORWARD_DIRECTIONS])
    order = np.abs(full).sum(axis=1)
    limit = {6: 1, 18: 2, 26: 3}[connectivity]
    return np.ascontiguousarray(full[order <= limit])


class LatticeCounts(NamedTuple):
    """Raw neighbour counts of a void field inside its mask.

    Attributes
    ----------
    cn_counts : ndarray, int64, shape (27,)
        Number of void points with coordination number 0..26.
    pairs : ndarray, int64, shape (13,)
        Void-void neighbour pairs along each of ``FORWARD_DIRECTIONS``.
    interfaces : ndarray, int64, shape (13,)
        Void-matter neighbour pairs (both points in the mask) along each direction.
    far_interfaces : ndarray, int64, shape (36,)
        The same along ``FAR_DIRECTIONS`` (pairs p, p + d of points two steps apart).
    void_per_z, mask_per_z : ndarray, int64, shape (nz,)
        Void points and sample points of each z plane.
    connectivity : int
        Connectivity the coordination numbers were counted with.
    """

    cn_counts: np.ndarray
    pairs: np.ndarray
    interfaces: np.ndarray
    far_interfaces: np.ndarray
    void_per_z: np.ndarray
    mask_per_z: np.ndarray
    connectivity: int


@njit(nogil=True, cache=True, inline="always")
def _row_pairs(vf, mf, bp, bq, mbp, mbq, cp, cpb, cq, cqb, sbuf, nx, dx, cf):  # pragma: no cover
    # Pairs (point bp + x, point bq + x + dx) of two rows of the flat field (mask rows
    # at mbp, mbq: the same as bp, bq unless the mask is one plane for all z). Unsigned
    # indices from a common counter, branch-free bodies and no aliasing let LLVM
    # vectorise the loops; the counters (of planes cp, cq) are updated in separate loops.
    xa = 1 if dx < 0 else 0
    xb = nx - 1 if dx > 0 else nx
    n = np.uint64(xb - xa)
    ip = np.uint64(bp + xa)
    iq = np.uint64(bq + xa + dx)
    jp = np.uint64(mbp + xa)
    jq = np.uint64(mbq + xa + dx)
    d = 0
    s_tot = 0
    for x in range(n):
        mp = mf[jp + x]
        mq = mf[jq + x]
        a = vf[ip + x] & mp
        b = vf[iq + x] & mq
        d += np.int64(mp & mq & (a ^ b))
        s = a & b
        s_tot += np.int64(s)
        sbuf[x] = s
    if cf and s_tot:
        kp = np.uint64(cpb + xa)
        kq = np.uint64(cqb + xa + dx)
        for x in range(n):
            cp[kp + x] += sbuf[x]
        for x in range(n):
            cq[kq + x] += sbuf[x]
    return d, s_tot


_U1 = np.uint64(1)
_M1 = np.uint64(0x5555555555555555)
_M2 = np.uint64(0x3333333333333333)
_M4 = np.uint64(0x0F0F0F0F0F0F0F0F)
_H01 = np.uint64(0x0101010101010101)


@njit(nogil=True, cache=True, inline="always")
def _popcount(x):  # pragma: no cover - compiled
    # SWAR bit count; LLVM turns the idiom into the popcnt instruction.
    x = x - ((x >> _U1) & _M1)
    x = (x & _M2) + ((x >> np.uint64(2)) & _M2)
    x = (x + (x >> np.uint64(4))) & _M4
    return (x * _H01) >> np.uint64(56)


@njit(nogil=True, cache=True)
def _pack_planes(void, mask, z0, z1, pv, pm):  # pragma: no cover - compiled
    # Bit rows: pv = void & mask, pm = mask, 64 points of a row per word.
    _, ny, nx = void.shape
    zs = mask_plane_step(mask)
    for z in range(z0, z1):
        for y in range(ny):
            vr = void[z, y]
            mr = mask[z * zs, y]
            for w in range(pv.shape[2]):
                a = np.uint64(0)
                b = np.uint64(0)
                for bit in range(min(64, nx - 64 * w)):
                    x = 64 * w + bit
                    m = np.uint64(mr[x])
                    b |= m << np.uint64(bit)
                    a |= (np.uint64(vr[x]) & m) << np.uint64(bit)
                pv[z - z0, y, w] = a
                pm[z - z0, y, w] = b


@njit(nogil=True, cache=True)
def _far_slab(pv, pm, z0, z1, nz, far, out):  # pragma: no cover - compiled
    # Void-matter pairs along the far directions on bit rows; plane z0 is row 0 of pv.
    # Word w of row q shifted by dx (bit x holds point x + dx) is built from words w and
    # w +- 1. Flat indices, not row views: views in this loop cost reference counting.
    _, ny, nw = pv.shape
    v = pv.ravel()
    m = pm.ravel()
    zero = np.uint64(0)
    for i in range(far.shape[0]):
        dz = far[i, 0]
        dy = far[i, 1]
        dx = far[i, 2]
        s = np.uint64(abs(dx))
        r = np.uint64(64 - abs(dx))
        acc = np.uint64(0)
        for z in range(z0, min(z1, nz - dz)):
            for y in range(max(0, -dy), min(ny, ny - dy)):
                bp = ((z - z0) * ny + y) * nw
                bq = ((z - z0 + dz) * ny + y + dy) * nw
                for w in range(nw):
                    if dx == 0:
                        qv = v[bq + w]
                        qm = m[bq + w]
                    elif dx > 0:
                        nv = v[bq + w + 1] if w + 1 < nw else zero
                        nm = m[bq + w + 1] if w + 1 < nw else zero
                        qv = (v[bq + w] >> s) | (nv << r)
                        qm = (m[bq + w] >> s) | (nm << r)
                    else:
                        pv_ = v[bq + w - 1] if w > 0 else zero
                        pm_ = m[bq + w - 1] if w > 0 else zero
                        qv = (v[bq + w] << s) | (pv_ >> r)
                        qm = (m[bq + w] << s) | (pm_ >> r)
                    acc += _popcount(m[bp + w] & qm & (v[bp + w] ^ qv))
        out[i] += np.int64(acc)


@njit(nogil=True, cache=True)
def _lattice_slab(
    void, mask, z0, z1, forward, conn, cn, pairs, diffs, void_z, mask_z
):  # pragma: no cover - compiled
    # Coordination numbers are accumulated from the pairs into two rolling planes of
    # counters (plane z and z + 1), so each pair is read once, not twice.
    nz, ny, nx = void.shape
    nf = forward.shape[0]
    plane = ny * nx
    mplane = plane * mask_plane_step(mask)  # 0: one mask plane for all z
    vf = void.ravel()
    mf = mask.ravel()
    cur = np.zeros(plane, np.uint8)
    nxt = np.zeros(plane, np.uint8)
    scratch = np.zeros(plane, np.uint8)
    sbuf = np.zeros(nx, np.uint8)
    if z0 > 0:
        # Pairs from plane z0 - 1 into z0 belong to the previous slab's totals but
        # still add to the coordination numbers of plane z0.
        z = z0 - 1
        for y in range(ny):
            for i in range(nf):
                if forward[i, 0] != 1:
                    continue
                yy = y + forward[i, 1]
                if yy < 0 or yy >= ny:
                    continue
                _row_pairs(vf, mf, z * plane + y * nx, (z + 1) * plane + yy * nx,
                           z * mplane + y * nx, (z + 1) * mplane + yy * nx,
                           scratch, y * nx, cur, yy * nx, sbuf, nx, forward[i, 2], conn[i])
    for z in range(z0, z1):
        for y in range(ny):
            for i in range(nf):
                zz = z + forward[i, 0]
                yy = y + forward[i, 1]
                if zz >= nz or yy < 0 or yy >= ny:
                    continue
                cq = cur if zz == z else nxt
                d, s = _row_pairs(vf, mf, z * plane + y * nx, zz * plane + yy * nx,
                                  z * mplane + y * nx, zz * mplane + yy * nx,
                                  cur, y * nx, cq, yy * nx, sbuf, nx, forward[i, 2], conn[i])
                diffs[i] += d
                pairs[i] += s
        nv = 0
        nm = 0
        base = z * plane
        mbase = z * mplane
        for k in range(plane):
            m = mf[mbase + k]
            nm += m
            if vf[base + k] & m:
                nv += 1
                cn[cur[k]] += 1
        void_z[z] += nv
        mask_z[z] += nm
        cur, nxt = nxt, cur
        nxt[:] = 0


def lattice_counts(
    void: np.ndarray,
    mask: np.ndarray,
    *,
    connectivity: int = 26,
    threads: int | None = None,
) -> LatticeCounts:
    """Count coordination numbers, void pairs and void-matter pairs in one pass.

    Parameters
    ----------
    void, mask : ndarray of bool, shape (nz, ny, nx)
        Void field and sample mask. Void points outside the mask are ignored.
    connectivity : {6, 18, 26}
        Neighbourhood of the coordination numbers (26, the paper's, by default).
    threads : int, optional
        Worker threads over z slabs (default: all usable CPUs).

    Returns
    -------
    LatticeCounts

    Examples
    --------
    >>> import numpy as np
    >>> void = np.zeros((4, 4, 4), bool); void[1:3, 1:3, 1:3] = True
    >>> c = lattice_counts(void, np.ones_like(void))
    >>> int(c.cn_counts[7]), int(c.pairs[AXIS_INDEX["x"]])
    (8, 4)
    """
    v, m, _ = check_field(void, mask)
    neigh = neighbour_offsets(connectivity)
    conn = np.array(
        [int((neigh == d).all(axis=1).any()) for d in FORWARD_DIRECTIONS], dtype=np.uint8
    )
    nz = v.shape[0]

    def run(z0: int, z1: int) -> tuple[np.ndarray, ...]:
        cn = np.zeros(27, np.int64)
        pairs = np.zeros(13, np.int64)
        diffs = np.zeros(13, np.int64)
        far_diffs = np.zeros(len(FAR_DIRECTIONS), np.int64)
        vz = np.zeros(nz, np.int64)
        mz = np.zeros(nz, np.int64)
        _lattice_slab(v, m, z0, z1, FORWARD_DIRECTIONS, conn, cn, pairs, diffs, vz, mz)
        # far directions reach 2 planes on: pack the slab and those planes into bit rows
        top = min(nz, z1 + 2)
        nw = (v.shape[2] + 63) // 64
        pv = np.zeros((top - z0, v.shape[1], nw), np.uint64)
        pm = np.zeros_like(pv)
        _pack_planes(v, m, z0, top, pv, pm)
        _far_slab(pv, pm, z0, z1, nz, FAR_DIRECTIONS, far_diffs)
        return cn, pairs, diffs, far_diffs, vz, mz

    parts = over_slabs(run, nz, threads)
    cn, pairs, diffs, far_diffs, vz, mz = (sum(p[k] for p in parts) for k in range(6))
    return LatticeCounts(cn, pairs, diffs, far_diffs, vz, mz, connectivity)
