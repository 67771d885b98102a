"""numba kernels of the continuous particle geometry (private; see geometry.py).

Three jobs, each exact in one dimension and quadrature in the others:

* void length along vertical lines (ellipsoids): the matter on a line is a union of
  intervals, merged exactly; lines sit on a randomly shifted lattice, per cell;
* exposed area of spheres: by Archimedes' theorem the area of a sphere is uniform in
  height (dA = r dphi dz), so at a height z the exposed part of the latitude circle is
  an exact union of arcs, and z is sampled by a randomly shifted midpoint rule;
* where the particle surface (or the window) crosses a lattice edge, for the vertices
  of meshes: the phase's exact length on the edge, measured from its phase end.

Kernels fill disjoint index ranges [lo, hi) so that threads never share an output.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

TWO_PI = 2.0 * math.pi

# Window kinds (geometry.Window.kind)
DISC = 0
RECTANGLE = 1

# Surface labels of mesh vertices (place_vertices): >= 0 is a particle's index; the
# window's parts are negative.
LABEL_UNKNOWN = -1
LABEL_BOTTOM = -2  # z = 0
LABEL_TOP = -3  # z = height
LABEL_MANTLE = -4  # the disc's cylinder
LABEL_XLO = -5
LABEL_XHI = -6
LABEL_YLO = -7
LABEL_YHI = -8


@njit(cache=True, nogil=True)
def cell_lists_2d(x, y, rb, x0, y0, cs, ncx, ncy):  # pragma: no cover - compiled
    """CSR lists of the particles whose xy bounding box meets each cell (row-major y, x)."""
    n = x.shape[0]
    count = np.zeros(ncx * ncy + 1, np.int64)
    for p in range(n):
        i0 = max(int(math.floor((x[p] - rb[p] - x0) / cs)), 0)
        i1 = min(int(math.floor((x[p] + rb[p] - x0) / cs)), ncx - 1)
        j0 = max(int(math.floor((y[p] - rb[p] - y0) / cs)), 0)
        j1 = min(int(math.floor((y[p] + rb[p] - y0) / cs)), ncy - 1)
        for j in range(j0, j1 + 1):
            for i in range(i0, i1 + 1):
                count[j * ncx + i + 1] += 1
    start = np.cumsum(count)
    fill = start[:-1].copy()
    items = np.empty(start[-1], np.int32)
    for p in range(n):
        i0 = max(int(math.floor((x[p] - rb[p] - x0) / cs)), 0)
        i1 = min(int(math.floor((x[p] + rb[p] - x0) / cs)), ncx - 1)
        j0 = max(int(math.floor((y[p] - rb[p] - y0) / cs)), 0)
        j1 = min(int(math.floor((y[p] + rb[p] - y0) / cs)), ncy - 1)
        for j in range(j0, j1 + 1):
            for i in range(i0, i1 + 1):
                c = j * ncx + i
                items[fill[c]] = p
                fill[c] += 1
    return start, items


@njit(cache=True, nogil=True)
def cell_lists_3d(x, y, z, rb, origin, cs, nc):  # pragma: no cover - compiled
    """CSR lists of the particles whose bounding box meets each cell (index (k*ny+j)*nx+i)."""
    n = x.shape[0]
    nx, ny, nz = nc[0], nc[1], nc[2]
    count = np.zeros(nx * ny * nz + 1, np.int64)
    for sweep in range(2):
        if sweep == 1:
            start = np.cumsum(count)
            fill = start[:-1].copy()
            items = np.empty(start[-1], np.int32)
        for p in range(n):
            i0 = max(int(math.floor((x[p] - rb[p] - origin[0]) / cs)), 0)
            i1 = min(int(math.floor((x[p] + rb[p] - origin[0]) / cs)), nx - 1)
            j0 = max(int(math.floor((y[p] - rb[p] - origin[1]) / cs)), 0)
            j1 = min(int(math.floor((y[p] + rb[p] - origin[1]) / cs)), ny - 1)
            k0 = max(int(math.floor((z[p] - rb[p] - origin[2]) / cs)), 0)
            k1 = min(int(math.floor((z[p] + rb[p] - origin[2]) / cs)), nz - 1)
            for k in range(k0, k1 + 1):
                for j in range(j0, j1 + 1):
                    for i in range(i0, i1 + 1):
                        c = (k * ny + j) * nx + i
                        if sweep == 0:
                            count[c + 1] += 1
                        else:
                            items[fill[c]] = p
                            fill[c] += 1
    return start, items


@njit(cache=True, nogil=True)
def _sort_pairs(s, e, n):  # pragma: no cover - compiled
    """Insertion sort of the first n (start, end) pairs by start (short lists)."""
    for a in range(1, n):
        ks = s[a]
        ke = e[a]
        b = a - 1
        while b >= 0 and s[b] > ks:
            s[b + 1] = s[b]
            e[b + 1] = e[b]
            b -= 1
        s[b + 1] = ks
        e[b + 1] = ke


@njit(cache=True, nogil=True)
def _union_length(s, e, n):  # pragma: no cover - compiled
    """Length of the union of n intervals [s, e] (sorted here)."""
    if n == 0:
        return 0.0
    _sort_pairs(s, e, n)
    total = 0.0
    cs = s[0]
    ce = e[0]
    for a in range(1, n):
        if s[a] > ce:
            total += ce - cs
            cs = s[a]
            ce = e[a]
        elif e[a] > ce:
            ce = e[a]
    return total + ce - cs


@njit(cache=True, nogil=True)
def _inside_section(x, y, kind, hx, hy):  # pragma: no cover - compiled
    if kind == DISC:
        return x * x + y * y <= hx * hx
    return abs(x) <= hx and abs(y) <= hy


@njit(cache=True, nogil=True)
def line_void_sums(  # pragma: no cover - compiled
    c_lo, c_hi, start, items, px, py, pz, pa, pb, pc, pcos, psin,
    shifts, g, per_cell, x0, y0, cs, ncx, height, kind, hx, hy, spherical, out_len, out_lines,
):
    """Void length summed over the lattice lines of cells [c_lo, c_hi), two replicates each.

    Cell c holds per_cell x per_cell vertical lines at x0 + cx cs + (i + u) g (same in
    y) with the cell's own random shift (u, v) = shifts[c, q] in [0, 1)^2 for replicate
    q. A line outside the cross-section adds nothing. On a line, each ellipsoid covers
    the exact interval of z where (u/a)^2 + (v/b)^2 + ((z - zc)/c)^2 <= 1 (u, v in the
    particle's frame); the union is merged and clipped to [0, height].
    """
    cap = 0
    for c in range(c_lo, c_hi):
        cap = max(cap, start[c + 1] - start[c])
    s = np.empty(max(cap, 1), np.float64)
    e = np.empty(max(cap, 1), np.float64)
    for c in range(c_lo, c_hi):
        cy = c // ncx
        cx = c - cy * ncx
        bx = x0 + cx * cs
        by = y0 + cy * cs
        p_lo = start[c]
        p_hi = start[c + 1]
        for q in range(2):
            total = 0.0
            lines = 0
            for jy in range(per_cell):
                y = by + (jy + shifts[c, q, 1]) * g
                for ix in range(per_cell):
                    x = bx + (ix + shifts[c, q, 0]) * g
                    if not _inside_section(x, y, kind, hx, hy):
                        continue
                    lines += 1
                    n = 0
                    for t in range(p_lo, p_hi):
                        p = items[t]
                        dx = x - px[p]
                        dy = y - py[p]
                        if spherical:
                            # no rotation, no division: most candidates miss
                            w = pa[p] * pa[p] - dx * dx - dy * dy
                            if w < 0.0:
                                continue
                            half = math.sqrt(w)
                        else:
                            u = (dx * pcos[p] + dy * psin[p]) / pa[p]
                            v = (-dx * psin[p] + dy * pcos[p]) / pb[p]
                            w = 1.0 - u * u - v * v
                            if w < 0.0:
                                continue
                            half = pc[p] * math.sqrt(w)
                        lo = max(pz[p] - half, 0.0)
                        hi = min(pz[p] + half, height)
                        if hi <= lo:
                            continue
                        s[n] = lo
                        e[n] = hi
                        n += 1
                    total += height - _union_length(s, e, n)
            out_len[c, q] = total
            out_lines[c, q] = lines


@njit(cache=True, nogil=True)
def _push_arc(s, e, n, centre, half):  # pragma: no cover - compiled
    """Add the arc [centre - half, centre + half] to the list as pieces in [0, 2 pi)."""
    if half >= math.pi:
        s[n] = 0.0
        e[n] = TWO_PI
        return n + 1
    a = (centre - half) % TWO_PI
    b = a + 2.0 * half
    if b <= TWO_PI:
        s[n] = a
        e[n] = b
        return n + 1
    s[n] = a
    e[n] = TWO_PI
    s[n + 1] = 0.0
    e[n + 1] = b - TWO_PI
    return n + 2


@njit(cache=True, nogil=True)
def _exposed_angle(  # pragma: no cover - compiled
    i, z, nb_lo, nb_hi, nbr, px, py, pz, pr, kind, hx, hy, s, e
):
    """Angle of the latitude circle of sphere i at height z outside every other sphere
    and inside the cross-section (disc of radius hx, or box of half sides hx, hy)."""
    xi = px[i]
    yi = py[i]
    dzi = z - pz[i]
    rho = math.sqrt(max(pr[i] * pr[i] - dzi * dzi, 0.0))
    n = 0
    for t in range(nb_lo, nb_hi):
        j = nbr[t]
        dzj = z - pz[j]
        rj2 = pr[j] * pr[j] - dzj * dzj
        if rj2 <= 0.0:
            continue
        rhoj = math.sqrt(rj2)
        dx = px[j] - xi
        dy = py[j] - yi
        d = math.sqrt(dx * dx + dy * dy)
        if d >= rho + rhoj:
            continue  # the slices do not meet
        if d + rho <= rhoj:
            return 0.0  # the whole latitude circle is inside sphere j (closed ball)
        if d + rhoj <= rho:
            continue  # j's slice lies inside the circle without reaching it
        cosa = (rho * rho + d * d - rhoj * rhoj) / (2.0 * rho * d)
        half = math.acos(min(1.0, max(-1.0, cosa)))
        n = _push_arc(s, e, n, math.atan2(dy, dx), half)
    # The outside of the cross-section covers arcs too (it is not void surface).
    if kind == DISC:
        d0 = math.sqrt(xi * xi + yi * yi)
        if d0 + rho > hx:
            if d0 >= hx + rho or d0 + hx <= rho:
                return 0.0
            cosa = (rho * rho + d0 * d0 - hx * hx) / (2.0 * rho * d0)
            inside_half = math.acos(min(1.0, max(-1.0, cosa)))
            n = _push_arc(s, e, n, math.atan2(yi, xi), math.pi - inside_half)
    else:
        for side in range(4):
            if side < 2:
                off = hx - xi if side == 0 else hx + xi
            else:
                off = hy - yi if side == 2 else hy + yi
            if off >= rho:
                continue
            if off <= -rho:
                return 0.0
            centre = (0.0, math.pi, 0.5 * math.pi, -0.5 * math.pi)[side]
            n = _push_arc(s, e, n, centre, math.acos(off / rho))
    return TWO_PI - _union_length(s, e, n)


@njit(cache=True, nogil=True)
def exposed_areas(  # pragma: no cover - compiled
    lo, hi, nb_start, nbr, px, py, pz, pr, shifts, step, m_min,
    height, kind, hx, hy, out,
):
    """Exposed area of spheres [lo, hi), two replicates (out[i, 0], out[i, 1]).

    Replicate q integrates r * theta(z) over the part of the sphere's height range
    inside [0, height] with the midpoint rule on m = max(m_min, ceil(range / step))
    points shifted by shifts[i, q] in [0, 1): an unbiased estimate of the area. The
    heights are swept upwards with an active list of the neighbours whose height range
    holds the current height (a large sphere has hundreds of small neighbours, each
    reaching only a few of its heights).
    """
    cap = 0
    for i in range(lo, hi):
        cap = max(cap, nb_start[i + 1] - nb_start[i])
    s = np.empty(2 * cap + 8, np.float64)
    e = np.empty(2 * cap + 8, np.float64)
    order = np.empty(max(cap, 1), np.int32)
    zlo = np.empty(max(cap, 1), np.float64)
    active = np.empty(max(cap, 1), np.int32)
    for i in range(lo, hi):
        z0 = max(pz[i] - pr[i], 0.0)
        z1 = min(pz[i] + pr[i], height)
        if z1 <= z0:
            out[i, 0] = 0.0
            out[i, 1] = 0.0
            continue
        a0 = nb_start[i]
        nn = nb_start[i + 1] - a0
        for t in range(nn):
            j = nbr[a0 + t]
            order[t] = j
            zlo[t] = pz[j] - pr[j]
        # sort the neighbours by the bottom of their height range (insertion: few)
        for t in range(1, nn):
            kz = zlo[t]
            kj = order[t]
            b = t - 1
            while b >= 0 and zlo[b] > kz:
                zlo[b + 1] = zlo[b]
                order[b + 1] = order[b]
                b -= 1
            zlo[b + 1] = kz
            order[b + 1] = kj
        span = z1 - z0
        m = max(m_min, int(math.ceil(span / step)))
        h = span / m
        for q in range(2):
            total = 0.0
            nxt = 0
            na = 0
            for k in range(m):
                z = z0 + (k + shifts[i, q]) * h
                while nxt < nn and zlo[nxt] < z:
                    active[na] = order[nxt]
                    na += 1
                    nxt += 1
                w = 0
                for t in range(na):
                    j = active[t]
                    if pz[j] + pr[j] > z:
                        active[w] = j
                        w += 1
                na = w
                total += _exposed_angle(
                    i, z, 0, na, active, px, py, pz, pr, kind, hx, hy, s, e
                )
            out[i, q] = total * pr[i] * h


@njit(cache=True, nogil=True)
def neighbour_counts(  # pragma: no cover - compiled
    lo, hi, start, items, px, py, pz, pr, origin, cs, nc, out, tie
):
    """out[i] = number of spheres j != i whose ball overlaps ball i (i in [lo, hi))."""
    _neighbours(lo, hi, start, items, px, py, pz, pr, origin, cs, nc, out, out, False, tie)


@njit(cache=True, nogil=True)
def neighbour_fill(  # pragma: no cover - compiled
    lo, hi, start, items, px, py, pz, pr, origin, cs, nc, nb_start, nbr, tie
):
    """Write the neighbours of spheres [lo, hi) into nbr from nb_start[i] (same order).

    ``tie``: of two identical spheres only the earlier sees the later (their shared
    surface counts once); off for bounding spheres of ellipsoids, which may differ.
    """
    _neighbours(lo, hi, start, items, px, py, pz, pr, origin, cs, nc, nb_start, nbr, True, tie)


@njit(cache=True, nogil=True)
def _neighbours(  # pragma: no cover - compiled
    lo, hi, start, items, px, py, pz, pr, origin, cs, nc, counts_or_start, nbr, fill, tie
):
    n = px.shape[0]
    seen = np.full(n, -1, np.int64)
    nx, ny, nz = nc[0], nc[1], nc[2]
    for i in range(lo, hi):
        r = pr[i]
        i0 = max(int(math.floor((px[i] - r - origin[0]) / cs)), 0)
        i1 = min(int(math.floor((px[i] + r - origin[0]) / cs)), nx - 1)
        j0 = max(int(math.floor((py[i] - r - origin[1]) / cs)), 0)
        j1 = min(int(math.floor((py[i] + r - origin[1]) / cs)), ny - 1)
        k0 = max(int(math.floor((pz[i] - r - origin[2]) / cs)), 0)
        k1 = min(int(math.floor((pz[i] + r - origin[2]) / cs)), nz - 1)
        w = counts_or_start[i] if fill else 0
        found = 0
        for k in range(k0, k1 + 1):
            for j in range(j0, j1 + 1):
                for ii in range(i0, i1 + 1):
                    c = (k * ny + j) * nx + ii
                    for t in range(start[c], start[c + 1]):
                        p = items[t]
                        if p == i or seen[p] == i:
                            continue
                        seen[p] = i
                        dx = px[p] - px[i]
                        dy = py[p] - py[i]
                        dz = pz[p] - pz[i]
                        rs = pr[p] + r
                        if dx * dx + dy * dy + dz * dz >= rs * rs:
                            continue
                        # Two identical spheres would hide each other: the later one
                        # is ignored by the earlier, so their shared surface counts once.
                        if tie and dx == 0.0 and dy == 0.0 and dz == 0.0 and pr[p] == r and p > i:
                            continue
                        if fill:
                            nbr[w] = p
                            w += 1
                        found += 1
        if not fill:
            counts_or_start[i] = found


@njit(cache=True, nogil=True)
def _window_exit(x, y, z, axis, sign, height, kind, hx, hy):  # pragma: no cover - compiled
    """Distance from a point inside the window to its boundary along +-axis."""
    if axis == 2:
        return height - z if sign > 0 else z
    if kind == DISC:
        if axis == 0:
            lim = math.sqrt(max(hx * hx - y * y, 0.0))
            return lim - x if sign > 0 else x + lim
        lim = math.sqrt(max(hx * hx - x * x, 0.0))
        return lim - y if sign > 0 else y + lim
    if axis == 0:
        return hx - x if sign > 0 else x + hx
    return hy - y if sign > 0 else y + hy


@njit(cache=True, nogil=True)
def _cell_of(x, y, z, c_origin, cs, nc):  # pragma: no cover - compiled
    i = min(max(int(math.floor((x - c_origin[0]) / cs)), 0), nc[0] - 1)
    j = min(max(int(math.floor((y - c_origin[1]) / cs)), 0), nc[1] - 1)
    k = min(max(int(math.floor((z - c_origin[2]) / cs)), 0), nc[2] - 1)
    return (k * nc[1] + j) * nc[0] + i


@njit(cache=True, nogil=True)
def place_vertices(  # pragma: no cover - compiled
    lo, hi, verts, field, g_origin, g_step, phase_void, start, items, px, py, pz,
    pa, pb, pc, pcos, psin, spherical, c_origin, cs, nc, height, kind, hx, hy, labels,
):
    """Move each midpoint vertex [lo, hi) of a binary marching-cubes surface along its
    lattice edge to where the phase boundary crosses it.

    ``field`` is the phase on the grid (x, y, z) = g_origin + index * g_step (arrays in
    (z, y, x) index order; points off the grid are not phase). From the edge's phase
    end, the vertex is put at the phase's exact length on the edge (inside the window):
    for an edge crossed once that is the exact crossing; for an edge crossed several
    times (a thin void or a small sphere between grid points) it keeps the void length
    of the edge, and the void and matter surfaces share the vertex. The result lies on
    the edge whatever the rounding, so the surface stays closed.
    Cells must be at least as large as an edge: the cells of its two ends then hold
    every particle that meets it. Spheres (``spherical``: radius ``pa``) or ellipsoids
    (semi-axes ``pa``, ``pb`` turned by the angle of cos ``pcos``, sin ``psin`` about z,
    and ``pc`` along z).

    ``labels[v]`` gets the one surface the placed vertex lies on: the particle's index,
    or a window part (``LABEL_BOTTOM`` ... ``LABEL_YHI``), or ``LABEL_UNKNOWN`` where no
    single surface passes through it (an edge crossed several times, or a point where
    two surfaces meet).
    """
    nz, ny, nx = field.shape
    most = 1
    for c in range(start.shape[0] - 1):
        most = max(most, start[c + 1] - start[c])
    bs = np.empty(2 * most, np.float64)
    be = np.empty(2 * most, np.float64)
    rs = np.empty(2 * most, np.float64)
    re = np.empty(2 * most, np.float64)
    ri = np.empty(2 * most, np.int64)
    for v in range(lo, hi):
        axis, ix, iy, iz = _vertex_edge(verts, v, g_origin, g_step)
        in0 = False
        if 0 <= ix < nx and 0 <= iy < ny and 0 <= iz < nz:
            in0 = field[iz, iy, ix]
        sign = 1.0
        if not in0:  # the phase end is the upper one: walk down from it
            sign = -1.0
            if axis == 0:
                ix += 1
            elif axis == 1:
                iy += 1
            else:
                iz += 1
        p0 = g_origin[0] + ix * g_step[0]
        p1 = g_origin[1] + iy * g_step[1]
        p2 = g_origin[2] + iz * g_step[2]
        length = g_step[axis]
        t = min(_window_exit(p0, p1, p2, axis, sign, height, kind, hx, hy), length)
        t = max(t, 0.0)
        c0 = _cell_of(p0, p1, p2, c_origin, cs, nc)
        q0 = p0 + (sign * length if axis == 0 else 0.0)
        q1 = p1 + (sign * length if axis == 1 else 0.0)
        q2 = p2 + (sign * length if axis == 2 else 0.0)
        c1 = _cell_of(q0, q1, q2, c_origin, cs, nc)
        ncell = 1 if c1 == c0 else 2
        # Matter length of the edge's part inside the window, as an exact union of
        # the balls' chords: the vertex goes where it keeps the edge's void length.
        n = 0
        for side in range(ncell):
            c = c0 if side == 0 else c1
            for u in range(start[c], start[c + 1]):
                s = items[u]
                if spherical:
                    tin, tout = _segment_ball(p0, p1, p2, axis, sign, px[s], py[s], pz[s], pa[s])
                else:
                    tin, tout = _segment_ellipsoid(
                        p0, p1, p2, axis, sign, px[s], py[s], pz[s], pa[s], pb[s], pc[s],
                        pcos[s], psin[s],
                    )
                lo_t = max(tin, 0.0)
                hi_t = min(tout, t)
                if hi_t > lo_t:
                    bs[n] = lo_t
                    be[n] = hi_t
                    rs[n] = tin
                    re[n] = tout
                    ri[n] = s
                    n += 1
        cov = _union_length(bs, be, n)
        t_exit = t
        t = max(t - cov, 0.0) if phase_void else min(cov, t)
        base = p0 if axis == 0 else (p1 if axis == 1 else p2)
        verts[v, axis] = base + sign * t
        # Which surface passes through the vertex: the one interval end (or the
        # window exit) at its parameter; none or several -> unknown.
        if axis == 2:
            w_label = LABEL_TOP if sign > 0 else LABEL_BOTTOM
        elif kind == DISC:
            w_label = LABEL_MANTLE
        elif axis == 0:
            w_label = LABEL_XHI if sign > 0 else LABEL_XLO
        else:
            w_label = LABEL_YHI if sign > 0 else LABEL_YLO
        labels[v] = vertex_label(t, t_exit, w_label, length, rs, re, ri, n)


@njit(cache=True, nogil=True)
def vertex_label(t, t_exit, w_label, length, rs, re, ri, n):  # pragma: no cover - compiled
    """The one surface through the vertex at parameter t of an edge of ``length``: the
    window part ``w_label`` if the window exit ``t_exit`` is there, or the particle ri[u]
    one of whose chord ends rs[u], re[u] is; LABEL_UNKNOWN for none or several."""
    tol = 1e-9 * length
    label = LABEL_UNKNOWN
    found = 0
    if abs(t_exit - t) <= tol and t_exit < length - tol:
        found += 1
        label = w_label
    for u in range(n):
        if abs(rs[u] - t) <= tol or abs(re[u] - t) <= tol:
            if found == 0 or label != ri[u]:
                found += 1
            label = ri[u]
    return label if found == 1 else LABEL_UNKNOWN


@njit(cache=True, nogil=True)
def _vertex_edge(verts, v, g_origin, g_step):  # pragma: no cover - compiled
    """(axis, i, j, k of the lower end) of the lattice edge whose midpoint is vertex v:
    the crossing axis is the one where the vertex sits at a half-integer index."""
    axis = 0
    best = 2.0
    for a in range(3):
        f2 = 2.0 * (verts[v, a] - g_origin[a]) / g_step[a]
        r2 = math.floor(f2 + 0.5)
        if int(r2) % 2 != 0 and abs(f2 - r2) < best:
            best = abs(f2 - r2)
            axis = a
    i = int(math.floor((verts[v, 0] - g_origin[0]) / g_step[0] + (0.0 if axis == 0 else 0.5)))
    j = int(math.floor((verts[v, 1] - g_origin[1]) / g_step[1] + (0.0 if axis == 1 else 0.5)))
    k = int(math.floor((verts[v, 2] - g_origin[2]) / g_step[2] + (0.0 if axis == 2 else 0.5)))
    return axis, i, j, k


@njit(cache=True, nogil=True)
def _segment_ball(p0, p1, p2, axis, sign, cx, cy, cz, r):  # pragma: no cover - compiled
    """Parameters (t_in, t_out) where the ray p + t sign e_axis meets the ball, or (1, -1)."""
    d0 = p0 - cx
    d1 = p1 - cy
    d2 = p2 - cz
    along = (d0, d1, d2)[axis] * sign
    r2 = d0 * d0 + d1 * d1 + d2 * d2 - along * along  # squared distance from the line
    w = r * r - r2
    if w < 0.0:
        return 1.0, -1.0
    sq = math.sqrt(w)
    return -along - sq, -along + sq


@njit(cache=True, nogil=True)
def _segment_ellipsoid(  # pragma: no cover - compiled
    p0, p1, p2, axis, sign, cx, cy, cz, a, b, c, ct, st
):
    """(t_in, t_out) where the ray p + t sign e_axis meets the ellipsoid, or (1, -1).

    In the ellipsoid's frame (turned by the angle about z, scaled by 1/a, 1/b, 1/c) the
    ray meets the unit ball: a quadratic in t.
    """
    dx = p0 - cx
    dy = p1 - cy
    u = (dx * ct + dy * st) / a
    v = (-dx * st + dy * ct) / b
    w = (p2 - cz) / c
    if axis == 0:
        du, dv, dw = sign * ct / a, -sign * st / b, 0.0
    elif axis == 1:
        du, dv, dw = sign * st / a, sign * ct / b, 0.0
    else:
        du, dv, dw = 0.0, 0.0, sign / c
    return unit_ball_roots(u, v, w, du, dv, dw)


@njit(cache=True, nogil=True)
def unit_ball_roots(u, v, w, du, dv, dw):  # pragma: no cover - compiled
    """(t_in, t_out) where the ray (u, v, w) + t (du, dv, dw) meets the unit ball, or
    (1, -1): an ellipsoid's ray in the ellipsoid's scaled frame."""
    qa = du * du + dv * dv + dw * dw
    qb = u * du + v * dv + w * dw
    qc = u * u + v * v + w * w - 1.0
    disc = qb * qb - qa * qc
    if disc < 0.0:
        return 1.0, -1.0
    sq = math.sqrt(disc)
    return (-qb - sq) / qa, (-qb + sq) / qa


@njit(cache=True, nogil=True)
def _inside_ellipsoid(x, y, z, cx, cy, cz, a, b, c, ct, st):  # pragma: no cover - compiled
    dx = x - cx
    dy = y - cy
    u = (dx * ct + dy * st) / a
    v = (-dx * st + dy * ct) / b
    w = (z - cz) / c
    return u * u + v * v + w * w <= 1.0


@njit(cache=True, nogil=True)
def exposed_ellipsoid_areas(  # pragma: no cover - compiled
    lo, hi, nb_start, nbr, px, py, pz, pa, pb, pc, pcos, psin, rot, level, fib, fib_start,
    height, kind, hx, hy, out,
):
    """Exposed area of ellipsoids [lo, hi), two replicates (out[i, 0], out[i, 1]).

    The ellipsoid is the image of the unit sphere under s -> R (a s0, b s1, c s2); its
    area element is abc |(s0/a, s1/b, s2/c)| times the sphere's. Replicate q takes the
    points of a Fibonacci lattice (rows fib[fib_start[L]:fib_start[L + 1]] for the
    ellipsoid's size level L) turned by the random rotation rot[i, q] (3 x 3): each
    point is then uniform on the sphere, so the weighted mean is an unbiased estimate
    of the exposed area. Covered: inside a neighbour (closed), or outside the window.
    """
    for i in range(lo, hi):
        a, b, c = pa[i], pb[i], pc[i]
        ct, st = pcos[i], psin[i]
        k0 = fib_start[level[i]]
        k1 = fib_start[level[i] + 1]
        for q in range(2):
            total = 0.0
            for k in range(k0, k1):
                f0, f1, f2 = fib[k, 0], fib[k, 1], fib[k, 2]
                s0 = rot[i, q, 0, 0] * f0 + rot[i, q, 0, 1] * f1 + rot[i, q, 0, 2] * f2
                s1 = rot[i, q, 1, 0] * f0 + rot[i, q, 1, 1] * f1 + rot[i, q, 1, 2] * f2
                s2 = rot[i, q, 2, 0] * f0 + rot[i, q, 2, 1] * f1 + rot[i, q, 2, 2] * f2
                ex = a * s0
                ey = b * s1
                x = px[i] + ex * ct - ey * st
                y = py[i] + ex * st + ey * ct
                z = pz[i] + c * s2
                if z < 0.0 or z > height or not _inside_section(x, y, kind, hx, hy):
                    continue
                covered = False
                for t in range(nb_start[i], nb_start[i + 1]):
                    j = nbr[t]
                    if _inside_ellipsoid(x, y, z, px[j], py[j], pz[j], pa[j], pb[j], pc[j],
                                         pcos[j], psin[j]):
                        covered = True
                        break
                if not covered:
                    total += math.sqrt((s0 / a) ** 2 + (s1 / b) ** 2 + (s2 / c) ** 2)
            out[i, q] = 4.0 * math.pi * a * b * c * total / (k1 - k0)
