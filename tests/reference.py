"""Slow, obvious reference implementations the fast kernels are tested against."""

from __future__ import annotations

import numpy as np


def boundary_gap(x: float, y: float, hx: float, hy: float, disc: bool) -> float:
    if disc:
        return hx - np.sqrt(x * x + y * y)
    return min(hx - abs(x), hy - abs(y))


def dist(ax: float, ay: float, bx: float, by: float) -> float:
    dx = bx - ax
    dy = by - ay
    return float(np.sqrt(dx * dx + dy * dy))


def grow_exact(fx, fy, fr, gx, gy, r0, hx, hy, disc, r_max):
    """Continuous touch-and-stop of one generation, brute force, event by event.

    At every step the growing particle with the smallest contact radius (edge, r_max,
    an earlier particle, a growing mate at d/2, a stopped mate at d - r) stops there.
    """
    n = len(gx)
    r = np.full(n, r0)
    growing = np.ones(n, dtype=bool)
    static = np.empty(n)
    for i in range(n):
        v = min(r_max, boundary_gap(gx[i], gy[i], hx, hy, disc))
        for j in range(len(fx)):
            v = min(v, dist(gx[i], gy[i], fx[j], fy[j]) - fr[j])
        static[i] = v
    while growing.any():
        best, who = np.inf, -1
        for i in np.flatnonzero(growing):
            c = static[i]
            for j in range(n):
                if j == i:
                    continue
                d = dist(gx[i], gy[i], gx[j], gy[j])
                c = min(c, d / 2 if growing[j] else d - r[j])
            if c < best:
                best, who = c, i
        r[who] = best
        growing[who] = False
    return r


def grow_stepwise(fx, fy, fr, gx, gy, r0, dr, hx, hy, disc, r_max):
    """The author's sequential sweeps, literally: every particle checks every other."""
    n = len(gx)
    r = np.full(n, r0)
    growing = np.ones(n, dtype=bool)
    while growing.any():
        for i in range(n):
            if not growing[i]:
                continue
            nr = r[i] + dr
            ok = nr <= r_max and nr <= boundary_gap(gx[i], gy[i], hx, hy, disc)
            for j in range(len(fx)):
                ok = ok and nr <= dist(gx[i], gy[i], fx[j], fy[j]) - fr[j]
            for j in range(n):
                if j != i:
                    ok = ok and nr + r[j] <= dist(gx[i], gy[i], gx[j], gy[j])
            if ok:
                r[i] = nr
            else:
                growing[i] = False
    return r


def sample_spheres(z, y, x, centres, radii):
    """Matter indicator by testing every grid point against every sphere."""
    zz, yy, xx = np.meshgrid(z, y, x, indexing="ij")
    out = np.zeros(zz.shape, dtype=bool)
    for (cx, cy, cz), r in zip(centres, radii, strict=True):
        dx = xx - cx
        dy = yy - cy
        dz = zz - cz
        out |= dx * dx + dy * dy + dz * dz <= r * r
    return out


def sample_ellipsoids(z, y, x, parts):
    """Matter indicator by testing every grid point against every ellipsoid of a table,
    with the test of isa_data's kernel written out in numpy (same operations, same order)."""
    zz, yy, xx = np.meshgrid(z, y, x, indexing="ij")
    out = np.zeros(zz.shape, dtype=bool)
    ct, st = np.cos(parts.angle), np.sin(parts.angle)
    for p in range(len(parts)):
        ia, ib, ic = 1.0 / parts.a[p], 1.0 / parts.b[p], 1.0 / parts.c[p]
        dx = xx - parts.x[p]
        dy = yy - parts.y[p]
        dz = zz - parts.z[p]
        u = dx * ct[p] + dy * st[p]
        v = dy * ct[p] - dx * st[p]
        out |= (u * ia) * (u * ia) + (v * ib) * (v * ib) + (dz * ic) * (dz * ic) <= 1.0
    return out


def ellipsoid_form(z, y, x, parts):
    """The quadratic form d^T M d of every grid point for every ellipsoid, with
    M = R diag(1/a^2, 1/b^2) R^T + e_z e_z^T / c^2: an independent formulation (matrix
    product, no reciprocals); shape (n, len(z), len(y), len(x))."""
    zz, yy, xx = np.meshgrid(z, y, x, indexing="ij")
    pts = np.stack([xx, yy, zz], axis=-1)
    out = []
    for p in range(len(parts)):
        t = parts.angle[p]
        rot = np.array([[np.cos(t), -np.sin(t), 0.0], [np.sin(t), np.cos(t), 0.0], [0, 0, 1]])
        m = rot @ np.diag([parts.a[p] ** -2, parts.b[p] ** -2, parts.c[p] ** -2]) @ rot.T
        d = pts - np.array([parts.x[p], parts.y[p], parts.z[p]])
        out.append(np.einsum("...i,ij,...j->...", d, m, d))
    return np.array(out)
