"""Probe: where does the z excess of delta come from?

For a few stacks (seeds) at one planar void ratio, prints the air voids and the z
excess of delta, (delta_z - delta_xy) / delta_xy, on several isotropic grids, for
several ways of placing the spheres of a packed plane in z:

* ``centre``: the method file's rule, every sphere centred on its plane's height
  k_i, planes at k_{i+1} = k_i + h_max_i (1 - mu) (what ``generate`` does);
* ``diameter``: the same with h_max read as the largest diameter (spacing doubled);
* ``base``: every sphere resting on its plane's level (centre at k_i + r);
* ``jitter``: diagnostic only, not a reading of the method: each sphere's centre moved
  by a uniform random offset within +-(plane spacing)/2, which removes the layering
  of the matter (centres uniform in z) but keeps each plane's spheres side by side;
* ``spread``: diagnostic only: each sphere's centre moved by a uniform offset within
  +-its own radius, so that the spheres of a plane no longer share a height;
* ``shuffle``: diagnostic only: each sphere keeps its plane and radius but takes a
  uniform random centre in the disc, so that a plane is no longer a packing (its
  spheres overlap, a Boolean layer).

Also the grid-free version of the excess: S2 along z over S2 along x at physical lags
r, from one fine grid (``--fine``), where S2(r) is the probability that two sample
points r apart along an axis are both void. delta_a on a grid of step r is S2_a(r) / p
up to discretisation, so the excess at lag r is what a grid of step r reports.

Usage::

    PYTHONPATH=. python benchmarks/probe_anisotropy.py --pvr 0.3 --seeds 1,2 --eps 0.4,1.0
"""

from __future__ import annotations

import argparse
import sys
import warnings
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from isa_data.analysis.coordination import directional_connections  # noqa: E402
from isa_data.generator.sampling import grid_axes, sample_spheres, section_mask  # noqa: E402
from isa_data.generator.stacking import build_stack  # noqa: E402
from isa_data.params import ISAParams  # noqa: E402


def placements(stack, mu: float, rng: np.random.Generator) -> dict[str, dict[str, np.ndarray]]:
    """Sphere tables (x, y, z, r; z in stack coordinates) for each placement rule."""
    counts = [p.r.size for p in stack.planes]
    x = np.concatenate([p.x for p in stack.planes])
    y = np.concatenate([p.y for p in stack.planes])
    r = np.concatenate([p.r for p in stack.planes])
    h = np.array([p.h_max for p in stack.planes])
    steps = h[:-1] * (1.0 - mu)
    k = np.concatenate([[0.0], np.cumsum(steps)])
    k2 = np.concatenate([[0.0], np.cumsum(2.0 * steps)])
    zc = np.repeat(k, counts)
    spacing = np.repeat(np.concatenate([steps, steps[-1:]]), counts)
    radius = 0.5 * float(np.ptp(np.concatenate([x, y])))  # the disc's (bounding) radius
    rho = radius * np.sqrt(rng.uniform(0.0, 1.0, x.size))
    phi = rng.uniform(0.0, 2.0 * np.pi, x.size)
    sx, sy = rho * np.cos(phi), rho * np.sin(phi)
    return {
        "centre": {"x": x, "y": y, "z": zc, "r": r},
        "diameter": {"x": x, "y": y, "z": np.repeat(k2, counts), "r": r},
        "base": {"x": x, "y": y, "z": zc + r, "r": r},
        "jitter": {"x": x, "y": y, "z": zc + rng.uniform(-0.5, 0.5, zc.size) * spacing,
                   "r": r},
        "spread": {"x": x, "y": y, "z": zc + rng.uniform(-1.0, 1.0, zc.size) * r, "r": r},
        "shuffle": {"x": sx, "y": sy, "z": zc, "r": r},
    }


def field(parts: dict[str, np.ndarray], params: ISAParams, bottom: float):
    z, y, x = grid_axes(params)
    zp = parts["z"] - bottom
    inside = (zp + parts["r"] >= 0.0) & (zp - parts["r"] <= params.height)
    c = np.column_stack([parts["x"][inside], parts["y"][inside], zp[inside]])
    matter = sample_spheres(z, y, x, c, parts["r"][inside], threads=2)
    mask2d = section_mask(params, y, x)
    return ~matter & mask2d, np.broadcast_to(mask2d, matter.shape)


