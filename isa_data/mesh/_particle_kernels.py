"""Private numba kernels of the particle meshes: split every edge at a point of the surface.

Each edge of a closed mesh whose vertices carry the label of the surface they lie on
(a particle, or a part of the window: see ``_geometry_kernels.LABEL_*``) gets one new
vertex, found from the edge alone (its two end points and their labels), so the two
triangles that share the edge agree and the split mesh is closed:

* both ends on one surface: the midpoint moved onto that surface (radially, for a
  sphere), which removes most of the chord;
* ends on two surfaces: the point of their intersection curve nearest the midpoint (the
  crease, which the chord cut across);
* if that point is outside the window or inside another particle, that surface joins
  the constraints (a triple point), once more at most;
* the point is kept only if it lies on the boundary of the phase (outside every other
  particle, inside the window) and within one edge length of the midpoint; otherwise
  (no intersection nearby, unknown label) the plain midpoint, as before.

The nearest point on the intersection of m implicit surfaces f_i = 0 is found by the
minimum-norm Newton step x <- x - J^T (J J^T)^-1 f, which is invariant to the scaling
of each f_i; it converges in a few steps from a point within an edge of the curve.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from ..generator._geometry_kernels import (
    LABEL_BOTTOM,
    LABEL_MANTLE,
    LABEL_TOP,
    LABEL_XHI,
    LABEL_XLO,
    LABEL_YHI,
    LABEL_YLO,
)


@njit(cache=True, nogil=True)
def edge_table(faces, nv):  # pragma: no cover - compiled
    """CSR of the edges (u, v), u < v, of a closed mesh: each is one directed half-edge.

    In a closed, consistently oriented mesh every edge is used once in each direction,
    so the half-edges with u < v list each edge exactly once; the position in the CSR
    is the edge's number. Returns (ptr, nbr); the caller checks that the mesh is closed
    (2 x edges = 3 x faces), which this does not.
    """
    ptr = np.zeros(nv + 1, np.int64)
    for t in range(faces.shape[0]):
        for s in range(3):
            u = faces[t, s]
            v = faces[t, (s + 1) % 3]
            if u < v:
                ptr[u + 1] += 1
    for i in range(nv):
        ptr[i + 1] += ptr[i]
    fill = ptr[:-1].copy()
    nbr = np.empty(ptr[nv], np.int32)
    for t in range(faces.shape[0]):
        for s in range(3):
            u = faces[t, s]
            v = faces[t, (s + 1) % 3]
            if u < v:
                nbr[fill[u]] = v
                fill[u] += 1
    return ptr, nbr


@njit(cache=True, nogil=True)
def split_faces(lo, hi, faces, ptr, nbr, nv, out):  # pragma: no cover - compiled
    """Each face [lo, hi) -> four (corners and the middle), orientation kept.

    Returns the number of edges without a twin found (0 for a closed mesh)."""
    bad = 0
    mid = np.empty(3, np.int64)
    for t in range(lo, hi):
        for s in range(3):
            # the edge's number: its place among the edges of its lower end
            u = faces[t, s]
            v = faces[t, (s + 1) % 3]
            a, b = min(u, v), max(u, v)
            e = -1
            for q in range(ptr[a], ptr[a + 1]):
                if nbr[q] == b:
                    e = q
                    break
            if e < 0:
                bad += 1
                e = 0
            mid[s] = nv + e
        a, b, c = faces[t, 0], faces[t, 1], faces[t, 2]
        mab, mbc, mca = mid[0], mid[1], mid[2]
        o = 4 * t
        out[o, 0], out[o, 1], out[o, 2] = a, mab, mca
        out[o + 1, 0], out[o + 1, 1], out[o + 1, 2] = mab, b, mbc
        out[o + 2, 0], out[o + 2, 1], out[o + 2, 2] = mca, mbc, c
        out[o + 3, 0], out[o + 3, 1], out[o + 3, 2] = mab, mbc, mca
    return bad


# Surface kinds in a constraint row (W[i, 0]); particles are spheres or ellipsoids, the
# window's parts planes or the disc's cylinder.
_SPHERE, _ELLIPSOID, _PLANE_X, _PLANE_Y, _PLANE_Z, _CYLINDER = 0, 1, 2, 3, 4, 5


@njit(cache=True, nogil=True)
def _surf(kind, cx, cy, cz, a, b, c, ct, st, x, y, z):  # pragma: no cover - compiled
    """(f, gradient) at (x, y, z) of one surface; scalars only (no array reference
    counting in the inner loop)."""
    if kind == _SPHERE:
        dx, dy, dz = x - cx, y - cy, z - cz
        d = math.sqrt(dx * dx + dy * dy + dz * dz)
        if d == 0.0:
            return -a, 0.0, 0.0, 1.0
        return d - a, dx / d, dy / d, dz / d
    if kind == _ELLIPSOID:
        dx, dy = x - cx, y - cy
        u = (dx * ct + dy * st) / a
        v = (-dx * st + dy * ct) / b
        w = (z - cz) / c
        q = math.sqrt(u * u + v * v + w * w)
        if q == 0.0:
            return -1.0, 0.0, 0.0, 1.0
        gu, gv, gw = u / (q * a), v / (q * b), w / (q * c)
        return q - 1.0, gu * ct - gv * st, gu * st + gv * ct, gw
    if kind == _PLANE_X:
        return x - cx, 1.0, 0.0, 0.0
    if kind == _PLANE_Y:
        return y - cy, 0.0, 1.0, 0.0
    if kind == _PLANE_Z:
        return z - cz, 0.0, 0.0, 1.0
    r = math.sqrt(x * x + y * y)  # _CYLINDER about the z axis, radius a
    if r == 0.0:
        return -a, 1.0, 0.0, 0.0
    return r - a, x / r, y / r, 0.0


@njit(cache=True, nogil=True, inline="always")
def _load(W, i, label, spherical, cx, cy, cz, a, b, c, ct, st, height, hx, hy
          ):  # pragma: no cover - compiled
    """Row i of the constraint table W: the surface of ``label`` (a particle, whose
    centre, semi-axes and turn the caller gives, or a part of the window)."""
    for k in range(9):
        W[i, k] = 0.0
    if label >= 0:
        W[i, 0] = _SPHERE if spherical else _ELLIPSOID
        W[i, 1], W[i, 2], W[i, 3] = cx, cy, cz
        W[i, 4], W[i, 5], W[i, 6] = a, b, c
        W[i, 7], W[i, 8] = ct, st
    elif label == LABEL_BOTTOM or label == LABEL_TOP:
        W[i, 0] = _PLANE_Z
        W[i, 3] = 0.0 if label == LABEL_BOTTOM else height
    elif label == LABEL_MANTLE:
        W[i, 0] = _CYLINDER
        W[i, 4] = hx
    elif label == LABEL_XLO or label == LABEL_XHI:
        W[i, 0] = _PLANE_X
        W[i, 1] = -hx if label == LABEL_XLO else hx
    else:
        W[i, 0] = _PLANE_Y
        W[i, 2] = -hy if label == LABEL_YLO else hy


@njit(cache=True, nogil=True)
def _wall_gap(W):  # pragma: no cover - compiled
    """(sphere row, wall distance - radius, direction to the wall) of a sphere and a
    window part in rows 0 and 1 of W, or row -1."""
    i = 0 if W[0, 0] == _SPHERE else 1
    j = 1 - i
    if W[i, 0] != _SPHERE or W[j, 0] < _PLANE_X:
        return -1, 0.0, 0.0, 0.0, 0.0
    cx, cy, cz, r = W[i, 1], W[i, 2], W[i, 3], W[i, 4]
    k = W[j, 0]
    if k == _PLANE_X:
        s = W[j, 1] - cx
        return i, abs(s) - r, math.copysign(1.0, s), 0.0, 0.0
    if k == _PLANE_Y:
        s = W[j, 2] - cy
        return i, abs(s) - r, 0.0, math.copysign(1.0, s), 0.0
    if k == _PLANE_Z:
        s = W[j, 3] - cz
        return i, abs(s) - r, 0.0, 0.0, math.copysign(1.0, s)
    q = math.sqrt(cx * cx + cy * cy)  # _CYLINDER, radius W[j, 4]
    if q == 0.0:
        return -1, 0.0, 0.0, 0.0, 0.0
    return i, W[j, 4] - q - r, cx / q, cy / q, 0.0


@njit(cache=True, nogil=True)
def _touching_wall(W):  # pragma: no cover - compiled
    """A sphere touching a window part (to rounding): they meet at one point only."""
    i, gap, _, _, _ = _wall_gap(W)
    return i >= 0 and abs(gap) <= 1e-9 * W[i, 4]


@njit(cache=True, nogil=True)
def _wall_contact(W):  # pragma: no cover - compiled
    i, _, ux, uy, uz = _wall_gap(W)
    r = W[i, 4]
    return W[i, 1] + r * ux, W[i, 2] + r * uy, W[i, 3] + r * uz


@njit(cache=True, nogil=True, inline="always")
def _nearest_on(W, m, x0, y0, z0, scale):  # pragma: no cover - compiled
    """Point on the intersection of the m surfaces of W near (x0, y0, z0), or NaNs.

    Columns of W: 0-8 the surface (kind, centre, semi-axes, cos, sin), 9 f, 10-12 its
    gradient, 13-15 the Gram matrix row, 16 the multiplier, 17-20 elimination scratch.
    """
    x, y, z = x0, y0, z0
    for _ in range(12):  # quadratic convergence: 3 to 5 steps from within an edge
        worst = 0.0
        for i in range(m):
            f, gx, gy, gz = _surf(W[i, 0], W[i, 1], W[i, 2], W[i, 3], W[i, 4], W[i, 5],
                                  W[i, 6], W[i, 7], W[i, 8], x, y, z)
            W[i, 9], W[i, 10], W[i, 11], W[i, 12] = f, gx, gy, gz
            # |f| / |grad f| is the distance to the surface to first order
            gn = math.sqrt(gx * gx + gy * gy + gz * gz)
            worst = max(worst, abs(f) / max(gn, 1e-300))
        if worst <= 1e-12 * scale:
            return x, y, z
        # Gram matrix J J^T, solved for the multipliers by Gaussian elimination
        for i in range(m):
            for j in range(m):
                W[i, 17 + j] = W[i, 10] * W[j, 10] + W[i, 11] * W[j, 11] + W[i, 12] * W[j, 12]
            W[i, 20] = W[i, 9]
        singular = False
        for col in range(m):
            piv = col
            for i in range(col + 1, m):
                if abs(W[i, 17 + col]) > abs(W[piv, 17 + col]):
                    piv = i
            if abs(W[piv, 17 + col]) < 1e-10:
                singular = True  # surfaces tangent or parallel: no crease nearby
                break
            if piv != col:
                for j in range(17, 21):
                    W[col, j], W[piv, j] = W[piv, j], W[col, j]
            for i in range(col + 1, m):
                fct = W[i, 17 + col] / W[col, 17 + col]
                for j in range(17 + col, 21):
                    W[i, j] -= fct * W[col, j]
        if singular:
            break
        for i in range(m - 1, -1, -1):
            t = W[i, 20]
            for j in range(i + 1, m):
                t -= W[i, 17 + j] * W[j, 16]
            W[i, 16] = t / W[i, 17 + i]
        for i in range(m):
            x -= W[i, 10] * W[i, 16]
            y -= W[i, 11] * W[i, 16]
            z -= W[i, 12] * W[i, 16]
        if abs(x - x0) + abs(y - y0) + abs(z - z0) > 2.0 * scale:
            break  # beyond an edge length (L1 > 2 scale > sqrt 3 scale): not kept anyway
    return math.nan, math.nan, math.nan


@njit(cache=True, nogil=True)
def edge_points(  # pragma: no cover - compiled
    lo, hi, ptr, nbr, verts, labels, out, start, items, px, py, pz, pa, pb, pc, pcos, psin,
    spherical, c_origin, cs, nc, kind, height, hx, hy,
):
    """The new vertex of every edge owned by vertices [lo, hi) (see the module docstring).

    Row e of ``out`` is the point of edge e; the return value counts the edges whose
    point is on the surface (the others keep the midpoint).
    """
    cons = np.empty(3, np.int64)
    W = np.zeros((3, 21))
    ox, oy, oz = c_origin[0], c_origin[1], c_origin[2]
    ncx, ncy, ncz = nc[0], nc[1], nc[2]
    moved = 0
    for u in range(lo, hi):
        for e in range(ptr[u], ptr[u + 1]):
            v = nbr[e]
            mx = 0.5 * (verts[u, 0] + verts[v, 0])
            my = 0.5 * (verts[u, 1] + verts[v, 1])
            mz = 0.5 * (verts[u, 2] + verts[v, 2])
            out[e, 0], out[e, 1], out[e, 2] = mx, my, mz
            lu, lv = labels[u], labels[v]
            if lu == -1 or lv == -1:
                continue
            dx = verts[u, 0] - verts[v, 0]
            dy = verts[u, 1] - verts[v, 1]
            dz = verts[u, 2] - verts[v, 2]
            ln = math.sqrt(dx * dx + dy * dy + dz * dz)
            if ln == 0.0:
                continue
            cons[0] = lu
            k = max(lu, 0)
            _load(W, 0, lu, spherical, px[k], py[k], pz[k], pa[k], pb[k], pc[k],
                  pcos[k], psin[k], height, hx, hy)
            m = 1
            if lv != lu:
                cons[1] = lv
                k = max(lv, 0)
                _load(W, 1, lv, spherical, px[k], py[k], pz[k], pa[k], pb[k], pc[k],
                      pcos[k], psin[k], height, hx, hy)
                m = 2
            tol = 1e-9 * ln
            ok = False
            x, y, z = mx, my, mz
            for _attempt in range(2):
                if m == 1 and W[0, 0] == _SPHERE:  # the nearest point, in closed form
                    gx, gy, gz = mx - W[0, 1], my - W[0, 2], mz - W[0, 3]
                    gn = math.sqrt(gx * gx + gy * gy + gz * gz)
                    if gn == 0.0:
                        break
                    x = W[0, 1] + gx * W[0, 4] / gn
                    y = W[0, 2] + gy * W[0, 4] / gn
                    z = W[0, 3] + gz * W[0, 4] / gn
                elif m == 2 and W[0, 0] == _SPHERE and W[1, 0] == _SPHERE:
                    # two spheres meet on a circle about their axis: nearest point of it
                    nx_, ny_, nz_ = W[1, 1] - W[0, 1], W[1, 2] - W[0, 2], W[1, 3] - W[0, 3]
                    d = math.sqrt(nx_ * nx_ + ny_ * ny_ + nz_ * nz_)
                    r1, r2 = W[0, 4], W[1, 4]
                    if d == 0.0 or d <= abs(r1 - r2) or d > (r1 + r2) * (1.0 + 1e-9):
                        break  # apart, or one inside the other
                    nx_, ny_, nz_ = nx_ / d, ny_ / d, nz_ / d
                    if d >= (r1 + r2) * (1.0 - 1e-9):
                        # touching: the surfaces meet only at the contact point
                        t1 = r1 * d / (r1 + r2)
                        x, y, z = W[0, 1] + t1 * nx_, W[0, 2] + t1 * ny_, W[0, 3] + t1 * nz_
                        tol = max(tol, 1e-9 * (r1 + r2))
                    else:
                        d1 = (d * d + r1 * r1 - r2 * r2) / (2.0 * d)
                        a = math.sqrt(max(r1 * r1 - d1 * d1, 0.0))
                        ccx = W[0, 1] + d1 * nx_
                        ccy = W[0, 2] + d1 * ny_
                        ccz = W[0, 3] + d1 * nz_
                        qx, qy, qz = mx - ccx, my - ccy, mz - ccz
                        qn = qx * nx_ + qy * ny_ + qz * nz_
                        qx, qy, qz = qx - qn * nx_, qy - qn * ny_, qz - qn * nz_
                        qq = math.sqrt(qx * qx + qy * qy + qz * qz)
                        if qq == 0.0:
                            break
                        x, y, z = ccx + a * qx / qq, ccy + a * qy / qq, ccz + a * qz / qq
                elif m == 2 and _touching_wall(W):
                    x, y, z = _wall_contact(W)
                    tol = max(tol, 1e-9 * W[0, 4] if W[0, 0] == _SPHERE else 1e-9 * W[1, 4])
                else:
                    x, y, z = _nearest_on(W, m, mx, my, mz, ln)
                if math.isnan(x):
                    break
                if (x - mx) ** 2 + (y - my) ** 2 + (z - mz) ** 2 > ln * ln:
                    break
                # On the boundary of the phase? Inside the window and outside every
                # particle but those it was put on; else the first surface violated.
                w = -1000
                if z < -tol:
                    w = LABEL_BOTTOM
                elif z > height + tol:
                    w = LABEL_TOP
                elif kind == 0:
                    if x * x + y * y > (hx + tol) * (hx + tol):
                        w = LABEL_MANTLE
                elif x < -hx - tol:
                    w = LABEL_XLO
                elif x > hx + tol:
                    w = LABEL_XHI
                elif y < -hy - tol:
                    w = LABEL_YLO
                elif y > hy + tol:
                    w = LABEL_YHI
                if w == -1000:
                    ci = min(max(int(math.floor((x - ox) / cs)), 0), ncx - 1)
                    cj = min(max(int(math.floor((y - oy) / cs)), 0), ncy - 1)
                    ck = min(max(int(math.floor((z - oz) / cs)), 0), ncz - 1)
                    c = (ck * ncy + cj) * ncx + ci
                    for q in range(start[c], start[c + 1]):
                        s = items[q]
                        if s == cons[0] or (m > 1 and s == cons[1]) or (m > 2 and s == cons[2]):
                            continue
                        if spherical:  # inside by more than tol, without a square root
                            ddx, ddy, ddz = x - px[s], y - py[s], z - pz[s]
                            rin = pa[s] - tol
                            if rin > 0.0 and ddx * ddx + ddy * ddy + ddz * ddz < rin * rin:
                                w = s
                                break
                            continue
                        f, gx, gy, gz = _surf(_ELLIPSOID, px[s], py[s], pz[s], pa[s], pb[s],
                                              pc[s], pcos[s], psin[s], x, y, z)
                        if f < 0.0 and -f > tol * math.sqrt(gx * gx + gy * gy + gz * gz):
                            w = s
                            break
                if w == -1000:
                    ok = True
                    break
                if m == 3:
                    break
                cons[m] = w
                k = max(w, 0)
                _load(W, m, w, spherical, px[k], py[k], pz[k], pa[k], pb[k], pc[k],
                      pcos[k], psin[k], height, hx, hy)
                m += 1
            if ok:
                out[e, 0], out[e, 1], out[e, 2] = x, y, z
                moved += 1
    return moved
