"""Benchmark of the ellipse packer (issue 11: at most 5 x the circle plane's time).

One plane in the author's configuration (100 x 100 mm rectangle, N0 = 500,
r0 = dr = 0.01 mm, target PVR 0.30) packed with ellipses of aspect ratio 2 (uniform
orientation, exact growth) against the circle plane of the same configuration, in one
process, interleaved plane by plane with the same seeds so that the machine's load
falls on both alike. Prints wall-clock and CPU (process) time, best and median, the
ratio, the particle counts and the load average.

    python benchmarks/bench_ellipses.py [--planes 10] [--aspect 2] [--growth exact]
                                        [--domain rectangle | disc]
"""

from __future__ import annotations

import argparse
import os
import time

import numpy as np


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--planes", type=int, default=10, help="planes of each kind (seeds 1..N)")
    ap.add_argument("--aspect", type=float, default=2.0, help="aspect ratio of the ellipses")
    ap.add_argument("--growth", default="exact", choices=("exact", "stepwise"))
    ap.add_argument("--domain", default="rectangle", choices=("rectangle", "disc"),
                    help="rectangle: the author's 100 x 100 mm; disc: D = 100 mm (default plane)")
    args = ap.parse_args()

    from isa_data import ISAParams
    from isa_data.generator.ellipses import pack_ellipse_plane_arrays
    from isa_data.generator.packing import pack_plane_arrays

    if args.domain == "rectangle":
        circle = ISAParams(domain="rectangle", width=100, length=100, n_first=500, r0=0.01,
                           dr=0.01, target_pvr=0.30, growth=args.growth)
    else:  # the default sample's plane: seeds scaled by area from the author's
        circle = ISAParams(diameter=100, r0=0.01, dr=0.01, target_pvr=0.30, growth=args.growth)
    ellipse = circle.replace(shape="ellipse", aspect_ratio=args.aspect)
    runs = {"circle": (pack_plane_arrays, circle), "ellipse": (pack_ellipse_plane_arrays, ellipse)}
    for fn, p in runs.values():  # compile / load the numba cache
        fn(p, np.random.default_rng(0))
    wall: dict[str, list[float]] = {k: [] for k in runs}
    cpu: dict[str, list[float]] = {k: [] for k in runs}
    count: dict[str, list[int]] = {k: [] for k in runs}
    for seed in range(1, args.planes + 1):
        for name, (fn, p) in runs.items():
            t0, c0 = time.perf_counter(), time.process_time()
            plane = fn(p, np.random.default_rng(seed))
            wall[name].append(time.perf_counter() - t0)
            cpu[name].append(time.process_time() - c0)
            count[name].append(len(plane))
    where = ("100 x 100 mm, N0 = 500" if args.domain == "rectangle"
             else f"disc D = 100 mm, N0 = {circle.first_seeds}")
    print(f"one plane, {where}, target 0.30, growth {args.growth}, "
          f"{args.planes} planes each, interleaved")
    for name in runs:
        w = np.array(wall[name]) * 1e3
        c = np.array(cpu[name]) * 1e3
        label = "circles" if name == "circle" else f"ellipses (aspect {args.aspect:g})"
        print(f"  {label:22s} wall best {w.min():7.1f} ms  median {np.median(w):7.1f} ms | "
              f"cpu best {c.min():7.1f} ms  median {np.median(c):7.1f} ms | "
              f"{np.mean(count[name]):.0f} particles")
    for kind, t in (("wall", wall), ("cpu", cpu)):
        best = min(t["ellipse"]) / min(t["circle"])
        med = np.median(t["ellipse"]) / np.median(t["circle"])
        print(f"  ratio ellipse / circle ({kind}): best {best:.2f}  median {med:.2f}"
              "   (target <= 5)")
    print(f"  load average {' '.join(f'{v:.2f}' for v in os.getloadavg())} on "
          f"{os.cpu_count()} cores")


if __name__ == "__main__":
    main()
