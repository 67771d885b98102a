"""Exceptions shared across the package, in a module that imports nothing heavy (the CLI
catches them before it knows which subcommand runs)."""

from __future__ import annotations

__all__ = ["SampleFileError"]


class SampleFileError(ValueError):
    """A file that is not a readable isa-data Dataset (wrong kind, truncated, too new)."""
