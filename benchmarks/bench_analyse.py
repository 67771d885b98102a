"""Benchmark of isa_data.analyse against the same measures from the usual tools.

Prints the time of each measure and of the whole analysis, the time of an assembled
pipeline of the usual tools on the same field in the same run (porespy porosity
profile, scipy.ndimage label / convolve / distance_transform_edt, skimage marching
cubes + mesh area, scipy.stats Weibull fit), their ratio, and the peak memory.

Usage (from the project root)::

    PYTHONPATH=$PWD python benchmarks/bench_analyse.py              # default sample
    PYTHONPATH=$PWD python benchmarks/bench_analyse.py --eps 0.1 --no-baseline

Targets (issue 3): default sample <= 1 s and >= 8x faster than the pipeline;
eps 0.1 mm (about 6e8 points) <= 90 s with peak RSS <= 8 GB.
"""

from __future__ import annotations

import argparse
import os
import resource
import threading
import time
from collections.abc import Callable
from typing import Any

import numpy as np
from numba import njit

import isa_data
from isa_data import analysis as A
from isa_data.schema import spacing as grid_spacing
from isa_data.schema import voxel_dataset


def rss_gb() -> float:
    with open(f"/proc/{os.getpid()}/statm") as fh:
        return int(fh.read().split()[1]) * os.sysconf("SC_PAGE_SIZE") / 1e9


class PeakRSS:
    """Sample the resident set size every 5 ms while the block runs."""

    def __enter__(self) -> PeakRSS:
        self.start = rss_gb()
        self.peak = self.start
        self._stop = threading.Event()
        self._t = threading.Thread(target=self._run, daemon=True)
        self._t.start()
        return self

    def _run(self) -> None:
        while not self._stop.wait(0.005):
            self.peak = max(self.peak, rss_gb())

    def __exit__(self, *exc: object) -> None:
        self._stop.set()
        self._t.join()
        self.peak = max(self.peak, rss_gb())


def timed(fn: Callable[[], Any], repeat: int = 1) -> tuple[float, Any]:
    best, out = np.inf, None
    for _ in range(repeat):
        t = time.perf_counter()
        out = fn()
        best = min(best, time.perf_counter() - t)
    return best, out


@njit(cache=True)
def _paint_spheres(void, centres, radii, step):  # pragma: no cover - compiled
    nz, ny, nx = void.shape
    for i in range(len(radii)):
        cz, cy, cx = centres[i, 0], centres[i, 1], centres[i, 2]
        r = radii[i]
        for z in range(max(0, int((cz - r) / step)), min(nz, int((cz + r) / step) + 2)):
            for y in range(max(0, int((cy - r) / step)), min(ny, int((cy + r) / step) + 2)):
                for x in range(max(0, int((cx - r) / step)), min(nx, int((cx + r) / step) + 2)):
                    dz, dy, dx = z * step - cz, y * step - cy, x * step - cx
                    if dz * dz + dy * dy + dx * dx <= r * r:
                        void[z, y, x] = True


def stand_in(eps: float, seed: int = 1) -> Any:
    """Random overlapping spheres (r 1-4 mm) in a 100 x 60 mm disc, about 25 % void."""
    p = isa_data.ISAParams(eps=eps)
    nz, ny, nx = p.grid_shape
    rng = np.random.default_rng(seed)
    n = 9000
    centres = rng.uniform(0, 1, (n, 3)) * np.array([nz, ny, nx]) * eps
    radii = rng.uniform(1.0, 4.0, n)
    void = np.zeros((nz, ny, nx), bool)
    _paint_spheres(void, centres, radii, eps)
    y = (np.arange(ny) - (ny - 1) / 2) * eps
    x = (np.arange(nx) - (nx - 1) / 2) * eps
    disc = (y[:, None] ** 2 + x[None, :] ** 2) <= (p.diameter / 2) ** 2
    mask = np.broadcast_to(disc, void.shape).copy()
    void &= mask
    return voxel_dataset(void, mask, z=np.arange(nz) * eps, y=y, x=x)


def ours(void, mask, sp, repeat):
    rows = []
    t, _ = timed(lambda: A.lattice_counts(void, mask), repeat)
    rows.append(("air voids, profile, C_n, delta, surface (one pass)", t))
    t, _ = timed(lambda: A.radial_air_voids(void, mask, sp), repeat)
    rows.append(("radial profile", t))
    t, tab = timed(lambda: A.voids(void, mask, sp), repeat)
    rows.append(("voids: cc3d labels by slabs, table, percolation", t))
    t, _ = timed(lambda: A.fit_weibull(tab.lam), repeat)
    rows.append(("Weibull MLE + KS", t))
    t, _ = timed(lambda: A.matter_distance(void, mask, sp), repeat)
    rows.append(("matter distance (EDT + stats)", t))
    return rows


