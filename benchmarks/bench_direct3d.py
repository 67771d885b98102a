"""Benchmark of the direct 3D touch-and-stop packing (issue 11, item 3).

Prints, in one run:
  (a) the direct packing of a cube (default 50 mm) to a 3D void ratio (default 0.35):
      wall and CPU time, spheres, generations, spheres placed per second (target:
      under 10 s on 2 cores), CPU time a sphere and the work estimate;
  (b) porespy.generators.random_spheres (porespy's RSA, ``rsa`` before porespy 3) on
      the same box as a voxel image at the sampling grid (eps mm): spheres of one
      radius added at random until jammed, its spheres placed per second and the
      ratio (a different model, the nearest peer);
  (c) the isotropy of the packed sample: the sphere table sampled at eps and
      delta_x, delta_y, delta_z with their relative differences (target: delta_z
      within 1 % of delta_x and delta_y), in the whole sample and in its central cube of
      half the side (away from the walls, whose void layer follows their shape).

    python benchmarks/bench_direct3d.py [--side 50] [--target 0.35] [--threads 2]
                                        [--eps 0.4] [--rsa-radius 1.2] [--seed 1]
                                        [--domain rectangle|disc] [--no-rsa]
"""

from __future__ import annotations

import argparse
import os
import time

import numpy as np


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--side", type=float, default=50.0, help="cube side, mm")
    ap.add_argument("--target", type=float, default=0.35, help="3D void ratio to reach")
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--eps", type=float, default=0.4, help="grid spacing, mm")
    ap.add_argument("--rsa-radius", type=float, default=1.2,
                    help="radius of porespy's spheres, mm (default: 3 voxels at 0.4 mm)")
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--no-rsa", action="store_true", help="skip porespy")
    ap.add_argument("--domain", default="rectangle",
                    help="rectangle: a cube; disc: a cylinder of diameter = height = side")
    args = ap.parse_args()

    from isa_data import ISAParams
    from isa_data.analysis import delta_anisotropy, directional_connections
    from isa_data.generator.direct3d import estimated_spheres, pack_direct3d, void_ratio
    from isa_data.generator.sampling import grid_axes, sample_particles, section_mask

    side = args.side
    params = ISAParams(domain=args.domain, diameter=side, width=side, length=side, height=side,
                       target_void_ratio=args.target, eps=args.eps, packing="direct3d")
    pack_direct3d(params.replace(width=6.0, length=6.0, height=6.0, target_void_ratio=0.6),
                  0, threads=args.threads)  # compile / load the kernels first
    print(f"load average before: {os.getloadavg()}")

    # (a) the direct packing
    t0, c0 = time.perf_counter(), time.process_time()
    parts = pack_direct3d(params, args.seed, threads=args.threads)
    wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    rate = len(parts) / wall
    shape = "cube" if args.domain == "rectangle" else "cylinder (diameter = height)"
    print(f"(a) direct3d, {side:g} mm {shape} to void ratio {args.target}: {wall:.1f} s wall, "
          f"{cpu:.1f} s CPU, {args.threads} threads; {len(parts):,} spheres, "
          f"{int(parts.generation.max()) + 1} generations; void ratio "
          f"{void_ratio(parts, params):.6f}; {rate:,.0f} spheres/s (target: under 10 s)")
    q = np.quantile(parts.r, [0.1, 0.5, 0.9])
    print(f"    radii (mm): 10/50/90 % {q[0]:.3f} / {q[1]:.3f} / {q[2]:.3f}, "
          f"largest {parts.r.max():.3f}; {1e6 * cpu / len(parts):.2f} us of CPU time a "
          f"sphere; work estimate {estimated_spheres(params):,} spheres "
          f"({len(parts) / estimated_spheres(params):.2f} x)")

    # (b) porespy's RSA on the same box
    if not args.no_rsa:
        import porespy

        gen = getattr(porespy.generators, "rsa", None) or porespy.generators.random_spheres
        n = int(round(side / args.eps))
        r_vox = max(1, int(round(args.rsa_radius / args.eps)))
        gen(shape=[16, 16, 16], r=2, phi=0.2, seed=0)  # compile
        t0 = time.perf_counter()
        im = gen(shape=[n, n, n], r=r_vox, phi=1.0, maxiter=10**7, seed=args.seed)
        t_rsa = time.perf_counter() - t0
        zz, yy, xx = np.mgrid[-r_vox:r_vox + 1, -r_vox:r_vox + 1, -r_vox:r_vox + 1]
        ball = int(np.count_nonzero(xx**2 + yy**2 + zz**2 <= r_vox**2))
        n_rsa = int(np.count_nonzero(im)) // ball  # contained, non-overlapping balls
        rate_rsa = n_rsa / t_rsa
        print(f"(b) porespy.generators.{gen.__name__} (porespy {porespy.__version__}), "
              f"{n}^3 voxels, r = {r_vox} voxels ({r_vox * args.eps:g} mm), until jammed: "
              f"{t_rsa:.1f} s, {n_rsa:,} spheres, volume fraction "
              f"{np.count_nonzero(im) / im.size:.3f}; {rate_rsa:,.0f} spheres/s")
        print(f"    ratio of spheres placed per second, direct3d / porespy: "
              f"{rate / rate_rsa:.1f}")

    # (c) isotropy of the sampled voids
    t0 = time.perf_counter()
    z, y, x = grid_axes(params)
    void = ~sample_particles(z, y, x, parts, threads=args.threads)
    mask = np.broadcast_to(section_mask(params, y, x), void.shape)
    void &= mask
    d = directional_connections(void, mask)
    xy, zxy = delta_anisotropy(d)
    print(f"(c) sampled at eps {args.eps} mm ({void.size:,} points, "
          f"{time.perf_counter() - t0:.1f} s): air voids {void[mask].mean():.4f}; delta x/y/z "
          f"{d[0]:.4f} / {d[1]:.4f} / {d[2]:.4f}; z against x {100 * (d[2] / d[0] - 1):+.2f} %, "
          f"against y {100 * (d[2] / d[1] - 1):+.2f} %, (x - y) / xy {100 * xy:+.2f} %, "
          f"(z - xy) / xy {100 * zxy:+.2f} % (target: within 1 %)")
    quarter = side / 4.0
    inner = np.ix_(np.abs(z - side / 2.0) < quarter, np.abs(y) < quarter, np.abs(x) < quarter)
    core = np.ascontiguousarray(void[inner])
    dx, dy, dz = directional_connections(core, np.ones_like(core))
    print(f"    central cube of side {side / 2:g} mm: z against x {100 * (dz / dx - 1):+.2f} %, "
          f"against y {100 * (dz / dy - 1):+.2f} %, x against y {100 * (dx / dy - 1):+.2f} %")
    print(f"load average after: {os.getloadavg()}")


if __name__ == "__main__":
    main()
