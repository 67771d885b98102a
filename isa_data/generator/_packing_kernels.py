"""numba kernels of the 2D touch-and-stop packing (private; see :mod:`isa_data.generator.packing`).

Geometry: the domain is centred on the origin, bounding box [-hx, hx] x [-hy, hy];
``disc`` selects a disc of radius hx, else the rectangle. Particles live in flat
arrays X, Y, R. Two uniform grids register each particle by its centre (linked
lists ``heads``/``nxt``, one ``nxt`` for both, since a particle is in exactly one):
a fine grid for the many small circles and a coarse one for the few large ones.
Queries search square rings of cells outwards and stop once no unvisited particle
can beat the best value found: after ring k, every unvisited centre is farther than
k * cs from the query point, so its gap is at least k * cs - (largest radius in that
grid). One grid for all would make every query reach out to the largest radius in
the plane (about 4 mm) through dense small circles; two grids keep the fine search
within the small circles' reach. A grid is passed as the tuple (heads, cs, gnx, gny).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

# error_model "numpy": no zero-divisor checks, whose raise paths keep numba from pruning
# the reference counting of array arguments (see _direct3d_kernels); no divisor here
# can be zero.
_JIT = {"nogil": True, "cache": True, "error_model": "numpy"}
#: Volume of the unit sphere over r^3.
_SPHERE = 4.0 * math.pi / 3.0


@njit(**_JIT)
def _boundary_gap(px, py, hx, hy, disc):
    """Largest radius of a circle at (px, py) that stays inside the domain."""
    if disc:
        return hx - math.sqrt(px * px + py * py)
    return min(hx - abs(px), hy - abs(py))


@njit(**_JIT)
def _cell_of(px, py, hx, hy, cs, gnx, gny):
    ix = int((px + hx) / cs)
    iy = int((py + hy) / cs)
    ix = min(max(ix, 0), gnx - 1)
    iy = min(max(iy, 0), gny - 1)
    return ix, iy


@njit(**_JIT)
def empty_grid(hx, hy, cs):
    """A grid of cell size ``cs`` over the bounding box, with no particle in it."""
    gnx = max(1, math.ceil(2.0 * hx / cs))
    gny = max(1, math.ceil(2.0 * hy / cs))
    return np.full(gnx * gny, -1, dtype=np.int64), cs, gnx, gny


@njit(**_JIT)
def _grid_insert(grid, nxt, i, px, py, hx, hy):
    heads, cs, gnx, gny = grid
    ix, iy = _cell_of(px, py, hx, hy, cs, gnx, gny)
    c = iy * gnx + ix
    nxt[i] = heads[c]
    heads[c] = i


@njit(**_JIT)
def _grid_remove(grid, nxt, i, px, py, hx, hy):
    heads, cs, gnx, gny = grid
    ix, iy = _cell_of(px, py, hx, hy, cs, gnx, gny)
    c = iy * gnx + ix
    if heads[c] == i:
        heads[c] = nxt[i]
        return
    p = heads[c]
    while nxt[p] != i:
        p = nxt[p]
    nxt[p] = nxt[i]


@njit(**_JIT)
def _grid_min_gap(px, py, X, Y, R, use_r, grid, nxt, lo, hi, exclude, hx, hy, rmax, best,
                  stop_below):
    """min over the grid's particles lo <= j < hi, j != exclude of d(p, c_j) - R_j (or
    d if not use_r); ``rmax`` bounds the radii in the grid.

    Starts from ``best`` (values above it are not wanted) and returns as soon as the
    minimum drops below ``stop_below`` (an overlap test needs no exact minimum).
    """
    heads, cs, gnx, gny = grid
    ix, iy = _cell_of(px, py, hx, hy, cs, gnx, gny)
    k = 0
    while True:
        y_lo = iy - k
        y_hi = iy + k
        for cy in range(max(y_lo, 0), min(y_hi, gny - 1) + 1):
            edge_row = cy == y_lo or cy == y_hi
            step = 1 if edge_row else 2 * k
            cx = ix - k
            while cx <= ix + k:
                if 0 <= cx < gnx:
                    p = heads[cy * gnx + cx]
                    while p >= 0:
                        if lo <= p < hi and p != exclude:
                            dx = X[p] - px
                            dy = Y[p] - py
                            g = math.sqrt(dx * dx + dy * dy)
                            if use_r:
                                g -= R[p]
                            if g < best:
                                best = g
                                if best < stop_below:
                                    return best
                        p = nxt[p]
                cx += step if step > 0 else 1
        if k * cs - rmax >= best:
            return best
        if ix - k <= 0 and iy - k <= 0 and ix + k >= gnx - 1 and iy + k >= gny - 1:
            return best
        k += 1


@njit(**_JIT)
def _min_gap(px, py, X, Y, R, small, large, nxt, lo, hi, hx, hy, rmax_small, rmax_large,
             best, stop_below):
    """min over particles lo <= j < hi of d(p, c_j) - R_j, both grids (see _grid_min_gap).

    ``rmax_large`` is 0 while the coarse grid is empty. The few large circles cover
    most of the matter, so they go first: most overlap tests end there.
    """
    if rmax_large > 0.0:
        best = _grid_min_gap(px, py, X, Y, R, True, large, nxt, lo, hi, -1, hx, hy,
                             rmax_large, best, stop_below)
        if best < stop_below:
            return best
    return _grid_min_gap(px, py, X, Y, R, True, small, nxt, lo, hi, -1, hx, hy, rmax_small,
                         best, stop_below)


@njit(**_JIT)
def regrid(X, Y, R, n, threshold, small, large, nxt, hx, hy):
    """Register particles 0 <= i < n anew: those larger than ``threshold`` in the
    coarse grid, the others in the fine one (both grids' heads must be empty).
    Returns the largest radius in each grid (0 for an empty grid)."""
    rmax_small = 0.0
    rmax_large = 0.0
    for i in range(n):
        if R[i] > threshold:
            _grid_insert(large, nxt, i, X[i], Y[i], hx, hy)
            rmax_large = max(rmax_large, R[i])
        else:
            _grid_insert(small, nxt, i, X[i], Y[i], hx, hy)
            rmax_small = max(rmax_small, R[i])
    return rmax_small, rmax_large


@njit(**_JIT)
def promote(X, Y, R, lo, hi, threshold, small, large, nxt, hx, hy):
    """Move the circles of generation [lo, hi) larger than ``threshold`` from the fine
    grid to the coarse one (a generation's radii are final once it has grown).
    Returns the largest radius in each grid among those of [lo, hi)."""
    rmax_small = 0.0
    rmax_large = 0.0
    for i in range(lo, hi):
        if R[i] > threshold:
            _grid_remove(small, nxt, i, X[i], Y[i], hx, hy)
            _grid_insert(large, nxt, i, X[i], Y[i], hx, hy)
            rmax_large = max(rmax_large, R[i])
        else:
            rmax_small = max(rmax_small, R[i])
    return rmax_small, rmax_large


@njit(**_JIT)
def place_seeds(X, Y, R, n, small, large, nxt, cand, n_want, r0, margin, hx, hy, disc,
                rmax_small, rmax_large):
    """Accept candidate centres (uniform in [0, 1)^2, mapped to the bounding box) that
    leave room for a circle of radius ``margin`` inside the domain and free of every
    particle; each accepted one becomes a particle of radius r0.

    Returns (new particle count, candidates consumed).
    """
    placed = 0
    used = 0
    rmax_small = max(rmax_small, r0)
    for c in range(cand.shape[0]):
        if placed == n_want:
            break
        used += 1
        px = -hx + 2.0 * hx * cand[c, 0]
        py = -hy + 2.0 * hy * cand[c, 1]
        if _boundary_gap(px, py, hx, hy, disc) < margin:
            continue
        if n > 0:
            # Only "is any gap below margin?" matters: starting from best = margin, the
            # ring search stops after (margin + rmax) / cs rings instead of looking for
            # the nearest circle, which in a sparse plane is far away.
            g = _min_gap(px, py, X, Y, R, small, large, nxt, 0, n, hx, hy, rmax_small,
                         rmax_large, margin, margin)
            if g < margin:
                continue
        X[n] = px
        Y[n] = py
        R[n] = r0
        _grid_insert(small, nxt, n, px, py, hx, hy)
        n += 1
        placed += 1
    return n, used


@njit(**_JIT)
def _limits(X, Y, R, lo, hi, small, large, nxt, hx, hy, disc, r_max, rmax_small, rmax_large,
            slack):
    """Static limits of a generation and its candidate neighbour lists.

    s[i]: largest radius particle lo + i may reach given r_max, the domain edge and
    every particle of earlier generations (those no longer grow). A particle also
    never exceeds the distance to its nearest generation mate, so two mates i, j can
    only ever touch if d_ij < s'_i + s'_j (+ slack) with s' = min(s, nearest mate).
    Returns s, CSR offsets, neighbour indices (absolute) and their distances.
    """
    n_g = hi - lo
    s = np.empty(n_g)
    sp = np.empty(n_g)
    # The generation's own grid: mates are a few hundred among thousands of fixed
    # circles, so searching them in the fine grid would filter out mostly strangers.
    # About one mate per cell; local indices 0 <= a < n_g.
    Xg, Yg, Rg = X[lo:hi], Y[lo:hi], R[lo:hi]
    mates = empty_grid(hx, hy, math.sqrt(4.0 * hx * hy / max(n_g, 1)))
    mnxt = np.empty(max(n_g, 1), dtype=np.int64)
    for a in range(n_g):
        _grid_insert(mates, mnxt, a, Xg[a], Yg[a], hx, hy)
    for a in range(n_g):
        i = lo + a
        v = min(r_max, _boundary_gap(X[i], Y[i], hx, hy, disc))
        if lo > 0:
            v = min(v, _min_gap(X[i], Y[i], X, Y, R, small, large, nxt, 0, lo, hx, hy,
                                rmax_small, rmax_large, v, -np.inf))
        s[a] = v
        nn = _grid_min_gap(Xg[a], Yg[a], Xg, Yg, Rg, False, mates, mnxt, 0, n_g, a, hx, hy,
                           0.0, v, -np.inf)
        sp[a] = min(v, nn)
    sp_max = sp.max() if n_g > 0 else 0.0
    heads, cs, gnx, gny = mates
    offsets = np.zeros(n_g + 1, dtype=np.int64)
    cap = 16 * n_g + 16
    nb = np.empty(cap, dtype=np.int64)
    nd = np.empty(cap)
    m = 0
    for a in range(n_g):
        reach = sp[a] + sp_max + slack
        ix, iy = _cell_of(Xg[a], Yg[a], hx, hy, cs, gnx, gny)
        kmax = int(reach / cs) + 1
        for cy in range(max(iy - kmax, 0), min(iy + kmax, gny - 1) + 1):
            for cx in range(max(ix - kmax, 0), min(ix + kmax, gnx - 1) + 1):
                b = heads[cy * gnx + cx]
                while b >= 0:
                    if b != a:
                        dx = Xg[b] - Xg[a]
                        dy = Yg[b] - Yg[a]
                        d = math.sqrt(dx * dx + dy * dy)
                        if d < sp[a] + sp[b] + slack:
                            if m == cap:
                                cap *= 2
                                nb2 = np.empty(cap, dtype=np.int64)
                                nd2 = np.empty(cap)
                                nb2[:m] = nb[:m]
                                nd2[:m] = nd[:m]
                                nb = nb2
                                nd = nd2
                            nb[m] = lo + b
                            nd[m] = d
                            m += 1
                    b = mnxt[b]
        offsets[a + 1] = m
    return s, offsets, nb[:m], nd[:m]


@njit(**_JIT)
def _heap_push(keys, vals, size, key, val):
    i = size
    keys[i] = key
    vals[i] = val
    while i > 0:
        parent = (i - 1) // 2
        if keys[parent] <= keys[i]:
            break
        keys[parent], keys[i] = keys[i], keys[parent]
        vals[parent], vals[i] = vals[i], vals[parent]
        i = parent
    return size + 1


@njit(**_JIT)
def _heap_pop(keys, vals, size):
    key = keys[0]
    val = vals[0]
    size -= 1
    keys[0] = keys[size]
    vals[0] = vals[size]
    i = 0
    while True:
        left = 2 * i + 1
        if left >= size:
            break
        child = left
        if left + 1 < size and keys[left + 1] < keys[left]:
            child = left + 1
        if keys[i] <= keys[child]:
            break
        keys[child], keys[i] = keys[i], keys[child]
        vals[child], vals[i] = vals[i], vals[child]
        i = child
    return key, val, size


@njit(**_JIT)
def _next_contact(a, lo, s, offsets, nb, nd, growing, R):
    """Radius at which growing particle lo + a stops, given its mates' current state."""
    v = s[a]
    for q in range(offsets[a], offsets[a + 1]):
        j = nb[q]
        if growing[j - lo]:
            c = 0.5 * nd[q]
        else:
            c = nd[q] - R[j]
        if c < v:
            v = c
    return v


@njit(**_JIT)
def grow_exact(X, Y, R, lo, hi, small, large, nxt, hx, hy, disc, r_max, rmax_small, rmax_large,
               area, area_stop):
    """Grow generation [lo, hi) in the continuous limit dr -> 0.

    All growing particles share one radius; a particle stops at the first contact
    (edge, r_max, an earlier particle, or a mate: at d/2 if both grow, at d - r_j if
    the mate has stopped). Contacts are processed as events in radius order. If the
    matter area reaches ``area_stop`` between two events, the common radius is solved
    for exactly and everything stops. Returns (matter area, reached the target).
    """
    s, offsets, nb, nd = _limits(X, Y, R, lo, hi, small, large, nxt, hx, hy, disc, r_max,
                                 rmax_small, rmax_large, 0.0)
    return grow_events(R, lo, hi, s, offsets, nb, nd, area, area_stop, 2)


@njit(**_JIT)
def _content(count, r, dim):
    """Area (dim 2) or volume (dim 3) of ``count`` circles or spheres of radius r, in
    the one order of operations every packer uses (so that their sums agree)."""
    if dim == 2:
        return count * math.pi * r * r
    return count * _SPHERE * r * r * r


@njit(**_JIT)
def _radius_of(content, count, dim):
    """The radius r of ``count`` circles (dim 2) or spheres (dim 3) holding ``content``."""
    if dim == 2:
        return math.sqrt(content / (count * math.pi))
    return (content / (count * _SPHERE)) ** (1.0 / 3.0)


@njit(**_JIT)
def grow_events(R, lo, hi, s, offsets, nb, nd, measure, measure_stop, dim):
    """The exact growth of generation [lo, hi) as events, in 2D (dim 2) or 3D (dim 3).

    ``s`` holds each particle's static limit (r_max, the domain, earlier particles) and
    the CSR rows ``offsets, nb, nd`` its mates and centre distances. All growing
    particles share one radius; contacts are processed in radius order: a particle with
    no mate to touch stops at its static limit, taken in sorted order, and the others'
    contacts come from a heap (:func:`_next_contact`), as they change when a mate
    stops (a heap of every particle took 98 against 33 ns a sphere, 1,200 spheres with
    five pairs: most particles of a late generation have no mate within reach). Equal
    radii may be taken in either order: a stop adds the same volume and changes only
    its mates' contacts. If the matter area or volume reaches ``measure_stop``
    between two events, the common radius is solved for exactly and everything stops.
    Returns (matter measure, reached the target).
    """
    n_g = hi - lo
    r0 = R[lo]
    growing = np.ones(n_g, dtype=np.bool_)
    e = np.empty(n_g)
    n_free = 0
    for a in range(n_g):
        n_free += offsets[a + 1] == offsets[a]
    free = np.empty(n_free, dtype=np.int64)
    free_keys = np.empty(n_free)
    cap = n_g - n_free + offsets[n_g] + 1
    keys = np.empty(cap)
    vals = np.empty(cap, dtype=np.int64)
    size = 0
    f = 0
    for a in range(n_g):
        if offsets[a + 1] == offsets[a]:  # no mate: it stops at its static limit
            e[a] = s[a]
            free[f] = a
            free_keys[f] = s[a]
            f += 1
        else:
            e[a] = _next_contact(a, lo, s, offsets, nb, nd, growing, R)
            size = _heap_push(keys, vals, size, e[a], a)
    order = np.argsort(free_keys)
    f = 0
    n_grow = n_g
    fixed = measure - _content(n_g, r0, dim)
    r_now = r0
    while size > 0 or f < n_free:
        if f < n_free and (size == 0 or free_keys[order[f]] <= keys[0]):
            key = free_keys[order[f]]
            a = free[order[f]]
            f += 1
        else:
            key, a, size = _heap_pop(keys, vals, size)
            if not growing[a] or key != e[a]:
                continue
        if fixed + _content(n_grow, key, dim) >= measure_stop:
            r_star = _radius_of(max(measure_stop - fixed, 0.0), n_grow, dim)
            r_star = max(r_star, r_now)
            for b in range(n_g):
                if growing[b]:
                    R[lo + b] = r_star
            return fixed + _content(n_grow, r_star, dim), True
        r_now = key
        R[lo + a] = key
        growing[a] = False
        n_grow -= 1
        fixed += _content(1, key, dim)
        for q in range(offsets[a], offsets[a + 1]):
            b = nb[q] - lo
            if growing[b]:
                v = max(_next_contact(b, lo, s, offsets, nb, nd, growing, R), r_now)
                if v != e[b]:
                    e[b] = v
                    size = _heap_push(keys, vals, size, v, b)
    return fixed, False


@njit(**_JIT)
def step_sweeps(R, lo, s, offsets, nb, nd, dr, measure, measure_stop, dim):
    """The paper's sequential sweeps over generation [lo, lo + len(s)), in 2D or 3D.

    ``s`` holds each particle's static limit (r_max, the domain, earlier particles) and
    the CSR rows ``offsets, nb, nd`` its growing mates and centre distances. A particle
    takes the step r -> r + dr if it stays within its limit and touches no mate (seeing
    the radii its predecessors reached in this sweep), else it stops for good; the matter
    ``measure`` (area for dim 2, volume for dim 3) is checked after every sweep.
    Returns (measure, reached measure_stop).
    """
    n_g = s.size
    growing = np.ones(n_g, dtype=np.bool_)
    n_grow = n_g
    while n_grow > 0:
        for a in range(n_g):
            if not growing[a]:
                continue
            i = lo + a
            nr = R[i] + dr
            ok = nr <= s[a]
            if ok:
                for q in range(offsets[a], offsets[a + 1]):
                    if nr + R[nb[q]] > nd[q]:
                        ok = False
                        break
            if ok:
                if dim == 2:
                    measure += math.pi * (nr * nr - R[i] * R[i])
                else:
                    measure += _SPHERE * (nr * nr * nr - R[i] * R[i] * R[i])
                R[i] = nr
            else:
                growing[a] = False
                n_grow -= 1
        if measure >= measure_stop:
            return measure, True
    return measure, False


@njit(**_JIT)
def grow_stepwise(X, Y, R, lo, hi, small, large, nxt, hx, hy, disc, r_max, rmax_small,
                  rmax_large, dr, area, area_stop):
    """Grow generation [lo, hi) with the paper's sequential sweeps of fixed step dr.

    In each sweep the growing particles are visited in order; a particle takes the
    step r -> r + dr if it stays within r_max and the domain and touches no other
    particle (seeing the radii its predecessors reached in this sweep), else it
    stops for good. The void ratio is checked after every sweep.
    Returns (matter area, reached the target).
    """
    s, offsets, nb, nd = _limits(X, Y, R, lo, hi, small, large, nxt, hx, hy, disc, r_max,
                                 rmax_small, rmax_large, dr)
    return step_sweeps(R, lo, s, offsets, nb, nd, dr, area, area_stop, 2)
