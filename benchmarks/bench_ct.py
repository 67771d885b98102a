"""Benchmark: import and segment a 512^3 8-bit CT stack; compare with the analysis alone.

Targets (issue 5, item 8): import + segment + analyse in at most 2 x the analysis alone,
with peak memory at most 3 x the stack's bytes.

Each measurement runs in a fresh Python process, so that its peak resident memory
(``resource.getrusage(RUSAGE_SELF).ru_maxrss``) is its own. The baseline RSS after the
imports (numpy, xarray, dask, numba...) is printed too, and the ratio is given both
with and without it. The best plain alternative in the same run is the obvious eager
way: ``tifffile.imread`` of the whole stack, then ``a <= threshold_otsu(a)``.

Run from the project root::

    PYTHONPATH=$PWD python benchmarks/bench_ct.py            # 512^3
    PYTHONPATH=$PWD python benchmarks/bench_ct.py --size 256  # quicker
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

VOXEL_MM = 0.05


def rss_mb() -> float:
    """Current resident memory in MiB (Linux /proc)."""
    with open("/proc/self/statm") as fh:
        return int(fh.read().split()[1]) * os.sysconf("SC_PAGE_SIZE") / 2**20


def peak_mb() -> float:
    # VmHWM belongs to this process image; ru_maxrss would also carry the pre-exec peak
    # of the forked parent.
    with open("/proc/self/status") as fh:
        for line in fh:
            if line.startswith("VmHWM:"):
                return int(line.split()[1]) / 1024
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024


def make_stack(path: Path, n: int, seed: int = 0) -> dict:
    """A grey uint8 stack of n^3: random sphere voids (about 15 %), blurred and noised."""
    import tifffile
    from scipy import ndimage

    rng = np.random.default_rng(seed)
    void = np.zeros((n, n, n), dtype=bool)
    target = 0.15
    while void.mean() < target:
        for _ in range(2000):
            c = rng.uniform(0, n, 3)
            r = rng.uniform(0.008, 0.024) * n
            lo = np.maximum(np.floor(c - r).astype(int), 0)
            hi = np.minimum(np.ceil(c + r).astype(int) + 1, n)
            zz, yy, xx = np.ogrid[lo[0]:hi[0], lo[1]:hi[1], lo[2]:hi[2]]
            ball = (zz - c[0]) ** 2 + (yy - c[1]) ** 2 + (xx - c[2]) ** 2 <= r * r
            void[lo[0]:hi[0], lo[1]:hi[1], lo[2]:hi[2]] |= ball
    grey = np.where(void, np.float32(60), np.float32(180))
    ndimage.gaussian_filter(grey, 0.8, output=grey)
    for k in range(n):
        grey[k] += rng.normal(0, 8, (n, n)).astype(np.float32)
    out = np.clip(np.rint(grey), 0, 255).astype(np.uint8)
    tifffile.imwrite(path, out)
    np.save(path.with_suffix(".truth.npy"), void)
    return {"porosity": float(void.mean()), "bytes": int(out.nbytes)}


def child(task: str, path: str) -> dict:
    """One measurement in this (fresh) process; returns its figures."""
    import isa_data

    res: dict = {"task": task}
    if task == "alternative":
        import tifffile
        from skimage.filters import threshold_otsu
    if task == "import":
        # Warm up on a tiny stack: imports (scikit-image, scipy.ndimage) and loading the
        # cached numba kernels are one-off costs of a process, not of a stack.
        with tempfile.TemporaryDirectory() as tmp:
            tiny = np.full((4, 16, 16), 180, np.uint8)
            tiny[:, 4:8, 4:8] = 60
            np.save(Path(tmp) / "tiny.npy", tiny)
            t = time.perf_counter()
            isa_data.read_ct(Path(tmp) / "tiny.npy", voxel_size=1.0, threshold="otsu")
            res["t_first_call_overhead_s"] = time.perf_counter() - t
    base = rss_mb()
    res["baseline_rss_mb"] = base
    t0 = time.perf_counter()
    if task == "import":
        ds = isa_data.read_ct(path, voxel_size=VOXEL_MM, threshold="otsu")
        res["roi"] = ds.attrs["roi"]
        res["threshold"] = ds.attrs["segmentation_threshold"]
        res["lazy"] = ds.attrs["lazy"]
        res["t_import_segment_s"] = time.perf_counter() - t0
        res["peak_rss_mb"] = peak_mb()
        res["air_voids"] = float(ds.void.sum() / ds.mask.sum())
        if hasattr(isa_data, "analyse"):
            t1 = time.perf_counter()
            isa_data.analyse(ds)
            res["t_analyse_s"] = time.perf_counter() - t1
            res["t_total_s"] = time.perf_counter() - t0
            res["peak_total_rss_mb"] = peak_mb()
            isa_data.save(ds, Path(path).with_suffix(".nc"))
        # Checked last, so that the truth's memory is not counted in the peaks above.
        truth = np.load(Path(path).with_suffix(".truth.npy"), mmap_mode="r")
        res["agreement"] = float(np.mean(ds.void.values == truth))
    elif task == "analyse":
        ds = isa_data.open_sample(Path(path).with_suffix(".nc"))
        res["baseline_rss_mb"] = rss_mb()
        t0 = time.perf_counter()
        isa_data.analyse(ds)
        res["t_analyse_s"] = time.perf_counter() - t0
        res["peak_rss_mb"] = peak_mb()
    elif task == "alternative":
        a = tifffile.imread(path)
        void = a <= threshold_otsu(a)
        res["t_import_segment_s"] = time.perf_counter() - t0
        res["peak_rss_mb"] = peak_mb()
        res["air_voids"] = float(void.mean())
    return res


def run_child(task: str, path: Path) -> dict:
    env = dict(os.environ)
    out = subprocess.run(
        [sys.executable, __file__, "--child", task, str(path)],
        check=True, capture_output=True, text=True, env=env,
    )
    return json.loads(out.stdout.strip().splitlines()[-1])


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--size", type=int, default=512)
    parser.add_argument("--child", nargs=2, metavar=("TASK", "PATH"), help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.child:
        print(json.dumps(child(*args.child)))
        return
    import isa_data

    n = args.size
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / f"stack{n}.tif"
        t0 = time.perf_counter()
        info = make_stack(path, n)
        stack_mb = info["bytes"] / 2**20
        print(f"synthetic stack {n}^3 uint8 = {stack_mb:.0f} MiB, true porosity "
              f"{info['porosity']:.4f} (made in {time.perf_counter() - t0:.1f} s)")
        run_child("import", path)  # warm-up: numba kernels compile and cache, file in page cache
        imp = run_child("import", path)
        alt = run_child("alternative", path)
        print(f"read_ct (lazy={imp['lazy']}, otsu t={imp['threshold']:g}, roi {imp['roi']}): "
              f"{imp['t_import_segment_s']:.2f} s, agreement with truth {imp['agreement']:.4f}, "
              f"air voids {imp['air_voids']:.4f} (one-off process warm-up "
              f"{imp['t_first_call_overhead_s']:.2f} s, not included)")
        print(f"  peak RSS {imp['peak_rss_mb']:.0f} MiB (baseline after imports "
              f"{imp['baseline_rss_mb']:.0f} MiB): peak / stack = "
              f"{imp['peak_rss_mb'] / stack_mb:.2f} x, (peak - baseline) / stack = "
              f"{(imp['peak_rss_mb'] - imp['baseline_rss_mb']) / stack_mb:.2f} x  (target <= 3)")
        print(f"eager alternative (tifffile.imread + a <= threshold_otsu(a)): "
              f"{alt['t_import_segment_s']:.2f} s, peak RSS {alt['peak_rss_mb']:.0f} MiB "
              f"(baseline {alt['baseline_rss_mb']:.0f}), (peak - baseline) / stack = "
              f"{(alt['peak_rss_mb'] - alt['baseline_rss_mb']) / stack_mb:.2f} x; "
              f"read_ct / alternative time = "
              f"{imp['t_import_segment_s'] / alt['t_import_segment_s']:.2f}")
        if not hasattr(isa_data, "analyse"):
            print("analysis: PENDING - isa_data.analyse is not available in this tree, so the "
                  "ratio (import + segment + analyse) / (analyse alone) is not measured.")
            return
        ana = run_child("analyse", path)
        ratio = imp["t_total_s"] / ana["t_analyse_s"]
        same = imp["t_total_s"] / imp["t_analyse_s"]
        print(f"import + segment + analyse: {imp['t_total_s']:.2f} s (of which analyse "
              f"{imp['t_analyse_s']:.2f} s); analyse alone in its own process: "
              f"{ana['t_analyse_s']:.2f} s")
        print(f"  ratio (import + segment + analyse) / (analyse alone) = {ratio:.2f}; same "
              f"process, total / its analyse = {same:.2f} (target <= 2; the machine is "
              "shared, so the analysis time itself varies between runs)")
        print(f"  peak RSS with analyse {imp['peak_total_rss_mb']:.0f} MiB: peak / stack = "
              f"{imp['peak_total_rss_mb'] / stack_mb:.2f} x, (peak - baseline) / stack = "
              f"{(imp['peak_total_rss_mb'] - imp['baseline_rss_mb']) / stack_mb:.2f} x "
              f"(target <= 3); analyse alone from an opened file: peak "
              f"{ana['peak_rss_mb']:.0f} MiB over {ana['baseline_rss_mb']:.0f} MiB with the "
              f"sample loaded, (peak - loaded) / stack = "
              f"{(ana['peak_rss_mb'] - ana['baseline_rss_mb']) / stack_mb:.2f} x")


if __name__ == "__main__":
    main()
