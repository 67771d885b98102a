"""Slow, independent geometry of ellipses the ellipse packer is tested against.

Nothing here uses the Perram-Wertheim function: contacts are read off dense samples of
the boundary, refined by golden-section search. An ellipse is (x, y, a, b, angle) with
a along the direction ``angle`` (radians).
"""

from __future__ import annotations

import numpy as np

_SAMPLES = 2048
_GOLDEN = (np.sqrt(5.0) - 1.0) / 2.0


def boundary(x, y, a, b, angle, phi):
    """Points of the boundary at parameters phi (broadcasting)."""
    c, s = np.cos(angle), np.sin(angle)
    ex = a * np.cos(phi)
    ey = b * np.sin(phi)
    return x + c * ex - s * ey, y + s * ex + c * ey


def form(px, py, x, y, a, b, angle):
    """(p - c)^T S^-1 (p - c) of the ellipse: < 1 inside, 1 on the boundary."""
    c, s = np.cos(angle), np.sin(angle)
    dx = px - x
    dy = py - y
    u = c * dx + s * dy
    v = -s * dx + c * dy
    return (u / a) ** 2 + (v / b) ** 2


def _refined_min(f, n_pairs):
    """min over phi of f(phi) (phi of shape (n_pairs, k)), vectorised over pairs."""
    phi = np.linspace(0.0, 2.0 * np.pi, _SAMPLES, endpoint=False)[None, :]
    vals = f(np.broadcast_to(phi, (n_pairs, _SAMPLES)))
    k = np.argmin(vals, axis=1)
    h = 2.0 * np.pi / _SAMPLES
    lo = phi[0, k] - h
    hi = phi[0, k] + h
    for _ in range(60):
        m1 = hi - _GOLDEN * (hi - lo)
        m2 = lo + _GOLDEN * (hi - lo)
        f1 = f(m1[:, None])[:, 0]
        f2 = f(m2[:, None])[:, 0]
        left = f1 < f2
        hi = np.where(left, m2, hi)
        lo = np.where(left, lo, m1)
    best = f(((lo + hi) / 2)[:, None])[:, 0]
    return np.minimum(best, vals.min(axis=1))


def min_form(e1, e2):
    """min over the boundary of ellipse(s) e1 of the form of e2, minus 1, per pair.

    0 when they touch, > 0 when apart, < 0 when they overlap (or when e1's boundary
    is inside e2). ``e1`` and ``e2`` are tuples of arrays (x, y, a, b, angle).
    """
    e1 = [np.atleast_1d(np.asarray(v, dtype=float)) for v in e1]
    e2 = [np.atleast_1d(np.asarray(v, dtype=float)) for v in e2]
    n = max(v.size for v in e1 + e2)
    e1 = [np.broadcast_to(v, (n,))[:, None] for v in e1]
    e2 = [np.broadcast_to(v, (n,))[:, None] for v in e2]

    def f(phi):
        px, py = boundary(*e1, phi)
        return form(px, py, *e2)

    inside = form(e2[0][:, 0], e2[1][:, 0], *(v[:, 0] for v in e1)) < 1.0
    out = _refined_min(f, n) - 1.0
    return np.where(inside, -1.0, out)  # e2's centre in e1: overlap


def separation(e1, e2):
    """Symmetric contact measure of two ellipses: min of both one-sided min_form."""
    return np.minimum(min_form(e1, e2), min_form(e2, e1))


def farthest(e, ox=0.0, oy=0.0):
    """Largest distance from (ox, oy) to the boundary of ellipse(s) e."""
    e = [np.atleast_1d(np.asarray(v, dtype=float)) for v in e]
    n = max(v.size for v in e)
    e = [np.broadcast_to(v, (n,))[:, None] for v in e]

    def f(phi):
        px, py = boundary(*e, phi)
        return -np.hypot(px - ox, py - oy)

    return -_refined_min(f, n)


def extent(e):
    """Half-extents along x and y of ellipse(s) e (dense samples, refined)."""
    e = [np.atleast_1d(np.asarray(v, dtype=float)) for v in e]
    n = max(v.size for v in e)
    e = [np.broadcast_to(v, (n,))[:, None] for v in e]

    def fx(phi):
        return -(boundary(*e, phi)[0] - e[0])

    def fy(phi):
        return -(boundary(*e, phi)[1] - e[1])

    return -_refined_min(fx, n), -_refined_min(fy, n)


def domain_gap(e, hx, hy, disc):
    """How far inside the domain ellipse(s) e stay (0: touching the edge)."""
    if disc:
        return hx - farthest(e)
    ex, ey = extent(e)
    x, y = np.asarray(e[0], dtype=float), np.asarray(e[1], dtype=float)
    return np.minimum(hx - np.abs(x) - ex, hy - np.abs(y) - ey)


