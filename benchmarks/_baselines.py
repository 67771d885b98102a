"""Plain NumPy versions of the generation steps: what a user would write by hand.

They follow the author's published algorithm literally (every particle checks every
other particle in every sweep, vectorised over the others as in the author's R code),
and serve only as the "best alternative" the benchmarks compare against.
"""

from __future__ import annotations

import time

import numpy as np


def pack_plane_numpy(width, length, n_first, schedule, r0, dr, target, rng, budget_s=None):
    """Author's touch-and-stop in a width x length rectangle, NumPy-vectorised.

    Returns (radii, finished); stops early when ``budget_s`` seconds are spent.
    """
    t0 = time.perf_counter()
    area = width * length
    x = rng.uniform(r0, width - r0, n_first)
    y = rng.uniform(r0, length - r0, n_first)
    r = np.full(n_first, r0)
    lo = 0
    while True:
        # Grow generation [lo, n) in sweeps until nothing grows.
        grew = True
        while grew:
            grew = False
            for k in range(lo, x.size):
                nr = r[k] + dr
                d = np.sqrt((x - x[k]) ** 2 + (y - y[k]) ** 2)
                hits = np.count_nonzero(d < nr + r)
                inside = nr < x[k] < width - nr and nr < y[k] < length - nr
                if hits == 1 and inside:
                    r[k] = nr
                    grew = True
            pvr = 1 - np.pi * np.sum(r * r) / area
            if pvr <= target:
                return r, True
            if budget_s is not None and time.perf_counter() - t0 > budget_s:
                return r, False
        want = next(n for bound, n in schedule if pvr > bound)
        lo = x.size
        placed = 0
        while placed < want:
            cx = rng.uniform(r0, width - r0)
            cy = rng.uniform(r0, length - r0)
            d = np.sqrt((x - cx) ** 2 + (y - cy) ** 2)
            if np.all(d >= r0 + dr + r) and r0 + dr < cx < width - r0 - dr \
                    and r0 + dr < cy < length - r0 - dr:
                x = np.append(x, cx)
                y = np.append(y, cy)
                r = np.append(r, r0)
                placed += 1


def sample_spheres_numpy(z, y, x, centres, radii):
    """Union of spheres on a grid, one NumPy bounding-box update per sphere."""
    out = np.zeros((z.size, y.size, x.size), dtype=bool)
    dz, dy, dx = z[1] - z[0], y[1] - y[0], x[1] - x[0]
    for (cx, cy, cz), rad in zip(centres, radii, strict=True):
        k0, k1 = np.searchsorted(z, [cz - rad, cz + rad + dz / 2])
        j0, j1 = np.searchsorted(y, [cy - rad, cy + rad + dy / 2])
        i0, i1 = np.searchsorted(x, [cx - rad, cx + rad + dx / 2])
        if k0 >= k1 or j0 >= j1 or i0 >= i1:
            continue
        zz = (z[k0:k1] - cz)[:, None, None] ** 2
        yy = (y[j0:j1] - cy)[None, :, None] ** 2
        xx = (x[i0:i1] - cx)[None, None, :] ** 2
        out[k0:k1, j0:j1, i0:i1] |= zz + yy + xx <= rad * rad
    return out
