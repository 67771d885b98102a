"""numba kernels that sample a union of spheres or ellipsoids on a regular grid (private).

See :mod:`isa_data.generator.sampling`. Each kernel fills z slices [k_lo, k_hi) of a boolean
field, so that threads can work on disjoint slabs of one array without locks.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit


@njit(nogil=True, cache=True)
def rasterize_slab(out, k_lo, k_hi, zs, ys, xs, pz, py, px, pr, rmax):
    """Set out[k, j, i] = True where (xs[i], ys[j], zs[k]) lies in a sphere (closed ball).

    Spheres must be sorted by centre height ``pz``. Index bounds come from the
    circle each sphere cuts in a slice, widened by one point, and every candidate
    point is then decided by the exact test dx^2 + dy^2 + dz^2 <= r^2.
    """
    ny = ys.shape[0]
    nx = xs.shape[0]
    y0 = ys[0]
    x0 = xs[0]
    hy = (ys[-1] - ys[0]) / (ny - 1) if ny > 1 else 1.0
    hx = (xs[-1] - xs[0]) / (nx - 1) if nx > 1 else 1.0
    for k in range(k_lo, k_hi):
        z = zs[k]
        # Widened by a few ulps: z - pz rounds, and the exact test below decides.
        pad = rmax + 8.0 * np.finfo(np.float64).eps * (abs(z) + rmax)
        a = np.searchsorted(pz, z - pad, side="left")
        b = np.searchsorted(pz, z + pad, side="right")
        for p in range(a, b):
            dz = z - pz[p]
            r2 = pr[p] * pr[p]
            rc2 = r2 - dz * dz
            if rc2 < 0.0:
                continue
            rc = math.sqrt(rc2)
            j0 = max(int(math.floor((py[p] - rc - y0) / hy)) - 1, 0)
            j1 = min(int(math.ceil((py[p] + rc - y0) / hy)) + 1, ny - 1)
            for j in range(j0, j1 + 1):
                dy = ys[j] - py[p]
                # Not "skip if negative": r^2 - dz^2 - dy^2 can round below zero while
                # the exact test, summed in another order, still passes.
                rx = math.sqrt(max(rc2 - dy * dy, 0.0))
                i0 = max(int(math.floor((px[p] - rx - x0) / hx)) - 1, 0)
                i1 = min(int(math.ceil((px[p] + rx - x0) / hx)) + 1, nx - 1)
                for i in range(i0, i1 + 1):
                    dx = xs[i] - px[p]
                    if dx * dx + dy * dy + dz * dz <= r2:
                        out[k, j, i] = True


@njit(nogil=True, cache=True)
def rasterize_ellipsoid_slab(out, k_lo, k_hi, zs, ys, xs, pz, py, px, ia, ib, ic, ct, st,
                             qa, qb, qc, ey2, cmax):
    """Set out[k, j, i] = True where the point lies in an ellipsoid (closed: the surface
    counts as matter).

    Ellipsoid p has centre (px, py, pz), inverse semi-axes ia = 1/a, ib = 1/b (in the
    plane, ``a`` along the direction (ct, st) = (cos angle, sin angle)) and ic = 1/c
    (vertical). A point at offset (dx, dy, dz) is inside when, with
    u = dx ct + dy st and v = dy ct - dx st,

        (u ia)^2 + (v ib)^2 + (dz ic)^2 <= 1.

    Ellipsoids must be sorted by ``pz``; ``cmax`` is the largest c. The index bounds
    come from the ellipse each ellipsoid cuts in a slice: the quadratic form
    qa dx^2 + 2 qb dx dy + qc dy^2 <= s2 of that ellipse and its half-height
    sqrt(s2 ey2) along y, widened by one point; the exact test above then decides
    every candidate point.
    """
    ny = ys.shape[0]
    nx = xs.shape[0]
    y0 = ys[0]
    x0 = xs[0]
    hy = (ys[-1] - ys[0]) / (ny - 1) if ny > 1 else 1.0
    hx = (xs[-1] - xs[0]) / (nx - 1) if nx > 1 else 1.0
    for k in range(k_lo, k_hi):
        z = zs[k]
        pad = cmax + 8.0 * np.finfo(np.float64).eps * (abs(z) + cmax)
        lo = np.searchsorted(pz, z - pad, side="left")
        hi = np.searchsorted(pz, z + pad, side="right")
        for p in range(lo, hi):
            dz = z - pz[p]
            tz = (dz * ic[p]) * (dz * ic[p])
            s2 = 1.0 - tz
            if s2 < 0.0:  # exact: 1 - t < 0 only when t > 1, and then the test fails
                continue
            ey = math.sqrt(s2 * ey2[p])
            j0 = max(int(math.floor((py[p] - ey - y0) / hy)) - 1, 0)
            j1 = min(int(math.ceil((py[p] + ey - y0) / hy)) + 1, ny - 1)
            for j in range(j0, j1 + 1):
                dy = ys[j] - py[p]
                # Roots in dx of qa dx^2 + 2 qb dy dx + qc dy^2 - s2 = 0; a negative
                # discriminant (a row just outside, or rounding) still tests the points
                # about the centre: the exact test decides.
                disc = (qb[p] * dy) ** 2 - qa[p] * (qc[p] * dy * dy - s2)
                w = math.sqrt(max(disc, 0.0)) / qa[p]
                xc = px[p] - qb[p] * dy / qa[p]
                i0 = max(int(math.floor((xc - w - x0) / hx)) - 1, 0)
                i1 = min(int(math.ceil((xc + w - x0) / hx)) + 1, nx - 1)
                for i in range(i0, i1 + 1):
                    dx = xs[i] - px[p]
                    u = dx * ct[p] + dy * st[p]
                    v = dy * ct[p] - dx * st[p]
                    if (u * ia[p]) * (u * ia[p]) + (v * ib[p]) * (v * ib[p]) + tz <= 1.0:
                        out[k, j, i] = True
