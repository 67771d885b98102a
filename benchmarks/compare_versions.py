"""Interleaved timing of isa_data against another checkout of isa_data.

On a shared machine the time of one run drifts by a factor of two with the load of
other processes, so "before" and "after" figures from separate runs do not compare.
This runs both versions alternately in one process on the same input and prints the
best wall and CPU time of each, and whether their results agree. ``--what`` chooses
what is timed: ``analyse`` (a generated sample, default eps 0.2), ``generate`` (the
default 100 x 60 mm core, default eps 0.4, seed 1) or ``pack`` (one plane of the
author's configuration, 100 x 100 mm, 500 first seeds, target 0.30, seeds 1, 2, ...).

    PYTHONPATH=$PWD python benchmarks/compare_versions.py /path/to/old/checkout --eps 0.2
    PYTHONPATH=$PWD python benchmarks/compare_versions.py /path/to/old --what generate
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


def _analyse(other, args):
    ds = isa_data.generate(isa_data.ISAParams(eps=args.eps or 0.2), seed=1)
    print(f"sample eps {args.eps or 0.2}: {ds.void.shape} = {ds.void.size:.3g} points")
    runs = {"other": other.analyse, "this": isa_data.analyse}
    for fn in runs.values():
        fn(ds.isel(z=slice(0, 4)))  # load the cached kernels
    return {k: (lambda fn=fn: fn(ds)) for k, fn in runs.items()}


def _generate(other, args):
    eps = args.eps or 0.4
    print(f"generate ISAParams(eps={eps}), seed 1, threads {args.threads}")
    runs = {}
    for name, mod in (("other", other), ("this", isa_data)):
        mod.generate(mod.ISAParams(diameter=20, height=5), seed=0)  # load the cached kernels
        p = mod.ISAParams(eps=eps)
        runs[name] = lambda mod=mod, p=p: mod.generate(p, seed=1, threads=args.threads)
    return runs


def _pack(other, args):
    import importlib

    print("pack_plane_arrays: 100 x 100 mm, 500 first seeds, target 0.30, 10 planes a round")
    runs = {}
    for name, pkg in (("other", "other_isa_data"), ("this", "isa_data")):
        packing = importlib.import_module(f"{pkg}.generator.packing")
        params = importlib.import_module(f"{pkg}.params")
        p = params.ISAParams(domain="rectangle", width=100, length=100, n_first=500,
                             target_pvr=0.30)
        packing.pack_plane_arrays(p, np.random.default_rng(0))

        def run(packing=packing, p=p):
            return [packing.pack_plane_arrays(p, np.random.default_rng(s)).r
                    for s in range(1, 11)]

        runs[name] = run
    return runs


def _differ(a, b) -> list[str]:
    if isinstance(a, list):
        return [] if all(np.array_equal(x, y) for x, y in zip(a, b, strict=True)) else ["r"]
    out = []
    for v in a.data_vars:
        if v not in b or not np.array_equal(a[v].values, b[v].values,
                                            equal_nan=a[v].dtype.kind == "f"):
            out.append(v)
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("other", help="root of the other checkout (holding isa_data/)")
    ap.add_argument("--what", choices=("analyse", "generate", "pack"), default="analyse")
    ap.add_argument("--eps", type=float, default=None)
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--threads", type=int, default=2)
    args = ap.parse_args()
    other = load_other(args.other)
    runs = {"analyse": _analyse, "generate": _generate, "pack": _pack}[args.what](other, args)
    best = {k: (np.inf, np.inf) for k in runs}
    out = {}
    for i in range(args.rounds):
        # The order alternates, so that neither version always runs after the other.
        for name, fn in list(runs.items())[:: 1 if i % 2 == 0 else -1]:
            t, c = time.perf_counter(), time.process_time()
            out[name] = fn()
            wall, cpu = time.perf_counter() - t, time.process_time() - c
            best[name] = (min(best[name][0], wall), min(best[name][1], cpu))
            print(f"  {name:5s} {wall:7.2f} s wall {cpu:7.2f} s CPU")
    for name, (wall, cpu) in best.items():
        print(f"best {name:5s}: {wall:7.2f} s wall, {cpu:7.2f} s CPU")
    print(f"ratio other / this (best wall) = {best['other'][0] / best['this'][0]:.2f}, "
          f"(best CPU) = {best['other'][1] / best['this'][1]:.2f}")
    differ = _differ(out["other"], out["this"])
    print(f"variables that differ: {differ or 'none'}")
    a, b = out["other"], out["this"]
    for v in differ:
        if v in getattr(b, "data_vars", ()):
            x, y = a[v].values, b[v].values
            print(f"  {v}: max relative difference {np.nanmax(np.abs(x - y) / np.abs(x)):.2e}")


if __name__ == "__main__":
    main()
