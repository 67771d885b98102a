"""``isa-data compare``: a scan side by side with samples, as a table and figures."""

from __future__ import annotations

import argparse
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
            "and overlay figures."
        ),
    )
    p.add_argument("scan", help="reference sample file (e.g. from isa-data ct import)")
    p.add_argument("samples", nargs="+", help="sample files to compare with it")
    p.add_argument("--names", nargs="+", help="one name per file, scan first")
    p.add_argument("-o", "--output", help="save the comparison table as NetCDF")
    p.add_argument("--figures", metavar="DIR", help="write overlay figures (PNG) to DIR")
    p.set_defaults(func=_run)


def _run(args: argparse.Namespace) -> int:
    from ..ct.compare import compare, comparison_table
    from ..io import open_sample, save

    scan = open_sample(args.scan)
    samples = [open_sample(p) for p in args.samples]
    names = args.names
    if names is None:
        from pathlib import Path

        names = [Path(p).stem for p in (args.scan, *args.samples)]
        if len(set(names)) != len(names):
            names = [str(p) for p in (args.scan, *args.samples)]
    cmp = compare(scan, samples, names=names, figures=args.figures)
    print(comparison_table(cmp))
    if args.output:
        save(cmp, args.output)
        print(f"table saved to {args.output}")
    if args.figures:
        print(f"figures written to {args.figures}")
    return 0
