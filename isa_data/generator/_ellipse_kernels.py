"""numba kernels of the 2D touch-and-stop packing of ellipses (private; see
:mod:`isa_data.generator.ellipses`).

Particles live in flat arrays: centre X, Y; semi-axes A >= B (A = K B, K the aspect
ratio, constant through growth); the major axis along (CO, SI) = (cos, sin) of its
angle. A particle's *scale* is its minor semi-axis B: a growing particle at scale s
has the shape matrix s^2 M, with M = R diag(K^2, 1) R^T its unit-scale shape (a point
x is inside iff (x - c)^T (s^2 M)^-1 (x - c) <= 1).

Geometry, all exact up to round-off and always erring on the side of no overlap:

- Contact of two ellipses: the Perram-Wertheim function
  F(l) = l (1 - l) r^T [(1 - l) P + l Q]^-1 r for shape matrices P, Q and centre
  offset r; max over l in [0, 1] of F is > 1 for disjoint ellipses, 1 when they touch,
  < 1 when they overlap. F(l) is concave (Perram & Wertheim 1985), so its maximum is
  found by a safeguarded Newton iteration on F'. In 2D every piece is closed form
  (adj of a 2x2 matrix is linear in it), and any l gives F(l) <= max F: the answer
  can only err towards "overlap", which stops growth early, never late.
- Two particles growing at the same rate (scale s each): F scales as 1 / s^2, so they
  touch at s* = sqrt(max F at unit scale).
- A growing particle against a stopped one (shape Q): for each l, F(l, t = s^2) = 1
  is a quadratic in t, and the contact is at s*^2 = max over l of its largest root t(l)
  (t(l) >= t iff F(l, t) >= 1, and F decreases with t). t(l) is quasi-concave, so a
  safeguarded Newton iteration on dt/dl = 0 finds it; again any l gives t(l) <= s*^2.
- Domain edge: a rectangle bounds the half-extents s sqrt(K^2 cos^2 + sin^2) (x) and
  s sqrt(K^2 sin^2 + cos^2) (y) exactly; a disc bounds the farthest point of the
  ellipse from its centre, found from the farthest-point Lagrange condition (a
  monotone equation in one multiplier, see :func:`_disc_limit`).

Cheap bounds decide most pairs without those iterations: along the line of centres
(unit direction u, in a particle's frame (p, q)) an ellipse reaches out to its
support h = sqrt(A^2 p^2 + B^2 q^2) and its boundary lies at the radial distance
rho = A B / sqrt(B^2 p^2 + A^2 q^2); two ellipses are disjoint if h_1 + h_2 < d (a
separating line across the centre line) and overlap if rho_1 + rho_2 > d.

Spatial index: the fine grid of :mod:`._packing_kernels` (particles filed by centre,
with A, the bounding radius, in the role of the circle's radius) for the many small
particles, and a *cover grid* for the large ones (see :func:`build_cover`): an
elongated particle reaches K times as far as its size, and filed by centre the large
ones would make every query search out to the largest major semi-axis.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from ._packing_kernels import (
    _cell_of,
    _grid_insert,
    _grid_min_gap,
    _grid_remove,
    _heap_pop,
    _heap_push,
    empty_grid,
)

_JIT = {"nogil": True, "cache": True}

#: Iteration caps of the safeguarded Newton solvers (they converge in 3-8 steps; the
#: caps only bound pathological inputs, where bisection still halves the bracket).
_MAX_ITER = 100
#: Candidates of one static-limit query kept for sorting (more are solved at once).
_CANDIDATES = 64


# ---------------------------------------------------------------------- shapes
@njit(**_JIT)
def shape_matrix(a, b, c, s):
    """(S11, S12, S22) of an ellipse with semi-axes a (along (c, s)) and b."""
    a2 = a * a
    b2 = b * b
    return a2 * c * c + b2 * s * s, (a2 - b2) * c * s, a2 * s * s + b2 * c * c


@njit(**_JIT)
def _frame(ux, uy, c, s):
    """Components of direction (ux, uy) along a particle's major and minor axes."""
    return c * ux + s * uy, -s * ux + c * uy


@njit(**_JIT)
def _support(a, b, p, q):
    return math.sqrt(a * a * p * p + b * b * q * q)


@njit(**_JIT)
def _radial(a, b, p, q):
    return a * b / math.sqrt(b * b * p * p + a * a * q * q)


# ---------------------------------------------------------------------- contact
@njit(**_JIT)
def pw_max(rx, ry, a11, a12, a22, b11, b12, b22):
    """max over l in [0, 1] of the Perram-Wertheim function of shapes P = (a..), Q = (b..)
    with centre offset (rx, ry): > 1 disjoint, 1 touching, < 1 overlapping.

    F(l) = N(l) / D(l) with N = l (1 - l) ((1 - l) alpha + l beta), alpha = r^T adj(P) r,
    beta = r^T adj(Q) r, and D = det((1 - l) P + l Q), a quadratic. The sign of F' is
    that of G = N' D - N D', positive left of the maximum and negative right of it.
    """
    alpha = a22 * rx * rx - 2.0 * a12 * rx * ry + a11 * ry * ry
    beta = b22 * rx * rx - 2.0 * b12 * rx * ry + b11 * ry * ry
    if alpha <= 0.0 or beta <= 0.0:
        return 0.0  # same centre
    da = a11 * a22 - a12 * a12
    db = b11 * b22 - b12 * b12
    mu = a11 * b22 + a22 * b11 - 2.0 * a12 * b12
    gam = beta - alpha
    n1 = alpha
    n2 = gam - alpha
    n3 = -gam
    d1 = mu - 2.0 * da
    d2 = da - mu + db
    # Start at the circles' optimum rho_P / (rho_P + rho_Q) (radial extents along r).
    ra = math.sqrt(da / alpha)
    rb = math.sqrt(db / beta)
    u = ra / (ra + rb)
    lo = 0.0
    hi = 1.0
    for _ in range(_MAX_ITER):
        nn = u * (n1 + u * (n2 + u * n3))
        dn = n1 + u * (2.0 * n2 + 3.0 * u * n3)
        ddn = 2.0 * n2 + 6.0 * u * n3
        dd = da + u * (d1 + u * d2)
        ddd = d1 + 2.0 * u * d2
        g = dn * dd - nn * ddd
        if g > 0.0:
            lo = u
        else:
            hi = u
        dg = ddn * dd - nn * 2.0 * d2
        if dg < 0.0:
            un = u - g / dg
            if not lo < un < hi:
                un = 0.5 * (lo + hi)
        else:
            un = 0.5 * (lo + hi)
        if abs(un - u) <= 1e-15 or hi - lo <= 1e-15:
            u = un
            break
        u = un
    v = 1.0 - u
    return u * v * (v * alpha + u * beta) / ((v * v) * da + u * v * mu + (u * u) * db)


