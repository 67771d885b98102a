"""Check an output target before the work, and say in one line why the system refused.

A command that computes for a minute and then fails to write its result wastes the
minute: every command that writes checks its target first (a folder that exists or
can be made, that accepts a new file, a name that fits) and the CLI turns any
operating-system error that still happens (a full disk) into one line naming the path
and the cause.
"""

from __future__ import annotations

import errno
import os
import uuid
from pathlib import Path

__all__ = ["check_output_file", "check_output_folder", "os_error_line"]

_HINTS = {
    errno.ENOSPC: "the disk is full; free some space or write elsewhere",
    errno.EDQUOT: "the disk quota is exceeded; free some space or write elsewhere",
    errno.EROFS: "the file system is read-only; write to another folder",
    errno.EACCES: "permission denied; write to a folder you may write in",
    errno.EPERM: "operation not permitted; write to a folder you may write in",
    errno.ENAMETOOLONG: "the file name is too long; use a shorter one",
    errno.EISDIR: "it is a folder; give a file name",
    errno.ENOTDIR: "a part of the path is a file, not a folder",
    errno.ENOENT: "no such file or folder",
    errno.EEXIST: "it exists already",
    errno.ECONNREFUSED: "connection refused (nothing listens there)",
    errno.ETIMEDOUT: "timed out",
}


def os_error_line(exc: OSError) -> str:
    """One line naming the path of an OSError and its cause, with what to do.

    A cause the system words in its standard text gets the hint of its errno; one
    worded by isa-data itself (e.g. "the disk is probably full: ...") says more than the
    hint and is kept.
    """
    cause = _HINTS.get(exc.errno) if exc.errno is not None else None
    if cause is not None and exc.strerror and exc.strerror != os.strerror(exc.errno):
        cause = exc.strerror
    if cause is None:
        cause = exc.strerror or str(exc) or type(exc).__name__
    if exc.filename is not None:
        where = os.fsdecode(exc.filename)
        if exc.filename2 is not None:
            where = f"{where} -> {os.fsdecode(exc.filename2)}"
        return f"{where!r}: {cause}"
    return cause if exc.strerror else str(exc) or cause


def _existing_ancestor(folder: Path) -> Path:
    """The nearest folder of ``folder``'s ancestry that exists (the one to create in)."""
    p = folder
    while not p.exists():
        if p.parent == p:
            break
        p = p.parent
    return p


def _probe_writable(folder: Path, what: str) -> None:
    """Create and remove a small file in ``folder``: the only test root cannot fool.

    ``os.access`` says yes to root on a read-only mount or a protected pseudo file
    system; creating a file asks the file system itself.
    """
    probe = folder / f".isa-data-probe-{uuid.uuid4().hex[:12]}"
    try:
        fd = os.open(probe, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o600)
    except OSError as exc:
        raise ValueError(
            f"{what} {str(folder)!r} cannot be written in: "
            f"{_HINTS.get(exc.errno, exc.strerror)}."
        ) from None
    os.close(fd)
    probe.unlink()


def check_output_folder(folder: str | os.PathLike[str], *, what: str = "output folder") -> Path:
    """Raise ValueError (one line) unless files can be written in ``folder``.

    The folder may not exist yet: then its nearest existing ancestor must be a folder
    one can write in (the command creates the rest).
    """
    folder = Path(folder)
    if folder.exists() and not folder.is_dir():
        raise ValueError(f"{what} {str(folder)!r} is a file, not a folder; give a folder.")
    base = _existing_ancestor(folder)
    if not base.is_dir():
        raise ValueError(
            f"{what} {str(folder)!r} cannot be made: {str(base)!r} is a file, not a folder."
        )
    _probe_writable(base, what if base == folder else f"{what} {str(folder)!r}: folder")
    return folder


def check_output_file(
    path: str | os.PathLike[str],
    *,
    suffixes: tuple[str, ...] | None = None,
    what: str = "output",
) -> Path:
    """Raise ValueError (one line) unless ``path`` can be written as a new or replaced file.

    Checks, before any work: the suffix (if ``suffixes`` is given), that the path is
    not a folder, that its name fits the folder's limit (the atomic save shortens the
    name of its temporary file to fit, see :func:`isa_data.io.temporary_path`), and
    that the folder (or the one that will hold it) accepts a new file.
    """
    path = Path(path)
    if suffixes is not None and path.suffix.lower() not in suffixes:
        raise ValueError(
            f"{what} {str(path)!r} should end in {' or '.join(suffixes)}."
        )
    folder = path.parent
    base = _existing_ancestor(folder)
    # The name first: asking whether a too long name is a folder is an OSError itself.
    try:
        name_max = os.pathconf(base, "PC_NAME_MAX")
    except (OSError, ValueError):
        name_max = 255
    size = len(os.fsencode(path.name))
    if size > name_max:
        raise ValueError(
            f"{what} file name is {size} bytes long; this folder takes at most {name_max}: "
            "use a shorter name."
        )
    if path.is_dir():
        raise ValueError(f"{what} {str(path)!r} is a folder; give a file name inside it.")
    if not base.is_dir():
        raise ValueError(
            f"{what} {str(path)!r} cannot be made: {str(base)!r} is a file, not a folder."
        )
    _probe_writable(base, f"{what} folder" if base == folder else f"{what} {str(path)!r}: folder")
    return path
