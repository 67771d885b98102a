"""Error budget of the particle void mesh (issue 11 item 4): where the missing void goes.

For a mesh of the void on a grid of step h, the error against the continuous void
volume V0 (``void_fraction``, fine lines) splits exactly into

    V_mesh - V0 = shape + (e - c) + lattice

* lattice: L - V0, where L = (1/3) sum over the three axes of the exact void length of
  every lattice edge times its cross-section (a lattice quadrature of the truth);
* c: the same sum over the edges whose two ends are matter (or outside): the void
  inside them (gaps thinner than h at near-contacts, wedges at the mantle) is not in
  the mesh at all;
* e: matter inside edges whose two ends are void (particles or necks thinner than h):
  the mesh counts it as void;
* shape: V_mesh - (L - c + e). Along every lattice line the mesh is exact (vertices
  keep the void length of their edge), so this is what the triangles cut off or add
  between the lattice lines. Split further into
  (a) chords of triangles whose three vertices lie on one sphere: exactly the volume
      between the triangle and its radial projection on the sphere, Omega r^3 / 3 minus
      the tetrahedron (centre, triangle); it adds void;
  (b+d) the rest: creases (vertices on two spheres, or a sphere and the window).

(c) is also split into edges near the disc mantle (within 1.5 h of it) and interior.
"split" is the ``split=True`` mesh (every edge split at a point of the true surface), whose
"split shape" is its own V_mesh - (L - c + e): c and e are the same for both meshes. All
of these are on the straight lattice (``warp=False``); "warped" and "warped split" are the
totals of the default meshes, whose lattice points moved into the gaps that (c) counts
(a warped lattice has no straight lines for the terms).
The lattice term is a quadrature error of the lattice itself (the void concentrates in
thin layers along flat walls, where the trapezoid rule over-counts); it is part of the
mesh's error but vanishes on large cores (+0.005 % on the default one).

Run: ``PYTHONPATH=$PWD python benchmarks/budget_mesh_particles.py [--default]``
"""

from __future__ import annotations

import argparse
import math
import time

import numpy as np
from numba import njit

import isa_data
from isa_data.generator import _geometry_kernels as _gk
from isa_data.generator.geometry import Window, _in_window, void_fraction
from isa_data.generator.particles import Particles
from isa_data.mesh.particles import (
    _particle_cells,
    _placed_surface,
    _split_on_surface,
    particle_grid,
)


@njit(cache=True)
def _edge_terms(z, y, x, wz, wy, wx, void, px, py, pz, pr, start, items, c_lo, cs, nc, height, kind,
                hx, hy, near):
    """(L, c, e, c_near) sums over every lattice edge, each already times its section."""
    nz, ny, nx = void.shape
    bs = np.empty(4096)
    be = np.empty(4096)
    out = np.zeros(4)
    for k in range(nz):
        for j in range(ny):
            for i in range(nx):
                for axis in range(3):
                    if axis == 0:
                        if i + 1 >= nx:
                            continue
                        ln = x[i + 1] - x[i]
                        v1 = void[k, j, i + 1]
                    elif axis == 1:
                        if j + 1 >= ny:
                            continue
                        ln = y[j + 1] - y[j]
                        v1 = void[k, j + 1, i]
                    else:
                        if k + 1 >= nz:
                            continue
                        ln = z[k + 1] - z[k]
                        v1 = void[k + 1, j, i]
                    v0 = void[k, j, i]
                    # cross-section of the line: trapezoid weights of the other two axes
                    if axis == 0:
                        sec = wy[j] * wz[k]
                    elif axis == 1:
                        sec = wx[i] * wz[k]
                    else:
                        sec = wx[i] * wy[j]
                    p0, p1, p2 = x[i], y[j], z[k]
                    # part of the edge inside the window: [t0, t1]
                    t0, t1 = 0.0, ln
                    if axis == 2:
                        if not _gk._inside_section(p0, p1, kind, hx, hy):
                            continue
                        t0 = max(t0, -p2)
                        t1 = min(t1, height - p2)
                    else:
                        if p2 < 0.0 or p2 > height:
                            continue
                        q = p1 if axis == 0 else p0
                        s0 = p0 if axis == 0 else p1
                        if kind == 0:
                            if abs(q) > hx:
                                continue
                            lim = math.sqrt(hx * hx - q * q)
                        else:
                            if abs(q) > (hy if axis == 0 else hx):
                                continue
                            lim = hx if axis == 0 else hy
                        t0 = max(t0, -lim - s0)
                        t1 = min(t1, lim - s0)
                    if t1 <= t0:
                        continue
                    c0 = _gk._cell_of(p0, p1, p2, c_lo, cs, nc)
                    q0 = p0 + (ln if axis == 0 else 0.0)
                    q1 = p1 + (ln if axis == 1 else 0.0)
                    q2 = p2 + (ln if axis == 2 else 0.0)
                    c1 = _gk._cell_of(q0, q1, q2, c_lo, cs, nc)
                    n = 0
                    for side in range(1 if c0 == c1 else 2):
                        c = c0 if side == 0 else c1
                        for u in range(start[c], start[c + 1]):
                            s = items[u]
                            tin, tout = _gk._segment_ball(p0, p1, p2, axis, 1.0, px[s], py[s],
                                                          pz[s], pr[s])
                            lo = max(tin, t0)
                            hi = min(tout, t1)
                            if hi > lo:
                                bs[n] = lo
                                be[n] = hi
                                n += 1
                    cov = _gk._union_length(bs, be, n)
                    vl = (t1 - t0) - cov
                    out[0] += vl * sec / 3.0
                    if not v0 and not v1:
                        out[1] += vl * sec / 3.0
                        if kind == 0:
                            rr = math.sqrt(p0 * p0 + p1 * p1)
                            if rr > hx - near:
                                out[3] += vl * sec / 3.0
                    elif v0 and v1:
                        out[2] += cov * sec / 3.0
    return out


