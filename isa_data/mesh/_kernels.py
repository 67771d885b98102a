"""Private numba kernels of the mesher: one pass over vertices or faces, no temporaries."""

from __future__ import annotations

import numpy as np
from numba import njit


@njit(nogil=True, cache=True)
def snap_to_mm(verts, lo, step, origin):  # pragma: no cover - compiled
    """Index-space (z, y, x) vertices of the padded grid -> (x, y, z) in mm.

    Coordinates strictly between two lattice values are put on the edge midpoint
    (marching cubes ran at a level just off 0.5 to break ties; see surface.py).
    """
    n = verts.shape[0]
    out = np.empty((n, 3), np.float64)
    for i in range(n):
        for a in range(3):
            v = np.float64(verts[i, a])
            fl = np.floor(v)
            frac = v - fl
            if frac > 1e-4 and frac < 1 - 1e-4:
                v = fl + 0.5
            else:
                v = np.floor(v + 0.5)
            # padded index -> grid index -> mm; output axis order is reversed (x, y, z)
            out[i, 2 - a] = origin[a] + (v - 1.0 + lo[a]) * step[a]
    return out


@njit(nogil=True, cache=True)
def flip_faces(faces):  # pragma: no cover - compiled
    """Reverse the orientation of every triangle in place (swap its last two vertices)."""
    for i in range(faces.shape[0]):
        t = faces[i, 1]
        faces[i, 1] = faces[i, 2]
        faces[i, 2] = t


@njit(nogil=True, cache=True)
def area_volume(v, f):  # pragma: no cover - compiled
    """Total area and enclosed (signed) volume of a triangle mesh."""
    area = 0.0
    vol = 0.0
    for i in range(f.shape[0]):
        a, b, c = f[i, 0], f[i, 1], f[i, 2]
        ax, ay, az = v[a, 0], v[a, 1], v[a, 2]
        ux, uy, uz = v[b, 0] - ax, v[b, 1] - ay, v[b, 2] - az
        wx, wy, wz = v[c, 0] - ax, v[c, 1] - ay, v[c, 2] - az
        nx = uy * wz - uz * wy
        ny = uz * wx - ux * wz
        nz = ux * wy - uy * wx
        area += 0.5 * np.sqrt(nx * nx + ny * ny + nz * nz)
        # det[a, b, c] = a . (b x c) = a . ((b - a) x (c - a))
        vol += ax * nx + ay * ny + az * nz
    return area, vol / 6.0


@njit(nogil=True, cache=True)
def stl_floats(v, f):  # pragma: no cover - compiled
    """The 12 float32 of each binary STL record: unit normal, then the three vertices."""
    m = f.shape[0]
    out = np.empty((m, 12), np.float32)
    for i in range(m):
        a, b, c = f[i, 0], f[i, 1], f[i, 2]
        ux, uy, uz = v[b, 0] - v[a, 0], v[b, 1] - v[a, 1], v[b, 2] - v[a, 2]
        wx, wy, wz = v[c, 0] - v[a, 0], v[c, 1] - v[a, 1], v[c, 2] - v[a, 2]
        nx = uy * wz - uz * wy
        ny = uz * wx - ux * wz
        nz = ux * wy - uy * wx
        s = np.sqrt(nx * nx + ny * ny + nz * nz)
        if s > 0:
            nx, ny, nz = nx / s, ny / s, nz / s
        out[i, 0], out[i, 1], out[i, 2] = nx, ny, nz
        for k in range(3):
            out[i, 3 + k] = v[a, k]
            out[i, 6 + k] = v[b, k]
            out[i, 9 + k] = v[c, k]
    return out


# ---- marching cubes for 0/1 fields (table in _mc_table.py), slab by slab on threads


@njit(nogil=True, cache=True)
def mc_count_vertices(p, k0, k1):  # pragma: no cover - compiled
    """Lattice edges with differing ends, from points in z layers [k0, k1)."""
    nz, ny, nx = p.shape
    n = 0
    for k in range(k0, k1):
        for j in range(ny):
            for i in range(nx):
                v = p[k, j, i]
                if i + 1 < nx and p[k, j, i + 1] != v:
                    n += 1
                if j + 1 < ny and p[k, j + 1, i] != v:
                    n += 1
                if k + 1 < nz and p[k + 1, j, i] != v:
                    n += 1
    return n


@njit(nogil=True, cache=True)
def mc_number_vertices(p, k0, k1, start, vid, verts, lo, step, origin):  # pragma: no cover
    """Number the crossing edges of layers [k0, k1) from ``start``; write midpoints in mm.

    ``lo``, ``step``, ``origin`` are (z, y, x); the padded index minus one plus ``lo``
    is the grid index. Vertices are written (x, y, z).
    """
    nz, ny, nx = p.shape
    n = start
    for k in range(k0, k1):
        for j in range(ny):
            for i in range(nx):
                v = p[k, j, i]
                for axis in range(3):
                    if axis == 0:
                        ok = i + 1 < nx and p[k, j, i + 1] != v
                    elif axis == 1:
                        ok = j + 1 < ny and p[k, j + 1, i] != v
                    else:
                        ok = k + 1 < nz and p[k + 1, j, i] != v
                    if ok:
                        vid[k, j, i, axis] = n
                        verts[n, 0] = origin[2] + (i - 1 + lo[2] + 0.5 * (axis == 0)) * step[2]
                        verts[n, 1] = origin[1] + (j - 1 + lo[1] + 0.5 * (axis == 1)) * step[1]
                        verts[n, 2] = origin[0] + (k - 1 + lo[0] + 0.5 * (axis == 2)) * step[0]
                        n += 1
    return n


