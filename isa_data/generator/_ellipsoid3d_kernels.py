"""numba kernels of the direct 3D touch-and-stop packing of ellipsoids (private; see
:mod:`isa_data.generator.ellipsoids3d`).

The 3D counterpart of :mod:`._ellipse_kernels`. Particles live in flat arrays: centre
X, Y, Z; *scale* S (the smallest semi-axis); unit-scale semi-axes K (>= 1) along the
horizontal direction (CO, SI, 0), 1 along (-SI, CO, 0) and KC along z; A = K S, the
largest semi-axis, is the bounding radius the level index of
:mod:`._direct3d_kernels` files them by (query rows P = (x, y, z, A)). A particle
growing at scale s has the shape matrix s^2 M, M its unit shape (a point x is inside
iff (x - c)^T (s^2 M)^-1 (x - c) <= 1).

Shapes are passed to the geometry as symmetric 3x3 matrices in general form, the
tuple (m11, m12, m13, m22, m23, m33), and solved with a Cholesky factorisation, so a
tilted c axis needs only another :func:`unit_shape`. The cylinder wall alone uses the
vertical c axis: the horizontal shadow of such an ellipsoid is its mid-plane ellipse,
whose disc-edge limit is :func:`._ellipse_kernels._disc_limit`.

Geometry, exact up to round-off and erring on the side of no overlap:

- Contact of two ellipsoids: the Perram-Wertheim function
  F(l) = l (1 - l) r^T [(1 - l) P + l Q]^-1 r, concave in l on [0, 1]; max F > 1
  disjoint, = 1 touching, < 1 overlapping. Its maximum is found by a safeguarded
  Newton iteration on F' = (1 - 2 l) r.x - l (1 - l) x^T (Q - P) x, x = C^-1 r (any
  l gives a lower bound of max F: the answer can only err towards "overlap").
- Two particles growing together (s^2 M and s^2 N): F scales as 1 / s^2, so they touch
  at s* = sqrt(max F at unit scale), as in 2D.
- A growing particle against a stopped one (shape Q): in 3D F(l, t = s^2) = 1 is a
  cubic in t, not the 2D quadratic. Instead, psi(s) = (max_l F(l; s^2 M, Q))^(-1/2),
  the factor by which both would have to be scaled about their centres to touch, rises
  with s and is 1 at contact; it is exactly linear in s for spheres. Newton on
  psi(s) = 1 (dF/dt at the maximising l by the envelope theorem,
  -l (1 - l)^2 x^T M x), kept in the bracket given by the supports and the radial
  extents along the line of centres; the answer is the largest scale verified
  disjoint (max F >= 1).
- Walls: a box face bounds the support of the ellipsoid along its normal e,
  s sqrt(e^T M e); the top and bottom likewise with e = z; the cylinder side bounds the
  horizontal shadow (see above).

Two spheres (K = KC = 1) take the sphere packer's closed forms (d / 2, d - r, the
gap d - r against a margin), written as :mod:`._direct3d_kernels` writes them, so
that an aspect ratio of 1 repeats the sphere packing.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from ._direct3d_kernels import (
    _axis_gap,
    _cell_of,
    _grid_min_gap,
    _index_insert,
    _level_for,
    _margin_box,
)
from ._ellipse_kernels import (
    _EXACT_FIXED,
    _EXACT_GROWING,
    _LB_FIXED,
    _LB_GROWING,
    _disc_limit,
    _earliest,
    _grow_int,
    sort_by_bound,
)
from ._packing_kernels import _heap_pop, _heap_push

_JIT = {"nogil": True, "cache": True}

#: Iteration caps of the safeguarded Newton solvers (they converge in a few steps; the
#: caps bound pathological inputs, where bisection still halves the bracket).
_MAX_ITER = 100
#: Candidates of one static-limit query kept for sorting (more are solved at once).
_CANDIDATES = 64
_SPHERE = 4.0 * math.pi / 3.0


# ---------------------------------------------------------------------- 3x3 algebra
@njit(**_JIT)
def unit_shape(k, kc, co, si):
    """Unit-scale shape matrix of semi-axes k along (co, si, 0), 1 across, kc along z.

    Written b^2 I + (a^2 - b^2) u u^T in the plane, so that k = 1 gives exactly I.
    """
    d = k * k - 1.0
    return (1.0 + d * co * co, d * co * si, 0.0, 1.0 + d * si * si, 0.0, kc * kc)


@njit(**_JIT)
def _scaled(S, t):
    return (t * S[0], t * S[1], t * S[2], t * S[3], t * S[4], t * S[5])


@njit(**_JIT)
def _mix(P, Q, u):
    """(1 - u) P + u Q."""
    v = 1.0 - u
    return (v * P[0] + u * Q[0], v * P[1] + u * Q[1], v * P[2] + u * Q[2],
            v * P[3] + u * Q[3], v * P[4] + u * Q[4], v * P[5] + u * Q[5])


@njit(**_JIT)
def _quad(S, x1, x2, x3):
    """x^T S x."""
    return (S[0] * x1 * x1 + S[3] * x2 * x2 + S[5] * x3 * x3
            + 2.0 * (S[1] * x1 * x2 + S[2] * x1 * x3 + S[4] * x2 * x3))


@njit(**_JIT)
def _chol(C):
    """Cholesky factor (l11, l21, l31, l22, l32, l33) of a positive definite C."""
    l11 = math.sqrt(C[0])
    l21 = C[1] / l11
    l31 = C[2] / l11
    l22 = math.sqrt(max(C[3] - l21 * l21, 1e-300))
    l32 = (C[4] - l31 * l21) / l22
    l33 = math.sqrt(max(C[5] - l31 * l31 - l32 * l32, 1e-300))
    return l11, l21, l31, l22, l32, l33


@njit(**_JIT)
def _chol_solve(L, b1, b2, b3):
    """(x = C^-1 b, b^T C^-1 b) from the Cholesky factor L of C."""
    l11, l21, l31, l22, l32, l33 = L
    y1 = b1 / l11
    y2 = (b2 - l21 * y1) / l22
    y3 = (b3 - l31 * y1 - l32 * y2) / l33
    x3 = y3 / l33
    x2 = (y2 - l32 * x3) / l22
    x1 = (y1 - l21 * x2 - l31 * x3) / l11
    return x1, x2, x3, y1 * y1 + y2 * y2 + y3 * y3


@njit(**_JIT)
def _inv_quad(S, x1, x2, x3):
    """x^T S^-1 x."""
    return _chol_solve(_chol(S), x1, x2, x3)[3]


# ---------------------------------------------------------------------- contact
@njit(**_JIT)
def _pw_argmax(r1, r2, r3, P, Q, u):
    """(max over l of the Perram-Wertheim function of P, Q at offset r, its argmax),
    Newton on F' from ``u`` inside a bisection bracket."""
    D = (Q[0] - P[0], Q[1] - P[1], Q[2] - P[2], Q[3] - P[3], Q[4] - P[4], Q[5] - P[5])
    lo = 0.0
    hi = 1.0
    for _ in range(_MAX_ITER):
        L = _chol(_mix(P, Q, u))
        x1, x2, x3, f0 = _chol_solve(L, r1, r2, r3)
        g = _quad(D, x1, x2, x3)
        fp = (1.0 - 2.0 * u) * f0 - u * (1.0 - u) * g
        if fp > 0.0:
            lo = u
        else:
            hi = u
        y1 = D[0] * x1 + D[1] * x2 + D[2] * x3
        y2 = D[1] * x1 + D[3] * x2 + D[4] * x3
        y3 = D[2] * x1 + D[4] * x2 + D[5] * x3
        hh = _chol_solve(L, y1, y2, y3)[3]
        fpp = -2.0 * f0 - 2.0 * (1.0 - 2.0 * u) * g + 2.0 * u * (1.0 - u) * hh
        un = 0.5 * (lo + hi)
        if fpp < 0.0:
            cand = u - fp / fpp
            if abs(cand - u) <= 1e-15:  # converged (u may sit on the bracket's end)
                break
            if lo < cand < hi:
                un = cand
        if abs(un - u) <= 1e-15 or hi - lo <= 1e-15:
            u = un
            break
        u = un
    f0 = _chol_solve(_chol(_mix(P, Q, u)), r1, r2, r3)[3]
    return u * (1.0 - u) * f0, u