def s2_excess(void: np.ndarray, mask: np.ndarray, lag: int) -> float:
    """S2_z(lag) / S2_x(lag) - 1 (both over pairs of sample points)."""
    vz = (void[lag:] & void[:-lag]).sum() / (mask[lag:] & mask[:-lag]).sum()
    vx = (void[:, :, lag:] & void[:, :, :-lag]).sum() / (mask[:, :, lag:] & mask[:, :, :-lag]).sum()
    return float(vz / vx - 1.0)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--pvr", type=float, default=0.3)
    ap.add_argument("--mu", type=float, default=0.8)
    ap.add_argument("--seeds", default="1,2")
    ap.add_argument("--eps", default="0.4,1.0", help="isotropic grid steps (mm)")
    ap.add_argument("--diameter", type=float, default=50.0)
    ap.add_argument("--height", type=float, default=20.0)
    ap.add_argument("--rules", default="centre,diameter,base,jitter")
    ap.add_argument("--fine", type=float, default=0.0,
                    help="fine grid step (mm) for the grid-free S2 excess; 0: skip")
    ap.add_argument("--lags", default="0.2,0.4,0.6,0.8,1.0,1.3", help="S2 lags (mm)")
    ap.add_argument("--wall", type=float, default=5.0,
                    help="also measure inside the disc shrunk by this margin (mm): without "
                         "the void ring that the packing leaves along the mantle; 0: skip")
    args = ap.parse_args()
    warnings.simplefilter("ignore")
    eps_list = [float(e) for e in args.eps.split(",")]
    rules = args.rules.split(",")
    print("rule seed eps | air_voids delta_x delta_y delta_z z_excess | inner: air_voids z_excess")
    for seed in (int(s) for s in args.seeds.split(",")):
        # Twice the height's margin: the "diameter" rule needs the stack twice as tall.
        build = ISAParams(diameter=args.diameter, height=2 * args.height + 24, mu=args.mu,
                          target_pvr=args.pvr)
        stack = build_stack(build, seed, threads=2)
        tables = placements(stack, args.mu, np.random.default_rng(seed))
        bottom = 2.0 * stack.r_max  # complete for every rule (spheres reach 2 r above)
        for rule in rules:
            parts = tables[rule]
            for eps in eps_list:
                params = ISAParams(diameter=args.diameter, height=args.height, eps=eps)
                void, mask = field(parts, params, bottom)
                d = directional_connections(void, mask)
                dxy = 0.5 * (d[0] + d[1])
                inner = ""
                if args.wall > 0:
                    _, y, x = grid_axes(params)
                    rad = args.diameter / 2.0 - args.wall
                    m2 = (x[None, :] ** 2 + y[:, None] ** 2) <= rad * rad
                    mi = np.broadcast_to(m2, void.shape)
                    vi = void & mi
                    di = directional_connections(vi, mi)
                    dxyi = 0.5 * (di[0] + di[1])
                    inner = f" | {vi.sum() / mi.sum():.4f} {(di[2] - dxyi) / dxyi:+.4f}"
                print(f"{rule} {seed} {eps:g} | {void.sum() / mask.sum():.4f} "
                      f"{d[0]:.4f} {d[1]:.4f} {d[2]:.4f} {(d[2] - dxy) / dxy:+.4f}{inner}",
                      flush=True)
            if args.fine > 0:
                params = ISAParams(diameter=args.diameter, height=args.height, eps=args.fine)
                void, mask = field(parts, params, bottom)
                lags = [float(v) for v in args.lags.split(",")]
                text = " ".join(f"r={lag:g}:{s2_excess(void, mask, round(lag / args.fine)):+.4f}"
                                for lag in lags)
                print(f"{rule} {seed} S2 excess at fine {args.fine:g} mm "
                      f"(air voids {void.sum() / mask.sum():.4f}): {text}", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