@njit(**_JIT)
def contact_growing(rx, ry, m11, m12, m22, n11, n12, n22):
    """Common scale at which two particles of unit shapes M, N growing together touch."""
    return math.sqrt(pw_max(rx, ry, m11, m12, m22, n11, n12, n22))


@njit(**_JIT)
def _t_of_u(u, dm, ds, mu, m, sig):
    """Largest root t of (1-u)^2 dM t^2 + u(1-u)(mu - (1-u) m) t + u^2 (dS - (1-u) sig);
    0 where it has no positive root (F(u, t) < 1 at every t)."""
    v = 1.0 - u
    a2 = v * v * dm
    a1 = u * v * (mu - v * m)
    a0 = u * u * (ds - v * sig)
    if a0 >= 0.0 or a2 <= 0.0:
        return 0.0
    sq = math.sqrt(a1 * a1 - 4.0 * a2 * a0)
    if a1 <= 0.0:
        return (sq - a1) / (2.0 * a2)
    return -2.0 * a0 / (a1 + sq)


@njit(**_JIT)
def contact_fixed(rx, ry, m11, m12, m22, s11, s12, s22):
    """Scale at which a particle of unit shape M, growing about its centre, touches a
    fixed ellipse of shape S whose centre is at offset (rx, ry); 0 if it is inside it.

    The square of the answer is max over u of t(u) (see :func:`_t_of_u`), positive
    on (0, u_c) with u_c = 1 - 1 / (r^T S^-1 r). Q(u, t) = a2 t^2 + a1 t + a0 is zero
    along t(u), so t' = -Q_u / Q_t with Q_t > 0: t rises where Q_u < 0. Newton's
    method on phi(u) = Q_u(u, t(u)), kept in a bisection bracket.
    """
    m = m22 * rx * rx - 2.0 * m12 * rx * ry + m11 * ry * ry  # r^T adj(M) r
    sig = s22 * rx * rx - 2.0 * s12 * rx * ry + s11 * ry * ry  # r^T adj(S) r
    dm = m11 * m22 - m12 * m12
    ds = s11 * s22 - s12 * s12
    if sig <= ds:  # r^T S^-1 r <= 1: the centre is in the fixed ellipse
        return 0.0
    mu = m11 * s22 + m22 * s11 - 2.0 * m12 * s12
    uc = 1.0 - ds / sig
    # Start at the circles' optimum (d - rho_S) / d.
    rho_rel = math.sqrt(ds / sig)  # rho_S / |r|
    u = min(max(1.0 - rho_rel, 1e-3 * uc), (1.0 - 1e-3) * uc)
    lo = 0.0
    hi = uc
    for _ in range(_MAX_ITER):
        t = _t_of_u(u, dm, ds, mu, m, sig)
        v = 1.0 - u
        a2 = v * v * dm
        a1 = u * v * (mu - v * m)
        a2p = -2.0 * v * dm
        a1p = (1.0 - 2.0 * u) * mu - v * (1.0 - 3.0 * u) * m
        a0p = 2.0 * u * ds - (2.0 * u - 3.0 * u * u) * sig
        phi = (a2p * t + a1p) * t + a0p
        if t <= 0.0:  # only in round-off near u_c: move left
            phi = 1.0
        if phi < 0.0:
            lo = u
        else:
            hi = u
        qt = 2.0 * a2 * t + a1
        un = 0.5 * (lo + hi)
        if qt > 0.0 and t > 0.0:
            a2pp = 2.0 * dm
            a1pp = -2.0 * mu + (4.0 - 6.0 * u) * m
            a0pp = 2.0 * ds - (2.0 - 6.0 * u) * sig
            quu = (a2pp * t + a1pp) * t + a0pp
            qut = 2.0 * a2p * t + a1p
            dphi = quu - qut * phi / qt
            if dphi > 0.0:
                cand = u - phi / dphi
                if lo < cand < hi:
                    un = cand
        if abs(un - u) <= 1e-15 or hi - lo <= 1e-15:
            u = un
            break
        u = un
    return math.sqrt(_t_of_u(u, dm, ds, mu, m, sig))


# ---------------------------------------------------------------------- domain
@njit(**_JIT)
def _bracket_middle(w_lo, w_hi):
    """The next multiplier to try in [w_lo, w_hi]: the middle, or, when the ends are many
    orders of magnitude apart, their geometric mean. A centre within 1e-60 of the minor
    axis puts the root near w_lo = k^2 q1 / radius; halving from w_hi would stop a
    hundred halvings short of it (a seed at 1e-68 of the axis was given a quarter of its
    room), while the geometric mean reaches any double in about 60 steps."""
    if w_lo > 0.0 and w_hi > 1e6 * w_lo:
        return math.sqrt(w_lo) * math.sqrt(w_hi)
    return 0.5 * (w_lo + w_hi)


