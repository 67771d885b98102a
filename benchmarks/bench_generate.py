"""Benchmark of the ISA generator (issue: the generator's speed targets).

Prints
  (a) one plane in the author's configuration (100 x 100 mm, N0 = 500, r0 = dr = 0.01 mm,
      target 30 %), exact and stepwise growth, against a NumPy port of the author's
      algorithm run in the same process;
  (b) a whole default sample (disc D = 100 mm, height 60 mm, mu 0.8, target 0.3, eps 0.4 mm):
      packing, sampling, total, voxels per second, peak RSS; sampling against a NumPy
      bounding-box rasteriser;
  (c) the same sample at eps = 0.1 mm (about 6 x 10^8 voxels): time and peak RSS;
  (d) one default plane (disc D = 100 mm) at target PVR 0.3, 0.2 and 0.12 with the
      adaptive two-grid index against one fixed grid holding every circle, same run
      (both with the per-generation mate grid and the bounded overlap test).
Each part runs in its own process so that peak RSS belongs to that part alone.

    python benchmarks/bench_generate.py [--parts abcd] [--baseline-budget 120]
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))

TARGETS = {"a": "exact <= 80 ms per plane", "b": "<= 2 s total", "c": "<= 60 s, <= 3 GB RSS"}


def peak_rss_mb() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024


def best_of(fn, repeat):
    times = []
    for _ in range(repeat):
        t = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t)
    return min(times), float(np.median(times))


def part_a(budget: float) -> dict:
    from _baselines import pack_plane_numpy

    from isa_data import ISAParams
    from isa_data.generator.packing import pack_plane_arrays

    author = ISAParams(domain="rectangle", width=100, length=100, n_first=500)
    out = {}
    for growth in ("exact", "stepwise"):
        p = author.replace(growth=growth)
        pack_plane_arrays(p, np.random.default_rng(0))  # compile / load the cache
        seeds = iter(range(1, 1000))

        def one(p=p, s=seeds):
            return pack_plane_arrays(p, np.random.default_rng(next(s)))

        best, med = best_of(one, 10)
        out[growth] = {"best_ms": best * 1e3, "median_ms": med * 1e3}
    t = time.perf_counter()
    _, finished = pack_plane_numpy(100, 100, 500, ((0.45, 200), (0.35, 400), (0.0, 600)),
                                   0.01, 0.01, 0.30, np.random.default_rng(0), budget_s=budget)
    out["numpy_port_s"] = time.perf_counter() - t
    out["numpy_port_finished"] = finished
    return out


def part_b() -> dict:
    from _baselines import sample_spheres_numpy

    from isa_data import ISAParams, generate
    from isa_data.generator.sampling import grid_axes, sample_spheres
    from isa_data.generator.stacking import build_stack

    p = ISAParams()
    generate(ISAParams(diameter=20, height=5), seed=0)  # compile / load the cache
    threads = os.cpu_count() or 1
    t0 = time.perf_counter()
    stack = build_stack(p, 1, threads=threads)
    t1 = time.perf_counter()
    parts = stack.particles()
    z, y, x = grid_axes(p)
    keep = (parts.z + parts.r >= 0) & (parts.z - parts.r <= p.height)
    centres = parts.select(keep).centres
    t2 = time.perf_counter()
    field = sample_spheres(z, y, x, centres, parts.r[keep], threads=threads)
    t3 = time.perf_counter()
    t4 = time.perf_counter()
    ds = generate(p, seed=1, threads=threads)
    t5 = time.perf_counter()
    assert np.array_equal(~field & ds.mask.values, ds.void.values)
    t6 = time.perf_counter()
    ref = sample_spheres_numpy(z, y, x, centres, parts.r[keep])
    t7 = time.perf_counter()
    assert np.array_equal(ref, field), "NumPy baseline disagrees with the kernel"
    return {
        "threads": threads, "planes": len(stack.planes), "particles": int(keep.sum()),
        "voxels": int(field.size), "packing_s": t1 - t0, "sampling_s": t3 - t2,
        "generate_total_s": t5 - t4, "voxels_per_s": field.size / (t5 - t4),
        "numpy_sampling_s": t7 - t6, "air_voids": float(ds.air_voids),
        "peak_rss_mb": peak_rss_mb(),
    }


def part_c() -> dict:
    from isa_data import ISAParams, generate

    generate(ISAParams(diameter=20, height=5), seed=0)
    p = ISAParams(eps=0.1)
    t = time.perf_counter()
    ds = generate(p, seed=1)
    dt = time.perf_counter() - t
    return {"voxels": int(ds.void.size), "total_s": dt, "voxels_per_s": ds.void.size / dt,
            "air_voids": float(ds.air_voids), "peak_rss_mb": peak_rss_mb()}


def part_d() -> dict:
    from isa_data import ISAParams, packing

    adaptive = (packing._LARGE_RADIUS, packing._REGRID)
    single = (float("inf"), 0.0)  # every circle in one grid that never changes
    out = {}
    for pvr, repeat in ((0.3, 7), (0.2, 5), (0.12, 3)):
        p = ISAParams(target_pvr=pvr)
        row = {}
        for name, (radius, regrid) in (("adaptive", adaptive), ("single", single)):
            packing._LARGE_RADIUS, packing._REGRID = radius, regrid
            packing.pack_plane_arrays(p, np.random.default_rng(0))
            seeds = iter(range(1, 100))
            row[name] = best_of(lambda s=seeds, p=p: packing.pack_plane_arrays(
                p, np.random.default_rng(next(s))), repeat)[1]
        n = packing.pack_plane_arrays(p, np.random.default_rng(1)).r.size
        out[str(pvr)] = {**row, "circles": n}
    packing._LARGE_RADIUS, packing._REGRID = adaptive
    return out


def run_part(name: str, budget: float) -> dict:
    cmd = [sys.executable, __file__, "--child", name, "--baseline-budget", str(budget)]
    proc = subprocess.run(cmd, capture_output=True, text=True, check=False)
    if proc.returncode != 0:
        raise SystemExit(f"part {name} failed:\n{proc.stderr}")
    return json.loads(proc.stdout.strip().splitlines()[-1])


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--parts", default="abcd")
    ap.add_argument("--baseline-budget", type=float, default=300.0,
                    help="seconds the NumPy port of the packing may run (default 300)")
    ap.add_argument("--child", help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.child:
        fn = {"a": lambda: part_a(args.baseline_budget), "b": part_b, "c": part_c,
              "d": part_d}[args.child]
        print(json.dumps(fn()))
        return
    print(f"isa-data generator benchmark on {os.cpu_count()} CPUs")
    if "a" in args.parts:
        a = run_part("a", args.baseline_budget)
        e, s = a["exact"], a["stepwise"]
        print("(a) one plane, author's configuration (100 x 100 mm, N0 500, r0 = dr = 0.01 mm)")
        print(f"    exact growth    best {e['best_ms']:7.1f} ms  median {e['median_ms']:7.1f} ms"
              f"   target {TARGETS['a']}")
        print(f"    stepwise growth best {s['best_ms']:7.1f} ms  median {s['median_ms']:7.1f} ms")
        done = "" if a["numpy_port_finished"] else " (stopped at the time budget: a lower bound)"
        print(f"    NumPy port of the author's algorithm: {a['numpy_port_s']:.1f} s{done}")
        print(f"    ratio NumPy port / exact: {a['numpy_port_s'] * 1e3 / e['median_ms']:,.0f} x;"
              f" NumPy port / stepwise: {a['numpy_port_s'] * 1e3 / s['median_ms']:,.0f} x")
    if "b" in args.parts:
        b = run_part("b", args.baseline_budget)
        print(f"(b) default sample, D 100 mm, H 60 mm, mu 0.8, eps 0.4 mm ({b['threads']} threads)")
        print(f"    {b['planes']} planes, {b['particles']:,} spheres in the window, "
              f"{b['voxels']:,} voxels, air voids {100 * b['air_voids']:.2f} %")
        print(f"    packing {b['packing_s']:.2f} s, sampling {b['sampling_s']:.2f} s, "
              f"generate() total {b['generate_total_s']:.2f} s   target {TARGETS['b']}")
        print(f"    {b['voxels_per_s'] / 1e6:.1f} M voxels/s, peak RSS {b['peak_rss_mb']:.0f} MB")
        print(f"    NumPy bounding-box sampling {b['numpy_sampling_s']:.2f} s: ratio "
              f"{b['numpy_sampling_s'] / b['sampling_s']:.0f} x")
    if "c" in args.parts:
        c = run_part("c", args.baseline_budget)
        print(f"(c) same sample at eps 0.1 mm: {c['voxels']:,} voxels in {c['total_s']:.1f} s "
              f"({c['voxels_per_s'] / 1e6:.0f} M voxels/s), peak RSS {c['peak_rss_mb']:.0f} MB"
              f"   target {TARGETS['c']}")
    if "d" in args.parts:
        d = run_part("d", args.baseline_budget)
        print("(d) one plane, disc D 100 mm, median: adaptive two-grid index vs one fixed grid")
        for pvr, row in d.items():
            print(f"    target PVR {pvr:>4}: {row['circles']:6,} circles  adaptive "
                  f"{row['adaptive'] * 1e3:7.1f} ms  single grid {row['single'] * 1e3:7.1f} ms"
                  f"  ratio {row['single'] / row['adaptive']:.2f} x")


if __name__ == "__main__":
    main()
