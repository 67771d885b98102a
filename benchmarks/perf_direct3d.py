"""Which compiled functions a direct 3D packing spends its CPU time in, by Linux perf.

profile_direct3d.py times the kernels the driver calls; this samples the whole process
(every thread, the numba helpers they call, the runtime's reference counting) with
``perf record -e cpu-clock`` and names numba's JIT code through a perf map
(/tmp/perf-PID.map, read by ``perf report``), which numba does not write itself. That
is how NRT_incref and NRT_decref were found at 11.5 % of a 50 mm cube's CPU time.

    python benchmarks/perf_direct3d.py [--side 50] [--target 0.35] [--threads 2] [--top 25]

Needs ``perf`` on PATH and permission to sample one's own process
(kernel.perf_event_paranoid <= 2). The kernels are compiled afresh into a temporary
numba cache (code loaded from a cache cannot be mapped), which takes a minute.
"""

from __future__ import annotations

import argparse
import os
import shutil
import signal
import subprocess
import sys
import tempfile
import time

# Before numba is imported: a fresh cache, so that every kernel is compiled here.
_CACHE = tempfile.mkdtemp(prefix="isa-perf-numba-")
os.environ["NUMBA_CACHE_DIR"] = _CACHE


def write_perf_map(modules) -> int:
    """Write /tmp/perf-<pid>.map with the address range of every function numba compiled
    for the dispatchers of ``modules``; returns how many."""
    from numba.core.registry import CPUDispatcher

    found = {}
    for mod in modules:
        for name in dir(mod):
            d = getattr(mod, name)
            if not isinstance(d, CPUDispatcher):
                continue
            for cres in d.overloads.values():
                lib = cres.library
                for f in lib._final_module.functions:  # the linked module: callees too
                    if f.is_declaration:
                        continue
                    address = lib.get_pointer_to_function(f.name)
                    if address:
                        found[address] = f.name
    starts = sorted(found)
    with open(f"/tmp/perf-{os.getpid()}.map", "w") as out:
        for i, a in enumerate(starts):
            gap = starts[i + 1] - a if i + 1 < len(starts) else 1 << 20
            size = gap if gap < 1 << 20 else 4096
            out.write(f"{a:x} {size:x} {_demangled(found[a])}\n")
    return len(starts)


def _demangled(name: str) -> str:
    """_direct3d_kernels._screen_snapshot for numba's _ZN8isa_data9generator17_direct3d_
    kernels16_screen_snapshotB3v83B...: the length-prefixed parts of the qualified name,
    without the package and numba's mangled signature."""
    if not name.startswith("_ZN"):
        return name
    parts, i = [], 3
    while i < len(name) and name[i].isdigit():
        j = i
        while name[j].isdigit():
            j += 1
        n = int(name[i:j])
        parts.append(name[j:j + n])
        i = j + n
    return ".".join(parts).removeprefix("isa_data.generator.") or name


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--side", type=float, default=50.0, help="cube side, mm")
    ap.add_argument("--target", type=float, default=0.35, help="3D void ratio to reach")
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--top", type=int, default=25, help="functions to print")
    args = ap.parse_args()
    if shutil.which("perf") is None:
        sys.exit("perf_direct3d: `perf` is not on PATH (Debian: apt install linux-perf).")

    import gc

    from isa_data import ISAParams
    from isa_data.generator import _direct3d_kernels, _packing_kernels, direct3d

    side = args.side
    params = ISAParams(domain="rectangle", width=side, length=side, height=side,
                       target_void_ratio=args.target, packing="direct3d")
    print("compiling the kernels into a fresh cache ...", flush=True)
    direct3d.pack_direct3d(params.replace(width=8.0, length=8.0, height=8.0), 1,
                           threads=args.threads)
    print(f"perf map: {write_perf_map([_direct3d_kernels, _packing_kernels])} functions",
          flush=True)
    gc.collect()
    gc.freeze()  # the map's objects: no collection of them inside the run
    data = os.path.join(_CACHE, "perf.data")
    perf = subprocess.Popen(["perf", "record", "-q", "-e", "cpu-clock", "-F", "1000",
                             "-p", str(os.getpid()), "-o", data],
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    time.sleep(1.0)  # perf attaches
    if perf.poll() is not None:
        sys.exit(f"perf_direct3d: perf record failed: {perf.stderr.read().decode().strip()}")
    t0 = time.perf_counter()
    spheres = direct3d.pack_direct3d(params, args.seed, threads=args.threads)
    wall = time.perf_counter() - t0
    perf.send_signal(signal.SIGINT)
    perf.wait()
    print(f"{side:g} mm cube to {args.target}, {args.threads} threads: {wall:.2f} s wall, "
          f"{len(spheres):,} spheres; samples by function (1 ms of CPU each):")
    report = subprocess.run(["perf", "report", "-i", data, "--no-children", "--sort", "sym",
                             "--stdio"], capture_output=True, text=True).stdout
    rows = [line for line in report.splitlines() if line.strip() and not line.startswith("#")]
    for line in rows[:args.top]:
        print("  " + line.strip()[:110])
    shutil.rmtree(_CACHE, ignore_errors=True)
    os.remove(f"/tmp/perf-{os.getpid()}.map")


if __name__ == "__main__":
    main()
