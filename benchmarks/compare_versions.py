"""Interleaved timing of isa_data.analyse against another checkout of isa_data.

On a shared machine the time of one run drifts by a factor of two with the load of
other processes, so "before" and "after" figures from separate runs do not compare.
This runs both versions alternately in one process on the same sample and prints the
best wall and CPU time of each, and whether their results agree.

    PYTHONPATH=$PWD python benchmarks/compare_versions.py /path/to/old/checkout --eps 0.2
"""

from __future__ import annotations

import argparse
import importlib.util
import sys
import time

import numpy as np

import isa_data


def load_other(root: str):
    spec = importlib.util.spec_from_file_location(
        "other_isa_data", f"{root}/isa_data/__init__.py",
        submodule_search_locations=[f"{root}/isa_data"],
    )
    mod = importlib.util.module_from_spec(spec)
    sys.modules["other_isa_data"] = mod
    spec.loader.exec_module(mod)
    return mod


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("other", help="root of the other checkout (holding isa_data/)")
    ap.add_argument("--eps", type=float, default=0.2)
    ap.add_argument("--rounds", type=int, default=3)
    args = ap.parse_args()
    other = load_other(args.other)
    ds = isa_data.generate(isa_data.ISAParams(eps=args.eps), seed=1)
    print(f"sample eps {args.eps}: {ds.void.shape} = {ds.void.size:.3g} points")
    runs = {"other": other.analyse, "this": isa_data.analyse}
    for fn in runs.values():
        fn(ds.isel(z=slice(0, 4)))  # load the cached kernels
    best = {k: (np.inf, np.inf) for k in runs}
    out = {}
    for _ in range(args.rounds):
        for name, fn in runs.items():
            t, c = time.perf_counter(), time.process_time()
            out[name] = fn(ds)
            wall, cpu = time.perf_counter() - t, time.process_time() - c
            best[name] = (min(best[name][0], wall), min(best[name][1], cpu))
            print(f"  {name:5s} {wall:7.2f} s wall {cpu:7.2f} s CPU")
    for name, (wall, cpu) in best.items():
        print(f"best {name:5s}: {wall:7.2f} s wall, {cpu:7.2f} s CPU")
    print(f"ratio other / this (best wall) = {best['other'][0] / best['this'][0]:.2f}, "
          f"(best CPU) = {best['other'][1] / best['this'][1]:.2f}")
    a, b = out["other"], out["this"]
    differ = [v for v in a.data_vars if not np.array_equal(a[v].values, b[v].values,
                                                           equal_nan=a[v].dtype.kind == "f")]
    print(f"variables that differ: {differ or 'none'}")
    for v in differ:
        x, y = a[v].values, b[v].values
        print(f"  {v}: max relative difference {np.nanmax(np.abs(x - y) / np.abs(x)):.2e}")


if __name__ == "__main__":
    main()