@njit(**_JIT)
def pw_max(r1, r2, r3, P, Q):
    """max over l in [0, 1] of the Perram-Wertheim function of shapes P, Q (tuples of
    6) with centre offset r: > 1 disjoint, 1 touching, < 1 overlapping."""
    if r1 == 0.0 and r2 == 0.0 and r3 == 0.0:
        return 0.0
    # Start at the spheres' optimum rho_P / (rho_P + rho_Q) (radial extents along r).
    rp = 1.0 / math.sqrt(_inv_quad(P, r1, r2, r3))
    rq = 1.0 / math.sqrt(_inv_quad(Q, r1, r2, r3))
    return _pw_argmax(r1, r2, r3, P, Q, rp / (rp + rq))[0]


@njit(**_JIT)
def contact_growing(r1, r2, r3, M, N):
    """Common scale at which two particles of unit shapes M, N growing together touch."""
    return math.sqrt(pw_max(r1, r2, r3, M, N))


@njit(**_JIT)
def _fixed_eval(r1, r2, r3, M, S, sig, u):
    """(max F, argmax, dF/dt) of the growing s^2 M (t = s^2) against S at scale sig."""
    P = _scaled(M, sig * sig)
    f, u = _pw_argmax(r1, r2, r3, P, S, u)
    x1, x2, x3, _ = _chol_solve(_chol(_mix(P, S, u)), r1, r2, r3)
    v = 1.0 - u
    return f, u, -u * v * v * _quad(M, x1, x2, x3)


