"""Benchmark: the cost of the Weibull goodness of fit on the default sample.

Generates the default sample (D 100, H 60 mm, eps 0.4 mm, target_pvr 0.30, seed 1), then
times, interleaved (the machine is shared and noisy; medians of ``--repeat`` runs):

* ``weibull_gof`` alone on its voids (199 resamples, the default);
* ``analyse`` with the bootstrap (the default) and with ``weibull_test="none"`` (the
  alternative: only the paper's naive KS), one thread, and their ratio.

Usage (from the project root)::

    PYTHONPATH=$PWD python benchmarks/bench_weibull.py [--repeat 5] [--resamples 199]
"""

from __future__ import annotations

import argparse
import os
import time

import numpy as np

import isa_data
from isa_data.analysis import weibull_gof


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--resamples", type=int, default=199)
    args = ap.parse_args()
    p = isa_data.ISAParams(diameter=100, height=60, target_pvr=0.30, mu=0.8, eps=0.4)
    ds = isa_data.generate(p, seed=1)
    out = isa_data.analyse(ds, threads=1, weibull_resamples=args.resamples)  # compile
    voxels = out["void_voxels"].values
    gof, with_test, without = [], [], []
    for _ in range(args.repeat):
        t = time.perf_counter()
        weibull_gof(voxels, resamples=args.resamples)
        gof.append(time.perf_counter() - t)
        t = time.perf_counter()
        isa_data.analyse(ds, threads=1, weibull_resamples=args.resamples)
        with_test.append(time.perf_counter() - t)
        t = time.perf_counter()
        isa_data.analyse(ds, threads=1, weibull_test="none")
        without.append(time.perf_counter() - t)
    g, a, b = (float(np.median(x)) for x in (gof, with_test, without))
    print(f"default sample: {voxels.size} voids, {int((voxels == 1).sum())} single voxels, "
          f"largest {int(voxels.max())} voxels")
    print(f"weibull_gof, {args.resamples} resamples: {g:.3f} s "
          f"({1e3 * g / args.resamples:.2f} ms per resample)")
    print(f"analyse, 1 thread: with the bootstrap {a:.3f} s, weibull_test='none' {b:.3f} s, "
          f"ratio {a / b:.2f}")
    print(f"load average: {' '.join(f'{x:.2f}' for x in os.getloadavg())}")


if __name__ == "__main__":
    main()
