"""Slow, obvious references for the analysis kernels: plain loops and numpy shifts."""

from __future__ import annotations

import itertools

import numpy as np


def shifted(a: np.ndarray, d: tuple[int, int, int]) -> np.ndarray:
    """b[p] = a[p + d], False where p + d is outside the field."""
    out = np.zeros_like(a)
    src = tuple(slice(max(k, 0), a.shape[i] + min(k, 0)) for i, k in enumerate(d))
    dst = tuple(slice(max(-k, 0), a.shape[i] + min(-k, 0)) for i, k in enumerate(d))
    out[dst] = a[src]
    return out


def offsets(connectivity: int) -> list[tuple[int, int, int]]:
    limit = {6: 1, 18: 2, 26: 3}[connectivity]
    return [
        d
        for d in itertools.product((-1, 0, 1), repeat=3)
        if 0 < sum(map(abs, d)) <= limit
    ]


def forward() -> list[tuple[int, int, int]]:
    return [d for d in itertools.product((-1, 0, 1), repeat=3) if d > (0, 0, 0)]


def cn_counts(void: np.ndarray, mask: np.ndarray, connectivity: int = 26) -> np.ndarray:
    v = void & mask
    cn = np.zeros(v.shape, int)
    for d in offsets(connectivity):
        cn += shifted(v, d)
    return np.bincount(cn[v], minlength=27)


def far() -> list[tuple[int, int, int]]:
    import math

    return [
        d
        for d in itertools.product(range(-2, 3), repeat=3)
        if d > (0, 0, 0) and max(map(abs, d)) == 2 and math.gcd(*map(abs, d)) == 1
    ]


def pair_counts(void, mask, directions=None) -> tuple[np.ndarray, np.ndarray]:
    """(void-void pairs, void-matter pairs inside the mask) along each direction."""
    v = void & mask
    pairs, diffs = [], []
    for d in directions or forward():
        vq, mq = shifted(v, d), shifted(mask, d)
        both = mask & mq
        pairs.append(int((v & vq & both).sum()))
        diffs.append(int(((v ^ vq) & both).sum()))
    return np.array(pairs), np.array(diffs)


def labels_bruteforce(void: np.ndarray) -> np.ndarray:
    """6-connected labels by breadth-first flood fill."""
    lab = np.zeros(void.shape, int)
    n = 0
    for start in zip(*np.nonzero(void), strict=True):
        if lab[start]:
            continue
        n += 1
        lab[start] = n
        stack = [start]
        while stack:
            p = stack.pop()
            for d in offsets(6):
                q = tuple(p[i] + d[i] for i in range(3))
                if all(0 <= q[i] < void.shape[i] for i in range(3)) and void[q] and not lab[q]:
                    lab[q] = n
                    stack.append(q)
    return lab


def matter_distance_bruteforce(void, mask, spacing):
    """Distance of every matter point to every void point, minimum (O(n^2))."""
    sp = np.asarray(spacing)
    vp = np.argwhere(void & mask) * sp
    mp = np.argwhere(mask & ~void) * sp
    d = np.sqrt(((mp[:, None, :] - vp[None, :, :]) ** 2).sum(axis=2)).min(axis=1)
    return d


def ball(radius_mm, spacing, centre_shift=(0.31, 0.17, 0.23), margin=3):
    """A ball of radius_mm sampled at point centres on a grid of the given spacing."""
    axes = []
    for s, sh in zip(spacing, centre_shift, strict=True):
        n = int(np.ceil(2 * radius_mm / s)) + 2 * margin
        axes.append((np.arange(n) - (n - 1) / 2 + sh) * s)
    z, y, x = np.meshgrid(*axes, indexing="ij", sparse=True)
    return z**2 + y**2 + x**2 <= radius_mm**2


def cylinder(radius_mm, height_mm, spacing, centre_shift=(0.31, 0.17, 0.23), margin=3):
    """A closed cylinder (axis z) sampled at point centres."""
    dz, dy, dx = spacing
    nz = int(np.ceil(height_mm / dz)) + 2 * margin
    ny = int(np.ceil(2 * radius_mm / dy)) + 2 * margin
    nx = int(np.ceil(2 * radius_mm / dx)) + 2 * margin
    z = (np.arange(nz) - (nz - 1) / 2 + centre_shift[0]) * dz
    y = (np.arange(ny) - (ny - 1) / 2 + centre_shift[1]) * dy
    x = (np.arange(nx) - (nx - 1) / 2 + centre_shift[2]) * dx
    inside = (np.abs(z)[:, None, None] <= height_mm / 2) & (
        (y[None, :, None] ** 2 + x[None, None, :] ** 2) <= radius_mm**2
    )
    return inside
