"""Slow, independent geometry of ellipsoids with a vertical c axis, the direct 3D
ellipsoid packer is tested against.

Nothing here uses the Perram-Wertheim function or the packer's shape matrices:
contacts are read off dense samples of the surface (parameters theta, phi), refined by
zooming local grids around the best sample. An ellipsoid is (x, y, z, a, b, c, angle)
with a along the horizontal direction ``angle`` (radians), b across it, c vertical.
"""

from __future__ import annotations

import numpy as np

_N_THETA = 32
_N_PHI = 64
_ZOOM = 7  # points per side of each local grid
_ROUNDS = 45
_STARTS = 4  # best grid samples refined


def surface(e, theta, phi, pole="c"):
    """Surface points of ellipsoid(s) e at parameters (theta, phi) (broadcasting), the
    poles theta = 0, pi on the ``pole`` axis ("c", vertical, or "a")."""
    x, y, z, a, b, c, t = e
    if pole == "c":
        u = a * np.sin(theta) * np.cos(phi)
        v = b * np.sin(theta) * np.sin(phi)
        w = c * np.cos(theta)
    else:
        u = a * np.cos(theta)
        v = b * np.sin(theta) * np.cos(phi)
        w = c * np.sin(theta) * np.sin(phi)
    ct, st = np.cos(t), np.sin(t)
    return x + ct * u - st * v, y + st * u + ct * v, z + w


def form(px, py, pz, e):
    """(p - c)^T S^-1 (p - c): < 1 inside, 1 on the surface."""
    x, y, z, a, b, c, t = e
    dx, dy, dz = px - x, py - y, pz - z
    ct, st = np.cos(t), np.sin(t)
    u = ct * dx + st * dy
    v = -st * dx + ct * dy
    return (u / a) ** 2 + (v / b) ** 2 + (dz / c) ** 2


def support(e, ux, uy, uz):
    """Support (largest extent from the centre) of ellipsoid(s) e along unit vectors u:
    sqrt(a^2 p^2 + b^2 q^2 + c^2 w^2), (p, q, w) = u in the ellipsoid's axes."""
    _, _, _, a, b, c, t = e
    ct, st = np.cos(t), np.sin(t)
    p = ct * ux + st * uy
    q = -st * ux + ct * uy
    return np.sqrt((a * p) ** 2 + (b * q) ** 2 + (c * uz) ** 2)


def _as_columns(e, n):
    return [np.broadcast_to(np.atleast_1d(np.asarray(v, dtype=float)), (n,))[:, None, None]
            for v in e]


def _refined_min(f, n):
    """min over (theta, phi) of f(theta, phi) -> (n, ...) arrays, per row: the best
    _STARTS samples of a dense grid, each refined by zooming local grids."""
    th = np.linspace(0.0, np.pi, _N_THETA)[None, :, None]
    ph = np.linspace(0.0, 2.0 * np.pi, _N_PHI, endpoint=False)[None, None, :]
    th = np.broadcast_to(th, (n, _N_THETA, _N_PHI)).reshape(n, -1)
    ph = np.broadcast_to(ph, (n, _N_THETA, _N_PHI)).reshape(n, -1)
    vals = f(th[:, :, None], ph[:, :, None])[:, :, 0]
    k = np.argsort(vals, axis=1)[:, :_STARTS]
    rows = np.arange(n)[:, None]
    best = vals[rows, k]
    t0 = th[rows, k]
    p0 = ph[rows, k]
    # Pattern search: a local grid of half-width one step around each point; the step
    # is kept while the point moves (it can follow a long valley) and halved when not.
    dt = np.full(best.shape, np.pi / (_N_THETA - 1))
    dp = np.full(best.shape, 2.0 * np.pi / _N_PHI)
    grid = np.linspace(-1.0, 1.0, _ZOOM)
    for _ in range(_ROUNDS):
        tt = t0[:, :, None, None] + dt[:, :, None, None] * grid[None, None, :, None]
        pp = p0[:, :, None, None] + dp[:, :, None, None] * grid[None, None, None, :]
        tt, pp = np.broadcast_arrays(tt, pp)
        tt = tt.reshape(n, _STARTS, -1)
        pp = pp.reshape(n, _STARTS, -1)
        v = f(tt.reshape(n, -1, 1), pp.reshape(n, -1, 1)).reshape(n, _STARTS, -1)
        j = np.argmin(v, axis=2)
        vj = np.take_along_axis(v, j[:, :, None], axis=2)[:, :, 0]
        better = vj < best
        best = np.where(better, vj, best)
        t0 = np.where(better, np.take_along_axis(tt, j[:, :, None], axis=2)[:, :, 0], t0)
        p0 = np.where(better, np.take_along_axis(pp, j[:, :, None], axis=2)[:, :, 0], p0)
        dt = np.where(better, dt, 0.5 * dt)
        dp = np.where(better, dp, 0.5 * dp)
    return best.min(axis=1)