@njit(**_JIT)
def contact_fixed(r1, r2, r3, M, S):
    """Scale at which a particle of unit shape M, growing about its centre, touches a
    fixed ellipsoid of shape S whose centre is at offset r; 0 if it is inside it.

    Newton on psi(s) = (max F)^(-1/2) = 1 in the bracket [lower, upper]: the lower
    bound from the supports along the line of centres (a separating plane across it),
    the upper from the radial extents (the boundaries meet on it). Returns the largest
    scale at which max F >= 1 was verified.
    """
    d2 = r1 * r1 + r2 * r2 + r3 * r3
    if d2 == 0.0:
        return 0.0
    sig_in = _inv_quad(S, r1, r2, r3)
    if sig_in <= 1.0:  # the centre is in the fixed ellipsoid
        return 0.0
    d = math.sqrt(d2)
    u1 = r1 / d
    u2 = r2 / d
    u3 = r3 / d
    h_m = math.sqrt(_quad(M, u1, u2, u3))
    h_s = math.sqrt(_quad(S, u1, u2, u3))
    rho_m = 1.0 / math.sqrt(_inv_quad(M, u1, u2, u3))
    rho_s = d / math.sqrt(sig_in)
    lo = max((d - h_s) / h_m, 0.0)
    hi = (d - rho_s) / rho_m
    if hi <= lo:
        return lo
    s = lo if lo > 0.0 else 0.5 * hi
    u = min(max(s * rho_m / (s * rho_m + rho_s), 1e-12), 1.0 - 1e-12)
    sn = s
    for _ in range(_MAX_ITER):
        f, u, dfdt = _fixed_eval(r1, r2, r3, M, S, s, u)
        u = min(max(u, 1e-12), 1.0 - 1e-12)
        if f >= 1.0:
            lo = max(lo, s)
        else:
            hi = min(hi, s)
        sn = 0.5 * (lo + hi)
        if f > 0.0:
            psi = 1.0 / math.sqrt(f)
            dpsi = -s * dfdt / (f * math.sqrt(f))
            if dpsi > 0.0:
                cand = s - (psi - 1.0) / dpsi
                if abs(cand - s) <= 1e-15 * s:  # converged (s may be a bracket's end)
                    sn = cand
                    break
                if lo < cand < hi:
                    sn = cand
        if abs(sn - s) <= 1e-15 * s or hi - lo <= 1e-15 * hi:
            break
        s = sn
    # Converged from the overlapping side: step back until disjointness is verified.
    step = 1e-15
    for _ in range(8):
        if sn <= lo:
            break
        t = sn * (1.0 - step)
        if t <= lo:
            break
        if _fixed_eval(r1, r2, r3, M, S, t, u)[0] >= 1.0:
            lo = t
            break
        step *= 10.0
    return lo


# ---------------------------------------------------------------------- a particle
@njit(**_JIT)
def _is_sphere(k, kc):
    return k == 1.0 and kc == 1.0


@njit(**_JIT)
def _support(M, sphere, u1, u2, u3):
    """Support of the unit shape M along the unit vector u (1 for a sphere)."""
    if sphere:
        return 1.0
    return math.sqrt(_quad(M, u1, u2, u3))


@njit(**_JIT)
def _radial(M, sphere, u1, u2, u3):
    """Distance from the centre to the unit shape's boundary along u (1 for a sphere)."""
    if sphere:
        return 1.0
    return 1.0 / math.sqrt(_inv_quad(M, u1, u2, u3))


@njit(**_JIT)
def wall_limit(px, py, pz, k, kc, co, si, hx, hy, h, disc):
    """Largest scale at which a particle centred at p stays inside the volume.

    Box faces and the top and bottom bound the support along their normals
    (sqrt(m_ii) at unit scale); the cylinder side bounds the horizontal shadow, the
    mid-plane ellipse (the c axis is vertical).
    """
    M = unit_shape(k, kc, co, si)
    if disc:
        g = hx - math.sqrt(px * px + py * py)
        if g > 0.0:  # (a centre outside the cylinder has no room)
            g = _disc_limit(px, py, k, co, si, hx)
    else:
        g = min((hx - abs(px)) / math.sqrt(M[0]), (hy - abs(py)) / math.sqrt(M[3]))
    ez = math.sqrt(M[5])
    return min(g, pz / ez, (h - pz) / ez)


