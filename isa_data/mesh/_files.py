"""Output-file conventions shared by the mesh writers."""

from __future__ import annotations

from collections.abc import Iterable
from pathlib import Path


def file_format(path: Path, format: str | None, allowed: Iterable[str], kind: str) -> str:
    """The format to write: ``format`` or the file suffix, checked against ``allowed``."""
    allowed = tuple(allowed)
    fmt = (format or path.suffix.lstrip(".")).lower()
    if fmt not in allowed:
        raise ValueError(f"{kind} {fmt!r} is not known; choose one of {', '.join(allowed)}.")
    return fmt