def min_form(e1, e2):
    """min over the surface of e1 of the form of e2, minus 1, per pair: 0 touching,
    > 0 apart, < 0 overlapping (-1 if e2's centre lies in e1)."""
    n = max(np.atleast_1d(np.asarray(v)).size for v in (*e1, *e2))
    c1 = _as_columns(e1, n)
    c2 = _as_columns(e2, n)

    # Near a pole of the parameters the zooming search crawls (phi moves nothing there):
    # search with the poles on the c axis and again on the a axis, and keep the lower.
    best = np.minimum(*(_refined_min(lambda th, ph, pole=pole: form(*surface(c1, th, ph, pole),
                                                                     c2), n)
                        for pole in ("c", "a")))
    inside = form(*(v[:, 0, 0] for v in c2[:3]), [v[:, 0, 0] for v in c1]) < 1.0
    return np.where(inside, -1.0, best - 1.0)


def separation(e1, e2):
    """Symmetric contact measure of two ellipsoids: min of both one-sided min_form."""
    return np.minimum(min_form(e1, e2), min_form(e2, e1))


def wall_gap(e, hx, hy, h, disc):
    """How far inside the volume ellipsoid(s) e stay (0: touching a wall), from the
    extreme surface points found by the dense samples."""
    n = max(np.atleast_1d(np.asarray(v)).size for v in e)
    c = _as_columns(e, n)

    def largest(g):
        return -_refined_min(lambda th, ph: -g(*surface(c, th, ph)), n)

    top = largest(lambda x, y, z: z)
    bottom = -largest(lambda x, y, z: -z)
    gap = np.minimum(bottom, h - top)
    if disc:
        return np.minimum(gap, hx - largest(lambda x, y, z: np.hypot(x, y)))
    for i, half in ((0, hx), (1, hy)):
        far = largest(lambda x, y, z, i=i: np.abs((x, y)[i]))
        gap = np.minimum(gap, half - far)
    return gap


def multiply_covered(parts, spacing, tol=1e-9):
    """Points of a grid (spacing mm, over the particles' bounding box) strictly inside
    two particles or more, and points inside one at least: the dense overlap check."""
    lo = np.array([(parts.x - parts.a).min(), (parts.y - parts.a).min(),
                   (parts.z - parts.c).min()])
    hi = np.array([(parts.x + parts.a).max(), (parts.y + parts.a).max(),
                   (parts.z + parts.c).max()])
    axes = [np.arange(lo[i], hi[i], spacing) for i in range(3)]
    count = np.zeros(tuple(ax.size for ax in axes), dtype=np.int16)
    for x, y, z, a, b, c, t in zip(parts.x, parts.y, parts.z, parts.a, parts.b, parts.c,
                                   parts.angle, strict=True):
        sl = []
        for ax, centre, reach in zip(axes, (x, y, z), (a, a, c), strict=True):
            i0, i1 = np.searchsorted(ax, [centre - reach, centre + reach])
            sl.append(slice(i0, i1))
        gx, gy, gz = np.meshgrid(axes[0][sl[0]], axes[1][sl[1]], axes[2][sl[2]], indexing="ij")
        count[tuple(sl)] += form(gx, gy, gz, (x, y, z, a, b, c, t)) < 1.0 - tol
    return int(np.count_nonzero(count > 1)), int(np.count_nonzero(count))