# ---------------------------------------------------------------------- seeding
@njit(**_JIT)
def _seed_hits(j, px, py, pz, M, sphere, scale, reach, X, Y, Z, S, A, K, KC, CO, SI):
    """True if the particle of unit shape M at ``scale`` centred at p overlaps particle
    j (touching is not overlap); ``reach`` = its largest semi-axis."""
    dx = X[j] - px
    dy = Y[j] - py
    dz = Z[j] - pz
    d2 = dx * dx + dy * dy + dz * dz
    sph_j = _is_sphere(K[j], KC[j])
    if sphere and sph_j:  # the sphere packer's test, as it writes it
        return math.sqrt(d2) - S[j] < scale
    far = A[j] + reach
    if d2 >= far * far:  # bounding spheres apart
        return False
    d = math.sqrt(d2)
    if d < S[j] + scale:  # inscribed spheres overlap
        return True
    # Cheapest first: in void, most candidates near j are apart across a plane.
    Mj = unit_shape(K[j], KC[j], CO[j], SI[j])
    u1 = dx / d
    u2 = dy / d
    u3 = dz / d
    if scale * _support(M, sphere, u1, u2, u3) + S[j] * _support(Mj, sph_j, u1, u2, u3) < d:
        return False
    Sj = _scaled(Mj, S[j] * S[j])
    if _inv_quad(Sj, dx, dy, dz) < 1.0:  # the centre is in particle j
        return True
    if scale * _radial(M, sphere, u1, u2, u3) + S[j] * _radial(Mj, sph_j, u1, u2, u3) > d:
        return True
    return pw_max(dx, dy, dz, _scaled(M, scale * scale), Sj) < 1.0


@njit(**_JIT)
def _any_hit(px, py, pz, M, sphere, scale, reach, X, Y, Z, S, A, K, KC, CO, SI, index, nxt,
             lo, hi, hx, hy):
    """Does the particle at ``scale`` overlap a particle lo <= j < hi of the index?

    A fixed reach: each level visits the box of cells within reach + its largest
    bounding radius of p (coarse levels first: most failing candidates lie in a large
    particle)."""
    heads, offsets, dims, cs, rmax = index
    for L in range(cs.size - 1, -1, -1):
        if rmax[L] <= 0.0:
            continue
        c = cs[L]
        gnx, gny, gnz = dims[L, 0], dims[L, 1], dims[L, 2]
        x0, x1, y0, y1, z0, z1 = _margin_box(px, py, pz, c, gnx, gny, gnz, reach + rmax[L],
                                             hx, hy)
        base = offsets[L]
        for cz in range(z0, z1 + 1):
            for cy in range(y0, y1 + 1):
                row = base + (cz * gny + cy) * gnx
                for cx in range(x0, x1 + 1):
                    p = heads[row + cx]
                    while p >= 0:
                        if lo <= p < hi and _seed_hits(p, px, py, pz, M, sphere, scale, reach,
                                                       X, Y, Z, S, A, K, KC, CO, SI):
                            return True
                        p = nxt[p]
    return False


@njit(**_JIT)
def _candidate_xyz(cand, c, hx, hy, h):
    return -hx + 2.0 * hx * cand[c, 0], -hy + 2.0 * hy * cand[c, 1], h * cand[c, 2]


@njit(**_JIT)
def screen_candidates(cand, ck, ckc, cco, csi, c_lo, c_hi, ok, X, Y, Z, S, A, K, KC, CO, SI, n,
                      index, nxt, margin, hx, hy, h, disc):
    """ok[c] for candidates c_lo <= c < c_hi: does the candidate's own particle at scale
    ``margin`` fit inside the volume and clear of the n particles already placed?

    Independent per candidate (threads may screen disjoint ranges); the seeds of the
    generation being placed are checked against each other by :func:`accept_seeds`.
    """
    for c in range(c_lo, c_hi):
        px, py, pz = _candidate_xyz(cand, c, hx, hy, h)
        ok[c] = False
        k = ck[c]
        kc = ckc[c]
        if wall_limit(px, py, pz, k, kc, cco[c], csi[c], hx, hy, h, disc) < margin:
            continue
        M = unit_shape(k, kc, cco[c], csi[c])
        if n > 0 and _any_hit(px, py, pz, M, _is_sphere(k, kc), margin, k * margin, X, Y, Z, S, A,
                              K, KC, CO, SI, index, nxt, 0, n, hx, hy):
            continue
        ok[c] = True


@njit(**_JIT)
def accept_seeds(cand, ck, ckc, cco, csi, ok, X, Y, Z, S, A, K, KC, CO, SI, P, n, index, nxt,
                 lev, n_want, r0, margin, hx, hy, h):
    """Accept screened candidates in order, each only if it also clears the seeds
    accepted before it in this call (scale r0), until ``n_want`` are in; each is filed
    in the index at once. The same as testing every candidate in order against
    everything (the 2D packer's rule). Returns (new particle count, candidates used)."""
    placed = 0
    used = 0
    start = n
    cs = index[3]
    for c in range(cand.shape[0]):
        if placed == n_want:
            break
        used += 1
        if not ok[c]:
            continue
        px, py, pz = _candidate_xyz(cand, c, hx, hy, h)
        k = ck[c]
        kc = ckc[c]
        if placed > 0:
            M = unit_shape(k, kc, cco[c], csi[c])
            if _any_hit(px, py, pz, M, _is_sphere(k, kc), margin, k * margin, X, Y, Z, S, A, K,
                        KC, CO, SI, index, nxt, start, n, hx, hy):
                continue
        X[n] = px
        Y[n] = py
        Z[n] = pz
        S[n] = r0
        A[n] = k * r0
        K[n] = k
        KC[n] = kc
        CO[n] = cco[c]
        SI[n] = csi[c]
        P[n, 0] = px
        P[n, 1] = py
        P[n, 2] = pz
        P[n, 3] = A[n]
        _index_insert(index, nxt, lev, n, _level_for(A[n], cs), px, py, pz, A[n], hx, hy)
        n += 1
        placed += 1
    return n, used