@njit(**_JIT)
def _disc_limit(px, py, k, c, s, radius):
    """Largest scale of an ellipse (aspect k, axis (c, s)) centred at (px, py) that
    stays inside the disc of ``radius`` about the origin.

    In the ellipse's frame, with q the disc centre's offset and semi-axes (k s, s),
    the farthest boundary point is x_i = q_i K_i^2 / (K_i^2 - w') for the Lagrange
    multiplier w' = s^2 (K^2 + w), w > 0 (K = (k, 1)). Then the scale is
    s^2 = q1^2 k^2 / w^2 + q2^2 / (k^2 - 1 + w)^2 and the squared distance
    g(w) = (k^2 + w)^2 (q1^2 / w^2 + q2^2 / (k^2 - 1 + w)^2) falls monotonically in w:
    solve g(w) = radius^2 in a bracket. s(w) falls with w, so the bracket's right end
    gives a scale whose farthest point is within the disc.
    """
    dist = math.sqrt(px * px + py * py)
    if k == 1.0:
        return radius - dist  # a circle: exactly the circle packer's gap
    if dist == 0.0:
        return radius / k
    q1, q2 = _frame(px, py, c, s)
    q1 = abs(q1)
    q2 = abs(q2)
    k2 = k * k
    c1 = k2 - 1.0
    if q1 == 0.0:  # on the minor axis: the farthest point may leave the axis
        if k2 * k2 * q2 * q2 <= radius * radius * c1 * c1:
            return math.sqrt(max(radius * radius / k2 - q2 * q2 / c1, 0.0))
        w_lo = 0.0
    else:
        w_lo = k2 * q1 / radius  # g(w) >= (k^2 q1 / w)^2 >= radius^2 below it
    w_hi = k2 * dist / (radius - dist)  # g(w) <= ((k^2 + w) |q| / w)^2 <= radius^2 above it
    w = _bracket_middle(w_lo, w_hi)
    for _ in range(_MAX_ITER):
        e1 = q1 / w
        e2 = q2 / (c1 + w)
        gg = e1 * e1 + e2 * e2
        sg = math.sqrt(gg)
        h = (k2 + w) * sg - radius
        if h > 0.0:
            w_lo = w
        else:
            w_hi = w
        dg = -2.0 * (e1 * e1 / w + e2 * e2 / (c1 + w))
        dh = sg + (k2 + w) * dg / (2.0 * sg)
        wn = _bracket_middle(w_lo, w_hi)
        if dh < 0.0:
            cand = w - h / dh
            if w_lo < cand < w_hi:
                wn = cand
        if w_hi - w_lo <= 1e-15 * w_hi or abs(wn - w) <= 1e-16 * w:
            break
        w = wn
    w = w_hi
    e1 = q1 * k / w
    e2 = q2 / (c1 + w)
    return math.sqrt(e1 * e1 + e2 * e2)


@njit(**_JIT)
def domain_limit(px, py, k, c, s, hx, hy, disc):
    """Largest scale at which an ellipse centred at (px, py) stays inside the domain."""
    if disc:
        return _disc_limit(px, py, k, c, s, hx)
    if k == 1.0:  # a circle: exactly the circle packer's gap
        return min(hx - abs(px), hy - abs(py))
    ex = math.sqrt(k * k * c * c + s * s)
    ey = math.sqrt(k * k * s * s + c * c)
    return min((hx - abs(px)) / ex, (hy - abs(py)) / ey)


@njit(**_JIT)
def _domain_bounds(px, py, k, c, s, hx, hy, disc):
    """(lower, upper) bounds of :func:`domain_limit`; exact for a rectangle."""
    if disc:
        gap = hx - math.sqrt(px * px + py * py)
        return gap / k, gap
    v = domain_limit(px, py, k, c, s, hx, hy, disc)
    return v, v


# ---------------------------------------------------------------------- spatial queries
@njit(inline="always", **_JIT)
def _seed_hits(j, px, py, k, c, s, scale, m11, m12, m22, reach, X, Y, A, B, CO, SI):
    """True if the ellipse (aspect k, axis (c, s), unit shape M) at ``scale`` centred
    at (px, py) overlaps particle j (touching is not overlap); ``reach`` = k scale."""
    dx = X[j] - px
    dy = Y[j] - py
    d2 = dx * dx + dy * dy
    far = A[j] + reach
    if d2 >= far * far:  # bounding circles apart
        return False
    d = math.sqrt(d2)
    if d < B[j] + scale:  # inscribed circles overlap
        return True
    u, v = _frame(dx, dy, CO[j], SI[j])
    if (u / A[j]) ** 2 + (v / B[j]) ** 2 < 1.0:  # the centre is in particle j
        return True
    ux = dx / d
    uy = dy / d
    p1, q1 = _frame(ux, uy, c, s)
    p2, q2 = _frame(ux, uy, CO[j], SI[j])
    if scale * _support(k, 1.0, p1, q1) + _support(A[j], B[j], p2, q2) < d:
        return False
    if scale * _radial(k, 1.0, p1, q1) + _radial(A[j], B[j], p2, q2) > d:
        return True
    t11, t12, t22 = shape_matrix(A[j], B[j], CO[j], SI[j])
    sc2 = scale * scale
    return pw_max(dx, dy, sc2 * m11, sc2 * m12, sc2 * m22, t11, t12, t22) < 1.0


