"""Benchmark of the grid-free measures of the default sample (issue 10 item 4).

Target: the continuous values (air voids with standard error, void surface area,
specific surfaces) of the default 100 x 60 mm sample (ISAParams(), seed 1) in under 5 s.
Printed next to the alternatives measured in the same run:

* the voxel analysis at eps 0.1 mm that a user would otherwise run to approach the
  surface (generation at eps 0.1 + ``isa_data.analyse``; ``--no-voxel`` skips it);
* a plain numpy/scipy Monte Carlo of the void fraction (uniform points, cKDTree of the
  sphere centres): its time for 10^5 points and, from its rate, the time it would need
  for the standard error of ours (marked "extrapolated").

Run: ``PYTHONPATH=$PWD python benchmarks/bench_continuous.py [--repeat 3] [--no-voxel]``
"""

from __future__ import annotations

import argparse
import math
import os
import time

import numpy as np

import isa_data
from isa_data.analysis import continuous_measures
from isa_data.generator.geometry import Window
from isa_data.generator.particles import Particles


def best(fn, repeat):
    times, out = [], None
    for _ in range(repeat):
        t = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - t)
    return min(times), out


def numpy_mc(p: Particles, w: Window, n: int, seed: int = 0):
    from scipy.spatial import cKDTree

    rng = np.random.default_rng(seed)
    rad = w.diameter / 2
    c, r = p.centres, p.a
    tree = cKDTree(c)
    rmax = float(r.max())
    inside = 0
    total = 0
    for _ in range(max(1, n // 50_000)):
        q = rng.uniform([-rad, -rad, 0], [rad, rad, w.height], (50_000, 3))
        q = q[q[:, 0] ** 2 + q[:, 1] ** 2 <= rad * rad]
        hits = np.zeros(q.shape[0], bool)
        for i, lst in enumerate(tree.query_ball_point(q, rmax)):
            if lst:
                d2 = ((c[lst] - q[i]) ** 2).sum(1)
                hits[i] = bool(np.any(d2 <= r[lst] ** 2))
        inside += int(hits.sum())
        total += q.shape[0]
    f = 1 - inside / total
    return f, math.sqrt(f * (1 - f) / total), total


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--no-voxel", action="store_true")
    args = ap.parse_args()
    params = isa_data.ISAParams()
    ds = isa_data.generate(params, seed=1)
    continuous_measures(ds)  # warm-up: loads numba's cache
    t_ours, out = best(lambda: continuous_measures(ds), args.repeat)
    cpu0 = time.process_time()
    continuous_measures(ds)
    cpu = time.process_time() - cpu0
    av, av_se = float(out.continuous_air_voids), float(out.continuous_air_voids_se)
    ss = float(out.continuous_specific_surface)
    print(f"default sample {params.diameter:g} x {params.height:g} mm, eps {params.eps} mm, "
          f"{ds.sizes['particle']:,} particles, {os.cpu_count()} CPUs")
    print(f"continuous_measures: {t_ours:.2f} s (best of {args.repeat}; {cpu:.2f} s CPU)  "
          f"target < 5 s")
    print(f"  air voids {av:.5f} +- {av_se:.1e}; surface {float(out.continuous_surface_area):,.0f}"
          f" +- {float(out.continuous_surface_area_se):.0f} mm2; specific surface {ss:.4f} mm-1;"
          f" per void volume {float(out.continuous_surface_per_void_volume):.3f} mm-1")
    an = isa_data.analyse(ds, continuous=False)
    print(f"  voxel at eps {params.eps}: air voids {float(an.air_voids):.5f}, specific surface "
          f"{float(an.specific_surface):.4f} mm-1")

    p, w = Particles.from_variables(ds), Window.from_attrs(ds.attrs)
    t_mc, (f, f_se, npts) = best(lambda: numpy_mc(p, w, 100_000), 1)
    need = t_mc * (f_se / av_se) ** 2
    print(f"numpy/scipy Monte Carlo, {npts:,} points: {t_mc:.2f} s, void fraction {f:.5f} +- "
          f"{f_se:.1e}; for +- {av_se:.1e} it would need {need:.0f} s (extrapolated): "
          f"ratio {need / t_ours:.0f}x")
    if not args.no_voxel:
        fine = params.replace(eps=0.1)
        t = time.perf_counter()
        dsf = isa_data.generate(fine, seed=1)
        tg = time.perf_counter() - t
        t = time.perf_counter()
        af = isa_data.analyse(dsf, continuous=False)
        ta = time.perf_counter() - t
        print(f"voxel analysis at eps 0.1 mm: generate {tg:.1f} s + analyse {ta:.1f} s = "
              f"{tg + ta:.1f} s: ratio {(tg + ta) / t_ours:.1f}x; air voids "
              f"{float(af.air_voids):.5f}, specific surface {float(af.specific_surface):.4f} mm-1 "
              f"({float(af.specific_surface) / ss - 1:+.1%} from the continuous value)")
    print(f"load average: {os.getloadavg()}")


if __name__ == "__main__":
    main()