# ---------------------------------------------------------------------- static limits
@njit(**_JIT)
def _gather_one(j, px, py, pz, M, sphere, k, best, X, Y, Z, S, A, K, KC, CO, SI,
                cj, clb, m):
    """Keep fixed particle j as a candidate stop of the particle growing at p if its
    lower bound beats ``best``; lower ``best`` by its upper bound (or, for two spheres,
    by the exact gap). A candidate that finds the buffers full is solved at once.
    Returns (best, m)."""
    dx = X[j] - px
    dy = Y[j] - py
    dz = Z[j] - pz
    d2 = dx * dx + dy * dy + dz * dz
    sph_j = _is_sphere(K[j], KC[j])
    if sphere and sph_j:  # the sphere packer's gap, as it writes it
        g = math.sqrt(d2) - S[j]
        return min(best, g), m
    far = A[j] + k * best
    if d2 >= far * far:  # bounding spheres apart at scale best
        return best, m
    d = math.sqrt(d2)
    u1 = dx / d
    u2 = dy / d
    u3 = dz / d
    Mj = unit_shape(K[j], KC[j], CO[j], SI[j])
    lb = (d - S[j] * _support(Mj, sph_j, u1, u2, u3)) / _support(M, sphere, u1, u2, u3)
    if lb >= best:
        return best, m
    ub = (d - S[j] * _radial(Mj, sph_j, u1, u2, u3)) / _radial(M, sphere, u1, u2, u3)
    best = min(best, max(ub, 0.0))
    if m < cj.size:
        cj[m] = j
        clb[m] = lb
        return best, m + 1
    return min(best, contact_fixed(dx, dy, dz, M, _scaled(Mj, S[j] * S[j]))), m


@njit(**_JIT)
def _gather_level(px, py, pz, M, sphere, k, heads, base, cs, gnx, gny, gnz, nxt,
                  lo, rmax, best, X, Y, Z, S, A, K, KC, CO, SI, cj, clb, m, hx, hy):
    """Candidates j < lo of one level: cubic shells of cells outwards from p's cell
    until no unvisited centre (farther than k_shell * cs) can be reached before
    ``best``: its bounding sphere needs scale (k_shell cs - rmax) / k at least."""
    ix, iy, iz = _cell_of(px, py, pz, hx, hy, cs, gnx, gny, gnz)
    kk = 0
    while True:
        for cz in range(max(iz - kk, 0), min(iz + kk, gnz - 1) + 1):
            face_z = cz == iz - kk or cz == iz + kk
            gz = _axis_gap(pz, cz * cs, cs)
            for cy in range(max(iy - kk, 0), min(iy + kk, gny - 1) + 1):
                # A cell whose nearest point is k best + rmax away or farther holds no
                # particle that can stop this one before best.
                reach = k * best + rmax
                gy = _axis_gap(py, -hy + cy * cs, cs)
                gzy = gz * gz + gy * gy
                full = face_z or cy == iy - kk or cy == iy + kk
                if gzy >= reach * reach:
                    continue
                row = base + (cz * gny + cy) * gnx
                cx = max(ix - kk, 0) if full else ix - kk
                while cx <= min(ix + kk, gnx - 1):
                    gx = _axis_gap(px, -hx + cx * cs, cs)
                    reach = k * best + rmax
                    if cx >= 0 and gzy + gx * gx < reach * reach:
                        p = heads[row + cx]
                        while p >= 0:
                            if p < lo:
                                best, m = _gather_one(p, px, py, pz, M, sphere, k, best, X, Y,
                                                      Z, S, A, K, KC, CO, SI, cj, clb, m)
                            p = nxt[p]
                    cx += 1 if full or kk == 0 else 2 * kk
        if kk * cs - rmax >= k * best:
            return best, m
        if (ix - kk <= 0 and iy - kk <= 0 and iz - kk <= 0 and ix + kk >= gnx - 1
                and iy + kk >= gny - 1 and iz + kk >= gnz - 1):
            return best, m
        kk += 1


@njit(**_JIT)
def _fixed_limit(i, X, Y, Z, S, A, K, KC, CO, SI, index, nxt, lo, hx, hy, best, cj, clb):
    """Scale at which particle i, growing, first meets a fixed particle j < lo; at
    most ``best``. Candidates are gathered with cheap bounds (fine levels first: a
    seed lies in void and its nearest surface is most often a small particle close by),
    then solved exactly in the order of their lower bounds until none can beat the
    best contact found."""
    heads, offsets, dims, cs, rmax = index
    px = X[i]
    py = Y[i]
    pz = Z[i]
    k = K[i]
    sphere = _is_sphere(k, KC[i])
    M = unit_shape(k, KC[i], CO[i], SI[i])
    m = 0
    for L in range(cs.size):
        if rmax[L] <= 0.0:
            continue
        best, m = _gather_level(px, py, pz, M, sphere, k, heads, offsets[L], cs[L],
                                dims[L, 0], dims[L, 1], dims[L, 2], nxt, lo, rmax[L], best, X, Y,
                                Z, S, A, K, KC, CO, SI, cj, clb, m, hx, hy)
    sort_by_bound(cj, clb, m)
    for a in range(m):
        if clb[a] >= best:
            break
        j = cj[a]
        Mj = unit_shape(K[j], KC[j], CO[j], SI[j])
        best = min(best, contact_fixed(X[j] - px, Y[j] - py, Z[j] - pz, M,
                                       _scaled(Mj, S[j] * S[j])))
    return best