@njit(inline="always", **_JIT)
def _gather_one(j, px, py, k, c, s, m11, m12, m22, best, X, Y, A, B, CO, SI, cj, clb, m):
    """Keep particle j as a candidate of a particle growing at (px, py) if its lower
    bound beats ``best``; lower ``best`` by its upper bound. Returns (best, m).

    The buffers cj, clb have a fixed size (passing arrays back and forth would cost
    more than the test): a candidate that finds them full is solved on the spot.
    """
    dx = X[j] - px
    dy = Y[j] - py
    d2 = dx * dx + dy * dy
    far = A[j] + k * best
    if d2 >= far * far:  # bounding circles apart at scale best
        return best, m
    d = math.sqrt(d2)
    ux = dx / d
    uy = dy / d
    p1, q1 = _frame(ux, uy, c, s)
    p2, q2 = _frame(ux, uy, CO[j], SI[j])
    lb = (d - _support(A[j], B[j], p2, q2)) / _support(k, 1.0, p1, q1)
    if lb >= best:
        return best, m
    ub = (d - _radial(A[j], B[j], p2, q2)) / _radial(k, 1.0, p1, q1)
    best = min(best, max(ub, 0.0))
    if m < cj.size:
        cj[m] = j
        clb[m] = lb
        return best, m + 1
    t11, t12, t22 = shape_matrix(A[j], B[j], CO[j], SI[j])
    return min(best, contact_fixed(dx, dy, m11, m12, m22, t11, t12, t22)), m


@njit(**_JIT)
def _overlap_in_grid(px, py, k, c, s, scale, m11, m12, m22, X, Y, A, B, CO, SI, grid, nxt,
                     hi, hx, hy, amax):
    """True if the ellipse at ``scale`` overlaps a particle j < hi of a centre grid."""
    heads, cs, gnx, gny = grid
    ix, iy = _cell_of(px, py, hx, hy, cs, gnx, gny)
    reach = k * scale
    kk = 0
    while True:
        y_lo = iy - kk
        y_hi = iy + kk
        for cy in range(max(y_lo, 0), min(y_hi, gny - 1) + 1):
            step = 1 if (cy == y_lo or cy == y_hi) else 2 * kk
            cx = ix - kk
            while cx <= ix + kk:
                if 0 <= cx < gnx:
                    j = heads[cy * gnx + cx]
                    while j >= 0:
                        if j < hi and _seed_hits(j, px, py, k, c, s, scale, m11, m12, m22, reach,
                                                 X, Y, A, B, CO, SI):
                            return True
                        j = nxt[j]
                cx += step if step > 0 else 1
        if kk * cs - amax >= reach:
            return False
        if ix - kk <= 0 and iy - kk <= 0 and ix + kk >= gnx - 1 and iy + kk >= gny - 1:
            return False
        kk += 1


@njit(**_JIT)
def _fixed_candidates(px, py, k, c, s, m11, m12, m22, X, Y, A, B, CO, SI, grid, nxt, hi, hx, hy,
                      amax, best, cj, clb, m):
    """Gather particles j < hi of a centre grid that a particle growing at (px, py)
    could reach before scale ``best`` (see :func:`_gather_one`); ring by ring until no
    unvisited centre can be within reach. Returns (best, m)."""
    heads, cs, gnx, gny = grid
    ix, iy = _cell_of(px, py, hx, hy, cs, gnx, gny)
    kk = 0
    while True:
        y_lo = iy - kk
        y_hi = iy + kk
        for cy in range(max(y_lo, 0), min(y_hi, gny - 1) + 1):
            step = 1 if (cy == y_lo or cy == y_hi) else 2 * kk
            cx = ix - kk
            while cx <= ix + kk:
                if 0 <= cx < gnx:
                    j = heads[cy * gnx + cx]
                    while j >= 0:
                        if j < hi:
                            best, m = _gather_one(j, px, py, k, c, s, m11, m12, m22, best, X, Y,
                                                  A, B, CO, SI, cj, clb, m)
                        j = nxt[j]
                cx += step if step > 0 else 1
        if kk * cs - amax >= k * best:
            return best, m
        if ix - kk <= 0 and iy - kk <= 0 and ix + kk >= gnx - 1 and iy + kk >= gny - 1:
            return best, m
        kk += 1


# The large particles live in a *cover grid*: each is filed in every cell its bounding
# box meets (a particle of major semi-axis A in about (2 A / cs + 1)^2 cells), so a
# query visits only the cells its own reach meets, however large the largest particle.
# A cover grid is the tuple (heads, cs, gnx, gny, entry_particle, entry_next); entries
# are only ever added (a generation's sizes are final), newest first in each cell.
@njit(**_JIT)
def _cover_range(x0, y0, x1, y1, hx, hy, cs, gnx, gny):
    ix0, iy0 = _cell_of(x0, y0, hx, hy, cs, gnx, gny)
    ix1, iy1 = _cell_of(x1, y1, hx, hy, cs, gnx, gny)
    return ix0, iy0, ix1, iy1


@njit(**_JIT)
def _cover_entries(X, Y, A, lo, hi, threshold, hx, hy, cs, gnx, gny):
    """Cells the particles lo <= i < hi with A > threshold cover (one entry each)."""
    total = 0
    for i in range(lo, hi):
        if A[i] > threshold:
            ix0, iy0, ix1, iy1 = _cover_range(X[i] - A[i], Y[i] - A[i], X[i] + A[i],
                                              Y[i] + A[i], hx, hy, cs, gnx, gny)
            total += (ix1 - ix0 + 1) * (iy1 - iy0 + 1)
    return total


@njit(**_JIT)
def _file_cover(i, X, Y, A, hx, hy, cs, gnx, gny, heads, ep, en, e):
    """File particle i in every cell its box covers, from entry e; the next entry."""
    ix0, iy0, ix1, iy1 = _cover_range(X[i] - A[i], Y[i] - A[i], X[i] + A[i], Y[i] + A[i], hx,
                                      hy, cs, gnx, gny)
    for cy in range(iy0, iy1 + 1):
        for cx in range(ix0, ix1 + 1):
            c = cy * gnx + cx
            ep[e] = i
            en[e] = heads[c]
            heads[c] = e
            e += 1
    return e


