"""Benchmark: the paper study (or a fraction of its realizations) with 1 and 2 workers.

Prints, for each worker count, the wall time, the seconds spent inside the member
pipeline (generation + analysis, summed over members), the parallel efficiency
T1 / (n Tn) and the share of wall time outside generation and analysis,
1 - (pipeline seconds / n) / wall (scheduling, writing files, idle workers). As the
alternative, a plain Python loop over the same members (generate, analyse, save; no
dask, no study machinery) runs in the same process and its ratio to the 1-worker run
is printed.

The calibration of ``air_voids`` into ``target_pvr`` runs once first (timed on its own)
and its cache is copied into every run's folder: a study calibrates once per parameter
set, so the runs time the members alone.

Targets (issue 4): <= 3 min for the whole paper study with 2 workers, efficiency
>= 80 %, overhead <= 10 %. With ``--realizations R`` (< 15) only R realizations of each
level run and the full study's time is extrapolated as (15 / R) x the measured time;
the output says so.

Usage::

    PYTHONPATH=. python benchmarks/bench_study.py [--realizations 4] [--study studies/paper.toml]
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import shutil
import sys
import tempfile
import time
import warnings
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from isa_data.io import save  # noqa: E402
from isa_data.study import load_study, run_study  # noqa: E402
from isa_data.study.runner import (  # noqa: E402
    MEMBER_COMPLEVEL,
    default_member_fn,
    member_params,
    member_task,
)
from isa_data.study.seeds import member_seed  # noqa: E402


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--study", type=Path, default=ROOT / "studies" / "paper.toml")
    ap.add_argument("--realizations", type=int, default=None,
                    help="realizations per level to run (default: the study's)")
    ap.add_argument("--workers", default="1,2", help="worker counts, e.g. 1,2")
    ap.add_argument("--scheduler", default="threads", help="threads (default) or processes")
    ap.add_argument("--cache", type=Path, default=None,
                    help="calibration.json to start from (default: the study's own, if any);"
                         " written there after calibrating if it does not exist yet")
    ap.add_argument("--skip-loop", action="store_true", help="do not time the plain loop")
    args = ap.parse_args()
    warnings.simplefilter("ignore", RuntimeWarning)

    full = load_study(args.study)
    print("load average (1, 5, 15 min) at the start: "
          + ", ".join(f"{v:.2f}" for v in os.getloadavg()))
    realizations = args.realizations or full.realizations
    tmp = Path(tempfile.mkdtemp(prefix="bench_study_"))
    try:
        base = dataclasses.replace(full, realizations=realizations, output=tmp / "calib")
        print(f"study {full.name}: {full.shape[:-1]} levels x {realizations} of "
              f"{full.realizations} realizations ({base.size} of {full.size} members), "
              f"grid {_grid(base)}")
        cache = args.cache or full.calibration_path
        if cache.is_file():
            base.output.mkdir(parents=True)
            shutil.copy(cache, base.calibration_path)
            print(f"calibration cache from {cache}")
        t0 = time.perf_counter()
        params, _ = member_params(base)
        t_cal = time.perf_counter() - t0
        print(f"calibration (once per parameter set, cached): {t_cal:.1f} s")
        if args.cache and not args.cache.is_file() and base.calibration_path.is_file():
            shutil.copy(base.calibration_path, args.cache)

        walls: dict[int, float] = {}
        overheads: dict[int, float] = {}
        for n in [int(w) for w in args.workers.split(",")]:
            study = dataclasses.replace(base, output=tmp / f"w{n}")
            study.output.mkdir(parents=True)
            if base.calibration_path.is_file():
                shutil.copy(base.calibration_path, study.calibration_path)
            report = run_study(study, workers=n, progress=False, scheduler=args.scheduler)
            if report.failed:
                print(f"  {len(report.failed)} members failed: {report.failed[0].error}")
                return 1
            wall = report.wall_seconds
            walls[n] = wall
            pipeline = report.compute_seconds
            overhead = 1 - (pipeline / n) / wall
            overheads[n] = overhead
            eff = walls[min(walls)] * min(walls) / (n * wall) if n != min(walls) else 1.0
            print(f"{n} worker(s) ({args.scheduler}): wall {wall:7.1f} s | "
                  f"generation+analysis {pipeline:7.1f} s summed | "
                  f"efficiency {100 * eff:5.1f} % | outside gen+analysis {100 * overhead:5.1f} %")
            in_task = sum(r.total_seconds - r.compute_seconds for r in report.results)
            print(f"    outside gen+analysis: {in_task:.1f} s in the tasks (trimming, writing "
                  f"member files) + {n * wall - report.compute_seconds - in_task:.1f} "
                  "worker-seconds elsewhere (start-up, scheduling, idle)")
            per_level: dict[tuple[int, ...], list[float]] = {}
            for r in report.results:
                per_level.setdefault(r.index[:-1], []).append(r.compute_seconds)
            print("    mean generation+analysis per member by level: " + ", ".join(
                f"{_level(base, k)} {sum(v) / len(v):.1f} s" for k, v in sorted(per_level.items())))
            if realizations != full.realizations:
                print(f"    extrapolated to the full study ({full.size} members): "
                      f"{wall * full.realizations / realizations:7.1f} s "
                      f"(measured x {full.realizations}/{realizations})")

        if not args.skip_loop:
            # The alternative: a plain loop, same members, same pipeline, no machinery.
            out = tmp / "loop"
            t0 = time.perf_counter()
            for m in base.members():
                task = member_task(base, m, params[m.index])
                ds = default_member_fn(params[m.index], member_seed(base.seed, m.index), 1,
                                       analysis=base.analysis)  # the study's [analysis]
                save(ds.drop_vars([v for v in ds.variables if str(v).startswith(
                    ("particle_", "plane_"))]), out / f"{task.name}.nc",
                    complevel=MEMBER_COMPLEVEL)  # as the study writes them
            loop = time.perf_counter() - t0
            print(f"plain loop (generate, analyse, save; no dask): {loop:7.1f} s | "
                  f"1-worker study run / loop = {walls.get(1, float('nan')) / loop:.3f}")
        if 2 in walls:
            full_2 = walls[2] * full.realizations / realizations
            if 1 in walls:
                eff = walls[1] / (2 * walls[2])
                eff_text = f"{100 * eff:.1f} % ({'met' if eff >= 0.8 else 'NOT met'})"
            else:
                eff_text = "not measured (run with 1 worker too)"
            over = overheads[2]
            print(f"targets: 2 workers <= 180 s for the full study: {full_2:.1f} s "
                  f"({'met' if full_2 <= 180 else 'NOT met'}); efficiency >= 80 %: {eff_text}; "
                  f"outside gen+analysis <= 10 %: {100 * over:.1f} % "
                  f"({'met' if over <= 0.10 else 'NOT met'})")
            n_levels = full.size // full.realizations
            if n_levels != 5:
                # Issue 10's target is for the paper's 5 levels x 15; a study with fewer
                # (levels out of reach) is scaled by its mean member time: an estimate.
                five = full_2 * 5 / n_levels
                print(f"    the paper's 5 levels x {full.realizations} (this study has "
                      f"{n_levels}; scaled x 5/{n_levels}, an estimate): {five:.1f} s "
                      f"({'met' if five <= 180 else 'NOT met'})")
        print("load average (1, 5, 15 min) at the end: "
              + ", ".join(f"{v:.2f}" for v in os.getloadavg()))
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    return 0


def _level(study, point) -> str:
    return ",".join(f"{n}={study.sweep[n][i]:g}" for n, i in zip(study.sweep, point, strict=True))


def _grid(study) -> str:
    from isa_data.params import ISAParams

    p = {k: v for k, v in study.fixed.items() if k != "air_voids"}
    nz, ny, nx = ISAParams.from_dict(p).grid_shape
    return f"{nz} x {ny} x {nx}"


if __name__ == "__main__":
    sys.exit(main())