@njit(**_JIT)
def static_limits(a_lo, a_hi, s_lim, X, Y, Z, S, A, K, KC, CO, SI, P, lo, hi, index, nxt, mates,
                  mnxt, hx, hy, h, disc, r_max):
    """s_lim[a] for members a_lo <= a < a_hi of the generation [lo, hi): the largest
    scale particle lo + a may reach given r_max (on its largest semi-axis), the walls,
    every particle of earlier generations, and the distance to its nearest mate (at
    that scale its inscribed sphere would hold the mate's centre, so a mate stops it
    before). Each writes its own rows: threads may take disjoint ranges."""
    n_g = hi - lo
    Pg = P[lo:hi]
    cj = np.empty(_CANDIDATES, dtype=np.int64)
    clb = np.empty(_CANDIDATES)
    for a in range(a_lo, a_hi):
        i = lo + a
        v = min(r_max / K[i], wall_limit(X[i], Y[i], Z[i], K[i], KC[i], CO[i], SI[i], hx, hy, h,
                                         disc))
        v = _grid_min_gap(X[i], Y[i], Z[i], Pg, False, mates, mnxt, 0, n_g, a, hx, hy, 0.0, v,
                          -np.inf)
        if lo > 0:
            v = _fixed_limit(i, X, Y, Z, S, A, K, KC, CO, SI, index, nxt, lo, hx, hy, v, cj, clb)
        s_lim[a] = v


# ---------------------------------------------------------------------- mate pairs
@njit(**_JIT)
def mate_pairs(X, Y, Z, K, KC, CO, SI, lo, hi, s_lim, slack, mates, mnxt, hx, hy):
    """CSR lists of the mates of generation [lo, hi) that may ever touch: bounding
    spheres at scales s_lim + slack meet and so do their supports along the line of
    centres. Returns offsets and, per entry, the mate (absolute index), the offset
    (dx, dy, dz) and distance, the unit supports and radial extents of both along the
    line of centres, and the reverse entry (the mate's entry for the same pair)."""
    n_g = hi - lo
    heads, cs, gnx, gny, gnz = mates
    cap = 8 * n_g + 16
    pa = np.empty(cap, dtype=np.int64)
    pb = np.empty(cap, dtype=np.int64)
    npair = 0
    for a in range(n_g):
        i = lo + a
        ra_ = K[i] * (s_lim[a] + slack)
        ix, iy, iz = _cell_of(X[i], Y[i], Z[i], hx, hy, cs, gnx, gny, gnz)
        kcell = int(2.0 * ra_ / cs) + 1
        for cz in range(max(iz - kcell, 0), min(iz + kcell, gnz - 1) + 1):
            for cy in range(max(iy - kcell, 0), min(iy + kcell, gny - 1) + 1):
                for cx in range(max(ix - kcell, 0), min(ix + kcell, gnx - 1) + 1):
                    b = heads[(cz * gny + cy) * gnx + cx]
                    while b >= 0:
                        if b != a:
                            j = lo + b
                            rb_ = K[j] * (s_lim[b] + slack)
                            # The member of larger reach finds the pair, within 2 R of it.
                            if rb_ < ra_ or (rb_ == ra_ and b > a):
                                dx = X[j] - X[i]
                                dy = Y[j] - Y[i]
                                dz = Z[j] - Z[i]
                                if dx * dx + dy * dy + dz * dz < (ra_ + rb_) * (ra_ + rb_):
                                    if npair == cap:
                                        cap *= 2
                                        pa = _grow_int(pa, npair, cap)
                                        pb = _grow_int(pb, npair, cap)
                                    pa[npair] = a
                                    pb[npair] = b
                                    npair += 1
                        b = mnxt[b]
    keep = np.zeros(npair, dtype=np.bool_)
    h1s = np.empty(npair)
    h2s = np.empty(npair)
    count = np.zeros(n_g + 1, dtype=np.int64)
    for q in range(npair):
        i = lo + pa[q]
        j = lo + pb[q]
        dx = X[j] - X[i]
        dy = Y[j] - Y[i]
        dz = Z[j] - Z[i]
        d = math.sqrt(dx * dx + dy * dy + dz * dz)
        h1s[q] = _support(unit_shape(K[i], KC[i], CO[i], SI[i]), _is_sphere(K[i], KC[i]), dx / d,
                          dy / d, dz / d)
        h2s[q] = _support(unit_shape(K[j], KC[j], CO[j], SI[j]), _is_sphere(K[j], KC[j]), dx / d,
                          dy / d, dz / d)
        if d < (s_lim[pa[q]] + slack) * h1s[q] + (s_lim[pb[q]] + slack) * h2s[q]:
            keep[q] = True
            count[pa[q] + 1] += 1
            count[pb[q] + 1] += 1
    offsets = np.cumsum(count)
    m = offsets[n_g]
    fill = offsets[:n_g].copy()
    nb = np.empty(m, dtype=np.int64)
    nv = np.empty((m, 4))  # dx, dy, dz, d
    hr = np.empty((m, 4))  # support of self, of mate, radial of self, of mate
    rev = np.empty(m, dtype=np.int64)
    for q in range(npair):
        if not keep[q]:
            continue
        a = pa[q]
        b = pb[q]
        i = lo + a
        j = lo + b
        dx = X[j] - X[i]
        dy = Y[j] - Y[i]
        dz = Z[j] - Z[i]
        d = math.sqrt(dx * dx + dy * dy + dz * dz)
        r1 = _radial(unit_shape(K[i], KC[i], CO[i], SI[i]), _is_sphere(K[i], KC[i]), dx / d,
                     dy / d, dz / d)
        r2 = _radial(unit_shape(K[j], KC[j], CO[j], SI[j]), _is_sphere(K[j], KC[j]), dx / d,
                     dy / d, dz / d)
        e1 = fill[a]
        e2 = fill[b]
        fill[a] += 1
        fill[b] += 1
        nb[e1] = j
        nv[e1, 0] = dx
        nv[e1, 1] = dy
        nv[e1, 2] = dz
        nv[e1, 3] = d
        hr[e1, 0] = h1s[q]
        hr[e1, 1] = h2s[q]
        hr[e1, 2] = r1
        hr[e1, 3] = r2
        rev[e1] = e2
        nb[e2] = i
        nv[e2, 0] = -dx
        nv[e2, 1] = -dy
        nv[e2, 2] = -dz
        nv[e2, 3] = d
        hr[e2, 0] = h2s[q]
        hr[e2, 1] = h1s[q]
        hr[e2, 2] = r2
        hr[e2, 3] = r1
        rev[e2] = e1
    return offsets, nb, nv, hr, rev


