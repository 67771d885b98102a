"""Peak memory of each stage of isa_data.analyse, in bytes per grid point.

Builds an n^3 field of random overlapping spheres (about 15 % void) with the mask a
read-only broadcast view of one plane, as the generator and the CT importer make it,
then runs the whole analysis and each of its stages, resetting the kernel's peak
resident set (``/proc/self/clear_refs``) before each, and prints the peak above the
resident set before the stage, per grid point (the void field itself is 1 byte a
point). Issue 5 asks for import + segment + analyse within 3 bytes a point of an
8-bit stack, so the analysis may add at most about 2.

The whole analysis runs first, so its figure is clean; a later stage can read low
where it reuses memory the allocator kept from an earlier one (freed memory below
glibc's mmap threshold stays resident).

Run from the project root::

    PYTHONPATH=$PWD python benchmarks/mem_analyse.py --size 512
"""

from __future__ import annotations

import argparse
import os
import time

import numpy as np
from numba import njit

import isa_data
from isa_data import analysis as A
from isa_data.schema import voxel_dataset

_PAGE = os.sysconf("SC_PAGE_SIZE")


def rss() -> int:
    with open("/proc/self/statm") as fh:
        return int(fh.read().split()[1]) * _PAGE


def hwm() -> int:
    with open("/proc/self/status") as fh:
        for line in fh:
            if line.startswith("VmHWM:"):
                return int(line.split()[1]) * 1024
    raise RuntimeError("no VmHWM in /proc/self/status")


def reset_hwm() -> None:
    with open("/proc/self/clear_refs", "w") as fh:
        fh.write("5")


@njit(cache=True)
def _paint(void, centres, radii):  # pragma: no cover - compiled
    nz, ny, nx = void.shape
    for i in range(len(radii)):
        c0, c1, c2, r = centres[i, 0], centres[i, 1], centres[i, 2], radii[i]
        for z in range(max(0, int(c0 - r)), min(nz, int(c0 + r) + 2)):
            for y in range(max(0, int(c1 - r)), min(ny, int(c1 + r) + 2)):
                for x in range(max(0, int(c2 - r)), min(nx, int(c2 + r) + 2)):
                    if (z - c0) ** 2 + (y - c1) ** 2 + (x - c2) ** 2 <= r * r:
                        void[z, y, x] = True


def field(n: int, seed: int = 0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    void = np.zeros((n, n, n), bool)
    r_mean = 0.016 * n
    count = int(0.17 * n**3 / (4 / 3 * np.pi * r_mean**3 * 1.2))
    _paint(void, rng.uniform(0, n, (count, 3)), rng.uniform(0.008, 0.024, count) * n)
    return void


def stage(name: str, fn, points: int) -> object:
    before = rss()
    reset_hwm()
    t = time.perf_counter()
    c = time.process_time()
    out = fn()
    wall, cpu = time.perf_counter() - t, time.process_time() - c
    extra = hwm() - before
    print(f"  {name:<34s} peak +{extra / 2**20:8.0f} MiB = {extra / points:5.2f} B/point, "
          f"{wall:6.2f} s wall, {cpu:6.2f} s CPU")
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--size", type=int, default=512)
    ap.add_argument("--threads", type=int, default=None)
    args = ap.parse_args()
    n = args.size
    void = field(n)
    mask = np.broadcast_to(np.ones((n, n), bool), void.shape)
    c = (np.arange(n) + 0.5) * 0.05
    ds = voxel_dataset(void, mask, z=c, y=c - c.mean(), x=c - c.mean(), trusted=True)
    isa_data.analyse(ds.isel(z=slice(0, 4)))  # load the cached kernels
    sp = (0.05, 0.05, 0.05)
    th = args.threads
    print(f"field {n}^3 = {void.size / 2**20:.0f} MiB of bool, air voids {void.mean():.3f}, "
          f"mask a broadcast view; baseline RSS {rss() / 2**20:.0f} MiB")
    stage("isa_data.analyse (whole)", lambda: isa_data.analyse(ds, threads=th), void.size)
    stage("lattice_counts", lambda: A.lattice_counts(void, mask, threads=th), void.size)
    stage("radial_air_voids", lambda: A.radial_air_voids(void, mask, sp, threads=th), void.size)
    stage("voids (labels + table)", lambda: A.voids(void, mask, sp, threads=th), void.size)
    stage("matter_distance", lambda: A.matter_distance(void, mask, sp, threads=th), void.size)


if __name__ == "__main__":
    main()
