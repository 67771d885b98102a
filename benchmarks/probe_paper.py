"""Probe: which sampling configuration do the paper's own numbers point to?

Generates a few stacks per planar void ratio (one stack per seed), samples each stack
on several grids (eps, dz) and windows (height), and prints, per sample, what the
paper's Tables 1-3 report: air voids, the number of void points N and of sample
points (N / air voids), <C_n> with 6, 18 and 26 neighbours, the share of the void
in the largest void, percolation, the Weibull fit of lambda, delta and its z excess.

Every line is one stack on one grid; the same stack (seed) is sampled on every grid,
so differences between grids are the grid's alone.

Usage::

    PYTHONPATH=. python benchmarks/probe_paper.py --pvr 0.3,0.45 --seeds 1,2 \
        --grids 1.0:1.0,0.4:0.4 --height 40
"""

from __future__ import annotations

import argparse
import sys
import warnings
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from isa_data.analysis.coordination import coordination, directional_connections  # noqa: E402
from isa_data.analysis.lattice import lattice_counts  # noqa: E402
from isa_data.analysis.voids import voids  # noqa: E402
from isa_data.analysis.weibull import fit_weibull  # noqa: E402
from isa_data.generator.sampling import grid_axes, sample_spheres, section_mask  # noqa: E402
from isa_data.generator.stacking import build_stack  # noqa: E402
from isa_data.params import ISAParams  # noqa: E402


def sample_field(parts: dict, params: ISAParams) -> tuple[np.ndarray, np.ndarray]:
    """Void and mask of a particle table on the grid of ``params`` (as generate does)."""
    z, y, x = grid_axes(params)
    inside = (parts["z"] + parts["r"] >= 0.0) & (parts["z"] - parts["r"] <= params.height)
    centres = np.column_stack([parts["x"][inside], parts["y"][inside], parts["z"][inside]])
    matter = sample_spheres(z, y, x, centres, parts["r"][inside], threads=1)
    mask2d = section_mask(params, y, x)
    void = ~matter & mask2d
    return void, np.broadcast_to(mask2d, void.shape)


def measure(void: np.ndarray, mask: np.ndarray, spacing: tuple[float, float, float],
            min_voxels: tuple[int, ...] = (1,)) -> dict[str, float]:
    """The paper's numbers of one void field."""
    out: dict[str, float] = {}
    n_void = int(void.sum())
    n_all = int(mask.sum())
    out["air_voids"] = n_void / n_all
    out["n_void"] = n_void
    out["n_points"] = n_all
    for c in (6, 18, 26):
        counts = lattice_counts(void, mask, connectivity=c, threads=1)
        out[f"cn{c}"] = coordination(void, mask, connectivity=c, counts=counts).mean
    d = directional_connections(void, mask, counts=counts)
    out["dx"], out["dy"], out["dz"] = (float(v) for v in d)
    dxy = 0.5 * (d[0] + d[1])
    out["z_excess"] = (d[2] - dxy) / dxy
    out["x_y"] = (d[0] - d[1]) / dxy
    table = voids(void, mask, spacing, min_voxels=1, threads=1)
    sizes = np.asarray(table.voxels)
    out["void_count"] = int(sizes.size)
    out["largest_share"] = float(sizes.max() / sizes.sum()) if sizes.size else float("nan")
    out["single_share"] = float((sizes == 1).mean()) if sizes.size else float("nan")
    out["percolates"] = bool(table.percolates)
    for m in min_voxels:
        # lambda = V / V_max over the voids kept (V_max: the largest void, always kept)
        lam = sizes[sizes >= m] / sizes.max()
        w = fit_weibull(lam)
        suffix = "" if m == min_voxels[0] else f"_m{m}"
        out["beta" + suffix], out["theta" + suffix] = w.beta, w.theta
        out["n_fit" + suffix] = int(lam.size)
    return out


COLUMNS = ("air_voids", "n_void", "n_points", "cn6", "cn18", "cn26", "z_excess", "x_y",
           "void_count", "largest_share", "single_share", "percolates", "beta", "theta")


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--pvr", default="0.3", help="target PVRs, comma separated")
    ap.add_argument("--seeds", default="1", help="seeds, comma separated")
    ap.add_argument("--grids", default="1.0:1.0", help="eps:dz pairs (mm), comma separated")
    ap.add_argument("--height", default="40", help="window heights (mm), comma separated")
    ap.add_argument("--diameter", type=float, default=100.0)
    ap.add_argument("--mu", type=float, default=0.8)
    ap.add_argument("--stacking-rule", default="centred", help="centred or resting")
    ap.add_argument("--wall", type=float, default=0.0,
                    help="also the z excess and air voids inside the disc shrunk by this "
                         "margin (mm), without the void ring along the mantle; 0: skip")
    ap.add_argument("--min-voxels", default="1",
                    help="smallest voids in the Weibull fit, comma separated (first: main)")
    args = ap.parse_args()
    warnings.simplefilter("ignore")
    mins = tuple(int(m) for m in args.min_voxels.split(","))
    columns = COLUMNS + tuple(f"{k}_m{m}" for m in mins[1:] for k in ("beta", "theta", "n_fit"))
    if args.wall > 0:
        columns += ("inner_air_voids", "inner_z_excess", "inner_percolates")
    grids = [tuple(float(v) for v in g.split(":")) for g in args.grids.split(",")]
    heights = [float(h) for h in args.height.split(",")]
    print("pvr seed eps dz H | " + " ".join(columns) + " | h_max_mean planes")
    for pvr in (float(p) for p in args.pvr.split(",")):
        for seed in (int(s) for s in args.seeds.split(",")):
            base = ISAParams(diameter=args.diameter, height=max(heights), mu=args.mu,
                             target_pvr=pvr, eps=grids[0][0], dz=grids[0][1],
                             stacking_rule=args.stacking_rule)
            stack = build_stack(base, seed, threads=2)
            table = stack.particles()
            parts = {"x": table.x, "y": table.y, "z": table.z, "r": table.a}
            h_mean = float(np.mean([p.h_max for p in stack.planes]))
            for height in heights:
                for eps, dz in grids:
                    params = base.replace(height=height, eps=eps, dz=dz)
                    void, mask = sample_field(parts, params)
                    m = measure(void, mask, (dz, eps, eps), mins)
                    if args.wall > 0:
                        _, y, x = grid_axes(params)
                        rad = args.diameter / 2.0 - args.wall
                        inner = np.broadcast_to((x[None, :] ** 2 + y[:, None] ** 2) <= rad**2,
                                                void.shape)
                        mi = measure(void & inner, inner, (dz, eps, eps), (1,))
                        m["inner_air_voids"] = mi["air_voids"]
                        m["inner_z_excess"] = mi["z_excess"]
                        m["inner_percolates"] = mi["percolates"]
                    vals = " ".join(_fmt(m[c]) for c in columns)
                    print(f"{pvr:.2f} {seed} {eps:g} {dz:g} {height:g} | {vals} | "
                          f"{h_mean:.2f} {len(stack.planes)}", flush=True)
    return 0


def _fmt(v: object) -> str:
    if isinstance(v, bool):
        return "T" if v else "F"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        return f"{v:.4g}"
    return str(v)


if __name__ == "__main__":
    sys.exit(main())
