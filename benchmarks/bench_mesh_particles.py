"""Benchmark of the surface meshes built from the particles (issue 11 item 4).

Target: meshing the void of the default 100 x 60 mm sample (ISAParams(), seed 1) from
its particle table at twice the voxel resolution (0.2 mm) in under 20 s and 4 GB.
Printed for five meshers of the same sample in the same run: the voxel surface
(``surface_mesh``, the mesher it replaces for CFD), and the particle surface on the straight
lattice (``warp=False``) and on the warped lattice (the default: lattice points moved into
the gaps no lattice edge sees), each with the marching-cubes triangles only (the default)
and split (``split=True``, ``--split``: every edge split at a point of the true surface): time
(wall and CPU), peak memory (RSS sampled every 20 ms by psutil, above the RSS before the
call), triangles, closedness, and the enclosed volume against the continuous void volume
(``void_fraction``), the quantity a CFD user sets porosity by (target: within 1 %).

Run: ``PYTHONPATH=$PWD python benchmarks/bench_mesh_particles.py [--refine 2]``
"""

from __future__ import annotations

import argparse
import os
import threading
import time

import psutil

import isa_data
from isa_data.generator.geometry import Window, void_fraction
from isa_data.generator.particles import Particles
from isa_data.mesh import particle_surface_mesh, surface_mesh


def measured(fn):
    proc = psutil.Process()
    base = proc.memory_info().rss
    peak = [base]
    done = threading.Event()

    def watch():
        while not done.is_set():
            peak[0] = max(peak[0], proc.memory_info().rss)
            time.sleep(0.02)

    th = threading.Thread(target=watch)
    th.start()
    t = time.perf_counter()
    c = time.process_time()
    out = fn()
    wall, cpu = time.perf_counter() - t, time.process_time() - c
    done.set()
    th.join()
    return out, wall, cpu, max(peak[0], proc.memory_info().rss), base


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--refine", type=int, default=2)
    args = ap.parse_args()
    ds = isa_data.generate(isa_data.ISAParams(), seed=1)
    f = void_fraction(Particles.from_variables(ds), Window.from_attrs(ds.attrs))
    # warm-up on a small sample: loads numba's cache of every kernel
    particle_surface_mesh(isa_data.generate(isa_data.ISAParams(diameter=8, height=3), seed=1))
    print(f"default sample, {ds.sizes['particle']:,} particles; continuous void volume "
          f"{f.void_volume:,.0f} +- {f.void_volume_se:.0f} mm3")
    times = {}
    r = args.refine
    for name, fn in (
        ("voxel surface (eps 0.4)", lambda: surface_mesh(ds, "void")),
        (f"particles, refine {r}, straight lattice (--no-warp)",
         lambda: particle_surface_mesh(ds, "void", refine=r, warp=False)),
        (f"particles, refine {r}, straight lattice, split (--split --no-warp)",
         lambda: particle_surface_mesh(ds, "void", refine=r, split=True, warp=False)),
        (f"particles, refine {r}, warped lattice (the default)",
         lambda: particle_surface_mesh(ds, "void", refine=r)),
        (f"particles, refine {r}, warped lattice, split (--split)",
         lambda: particle_surface_mesh(ds, "void", refine=r, split=True)),
    ):
        m, wall, cpu, peak, base = measured(fn)
        times[name] = wall
        print(f"{name}: {wall:.1f} s ({cpu:.1f} s CPU), peak RSS {peak / 2**30:.2f} GiB "
              f"(+{(peak - base) / 2**30:.2f} GiB), {m.n_faces:,} triangles, closed "
              f"{m.is_closed()}, volume {m.volume:,.0f} mm3 ({m.volume / f.void_volume - 1:+.2%})",
              flush=True)
        del m
    t = list(times.values())
    print(f"time ratios: warped / straight {t[3] / t[1]:.2f}x, warped split / straight split "
          f"{t[4] / t[2]:.2f}x, warped split / straight {t[4] / t[1]:.2f}x; "
          "targets < 20 s, < 4 GB, volume within 1 %")
    print(f"load average: {os.getloadavg()}")


if __name__ == "__main__":
    main()
