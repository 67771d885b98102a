"""Benchmark: what the completion stamp costs (issue 12 item 2) on a default member file.

One member of the default size (100 x 60 mm at eps 0.4 mm, generated and analysed, the
particle tables dropped as a study drops them) is written and read repeatedly, each
operation with the integrity checks and, as the alternative in the same run, without
them (the same code with the stamp's writing or checking switched off):

- ``save`` at the study's complevel 1: with the stamp (checksums + a last append) / without;
- ``open_sample``: checking every checksum as it reads / not checking;
- telling whether a member is done: ``verify_sample`` (open, stamp, shapes) / the old
  ``Path.is_file()``.

Medians of ``--repeat`` alternating runs; the load average is printed with them.

Usage::

    PYTHONPATH=. python benchmarks/bench_integrity.py [--repeat 7]
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from isa_data import io  # noqa: E402


def _seconds(fn: Callable[[], object]) -> float:
    t0 = time.perf_counter()
    fn()
    return time.perf_counter() - t0


def _alternating(a: Callable[[], object], b: Callable[[], object], repeat: int
                 ) -> tuple[float, float]:
    """Medians of ``repeat`` runs of a and b, alternating, so that load changes hit both."""
    ta, tb = [], []
    for _ in range(repeat):
        ta.append(_seconds(a))
        tb.append(_seconds(b))
    return statistics.median(ta), statistics.median(tb)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--repeat", type=int, default=7)
    args = ap.parse_args()

    from isa_data import ISAParams, analyse, generate
    from isa_data.study.runner import MEMBER_COMPLEVEL, _trim

    params = ISAParams(diameter=100, height=60, eps=0.4)
    ds = _trim(analyse(generate(params, seed=1, threads=1), threads=1),
               keep_particles=False, keep_voxels=True)
    print(f"member: {dict(ds.sizes)}, {ds.nbytes / 2**20:.1f} MiB in memory, "
          f"{len(ds.variables)} variables")
    real_stamp, real_values = io._write_stamp, io._check_values

    def no_stamp(*_: object) -> None:
        return None

    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "m.nc"
        io.save(ds, path, complevel=MEMBER_COMPLEVEL)  # warm-up (imports, caches)
        rows: list[tuple[str, float, float, str]] = []

        def save_with() -> None:
            io._write_stamp = real_stamp
            io.save(ds, path, complevel=MEMBER_COMPLEVEL)

        def save_without() -> None:
            io._write_stamp = no_stamp
            io.save(ds, path, complevel=MEMBER_COMPLEVEL)

        rows.append(("save (complevel 1)", *_alternating(save_with, save_without, args.repeat),
                     "no stamp"))
        io._write_stamp = real_stamp
        io.save(ds, path, complevel=MEMBER_COMPLEVEL)
        print(f"file: {path.stat().st_size / 2**20:.1f} MiB")

        def open_with() -> None:
            io._check_values = real_values
            io.open_sample(path)

        def open_without() -> None:
            io._check_values = no_stamp
            io.open_sample(path)

        rows.append(("open_sample (eager)", *_alternating(open_with, open_without, args.repeat),
                     "no checksum check"))
        io._check_values = real_values

        verify, is_file = _alternating(lambda: io.verify_sample(path), path.is_file,
                                       20 * args.repeat)
        rows.append(("is the member done?", verify, is_file, "Path.is_file()"))

    print(f"{'operation':24s} {'with checks':>12s} {'alternative':>12s} {'ratio':>8s}")
    for name, a, b, alt in rows:
        print(f"{name:24s} {1000 * a:9.2f} ms {1000 * b:9.2f} ms {a / b:8.2f}   "
              f"(alternative: {alt})")
    print(f"load average: {' '.join(f'{x:.2f}' for x in os.getloadavg())}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