def chord_term(mesh, labels, p):
    """Sum over triangles with all three vertices on one sphere of Omega r^3/3 - tet."""
    v, f = mesh.vertices, mesh.faces
    lab = labels[f]
    same = (lab[:, 0] >= 0) & (lab[:, 0] == lab[:, 1]) & (lab[:, 1] == lab[:, 2])
    s = lab[same, 0]
    c = p.centres[s]
    a, b, cc = (v[f[same, k]] - c for k in range(3))
    la, lb, lc = (np.linalg.norm(q, axis=1) for q in (a, b, cc))
    trip = np.einsum("ij,ij->i", a, np.cross(b, cc))
    den = la * lb * lc + np.einsum("ij,ij->i", a, b) * lc + np.einsum("ij,ij->i", a, cc) * lb \
        + np.einsum("ij,ij->i", b, cc) * la
    omega = np.abs(2 * np.arctan2(trip, den))  # solid angle (Van Oosterom and Strackee)
    chord = omega * p.a[s] ** 3 / 3 - np.abs(trip) / 6
    return float(chord.sum()), float(same.mean())


def _weights(w, z, y, x):
    """Trapezoid weights of the lattice lines: half a step for points on a flat face."""
    out = []
    for ax, faces in ((z, True), (y, w.kind != "disc"), (x, w.kind != "disc")):
        wt = np.full(ax.size, ax[2] - ax[1])
        if faces:
            wt[1] *= 0.5
            wt[-2] *= 0.5
        out.append(wt)
    return out


def lattice_terms(p, w, h, v0):
    """Only the lattice terms (no mesh): L - V0, c, c near the mantle, e, in mm3."""
    from isa_data.generator.sampling import sample_particles

    z, y, x = particle_grid(w, h)
    q = _in_window(p, w)
    void = sample_particles(z, y, x, q)
    np.logical_not(void, out=void)
    hx, hy = w.half_sides
    if w.kind == "disc":
        void &= (x[None, :] ** 2 + y[:, None] ** 2 <= hx * hx)[None]
    else:
        void &= ((np.abs(x)[None, :] <= hx) & (np.abs(y)[:, None] <= hy))[None]
    void[~((z >= 0) & (z <= w.height))] = False
    start, items, c_lo, cs, nc = _particle_cells(q, h)
    L, c, e, cn = _edge_terms(z, y, x, *_weights(w, z, y, x), void, q.x, q.y, q.z, q.a,
                              start, items, c_lo, cs, nc, w.height, w.code, hx, hy, 1.5 * h)
    return {"lattice": L - v0, "c": -c, "c_mantle": -cn, "e": e, "floor": L - c + e - v0}


