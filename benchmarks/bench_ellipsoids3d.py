"""Benchmark of ellipsoids in the direct 3D packing (issue 11, items 2 and 3).

Prints, in one run, for a cube (default 20 mm) packed to a 3D void ratio (default
0.45) with the same seed:
  (a) the sphere packing: wall and CPU time, particles, particles per second;
  (b) the ellipsoid packing at an aspect ratio (default 2, third axis "minor"): the
      same figures and the ratios ellipsoids / spheres of wall and CPU time;
  (c) for both, the directional connections delta_x, delta_y, delta_z of the sample at
      eps and delta_z against their mean (the ellipsoids lie flat: not isotropic).

    python benchmarks/bench_ellipsoids3d.py [--side 20] [--target 0.45] [--aspect 2]
                                            [--threads 2] [--eps 0.4] [--seed 1]
                                            [--third-axis minor|major|mean]
"""

from __future__ import annotations

import argparse
import os
import time


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--side", type=float, default=20.0, help="cube side, mm")
    ap.add_argument("--target", type=float, default=0.45, help="3D void ratio to reach")
    ap.add_argument("--aspect", type=float, default=2.0, help="aspect ratio of the ellipsoids")
    ap.add_argument("--third-axis", default="minor")
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--eps", type=float, default=0.4, help="grid spacing, mm")
    ap.add_argument("--seed", type=int, default=1)
    args = ap.parse_args()

    import numpy as np

    from isa_data import ISAParams
    from isa_data.analysis import delta_anisotropy, directional_connections
    from isa_data.generator.direct3d import pack_direct3d, void_ratio
    from isa_data.generator.sampling import grid_axes, sample_particles, section_mask

    side = args.side
    spheres = ISAParams(domain="rectangle", width=side, length=side, height=side,
                        target_void_ratio=args.target, eps=args.eps, packing="direct3d")
    ellipsoids = spheres.replace(shape="ellipse", aspect_ratio=args.aspect,
                                 third_axis=args.third_axis)
    small = dict(width=5.0, length=5.0, height=5.0, target_void_ratio=0.6)
    for p in (spheres, ellipsoids):  # compile / load the kernels first
        pack_direct3d(p.replace(**small), 0, threads=args.threads)
    print(f"load average before: {os.getloadavg()}")

    results = {}
    for name, p in (("spheres", spheres), (f"ellipsoids (aspect {args.aspect:g})", ellipsoids)):
        t0, c0 = time.perf_counter(), time.process_time()
        parts = pack_direct3d(p, args.seed, threads=args.threads)
        wall, cpu = time.perf_counter() - t0, time.process_time() - c0
        results[name] = (wall, cpu)
        print(f"{name}: {side:g} mm cube to void ratio {void_ratio(parts, p):.4f}: "
              f"{wall:.2f} s wall, {cpu:.2f} s CPU ({args.threads} threads), {len(parts):,} "
              f"particles, {int(parts.generation.max()) + 1} generations, "
              f"{len(parts) / wall:,.0f} particles/s")
        z, y, x = grid_axes(p)
        mask = np.broadcast_to(section_mask(p, y, x), p.grid_shape)
        void = ~sample_particles(z, y, x, parts, threads=args.threads)
        d = directional_connections(void, mask)
        xy, zxy = delta_anisotropy(d)
        print(f"  delta x/y/z = {d[0]:.4f} / {d[1]:.4f} / {d[2]:.4f}; z against the mean of "
              f"x and y {100 * zxy:+.2f} %, x against y {100 * xy:+.2f} %")
    (ws, cs), (we, ce) = results.values()
    print(f"ellipsoids / spheres: {we / ws:.2f} wall, {ce / cs:.2f} CPU")
    print(f"load average after: {os.getloadavg()}")


if __name__ == "__main__":
    main()