@njit(**_JIT)
def build_cover(X, Y, A, n, threshold, hx, hy, cs):
    """Cover grid of the particles 0 <= i < n with A > threshold; (grid, largest A)."""
    gnx = max(1, math.ceil(2.0 * hx / cs))
    gny = max(1, math.ceil(2.0 * hy / cs))
    heads = np.full(gnx * gny, -1, dtype=np.int64)
    total = _cover_entries(X, Y, A, 0, n, threshold, hx, hy, cs, gnx, gny)
    ep = np.empty(max(total, 1), dtype=np.int64)
    en = np.empty(max(total, 1), dtype=np.int64)
    e = 0
    amax = 0.0
    # Filed from the last to the first: each cell's list then starts with the oldest,
    # largest particles, where a seed test that lands in matter usually ends.
    for i in range(n - 1, -1, -1):
        if A[i] > threshold:
            amax = max(amax, A[i])
            e = _file_cover(i, X, Y, A, hx, hy, cs, gnx, gny, heads, ep, en, e)
    return (heads, cs, gnx, gny, ep, en), amax


@njit(**_JIT)
def extend_cover(cover, X, Y, A, lo, hi, threshold, hx, hy):
    """The cover grid with the particles lo <= i < hi with A > threshold added (a
    generation's sizes are final once it has grown); (grid, largest A added)."""
    heads, cs, gnx, gny, ep, en = cover
    heads = heads.copy()
    used = 0
    for c in range(heads.size):  # entries in use: the largest index reachable + 1
        if heads[c] + 1 > used:
            used = heads[c] + 1
    extra = _cover_entries(X, Y, A, lo, hi, threshold, hx, hy, cs, gnx, gny)
    if used + extra > ep.size:
        cap = max(2 * ep.size, used + extra)
        ep = _grow_int(ep, used, cap)
        en = _grow_int(en, used, cap)
    e = used
    amax = 0.0
    for i in range(lo, hi):
        if A[i] > threshold:
            amax = max(amax, A[i])
            e = _file_cover(i, X, Y, A, hx, hy, cs, gnx, gny, heads, ep, en, e)
    return (heads, cs, gnx, gny, ep, en), amax


@njit(**_JIT)
def _first_cell(j, x0, y0, X, Y, A, hx, hy, cs, gnx, gny):
    """Cell of the lower-left corner of the overlap of particle j's box with a query
    box starting at (x0, y0): the one cell where the query handles j."""
    return _cell_of(max(x0, X[j] - A[j]), max(y0, Y[j] - A[j]), hx, hy, cs, gnx, gny)


@njit(**_JIT)
def _overlap_in_cover(px, py, k, c, s, scale, m11, m12, m22, X, Y, A, B, CO, SI, cover, hi,
                      hx, hy):
    """True if the ellipse at ``scale`` overlaps a particle j < hi of a cover grid."""
    heads, cs, gnx, gny, ep, en = cover
    reach = k * scale
    ix0, iy0, ix1, iy1 = _cover_range(px - reach, py - reach, px + reach, py + reach, hx, hy,
                                      cs, gnx, gny)
    for cy in range(iy0, iy1 + 1):
        for cx in range(ix0, ix1 + 1):
            e = heads[cy * gnx + cx]
            while e >= 0:
                j = ep[e]
                if j < hi and _seed_hits(j, px, py, k, c, s, scale, m11, m12, m22, reach, X, Y,
                                         A, B, CO, SI):
                    return True
                e = en[e]
    return False


@njit(**_JIT)
def _cover_candidates(px, py, k, c, s, m11, m12, m22, X, Y, A, B, CO, SI, cover, hi, hx, hy,
                      best, cj, clb, m):
    """:func:`_fixed_candidates` for a cover grid: the cells within k best of (px, py),
    each particle handled once (in the cell of its first overlap)."""
    heads, cs, gnx, gny, ep, en = cover
    reach = k * best
    x0 = px - reach
    y0 = py - reach
    ix0, iy0, ix1, iy1 = _cover_range(x0, y0, px + reach, py + reach, hx, hy, cs, gnx, gny)
    for cy in range(iy0, iy1 + 1):
        for cx in range(ix0, ix1 + 1):
            e = heads[cy * gnx + cx]
            while e >= 0:
                j = ep[e]
                if j < hi:
                    fx, fy = _first_cell(j, x0, y0, X, Y, A, hx, hy, cs, gnx, gny)
                    if fx == cx and fy == cy:
                        best, m = _gather_one(j, px, py, k, c, s, m11, m12, m22, best, X, Y, A,
                                              B, CO, SI, cj, clb, m)
                e = en[e]
    return best, m


@njit(**_JIT)
def demote(X, Y, A, lo, hi, threshold, small, nxt, hx, hy):
    """Take the particles of generation [lo, hi) larger than ``threshold`` out of the
    fine grid (they go to the cover grid); the largest A of those that stay."""
    amax = 0.0
    for i in range(lo, hi):
        if A[i] > threshold:
            _grid_remove(small, nxt, i, X[i], Y[i], hx, hy)
        else:
            amax = max(amax, A[i])
    return amax


@njit(**_JIT)
def refile_small(X, Y, A, n, threshold, small, nxt, hx, hy):
    """File the particles 0 <= i < n up to ``threshold`` in an empty fine grid; their
    largest A."""
    amax = 0.0
    for i in range(n):
        if A[i] <= threshold:
            _grid_insert(small, nxt, i, X[i], Y[i], hx, hy)
            amax = max(amax, A[i])
    return amax


@njit(**_JIT)
def sort_by_bound(cj, clb, m):
    """Sort the first m candidates (cj) by their lower bounds (clb), in place: an
    insertion sort, stable, as the lists are short."""
    for a in range(1, m):
        vj = cj[a]
        vl = clb[a]
        b = a - 1
        while b >= 0 and clb[b] > vl:
            cj[b + 1] = cj[b]
            clb[b + 1] = clb[b]
            b -= 1
        cj[b + 1] = vj
        clb[b + 1] = vl