def budget(p, w, h, v0):
    z, y, x = particle_grid(w, h)
    from isa_data.generator.sampling import sample_particles

    q = _in_window(p, w)
    t = time.perf_counter()
    mesh, labels, geometry = _placed_surface(p, w, "void", h, 2, False)
    t_mesh = time.perf_counter() - t
    split = _split_on_surface(mesh, labels, geometry, 2)
    matter = sample_particles(z, y, x, q)
    hx, hy = w.half_sides
    if w.kind == "disc":
        sec = x[None, :] ** 2 + y[:, None] ** 2 <= hx * hx
    else:
        sec = (np.abs(x)[None, :] <= hx) & (np.abs(y)[:, None] <= hy)
    void = ~matter & sec[None] & ((z >= 0) & (z <= w.height))[:, None, None]
    start, items, c_lo, cs, nc = _particle_cells(q, h)
    L, c, e, c_near = _edge_terms(z, y, x, *_weights(w, z, y, x), void, q.x, q.y, q.z, q.a,
                                  start, items, c_lo, cs, nc, w.height, w.code, hx, hy, 1.5 * h)
    vm = mesh.volume
    shape = vm - (L - c + e)
    chord, frac_same = chord_term(mesh, labels, q)
    closed = mesh.is_closed() and split.is_closed()
    split_volume = split.volume
    del mesh, split, labels, geometry
    # the warped lattice (the default): its totals only, as its lattice is not straight
    warped, labels, geometry = _placed_surface(p, w, "void", h, 2, True)
    warped_volume = warped.volume
    warped_split = _split_on_surface(warped, labels, geometry, 2)
    closed = closed and warped.is_closed() and warped_split.is_closed()
    return {"split": split_volume - v0, "mesh": vm - v0, "lattice": L - v0, "c": -c,
            "c_mantle": -c_near, "e": e,
            "shape": shape, "split shape": split_volume - (L - c + e), "a": chord,
            "b+d": shape - chord, "warped": warped_volume - v0,
            "warped split": warped_split.volume - v0, "time": t_mesh,
            "closed": closed, "same": frac_same}


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--seeds", type=int, nargs="+", default=[1, 2, 3])
    ap.add_argument("--refine", type=int, nargs="+", default=[1, 2, 3, 4])
    ap.add_argument("--default", action="store_true",
                    help="the default 100 x 60 mm core, seed 1, refine 2 only (~6.3 GB peak)")
    ap.add_argument("--floor", type=int, default=None, metavar="N",
                    help="with --default: only the lattice terms (no mesh) at refine N")
    args = ap.parse_args()
    if args.default:
        ds = isa_data.generate(isa_data.ISAParams(), seed=1)
        p, w = Particles.from_variables(ds), Window.from_attrs(ds.attrs)
        f = void_fraction(p, w)
        if args.floor:
            b = lattice_terms(p, w, 0.4 / args.floor, f.void_volume)
            print(f"default core, refine {args.floor}, lattice terms only (floor = lattice + c"
                  " + e, the error of a mesh exact between the lattice lines): " + "  ".join(
                      f"{k} {100 * v / f.void_volume:+.3f}" for k, v in b.items()))
            return
        b = budget(p, w, 0.2, f.void_volume)
        print(f"default core, refine 2, void {f.void_volume:.0f} +- {f.void_volume_se:.0f} mm3: "
              + "  ".join(f"{k} {100 * v / f.void_volume:+.2f}" for k, v in b.items()
                          if k not in ("time", "closed", "same")) + f"  closed {b['closed']}")
        return
    cases = [
        ("disc 20 x 8", isa_data.ISAParams(diameter=20, height=8, eps=0.4)),
        ("rect 16 x 16 x 8", isa_data.ISAParams(domain="rectangle", width=16, length=16,
                                                height=8, eps=0.4)),
    ]
    keys = ["split", "mesh", "lattice", "c", "c_mantle", "e", "shape", "a", "b+d", "split shape",
            "warped", "warped split"]
    print("all terms in % of the continuous void volume; mesh (marching cubes, exact "
          "vertices) = lattice + c + e + a + (b+d); split: every edge split on the surface")
    for name, prm in cases:
        for seed in args.seeds:
            ds = isa_data.generate(prm, seed=seed)
            p, w = Particles.from_variables(ds), Window.from_attrs(ds.attrs)
            f = void_fraction(p, w, line_spacing=0.02)
            v0 = f.void_volume
            print(f"{name} seed {seed}: {len(p)} particles, r {p.a.min():.2f}-{p.a.max():.2f} "
                  f"mm, void {v0:.1f} +- {f.void_volume_se:.1f} mm3 "
                  f"({f.value:.3f}, se {100 * f.void_volume_se / v0:.2f} %)")
            for k in args.refine:
                b = budget(p, w, 0.4 / k, v0)
                print(f"  refine {k} (h {0.4 / k:.3f}): " + "  ".join(
                    f"{key} {100 * b[key] / v0:+.2f}" for key in keys)
                    + f"  [{b['time']:.1f} s, closed {b['closed']}, same-sphere tri "
                    f"{b['same']:.2f}]")


if __name__ == "__main__":
    main()