# ---------------------------------------------------------------------- growth
# The kinds of a mate entry's value (a lower bound or the exact contact scale, against
# a mate still growing or one that has stopped) are the 2D ellipse packer's.


@njit(**_JIT)
def grow_exact(S, A, K, KC, CO, SI, lo, hi, s_lim, offsets, nb, nv, hr, rev, volume,
               volume_stop):
    """Grow generation [lo, hi) in the continuous limit dr -> 0.

    All growing particles share one scale s; a particle stops at its first contact
    (wall, r_max, an earlier particle: in ``s_lim``; a mate). Events are processed in
    scale order from a heap whose keys are lower bounds (the supports along the line
    of centres): when the smallest key is a bound, that pair's exact contact replaces
    it and the particle goes back in the heap; when it is exact, the particle stops.
    A stop turns its mates' entries into contacts against a fixed ellipsoid. If the
    matter volume (4/3 pi K KC s^3 each) reaches ``volume_stop`` between two events,
    the common scale is solved for exactly and everything stops. Returns (matter
    volume, reached the target).
    """
    n_g = hi - lo
    r0 = S[lo] if n_g > 0 else 0.0
    m = offsets[n_g]
    val = np.empty(m)
    kind = np.zeros(m, dtype=np.int8)
    sph = np.empty(n_g, dtype=np.bool_)
    for a in range(n_g):
        sph[a] = _is_sphere(K[lo + a], KC[lo + a])
    for a in range(n_g):
        for q in range(offsets[a], offsets[a + 1]):
            if sph[a] and sph[nb[q] - lo]:
                val[q] = 0.5 * nv[q, 3]  # two spheres: the sphere packer's d / 2
                kind[q] = _EXACT_GROWING
            else:
                val[q] = nv[q, 3] / (hr[q, 0] + hr[q, 1])  # supports meet
    growing = np.ones(n_g, dtype=np.bool_)
    e = np.empty(n_g)
    arg = np.empty(n_g, dtype=np.int64)
    cap = n_g + 5 * m + 16
    keys = np.empty(cap)
    vals = np.empty(cap, dtype=np.int64)
    size = 0
    sum_k = 0.0
    for a in range(n_g):
        e[a], arg[a] = _earliest(a, s_lim, offsets, val)
        size = _heap_push(keys, vals, size, e[a], a)
        sum_k += K[lo + a] * KC[lo + a]
    # the sphere packer's arithmetic, so that aspect 1 repeats it
    fixed = volume - sum_k * _SPHERE * r0 * r0 * r0
    r_now = r0
    while size > 0:
        key, a, size = _heap_pop(keys, vals, size)
        if not growing[a] or key != e[a]:
            continue
        if fixed + sum_k * _SPHERE * key * key * key >= volume_stop:
            r_star = (max(volume_stop - fixed, 0.0) / (sum_k * _SPHERE)) ** (1.0 / 3.0)
            r_star = max(r_star, r_now)
            for b in range(n_g):
                if growing[b]:
                    S[lo + b] = r_star
                    A[lo + b] = K[lo + b] * r_star
            return fixed + sum_k * _SPHERE * r_star * r_star * r_star, True
        i = lo + a
        q = arg[a]
        if q >= 0 and (kind[q] == _LB_GROWING or kind[q] == _LB_FIXED):
            j = nb[q]
            M = unit_shape(K[i], KC[i], CO[i], SI[i])
            Mj = unit_shape(K[j], KC[j], CO[j], SI[j])
            if kind[q] == _LB_GROWING:
                v = max(contact_growing(nv[q, 0], nv[q, 1], nv[q, 2], M, Mj), r_now)
                val[q] = v
                kind[q] = _EXACT_GROWING
                qq = rev[q]
                val[qq] = v  # the same contact, seen from the mate
                kind[qq] = _EXACT_GROWING
                b = j - lo
                if arg[b] == qq:
                    v, arg[b] = _earliest(b, s_lim, offsets, val)
                    e[b] = max(v, r_now)
                    size = _heap_push(keys, vals, size, e[b], b)
            else:
                val[q] = max(contact_fixed(nv[q, 0], nv[q, 1], nv[q, 2], M,
                                           _scaled(Mj, S[j] * S[j])), r_now)
                kind[q] = _EXACT_FIXED
            v, arg[a] = _earliest(a, s_lim, offsets, val)
            e[a] = max(v, r_now)
            size = _heap_push(keys, vals, size, e[a], a)
            continue
        # a stops at key
        r_now = key
        S[i] = key
        A[i] = K[i] * key
        growing[a] = False
        kk = K[i] * KC[i]
        sum_k -= kk
        fixed += _SPHERE * kk * key * key * key
        for q in range(offsets[a], offsets[a + 1]):
            b = nb[q] - lo
            qq = rev[q]
            if growing[b]:
                if sph[a] and sph[b]:  # the sphere packer's d - r
                    val[qq] = nv[q, 3] - key
                    kind[qq] = _EXACT_FIXED
                else:  # b against a fixed ellipsoid: supports along the centre line meet
                    val[qq] = max((nv[q, 3] - key * hr[q, 0]) / hr[q, 1], r_now)
                    kind[qq] = _LB_FIXED
                v, arg[b] = _earliest(b, s_lim, offsets, val)
                v = max(v, r_now)
                if v != e[b]:
                    e[b] = v
                    size = _heap_push(keys, vals, size, v, b)
    return fixed, False