@njit(**_JIT)
def _static_limit(i, X, Y, A, B, CO, SI, K, small, large, nxt, lo, hx, hy, disc, amax_small,
                  amax_large, best, cj, clb):
    """Scale at which particle i, growing, first meets the domain edge or a fixed
    particle j < lo; at most ``best`` (a known bound on its stop).

    Candidates are gathered with cheap bounds (in the scratch buffers cj, clb), then
    solved exactly in the order of their lower bounds until no lower bound can beat
    the best contact found.
    """
    px = X[i]
    py = Y[i]
    k = K[i]
    c = CO[i]
    s = SI[i]
    m11, m12, m22 = shape_matrix(k, 1.0, c, s)
    dom_lb, dom_ub = _domain_bounds(px, py, k, c, s, hx, hy, disc)
    best = min(best, dom_ub)
    m = 0
    if lo > 0:
        # The fine grid first: its near particles give a tight bound soon, and the
        # cover grid is then searched only within that bound's reach.
        best, m = _fixed_candidates(px, py, k, c, s, m11, m12, m22, X, Y, A, B, CO, SI, small,
                                    nxt, lo, hx, hy, amax_small, best, cj, clb, m)
        if amax_large > 0.0:
            best, m = _cover_candidates(px, py, k, c, s, m11, m12, m22, X, Y, A, B, CO, SI,
                                        large, lo, hx, hy, best, cj, clb, m)
    sort_by_bound(cj, clb, m)
    for a in range(m):
        if clb[a] >= best:
            break
        j = cj[a]
        t11, t12, t22 = shape_matrix(A[j], B[j], CO[j], SI[j])
        v = contact_fixed(X[j] - px, Y[j] - py, m11, m12, m22, t11, t12, t22)
        best = min(best, v)
    if disc and dom_lb < best:
        best = min(best, _disc_limit(px, py, k, c, s, hx))
    return best


# ---------------------------------------------------------------------- seeding
@njit(**_JIT)
def place_seeds(X, Y, A, B, CO, SI, K, n, small, large, nxt, cx_, cy_, ck, cc, cs_, n_want, r0,
                margin, hx, hy, disc, amax_small, amax_large):
    """Accept candidate seeds (centres in the bounding box, aspect ratios, axis
    directions) where the seed's own ellipse at scale ``margin`` lies inside the
    domain and overlaps no particle; each accepted one becomes a particle of scale r0.

    ``amax_small`` must bound the major semi-axis of every seed this generation adds.
    Returns (new particle count, candidates consumed).
    """
    placed = 0
    used = 0
    for q in range(cx_.size):
        if placed == n_want:
            break
        used += 1
        px = cx_[q]
        py = cy_[q]
        k = ck[q]
        c = cc[q]
        s = cs_[q]
        lo_b, hi_b = _domain_bounds(px, py, k, c, s, hx, hy, disc)
        if hi_b < margin:
            continue
        if lo_b < margin and domain_limit(px, py, k, c, s, hx, hy, disc) < margin:
            continue
        if n > 0:
            m11, m12, m22 = shape_matrix(k, 1.0, c, s)
            if amax_large > 0.0 and _overlap_in_cover(px, py, k, c, s, margin, m11, m12, m22, X,
                                                      Y, A, B, CO, SI, large, n, hx, hy):
                continue
            if _overlap_in_grid(px, py, k, c, s, margin, m11, m12, m22, X, Y, A, B, CO, SI, small,
                                nxt, n, hx, hy, amax_small):
                continue
        X[n] = px
        Y[n] = py
        B[n] = r0
        A[n] = k * r0
        K[n] = k
        CO[n] = c
        SI[n] = s
        _grid_insert(small, nxt, n, px, py, hx, hy)
        n += 1
        placed += 1
    return n, used


