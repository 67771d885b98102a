"""``isa-data compare``: a scan side by side with samples, as a table and figures."""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any

__all__ = ["register"]


def register(subparsers: Any) -> None:
    """Add ``compare``."""
    p = subparsers.add_parser(
        "compare",
        help="compare a scan with virtual samples: table, KS distances, overlay figures",
        description=(
            "Analyse (if needed) a scan and samples, print them side by side with "
            "two-sample KS distances of their void sizes, optionally save the table "
            "and overlay figures. With --match-air-voids, a virtual ensemble is first "
            "calibrated to the scan's air void content and compared instead."
        ),
    )
    p.add_argument("scan", help="reference sample file (e.g. from isa-data ct import)")
    p.add_argument("samples", nargs="*", help="sample files to compare with it")
    p.add_argument("--names", nargs="+", help="one name per compared file, scan first")
    p.add_argument("-o", "--output", help="save the comparison table as NetCDF")
    p.add_argument("--figures", metavar="DIR", help="write overlay figures (PNG) to DIR")
    p.add_argument("--match-air-voids", action="store_true",
                   help="generate an ensemble calibrated to the scan's air voids and "
                        "compare with it")
    p.add_argument("--ensemble", type=int, default=5,
                   help="samples in the matched ensemble (default 5)")
    p.add_argument("--params", metavar="FILE",
                   help="ISAParams file (TOML or JSON) of the ensemble; default: the "
                        "parameters of the first virtual sample given")
    p.add_argument("--seed", type=int, default=100,
                   help="first seed of the ensemble (default 100; calibration probes "
                        "use streams of their own)")
    p.set_defaults(func=_run)


def _base_params(args: argparse.Namespace, samples: list[Any]) -> Any:
    from ..params import ISAParams
    from . import UsageError

    if args.params:
        return ISAParams.from_file(args.params)
    for s in samples:
        if "isa_params" in s.attrs:
            return ISAParams.from_json(s.attrs["isa_params"])
    raise UsageError(
        "--match-air-voids needs the ensemble's parameters: pass --params FILE or a "
        "virtual sample file whose parameters to use."
    )


def _run(args: argparse.Namespace) -> int:
    from ..ct.compare import compare, comparison_table
    from ..io import open_sample, save
    from . import UsageError
    from ._output import check_output_file, check_output_folder

    if args.output:
        check_output_file(args.output)
    if args.figures:
        check_output_folder(args.figures, what="figure folder")
    scan = open_sample(args.scan)
    samples = [open_sample(p) for p in args.samples]
    names = args.names
    calibration = None
    if args.match_air_voids:
        import numpy as np

        from ..generator.generate import generate
        from ..study.calibrate import calibrate

        params = _base_params(args, samples)
        target = float(np.count_nonzero(scan["void"].values)
                       / np.count_nonzero(scan["mask"].values))
        cal = calibrate(target, params, realizations=3, tolerance=0.005, seed=0)
        params = params.replace(target_pvr=cal.target_for(target))
        calibration = cal.to_dict()
        print(f"calibrated target_pvr {params.target_pvr:.4f}: air voids "
              f"{cal.achieved[0]:.4f} for the scan's {target:.4f} "
              f"({len(cal.curve_pvr)} target_pvr values probed with {cal.realizations} "
              "samples each)")
        if args.ensemble < 1:
            raise UsageError(f"--ensemble {args.ensemble}: give at least one sample.")
        samples = [generate(params, seed=args.seed + k) for k in range(args.ensemble)]
        if names is None:
            names = [Path(args.scan).stem, *(f"matched {k + 1}" for k in range(len(samples)))]
    elif not samples:
        raise UsageError("give sample files to compare with, or --match-air-voids.")
    if names is None:
        names = [Path(p).stem for p in (args.scan, *args.samples)]
        if len(set(names)) != len(names):
            names = [str(p) for p in (args.scan, *args.samples)]
    cmp = compare(scan, samples, names=names, figures=args.figures)
    if calibration is not None:
        cmp.attrs["calibration"] = json.dumps(calibration)
    print(comparison_table(cmp))
    if args.output:
        save(cmp, args.output)
        print(f"table saved to {args.output}")
    if args.figures:
        print(f"figures written to {args.figures}")
    return 0
