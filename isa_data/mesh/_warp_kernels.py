"""Private numba kernels of the warped lattice of the particle meshes.

A lattice edge whose two ends are both outside the phase "void" (in a particle, or
outside the window) can still hold void: the thin gap between two spheres that touch or
nearly touch, or the wedge between a sphere and the window. Marching cubes decides
the topology from the ends alone and never sees it. Isosurface stuffing (Labelle and
Shewchuk, 2007) moves lattice points onto the surface; here a lattice point is moved
into the void instead: the lower end of such an edge goes, along the edge, to the
middle of the widest void interval on it (one move a point, the edge with the widest
void when several ask). The moved point is void, so marching cubes cuts the gap, and
the crossings on the edges of a moved point are found exactly on the moved segments.

A point only moves forward along its edge, less than one step, so the points of each
lattice line keep their order and the lattice's topology (and the closedness of the
mesh) is unchanged. A move must not lose what the point stood for, so a point moves
only if

* its six neighbours are all outside the void (the matter between it and a void
  neighbour is seen by that edge, whose vertex the move would take away);
* it is not the one point of the particle on that line (the particle would vanish from
  the lattice), nor a point of the grid's outer layer (all outside the window; the void
  mesh drops the surface around it);
* no segment from its new place to a neighbour that no surface separates from it (a
  moved one, or, for the matter surface, one outside the window) crosses matter of the
  window (:func:`keep_moves`; of two moved neighbours with matter between them, neither
  moves).

Measured on the default 100 x 60 mm core at refine 2 (benchmarks/bench_mesh_particles.py):
176,000 points move, and the mesh gains 0.63 % of the void with the split (-1.32 % ->
-0.69 %), 0.88 % without (-2.73 % -> -1.85 %), of the -1.20 % that lay inside edges
with two non-void ends. The neighbour rule is what holds it back: a point next to an
oblique gap has a neighbour in the gap and stays (two isolated spheres: 0 to 60 % of
that void recovered; touching spheres in a lattice: 92 %).

Grid convention: the phase field is indexed (k, j, i) = (z, y, x); a lattice point's
position is g_origin + index * g_step, g_* in (x, y, z) order; a point's linear index
is (k * ny + j) * nx + i.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from ..generator._geometry_kernels import (
    DISC,
    LABEL_BOTTOM,
    LABEL_MANTLE,
    LABEL_TOP,
    LABEL_UNKNOWN,
    LABEL_XHI,
    LABEL_XLO,
    LABEL_YHI,
    LABEL_YLO,
    _cell_of,
    _segment_ball,
    _segment_ellipsoid,
    _sort_pairs,
    _union_length,
    _vertex_edge,
    unit_ball_roots,
    vertex_label,
)


@njit(cache=True, nogil=True)
def _chord_buffers(start, cells):  # pragma: no cover - compiled
    """Buffers for the chords of the particles listed in ``cells`` cells of a cell list
    (starts, ends, unclipped starts and ends, particle numbers)."""
    most = 1
    for c in range(start.shape[0] - 1):
        most = max(most, start[c + 1] - start[c])
    n = cells * most
    return (np.empty(n), np.empty(n), np.empty(n), np.empty(n), np.empty(n, np.int64))


@njit(cache=True, nogil=True)
def _window_span_axis(p0, p1, p2, axis, length, height, kind, hx, hy):  # pragma: no cover
    """(w0, w1): the part of the edge p + t e_axis, 0 <= t <= length, inside the window
    (w0 > w1 when none is)."""
    if axis == 2:
        if kind == DISC:
            if p0 * p0 + p1 * p1 > hx * hx:
                return 1.0, -1.0
        elif abs(p0) > hx or abs(p1) > hy:
            return 1.0, -1.0
        return max(0.0, -p2), min(length, height - p2)
    if p2 < 0.0 or p2 > height:
        return 1.0, -1.0
    c = p0 if axis == 0 else p1  # coordinate along the edge
    o = p1 if axis == 0 else p0  # the other horizontal one
    if kind == DISC:
        w = hx * hx - o * o
        if w < 0.0:
            return 1.0, -1.0
        lim = math.sqrt(w)
        return max(0.0, -lim - c), min(length, lim - c)
    lim_c = hx if axis == 0 else hy
    lim_o = hy if axis == 0 else hx
    if abs(o) > lim_o:
        return 1.0, -1.0
    return max(0.0, -lim_c - c), min(length, lim_c - c)


@njit(cache=True, nogil=True)
def _widest_gap(bs, be, n, w0, w1):  # pragma: no cover - compiled
    """(start, end) of the widest part of [w0, w1] outside the n intervals (sorted here)."""
    _sort_pairs(bs, be, n)
    best_s = w0
    best_e = w0
    cur = w0
    for a in range(n):
        if bs[a] > cur:
            e = min(bs[a], w1)
            if e - cur > best_e - best_s:
                best_s = cur
                best_e = e
        cur = max(cur, be[a])
        if cur >= w1:
            break
    if w1 - cur > best_e - best_s:
        best_s = cur
        best_e = w1
    return best_s, best_e


@njit(cache=True, nogil=True)
def _edge_gap(p0, p1, p2, axis, length, start, items, px, py, pz, pa, pb, pc, pcos, psin,
              spherical, c_origin, cs, nc, height, kind, hx, hy, bs, be):  # pragma: no cover
    """The widest void interval (start, end) on the edge p + t e_axis, 0 <= t <= length."""
    w0, w1 = _window_span_axis(p0, p1, p2, axis, length, height, kind, hx, hy)
    if w1 <= w0:
        return 0.0, 0.0
    c0 = _cell_of(p0, p1, p2, c_origin, cs, nc)
    q0 = p0 + (length if axis == 0 else 0.0)
    q1 = p1 + (length if axis == 1 else 0.0)
    q2 = p2 + (length if axis == 2 else 0.0)
    c1 = _cell_of(q0, q1, q2, c_origin, cs, nc)
    n = 0
    for side in range(1 if c1 == c0 else 2):
        c = c0 if side == 0 else c1
        for u in range(start[c], start[c + 1]):
            s = items[u]
            if spherical:
                tin, tout = _segment_ball(p0, p1, p2, axis, 1.0, px[s], py[s], pz[s], pa[s])
            else:
                tin, tout = _segment_ellipsoid(p0, p1, p2, axis, 1.0, px[s], py[s], pz[s],
                                               pa[s], pb[s], pc[s], pcos[s], psin[s])
            lo_t = max(tin, w0)
            hi_t = min(tout, w1)
            if hi_t > lo_t:
                bs[n] = lo_t
                be[n] = hi_t
                n += 1
    return _widest_gap(bs, be, n, w0, w1)


@njit(cache=True, nogil=True)
def _covers(p0, p1, p2, axis, length, exit_s, t, px, py, pz, pa, pb, pc, pcos, psin,
            spherical):  # pragma: no cover - compiled
    if spherical:
        tin, tout = _segment_ball(p0, p1, p2, axis, 1.0, px[t], py[t], pz[t], pa[t])
    else:
        tin, tout = _segment_ellipsoid(p0, p1, p2, axis, 1.0, px[t], py[t], pz[t], pa[t], pb[t],
                                       pc[t], pcos[t], psin[t])
    return tin <= exit_s and tout >= length


@njit(cache=True, nogil=True)
def _bridge(p0, p1, p2, axis, length, exit_s, s, hint, start, items, px, py, pz, pa, pb, pc,
            pcos, psin, spherical, c_origin, cs, nc):  # pragma: no cover - compiled
    """A particle t != s that covers the edge p + t e_axis from ``exit_s`` (where particle
    s, which holds p, leaves it) to its end, or -1. Most edges that leave a particle into
    matter are covered so (98.5 % on the default sample at refine 2); only the others
    need the whole union (:func:`_edge_gap`). ``hint`` (the one found on the line
    before, or -1) is tried first: neighbouring lines of s mostly leave it into the same
    particle. Such a t holds the edge's upper end, so it is in that end's cell list."""
    if hint >= 0 and _covers(p0, p1, p2, axis, length, exit_s, hint, px, py, pz, pa, pb, pc,
                             pcos, psin, spherical):
        return hint
    q0 = p0 + (length if axis == 0 else 0.0)
    q1 = p1 + (length if axis == 1 else 0.0)
    q2 = p2 + (length if axis == 2 else 0.0)
    c = _cell_of(q0, q1, q2, c_origin, cs, nc)
    for u in range(start[c], start[c + 1]):
        t = items[u]
        if t != s and t != hint and _covers(p0, p1, p2, axis, length, exit_s, t, px, py, pz,
                                            pa, pb, pc, pcos, psin, spherical):
            return t
    return -1


@njit(cache=True, nogil=True)
def hidden_gaps(s_lo, s_hi, void, g_origin, g_step, min_len, start, items, px, py, pz, pa, pb,
                pc, pcos, psin, spherical, rb, c_origin, cs, nc, height, kind, hx, hy):
    # pragma: no cover - compiled
    """Lattice edges that hold void while both their ends are outside it.

    Found particle by particle (s_lo <= s < s_hi): along every lattice line through
    particle s, the edge from the last lattice point inside it to the next one (the
    only edge of that line that leaves s: a particle is convex), if the next point is
    not void either; and the edge into s from a point outside the window. For each one
    whose widest void interval is longer than ``min_len``: returns the lower end's
    linear index, the axis, the middle of that interval (distance from the lower end)
    and its length. An edge may be listed by several particles.
    """
    nz, ny, nx = void.shape
    dims = (nx, ny, nz)
    bs, be, _, _, _ = _chord_buffers(start, 2)
    cap = 1024
    out_idx = np.empty(cap, np.int64)
    out_axis = np.empty(cap, np.int8)
    out_t = np.empty(cap)
    out_len = np.empty(cap)
    m = 0
    for s in range(s_lo, s_hi):
        for axis in range(3):
            a1 = 1 if axis == 0 else 0  # the two axes across the lines
            a2 = 2 if axis != 2 else 1
            m1 = px[s] if a1 == 0 else py[s]
            m2 = pz[s] if a2 == 2 else py[s]
            lo1 = max(int(math.ceil((m1 - rb[s] - g_origin[a1]) / g_step[a1])), 0)
            hi1 = min(int(math.floor((m1 + rb[s] - g_origin[a1]) / g_step[a1])), dims[a1] - 1)
            lo2 = max(int(math.ceil((m2 - rb[s] - g_origin[a2]) / g_step[a2])), 0)
            hi2 = min(int(math.floor((m2 + rb[s] - g_origin[a2]) / g_step[a2])), dims[a2] - 1)
            step = g_step[axis]
            n_a = dims[axis]
            hint = -1
            for i2 in range(lo2, hi2 + 1):
                for i1 in range(lo1, hi1 + 1):
                    # The line's point of index 0 along the axis, and its (i, j, k).
                    c1 = g_origin[a1] + i1 * g_step[a1]
                    c2 = g_origin[a2] + i2 * g_step[a2]
                    if axis == 0:
                        o0, o1, o2 = g_origin[0], c1, c2
                    elif axis == 1:
                        o0, o1, o2 = c1, g_origin[1], c2
                    else:
                        o0, o1, o2 = c1, c2, g_origin[2]
                    if spherical:
                        tin, tout = _segment_ball(o0, o1, o2, axis, 1.0, px[s], py[s], pz[s],
                                                  pa[s])
                    else:
                        tin, tout = _segment_ellipsoid(o0, o1, o2, axis, 1.0, px[s], py[s],
                                                       pz[s], pa[s], pb[s], pc[s], pcos[s],
                                                       psin[s])
                    if tout < tin:
                        continue
                    first = max(int(math.ceil(tin / step)), 0)
                    last = min(int(math.floor(tout / step)), n_a - 1)
                    if last < first:
                        continue
                    for which in range(2):
                        # which 0: the edge leaving s; 1: the edge into s from outside
                        # the window (the wedge between s and the window's boundary).
                        lower = last if which == 0 else first - 1
                        if lower < 0 or lower + 1 >= n_a:
                            continue
                        if which == 0 and last == first:
                            # s holds no other point of the line: moving its one point
                            # would drop s from the lattice.
                            continue
                        if axis == 0:
                            i, j, k = lower, i1, i2
                        elif axis == 1:
                            i, j, k = i1, lower, i2
                        else:
                            i, j, k = i1, i2, lower
                        # Never a point of the grid's outer layer (all outside the window:
                        # the void mesh drops the surface around it).
                        if (i == 0 or j == 0 or k == 0 or i == nx - 1 or j == ny - 1
                                or k == nz - 1):
                            continue
                        i_up = i + (1 if axis == 0 else 0)
                        j_up = j + (1 if axis == 1 else 0)
                        k_up = k + (1 if axis == 2 else 0)
                        if void[k, j, i] or void[k_up, j_up, i_up]:
                            continue
                        # Only a point whose six neighbours are outside the void too:
                        # the matter between it and a void neighbour has a vertex on
                        # that edge, which its move would take away.
                        if (void[k, j, i - 1] or void[k, j, i + 1] or void[k, j - 1, i]
                                or void[k, j + 1, i] or void[k - 1, j, i]
                                or void[k + 1, j, i]):
                            continue
                        l0 = g_origin[0] + i * g_step[0]
                        l1 = g_origin[1] + j * g_step[1]
                        l2 = g_origin[2] + k * g_step[2]
                        if which == 1:
                            w0, w1 = _window_span_axis(l0, l1, l2, axis, 0.0, height, kind,
                                                       hx, hy)
                            if w1 >= w0:  # the lower end is inside the window
                                continue
                        if which == 0:
                            t = _bridge(l0, l1, l2, axis, step, tout - lower * step, s, hint,
                                        start, items, px, py, pz, pa, pb, pc, pcos, psin,
                                        spherical, c_origin, cs, nc)
                            if t >= 0:
                                hint = t
                                continue
                        g0, g1 = _edge_gap(l0, l1, l2, axis, step, start, items, px, py, pz,
                                           pa, pb, pc, pcos, psin, spherical, c_origin, cs, nc,
                                           height, kind, hx, hy, bs, be)
                        if g1 - g0 > min_len:
                            if m == cap:
                                cap *= 2
                                out_idx = _grown(out_idx, cap)
                                out_axis = _grown(out_axis, cap)
                                out_t = _grown(out_t, cap)
                                out_len = _grown(out_len, cap)
                            out_idx[m] = (k * ny + j) * nx + i
                            out_axis[m] = axis
                            out_t[m] = 0.5 * (g0 + g1)
                            out_len[m] = g1 - g0
                            m += 1
    return out_idx[:m].copy(), out_axis[:m].copy(), out_t[:m].copy(), out_len[:m].copy()


@njit(cache=True, nogil=True)
def _grown(a, cap):  # pragma: no cover - compiled
    out = np.empty(cap, a.dtype)
    out[: a.size] = a
    return out


@njit(cache=True, nogil=True)
def _moved_position(lin, nx, ny, g_origin, g_step, moved, mv_idx, mv_axis, mv_t):
    # pragma: no cover - compiled
    i = lin % nx
    j = (lin // nx) % ny
    k = lin // (nx * ny)
    x = g_origin[0] + i * g_step[0]
    y = g_origin[1] + j * g_step[1]
    z = g_origin[2] + k * g_step[2]
    if moved[k, j, i]:
        q = np.searchsorted(mv_idx, lin)
        a = mv_axis[q]
        if a == 0:
            x += mv_t[q]
        elif a == 1:
            y += mv_t[q]
        else:
            z += mv_t[q]
    return x, y, z


@njit(cache=True, nogil=True)
def warped_vertices(lo, hi, verts, g_origin, g_step, moved, flag):  # pragma: no cover
    """flag[v] for marching-cubes midpoint vertices [lo, hi): does an end of its lattice
    edge move?"""
    nz, ny, nx = moved.shape
    for v in range(lo, hi):
        axis, i, j, k = _vertex_edge(verts, v, g_origin, g_step)
        f = False
        if 0 <= i < nx and 0 <= j < ny and 0 <= k < nz:
            f = moved[k, j, i]
        i += 1 if axis == 0 else 0
        j += 1 if axis == 1 else 0
        k += 1 if axis == 2 else 0
        if 0 <= i < nx and 0 <= j < ny and 0 <= k < nz:
            f = f or moved[k, j, i]
        flag[v] = f


@njit(cache=True, nogil=True)
def _direction(e0, e1, e2, o0, o1, o2):  # pragma: no cover - compiled
    """(unit vector from e to o, distance); the vector is 0 when e = o."""
    d0 = o0 - e0
    d1 = o1 - e1
    d2 = o2 - e2
    length = math.sqrt(d0 * d0 + d1 * d1 + d2 * d2)
    if length == 0.0:
        return 0.0, 0.0, 0.0, 0.0
    return d0 / length, d1 / length, d2 / length, length


@njit(cache=True, nogil=True)
def _window_exit_dir(x, y, z, ux, uy, uz, height, kind, hx, hy):  # pragma: no cover
    """(t, label): distance from a point inside the window to its boundary along the unit
    direction u, and the part of the boundary met."""
    t = np.inf
    label = LABEL_UNKNOWN
    if uz > 0.0:
        t = (height - z) / uz
        label = LABEL_TOP
    elif uz < 0.0:
        t = -z / uz
        label = LABEL_BOTTOM
    if kind == DISC:
        qa = ux * ux + uy * uy
        if qa > 0.0:
            qb = x * ux + y * uy
            qc = x * x + y * y - hx * hx
            tm = (-qb + math.sqrt(max(qb * qb - qa * qc, 0.0))) / qa
            if tm < t:
                t = tm
                label = LABEL_MANTLE
    else:
        if ux != 0.0:
            tx = (hx - x) / ux if ux > 0.0 else (-hx - x) / ux
            if tx < t:
                t = tx
                label = LABEL_XHI if ux > 0.0 else LABEL_XLO
        if uy != 0.0:
            ty = (hy - y) / uy if uy > 0.0 else (-hy - y) / uy
            if ty < t:
                t = ty
                label = LABEL_YHI if uy > 0.0 else LABEL_YLO
    return max(t, 0.0), label


@njit(cache=True, nogil=True)
def place_warped(lo, hi, which, mids, verts, labels, field, g_origin, g_step, phase_void,
                 moved, mv_idx, mv_axis, mv_t, start, items, px, py, pz, pa, pb, pc, pcos,
                 psin, spherical, c_origin, cs, nc, height, kind, hx, hy):  # pragma: no cover
    """Place the vertices which[lo:hi] (midpoints ``mids``) on their warped edges.

    As :func:`isa_data.generator._geometry_kernels.place_vertices` does on a straight
    lattice edge: from the edge's phase end, the vertex goes to the phase's exact length
    on the segment between the two (moved) ends, inside the window; ``labels`` gets the
    one surface through it, or ``LABEL_UNKNOWN``.
    """
    nz, ny, nx = field.shape
    bs, be, rs, re, ri = _chord_buffers(start, 8)
    for q in range(lo, hi):
        v = which[q]
        axis, i, j, k = _vertex_edge(mids, q, g_origin, g_step)
        i1 = i + (1 if axis == 0 else 0)
        j1 = j + (1 if axis == 1 else 0)
        k1 = k + (1 if axis == 2 else 0)
        in0 = False
        if 0 <= i < nx and 0 <= j < ny and 0 <= k < nz:
            in0 = field[k, j, i]
        lin0 = (k * ny + j) * nx + i
        lin1 = (k1 * ny + j1) * nx + i1
        if not in0:
            lin0, lin1 = lin1, lin0
        e0, e1, e2 = _moved_position(lin0, nx, ny, g_origin, g_step, moved, mv_idx, mv_axis,
                                     mv_t)
        o0, o1, o2 = _moved_position(lin1, nx, ny, g_origin, g_step, moved, mv_idx, mv_axis,
                                     mv_t)
        u0, u1, u2, length = _direction(e0, e1, e2, o0, o1, o2)
        t_exit, w_label = _window_exit_dir(e0, e1, e2, u0, u1, u2, height, kind, hx, hy)
        t = min(t_exit, length)
        n = _gather_chords(e0, e1, e2, o0, o1, o2, u0, u1, u2, t, start, items, px, py, pz,
                           pa, pb, pc, pcos, psin, spherical, c_origin, cs, nc, bs, be, rs, re,
                           ri)
        cov = _union_length(bs, be, n)
        t_exit = t
        t = max(t - cov, 0.0) if phase_void else min(cov, t)
        verts[v, 0] = e0 + u0 * t
        verts[v, 1] = e1 + u1 * t
        verts[v, 2] = e2 + u2 * t
        labels[v] = vertex_label(t, t_exit, w_label, length, rs, re, ri, n)


@njit(cache=True, nogil=True)
def _ray_particle(x, y, z, ux, uy, uz, s, px, py, pz, pa, pb, pc, pcos, psin, spherical):
    # pragma: no cover - compiled
    """(t_in, t_out) where the ray (x, y, z) + t u (u a unit vector) meets particle s,
    or (1, -1)."""
    dx = x - px[s]
    dy = y - py[s]
    dz = z - pz[s]
    if spherical:
        qb = dx * ux + dy * uy + dz * uz
        qc = dx * dx + dy * dy + dz * dz - pa[s] * pa[s]
        disc = qb * qb - qc
        if disc < 0.0:
            return 1.0, -1.0
        sq = math.sqrt(disc)
        return -qb - sq, -qb + sq
    ct = pcos[s]
    st = psin[s]
    u = (dx * ct + dy * st) / pa[s]
    v = (-dx * st + dy * ct) / pb[s]
    w = dz / pc[s]
    du = (ux * ct + uy * st) / pa[s]
    dv = (-ux * st + uy * ct) / pb[s]
    dw = uz / pc[s]
    return unit_ball_roots(u, v, w, du, dv, dw)


@njit(cache=True, nogil=True)
def _gather_chords(e0, e1, e2, o0, o1, o2, u0, u1, u2, t, start, items, px, py, pz, pa, pb, pc,
                   pcos, psin, spherical, c_origin, cs, nc, bs, be, rs, re, ri):
    # pragma: no cover - compiled
    """The chords [bs, be] (clipped to [0, t]; unclipped in rs, re; particle in ri) of the
    particles on the segment from e to o (unit direction u); returns their number.

    Every cell the segment's bounding box meets is read: a warped edge is not on a
    lattice line, so the cells of its two ends may not hold every particle it meets.
    """
    a0 = _cell_of(min(e0, o0), min(e1, o1), min(e2, o2), c_origin, cs, nc)
    a1 = _cell_of(max(e0, o0), max(e1, o1), max(e2, o2), c_origin, cs, nc)
    ci0 = a0 % nc[0]
    cj0 = (a0 // nc[0]) % nc[1]
    ck0 = a0 // (nc[0] * nc[1])
    ci1 = a1 % nc[0]
    cj1 = (a1 // nc[0]) % nc[1]
    ck1 = a1 // (nc[0] * nc[1])
    n = 0
    for ck in range(ck0, ck1 + 1):
        for cj in range(cj0, cj1 + 1):
            for ci in range(ci0, ci1 + 1):
                c = (ck * nc[1] + cj) * nc[0] + ci
                for q in range(start[c], start[c + 1]):
                    s = items[q]
                    dup = False
                    for w in range(n):
                        if ri[w] == s:
                            dup = True
                            break
                    if dup:
                        continue
                    tin, tout = _ray_particle(e0, e1, e2, u0, u1, u2, s, px, py, pz, pa, pb,
                                              pc, pcos, psin, spherical)
                    lo_t = max(tin, 0.0)
                    hi_t = min(tout, t)
                    if hi_t > lo_t:
                        bs[n] = lo_t
                        be[n] = hi_t
                        rs[n] = tin
                        re[n] = tout
                        ri[n] = s
                        n += 1
    return n


@njit(cache=True, nogil=True)
def _matter_between(e0, e1, e2, o0, o1, o2, start, items, px, py, pz, pa, pb, pc, pcos, psin,
                    spherical, c_origin, cs, nc, bs, be, rs, re, ri):  # pragma: no cover
    """Length of the segment from e to o inside particles."""
    u0, u1, u2, length = _direction(e0, e1, e2, o0, o1, o2)
    if length == 0.0:
        return 0.0
    n = _gather_chords(e0, e1, e2, o0, o1, o2, u0, u1, u2, length,
                       start, items, px, py, pz, pa, pb, pc, pcos, psin, spherical, c_origin,
                       cs, nc, bs, be, rs, re, ri)
    return _union_length(bs, be, n)


@njit(cache=True, nogil=True)
def _inside_window(x, y, z, height, kind, hx, hy):  # pragma: no cover - compiled
    if z < 0.0 or z > height:
        return False
    if kind == DISC:
        return x * x + y * y <= hx * hx
    return abs(x) <= hx and abs(y) <= hy


@njit(cache=True, nogil=True)
def _hides_matter(i, j, k, axis, t, void, moved, mv_idx, mv_axis, mv_t, g_origin, g_step,
                  min_len, start, items, px, py, pz, pa, pb, pc, pcos, psin, spherical,
                  c_origin, cs, nc, height, kind, hx, hy, bs, be, rs, re, ri):
    # pragma: no cover - compiled
    """Would point (i, j, k) moved by t along ``axis`` (and so void) see matter of the
    window on the segment to one of its six neighbours that no phase surface separates
    from it: a void one (a point of ``void``, or moved), or, for the matter surface, one
    outside the window? Such a segment has no vertex, so that matter would be lost."""
    nz, ny, nx = void.shape
    x = g_origin[0] + i * g_step[0] + (t if axis == 0 else 0.0)
    y = g_origin[1] + j * g_step[1] + (t if axis == 1 else 0.0)
    z = g_origin[2] + k * g_step[2] + (t if axis == 2 else 0.0)
    for nb in range(6):
        a = nb // 2
        d = 1 if nb % 2 else -1
        ni = i + (d if a == 0 else 0)
        nj = j + (d if a == 1 else 0)
        nk = k + (d if a == 2 else 0)
        if not (0 <= ni < nx and 0 <= nj < ny and 0 <= nk < nz):
            continue
        lin = (nk * ny + nj) * nx + ni
        o0, o1, o2 = _moved_position(lin, nx, ny, g_origin, g_step, moved, mv_idx, mv_axis,
                                     mv_t)
        if not (void[nk, nj, ni] or moved[nk, nj, ni]
                or not _inside_window(o0, o1, o2, height, kind, hx, hy)):
            continue
        u0, u1, u2, length = _direction(x, y, z, o0, o1, o2)
        # Only the matter inside the window counts (a window is convex: one exit).
        t_in = min(_window_exit_dir(x, y, z, u0, u1, u2, height, kind, hx, hy)[0], length)
        n = _gather_chords(x, y, z, o0, o1, o2, u0, u1, u2, t_in, start, items, px, py, pz,
                           pa, pb, pc, pcos, psin, spherical, c_origin, cs, nc, bs, be, rs, re,
                           ri)
        if _union_length(bs, be, n) > min_len:
            return True
    return False


@njit(cache=True, nogil=True)
def keep_moves(lo, hi, keep, cand_idx, cand_axis, cand_t, void, moved, mv_idx, mv_axis, mv_t,
               g_origin, g_step, min_len, start, items, px, py, pz, pa, pb, pc, pcos, psin,
               spherical, c_origin, cs, nc, height, kind, hx, hy):  # pragma: no cover
    """keep[q] for candidate moves lo <= q < hi: the move hides no matter (see
    :func:`_hides_matter`) given the moves already made (``moved``, ``mv_*``)."""
    _, ny, nx = void.shape
    bs, be, rs, re, ri = _chord_buffers(start, 8)
    for q in range(lo, hi):
        lin = cand_idx[q]
        i = lin % nx
        j = (lin // nx) % ny
        k = lin // (nx * ny)
        keep[q] = not _hides_matter(i, j, k, cand_axis[q], cand_t[q], void, moved, mv_idx,
                                    mv_axis, mv_t, g_origin, g_step, min_len, start, items,
                                    px, py, pz, pa, pb, pc, pcos, psin, spherical, c_origin,
                                    cs, nc, height, kind, hx, hy, bs, be, rs, re, ri)
