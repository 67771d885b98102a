"""Where the time of a direct 3D packing goes, stage by stage (issue 11, item 3).

Wraps the packer's kernels with CPU-time counters (one thread, so that a stage's thread
time is its CPU time) and prints each stage's seconds, share and microseconds a sphere,
the rest (Python, allocations) as "python/other", and the sha256 of the packing (so
that a faster packer can be checked to pack the same spheres).

    python benchmarks/profile_direct3d.py [--side 25] [--target 0.35] [--seed 1]
"""

from __future__ import annotations

import argparse
import hashlib
import time
from collections import defaultdict

import numpy as np

# grow_generation: a generation's mates grid, static limits, contacts and growth, one call.
STAGES = ("prescreen", "screen_and_accept", "build_snapshot", "merge_snapshot", "tile_order",
          "file_range", "grow_generation", "new_index", "empty_grid")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--side", type=float, default=25.0, help="cube side, mm")
    ap.add_argument("--target", type=float, default=0.35, help="3D void ratio to reach")
    ap.add_argument("--seed", type=int, default=1)
    args = ap.parse_args()

    from isa_data import ISAParams
    from isa_data.generator import _direct3d_kernels as k
    from isa_data.generator import direct3d

    side = args.side
    params = ISAParams(domain="rectangle", width=side, length=side, height=side,
                       target_void_ratio=args.target, packing="direct3d")
    direct3d.pack_direct3d(params.replace(width=6.0, length=6.0, height=6.0,
                                          target_void_ratio=0.6), 0)  # compile first
    spent: dict[str, float] = defaultdict(float)
    calls: dict[str, int] = defaultdict(int)

    def timed(name, func):
        def run(*a, **kw):
            t = time.thread_time()
            try:
                return func(*a, **kw)
            finally:
                spent[name] += time.thread_time() - t
                calls[name] += 1
        return run

    for name in STAGES:
        if hasattr(k, name):
            setattr(k, name, timed(name, getattr(k, name)))
    t0, c0 = time.perf_counter(), time.process_time()
    p = direct3d.pack_direct3d(params, args.seed, threads=1)
    wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    digest = hashlib.sha256()
    for name in ("x", "y", "z", "r", "generation"):
        digest.update(np.ascontiguousarray(getattr(p, name)).tobytes())
    n = len(p)
    print(f"{side:g} mm cube to {args.target}, one thread: {wall:.2f} s wall, {cpu:.2f} s CPU, "
          f"{n:,} spheres, {int(p.generation.max()) + 1} generations, "
          f"{1e6 * cpu / n:.2f} us CPU a sphere; sha256 {digest.hexdigest()[:16]}")
    for name in sorted(spent, key=lambda s: -spent[s]):
        print(f"  {name:18s} {spent[name]:7.2f} s {100 * spent[name] / cpu:5.1f} %  "
              f"{calls[name]:6d} calls  {1e6 * spent[name] / n:5.2f} us a sphere")
    print(f"  {'python/other':18s} {cpu - sum(spent.values()):7.2f} s")


if __name__ == "__main__":
    main()
