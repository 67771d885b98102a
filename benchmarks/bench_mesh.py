"""Benchmark of isa_data.mesh on the default sample (ISAParams(), seed 1; 149 x 249 x 249).

Targets (issue 6): surface mesh of the default sample <= 3 s; .vtu of the void phase
<= 5 s. Also times the skimage engine of surface_from_field (same closed surface).
Prints times (best of ``--repeat`` runs after a warm-up that loads numba's cache),
file sizes, and the ratio against the plain alternative a user would write:

* surface: ``skimage.measure.marching_cubes`` on the padded float field at level 0.5
  with default options, scaled to mm, written with ``meshio`` (binary STL). Its
  surface is *not* closed on 0/1 fields (ties on ambiguous faces), which is printed.
* volume: a naive hex mesher (8 corners per voxel, shared points merged with
  ``numpy.unique``) written with ``meshio`` to .vtu; and meshio's .vtu writer on our mesh.

Run: ``PYTHONPATH=$PWD python benchmarks/bench_mesh.py [--sample s.nc] [--repeat 3]``
"""

from __future__ import annotations

import argparse
import os
import tempfile
import time
from pathlib import Path

import meshio
import numpy as np
from skimage.measure import marching_cubes

import isa_data
from isa_data.mesh import (
    TriangleMesh,
    phase_field,
    surface_from_field,
    surface_mesh,
    voxel_mesh,
    write_surface,
    write_volume,
    write_vti,
)
from isa_data.schema import spacing


def best(fn, repeat):
    times, out = [], None
    for _ in range(repeat):
        t = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - t)
    return min(times), out


def mib(path):
    return os.path.getsize(path) / 2**20


def plain_surface(ds, path):
    field = phase_field(ds, "void")
    verts, faces, _, _ = marching_cubes(np.pad(field, 1).astype(float), 0.5)
    dz, dy, dx = spacing(ds)
    origin = np.array([ds[c].values[0] for c in ("z", "y", "x")])
    xyz = ((verts - 1) * [dz, dy, dx] + origin)[:, ::-1]
    meshio.write(path, meshio.Mesh(xyz, [("triangle", faces)]), file_format="stl", binary=True)
    return TriangleMesh(xyz, faces)


