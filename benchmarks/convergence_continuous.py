"""How the voxel measures converge to the grid-free values of the same particles.

One stack per seed (the stack does not depend on eps), sampled at each eps, analysed
(``isa_data.analyse``: air voids by point counting, Crofton surface), and compared with
the continuous values from the particles (``continuous_measures``). Prints per eps the
voxel value, its difference from the continuous one, and the ratio of successive
differences (2 for first-order convergence in eps, 4 for second-order), and the
Richardson extrapolation 2 S(eps/2) - S(eps) of the surface.

Run: ``PYTHONPATH=$PWD python benchmarks/convergence_continuous.py [--diameter 50 --height 20]``
"""

from __future__ import annotations

import argparse
import time

import isa_data
from isa_data.analysis import continuous_measures


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--diameter", type=float, default=50.0)
    ap.add_argument("--height", type=float, default=20.0)
    ap.add_argument("--eps", type=float, nargs="+", default=[0.4, 0.2, 0.1])
    ap.add_argument("--seeds", type=int, nargs="+", default=[1, 2])
    args = ap.parse_args()
    names = [("air_voids", "continuous_air_voids"),
             ("specific_surface", "continuous_specific_surface"),
             ("surface_per_void_volume", "continuous_surface_per_void_volume")]
    for seed in args.seeds:
        base = isa_data.ISAParams(diameter=args.diameter, height=args.height, eps=args.eps[0])
        t = time.perf_counter()
        cont = continuous_measures(isa_data.generate(base, seed=seed), line_spacing=0.1,
                                   surface_step=0.1)
        tc = time.perf_counter() - t
        print(f"\nseed {seed}: {args.diameter:g} x {args.height:g} mm core "
              f"(continuous values in {tc:.1f} s incl. generation)")
        rows = {}
        for eps in args.eps:
            ds = isa_data.generate(base.replace(eps=eps), seed=seed)
            rows[eps] = isa_data.analyse(ds, continuous=False)
        for vox, con in names:
            c = float(cont[con])
            se = float(cont[con].attrs["standard_error"])
            print(f"  {vox}: continuous {c:.5f} +- {se:.1e}")
            prev = None
            for eps in args.eps:
                v = float(rows[eps][vox])
                diff = v - c
                ratio = f"  diff ratio {prev / diff:5.2f}" if prev not in (None, 0) and diff else ""
                print(f"    eps {eps:<5g} voxel {v:.5f}  diff {diff:+.5f} ({diff / c:+.1%}){ratio}")
                prev = diff
            if vox != "air_voids" and len(args.eps) >= 2:
                a, b = (float(rows[e][vox]) for e in args.eps[-2:])
                e1, e0 = args.eps[-1], args.eps[-2]
                print(f"    Richardson 2 S({e1:g}) - S({e0:g}) = {2 * b - a:.5f}")


if __name__ == "__main__":
    main()
