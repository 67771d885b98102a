"""The ``isa-data`` command line: one module per subcommand, errors as one clear line.

Each subcommand module has ``register(subparsers)``, which adds its parser and sets
``func`` to a callable taking the parsed arguments and returning an exit code.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence

from .._errors import SampleFileError
from .._version import __version__

#: Subcommand modules, in the order ``--help`` lists them.
_COMMANDS: tuple[str, ...] = ("generate", "analyse", "mesh", "ct", "compare", "study")


class UsageError(ValueError):
    """Bad command-line input that argparse itself cannot see."""


class _Parser(argparse.ArgumentParser):
    """argparse that reports a usage error as one line (exit code 2)."""

    def error(self, message: str) -> None:  # type: ignore[override]
        self.exit(2, f"{self.prog}: error: {message} (see --help)\n")


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of ``isa-data`` with every subcommand registered."""
    import importlib

    parser = _Parser(
        prog="isa-data",
        description="Virtual air voids with the ISA method: generate, analyse, study, compare.",
    )
    parser.add_argument("--version", action="version", version=f"isa-data {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    sub.required = True
    for name in _COMMANDS:
        importlib.import_module(f"{__name__}.{name}").register(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Run ``isa-data``; bad input gives exit code 2 and one line on stderr."""
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except (ValueError, SampleFileError, UsageError) as exc:
        print(f"isa-data {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except OSError as exc:  # FileNotFoundError too: a raw one names no cause in words
        from ._output import os_error_line

        text = str(exc) if exc.errno is None else os_error_line(exc)
        print(f"isa-data {args.command}: error: {text}", file=sys.stderr)
        return 2
    except MemoryError:
        print(f"isa-data {args.command}: error: not enough memory for this input; use a "
              "smaller sample, a coarser grid or a machine with more memory.", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"isa-data {args.command}: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