def plain_hex(ds, path):
    field = phase_field(ds, "void")
    dz, dy, dx = spacing(ds)
    k, j, i = np.nonzero(field)
    corners = np.array(
        [(0, 0, 0), (0, 0, 1), (0, 1, 1), (0, 1, 0), (1, 0, 0), (1, 0, 1), (1, 1, 1), (1, 1, 0)]
    )
    kk = (k[:, None] + corners[:, 0]).ravel()
    jj = (j[:, None] + corners[:, 1]).ravel()
    ii = (i[:, None] + corners[:, 2]).ravel()
    pts = np.column_stack([ii, jj, kk])
    uniq, inverse = np.unique(pts, axis=0, return_inverse=True)
    origin = np.array([ds[c].values[0] for c in ("x", "y", "z")])
    points = origin + (uniq - 0.5) * [dx, dy, dz]
    cells = inverse.reshape(-1, 8)
    meshio.write(path, meshio.Mesh(points, [("hexahedron", cells)]), file_format="vtu")
    return len(cells)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sample", help="sample .nc file (default: generate ISAParams(), seed 1)")
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--skip-plain", action="store_true", help="do not time the alternatives")
    args = ap.parse_args()

    if args.sample:
        ds = isa_data.open_sample(args.sample)
        what = args.sample
    else:
        t = time.perf_counter()
        ds = isa_data.generate(isa_data.ISAParams(), seed=1)
        what = f"isa_data.generate(ISAParams(), seed=1) in {time.perf_counter() - t:.1f} s"
    shape = ds["void"].shape
    print(
        f"sample: {what}; grid {shape}, air voids {float(ds['void'].sum() / ds['mask'].sum()):.3f}"
    )
    print(f"cpus: {os.cpu_count()}, load average {os.getloadavg()[0]:.2f}")
    tmp = Path(tempfile.mkdtemp(prefix="bench_mesh_"))

    # warm-up: numba kernels from cache, page faults
    surface_mesh(ds.isel(z=slice(0, 8)), "void")
    voxel_mesh(ds.isel(z=slice(0, 8)), "void")

    print("\n== surface (marching cubes, closed), target <= 3 s for the mesh ==")
    for phase in ("void", "matter"):
        t_mesh, mesh = best(lambda phase=phase: surface_mesh(ds, phase), args.repeat)
        t_stl, _ = best(lambda mesh=mesh: write_surface(mesh, tmp / "s.stl"), 1)
        t_ply, _ = best(lambda mesh=mesh: write_surface(mesh, tmp / "s.ply"), 1)
        closed = mesh.is_closed()
        print(
            f"{phase:6s}: mesh {t_mesh:.2f} s -> target {'met' if t_mesh <= 3 else 'NOT met'} "
            f"({mesh.n_faces:,} triangles, closed={closed}); "
            f"STL write {t_stl:.2f} s, {mib(tmp / 's.stl'):.1f} MiB; "
            f"PLY write {t_ply:.2f} s, {mib(tmp / 's.ply'):.1f} MiB"
        )
    field = phase_field(ds, "void")
    grid = {"spacing_zyx": spacing(ds)}
    t_one, _ = best(lambda: surface_from_field(field, threads=1, **grid), args.repeat)
    t_sk, sk = best(lambda: surface_from_field(field, engine="skimage", **grid), args.repeat)
    print(
        f"void surface_from_field: isa_data engine 1 thread {t_one:.2f} s; skimage engine "
        f"(Lewiner, level 0.51, snapped) {t_sk:.2f} s, {sk.n_faces:,} triangles; "
        f"ratio skimage / isa_data (1 thread) = {t_sk / t_one:.2f}"
    )
    t_smooth, _ = best(lambda: surface_mesh(ds, "void", smooth=5), 1)
    print(f"void with 5 Taubin iterations: {t_smooth:.2f} s")
    t_dec, dec = best(lambda: surface_mesh(ds, "void", decimate_to=0.25), 1)
    print(
        f"void decimated to 0.25: {t_dec:.2f} s, {dec.n_faces:,} triangles, "
        f"closed={dec.is_closed()}"
    )
    if not args.skip_plain:
        # Interleaved, best of each, so that load from other processes hits both alike.
        ours, plain_t = [], []
        for _ in range(args.repeat):
            t = time.perf_counter()
            write_surface(surface_mesh(ds, "void"), tmp / "s.stl")
            ours.append(time.perf_counter() - t)
            t = time.perf_counter()
            plain = plain_surface(ds, tmp / "plain.stl")
            plain_t.append(time.perf_counter() - t)
        print(
            f"void mesh + STL: isa_data {min(ours):.2f} s; plain skimage (level 0.5) + meshio "
            f"STL {min(plain_t):.2f} s, {mib(tmp / 'plain.stl'):.1f} MiB, "
            f"closed={plain.is_closed()}; ratio plain / isa_data = {min(plain_t) / min(ours):.2f}"
        )

    print("\n== voxel volume mesh of the void phase, target <= 5 s ==")
    t_hex, hexes = best(lambda: voxel_mesh(ds, "void"), args.repeat)
    n_cells = len(hexes.cells[0].data)
    runs = [("isa_data", True), ("isa_data", False), ("meshio", True)]
    for engine, comp in runs:
        t_vtu, _ = best(
            lambda e=engine, c=comp: write_volume(hexes, tmp / "v.vtu", compress=c, engine=e), 1
        )
        total = t_hex + t_vtu
        print(
            f"vtu ({engine} writer, zlib={comp}): mesh {t_hex:.2f} s + write {t_vtu:.2f} s = "
            f"{total:.2f} s ({n_cells:,} cells, {len(hexes.points):,} points), "
            f"{mib(tmp / 'v.vtu'):.1f} MiB -> target {'met' if total <= 5 else 'NOT met'}"
        )
        if (engine, comp) == ("isa_data", True):
            hex_total = total
        if (engine, comp) == ("meshio", True):
            print(f"  ratio meshio writer / isa_data writer (both zlib) = {total / hex_total:.2f}")
    t_msh, _ = best(lambda: write_volume(hexes, tmp / "v.msh"), 1)
    print(f"msh (Gmsh 4.1 binary): write {t_msh:.2f} s, {mib(tmp / 'v.msh'):.1f} MiB")
    t_vti, _ = best(lambda: write_vti(ds, tmp / "f.vti"), args.repeat)
    print(f"vti (phase uint8 + void_label int32): {t_vti:.2f} s, {mib(tmp / 'f.vti'):.1f} MiB")
    if not args.skip_plain:
        t_plain, n_plain = best(lambda: plain_hex(ds, tmp / "plain.vtu"), 1)
        assert n_plain == n_cells
        print(
            f"plain hex mesher (np.unique) + meshio vtu: {t_plain:.2f} s, "
            f"{mib(tmp / 'plain.vtu'):.1f} MiB; ratio plain / isa_data (zlib) = "
            f"{t_plain / hex_total:.2f}"
        )
    for p in tmp.iterdir():
        p.unlink()
    tmp.rmdir()


if __name__ == "__main__":
    main()
