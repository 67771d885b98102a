"""Start-up cost: ``import isa_data`` and ``isa-data --help`` in fresh interpreters.

Targets (issue 12): ``isa-data --help`` under 0.3 s and ``import isa_data`` under 0.8 s.
Each command runs in a new process ``--repeat`` times; the median wall time is printed
next to a bare interpreter (``python -c pass``) and the eager import of every subpackage
(what ``import isa_data`` cost before the package top level became lazy), measured in
the same run.

    python benchmarks/bench_import.py [--repeat 9]
"""

from __future__ import annotations

import argparse
import os
import shutil
import statistics
import subprocess
import sys
import time

EAGER = ("import isa_data.analysis, isa_data.study, isa_data.ct, isa_data.mesh, "
         "isa_data.generator, isa_data.io")


def wall(cmd: list[str], repeat: int) -> float:
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        times.append(time.perf_counter() - t0)
    return statistics.median(times)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=9)
    args = ap.parse_args()
    py = sys.executable
    wall([py, "-c", EAGER], 1)  # warm the numba and bytecode caches once
    rows = [
        ("python -c pass", [py, "-c", "pass"]),
        ("import isa_data", [py, "-c", "import isa_data"]),
        ("python -m isa_data --help", [py, "-m", "isa_data", "--help"]),
    ]
    script = shutil.which("isa-data")
    if script:
        rows.append(("isa-data --help", [script, "--help"]))
    rows.append(("eager import of every subpackage", [py, "-c", EAGER]))
    print(f"{os.cpu_count()} CPUs; load average {os.getloadavg()[0]:.2f}; "
          f"median of {args.repeat} fresh processes")
    results = {}
    for label, cmd in rows:
        results[label] = wall(cmd, args.repeat)
        print(f"  {label:36s} {results[label]:.3f} s")
    eager = results["eager import of every subpackage"]
    print(f"import isa_data: target < 0.8 s; {eager / results['import isa_data']:.1f} x faster "
          "than the eager import")
    help_key = "isa-data --help" if script else "python -m isa_data --help"
    print(f"{help_key}: target < 0.3 s; {eager / results[help_key]:.1f} x faster than the "
          "eager import")


if __name__ == "__main__":
    main()
