"""numba kernels of the direct 3D touch-and-stop packing (private; see
:mod:`isa_data.generator.direct3d`).

The 3D counterpart of :mod:`isa_data.generator._packing_kernels`, with the same model
and the same index design. Geometry: the volume has the bounding box
[-hx, hx] x [-hy, hy] x [0, h] (z measured from the bottom of the sample volume);
``disc`` selects the cylinder of radius hx, else the box. Spheres live in flat
arrays X, Y, Z, R, and for the queries also as rows P[i] = (x, y, z, r), so that a
neighbour's test reads one cache line (millions of spheres do not fit in cache; a
row's radius is copied in when its generation is filed). Uniform 3D grids register
each sphere by its centre (linked lists ``heads``/``nxt``): where the 2D packer has a
fine and a coarse grid, this one has a grid per size class (levels, below), since 3D
packings hold millions of spheres over two orders of magnitude of radius. Queries
search cubic shells of cells outwards and stop once no unvisited sphere can beat the
best value found: after shell k every unvisited centre is farther than k * cs from
the query point, so its gap is at least k * cs - (largest radius in that grid). A
one-level grid is the tuple (heads, cs, gnx, gny, gnz).

Screening works in two parts (the snapshot and the pool, below): candidates are
pre-screened in bulk against the spheres of finished generations stored in cell order,
and each batch only against the spheres placed since, in the level index. A
candidate's search (:func:`_screen_snapshot`, :func:`_screen_seed`) both rejects it and,
if it passes, gives the part of its static limit that the earlier spheres set, so that
growth needs no search of the index.

Where the time goes (a 50 mm cube to void ratio 0.35, 5.91 million spheres, one thread,
``benchmarks/profile_direct3d.py --side 50``: 10.3 to 10.6 s of CPU time, 1.7 to 1.8 us a
sphere, in a fast spell of this machine, where the code before the numpy error model
below took 11.2 s; 15.2 to 18.5 s in slow spells, and 14.6 s when the last round
measured): the pre-screen 50 % (about 20 million candidates, 0.26 us each; 26
million when each batch dropped the candidates past the last one it needed, before they
were gathered in tile order), sorting them by tile 4 %, the batches screened against
the level index and accepted 15 % (before a block of candidates was searched breadth
first, :func:`_screen_block`, a quarter), snapshots 13 % (86 merges 10 %, streaming the
rows at about the speed of a copy, 7 builds on finer grids 3 %), filing each grown
generation in the level index 1 %, growing the generations (static limits, contacts,
growth: one call each) 8 %, Python 8 %. A ninth of the CPU time of two threads used to
go to numba's reference counting of the arrays handed to helpers (a perf profile with
the JIT symbols mapped: NRT_incref and NRT_decref 11.5 %, before the error model and
the inlining that let numba prune them; under 1 % since). Before the snapshot (one search of
one level index for each candidate): 40 s, three quarters of it screening, most of that
waiting on memory (here a dependent load past 32 MB takes 130 to 200 ns). On two threads
drawing and pre-screening the pools, the snapshots run beside the rest: 5.8 to 15.1 s
wall and 10.7 to 28.2 s of CPU time as the machine's speed drifts (a pure Python loop
took 1.8 to 3.7 s within the hour; numpy's huge pages off: 2.2 to 3.3 s of page faults
in the kernel otherwise), both threads busy most of the time: in one run of 8.35 s, the
round before, the generations' thread spent 3.4 s on the batches, 1.2 s growing, 0.4 s
filing, 2.7 s pre-screening pieces of a pool the other thread had not finished and 0.3 s
in Python, the other 7.3 s pre-screening (4.8), merging (1.6), sorting by tile (0.5) and
building (0.4). The batches take longer than on one thread, as the level index spans the
spheres of about one pool more.

Every kernel that works on a range of particles ``[a_lo, a_hi)`` and writes only
their rows can run on disjoint ranges in threads (they release the GIL); results
never depend on how the ranges are cut.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

# One exact growth by events and one stepwise sweep (a radius is a radius in 2D and 3D)
# for the circle and the sphere packers.
from ._packing_kernels import grow_events, step_sweeps

# error_model "numpy": numba's default ("python") tests every division for a zero divisor
# and raises; those raise paths keep its reference-count pruning from removing the
# atomic incref / decref of each array a helper is given, on every call (12 a call of
# _screen_snapshot, 14 % of the pre-screen's time in a perf profile of the 50 mm cube;
# with it none, and the pre-screen takes 0.92 x the time). No divisor here can be zero
# (cell and tile sizes, positive counts); the results are the same bit for bit.
_JIT = {"nogil": True, "cache": True, "error_model": "numpy"}

_SPHERE = 4.0 * math.pi / 3.0
#: Candidates gathered at a time by prescreen (their copies stay in cache: 16384 are 0.5 MB).
_GATHER = 16384
#: Pre-screened candidates screened against the level index at a time (screen_and_accept),
#: and the most cells one of them may read there (more go to the search of _screen_seed).
_BLOCK = 128
_BLOCK_CELLS = 64


@njit(**_JIT)
def boundary_gap(px, py, pz, hx, hy, h, disc):
    """Largest radius of a sphere at (px, py, pz) that stays inside the volume."""
    if disc:
        g = hx - math.sqrt(px * px + py * py)
    else:
        g = min(hx - abs(px), hy - abs(py))
    return min(g, pz, h - pz)


@njit(**_JIT)
def _cell_of(px, py, pz, hx, hy, cs, gnx, gny, gnz):
    ix = min(max(int((px + hx) / cs), 0), gnx - 1)
    iy = min(max(int((py + hy) / cs), 0), gny - 1)
    iz = min(max(int(pz / cs), 0), gnz - 1)
    return ix, iy, iz


@njit(**_JIT)
def empty_grid(hx, hy, h, cs):
    """A grid of cell size ``cs`` over the bounding box, with no particle in it."""
    gnx = max(1, math.ceil(2.0 * hx / cs))
    gny = max(1, math.ceil(2.0 * hy / cs))
    gnz = max(1, math.ceil(h / cs))
    return np.full(gnx * gny * gnz, -1, dtype=np.int64), cs, gnx, gny, gnz


@njit(**_JIT)
def _grid_insert(grid, nxt, i, px, py, pz, hx, hy):
    heads, cs, gnx, gny, gnz = grid
    ix, iy, iz = _cell_of(px, py, pz, hx, hy, cs, gnx, gny, gnz)
    c = (iz * gny + iy) * gnx + ix
    nxt[i] = heads[c]
    heads[c] = i


@njit(**_JIT)
def _scan_cell(p, px, py, pz, P, use_r, nxt, lo, hi, exclude, best):
    """min(best, gaps of the particles of one cell's list starting at ``p``)."""
    while p >= 0:
        if lo <= p < hi and p != exclude:
            dx = P[p, 0] - px
            dy = P[p, 1] - py
            dz = P[p, 2] - pz
            g = math.sqrt(dx * dx + dy * dy + dz * dz)
            if use_r:
                g -= P[p, 3]
            if g < best:
                best = g
        p = nxt[p]
    return best


@njit(**_JIT)
def _axis_gap(p, lo, cs):
    """Distance from coordinate p to the cell [lo, lo + cs] along one axis."""
    if p < lo:
        return lo - p
    if p > lo + cs:
        return p - lo - cs
    return 0.0


@njit(**_JIT)
def _block_edge(px, py, pz, hx, hy, cs, ix, iy, iz, k):
    """Distance from p to the nearest face of the block of cells within k of cell (ix, iy,
    iz) (k = 0: the cell itself): no centre outside the block is nearer than that."""
    return min(px + hx - (ix - k) * cs, (ix + k + 1) * cs - px - hx,
               py + hy - (iy - k) * cs, (iy + k + 1) * cs - py - hy,
               pz - (iz - k) * cs, (iz + k + 1) * cs - pz)


@njit(**_JIT)
def _own_cell(px, py, pz, hx, hy, cs, gnx, gny, gnz):
    """(ix, iy, iz, distance from p to the nearest face of that cell) in a one-level grid:
    no centre outside the cell is nearer than that."""
    ix, iy, iz = _cell_of(px, py, pz, hx, hy, cs, gnx, gny, gnz)
    return ix, iy, iz, _block_edge(px, py, pz, hx, hy, cs, ix, iy, iz, 0)


# Inlined in _grid_min_gap, its one caller: a call to it kept that function's array
# arguments reference-counted, three atomic pairs a call (the batches' test against the
# mates and every static limit make one).
@njit(inline="always", **_JIT)
def _heads_min_gap(px, py, pz, P, use_r, heads, base, cs, gnx, gny, gnz, nxt, lo,
                   hi, exclude, hx, hy, rmax, best, stop_below):
    """min over the particles lo <= j < hi, j != exclude of one grid (cells
    heads[base:]) of d(p, c_j) - R_j (or d if not use_r); ``rmax`` bounds their radii.

    Cubic shells of cells outwards from p's cell; a cell (or a slab of them) whose
    nearest point is ``best + rmax`` or farther cannot improve ``best`` and is
    skipped; after shell k every unvisited centre is as far as the nearest face of the
    block searched (k * cs or more: p's own cell often settles it, where a seed's mates
    are a few millimetres apart and its reach a fraction of that). Starts from
    ``best`` (values above it are not wanted) and returns as soon as the minimum drops
    below ``stop_below`` (an overlap test needs no exact minimum).
    """
    ix, iy, iz = _cell_of(px, py, pz, hx, hy, cs, gnx, gny, gnz)
    k = 0
    while True:
        for cz in range(max(iz - k, 0), min(iz + k, gnz - 1) + 1):
            gz = _axis_gap(pz, cz * cs, cs)
            reach = best + rmax
            if gz >= reach:
                continue
            face_z = cz == iz - k or cz == iz + k
            for cy in range(max(iy - k, 0), min(iy + k, gny - 1) + 1):
                gy = _axis_gap(py, -hy + cy * cs, cs)
                reach = best + rmax
                gzy = gz * gz + gy * gy
                if gzy >= reach * reach:
                    continue
                row = base + (cz * gny + cy) * gnx
                if face_z or cy == iy - k or cy == iy + k:
                    # A face of the shell: the whole row of cells.
                    for cx in range(max(ix - k, 0), min(ix + k, gnx - 1) + 1):
                        p = heads[row + cx]
                        if p < 0:
                            continue
                        gx = _axis_gap(px, -hx + cx * cs, cs)
                        reach = best + rmax
                        if gzy + gx * gx < reach * reach:
                            best = _scan_cell(p, px, py, pz, P, use_r, nxt, lo, hi,
                                              exclude, best)
                else:
                    # Inside the shell's span in y and z: only its two x ends.
                    for cx in (ix - k, ix + k):
                        if 0 <= cx < gnx:
                            p = heads[row + cx]
                            if p < 0:
                                continue
                            gx = _axis_gap(px, -hx + cx * cs, cs)
                            reach = best + rmax
                            if gzy + gx * gx < reach * reach:
                                best = _scan_cell(p, px, py, pz, P, use_r, nxt, lo,
                                                  hi, exclude, best)
                if best < stop_below:
                    return best
        # Every centre not visited lies outside the block of cells searched, at least the
        # distance from p to the block's nearest face away (k * cs or more).
        edge = _block_edge(px, py, pz, hx, hy, cs, ix, iy, iz, k)
        if edge - rmax >= best:
            return best
        if (ix - k <= 0 and iy - k <= 0 and iz - k <= 0 and ix + k >= gnx - 1
                and iy + k >= gny - 1 and iz + k >= gnz - 1):
            return best
        k += 1


@njit(**_JIT)
def _grid_min_gap(px, py, pz, P, use_r, grid, nxt, lo, hi, exclude, hx, hy, rmax,
                  best, stop_below):
    """:func:`_heads_min_gap` on a one-level grid tuple, p's own cell read first: a
    generation's seeds are millimetres apart and the gaps asked for a fraction of that,
    so that the cell settles most searches (its shell k = 0 and exit, without the
    shells' loops: 24 against 105 ns a seed's static limit, 1,200 seeds in a 50 mm cube
    with limits of 0.05 mm; the test of a batch's candidate against its generation's
    seeds took 130 ns the whole way). Otherwise the whole search, which reads the cell
    again."""
    heads, cs, gnx, gny, gnz = grid
    ix, iy, iz, edge = _own_cell(px, py, pz, hx, hy, cs, gnx, gny, gnz)
    first = _scan_cell(heads[(iz * gny + iy) * gnx + ix], px, py, pz, P, use_r, nxt, lo, hi,
                       exclude, best)
    if first < stop_below or edge - rmax >= first:
        return first
    return _heads_min_gap(px, py, pz, P, use_r, heads, 0, cs, gnx, gny, gnz, nxt, lo,
                          hi, exclude, hx, hy, rmax, best, stop_below)


# ---------------------------------------------------------------------- the level index
# The spheres of one packing span two orders of magnitude in radius (0.02 to 5 mm), and
# millions of them are small. One grid per size class: level L has cells of
# c_0 * 2^L and holds the spheres with c_(L-1) < 2 r <= c_L (the top level also the
# larger ones), so that a query in level L reaches at most a couple of cells beyond
# its own whichever the sizes (a query of reach d visits about (2 d / c + 2)^3
# cells). An index is the tuple (heads, offsets, dims, cs, rmax):
# the cells of every level in one array, level L's at heads[offsets[L]:offsets[L+1]],
# its shape dims[L] = (gnx, gny, gnz), cell cs[L] and the largest radius it holds
# rmax[L] (0 while empty). ``lev[i]`` records the level particle i is filed in.


@njit(**_JIT)
def new_index(hx, hy, h, c0, n_levels):
    """An empty level index of ``n_levels`` levels, the finest of cell ``c0``."""
    offsets, dims, cs = level_grids(hx, hy, h, c0, n_levels)
    # int32 links (heads here, ``nxt`` in the driver): half the bytes of the cache lines a
    # query reads, measured 15 % faster screening; 2^31 spheres is beyond any volume.
    heads = np.full(offsets[n_levels], -1, dtype=np.int32)
    return heads, offsets, dims, cs, np.zeros(n_levels)


@njit(**_JIT)
def level_grids(hx, hy, h, c0, n_levels):
    """(offsets, dims, cs) of the levels of an index whose finest cells are ``c0``: level
    L has cells of c0 2^L, shape dims[L] and its cells at offsets[L]:offsets[L + 1]."""
    cs = np.empty(n_levels)
    dims = np.empty((n_levels, 3), dtype=np.int64)
    offsets = np.zeros(n_levels + 1, dtype=np.int64)
    for L in range(n_levels):
        c = c0 * 2.0**L
        cs[L] = c
        dims[L, 0] = max(1, math.ceil(2.0 * hx / c))
        dims[L, 1] = max(1, math.ceil(2.0 * hy / c))
        dims[L, 2] = max(1, math.ceil(h / c))
        offsets[L + 1] = offsets[L] + dims[L, 0] * dims[L, 1] * dims[L, 2]
    return offsets, dims, cs


@njit(**_JIT)
def _level_for(r, cs):
    """The level of a sphere of radius r: the first whose cells are 2 r or wider."""
    L = 0
    while L < cs.size - 1 and cs[L] < 2.0 * r:
        L += 1
    return L


@njit(**_JIT)
def _cell_index(index, L, px, py, pz, hx, hy):
    offsets, dims, cs = index[1], index[2], index[3]
    ix, iy, iz = _cell_of(px, py, pz, hx, hy, cs[L], dims[L, 0], dims[L, 1], dims[L, 2])
    return offsets[L] + (iz * dims[L, 1] + iy) * dims[L, 0] + ix


@njit(**_JIT)
def _index_insert(index, nxt, lev, i, L, px, py, pz, r, hx, hy):
    heads = index[0]
    c = _cell_index(index, L, px, py, pz, hx, hy)
    nxt[i] = heads[c]
    heads[c] = i
    lev[i] = L
    index[4][L] = max(index[4][L], r)


@njit(**_JIT)
def _index_remove(index, nxt, lev, i, px, py, pz, hx, hy):
    heads = index[0]
    c = _cell_index(index, lev[i], px, py, pz, hx, hy)
    if heads[c] == i:
        heads[c] = nxt[i]
        return
    p = heads[c]
    while nxt[p] != i:
        p = nxt[p]
    nxt[p] = nxt[i]


@njit(**_JIT)
def refile(X, Y, Z, R, P, lo, hi, index, nxt, lev, hx, hy):
    """File the grown generation [lo, hi) in the level of its final radius (its seeds
    were filed in level 0 with radius r0; a generation's radii are final once grown),
    and copy the radii into the query rows P. The ellipsoids' state files its seeds as
    it accepts them; the spheres' files a generation once grown (:func:`file_range`)."""
    cs = index[3]
    rmax = index[4]
    for i in range(lo, hi):
        P[i, 3] = R[i]
        L = _level_for(R[i], cs)
        if L != lev[i]:
            _index_remove(index, nxt, lev, i, X[i], Y[i], Z[i], hx, hy)
            _index_insert(index, nxt, lev, i, L, X[i], Y[i], Z[i], R[i], hx, hy)
        else:
            rmax[L] = max(rmax[L], R[i])


@njit(**_JIT)
def file_range(X, Y, Z, R, P, lo, n, index, nxt, lev, hx, hy):
    """File particles lo <= i < n in an index, each in the level of its radius at the head
    of its cell's list (so that every list runs from its newest particle to its oldest),
    and copy their radii into the query rows P.

    In two passes: the cells first, each reading its list's head (loads independent of
    one another, which overlap), then the links in index order (the lists of one pass,
    measured 52 to 85 against 187 ns a sphere filing 0.47 million spheres of a 50 mm
    cube in generations of 2,000 into a level index of 0.8 x their spacing)."""
    heads, cs, rmax = index[0], index[3], index[4]
    cells = np.empty(max(n - lo, 0), dtype=np.int64)
    touched = 0
    for t in range(n - lo):
        i = lo + t
        P[i, 3] = R[i]
        L = _level_for(R[i], cs)
        c = _cell_index(index, L, X[i], Y[i], Z[i], hx, hy)
        cells[t] = c
        lev[i] = L
        rmax[L] = max(rmax[L], R[i])
        touched += heads[c]
    for t in range(n - lo):
        c = cells[t]
        nxt[lo + t] = heads[c]
        heads[c] = lo + t
    return touched


@njit(**_JIT)
def level_maxima(R, lo, hi, cs, rmax):
    """rmax[L] = the largest radius of the particles lo <= i < hi in level L of an index
    of cells cs (0 where none)."""
    rmax[:] = 0.0
    for i in range(lo, hi):
        L = _level_for(R[i], cs)
        rmax[L] = max(rmax[L], R[i])


@njit(inline="always", **_JIT)
def _gap(P, j, px, py, pz):
    """d - R of the sphere in row j of P from (px, py, pz): one expression for every
    screening test (inlined), so that the same rounding decides whichever test meets it."""
    dx = P[j, 0] - px
    dy = P[j, 1] - py
    dz = P[j, 2] - pz
    return math.sqrt(dx * dx + dy * dy + dz * dz) - P[j, 3]


@njit(**_JIT)
def _scan_seed(p, px, py, pz, P, nxt, lim, margin, best):
    """One cell's list for :func:`_screen_seed`, down to sphere ``lim``: (min(best, gaps of
    its spheres), does one of them come closer than ``margin``)."""
    while p >= lim:
        g = _gap(P, p, px, py, pz)
        if g < margin:
            return best, True
        if g < best:
            best = g
        p = nxt[p]
    return best, False


@njit(**_JIT)
def _margin_box(px, py, pz, c, gnx, gny, gnz, reach, hx, hy):
    return (max(int((px - reach + hx) / c), 0), min(int((px + reach + hx) / c), gnx - 1),
            max(int((py - reach + hy) / c), 0), min(int((py + reach + hy) / c), gny - 1),
            max(int((pz - reach) / c), 0), min(int((pz + reach) / c), gnz - 1))


@njit(**_JIT)
def _screen_seed(px, py, pz, P, index, nxt, lim, hx, hy, margin, best):
    """A candidate seed against the spheres j >= ``lim`` of the index (all of finished
    generations): -1.0 if one comes closer than ``margin`` (d - R_j < margin), else
    min(best, d - R_j).

    Each cell's list runs from its newest sphere to its oldest (spheres are filed in
    order, each at the head), so the spheres below ``lim`` are its tail, and the walk
    stops at the first of them without reading its row: an index filed once serves every
    pool, whatever its snapshot (see :func:`screen_and_accept`).

    One search for both answers, each sphere read once:
    (a) the coarse levels, coarse first, in the box of cells within margin + rmax of p
        (most candidates that fail lie in a large sphere; the gaps met count towards
        the minimum);
    (b) the finest level, which holds most spheres, by shells from p's cell with the
        minimum's reach (best + rmax, never below margin + rmax while p survives);
    (c) the coarse levels again, fine first, in the box of the minimum's reach, but for
        the cells (a) read.
    """
    heads, offsets, dims, cs, rmax = index
    top = cs.size - 1
    for L in range(top, 0, -1):  # (a)
        if rmax[L] <= 0.0:
            continue
        c = cs[L]
        gnx, gny, gnz = dims[L, 0], dims[L, 1], dims[L, 2]
        x0, x1, y0, y1, z0, z1 = _margin_box(px, py, pz, c, gnx, gny, gnz, margin + rmax[L],
                                             hx, hy)
        base = offsets[L]
        for cz in range(z0, z1 + 1):
            for cy in range(y0, y1 + 1):
                row = base + (cz * gny + cy) * gnx
                for cx in range(x0, x1 + 1):
                    p = heads[row + cx]
                    if p >= lim:
                        best, hit = _scan_seed(p, px, py, pz, P, nxt, lim, margin, best)
                        if hit:
                            return -1.0
    if rmax[0] > 0.0:  # (b)
        c = cs[0]
        gnx, gny, gnz = dims[0, 0], dims[0, 1], dims[0, 2]
        r0max = rmax[0]
        ix, iy, iz = _cell_of(px, py, pz, hx, hy, c, gnx, gny, gnz)
        k = 0
        while True:
            for cz in range(max(iz - k, 0), min(iz + k, gnz - 1) + 1):
                gz = _axis_gap(pz, cz * c, c)
                reach = best + r0max
                if gz >= reach:
                    continue
                face_z = cz == iz - k or cz == iz + k
                for cy in range(max(iy - k, 0), min(iy + k, gny - 1) + 1):
                    gy = _axis_gap(py, -hy + cy * c, c)
                    reach = best + r0max
                    gzy = gz * gz + gy * gy
                    if gzy >= reach * reach:
                        continue
                    row = (cz * gny + cy) * gnx
                    step = 1 if face_z or cy == iy - k or cy == iy + k else 2 * k
                    for cx in range(ix - k, ix + k + 1, step):
                        if cx < 0 or cx >= gnx:
                            continue
                        gx = _axis_gap(px, -hx + cx * c, c)
                        reach = best + r0max
                        if gzy + gx * gx < reach * reach:
                            p = heads[row + cx]
                            if p >= lim:
                                best, hit = _scan_seed(p, px, py, pz, P, nxt, lim, margin, best)
                                if hit:
                                    return -1.0
            if k * c - r0max >= best:
                break
            if (ix - k <= 0 and iy - k <= 0 and iz - k <= 0 and ix + k >= gnx - 1
                    and iy + k >= gny - 1 and iz + k >= gnz - 1):
                break
            k += 1
    for L in range(1, top + 1):  # (c)
        if rmax[L] <= 0.0:
            continue
        c = cs[L]
        gnx, gny, gnz = dims[L, 0], dims[L, 1], dims[L, 2]
        a0, a1, b0, b1, d0, d1 = _margin_box(px, py, pz, c, gnx, gny, gnz, margin + rmax[L],
                                             hx, hy)
        x0, x1, y0, y1, z0, z1 = _margin_box(px, py, pz, c, gnx, gny, gnz, best + rmax[L],
                                             hx, hy)
        base = offsets[L]
        for cz in range(z0, z1 + 1):
            gz = _axis_gap(pz, cz * c, c)
            for cy in range(y0, y1 + 1):
                gy = _axis_gap(py, -hy + cy * c, c)
                gzy = gz * gz + gy * gy
                row = base + (cz * gny + cy) * gnx
                seen = d0 <= cz <= d1 and b0 <= cy <= b1
                for cx in range(x0, x1 + 1):
                    if seen and a0 <= cx <= a1:
                        continue
                    gx = _axis_gap(px, -hx + cx * c, c)
                    reach = best + rmax[L]
                    if gzy + gx * gx < reach * reach:
                        p = heads[row + cx]
                        if p >= lim:
                            best, hit = _scan_seed(p, px, py, pz, P, nxt, lim, margin, best)
                            if hit:
                                return -1.0
    return best


@njit(**_JIT)
def mates_grid(X, Y, Z, lo, hi, hx, hy, h):
    """A grid of the generation [lo, hi) alone (local indices), about one per cell."""
    n_g = hi - lo
    cs = (8.0 * hx * hy * h / max(n_g, 1)) ** (1.0 / 3.0)
    grid = empty_grid(hx, hy, h, cs)
    mnxt = np.empty(max(n_g, 1), dtype=np.int64)
    for a in range(n_g):
        _grid_insert(grid, mnxt, a, X[lo + a], Y[lo + a], Z[lo + a], hx, hy)
    return grid, mnxt


@njit(**_JIT)
def static_limits(a_lo, a_hi, s, X, Y, Z, P, F, lo, hi, mates, mnxt, hx, hy, slack, alone):
    """s[a] for members a_lo <= a < a_hi of the generation [lo, hi), and alone[a]: whether
    no mate lies within 2 s_a + slack, so that a owns no possible contact (see
    :func:`mate_pairs`; found from the same cell, most seeds of a late generation).

    s[a] = min(L_a, nn_a): L_a = F[lo + a], the largest radius sphere lo + a may reach
    given r_max, the walls and every sphere of earlier generations (those no longer
    grow; found when it was screened, see :func:`screen_and_accept`), and nn_a, the
    distance to its nearest generation mate b. Capping L_a at nn_a changes no contact:
    when L_a > nn_a the pair (a, b) is a candidate contact (nn_a < s_a + s_b) and b
    stops a before nn_a (at d/2, or at d - r_b > 0 away), in both growth rules.

    A seed's own cell of the mates grid mostly settles it (its limit is a fraction of
    the cell, the grid's spacing of the seeds), as in :func:`_grid_min_gap`; the cell is
    read here, as the nearest mate in it, beyond L_a too, tells whether the seed is
    alone, and the whole search is made only if a nearer mate could lie beyond its faces.
    """
    n_g = hi - lo
    Pg = P[lo:hi]
    heads, cs, gnx, gny, gnz = mates
    for a in range(a_lo, a_hi):
        i = lo + a
        px, py, pz = X[i], Y[i], Z[i]
        ix, iy, iz, edge = _own_cell(px, py, pz, hx, hy, cs, gnx, gny, gnz)
        near = _scan_cell(heads[(iz * gny + iy) * gnx + ix], px, py, pz, Pg, False, mnxt, 0, n_g,
                          a, np.inf)
        best = min(F[i], near)
        if edge < best:  # a mate beyond the cell's faces may be nearer: the whole search
            best = _grid_min_gap(px, py, pz, Pg, False, mates, mnxt, 0, n_g, a, hx, hy, 0.0,
                                 F[i], -np.inf)
        s[a] = best
        # Every mate is at least min(near, edge) away (the rounding margin as in
        # _owned_mates, on the safe side).
        reach = 2.0 * best + slack
        alone[a] = min(near, edge) > reach * (1.0 + 1e-9) + 1e-12


@njit(inline="always", **_JIT)
def _owned_mates(a, s, slack, X, Y, Z, lo, mates, mnxt, hx, hy, count_only, pb, pd, m):
    """The possible contacts (a, b) that mate a owns (see :func:`mate_pairs`): their number,
    or with ``count_only`` false, b and d_ab written to pb, pd from row m."""
    heads, cs, gnx, gny, gnz = mates
    xa = X[lo + a]
    ya = Y[lo + a]
    za = Z[lo + a]
    reach = 2.0 * s[a] + slack
    # A cell farther than the reach holds no possible contact: skipped (the rounding
    # margin keeps every cell the exact test could accept a mate in).
    far = reach * reach * (1.0 + 1e-9) + 1e-12
    # (ix, iy, iz from the coordinates, not by // and % of a cell index: numba's
    # Python-rounding integer division made this search three times slower.)
    ix, iy, iz, edge = _own_cell(xa, ya, za, hx, hy, cs, gnx, gny, gnz)
    kmax = 0 if edge * edge > far else int(reach / cs) + 1
    found = 0
    for cz in range(max(iz - kmax, 0), min(iz + kmax, gnz - 1) + 1):
        gz = _axis_gap(za, cz * cs, cs)
        for cy in range(max(iy - kmax, 0), min(iy + kmax, gny - 1) + 1):
            gy = _axis_gap(ya, -hy + cy * cs, cs)
            gzy = gz * gz + gy * gy
            if gzy > far:
                continue
            for cx in range(max(ix - kmax, 0), min(ix + kmax, gnx - 1) + 1):
                gx = _axis_gap(xa, -hx + cx * cs, cs)
                if gzy + gx * gx > far:
                    continue
                b = heads[(cz * gny + cy) * gnx + cx]
                while b >= 0:
                    if s[b] < s[a] or (s[b] == s[a] and b > a):
                        dx = X[lo + b] - xa
                        dy = Y[lo + b] - ya
                        dz = Z[lo + b] - za
                        d = math.sqrt(dx * dx + dy * dy + dz * dz)
                        if d < s[a] + s[b] + slack:
                            if not count_only:
                                pb[m + found] = b
                                pd[m + found] = d
                            found += 1
                    b = mnxt[b]
    return found


@njit(**_JIT)
def mate_pairs(s, alone, slack, X, Y, Z, lo, hi, mates, mnxt, hx, hy):
    """The pairs of mates of the generation [lo, hi) that may ever touch, d_ab < s_a + s_b
    + slack, as CSR rows (offsets, nb: absolute indices, nd: distances).

    Each pair is found by its member of the larger limit (the lower index on a tie),
    whose search reaches 2 s + slack: most seeds of a late generation sit in pores much
    smaller than the seeds' spacing, so that a search mostly reads the seed's own cell
    (a search of reach s_a + max s read its 27 nearest cells: 37 against 46 ns a seed,
    1,200 seeds in a 50 mm cube with limits of 0.05 mm; with the static limits' own
    cell, a 50 mm cube's growth took 1.38 to 1.67 s against 2.15 to 2.30 s, three
    alternating runs on two threads). A seed found ``alone`` by :func:`static_limits`
    (no mate within its reach, from the same cell) is not searched again: 18 to 30
    against 61 to 68 ns a seed for a late generation of 1,360. Counted first, then
    filled for the seeds that own some. The order of a row's pairs is immaterial to both
    growth rules (a minimum over them, an any-of test)."""
    n_g = hi - lo
    owned = np.empty(n_g, dtype=np.int64)
    empty_i = np.empty(0, dtype=np.int64)
    empty_f = np.empty(0)
    m = 0
    for a in range(n_g):
        owned[a] = 0 if alone[a] else _owned_mates(a, s, slack, X, Y, Z, lo, mates, mnxt, hx,
                                                   hy, True, empty_i, empty_f, 0)
        m += owned[a]
    pa = np.empty(m, dtype=np.int64)
    pb = np.empty(m, dtype=np.int64)
    pd = np.empty(m)
    offsets = np.zeros(n_g + 1, dtype=np.int64)
    t = 0
    for a in range(n_g):
        if owned[a]:
            _owned_mates(a, s, slack, X, Y, Z, lo, mates, mnxt, hx, hy, False, pb, pd, t)
            for q in range(t, t + owned[a]):
                pa[q] = a
                offsets[a + 1] += 1
                offsets[pb[q] + 1] += 1
            t += owned[a]
    for a in range(n_g):
        offsets[a + 1] += offsets[a]
    nb = np.empty(2 * m, dtype=np.int64)
    nd = np.empty(2 * m)
    fill = offsets[:n_g].copy()
    for q in range(m):
        a, b = pa[q], pb[q]
        nb[fill[a]] = lo + b
        nd[fill[a]] = pd[q]
        fill[a] += 1
        nb[fill[b]] = lo + a
        nd[fill[b]] = pd[q]
        fill[b] += 1
    return offsets, nb, nd


@njit(**_JIT)
def grow_generation(X, Y, Z, R, P, F, lo, hi, exact, dr, hx, hy, h, volume, volume_stop):
    """Grow the generation [lo, hi) by either rule (``exact``, else stepwise sweeps of dr):
    its mates grid, static limits (:func:`static_limits`), candidate contacts
    (:func:`mate_pairs`) and growth in one call, as the generations' thread runs them
    one after the other (thousands of generations: one call each instead of four with
    their Python between). Returns (matter volume, reached target)."""
    n_g = hi - lo
    mates, mnxt = mates_grid(X, Y, Z, lo, hi, hx, hy, h)
    s = np.empty(n_g)
    alone = np.empty(n_g, dtype=np.bool_)
    slack = 0.0 if exact else dr
    static_limits(0, n_g, s, X, Y, Z, P, F, lo, hi, mates, mnxt, hx, hy, slack, alone)
    offsets, nb, nd = mate_pairs(s, alone, slack, X, Y, Z, lo, hi, mates, mnxt, hx, hy)
    if exact:
        return grow_exact(R, lo, hi, s, offsets, nb, nd, volume, volume_stop)
    return grow_stepwise(R, lo, hi, s, offsets, nb, nd, dr, volume, volume_stop)


@njit(**_JIT)
def grow_exact(R, lo, hi, s, offsets, nb, nd, volume, volume_stop):
    """Grow generation [lo, hi) in the continuous limit dr -> 0.

    All growing spheres share one radius; a sphere stops at its first contact (wall,
    r_max, an earlier sphere: in ``s``; a mate: at d/2 if both grow, at d - r_j if the
    mate has stopped). Contacts are processed as events in radius order (the circle
    packer's :func:`grow_events`, in 3D). If the matter volume reaches ``volume_stop``
    between two events, the common radius is solved for exactly and everything stops.
    Returns (matter volume, reached target).
    """
    return grow_events(R, lo, hi, s, offsets, nb, nd, volume, volume_stop, 3)


@njit(**_JIT)
def grow_stepwise(R, lo, hi, s, offsets, nb, nd, dr, volume, volume_stop):
    """Grow generation [lo, hi) with the paper's sequential sweeps of fixed step dr.

    In each sweep the growing spheres are visited in order; a sphere takes the step
    r -> r + dr if it stays within its static limit (r_max, walls, earlier spheres)
    and touches no mate (seeing the radii its predecessors reached in this sweep),
    else it stops for good. The void ratio is checked after every sweep.
    Returns (matter volume, reached the target).
    """
    return step_sweeps(R, lo, s[: hi - lo], offsets, nb, nd, dr, volume, volume_stop, 3)


# ------------------------------------------------------------- the snapshot and the pool
# Screening is memory-bound: a candidate that passes reads some 60 cells and 40 spheres
# scattered over hundreds of megabytes. So the spheres are screened in two parts
# (direct3d._Spheres): the spheres of finished generations below n1, frozen in a
# snapshot whose spheres are stored in cell order (CSR, one run of rows per cell), and
# the spheres since, in the small level index above. A pool of candidates drawn ahead
# from the random stream is pre-screened against the snapshot tile by tile (the coarse
# levels read once a tile, consecutive queries reading neighbouring memory); each
# candidate's own batch then only screens it against the spheres since n1 (for a pool
# pre-screened ahead, n1 is the generation seeded when it was drawn: the level index
# then spans the spheres of one pool more). The level index is filed once, each
# generation as it is grown, and never refiled for a new pool: its lists run from the
# newest sphere to the oldest and a search stops at n1, so the spheres a later snapshot
# holds are never read again (filing them anew for each pool took 0.8 s of the
# generations' thread on a 50 mm cube). Spheres only grow and are
# never removed, and a minimum over two sets is the minimum over their union, so the
# two parts give exactly the gaps one search of everything gives.


@njit(**_JIT)
def build_snapshot(P, n1, offsets, dims, cs, hx, hy, start, cell, Ps):
    """File the spheres 0 <= i < n1 (final radii in P) by level and cell, in cell order.

    ``start`` (offsets[-1] + 1 entries), ``cell`` (n1) and ``Ps`` (n1 x 4) are buffers
    the caller may reuse; on return sphere rows of global cell c are Ps[start[c]:start[c
    + 1]], and the result is the snapshot tuple (start, Ps, offsets, dims, cs, rmax).
    """
    n_cells = offsets[-1]
    rmax = np.zeros(cs.size)
    start[: n_cells + 1] = 0
    for i in range(n1):
        L = _level_for(P[i, 3], cs)
        ix, iy, iz = _cell_of(P[i, 0], P[i, 1], P[i, 2], hx, hy, cs[L], dims[L, 0], dims[L, 1],
                              dims[L, 2])
        cell[i] = offsets[L] + (iz * dims[L, 1] + iy) * dims[L, 0] + ix
        rmax[L] = max(rmax[L], P[i, 3])
    # The counts in a loop of their own: its scattered increments overlap (see file_range).
    for i in range(n1):
        start[cell[i] + 1] += 1
    for c in range(n_cells):
        start[c + 1] += start[c]
    # start[c] is the fill cursor of cell c; once filled it is the start of cell c + 1.
    for i in range(n1):
        c = cell[i]
        j = start[c]
        start[c] = j + 1
        Ps[j, 0] = P[i, 0]
        Ps[j, 1] = P[i, 1]
        Ps[j, 2] = P[i, 2]
        Ps[j, 3] = P[i, 3]
    for c in range(n_cells, 0, -1):
        start[c] = start[c - 1]
    start[0] = 0
    return start, Ps, offsets, dims, cs, rmax


@njit(**_JIT)
def _scan_run(a, b, px, py, pz, Ps, margin, best):
    """min(best, gaps of the snapshot rows a <= j < b), or (best, True) at once if one
    comes closer than ``margin`` (every row of a snapshot is of an earlier generation)."""
    for j in range(a, b):
        g = _gap(Ps, j, px, py, pz)
        if g < margin:
            return best, True
        if g < best:
            best = g
    return best, False


@njit(**_JIT)
def _screen_snapshot(px, py, pz, snap, hx, hy, margin, best, top):
    """:func:`_screen_seed` against the levels 0..top of a snapshot: -1.0 if a sphere
    comes closer than ``margin``, else min(best, d - R_j over their spheres).

    The same three parts, (a) coarse levels in the box of margin + rmax, (b) the finest
    level by shells, (c) coarse levels in the box of the minimum's reach but for what
    (a) read; a row of cells along x is one run of rows in the snapshot.
    """
    start, Ps, offsets, dims, cs, rmax = snap
    for L in range(top, 0, -1):  # (a)
        if rmax[L] <= 0.0:
            continue
        c = cs[L]
        gnx, gny, gnz = dims[L, 0], dims[L, 1], dims[L, 2]
        x0, x1, y0, y1, z0, z1 = _margin_box(px, py, pz, c, gnx, gny, gnz, margin + rmax[L],
                                             hx, hy)
        base = offsets[L]
        for cz in range(z0, z1 + 1):
            for cy in range(y0, y1 + 1):
                row = base + (cz * gny + cy) * gnx
                best, hit = _scan_run(start[row + x0], start[row + x1 + 1], px, py, pz, Ps,
                                      margin, best)
                if hit:
                    return -1.0
    if rmax[0] > 0.0:  # (b)
        c = cs[0]
        gnx, gny, gnz = dims[0, 0], dims[0, 1], dims[0, 2]
        r0max = rmax[0]
        ix, iy, iz = _cell_of(px, py, pz, hx, hy, c, gnx, gny, gnz)
        # Shells 0 and 1 at once (shell 0 alone never ends a search): each row of the
        # block of 3 x 3 x 3 cells is one run, where the shells read its middle row in three.
        k = 1
        while True:
            for cz in range(max(iz - k, 0), min(iz + k, gnz - 1) + 1):
                gz = _axis_gap(pz, cz * c, c)
                reach = best + r0max
                if gz >= reach:
                    continue
                face_z = k == 1 or cz == iz - k or cz == iz + k
                for cy in range(max(iy - k, 0), min(iy + k, gny - 1) + 1):
                    gy = _axis_gap(py, -hy + cy * c, c)
                    reach = best + r0max
                    gzy = gz * gz + gy * gy
                    far = reach * reach
                    if gzy >= far:
                        continue
                    row = (cz * gny + cy) * gnx
                    if face_z or cy == iy - k or cy == iy + k:
                        # A face of the shell: the run of its cells within reach.
                        a = max(ix - k, 0)
                        b = min(ix + k, gnx - 1)
                        while a <= b and gzy + _axis_gap(px, -hx + a * c, c) ** 2 >= far:
                            a += 1
                        while b >= a and gzy + _axis_gap(px, -hx + b * c, c) ** 2 >= far:
                            b -= 1
                        if a <= b:
                            best, hit = _scan_run(start[row + a], start[row + b + 1], px, py,
                                                  pz, Ps, margin, best)
                            if hit:
                                return -1.0
                    else:
                        for cx in (ix - k, ix + k):  # inside the shell's span: its x ends
                            if 0 <= cx < gnx:
                                gx = _axis_gap(px, -hx + cx * c, c)
                                if gzy + gx * gx < far:
                                    best, hit = _scan_run(start[row + cx], start[row + cx + 1],
                                                          px, py, pz, Ps, margin, best)
                                    if hit:
                                        return -1.0
            if k * c - r0max >= best:
                break
            if (ix - k <= 0 and iy - k <= 0 and iz - k <= 0 and ix + k >= gnx - 1
                    and iy + k >= gny - 1 and iz + k >= gnz - 1):
                break
            k += 1
    for L in range(1, top + 1):  # (c)
        if rmax[L] <= 0.0:
            continue
        c = cs[L]
        gnx, gny, gnz = dims[L, 0], dims[L, 1], dims[L, 2]
        a0, a1, b0, b1, d0, d1 = _margin_box(px, py, pz, c, gnx, gny, gnz, margin + rmax[L],
                                             hx, hy)
        x0, x1, y0, y1, z0, z1 = _margin_box(px, py, pz, c, gnx, gny, gnz, best + rmax[L],
                                             hx, hy)
        if x0 >= a0 and x1 <= a1 and y0 >= b0 and y1 <= b1 and z0 >= d0 and z1 <= d1:
            continue  # (a) read the whole box (most candidates: their minimum is small)
        base = offsets[L]
        for cz in range(z0, z1 + 1):
            for cy in range(y0, y1 + 1):
                row = base + (cz * gny + cy) * gnx
                if d0 <= cz <= d1 and b0 <= cy <= b1:  # (a) read [a0, a1] of this row
                    hit = False
                    if x0 < a0:
                        best, hit = _scan_run(start[row + x0], start[row + min(a0, x1 + 1)],
                                              px, py, pz, Ps, margin, best)
                    if a1 < x1 and not hit:
                        best, hit = _scan_run(start[row + max(a1 + 1, x0)],
                                              start[row + x1 + 1], px, py, pz, Ps, margin, best)
                else:
                    best, hit = _scan_run(start[row + x0], start[row + x1 + 1], px, py, pz,
                                          Ps, margin, best)
                if hit:
                    return -1.0
    return best


@njit(**_JIT)
def tile_order(cand, hx, hy, h, t, order, tiles):
    """Sort the candidates (uniforms in [0, 1)^3 mapped to the bounding box) by their tile,
    a cube of side ``t`` (a counting sort, stable): order[j] is the j-th candidate and
    tiles[j] its tile (row-major, x fastest). Returns the tile grid's (tx, ty)."""
    tx = max(1, math.ceil(2.0 * hx / t))
    ty = max(1, math.ceil(2.0 * hy / t))
    tz = max(1, math.ceil(h / t))
    m = cand.shape[0]
    key = np.empty(m, dtype=np.int32)
    for q in range(m):
        ix = min(int(cand[q, 0] * 2.0 * hx / t), tx - 1)
        iy = min(int(cand[q, 1] * 2.0 * hy / t), ty - 1)
        iz = min(int(cand[q, 2] * h / t), tz - 1)
        key[q] = (iz * ty + iy) * tx + ix
    count = np.zeros(tx * ty * tz + 1, dtype=np.int64)
    for q in range(m):
        count[key[q] + 1] += 1
    for b in range(tx * ty * tz):
        count[b + 1] += count[b]
    for q in range(m):
        b = key[q]
        order[count[b]] = q
        tiles[count[b]] = b
        count[b] += 1
    return tx, ty


@njit(**_JIT)
def _gather_tile(snap, L_lo, bx0, bx1, by0, by1, bz0, bz1, cutoff, margin, hx, hy, S):
    """The spheres of levels L_lo.. of the snapshot whose gap to the box is below
    ``cutoff``, into the rows of S (grown as needed): (S, count), count -1 if one of them
    leaves no room for a seed anywhere in the box (its farthest corner is within the
    margin of it)."""
    start, Ps, offsets, dims, cs, rmax = snap
    m = 0
    # Kept if the box comes within cutoff of it (a little more, never less: the test at a
    # point of the box rounds differently).
    near = cutoff * (1.0 + 1e-9) + 1e-12
    for L in range(cs.size - 1, L_lo - 1, -1):  # large spheres first: most rejections
        if rmax[L] <= 0.0:
            continue
        c = cs[L]
        gnx, gny, gnz = dims[L, 0], dims[L, 1], dims[L, 2]
        reach = cutoff + rmax[L]
        x0 = max(int((bx0 - reach + hx) / c), 0)
        x1 = min(int((bx1 + reach + hx) / c), gnx - 1)
        y0 = max(int((by0 - reach + hy) / c), 0)
        y1 = min(int((by1 + reach + hy) / c), gny - 1)
        z0 = max(int((bz0 - reach) / c), 0)
        z1 = min(int((bz1 + reach) / c), gnz - 1)
        base = offsets[L]
        for cz in range(z0, z1 + 1):
            for cy in range(y0, y1 + 1):
                row = base + (cz * gny + cy) * gnx
                for j in range(start[row + x0], start[row + x1 + 1]):
                    x, y, z, r = Ps[j, 0], Ps[j, 1], Ps[j, 2], Ps[j, 3]
                    dx = max(bx0 - x, 0.0, x - bx1)
                    dy = max(by0 - y, 0.0, y - by1)
                    dz = max(bz0 - z, 0.0, z - bz1)
                    if dx * dx + dy * dy + dz * dz >= (r + near) ** 2:
                        continue
                    fx = max(x - bx0, bx1 - x)
                    fy = max(y - by0, by1 - y)
                    fz = max(z - bz0, bz1 - z)
                    if fx * fx + fy * fy + fz * fz < ((r + margin) * (1.0 - 1e-9)) ** 2:
                        return S, -1
                    if m == S.shape[0]:
                        bigger = np.empty((2 * m, 4))
                        bigger[:m] = S
                        S = bigger
                    S[m, 0] = x
                    S[m, 1] = y
                    S[m, 2] = z
                    S[m, 3] = r
                    m += 1
    return S, m


@njit(**_JIT)
def prescreen(order, tiles, q_lo, q_hi, cand, ok, best, snap, margin, hx, hy, h, disc,
              r_max, t, tx, ty, cutoff, L_tile):
    """Candidates order[q], q_lo <= q < q_hi (sorted by tiles of side t: tile_order),
    against the snapshot: ok[c] whether a sphere of radius ``margin`` at candidate c fits
    inside the volume and clear of the snapshot's spheres, and if so best[c] = min(r_max,
    its wall gap, its gaps d - R_j to them).

    The coarse levels (L_tile and above) are read once a tile: their spheres within
    ``cutoff`` of the tile, against which each of its candidates is tested one by one;
    the finer levels by the search of each candidate (:func:`_screen_snapshot`). That is
    exact for a minimum below ``cutoff`` (a coarse sphere left out is farther); a
    candidate whose minimum is not below it is searched again in every level. Writes
    only the rows of its candidates, so threads may take disjoint q (a tile cut in two
    is read twice).
    """
    # The candidates in tile order are scattered over the pool's arrays (tens of MB): they
    # are gathered first and their results scattered last, _GATHER at a time, in tight
    # loops whose independent loads and stores overlap, instead of a miss or three per
    # candidate between the searches. Measured on a 50 mm cube to 0.35 on one thread (26
    # million candidates): 6.5 to 7.0 s against 11.0 to 11.1 s reading them in place.
    for a in range(q_lo, q_hi, _GATHER):
        _prescreen_part(order, tiles, a, min(a + _GATHER, q_hi), cand, ok, best, snap, margin,
                        hx, hy, h, disc, r_max, t, tx, ty, cutoff, L_tile)


@njit(**_JIT)
def _prescreen_part(order, tiles, q_lo, q_hi, cand, ok, best, snap, margin, hx, hy, h, disc,
                    r_max, t, tx, ty, cutoff, L_tile):
    """:func:`prescreen` of order[q_lo:q_hi], its candidates gathered first."""
    top = snap[4].size - 1
    S = np.empty((64, 4))
    n_q = q_hi - q_lo
    pts = np.empty((n_q, 3))
    for j in range(n_q):
        c = order[q_lo + j]
        pts[j, 0] = -hx + 2.0 * hx * cand[c, 0]
        pts[j, 1] = -hy + 2.0 * hy * cand[c, 1]
        pts[j, 2] = h * cand[c, 2]
    res_ok = np.zeros(n_q, dtype=np.bool_)
    res_best = np.empty(n_q)
    q = q_lo
    while q < q_hi:
        tile = tiles[q]
        e = q + 1
        while e < q_hi and tiles[e] == tile:
            e += 1
        ix = tile % tx
        iy = (tile // tx) % ty
        iz = tile // (tx * ty)
        bx0 = -hx + ix * t
        by0 = -hy + iy * t
        bz0 = iz * t
        S, m = _gather_tile(snap, L_tile, bx0, min(bx0 + t, hx), by0, min(by0 + t, hy), bz0,
                            min(bz0 + t, h), cutoff, margin, hx, hy, S)
        if m < 0:
            q = e
            continue
        for j in range(q - q_lo, e - q_lo):
            px = pts[j, 0]
            py = pts[j, 1]
            pz = pts[j, 2]
            wall = boundary_gap(px, py, pz, hx, hy, h, disc)
            if wall < margin:
                continue
            v0 = min(r_max, wall)
            v, hit = _scan_run(0, m, px, py, pz, S, margin, v0)
            if hit:
                continue
            v = _screen_snapshot(px, py, pz, snap, hx, hy, margin, v, L_tile - 1)
            if v >= cutoff:  # a coarse sphere beyond the cutoff may be nearer: all levels
                v = _screen_snapshot(px, py, pz, snap, hx, hy, margin, v0, top)
            if v < 0.0:
                continue
            res_ok[j] = True
            res_best[j] = v
        q = e
    for j in range(n_q):
        c = order[q_lo + j]
        ok[c] = res_ok[j]
        best[c] = res_best[j]


def block_buffers():
    """Work arrays of :func:`screen_and_accept` (points, minima, cells, two link lists),
    made once per packing."""
    n_cells = _BLOCK * _BLOCK_CELLS
    return (np.empty((_BLOCK, 3)), np.empty(_BLOCK), np.empty((n_cells, 2), dtype=np.int32),
            np.empty((n_cells, 2), dtype=np.int32), np.empty((n_cells, 2), dtype=np.int32))


@njit(**_JIT)
def _screen_block(cand, c_lo, c_hi, pre_ok, pre_best, P, index, nxt, lim, hx, hy, h, margin,
                  buffers):
    """The candidates of [c_lo, c_hi) that passed their pre-screen (at most _BLOCK) against
    the spheres j >= ``lim`` of the level index, all at once: for the k-th of them,
    v[k] = -1.0 if one comes closer than ``margin``, else min(pre_best, d - R_j) (what
    :func:`_screen_seed` gives), or NaN if its search would read more than
    _BLOCK_CELLS cells (it is left to :func:`_screen_seed`). Returns their number.

    Breadth first, where a search walks cell by cell, each load waiting for the one
    before: the cells every candidate may need are listed first (in each level, those
    nearer than pre_best + rmax: every sphere that could lower its minimum, or come
    within the margin, lies in one), then their heads are read in one loop, then the
    lists one link a round over all of them. The loads of a loop are independent of one
    another, so that the memory serves many at once. A minimum over more spheres than a
    search reads (it narrows its reach as its minimum falls) is the same minimum.
    """
    pts, v, cells, items, other = buffers
    heads, offsets, dims, cs, rmax = index
    K = 0
    nc = 0
    for c in range(c_lo, c_hi):
        if not pre_ok[c]:
            continue
        px = -hx + 2.0 * hx * cand[c, 0]
        py = -hy + 2.0 * hy * cand[c, 1]
        pz = h * cand[c, 2]
        pts[K, 0] = px
        pts[K, 1] = py
        pts[K, 2] = pz
        best = pre_best[c]
        v[K] = best
        boxes = 0
        for L in range(cs.size):
            if rmax[L] > 0.0:
                x0, x1, y0, y1, z0, z1 = _margin_box(px, py, pz, cs[L], dims[L, 0], dims[L, 1],
                                                     dims[L, 2], best + rmax[L], hx, hy)
                boxes += (x1 - x0 + 1) * (y1 - y0 + 1) * (z1 - z0 + 1)
        if boxes > _BLOCK_CELLS:  # a large pore (early generations): searched alone
            v[K] = np.nan
            K += 1
            continue
        for L in range(cs.size):
            if rmax[L] <= 0.0:
                continue
            cl = cs[L]
            gnx, gny, gnz = dims[L, 0], dims[L, 1], dims[L, 2]
            reach = best + rmax[L]
            far = reach * reach
            x0, x1, y0, y1, z0, z1 = _margin_box(px, py, pz, cl, gnx, gny, gnz, reach, hx, hy)
            for cz in range(z0, z1 + 1):
                gz = _axis_gap(pz, cz * cl, cl)
                for cy in range(y0, y1 + 1):
                    gy = _axis_gap(py, -hy + cy * cl, cl)
                    gzy = gz * gz + gy * gy
                    if gzy >= far:
                        continue
                    row = offsets[L] + (cz * gny + cy) * gnx
                    for cx in range(x0, x1 + 1):
                        gx = _axis_gap(px, -hx + cx * cl, cl)
                        if gzy + gx * gx < far:
                            cells[nc, 0] = K
                            cells[nc, 1] = row + cx
                            nc += 1
        K += 1
    m = 0
    for t in range(nc):  # the heads
        p = heads[cells[t, 1]]
        if p >= lim:
            items[m, 0] = cells[t, 0]
            items[m, 1] = p
            m += 1
    while m > 0:  # the lists, a link a round
        m_next = 0
        for t in range(m):
            q = items[t, 0]
            p = items[t, 1]
            g = _gap(P, p, pts[q, 0], pts[q, 1], pts[q, 2])
            if g < margin:
                v[q] = -1.0
            elif g < v[q]:
                v[q] = g
            p = nxt[p]
            if p >= lim:
                other[m_next, 0] = q
                other[m_next, 1] = p
                m_next += 1
        items, other = other, items
        m = m_next
    return K


@njit(**_JIT)
def screen_and_accept(cand, c_lo, c_hi, pre_ok, pre_best, X, Y, Z, R, P, F, start, n, lo,
                      n1, index, nxt, mates, mnxt, n_want, r0, margin, hx, hy, h, buffers):
    """Accept candidates c_lo <= c < c_hi in order, pre-screened against a snapshot of the
    spheres below n1 (:func:`prescreen`), until ``n_want`` are in since ``start``: each
    one that passed the pre-screen is screened against the spheres n1 <= j < lo of the
    level index (finished generations: it holds no others, and those below n1 end its
    lists, unread), starting from its snapshot minimum, and then against the seeds
    [lo, n) of its own generation accepted before it (radius r0, gap at least
    ``margin``; ``mates`` is a grid of them, indices from lo, kept from one batch of the
    generation to the next).

    The result is the same as testing every candidate in order against everything,
    which is the 2D packer's rule, and the candidates after the last one needed are never
    screened. F[i] takes each accepted seed's static limit but for its mates: its
    minimum d - R_j over the spheres j < lo (earlier generations). A generation's spheres
    enter the level index once grown, at their final radii (:func:`file_range`), so that
    the index is never refiled, not even when a pool of a later snapshot comes into use
    (n1 moves up). The candidates are screened against the level index a block at a
    time (:func:`_screen_block`; ``buffers`` from :func:`block_buffers`), in order
    against the mates. Returns (new particle count, candidates consumed).
    """
    used = 0
    Pm = P[lo:]
    pts, v = buffers[0], buffers[1]
    b_lo = c_lo
    while b_lo < c_hi and n - start < n_want:
        # A block: as many pre-screened candidates as seeds are still wanted (nearly all
        # pass), at most _BLOCK, screened against the level index together.
        need = min(n_want - (n - start), _BLOCK)
        b_hi = b_lo
        got = 0
        while b_hi < c_hi and got < need:
            got += pre_ok[b_hi]
            b_hi += 1
        _screen_block(cand, b_lo, b_hi, pre_ok, pre_best, P, index, nxt, n1, hx, hy, h, margin,
                      buffers)
        q = -1
        for c in range(b_lo, b_hi):
            if n - start == n_want:
                break
            used += 1
            if not pre_ok[c]:
                continue
            q += 1
            px = pts[q, 0]
            py = pts[q, 1]
            pz = pts[q, 2]
            vq = v[q]
            if math.isnan(vq):
                vq = _screen_seed(px, py, pz, P, index, nxt, n1, hx, hy, margin, pre_best[c])
            if vq < 0.0:
                continue
            # Clear of the seeds of its generation accepted before it (radius r0) by
            # margin; its own cell settles nearly every test (_grid_min_gap).
            if n > lo and _grid_min_gap(px, py, pz, Pm, True, mates, mnxt, 0, n - lo, -1, hx, hy,
                                        r0, margin, margin) < margin:
                continue
            X[n] = px
            Y[n] = py
            Z[n] = pz
            R[n] = r0
            F[n] = vq
            P[n, 0] = px
            P[n, 1] = py
            P[n, 2] = pz
            P[n, 3] = r0
            _grid_insert(mates, mnxt, n - lo, px, py, pz, hx, hy)
            n += 1
        b_lo = b_hi
    return n, used


@njit(**_JIT)
def _stable_order(keys, bound):
    """The stable sorting order of ``keys`` (integers in [0, bound)): a least significant
    digit radix sort, 11 bits a pass (counts that stay in cache). What
    ``np.argsort(keys, kind="stable")`` gives, in a fraction of its time: 8 to 11 against
    41 to 44 ms for 0.3 million cells of a 50 mm cube's snapshot, one merge's new spheres
    (where the whole merge took about 100 ms)."""
    m = keys.size
    order = np.arange(m)
    other = np.empty(m, dtype=np.int64)
    count = np.empty(2049, dtype=np.int64)
    shift = 0
    while shift == 0 or (bound - 1) >> shift > 0:
        count[:] = 0
        for t in range(m):
            count[((keys[order[t]] >> shift) & 2047) + 1] += 1
        for d in range(2048):
            count[d + 1] += count[d]
        for t in range(m):
            j = order[t]
            d = (keys[j] >> shift) & 2047
            other[count[d]] = j
            count[d] += 1
        order, other = other, order
        shift += 11
    return order


@njit(**_JIT)
def merge_snapshot(P, lo, hi, snap, hx, hy):
    """Add the spheres lo <= i < hi (final radii in P) to the snapshot in place, on its
    grid (its rows array must have room for them; its rmax grows). The same rows in the
    same order as building it from scratch: in each cell the earlier spheres first, in
    index order. The old rows move up in runs, from the last cell down, each to a
    place at or after its own, so nothing is overwritten before it is read (a streaming
    copy, where a build from scratch scatters every row)."""
    start, Ps, offsets, dims, cs, rmax = snap
    n_cells = offsets[-1]
    m = hi - lo
    cell = np.empty(m, dtype=np.int64)
    for t in range(m):
        i = lo + t
        L = _level_for(P[i, 3], cs)
        ix, iy, iz = _cell_of(P[i, 0], P[i, 1], P[i, 2], hx, hy, cs[L], dims[L, 0], dims[L, 1],
                              dims[L, 2])
        cell[t] = offsets[L] + (iz * dims[L, 1] + iy) * dims[L, 0] + ix
        rmax[L] = max(rmax[L], P[i, 3])
    order = _stable_order(cell, n_cells)  # index order within a cell
    src = start[n_cells]  # old rows below src are not moved yet
    dst = src + m  # rows from dst up are final
    above = n_cells  # cells above ``above`` have their start final
    for t in range(m - 1, -1, -1):
        c = cell[order[t]]
        # The old start of cell c + 1, read before it moves; none left between two new rows
        # of one cell.
        end = start[c + 1] if c < above else src
        # Cells c + 1 .. above start after the t + 1 new rows in cells up to c.
        for b in range(c + 1, above + 1):
            start[b] += t + 1
        above = c
        for j in range(src - 1, end - 1, -1):  # the old rows of cells above c
            dst -= 1
            Ps[dst, 0] = Ps[j, 0]
            Ps[dst, 1] = Ps[j, 1]
            Ps[dst, 2] = Ps[j, 2]
            Ps[dst, 3] = Ps[j, 3]
        src = end
        i = lo + order[t]
        dst -= 1
        Ps[dst, 0] = P[i, 0]
        Ps[dst, 1] = P[i, 1]
        Ps[dst, 2] = P[i, 2]
        Ps[dst, 3] = P[i, 3]
