"""``isa-data study run|status|member|figures FILE``: parameter studies from a TOML definition."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from . import UsageError


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser(
        "study",
        help="run, inspect and plot a parameter study (studies/*.toml)",
        description="Parameter studies: many ISA samples over a sweep, on dask, archived as "
        "one NetCDF file per member.",
    )
    sub = parser.add_subparsers(dest="study_command", metavar="ACTION")
    sub.required = True
    # Every action reads the definition, so every one takes --force.
    force = argparse.ArgumentParser(add_help=False)
    force.add_argument("--force", action="store_true",
                       help="accept a study above the limits (members, work per sample)")

    run = sub.add_parser(
        "run", help="run the members that are not done yet", parents=[force],
        epilog="exit status: 0 done; 1 some members failed; 2 bad input; 3 every member "
        "written, but an air_voids level was not reached (the summary says which).",
    )
    run.add_argument("file", type=Path, metavar="FILE", help="study definition (TOML)")
    run.add_argument(
        "--scheduler",
        default="threads",
        help="threads (default), processes, synchronous, or tcp://HOST:PORT of a running "
        "dask.distributed scheduler",
    )
    run.add_argument("--workers", type=int, default=None,
                     help="members computed at once on this machine (default: the cores)")
    run.add_argument("--output", type=Path, default=None,
                     help="output folder (default: the definition's [study] output)")
    run.add_argument("--no-progress", action="store_true", help="no progress bar")
    run.add_argument("--allow-foreign-files", action="store_true",
                     help="run although the output folder holds files that are not the "
                     "study's (they are left untouched)")
    run.add_argument("--verify-values", action="store_true",
                     help="read every member file already there and regenerate those whose "
                     "values differ from their checksums (slower)")
    run.set_defaults(func=_run)

    status = sub.add_parser("status", help="show done, missing and failed members",
                            parents=[force])
    status.add_argument("file", type=Path, metavar="FILE")
    status.add_argument("--output", type=Path, default=None)
    status.add_argument("--verify-values", action="store_true",
                        help="read every member file and compare its values with their "
                        "checksums (slower; by default only the files' metadata)")
    status.set_defaults(func=_status)

    member = sub.add_parser("member", help="regenerate one member alone (bit-identical)",
                            parents=[force])
    member.add_argument("file", type=Path, metavar="FILE")
    member.add_argument("--index", required=True,
                        help="sweep positions then the realization, e.g. 0,2,7")
    member.add_argument("-o", "--out", type=Path, required=True, help="NetCDF file to write")
    member.add_argument("--threads", type=int, default=1,
                        help="threads of generate and analyse (default 1, as in study runs: "
                        "analyse's matter_distance_mean is summed in an order that depends "
                        "on the threads, so other counts can differ in the last bits)")
    member.add_argument("--output", type=Path, default=None,
                        help="the study's output folder (holds its calibration)")
    member.set_defaults(func=_member)

    figures = sub.add_parser("figures", help="write the papers' figures and tables (PNG, CSV, MD)",
                             parents=[force])
    figures.add_argument("file", type=Path, metavar="FILE")
    figures.add_argument("-o", "--out", type=Path, default=None,
                         help="folder of the figures (default: OUTPUT/figures)")
    figures.add_argument("--output", type=Path, default=None)
    figures.set_defaults(func=_figures)


def _load(args: argparse.Namespace):
    from ..study import load_study

    return load_study(args.file, output=args.output, force=args.force)


def _run(args: argparse.Namespace) -> int:
    from ..study import run_study
    from ..study.scheduler import check_scheduler
    from ._output import check_output_folder

    study = _load(args)
    check_output_folder(study.output, what="study output folder")
    check_scheduler(args.scheduler)
    report = run_study(
        study, scheduler=args.scheduler, workers=args.workers, progress=not args.no_progress,
        allow_foreign_files=args.allow_foreign_files, verify_values=args.verify_values,
    )
    ok = len(report.results) - len(report.failed)
    print(
        f"study {study.name!r}: {ok} members written, {len(report.failed)} failed, "
        f"{report.skipped} already done, in {report.wall_seconds:.1f} s -> {study.members_dir}"
    )
    # A member generated at an air void content it was not asked for is written, but
    # the study did not do what its definition says: say so last, and exit non-zero.
    missed = [text for cal in report.calibrations if not cal.converged
              for text in cal.shortfalls()]
    for text in missed:
        print(f"study {study.name!r}: NOT REACHED: {text}")
    if report.failed:
        return 1
    return 3 if missed else 0


def _status(args: argparse.Namespace) -> int:
    from ..study import study_status

    print(study_status(_load(args), verify_values=args.verify_values).summary())
    return 0


def _member(args: argparse.Namespace) -> int:
    from ..study.runner import member_params, member_task, write_member
    from ._output import check_output_file

    study = _load(args)
    check_output_file(args.out)
    try:
        index = tuple(int(i) for i in args.index.split(","))
    except ValueError:
        raise UsageError(
            f"--index {args.index!r} is not a list of whole numbers; give e.g. 0,2,7."
        ) from None
    member = study.member(index)
    # The cached calibration as it is, never rewritten: this command does not hold the
    # study's lock, and must give the member the run gave it.
    params, _ = member_params(study, [member], log=lambda m: print(m, file=sys.stderr),
                              write_cache=False)
    task = member_task(study, member, params[member.index], threads=args.threads)
    write_member(task, args.out)
    print(f"member {member.name} (index {args.index}) -> {args.out}")
    return 0


def _figures(args: argparse.Namespace) -> int:
    from ..study.figures import write_figures
    from ._output import check_output_folder

    study = _load(args)
    out = args.out or study.output / "figures"
    check_output_folder(out, what="figure folder")
    written = write_figures(study, out)
    for path in written:
        print(path)
    return 0
