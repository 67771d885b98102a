"""A slow, obvious NumPy reference of the direct 3D touch-and-stop packing.

It follows the model of :mod:`isa_data.generator.direct3d` rule by rule, with no index,
no neighbour lists and no caps: every candidate is tested against every sphere, every
event of the exact growth is found by checking every pair afresh, every step of the
stepwise growth checks every other sphere. It takes the candidates one at a time from
the same stream, in order (the packer's batches decide its speed only), and writes
every float expression the way the kernels do, so that the two give identical radii.
"""

from __future__ import annotations

import math

import numpy as np

from isa_data import ISAParams
from isa_data.generator.direct3d import (
    first_seeds_3d,
    seed_schedule_3d,
    target_void_ratio,
    volume,
)

SPHERE = 4.0 * math.pi / 3.0


def wall_gap(p: np.ndarray, hx: float, hy: float, h: float, disc: bool) -> float:
    px, py, pz = p
    g = hx - math.sqrt(px * px + py * py) if disc else min(hx - abs(px), hy - abs(py))
    return min(g, pz, h - pz)


def dist(c: np.ndarray, p: np.ndarray) -> np.ndarray:
    """Distances from p to the rows of c, as the kernels compute them."""
    dx = c[:, 0] - p[0]
    dy = c[:, 1] - p[1]
    dz = c[:, 2] - p[2]
    return np.sqrt(dx * dx + dy * dy + dz * dz)


def _static(c, r, lo, hi, params, hx, hy, h, disc):
    out = np.empty(hi - lo)
    for a in range(lo, hi):
        v = min(params.r_max, wall_gap(c[a], hx, hy, h, disc))
        if lo > 0:
            v = min(v, float(np.min(dist(c[:lo], c[a]) - r[:lo])))
        out[a - lo] = v
    return out


def _grow_exact(c, r, lo, hi, static, vol, vol_stop):
    n_g = hi - lo
    growing = np.ones(n_g, dtype=bool)
    r0 = r[lo]
    fixed = vol - n_g * SPHERE * r0 * r0 * r0
    n_grow = n_g
    r_now = r0
    d = np.array([dist(c[lo:hi], c[lo + a]) for a in range(n_g)])
    while n_grow > 0:
        best, who = np.inf, -1
        for a in np.flatnonzero(growing):
            v = static[a]
            for b in range(n_g):
                if b != a:
                    v = min(v, 0.5 * d[a, b] if growing[b] else d[a, b] - r[lo + b])
            v = max(v, r_now)
            if v < best:
                best, who = v, a
        if fixed + n_grow * SPHERE * best * best * best >= vol_stop:
            r_star = (max(vol_stop - fixed, 0.0) / (n_grow * SPHERE)) ** (1.0 / 3.0)
            r_star = max(r_star, r_now)
            r[lo:hi][growing] = r_star
            return fixed + n_grow * SPHERE * r_star * r_star * r_star, True
        r_now = best
        r[lo + who] = best
        growing[who] = False
        n_grow -= 1
        fixed += SPHERE * best * best * best
    return fixed, False


def _grow_stepwise(c, r, lo, hi, static, dr, vol, vol_stop):
    n_g = hi - lo
    growing = np.ones(n_g, dtype=bool)
    d = np.array([dist(c[lo:hi], c[lo + a]) for a in range(n_g)])
    while growing.any():
        for a in range(n_g):
            if not growing[a]:
                continue
            nr = r[lo + a] + dr
            ok = nr <= static[a]
            for b in range(n_g):
                if ok and b != a and nr + r[lo + b] > d[a, b]:
                    ok = False
            if ok:
                vol += SPHERE * (nr * nr * nr - r[lo + a] * r[lo + a] * r[lo + a])
                r[lo + a] = nr
            else:
                growing[a] = False
        if vol >= vol_stop:
            return vol, True
    return vol, False


def pack_direct3d(params: ISAParams, seed: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Centres (n, 3), radii and generations of the packing of ``params`` and ``seed``."""
    rng = np.random.default_rng(np.random.SeedSequence(seed))
    sx, sy = params.extent
    hx, hy, h = sx / 2.0, sy / 2.0, params.height
    disc = params.domain == "disc"
    target = target_void_ratio(params)
    first = first_seeds_3d(params)
    schedule = seed_schedule_3d(params)
    vol_domain = volume(params)
    vol_stop = (1.0 - target) * vol_domain
    seed_vol = 4.0 / 3.0 * math.pi * params.r0**3
    margin = params.r0 + params.dr
    c = np.empty((0, 3))
    r = np.empty(0)
    gen: list[int] = []
    vol = 0.0
    n_gen = 0
    while True:
        vr = 1.0 - vol / vol_domain
        if vr <= target:
            break
        if n_gen == 0:
            want = first
        else:
            want = next((n for bound, n in schedule if vr > bound), schedule[-1][1])
        want = min(want, math.floor((vol_stop - vol) / seed_vol))
        if want <= 0:
            break
        start = r.size
        tries = 0
        while r.size - start < want and tries < 2000 * want:
            u = rng.random(3)  # the stream's rows one at a time: rng.random((k, 3))'s rows
            tries += 1
            p = np.array([-hx + 2.0 * hx * u[0], -hy + 2.0 * hy * u[1], h * u[2]])
            if wall_gap(p, hx, hy, h, disc) < margin:
                continue
            if r.size and np.any(dist(c, p) - r < margin):
                continue
            c = np.vstack([c, p])
            r = np.append(r, params.r0)
        if r.size == start:
            break
        gen += [n_gen] * (r.size - start)
        n_gen += 1
        vol += (r.size - start) * seed_vol
        static = _static(c, r, start, r.size, params, hx, hy, h, disc)
        if params.growth == "exact":
            vol, reached = _grow_exact(c, r, start, r.size, static, vol, vol_stop)
        else:
            vol, reached = _grow_stepwise(c, r, start, r.size, static, params.dr, vol,
                                          vol_stop)
        if reached:
            break
    return c, r, np.array(gen, dtype=np.int32)