# ---------------------------------------------------------------------- a generation
@njit(**_JIT)
def _limits(X, Y, A, B, CO, SI, K, lo, hi, small, large, nxt, hx, hy, disc, r_max, amax_small,
            amax_large, slack):
    """Static limits of a generation and its candidate neighbour lists.

    s[i]: largest scale particle lo + i may reach given r_max (on the major semi-axis),
    the domain edge, every particle of earlier generations and the distance to its
    nearest mate (beyond it, its inscribed circle would hold the mate's centre). Two
    mates can only ever touch if their supports along the line of centres at those
    scales (+ slack) reach each other. Returns s and the CSR lists: offsets, the mate
    (absolute index), centre offset (dx, dy) and distance, the unit-scale supports and
    radial extents of both along the line of centres, and each entry's reverse entry
    (the mate's entry for the same pair).
    """
    n_g = hi - lo
    s_lim = np.empty(n_g)
    Xg = X[lo:hi]
    Yg = Y[lo:hi]
    mates = empty_grid(hx, hy, math.sqrt(4.0 * hx * hy / max(n_g, 1)))
    mnxt = np.empty(max(n_g, 1), dtype=np.int64)
    for a in range(n_g):
        _grid_insert(mates, mnxt, a, Xg[a], Yg[a], hx, hy)
    cj = np.empty(_CANDIDATES, dtype=np.int64)
    clb = np.empty(_CANDIDATES)
    for a in range(n_g):
        i = lo + a
        v = r_max / K[i]
        nn = _grid_min_gap(Xg[a], Yg[a], Xg, Yg, Xg, False, mates, mnxt, 0, n_g, a, hx, hy, 0.0,
                           v, -np.inf)
        v = min(v, nn)
        s_lim[a] = _static_limit(i, X, Y, A, B, CO, SI, K, small, large, nxt, lo, hx, hy, disc,
                                 amax_small, amax_large, v, cj, clb)
    # Pairs: a pair can touch only if d < R_a + R_b, R = K (s + slack); the member of
    # larger reach finds it within 2 R of itself, so each particle searches only its
    # own neighbourhood (one particle of large reach would otherwise widen every search).
    heads, cs, gnx, gny = mates
    cap = 8 * n_g + 16
    pa = np.empty(cap, dtype=np.int64)
    pb = np.empty(cap, dtype=np.int64)
    npair = 0
    for a in range(n_g):
        i = lo + a
        sa = s_lim[a] + slack
        ra_ = K[i] * sa
        ix, iy = _cell_of(Xg[a], Yg[a], hx, hy, cs, gnx, gny)
        kcell = int(2.0 * ra_ / cs) + 1
        for cy in range(max(iy - kcell, 0), min(iy + kcell, gny - 1) + 1):
            for cx in range(max(ix - kcell, 0), min(ix + kcell, gnx - 1) + 1):
                b = heads[cy * gnx + cx]
                while b >= 0:
                    if b != a:
                        j = lo + b
                        rb_ = K[j] * (s_lim[b] + slack)
                        if rb_ < ra_ or (rb_ == ra_ and b > a):
                            dx = Xg[b] - Xg[a]
                            dy = Yg[b] - Yg[a]
                            if dx * dx + dy * dy < (ra_ + rb_) * (ra_ + rb_):
                                if npair == cap:
                                    cap *= 2
                                    pa = _grow_int(pa, npair, cap)
                                    pb = _grow_int(pb, npair, cap)
                                pa[npair] = a
                                pb[npair] = b
                                npair += 1
                    b = mnxt[b]
    # Keep the pairs whose supports along the line of centres can meet; CSR both ways.
    keep = np.zeros(npair, dtype=np.bool_)
    count = np.zeros(n_g + 1, dtype=np.int64)
    for q in range(npair):
        a = pa[q]
        b = pb[q]
        i = lo + a
        j = lo + b
        dx = Xg[b] - Xg[a]
        dy = Yg[b] - Yg[a]
        d = math.sqrt(dx * dx + dy * dy)
        ux = dx / d
        uy = dy / d
        p1, q1 = _frame(ux, uy, CO[i], SI[i])
        p2, q2 = _frame(ux, uy, CO[j], SI[j])
        if d < (s_lim[a] + slack) * _support(K[i], 1.0, p1, q1) + (s_lim[b] + slack) * _support(
                K[j], 1.0, p2, q2):
            keep[q] = True
            count[a + 1] += 1
            count[b + 1] += 1
    offsets = np.cumsum(count)
    m = offsets[n_g]
    fill = offsets[:n_g].copy()
    nb = np.empty(m, dtype=np.int64)
    ndx = np.empty(m)
    ndy = np.empty(m)
    nd = np.empty(m)
    ha = np.empty(m)
    hb = np.empty(m)
    ra = np.empty(m)
    rb = np.empty(m)
    rev = np.empty(m, dtype=np.int64)
    for q in range(npair):
        if not keep[q]:
            continue
        a = pa[q]
        b = pb[q]
        i = lo + a
        j = lo + b
        dx = Xg[b] - Xg[a]
        dy = Yg[b] - Yg[a]
        d = math.sqrt(dx * dx + dy * dy)
        ux = dx / d
        uy = dy / d
        p1, q1 = _frame(ux, uy, CO[i], SI[i])
        p2, q2 = _frame(ux, uy, CO[j], SI[j])
        h1 = _support(K[i], 1.0, p1, q1)
        h2 = _support(K[j], 1.0, p2, q2)
        r1 = _radial(K[i], 1.0, p1, q1)
        r2 = _radial(K[j], 1.0, p2, q2)
        e1 = fill[a]
        e2 = fill[b]
        fill[a] += 1
        fill[b] += 1
        nb[e1] = j
        ndx[e1] = dx
        ndy[e1] = dy
        nd[e1] = d
        ha[e1] = h1
        hb[e1] = h2
        ra[e1] = r1
        rb[e1] = r2
        rev[e1] = e2
        nb[e2] = i
        ndx[e2] = -dx
        ndy[e2] = -dy
        nd[e2] = d
        ha[e2] = h2
        hb[e2] = h1
        ra[e2] = r2
        rb[e2] = r1
        rev[e2] = e1
    return s_lim, offsets, nb, ndx, ndy, nd, ha, hb, ra, rb, rev


@njit(**_JIT)
def _grow(x, m, cap):
    y = np.empty(cap)
    y[:m] = x[:m]
    return y


@njit(**_JIT)
def _grow_int(x, m, cap):
    y = np.empty(cap, dtype=np.int64)
    y[:m] = x[:m]
    return y


# Kinds of a neighbour entry's value: a lower bound or the exact contact scale, against
# a mate still growing or one that has stopped.
_LB_GROWING = 0
_EXACT_GROWING = 1
_LB_FIXED = 2
_EXACT_FIXED = 3


@njit(**_JIT)
def _earliest(a, s_lim, offsets, val):
    """(smallest known stop bound of mate a, the entry that gives it or -1 for static)."""
    v = s_lim[a]
    arg = -1
    for q in range(offsets[a], offsets[a + 1]):
        if val[q] < v:
            v = val[q]
            arg = q
    return v, arg