@njit(nogil=True, cache=True)
def _case(p, k, j, i):  # pragma: no cover - compiled
    c = 0
    for corner in range(8):
        if p[k + (corner >> 2 & 1), j + (corner >> 1 & 1), i + (corner & 1)]:
            c |= 1 << corner
    return c


@njit(nogil=True, cache=True)
def mc_count_triangles(p, k0, k1, count):  # pragma: no cover - compiled
    """Triangles of the cubes whose low z layer is in [k0, k1)."""
    _, ny, nx = p.shape
    n = 0
    for k in range(k0, k1):
        for j in range(ny - 1):
            for i in range(nx - 1):
                n += count[_case(p, k, j, i)]
    return n


@njit(nogil=True, cache=True)
def mc_fill_triangles(  # pragma: no cover - compiled
    p, k0, k1, start, vid, table, count, edge_corner, edge_axis, faces
):
    """Write the triangles of cubes in layers [k0, k1) from row ``start`` of ``faces``."""
    _, ny, nx = p.shape
    n = start
    for k in range(k0, k1):
        for j in range(ny - 1):
            for i in range(nx - 1):
                c = _case(p, k, j, i)
                for t in range(count[c]):
                    for s in range(3):
                        e = table[c, t, s]
                        corner = edge_corner[e]
                        faces[n, s] = vid[
                            k + (corner >> 2 & 1),
                            j + (corner >> 1 & 1),
                            i + (corner & 1),
                            edge_axis[e],
                        ]
                    n += 1
    return n


# ---- Taubin smoothing on the vertex neighbourhood graph


@njit(nogil=True, cache=True)
def neighbours(faces, n):  # pragma: no cover - compiled
    """CSR lists of each vertex's distinct neighbours (any triangle mesh)."""
    deg = np.zeros(n + 1, np.int64)
    for t in range(faces.shape[0]):
        for s in range(3):
            deg[faces[t, s] + 1] += 2
    start = np.cumsum(deg)
    fill = start[:-1].copy()
    nb = np.empty(start[-1], np.int64)
    for t in range(faces.shape[0]):
        for s in range(3):
            a, b, c = faces[t, s], faces[t, (s + 1) % 3], faces[t, (s + 2) % 3]
            nb[fill[a]] = b
            nb[fill[a] + 1] = c
            fill[a] += 2
    # Each neighbour is listed once per triangle it shares with the vertex: keep one.
    out_ptr = np.zeros(n + 1, np.int64)
    w = 0
    for v in range(n):
        lo = w  # kept entries of v start here; w <= start[v], so writes trail reads
        for r in range(start[v], start[v + 1]):
            x = nb[r]
            dup = False
            for q in range(lo, w):
                if nb[q] == x:
                    dup = True
                    break
            if not dup:
                nb[w] = x
                w += 1
        out_ptr[v + 1] = w
    return out_ptr, nb[:w]


@njit(nogil=True, cache=True)
def umbrella_step(v, ptr, nb, factor, out):  # pragma: no cover - compiled
    """out = v + factor * (mean of neighbours - v)."""
    for i in range(v.shape[0]):
        d = ptr[i + 1] - ptr[i]
        if d == 0:
            for k in range(3):
                out[i, k] = v[i, k]
            continue
        for k in range(3):
            s = 0.0
            for r in range(ptr[i], ptr[i + 1]):
                s += v[nb[r], k]
            out[i, k] = v[i, k] + factor * (s / d - v[i, k])


# ---- closedness: every directed edge once, and its reverse once


@njit(nogil=True, cache=True)
def is_closed(faces, n):  # pragma: no cover - compiled
    """True if each directed edge (u, v) of the faces occurs once and (v, u) once too.

    The edges with u < v are listed per u (sorted, so a repeat shows as a neighbour
    equal to the one before); each edge with u > v must find its reverse there, and
    every listed edge must be found exactly once. Memory: about 9 bytes per edge (an
    int64 neighbour and a found flag) and 8 per vertex.
    """
    m = faces.shape[0]
    if m == 0:
        return False
    ptr = np.zeros(n + 1, np.int64)
    for t in range(m):
        for s in range(3):
            u = faces[t, s]
            v = faces[t, (s + 1) % 3]
            if u == v or u < 0 or v < 0 or u >= n or v >= n:
                return False
            if u < v:
                ptr[u + 1] += 1
    for i in range(n):
        ptr[i + 1] += ptr[i]
    fill = ptr[:-1].copy()
    nbr = np.empty(ptr[n], np.int64)
    for t in range(m):
        for s in range(3):
            u = faces[t, s]
            v = faces[t, (s + 1) % 3]
            if u < v:
                nbr[fill[u]] = v
                fill[u] += 1
    for i in range(n):
        row = np.sort(nbr[ptr[i]:ptr[i + 1]])
        for k in range(row.shape[0]):
            if k > 0 and row[k] == row[k - 1]:
                return False  # a directed edge used twice: non-manifold or flipped face
            nbr[ptr[i] + k] = row[k]
    found = np.zeros(ptr[n], np.uint8)
    for t in range(m):
        for s in range(3):
            u = faces[t, s]
            v = faces[t, (s + 1) % 3]
            if u > v:
                lo, hi = ptr[v], ptr[v + 1]
                while lo < hi:  # binary search of u among v's sorted neighbours
                    mid = (lo + hi) // 2
                    if nbr[mid] < u:
                        lo = mid + 1
                    else:
                        hi = mid
                if lo == ptr[v + 1] or nbr[lo] != u or found[lo]:
                    return False
                found[lo] = 1
    for e in range(ptr[n]):
        if not found[e]:
            return False
    return True
