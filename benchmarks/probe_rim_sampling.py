"""Why the voxel air voids of a small disc read low at a coarse grid (the mantle ring).

Prints, for one generated core (default 20 x 10 mm, seed 1), the voxel air voids at
eps 0.4 / 0.2 / 0.1 mm over the whole disc and over the inner discs r <= R - 1 and
R - 2 mm, next to the grid-free void fraction of the same windows
(``isa_data.generator.geometry.void_fraction``), and how many points of the sampling
lattice (``D / eps - 1`` per side, the paper's rule) fall in the outer annuli of the
disc against the number their area calls for.

    PYTHONPATH=$PWD python benchmarks/probe_rim_sampling.py [--diameter 20] [--height 10]
"""

from __future__ import annotations

import argparse

import numpy as np


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--diameter", type=float, default=20.0)
    ap.add_argument("--height", type=float, default=10.0)
    ap.add_argument("--seed", type=int, default=1)
    args = ap.parse_args()

    from isa_data import ISAParams, generate
    from isa_data.generator.geometry import Window, void_fraction
    from isa_data.generator.particles import Particles

    p = ISAParams(diameter=args.diameter, height=args.height, eps=0.4)
    R = args.diameter / 2.0
    radii = (R, R - 1.0, R - 2.0)
    parts = Particles.from_variables(generate(p, seed=args.seed, threads=2))
    exact = [void_fraction(parts, Window.disc(2 * r, args.height)) for r in radii]
    area = np.pi * R**2
    outer = void_fraction(parts, Window.disc(2 * (R - 0.1), args.height))
    ring = (exact[0].value * area - outer.value * np.pi * (R - 0.1) ** 2) / (
        area - np.pi * (R - 0.1) ** 2)
    print(f"grid-free void fraction of the outer 0.1 mm of the disc: {ring:.1%}")
    print("window            " + "".join(f"  r <= {r:<5g}" for r in radii))
    print("grid-free         " + "".join(f"  {f.value:8.4%}  " for f in exact)
          + "  (+- " + ", ".join(f"{f.standard_error:.4%}" for f in exact) + ")")
    for eps in (0.4, 0.2, 0.1):
        ds = generate(p.replace(eps=eps), seed=args.seed, threads=2)
        void, x, y = ds.void.values, ds.x.values, ds.y.values
        r = np.hypot(*np.meshgrid(x, y))
        cells = []
        for rin, f in zip(radii, exact, strict=True):
            v = float(void[np.broadcast_to(r <= rin, void.shape)].mean())
            cells.append(f"  {v:8.4%} ({100 * (v / f.value - 1):+.1f} %)")
        print(f"voxel eps {eps:<4g}    " + "".join(cells))
        counts = []
        for w in (0.1, 0.2, 0.4):
            n = int(((r > R - w) & (r <= R)).sum())
            want = np.pi * (R**2 - (R - w) ** 2) / eps**2
            counts.append(f"outer {w:g} mm: {n} points for {want:.0f}")
            if w == 0.1:
                # What the missing (or extra) points of the outermost ring would have seen.
                short = (want - n) * ring / (float(void[0][r <= R].size) * exact[0].value)
        print("    lattice points in the outer annuli: " + "; ".join(counts))
        print(f"    the outer 0.1 mm ring's missing points at its void fraction: {-short:+.1%}"
              " of the disc's void")


if __name__ == "__main__":
    main()