def baseline(void, mask, sp):
    import porespy as ps
    import scipy.ndimage as ndi
    from scipy import stats
    from skimage.measure import marching_cubes, mesh_surface_area

    rows = []
    vm = void & mask

    def porosity():
        prof = ps.metrics.porosity_profile(vm, axis=0)
        return prof, vm.sum() / mask.sum()

    rows.append(("porosity profile (porespy)", timed(porosity)[0]))

    def radial():
        nz, ny, nx = void.shape
        y, x = np.indices((ny, nx))
        cy, cx = np.argwhere(mask.any(axis=0)).mean(axis=0)
        b = (np.hypot((y - cy) * sp[1], (x - cx) * sp[2]) / 2.0).astype(int).ravel()
        nb = b.max() + 1
        return [
            np.bincount(b, vm[z].ravel(), nb) / np.maximum(np.bincount(b, mask[z].ravel(), nb), 1)
            for z in range(nz)
        ]

    rows.append(("radial profile (numpy bincount)", timed(radial)[0]))

    def coordination():
        cn = ndi.convolve(vm.astype(np.uint8), np.ones((3, 3, 3), np.uint8), mode="constant")
        hist = np.bincount(cn[vm] - 1, minlength=27)
        delta = [
            (vm[:, :, 1:] & vm[:, :, :-1]).sum(),
            (vm[:, 1:] & vm[:, :-1]).sum(),
            (vm[1:] & vm[:-1]).sum(),
        ]
        return hist, delta

    rows.append(("C_n (ndimage.convolve) + delta (numpy)", timed(coordination)[0]))

    def voids():
        lab, _ = ndi.label(vm)
        sizes = np.bincount(lab.ravel())[1:]
        boxes = ndi.find_objects(lab)
        top, bottom = np.unique(lab[-1]), np.unique(lab[0])
        rim = ndi.binary_dilation(~mask, structure=np.ones((1, 3, 3), bool)) & vm
        side = np.unique(lab[rim])
        return sizes, boxes, top, bottom, side

    t, (sizes, *_) = timed(voids)
    rows.append(("labels, sizes, boxes, contacts (ndimage)", t))

    def weibull():
        lam = sizes / sizes.max()
        b, _, th = stats.weibull_min.fit(lam, floc=0)
        return stats.kstest(lam, "weibull_min", args=(b, 0, th))

    rows.append(("Weibull fit + KS (scipy.stats)", timed(weibull)[0]))

    def surface():
        verts, faces, *_ = marching_cubes(vm.astype(np.float32), 0.5, spacing=sp)
        return mesh_surface_area(verts, faces)

    rows.append(("surface (marching cubes + mesh area)", timed(surface)[0]))

    def distance():
        d = ndi.distance_transform_edt(~vm, sampling=sp)[mask & ~vm]
        return d.mean(), d.max(), np.bincount((d / max(sp)).astype(int))

    rows.append(("matter distance (ndimage EDT)", timed(distance)[0]))
    return rows


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--eps", type=float, default=0.4, help="grid spacing, mm (default 0.4)")
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--stand-in", action="store_true", help="random spheres, not the generator")
    ap.add_argument("--no-baseline", action="store_true", help="skip the usual-tools pipeline")
    ap.add_argument("--repeat", type=int, default=3, help="best of N for isa-data (default 3)")
    args = ap.parse_args()

    t0 = time.perf_counter()
    if args.stand_in:
        ds = stand_in(args.eps, args.seed)
        source = "stand-in (random spheres in a disc)"
    else:
        ds = isa_data.generate(isa_data.ISAParams(eps=args.eps), seed=args.seed)
        source = f"isa_data.generate(ISAParams(eps={args.eps}), seed={args.seed})"
    t_make = time.perf_counter() - t0
    void = np.ascontiguousarray(ds["void"].values)
    mask = ds["mask"].values  # as analyse gets it (a broadcast view for generated samples)
    sp = grid_spacing(ds)
    nz, ny, nx = void.shape
    print(f"sample: {source}, {nz} x {ny} x {nx} = {void.size:.3g} points, "
          f"air voids {(void & mask).sum() / mask.sum():.3f}, made in {t_make:.1f} s")
    print(f"cpus usable: {len(os.sched_getaffinity(0))}, load average {os.getloadavg()[0]:.1f}")

    # compile / load cached kernels, weights of this spacing
    isa_data.analyse(ds.isel(z=slice(0, 4)))

    repeat = args.repeat if void.size < 5e7 else 1
    rss_before = rss_gb()
    cpu0 = time.process_time()
    with PeakRSS() as mem:
        t_total, out = timed(lambda: isa_data.analyse(ds), repeat)
    cpu = (time.process_time() - cpu0) / repeat
    print(f"\nisa_data.analyse(ds): {t_total:.3f} s wall (best of {repeat}), "
          f"{cpu:.3f} s CPU per run (all threads); "
          f"RSS {rss_before:.2f} GB before, peak {mem.peak:.2f} GB during "
          f"(+{mem.peak - rss_before:.2f} GB)")
    print(f"  voids {int(out.void_count)}, cn_mean {float(out.cn_mean):.2f}, "
          f"specific surface {float(out.specific_surface):.4f} mm-1, "
          f"matter distance mean {float(out.matter_distance_mean):.3f} mm")

    rows = ours(void, mask, sp, repeat)
    print("\nisa-data, per measure (array functions):")
    for name, t in rows:
        print(f"  {name:<52s} {t:8.3f} s")
    print(f"  {'sum of measures':<52s} {sum(t for _, t in rows):8.3f} s")

    if not args.no_baseline:
        base = baseline(void, np.ascontiguousarray(mask), sp)
        print("\nusual tools, same measures, same field:")
        for name, t in base:
            print(f"  {name:<52s} {t:8.3f} s")
        t_base = sum(t for _, t in base)
        print(f"  {'total':<52s} {t_base:8.3f} s")
        print(f"\nratio usual tools / isa_data.analyse: {t_base / t_total:.1f}x "
              f"(target >= 8x; analyse target <= 1 s: {'met' if t_total <= 1 else 'NOT met'})")
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1e6
    print(f"process peak RSS (incl. making the sample{'' if args.no_baseline else ', baseline'}): "
          f"{peak:.2f} GB")


if __name__ == "__main__":
    main()