@njit(**_JIT)
def grow_stepwise(S, A, K, KC, CO, SI, lo, hi, s_lim, offsets, nb, nv, hr, dr, volume,
                  volume_stop):
    """Grow generation [lo, hi) with the paper's sequential sweeps of fixed step dr.

    In each sweep the growing particles are visited in order; a particle takes the step
    s -> s + dr (every semi-axis in proportion) if it stays within its static limit
    and overlaps no mate (seeing the scales its predecessors reached in this sweep),
    else it stops for good. The void ratio is checked after every sweep. Returns
    (matter volume, reached the target).
    """
    n_g = hi - lo
    growing = np.ones(n_g, dtype=np.bool_)
    n_grow = n_g
    while n_grow > 0:
        for a in range(n_g):
            if not growing[a]:
                continue
            i = lo + a
            nr = S[i] + dr
            ok = nr <= s_lim[a]
            if ok:
                sph_i = _is_sphere(K[i], KC[i])
                for q in range(offsets[a], offsets[a + 1]):
                    j = nb[q]
                    sj = S[j]
                    d = nv[q, 3]
                    if sph_i and _is_sphere(K[j], KC[j]):
                        if nr + sj > d:  # the sphere packer's test
                            ok = False
                            break
                        continue
                    if nr * hr[q, 0] + sj * hr[q, 1] < d:
                        continue  # a plane across the centre line separates them
                    if nr * hr[q, 2] + sj * hr[q, 3] > d:
                        ok = False  # their boundaries cross on the centre line
                        break
                    P = _scaled(unit_shape(K[i], KC[i], CO[i], SI[i]), nr * nr)
                    Q = _scaled(unit_shape(K[j], KC[j], CO[j], SI[j]), sj * sj)
                    if pw_max(nv[q, 0], nv[q, 1], nv[q, 2], P, Q) < 1.0:
                        ok = False
                        break
            if ok:
                volume += _SPHERE * K[i] * KC[i] * (nr * nr * nr - S[i] * S[i] * S[i])
                S[i] = nr
                A[i] = K[i] * nr
            else:
                growing[a] = False
                n_grow -= 1
        if volume >= volume_stop:
            return volume, True
    return volume, False