@njit(**_JIT)
def grow_exact(X, Y, A, B, CO, SI, K, lo, hi, small, large, nxt, hx, hy, disc, r_max,
               amax_small, amax_large, area, area_stop):
    """Grow generation [lo, hi) in the continuous limit dr -> 0.

    All growing particles share one scale s (minor semi-axis; major = K s); a particle
    stops at its first contact (edge, r_max, an earlier particle, a mate). Events are
    processed in scale order from a heap whose keys are lower bounds: when the smallest
    key comes from a cheap bound, that pair's exact contact replaces it and the particle
    goes back in the heap; when it is exact, the particle stops there. A stop turns its
    mates' entries into contacts against a fixed ellipse. If the matter area
    (pi sum K s^2 for the growing) reaches ``area_stop`` between two events, the common
    scale is solved for exactly and everything stops. Returns (matter area, reached).
    """
    n_g = hi - lo
    r0 = B[lo] if n_g > 0 else 0.0
    (s_lim, offsets, nb, ndx, ndy, nd, ha, hb, _, _, rev) = _limits(
        X, Y, A, B, CO, SI, K, lo, hi, small, large, nxt, hx, hy, disc, r_max, amax_small,
        amax_large, 0.0)
    m = offsets[n_g]
    val = np.empty(m)
    kind = np.zeros(m, dtype=np.int8)
    for q in range(m):
        val[q] = nd[q] / (ha[q] + hb[q])  # supports along the line of centres meet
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
        sum_k += K[lo + a]
    # the same arithmetic as the circle packer's, so that aspect 1 repeats it
    fixed = area - sum_k * math.pi * r0 * r0
    r_now = r0
    while size > 0:
        key, a, size = _heap_pop(keys, vals, size)
        if not growing[a] or key != e[a]:
            continue
        if fixed + sum_k * math.pi * key * key >= area_stop:
            r_star = math.sqrt(max(area_stop - fixed, 0.0) / (sum_k * math.pi))
            r_star = max(r_star, r_now)
            for b in range(n_g):
                if growing[b]:
                    B[lo + b] = r_star
                    A[lo + b] = K[lo + b] * r_star
            return fixed + sum_k * math.pi * r_star * r_star, True
        i = lo + a
        q = arg[a]
        if q >= 0 and (kind[q] == _LB_GROWING or kind[q] == _LB_FIXED):
            j = nb[q]
            m11, m12, m22 = shape_matrix(K[i], 1.0, CO[i], SI[i])
            if kind[q] == _LB_GROWING:
                n11, n12, n22 = shape_matrix(K[j], 1.0, CO[j], SI[j])
                v = max(contact_growing(ndx[q], ndy[q], m11, m12, m22, n11, n12, n22), r_now)
                val[q] = v
                kind[q] = _EXACT_GROWING
                qq = rev[q]
                if qq >= 0:  # the same contact, seen from the mate
                    val[qq] = v
                    kind[qq] = _EXACT_GROWING
                    b = j - lo
                    if arg[b] == qq:
                        v, arg[b] = _earliest(b, s_lim, offsets, val)
                        e[b] = max(v, r_now)
                        size = _heap_push(keys, vals, size, e[b], b)
            else:
                t11, t12, t22 = shape_matrix(A[j], B[j], CO[j], SI[j])
                val[q] = max(contact_fixed(ndx[q], ndy[q], m11, m12, m22, t11, t12, t22), r_now)
                kind[q] = _EXACT_FIXED
            v, arg[a] = _earliest(a, s_lim, offsets, val)
            e[a] = max(v, r_now)
            size = _heap_push(keys, vals, size, e[a], a)
            continue
        # a stops at key
        r_now = key
        B[i] = key
        A[i] = K[i] * key
        growing[a] = False
        sum_k -= K[i]
        fixed += math.pi * K[i] * key * key
        for q in range(offsets[a], offsets[a + 1]):
            b = nb[q] - lo
            qq = rev[q]
            if growing[b] and qq >= 0:
                # b against a fixed ellipse: supports along the line of centres meet
                val[qq] = max((nd[q] - key * ha[q]) / hb[q], r_now)
                kind[qq] = _LB_FIXED
                v, arg[b] = _earliest(b, s_lim, offsets, val)
                v = max(v, r_now)
                if v != e[b]:
                    e[b] = v
                    size = _heap_push(keys, vals, size, v, b)
    return fixed, False


@njit(**_JIT)
def grow_stepwise(X, Y, A, B, CO, SI, K, lo, hi, small, large, nxt, hx, hy, disc, r_max,
                  amax_small, amax_large, dr, area, area_stop):
    """Grow generation [lo, hi) with the paper's sequential sweeps of fixed step dr.

    In each sweep the growing particles are visited in order; a particle takes the
    step s -> s + dr (minor semi-axis; the major grows by K dr) if it stays within
    r_max and the domain and overlaps no other particle (seeing the scales its
    predecessors reached in this sweep), else it stops for good. The void ratio is
    checked after every sweep. Returns (matter area, reached the target).
    """
    n_g = hi - lo
    (s_lim, offsets, nb, ndx, ndy, nd, ha, hb, ra, rb, _) = _limits(
        X, Y, A, B, CO, SI, K, lo, hi, small, large, nxt, hx, hy, disc, r_max, amax_small,
        amax_large, dr)
    growing = np.ones(n_g, dtype=np.bool_)
    n_grow = n_g
    while n_grow > 0:
        for a in range(n_g):
            if not growing[a]:
                continue
            i = lo + a
            nr = B[i] + dr
            ok = nr <= s_lim[a]
            if ok:
                for q in range(offsets[a], offsets[a + 1]):
                    j = nb[q]
                    bj = B[j]
                    d = nd[q]
                    if nr * ha[q] + bj * hb[q] < d:
                        continue  # a line across the centre line separates them
                    if nr * ra[q] + bj * rb[q] > d:
                        ok = False  # their boundaries cross on the centre line
                        break
                    m11, m12, m22 = shape_matrix(K[i] * nr, nr, CO[i], SI[i])
                    t11, t12, t22 = shape_matrix(A[j], bj, CO[j], SI[j])
                    if pw_max(ndx[q], ndy[q], m11, m12, m22, t11, t12, t22) < 1.0:
                        ok = False
                        break
            if ok:
                area += math.pi * K[i] * (nr * nr - B[i] * B[i])
                B[i] = nr
                A[i] = K[i] * nr
            else:
                growing[a] = False
                n_grow -= 1
        if area >= area_stop:
            return area, True
    return area, False
