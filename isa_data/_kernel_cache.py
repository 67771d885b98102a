"""Renew numba's caches of the package's kernels when any kernel source changes.

numba (``cache=True``) keeps each compiled kernel beside its module
(``__pycache__/<module>.<kernel>-<line>.py3XX.nbi`` and ``.nbc``) and checks the cache
against that module's file only. A kernel that calls a kernel of another module has
the callee compiled into it, so that after a change to the callee's file alone the
caller's cache still holds the old callee: in a working copy (``pip install -e .``,
``git pull``) results can silently come from old code. Seen in this project: a fix of
the ellipses' disc limit did not reach the ellipsoids' wall limit until the caches
were deleted.

So on import the package hashes the sources of its kernel modules
(:data:`KERNEL_MODULES`) and compares the digest with the one stamped the last time;
if they differ, it deletes those modules' cache files, and numba compiles them again
on first use. This reads about 0.6 MB and takes a few milliseconds. It renews the
caches numba writes beside the modules, and those under ``NUMBA_CACHE_DIR``; caches
that numba keeps elsewhere (a read-only install falls back to a user-wide folder) are
left as they are. Nothing here may stop the package from importing: any error is
ignored.
"""

from __future__ import annotations

import hashlib
import os
from collections.abc import Sequence
from pathlib import Path

#: The modules that define numba kernels, relative to the package folder (a test
#: checks this list against the files that use ``njit``).
KERNEL_MODULES: tuple[str, ...] = (
    "analysis/_common.py",
    "analysis/_weibull_kernels.py",
    "analysis/distance.py",
    "analysis/lattice.py",
    "analysis/porosity.py",
    "analysis/voids.py",
    "ct/segment.py",
    "generator/_direct3d_kernels.py",
    "generator/_ellipse_kernels.py",
    "generator/_ellipsoid3d_kernels.py",
    "generator/_geometry_kernels.py",
    "generator/_packing_kernels.py",
    "generator/_sampling_kernels.py",
    "mesh/_kernels.py",
    "mesh/_particle_kernels.py",
    "mesh/_warp_kernels.py",
    "mesh/render.py",
)

STAMP = "isa_kernels.sha256"


def sources_digest(root: Path, modules: Sequence[str]) -> str:
    """sha256 of the modules' names and contents."""
    h = hashlib.sha256()
    for rel in modules:
        h.update(rel.encode())
        h.update((root / rel).read_bytes())
    return h.hexdigest()


def cache_dirs(source: Path, cache_root: str | None) -> list[Path]:
    """Where numba may keep the caches of ``source``: its ``__pycache__``, and the
    folder numba uses under ``NUMBA_CACHE_DIR`` (``cache_root``) if that is set (named
    as numba's UserProvidedCacheLocator names it: the source folder's name and the
    sha1 of its absolute path)."""
    dirs = [source.parent / "__pycache__"]
    if cache_root:
        folder = os.path.dirname(os.path.abspath(source))
        hashed = hashlib.sha1(folder.encode()).hexdigest()
        dirs.append(Path(cache_root) / f"{os.path.basename(folder)}_{hashed}")
    return dirs


def renew(root: Path, modules: Sequence[str] = KERNEL_MODULES,
          cache_root: str | None = None) -> bool:
    """Delete the modules' numba caches if their sources differ from the stamped digest
    (or none is stamped), then stamp the digest; return whether caches were renewed.
    The stamp lives in ``root/__pycache__``; if it cannot be written nothing is done."""
    digest = sources_digest(root, modules)
    stamp = root / "__pycache__" / STAMP
    try:
        if stamp.read_text() == digest:
            return False
    except OSError:
        pass
    try:
        stamp.parent.mkdir(exist_ok=True)
        tmp = stamp.with_name(f"{STAMP}.{os.getpid()}.tmp")
        tmp.write_text(digest)
    except OSError:
        return False  # a read-only install: numba caches elsewhere
    for rel in modules:
        source = root / rel
        for folder in cache_dirs(source, cache_root):
            for pattern in (f"{source.stem}.*.nbi", f"{source.stem}.*.nbc"):
                for f in folder.glob(pattern):
                    try:
                        f.unlink()
                    except OSError:
                        pass
    os.replace(tmp, stamp)
    return True


def renew_quietly() -> None:
    """:func:`renew` for the package itself, never raising (called on import)."""
    try:
        renew(Path(__file__).parent, cache_root=os.environ.get("NUMBA_CACHE_DIR") or None)
    except Exception:  # a cache check must never stop an import
        pass