def multiply_covered(plane, spacing, tol=1e-9):
    """Grid points (spacing mm, over the bounding box of the plane) strictly inside
    two ellipses or more: the dense independent overlap check."""
    x0 = (plane.x - plane.a).min()
    x1 = (plane.x + plane.a).max()
    y0 = (plane.y - plane.a).min()
    y1 = (plane.y + plane.a).max()
    gx = np.arange(x0, x1, spacing)
    gy = np.arange(y0, y1, spacing)
    count = np.zeros((gy.size, gx.size), dtype=np.int16)
    for x, y, a, b, t in zip(plane.x, plane.y, plane.a, plane.b, plane.angle, strict=True):
        i0, i1 = np.searchsorted(gx, [x - a, x + a])
        j0, j1 = np.searchsorted(gy, [y - a, y + a])
        px, py = np.meshgrid(gx[i0:i1], gy[j0:j1])
        count[j0:j1, i0:i1] += form(px, py, x, y, a, b, t) < 1.0 - tol
    return int(np.count_nonzero(count > 1)), int(np.count_nonzero(count))


# ---------------------------------------------------------------------- slow growth
# Brute-force versions of the two growth rules, every particle against every other, on
# the kernels' contact functions (tested against the dense samples above): they check
# the packer's bookkeeping (neighbour lists, static limits, the lazy event heap, the
# cheap bounds, the grids), not the geometry again.
def _shape(a, b, t):
    from isa_data.generator._ellipse_kernels import shape_matrix

    return shape_matrix(a, b, np.cos(t), np.sin(t))


def grow_exact(fixed, new, r0, hx, hy, disc, r_max):
    """Continuous touch-and-stop of one generation of ellipses, event by event.

    ``fixed``: (x, y, a, b, angle) of earlier particles; ``new``: (x, y, k, angle) of the
    seeds. Returns the minor semi-axes reached.
    """
    from isa_data.generator import _ellipse_kernels as ek

    fx, fy, fa, fb, ft = fixed
    gx, gy, gk, gt = new
    n = len(gx)
    s = np.full(n, r0)
    growing = np.ones(n, dtype=bool)
    unit = [_shape(gk[i], 1.0, gt[i]) for i in range(n)]
    static = np.empty(n)
    for i in range(n):
        v = min(r_max / gk[i], ek.domain_limit(gx[i], gy[i], gk[i], np.cos(gt[i]),
                                               np.sin(gt[i]), hx, hy, disc))
        for j in range(len(fx)):
            v = min(v, ek.contact_fixed(fx[j] - gx[i], fy[j] - gy[i], *unit[i],
                                        *_shape(fa[j], fb[j], ft[j])))
        static[i] = v
    while growing.any():
        best, who = np.inf, -1
        for i in np.flatnonzero(growing):
            c = static[i]
            for j in range(n):
                if j == i:
                    continue
                rx, ry = gx[j] - gx[i], gy[j] - gy[i]
                if growing[j]:
                    c = min(c, ek.contact_growing(rx, ry, *unit[i], *unit[j]))
                else:
                    c = min(c, ek.contact_fixed(rx, ry, *unit[i],
                                                *_shape(gk[j] * s[j], s[j], gt[j])))
            if c < best:
                best, who = c, i
        s[who] = best
        growing[who] = False
    return s


def grow_stepwise(fixed, new, r0, dr, hx, hy, disc, r_max):
    """The paper's sequential sweeps, literally: every ellipse checks every other."""
    from isa_data.generator import _ellipse_kernels as ek

    fx, fy, fa, fb, ft = fixed
    gx, gy, gk, gt = new
    n = len(gx)
    s = np.full(n, r0)
    growing = np.ones(n, dtype=bool)
    while growing.any():
        for i in range(n):
            if not growing[i]:
                continue
            nr = s[i] + dr
            ok = gk[i] * nr <= r_max and nr <= ek.domain_limit(
                gx[i], gy[i], gk[i], np.cos(gt[i]), np.sin(gt[i]), hx, hy, disc)
            me = _shape(gk[i] * nr, nr, gt[i])
            others = [(fx[j], fy[j], _shape(fa[j], fb[j], ft[j])) for j in range(len(fx))]
            others += [(gx[j], gy[j], _shape(gk[j] * s[j], s[j], gt[j]))
                       for j in range(n) if j != i]
            for ox, oy, shape in others:
                if not ok:
                    break
                ok = ek.pw_max(ox - gx[i], oy - gy[i], *me, *shape) >= 1.0
            if ok:
                s[i] = nr
            else:
                growing[i] = False
    return s
